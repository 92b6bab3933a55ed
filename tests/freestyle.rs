//! The extract issue's acceptance test: our visible lines against Blender Freestyle's drawings.
//!
//! For every model with a reference in `../shared/freestyle/MODEL/lines.png`, run
//! `graphs/lines.ron` through the `regionink` binary at the references' camera (orbit azimuth
//! 30, elevation 20, fov 40, margin 1.05, 1920 x 1080), read our PNG and Freestyle's and compute
//! exactly what `../shared/tools/linecmp.py` computes: ink = grey < 200 (grey as PIL's
//! `convert("L")`), precision = share of our ink pixels within Euclidean distance 2 of
//! Freestyle's ink, recall = the reverse. Both must be >= 0.9 on every model. Prints the table.
//! Skips with a note when `../shared` is absent (fails under CI).

use std::path::{Path, PathBuf};
use std::process::Command;

use regionink_scene::reference::REFERENCE_MODELS as MODELS;

/// Tolerance in pixels, as `linecmp.py ours ref 2`.
const TOL: i64 = 2;
/// Both shares must reach this.
const MIN_SHARE: f64 = 0.9;

struct Ink {
    width: usize,
    height: usize,
    mask: Vec<bool>,
}

/// Ink pixels of a PNG: PIL's `convert("L")` (ITU-R 601-2 luma, fixed point) below 200.
fn ink(path: &Path) -> Ink {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgba8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mask = img
        .pixels()
        .map(|p| {
            let [r, g, b, _] = p.0.map(u32::from);
            let l = (r * 19595 + g * 38470 + b * 7471 + 0x8000) >> 16;
            l < 200
        })
        .collect();
    Ink { width: w, height: h, mask }
}

/// Share of `a`'s ink pixels with an ink pixel of `b` within Euclidean distance `TOL`.
fn share_within(a: &Ink, b: &Ink) -> f64 {
    let offsets: Vec<(i64, i64)> = (-TOL..=TOL)
        .flat_map(|dy| (-TOL..=TOL).map(move |dx| (dx, dy)))
        .filter(|(dx, dy)| dx * dx + dy * dy <= TOL * TOL)
        .collect();
    let (w, h) = (a.width as i64, a.height as i64);
    let (mut total, mut near) = (0usize, 0usize);
    for y in 0..h {
        for x in 0..w {
            if !a.mask[(y * w + x) as usize] {
                continue;
            }
            total += 1;
            let hit = offsets.iter().any(|&(dx, dy)| {
                let (u, v) = (x + dx, y + dy);
                u >= 0 && v >= 0 && u < w && v < h && b.mask[(v * w + u) as usize]
            });
            near += usize::from(hit);
        }
    }
    if total == 0 { 0.0 } else { near as f64 / total as f64 }
}

/// `../shared`, when its models and Freestyle drawings are there (under CI they must be).
fn shared() -> Option<PathBuf> {
    regionink_scene::reference::models_dir()?;
    Some(regionink_scene::reference::freestyle_dir()?.parent()?.to_path_buf())
}

#[test]
fn visible_lines_match_freestyle_on_every_model() {
    let Some(shared) = shared() else { return };
    let out = tempfile::tempdir().unwrap();
    let graph = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/lines.ron");
    let mut rows = Vec::new();
    for (name, file) in MODELS {
        let ours = out.path().join(format!("{name}.png"));
        let svg = out.path().join(format!("{name}.svg"));
        let status = Command::new(env!("CARGO_BIN_EXE_regionink"))
            .arg("run")
            .arg(&graph)
            .args(["--quiet", "--no-cache"])
            .arg("--set")
            .arg(format!("model.path={}", shared.join("models").join(file).display()))
            .args(["--set", "camera.azimuth=30", "--set", "camera.elevation=20", "--set", "camera.fov=40"])
            .arg("--set")
            .arg(format!("lines_png.path={}", ours.display()))
            .arg("--set")
            .arg(format!("lines_svg.path={}", svg.display()))
            .output()
            .unwrap();
        assert!(status.status.success(), "{name}: {}", String::from_utf8_lossy(&status.stderr));
        let (a, b) = (ink(&ours), ink(&shared.join("freestyle").join(name).join("lines.png")));
        assert_eq!((a.width, a.height), (b.width, b.height), "{name}: size differs");
        rows.push((name, share_within(&a, &b), share_within(&b, &a)));
    }
    println!("{:<20} {:>9} {:>9}", "model", "precision", "recall");
    for (name, p, r) in &rows {
        println!("{name:<20} {p:>9.3} {r:>9.3}");
    }
    let failing: Vec<_> = rows.iter().filter(|(_, p, r)| *p < MIN_SHARE || *r < MIN_SHARE).collect();
    assert!(failing.is_empty(), "below {MIN_SHARE}: {failing:?}");
}
