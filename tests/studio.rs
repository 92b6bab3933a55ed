//! `regionink test` on a studio's folder of graphs (examples/studio: two graphs, one look as a
//! node group, snapshots): it passes as shipped; a changed look fails with a diff picture;
//! `--update` then `--accept` make it pass again; a picture within the tolerance passes and one
//! past it does not; SVGs compare by their numbers; JUnit XML on request; and the README's five
//! commands from an empty folder (`regionink init`) end with a tested pipeline.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use common::{files_under, regionink};

fn studio() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples/studio")
}

/// A copy of the studio's files (graphs, group, snapshots; not what a run left there).
fn copy() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for f in files_under(&studio()) {
        let rel = f.strip_prefix(studio()).unwrap();
        let first = rel.components().next().unwrap().as_os_str().to_string_lossy().into_owned();
        if first == "out" || first.starts_with(".regionink") || f.to_string_lossy().ends_with(".new") {
            continue;
        }
        let to = dir.path().join(rel);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::copy(&f, &to).unwrap();
    }
    dir
}

fn test(dir: &Path, args: &[&str]) -> Output {
    regionink().current_dir(dir).arg("test").args(args).output().unwrap()
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn the_studio_passes_as_shipped_and_reports_junit() {
    let dir = copy();
    let junit = dir.path().join("junit.xml");
    let out = test(dir.path(), &["--junit", junit.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("5 snapshots, 5 passed, 0 failed"), "{}", text(&out));
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert!(xml.contains("<testsuites name=\"regionink test\" tests=\"5\" failures=\"0\">"), "{xml}");
    assert!(xml.contains("name=\"look/picture@2\""), "a shot's frames are its cases: {xml}");
    roxmltree::Document::parse(&xml).expect("well-formed XML");
}

#[test]
fn a_changed_look_fails_with_a_diff_and_update_then_accept_make_it_pass() {
    let dir = copy();
    let look = dir.path().join("looks/ink.ron");
    std::fs::write(&look, std::fs::read_to_string(&look).unwrap().replace("width: 2.5", "width: 4.0")).unwrap();
    let junit = dir.path().join("junit.xml");
    let out = test(dir.path(), &["--junit", junit.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out));
    let t = text(&out);
    assert!(t.contains("look/picture") && t.contains("FAILED") && t.contains("pixels differ"), "{t}");
    let diff = dir.path().join("snapshots/shot/look/picture.snap.1.diff.png");
    assert!(diff.is_file() && t.contains("picture.snap.1.diff.png"), "a diff picture beside the failure: {t}");
    assert!(t.contains("threshold") && t.contains("4 passed, 1 failed"), "the look changes only the picture: {t}");
    assert!(std::fs::read_to_string(&junit).unwrap().contains("<failure message="));

    let update = test(dir.path(), &["--update"]);
    assert_eq!(update.status.code(), Some(1), "an update still reports the mismatch");
    assert!(dir.path().join("snapshots/shot/look/picture.snap.new").is_file());
    assert!(dir.path().join("snapshots/shot/look/picture.snap.1.png.new").is_file());
    let accept = test(dir.path(), &["--accept"]);
    assert!(accept.status.success(), "{}", text(&accept));
    assert!(text(&accept).contains("accepted"), "{}", text(&accept));
    assert!(!diff.exists(), "the stale diff picture is gone once it passes");
    assert!(test(dir.path(), &[]).status.success());
}

#[test]
fn a_picture_within_the_tolerance_passes_and_one_past_it_fails() {
    let dir = copy();
    let kept = dir.path().join("snapshots/shot/look/picture.snap.1.png");
    let original = image::open(&kept).unwrap().to_rgba8();
    let nudged = |amount: u8, every: usize| {
        let mut img = original.clone();
        for (k, p) in img.pixels_mut().enumerate() {
            if k % every == 0 {
                p[0] = p[0].saturating_sub(amount);
            }
        }
        img.save(&kept).unwrap();
    };
    // A few pixels a little off: within mean 0.5 and largest 64.
    nudged(40, 50);
    let out = test(dir.path(), &["--node", "look"]);
    assert!(out.status.success(), "{}", text(&out));
    // The same on the command line's stricter tolerance fails.
    let out = test(dir.path(), &["--node", "look", "--max", "10"]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out));
    // Every pixel far off: past the mean.
    nudged(120, 1);
    assert_eq!(test(dir.path(), &["--node", "look"]).status.code(), Some(1));
}

#[test]
fn svgs_compare_by_their_numbers() {
    let dir = copy();
    let kept = dir.path().join("snapshots/shot/look/picture.snap.2.svg");
    let svg = std::fs::read_to_string(&kept).unwrap();
    // Move the first path's first coordinate: by a hundredth (within 0.05 px), then by a pixel.
    let at = svg.find(" d=\"M").unwrap() + 5;
    let end = at + svg[at..].find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap();
    let value: f64 = svg[at..end].parse().unwrap();
    let with = |v: f64| format!("{}{v:.3}{}", &svg[..at], &svg[end..]);
    std::fs::write(&kept, with(value + 0.01)).unwrap();
    let out = test(dir.path(), &["--node", "look"]);
    assert!(out.status.success(), "{}", text(&out));
    std::fs::write(&kept, with(value + 1.0)).unwrap();
    let out = test(dir.path(), &["--node", "look"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out).contains("attribute `d`"), "{}", text(&out));
}

#[test]
fn five_commands_take_an_empty_folder_to_a_tested_pipeline() {
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("studio");
    // 1. regionink init studio
    let out = regionink().current_dir(root.path()).args(["init", "studio"]).output().unwrap();
    assert!(out.status.success(), "{}", text(&out));
    for name in ["shot.ron", "turntable.ron", "looks/ink.ron", ".gitignore"] {
        assert_eq!(std::fs::read(dir.join(name)).unwrap(), std::fs::read(studio().join(name)).unwrap(), "{name}");
    }
    // 2. regionink run shot.ron
    let out = regionink().current_dir(&dir).args(["run", "shot.ron", "--quiet"]).output().unwrap();
    assert!(out.status.success() && dir.join("out/shot.png").is_file(), "{}", text(&out));
    // 3. regionink test --update: nothing to compare yet; the snapshots to review are written.
    assert_eq!(test(&dir, &["--update"]).status.code(), Some(1));
    // 4. regionink test --accept
    assert!(test(&dir, &["--accept"]).status.success());
    // 5. regionink test (what CI runs)
    let out = test(&dir, &[]);
    assert!(out.status.success(), "{}", text(&out));
    // The snapshots match the shipped example's: same graphs, same bytes.
    let snap = |d: &Path| std::fs::read_to_string(d.join("snapshots/shot/threshold.snap")).unwrap();
    assert_eq!(snap(&dir), snap(&studio()));
    // A folder that is not empty is not overwritten.
    let out = regionink().current_dir(root.path()).args(["init", "studio"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}
