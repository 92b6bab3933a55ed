//! Graphs over frame ranges, as a user runs them: `--frames A..B`, parameters that are
//! expressions of the frame, `{frame}` paths, the report's `frame` on every node, nodes that do
//! not depend on the frame running once, a shot refused whole before anything is drawn, and a
//! frame's bytes the same however the range was split.

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;

const TURN: &str = r#"(
    version: 1,
    fps: 12,
    frames: "0..3",
    nodes: {
        "scene": (stage: "procedural", params: (seed: 1)),
        "scene_json": (stage: "write_json", inputs: (value: "scene"), params: (path: "out/scene.json")),
        "camera": (
            stage: "camera",
            inputs: (scene: "scene"),
            params: (mode: Orbit, azimuth: Expr("30 + 4 * frame"), elevation: Expr("20 + 12 * time"), width: 320, height: 180),
        ),
        "buffers": (stage: "render_buffers", inputs: (scene: "scene", camera: "camera")),
        "lines": (stage: "extract_lines", inputs: (scene: "scene", camera: "camera", buffers: "buffers")),
        "lines_png": (stage: "write_png", inputs: (image: "lines"), params: (path: "out/lines_{frame:04}.png")),
        "camera_json": (stage: "write_json", inputs: (value: "camera"), params: (path: "out/camera_{frame}.json")),
        "shot": (stage: "write_animation", inputs: (image: "lines"), params: (path: "out/shot.png", scale: 0.5)),
    },
)"#;

fn shot() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("turn.ron");
    std::fs::write(&graph, TURN).unwrap();
    (dir, graph)
}

fn run(graph: &Path, extra: &[&str]) -> (Output, serde_json::Value) {
    let report = graph.with_file_name(format!("report{}.json", extra.join("_").replace(['.', '/'], "")));
    let out = common::regionink()
        .arg("run")
        .arg(graph)
        .args(["--quiet", "--no-cache", "--report"])
        .arg(&report)
        .args(extra)
        .output()
        .unwrap();
    let json = std::fs::read(&report).map(|b| serde_json::from_slice(&b).unwrap()).unwrap_or_default();
    (out, json)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// (frame, status) of every report entry of node `name`.
fn statuses(report: &serde_json::Value, name: &str) -> Vec<(i64, String)> {
    report["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|n| n["name"] == name)
        .map(|n| (n["frame"].as_i64().unwrap(), n["status"].as_str().unwrap().to_string()))
        .collect()
}

#[test]
fn a_range_draws_every_frame_and_runs_what_does_not_change_once() {
    let (dir, graph) = shot();
    let (out, report) = run(&graph, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(report["frames"], serde_json::json!([0, 1, 2]));
    // Every node entry says its frame.
    assert!(report["nodes"].as_array().unwrap().iter().all(|n| n["frame"].is_i64()));
    let once = vec![(0, "ran".to_string()), (1, "cached".into()), (2, "cached".into())];
    assert_eq!(statuses(&report, "scene"), once);
    assert_eq!(statuses(&report, "scene_json"), once);
    let every = vec![(0, "ran".to_string()), (1, "ran".into()), (2, "ran".into())];
    assert_eq!(statuses(&report, "camera"), every);
    assert_eq!(statuses(&report, "lines_png"), every);
    for f in 0..3 {
        assert!(dir.path().join(format!("out/lines_{f:04}.png")).is_file());
    }
    // The expressions took each frame's values: azimuth 30 + 4 f, elevation 20 + 12 f / fps.
    for f in 0..3 {
        let text = std::fs::read_to_string(dir.path().join(format!("out/camera_{f}.json"))).unwrap();
        let camera: serde_json::Value = serde_json::from_str(&text).unwrap();
        let d: Vec<f64> = (0..3).map(|k| -camera["forward"][k].as_f64().unwrap()).collect();
        let elevation = d[1].atan2(d[0].hypot(d[2])).to_degrees();
        assert!((elevation - (20.0 + f as f64)).abs() < 1e-3, "frame {f}: elevation {elevation}");
    }
    // The pictures differ from frame to frame (the camera turns).
    let a = std::fs::read(dir.path().join("out/lines_0000.png")).unwrap();
    let b = std::fs::read(dir.path().join("out/lines_0002.png")).unwrap();
    assert_ne!(a, b);
}

#[test]
fn a_frame_is_the_same_bytes_alone_or_in_its_range() {
    let (dir, graph) = shot();
    let (out, _) = run(&graph, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let in_range = std::fs::read(dir.path().join("out/lines_0002.png")).unwrap();
    std::fs::remove_dir_all(dir.path().join("out")).unwrap();
    let (out, report) = run(&graph, &["--frames", "2"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(report["frames"], serde_json::json!([2]));
    assert_eq!(std::fs::read(dir.path().join("out/lines_0002.png")).unwrap(), in_range);
    assert!(!dir.path().join("out/lines_0000.png").exists(), "only frame 2 is drawn");
    // Split another way: 1..3 then 0..1.
    let (out, _) = run(&graph, &["--frames", "1..3"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(std::fs::read(dir.path().join("out/lines_0002.png")).unwrap(), in_range);
}

#[test]
fn a_shot_that_goes_wrong_at_a_later_frame_is_refused_before_anything_is_drawn() {
    let (dir, graph) = shot();
    let (out, _) = run(&graph, &["--frames", "0..40", "--set", "camera.height=Expr(\"180 - 5 * frame\")"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let e = stderr(&out);
    assert!(e.contains("parameter `height`") && e.contains("at frame 36 it reads `0`"), "{e}");
    assert!(common::files_under(&dir.path().join("out")).is_empty(), "nothing is written");
    // A file written at every frame while its input changes.
    let (out, _) = run(&graph, &["--set", "lines_png.path=out/lines.png"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let e = stderr(&out);
    assert!(e.contains("node `lines_png` writes `out/lines.png` at frame 0 and again at frame 1"), "{e}");
    assert!(e.contains("{frame:04}"), "{e}");
    // Over one frame it is fine.
    let (out, _) = run(&graph, &["--frames", "1", "--set", "lines_png.path=out/lines.png"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(dir.path().join("out/lines.png").is_file());
    // Ranges that hold no frame are command-line mistakes.
    for bad in ["3..3", "2..1", "a..b", "1.5"] {
        let (out, _) = run(&graph, &["--frames", bad]);
        assert_eq!(out.status.code(), Some(2), "--frames {bad}: {}", stderr(&out));
    }
}

#[test]
fn frame_ranges_are_checked_and_listed_by_check() {
    let (_dir, graph) = shot();
    let out = common::regionink().arg("check").arg(&graph).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("frames 0..3"), "{text}");
}

#[test]
fn a_frame_pattern_given_with_set_as_a_bare_word_is_filled_in() {
    let (dir, graph) = shot();
    let (out, _) = run(&graph, &["--frames", "1..3", "--set", "lines_png.path=out/set_{frame:03}.png"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(dir.path().join("out/set_001.png").is_file() && dir.path().join("out/set_002.png").is_file());
}

/// The animation control of an APNG: (frames, plays), and the first frame's delay.
fn apng_control(bytes: &[u8]) -> ((u32, u32), (u16, u16)) {
    let at = |tag: &[u8]| bytes.windows(4).position(|w| w == tag).expect("chunk") + 4;
    let u32_at = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    let u16_at = |i: usize| u16::from_be_bytes(bytes[i..i + 2].try_into().unwrap());
    let (actl, fctl) = (at(b"acTL"), at(b"fcTL"));
    ((u32_at(actl), u32_at(actl + 4)), (u16_at(fctl + 20), u16_at(fctl + 22)))
}

#[test]
fn write_animation_gathers_every_frame_into_one_file() {
    let (dir, graph) = shot();
    let (out, report) = run(&graph, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let bytes = std::fs::read(dir.path().join("out/shot.png")).unwrap();
    // Three frames, looping forever, 1/12 s each (the graph's fps).
    assert_eq!(apng_control(&bytes), ((3, 0), (1, 12)));
    let entries = statuses(&report, "shot");
    assert_eq!(entries, vec![(0, "ran".to_string())], "written once, after the last frame");
    let entry = report["nodes"].as_array().unwrap().iter().find(|n| n["name"] == "shot").unwrap();
    assert_eq!(entry["summary"]["frames"], 3);
    // Half size: 160 x 90.
    let ihdr = bytes.windows(4).position(|w| w == b"IHDR").unwrap() + 4;
    assert_eq!(&bytes[ihdr..ihdr + 8], &[0, 0, 0, 160, 0, 0, 0, 90]);
    // The same bytes again.
    let (out, _) = run(&graph, &[]);
    assert!(out.status.success());
    assert_eq!(std::fs::read(dir.path().join("out/shot.png")).unwrap(), bytes);
    // One frame: a one-frame animation.
    let (out, _) = run(&graph, &["--frames", "2"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(apng_control(&std::fs::read(dir.path().join("out/shot.png")).unwrap()).0, (1, 0));
}

#[test]
fn flicker_compares_a_shots_kept_lines_with_its_extracted_lines() {
    let (dir, graph) = shot();
    let (out, _) = run(&graph, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let lines = dir.path().join("out/lines_{frame:04}.png");
    let flicker = |kept: &Path, frames: &str| {
        common::regionink()
            .args(["flicker", "--json", "--frames", frames, "--lines"])
            .arg(&lines)
            .arg("--kept")
            .arg(kept)
            .output()
            .unwrap()
    };
    // The same pictures as kept lines: no flicker of their own, ratio 1.
    let out = flicker(&lines, "0..3");
    assert!(out.status.success(), "{}", stderr(&out));
    let o: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(o["lines_change"].as_array().unwrap().len(), 2);
    assert!(o["lines_mean"].as_f64().unwrap() > 0.0, "the camera turns 4 degrees a frame: {o}");
    assert!((o["ratio"].as_f64().unwrap() - 1.0).abs() < 1e-12, "{o}");
    // Kept lines that stand still while the model turns: their change is 0, below the lines'.
    let still = dir.path().join("still_{frame}.png");
    for f in 0..3 {
        std::fs::copy(dir.path().join("out/lines_0000.png"), dir.path().join(format!("still_{f}.png"))).unwrap();
    }
    let o: serde_json::Value = serde_json::from_slice(&flicker(&still, "0..3").stdout).unwrap();
    assert_eq!(o["kept_mean"].as_f64().unwrap(), 0.0);
    assert!(o["ratio"].as_f64().unwrap() < 1.0);
    // One frame, a missing frame, a pattern without {frame}: errors, exit 2.
    assert_eq!(flicker(&lines, "1").status.code(), Some(2));
    let missing = flicker(&lines, "0..4");
    assert_eq!(missing.status.code(), Some(2));
    assert!(stderr(&missing).contains("lines_0003.png"), "{}", stderr(&missing));
    assert_eq!(flicker(&dir.path().join("out/lines_0000.png"), "0..3").status.code(), Some(2));
}

/// A simplified shot kept coherent by keyframes (`prefilter.keyframe_stride`,
/// `optimize.keyframe_stride`).
const COHERENT: &str = r#"(
    version: 1,
    frames: "0..5",
    nodes: {
        "scene": (stage: "procedural", params: (seed: 3)),
        "camera": (
            stage: "camera",
            inputs: (scene: "scene"),
            params: (mode: Orbit, azimuth: Expr("30 + 0.5 * frame"), elevation: 20.0, width: 320, height: 200),
        ),
        "buffers": (stage: "render_buffers", inputs: (scene: "scene", camera: "camera")),
        "lines": (stage: "extract_lines", inputs: (scene: "scene", camera: "camera", buffers: "buffers")),
        "planar_map": (stage: "planar_map", inputs: (lines: "lines", buffers: "buffers")),
        "prefilter": (
            stage: "prefilter",
            inputs: (map: "planar_map", buffers: "buffers", lines: "lines"),
            params: (alpha: 12.0, keyframe_stride: 2),
        ),
        "optimize": (
            stage: "optimize",
            inputs: (map: "prefilter", lines: "lines"),
            params: (rounds: 12, steps: 2, keyframe_stride: 2),
        ),
        "threshold": (stage: "threshold", inputs: (map: "prefilter", priorities: "optimize", buffers: "buffers")),
        "after_lines": (stage: "simplified_image", inputs: (simplified: "threshold"), params: (picture: Lines)),
        "after_png": (stage: "write_png", inputs: (image: "after_lines"), params: (path: "out/after_{frame:04}.png")),
        "priorities": (stage: "write_json", inputs: (value: "optimize"), params: (path: "out/priorities_{frame}.json")),
    },
)"#;

fn coherent_shot(text: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("coherent.ron");
    std::fs::write(&graph, text).unwrap();
    (dir, graph)
}

/// Keyframes are frames of the shot (0, 2, 4, chained from frame 0), whatever range a process
/// draws: frame 3 drawn alone evaluates them too and gives the bytes it gives in the whole shot,
/// and its priorities carry the decisions its keyframes handed over.
#[test]
fn a_coherent_frame_reads_the_shots_keyframes_and_is_the_same_bytes_however_the_shot_is_split() {
    let (dir, graph) = coherent_shot(COHERENT);
    let (out, report) = run(&graph, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let whole: Vec<Vec<u8>> =
        (0..5).map(|f| std::fs::read(dir.path().join(format!("out/after_{f:04}.png"))).unwrap()).collect();
    // Each keyframe is optimized once in the whole shot.
    let optimized: Vec<i64> = statuses(&report, "optimize").into_iter().filter(|s| s.1 == "ran").map(|s| s.0).collect();
    assert_eq!(optimized, vec![0, 1, 2, 3, 4]);
    let priorities = |f: i64| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.path().join(format!("out/priorities_{f}.json"))).unwrap())
            .unwrap()
    };
    assert_eq!(priorities(0)["prior"], serde_json::json!([]), "frame 0 is optimized alone");
    let prior = priorities(3)["prior"].as_array().unwrap().clone();
    assert_eq!(prior.len(), priorities(3)["z"].as_array().unwrap().len());
    assert!(prior.iter().any(|p| p.is_number()), "frame 3 takes priors from frames 2 and 4");
    // Keyframes 2 and 4 keep what the one before drew, frames 1 and 3 what theirs drew.
    for f in 1..5 {
        let p = priorities(f);
        let (z, prior) = (p["z"].as_array().unwrap(), p["prior"].as_array().unwrap());
        let held = z.iter().zip(prior).filter(|(_, prior)| prior.is_number()).count();
        assert!(held > 0, "frame {f} holds nothing");
        for (i, (z, prior)) in z.iter().zip(prior).enumerate() {
            if prior.is_number() {
                assert_eq!(z.as_f64(), prior.as_f64(), "frame {f}, priority {i}");
            }
        }
    }

    std::fs::remove_dir_all(dir.path().join("out")).unwrap();
    let (out, report) = run(&graph, &["--frames", "3"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let mut evaluated: Vec<i64> = statuses(&report, "optimize").into_iter().map(|s| s.0).collect();
    evaluated.sort_unstable();
    assert_eq!(evaluated, vec![0, 2, 3, 4], "frame 3 reads keyframes 2 and 4; 2 and 4 read the chain to 0");
    assert_eq!(std::fs::read(dir.path().join("out/after_0003.png")).unwrap(), whole[3]);
    assert!(!dir.path().join("out/after_0002.png").exists(), "a keyframe outside the range is not drawn");
    let (out, _) = run(&graph, &["--frames", "1..3"]);
    assert!(out.status.success(), "{}", stderr(&out));
    for f in 1..3 {
        assert_eq!(std::fs::read(dir.path().join(format!("out/after_{f:04}.png"))).unwrap(), whole[f]);
    }
}

/// A keyframe evaluated early (frame 1 reads keyframe 4) is not evaluated again when the range
/// reaches it, even with no disk cache: its results stay in memory until then.
#[test]
fn a_keyframe_met_again_in_the_range_is_not_evaluated_twice() {
    let text =
        COHERENT.replace(r#"frames: "0..5""#, r#"frames: "0..6""#).replace("keyframe_stride: 2", "keyframe_stride: 4");
    assert!(text.contains("keyframe_stride: 4") && text.contains(r#""0..6""#));
    let (_dir, graph) = coherent_shot(&text);
    let (out, report) = run(&graph, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    for node in ["optimize", "buffers", "prefilter"] {
        let mut ran: Vec<i64> = statuses(&report, node).into_iter().filter(|s| s.1 == "ran").map(|s| s.0).collect();
        ran.sort_unstable();
        assert_eq!(ran, vec![0, 1, 2, 3, 4, 5, 8], "`{node}`: frame 5 reads keyframes 4 and 8");
    }
}

/// Coherence matches curves through the lines they lie on: without the `lines` input the frames
/// between keyframes fail, naming the parameter, and nothing is drawn for them.
#[test]
fn coherence_without_the_lines_input_fails_naming_the_parameter() {
    let text = COHERENT.replace(r#"inputs: (map: "prefilter", lines: "lines")"#, r#"inputs: (map: "prefilter")"#);
    let (dir, graph) = coherent_shot(&text);
    let (out, _) = run(&graph, &["--frames", "0..2"]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(err.contains("keyframe_stride") && err.contains("`lines`"), "{err}");
    assert!(dir.path().join("out/after_0000.png").is_file(), "frame 0 needs no keyframe");
    assert!(!dir.path().join("out/after_0001.png").exists());
    // The prefilter's coherence likewise.
    let text = COHERENT.replace(
        r#"inputs: (map: "planar_map", buffers: "buffers", lines: "lines")"#,
        r#"inputs: (map: "planar_map", buffers: "buffers")"#,
    );
    assert_ne!(text, COHERENT);
    let (_dir, graph) = coherent_shot(&text);
    let (out, _) = run(&graph, &["--frames", "0..2"]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(err.contains("prefilter") && err.contains("keyframe_stride") && err.contains("`lines`"), "{err}");
}

/// The coherent shot with its regions coloured by surface patch, and their picture per frame.
fn patch_coloured_shot() -> String {
    let text = COHERENT
        .replace(
            r#""threshold": (stage: "threshold", inputs: (map: "prefilter", priorities: "optimize", buffers: "buffers")),"#,
            r#""threshold": (
            stage: "threshold",
            inputs: (map: "prefilter", priorities: "optimize", buffers: "buffers", lines: "lines"),
            params: (colours: ByPatch),
        ),
        "regions": (stage: "simplified_image", inputs: (simplified: "threshold"), params: (picture: Regions)),
        "regions_png": (stage: "write_png", inputs: (image: "regions"), params: (path: "out/regions_{frame:04}.png")),"#,
        );
    assert!(text.contains("ByPatch"));
    text
}

/// Pixels per fill colour of a frame's regions picture.
fn fill_areas(path: &Path) -> std::collections::BTreeMap<[u8; 3], u32> {
    let picture = image::open(path).unwrap().to_rgb8();
    let mut areas = std::collections::BTreeMap::new();
    for p in picture.pixels() {
        *areas.entry(p.0).or_insert(0) += 1;
    }
    areas
}

/// A region keeps its fill colour while the camera turns: the regions over 1 % of the picture,
/// the background's included, keep their colours and about their areas at every frame of the
/// shot, and by the project's own measure no fill changes colour. (A region of a few dozen
/// pixels may still grow or shrink with a line the frames between keyframes decide otherwise.)
#[test]
fn regions_coloured_by_patch_keep_their_colours_from_frame_to_frame() {
    let (dir, graph) = coherent_shot(&patch_coloured_shot());
    let (out, _) = run(&graph, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let frames: Vec<_> = (0..5).map(|f| fill_areas(&dir.path().join(format!("out/regions_{f:04}.png")))).collect();
    let large = |f: usize| frames[f].iter().filter(|&(_, &area)| area >= 640).map(|(c, _)| *c).collect::<Vec<_>>();
    assert!(large(0).len() >= 3, "the background, the base and more: {:?}", frames[0]);
    for f in 1..5 {
        assert_eq!(large(f), large(f - 1), "frame {f}");
        for colour in large(f) {
            let (before, area) = (f64::from(frames[f - 1][&colour]), f64::from(frames[f][&colour]));
            assert!((area - before).abs() < 0.15 * before, "frame {f}: {colour:?} {before} -> {area}");
        }
    }
    // The project's own measure says the same: no fill changes colour.
    let out = common::regionink()
        .args(["flicker", "--json", "--frames", "0..5", "--min-fill-area", "50", "--fills"])
        .arg(dir.path().join("out/regions_{frame:04}.png"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let o: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(o["fill_change"].as_array().unwrap().len(), 4, "{o}");
    assert_eq!(o["fill_mean"].as_f64(), Some(0.0), "{o}");
    assert!(o.get("ratio").is_none(), "no lines given: {o}");
}

/// Patch colours need the lines the map was built from: without them the frame fails, naming
/// the parameter.
#[test]
fn colours_by_patch_without_the_lines_input_fail_naming_the_parameter() {
    let text = patch_coloured_shot().replace(r#"buffers: "buffers", lines: "lines"),"#, r#"buffers: "buffers"),"#);
    let (_dir, graph) = coherent_shot(&text);
    let (out, _) = run(&graph, &["--frames", "0"]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(err.contains("colours") && err.contains("`lines`"), "{err}");
}

/// The skinned walk (graphs/animation.ron, the Fox of ../shared/models): the body keeps its fill
/// colour while the legs bend its folds past the crease angle and back (patches are found on
/// the rest pose). Needs ../shared/models/Fox.
#[test]
fn the_walking_fox_keeps_its_fill_colours() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let fox = repo.join("../shared/models/Fox/Fox.glb");
    if common::skip("walking fox", (!fox.is_file()).then(|| format!("{} is missing", fox.display()))) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = |name: &str| format!("{}", dir.path().join(name).display());
    let sets = [
        format!("styled.png={}", out("styled_{frame:04}.png")),
        format!("styled.svg={}", out("styled_{frame:04}.svg")),
        format!("shot.path={}", out("shot.png")),
        format!("lines_png.path={}", out("lines_{frame:04}.png")),
        format!("after_lines_png.path={}", out("after_lines_{frame:04}.png")),
    ];
    let mut args: Vec<&str> = vec!["--frames", "0..3"];
    for s in &sets {
        args.extend(["--set", s]);
    }
    let run_out = common::regionink()
        .arg("run")
        .arg(repo.join("graphs/animation.ron"))
        .args(["--quiet", "--no-cache"])
        .args(&args)
        .output()
        .unwrap();
    assert!(run_out.status.success(), "{}", stderr(&run_out));
    let measured = common::regionink()
        .args(["flicker", "--json", "--frames", "0..3", "--fills"])
        .arg(out("styled_{frame:04}.png"))
        .output()
        .unwrap();
    assert!(measured.status.success(), "{}", stderr(&measured));
    let o: serde_json::Value = serde_json::from_slice(&measured.stdout).unwrap();
    let changes: Vec<f64> = o["fill_change"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(changes.iter().all(|&c| c < 0.02), "share of the fills' area changing colour per pair: {changes:?}");
}
