//! Issue 21's interop bar: a drawing from another tool is simplified like our own lines.
//!
//! Per model of `../shared/freestyle/`: `graphs/depth_pass.ron` renders the model's buffers
//! for Freestyle's camera (orbit azimuth 30, elevation 20, fov 40, margin 1.05, 1920 x 1080)
//! and writes them with `write_exr`; `graphs/freestyle_svg.ron` loads Blender's own SVG
//! (`lines.svg`) with `load_svg`, that EXR with `load_exr`, and runs planar map, prefilter,
//! optimization, thresholding and stylization; `graphs/simplify.ron` runs the same stages on the
//! lines `extract_lines` finds for the same model and camera. Both runs report the curve and
//! region counts of the planar map, after prefilter and after threshold.
//!
//! **Same kind of reduction** ([`same_kind_of_reduction`]): thresholding removes curves from
//! the SVG's prefiltered map exactly when it removes some from the extracted lines' map, and the
//! share of the prefiltered curves it keeps on the SVG is within a factor [`MAX_KEPT_RATIO`] of
//! the share it keeps on the extracted lines. The two drawings differ (Freestyle chains its
//! strokes, leaves gaps at junctions and draws fewer crease fragments, so the counts differ),
//! but the optimization must remove a like share of them. On [`TEST_MODELS`], drawings with
//! something to remove, both must strictly lose curves. (Regions need not: the Duck's three,
//! outline and eye, all stay.) The loaded SVG is also checked against Freestyle's own
//! `strokes.json` (same strokes, same points to the SVG's 1e-3 px) and against the depth pass
//! (its vertices lie on the rendered objects: the camera is the same).
//!
//! The test runs [`TEST_MODELS`] at the graphs' own settings (about a minute in the debug
//! profile); `cargo test --test freestyle_interop -- --ignored --nocapture` runs every model and
//! prints the table BENCHMARKS.md shows ("Interop: Freestyle SVG"). Skips with a note when
//! `../shared` is absent (fails under CI).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use regionink_scene::reference::REFERENCE_MODELS;

/// The models the always-run test covers: one object with few regions, an animal of many
/// parts, several objects behind glass.
const TEST_MODELS: [&str; 3] = ["Duck", "Fox", "GlassBrokenWindow"];
/// The SVG's kept share of curves must be within this factor of the extracted lines'.
const MAX_KEPT_RATIO: f64 = 1.5;

/// Curve and region counts of one run.
#[derive(Clone, Copy, Debug)]
struct Counts {
    planar: (u64, u64),
    prefilter: (u64, u64),
    threshold: (u64, u64),
}

impl Counts {
    fn of(report: &serde_json::Value) -> Self {
        let pair = |node: &str| {
            let nodes = report["nodes"].as_array().unwrap();
            let s =
                &nodes.iter().find(|n| n["name"] == node).unwrap_or_else(|| panic!("{node} in the report"))["summary"];
            let count = |k: &str| s[k].as_u64().unwrap_or_else(|| panic!("{node}.{k} in {s}"));
            (count("curves"), count("regions"))
        };
        Self { planar: pair("planar_map"), prefilter: pair("prefilter"), threshold: pair("threshold") }
    }

    /// Share of the prefiltered curves thresholding keeps.
    fn kept_curves(&self) -> f64 {
        self.threshold.0 as f64 / self.prefilter.0 as f64
    }

    fn kept_regions(&self) -> f64 {
        self.threshold.1 as f64 / self.prefilter.1 as f64
    }

    /// The table's cells after the model and the drawing.
    fn row(&self) -> String {
        let (p, f, t) = (self.planar, self.prefilter, self.threshold);
        format!(
            "{} / {} | {} / {} | {} / {} | {:.2} | {:.2}",
            p.0,
            p.1,
            f.0,
            f.1,
            t.0,
            t.1,
            self.kept_curves(),
            self.kept_regions()
        )
    }
}

/// `../shared`, when its models and Freestyle drawings are there (under CI they must be).
fn shared() -> Option<PathBuf> {
    regionink_scene::reference::models_dir()?;
    Some(regionink_scene::reference::freestyle_dir()?.parent()?.to_path_buf())
}

/// Runs a shipped graph copied into `dir` (so its `out/` lands there) with `--set`s, and
/// returns its report.
fn run(dir: &Path, graph: &str, sets: &[String]) -> serde_json::Value {
    let copy = dir.join(graph);
    std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs").join(graph), &copy).unwrap();
    let report = dir.join(format!("{graph}.report.json"));
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_regionink"));
    cmd.arg("run").arg(&copy).args(["--quiet", "--no-cache"]);
    cmd.arg("--report").arg(&report);
    for set in sets {
        cmd.arg("--set").arg(set);
    }
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "{graph} {sets:?}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&std::fs::read(report).unwrap()).unwrap()
}

/// One model: (SVG counts, extracted counts), after checking the loaded SVG.
fn model(shared: &Path, out: &Path, name: &str) -> (Counts, Counts) {
    let file = REFERENCE_MODELS.iter().find(|(n, _)| *n == name).unwrap().1;
    let dir = out.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let model = format!("model.path={}", shared.join("models").join(file).display());
    let svg = shared.join("freestyle").join(name).join("lines.svg");
    run(&dir, "depth_pass.ron", std::slice::from_ref(&model));
    let from_svg = run(&dir, "freestyle_svg.ron", &[format!("svg.path={}", svg.display())]);
    check_loaded_svg(shared, name, &from_svg);
    let extracted = run(&dir, "simplify.ron", &[model]);
    for picture in ["styled.png", "regions-after.png", "lines-after.png"] {
        assert!(dir.join("out/freestyle_svg").join(picture).is_file(), "{name}: {picture}");
    }
    (Counts::of(&from_svg), Counts::of(&extracted))
}

/// The loaded SVG is Freestyle's strokes (same count and points as `strokes.json`), and its
/// vertices lie on the depth pass's objects (the camera is the same).
fn check_loaded_svg(shared: &Path, name: &str, report: &serde_json::Value) {
    let strokes: serde_json::Value =
        serde_json::from_slice(&std::fs::read(shared.join("freestyle").join(name).join("strokes.json")).unwrap())
            .unwrap();
    let strokes = strokes["strokes"].as_array().unwrap();
    // The SVG as `load_svg` reads it: Freestyle's strokes, in order, point for point (the SVG
    // keeps 3 decimals of strokes.json's 4).
    let svg = std::fs::read(shared.join("freestyle").join(name).join("lines.svg")).unwrap();
    let params = regionink_io::LoadSvgParams { path: "lines.svg".into(), ..Default::default() };
    let lines = regionink_io::load_svg::parse_svg_lines(&svg, &params).unwrap();
    assert_eq!((lines.width, lines.height), (1920, 1080), "{name}");
    assert_eq!(lines.polylines.len(), strokes.len(), "{name}: one polyline per stroke");
    for (k, (polyline, stroke)) in lines.polylines.iter().zip(strokes).enumerate() {
        let points = stroke["points"].as_array().unwrap();
        assert_eq!(polyline.vertices.len(), points.len(), "{name} stroke {k}");
        for (v, p) in polyline.vertices.iter().zip(points) {
            let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
            assert!(
                (v.pos.x - x).abs() <= 6e-4 && (v.pos.y - y).abs() <= 6e-4,
                "{name} stroke {k}: {} vs {x}, {y}",
                v.pos
            );
        }
    }
    let nodes = report["nodes"].as_array().unwrap();
    let node = |n: &str| nodes.iter().find(|x| x["name"] == n).unwrap();
    let vertices = node("svg")["summary"]["vertices"].as_u64().unwrap();
    assert_eq!(vertices, lines.vertex_count() as u64, "{name}: the graph loads the same lines");
    // Vertices with no object within 1.5 px are counted in a warning; few may miss (a
    // silhouette 1 px off where Blender's and our rasterization differ).
    let warnings = node("svg")["warnings"].as_array().map(Vec::as_slice).unwrap_or(&[]);
    for w in warnings {
        let text = w.as_str().unwrap_or_default();
        let missed: u64 =
            text.split(": ").nth(1).and_then(|t| t.split(' ').next()).and_then(|n| n.parse().ok()).unwrap_or(0);
        assert!(missed * 50 <= vertices, "{name}: more than 2% of the SVG's vertices off the objects: {text}");
    }
}

/// The rows as the Markdown table of BENCHMARKS.md: curves / regions of the planar map, after
/// prefilter and after threshold, and the shares of the prefiltered curves and regions kept.
fn table(rows: &[(String, Counts, Counts)]) -> String {
    let mut t = String::from(
        "| model | lines | planar map c / r | prefilter c / r | threshold c / r | kept curves | kept regions |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for (name, svg, ext) in rows {
        t += &format!("| {name} | Freestyle SVG | {} |\n", svg.row());
        t += &format!("| | extracted | {} |\n", ext.row());
    }
    t
}

/// Whether thresholding removed curves.
fn reduces(c: &Counts) -> bool {
    c.threshold.0 < c.prefilter.0
}

/// What the bar asserts for one model (see the module doc).
fn same_kind_of_reduction(name: &str, svg: &Counts, ext: &Counts) -> Result<(), String> {
    if reduces(svg) != reduces(ext) {
        return Err(format!(
            "{name}: thresholding removes curves from {} only: svg {svg:?}, extracted {ext:?}",
            if reduces(svg) { "the svg" } else { "the extracted lines" }
        ));
    }
    let ratio = svg.kept_curves().max(ext.kept_curves()) / svg.kept_curves().min(ext.kept_curves());
    if ratio.is_nan() || ratio > MAX_KEPT_RATIO {
        return Err(format!(
            "{name}: kept shares of curves {:.3} (svg) and {:.3} (extracted) differ by {ratio:.2}x, more than {MAX_KEPT_RATIO}x",
            svg.kept_curves(),
            ext.kept_curves()
        ));
    }
    Ok(())
}

#[test]
fn a_freestyle_svg_is_reduced_like_the_extracted_lines_of_the_same_view() {
    let Some(shared) = shared() else { return };
    let out = tempfile::tempdir().unwrap();
    let start = Instant::now();
    let mut rows = Vec::new();
    for name in TEST_MODELS {
        let (svg, ext) = model(&shared, out.path(), name);
        rows.push((name.to_string(), svg, ext));
    }
    println!("{}({:.0} s)", table(&rows), start.elapsed().as_secs_f64());
    let mut failures: Vec<String> = rows.iter().filter_map(|(n, s, e)| same_kind_of_reduction(n, s, e).err()).collect();
    for (name, svg, ext) in &rows {
        if !(reduces(svg) && reduces(ext)) {
            failures.push(format!("{name}: a drawing with curves to remove is not reduced: {svg:?} {ext:?}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_bar_fails_on_a_reduction_of_another_kind() {
    let c = |prefilter: u64, threshold: u64| Counts {
        planar: (prefilter + 10, 50),
        prefilter: (prefilter, 40),
        threshold: (threshold, 10),
    };
    assert!(same_kind_of_reduction("m", &c(100, 30), &c(200, 50)).is_ok());
    assert!(same_kind_of_reduction("m", &c(100, 100), &c(200, 200)).is_ok(), "neither reduces: alike");
    assert!(same_kind_of_reduction("m", &c(100, 90), &c(200, 50)).unwrap_err().contains("differ by 3.60x"));
    let err = same_kind_of_reduction("m", &c(100, 100), &c(200, 50)).unwrap_err();
    assert!(err.contains("removes curves from the extracted lines only"), "{err}");
}

/// Every model at the graphs' own settings: the BENCHMARKS.md table.
#[test]
#[ignore = "every reference model, about two minutes: cargo test --test freestyle_interop -- --ignored --nocapture"]
fn report_every_freestyle_model() {
    let Some(shared) = shared() else { return };
    let out = tempfile::tempdir().unwrap();
    let mut rows = Vec::new();
    for (name, _) in REFERENCE_MODELS {
        let start = Instant::now();
        let (svg, ext) = model(&shared, out.path(), name);
        println!("{name}: {:.0} s", start.elapsed().as_secs_f64());
        rows.push((name.to_string(), svg, ext));
    }
    println!("{}", table(&rows));
    for (n, s, e) in &rows {
        println!("{n}: {}", same_kind_of_reduction(n, s, e).map_or_else(|e| e, |()| "same kind".into()));
    }
}
