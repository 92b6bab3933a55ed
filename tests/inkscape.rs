//! The composite's SVG as Inkscape and resvg see it, in both stroke modes (`svg_strokes:
//! Outlines` and `CentreLines`), on the procedural scene run by the `regionink` binary: Inkscape
//! (Debian's `inkscape`, which `.ci/run` installs; `INKSCAPE` names another) finds exactly three
//! layers, paper, fills and strokes, and every region and stroke id; resvg renders the SVG at the
//! PNG's size to the PNG the same node wrote, and an SVG missing its strokes, with strokes twice
//! as wide or moved by a pixel does not.
//!
//! Without an Inkscape the Inkscape test says so and passes, except under CI (`CI` set), where
//! that is a failure: CI must run it. The resvg comparisons need nothing installed.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use common::regionink;

/// A small drawing whose strokes have a varying width profile (taper), sketchy overdraw passes
/// (`-pass-K` ids) and opacity, composited at scale 2 twice: once per stroke mode.
const GRAPH: &str = r#"(
    version: 1,
    nodes: {
        "scene": (stage: "procedural", params: (seed: 1)),
        "camera": (stage: "camera", inputs: (scene: "scene"), params: (mode: Orbit, azimuth: 30.0, elevation: 20.0, fov: 40.0, width: 480, height: 270)),
        "buffers": (stage: "render_buffers", inputs: (scene: "scene", camera: "camera"), params: (depth_scale: 2.0)),
        "lines": (stage: "extract_lines", inputs: (scene: "scene", camera: "camera", buffers: "buffers")),
        "planar_map": (stage: "planar_map", inputs: (lines: "lines", buffers: "buffers")),
        "prefilter": (stage: "prefilter", inputs: (map: "planar_map", buffers: "buffers"), params: (alpha: 12.0)),
        "optimize": (stage: "optimize", inputs: (map: "prefilter"), params: (rounds: 20)),
        "threshold": (stage: "threshold", inputs: (map: "prefilter", priorities: "optimize", buffers: "buffers")),
        "style": (
            stage: "stylize",
            inputs: (drawing: "threshold"),
            params: (
                strokes: [Smooth(radius: 2.0), Width(2.5), Taper(length: 16.0, min: 0.35), Sketchy(passes: 2, jitter: 1.0, overshoot: 4.0, seed: 1), Colour((28, 28, 32)), Opacity(0.9)],
                regions: Transferred,
            ),
        ),
        "outlines": (stage: "composite", inputs: (styled: "style"), params: (scale: 2.0, png: "out/outlines.png", svg: "out/outlines.svg")),
        "centre_lines": (stage: "composite", inputs: (styled: "style"), params: (scale: 2.0, png: "out/centre_lines.png", svg: "out/centre_lines.svg", svg_strokes: CentreLines)),
    },
)"#;

/// The two modes: the composite node, and the largest channel mean (0-255) its SVG may differ
/// from its PNG by. Outlines are the PNG's own polygons: only anti-aliasing differs. A centre
/// line has one width where the PNG's outline follows a tapered profile, so it is looser; both
/// are less than half what a missing layer, a doubled or halved width or a one-pixel shift
/// (half a pixel for outlines) gives (see [`a_wrong_svg_does_not_match_the_png`]).
const MODES: [(&str, f64); 2] = [("outlines", 0.1), ("centre_lines", 0.7)];

struct Run {
    dir: tempfile::TempDir,
    /// The `style` node's summary in the run's report.
    fills: usize,
    strokes: usize,
}

/// The graph run once for every test here.
fn run() -> &'static Run {
    static RUN: OnceLock<Run> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("g.ron"), GRAPH).unwrap();
        let out = regionink()
            .current_dir(dir.path())
            .args(["run", "g.ron", "--quiet", "--report", "r.json"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join("r.json")).unwrap()).unwrap();
        let style = report["nodes"].as_array().unwrap().iter().find(|n| n["name"] == "style").unwrap();
        let count = |k: &str| style["summary"][k].as_u64().unwrap() as usize;
        let (fills, strokes) = (count("fills"), count("strokes"));
        assert!(fills > 10 && strokes > 20 && style["summary"]["passes"] == 2, "{style}");
        Run { dir, fills, strokes }
    })
}

impl Run {
    fn svg(&self, mode: &str) -> String {
        std::fs::read_to_string(self.dir.path().join(format!("out/{mode}.svg"))).unwrap()
    }
    fn png(&self, mode: &str) -> image::RgbaImage {
        image::open(self.dir.path().join(format!("out/{mode}.png"))).unwrap().to_rgba8()
    }
}

/// Every element id of `doc` under the layer with `label`, in order.
fn ids_in_layer(doc: &str, label: &str) -> Vec<String> {
    let tree = roxmltree::Document::parse(doc).unwrap();
    let ns = "http://www.inkscape.org/namespaces/inkscape";
    let layers: Vec<_> = tree.root_element().children().filter(|n| n.is_element()).collect();
    let layer = layers
        .iter()
        .find(|n| n.attribute((ns, "label")) == Some(label))
        .unwrap_or_else(|| panic!("no layer labelled {label}"));
    assert_eq!(layer.attribute((ns, "groupmode")), Some("layer"));
    assert_eq!(layer.attribute("id"), Some(format!("layer-{label}").as_str()));
    layer.descendants().skip(1).filter_map(|n| n.attribute("id")).map(str::to_string).collect()
}

fn inkscape() -> Option<PathBuf> {
    let named = std::env::var_os("INKSCAPE").map(PathBuf::from);
    let found = named.into_iter().chain(["/usr/bin/inkscape", "/usr/local/bin/inkscape"].map(PathBuf::from));
    found.into_iter().find(|p| Command::new(p).arg("--version").output().is_ok_and(|o| o.status.success()))
}

/// What Inkscape finds in `svg`: every object id (`--query-all`, the root's first) and the ids of
/// the groups it takes as layers (the `select-all:layers` action, then `select-list`).
fn inkscape_sees(inkscape: &Path, svg: &Path) -> (Vec<String>, Vec<String>) {
    // Inkscape writes preferences and caches under HOME: a fresh one, not the user's.
    let home = tempfile::tempdir().unwrap();
    let out = Command::new(inkscape)
        .env("HOME", home.path())
        .env("XDG_CONFIG_HOME", home.path().join("config"))
        .env("XDG_CACHE_HOME", home.path().join("cache"))
        .env("XDG_DATA_HOME", home.path().join("data"))
        .env_remove("DISPLAY")
        .arg("--query-all")
        .arg("--actions=select-all:layers;select-list")
        .arg(svg)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "inkscape failed: {stdout}{}", String::from_utf8_lossy(&out.stderr));
    let (mut objects, mut layers) = (Vec::new(), Vec::new());
    for line in stdout.lines() {
        // `id,x,y,width,height` from --query-all; `id cloned: false ref: ...` from select-list.
        if let Some((id, _)) = line.split_once(" cloned: ") {
            layers.push(id.to_string());
        } else if let Some((id, rest)) = line.split_once(',')
            && rest.split(',').count() == 4
        {
            objects.push(id.to_string());
        }
    }
    (objects, layers)
}

#[test]
fn inkscape_sees_three_layers_and_every_region_and_stroke_id() {
    let inkscape = inkscape();
    let why = "no Inkscape found (install Debian's inkscape, or set INKSCAPE)";
    if common::skip("Inkscape", inkscape.is_none().then(|| why.to_string())) {
        return;
    }
    let inkscape = inkscape.unwrap();
    let run = run();
    let mut every_mode = Vec::new();
    for (mode, _) in MODES {
        let doc = run.svg(mode);
        // What the file says: one paper, a path per region and per stroke, each in its layer.
        assert_eq!(ids_in_layer(&doc, "paper"), ["paper"], "{mode}");
        let regions = ids_in_layer(&doc, "fills");
        let strokes = ids_in_layer(&doc, "strokes");
        assert_eq!(regions.len(), run.fills, "{mode}");
        assert_eq!(strokes.len(), run.strokes, "{mode}");
        assert!(regions.iter().all(|id| id.starts_with("region-")), "{mode}: {regions:?}");
        assert!(strokes.iter().all(|id| id.starts_with("curves-")), "{mode}: {strokes:?}");
        assert!(strokes.iter().any(|id| id.ends_with("-pass-1")), "{mode}: sketchy passes keep their ids");
        let unique: BTreeSet<&String> = regions.iter().chain(&strokes).collect();
        assert_eq!(unique.len(), regions.len() + strokes.len(), "{mode}: ids are unique");

        // What Inkscape sees.
        let (objects, layers) = inkscape_sees(&inkscape, &run.dir.path().join(format!("out/{mode}.svg")));
        println!(
            "{mode}: Inkscape lists {} objects (root {:?}); layers {layers:?}; {} regions, {} strokes, first {:?}, last {:?}",
            objects.len(),
            objects.first(),
            regions.len(),
            strokes.len(),
            strokes.first(),
            strokes.last()
        );
        assert_eq!(layers, ["layer-paper", "layer-fills", "layer-strokes"], "{mode}");
        let mut expected = vec!["layer-paper".to_string(), "paper".into(), "layer-fills".into()];
        expected.extend(regions.iter().cloned());
        expected.push("layer-strokes".into());
        expected.extend(strokes.iter().cloned());
        // The root has no id of ours: Inkscape names it.
        assert_eq!(objects[1..], expected, "{mode}: the objects Inkscape lists, in document order");
        every_mode.push(expected);
    }
    assert_eq!(every_mode[0], every_mode[1], "both modes have the same ids");
}

/// Per channel (R, G, B), the mean absolute difference (0-255) between `doc` rendered by resvg at
/// `png`'s size and `png`; and the share of pixels with a channel more than 64 apart.
fn difference(doc: &str, png: &image::RgbaImage) -> ([f64; 3], f64) {
    let tree = resvg::usvg::Tree::from_str(doc, &Default::default()).unwrap();
    let (w, h) = png.dimensions();
    let size = tree.size();
    assert_eq!(f64::from(w) / f64::from(size.width()), f64::from(h) / f64::from(size.height()), "same aspect");
    let scale = w as f32 / size.width();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(w, h).unwrap();
    resvg::render(&tree, resvg::tiny_skia::Transform::from_scale(scale, scale), &mut pixmap.as_mut());
    // resvg's pixels are premultiplied; the paper is opaque, so every pixel is.
    let (mut sums, mut far) = ([0u64; 3], 0usize);
    for (a, b) in png.pixels().zip(pixmap.pixels()) {
        assert_eq!(b.alpha(), 255);
        let b = [b.red(), b.green(), b.blue()];
        let d: Vec<u8> = (0..3).map(|c| a.0[c].abs_diff(b[c])).collect();
        for c in 0..3 {
            sums[c] += u64::from(d[c]);
        }
        far += usize::from(d.iter().any(|&d| d > 64));
    }
    let n = f64::from(w * h);
    (sums.map(|s| s as f64 / n), far as f64 / n)
}

fn largest(means: [f64; 3]) -> f64 {
    means.into_iter().fold(0.0, f64::max)
}

#[test]
fn the_svg_renders_to_the_png_in_both_modes() {
    let run = run();
    for (mode, tolerance) in MODES {
        let png = run.png(mode);
        let (means, far) = difference(&run.svg(mode), &png);
        println!(
            "{mode}: {} x {}, mean difference R {:.3} G {:.3} B {:.3} (tolerance {tolerance}), {:.3}% of pixels beyond 64",
            png.width(),
            png.height(),
            means[0],
            means[1],
            means[2],
            far * 100.0
        );
        assert!(largest(means) < tolerance, "{mode}: {means:?}");
        assert!(far < 0.01, "{mode}: {far}");
    }
    // The two PNGs are the same picture: the mode changes the SVG only.
    assert_eq!(run.png("outlines"), run.png("centre_lines"));
}

#[test]
fn a_wrong_svg_does_not_match_the_png() {
    let run = run();
    for (mode, tolerance) in MODES {
        let png = run.png(mode);
        let doc = run.svg(mode);
        let strokes_at = doc.find("<g inkscape:groupmode=\"layer\" inkscape:label=\"strokes\"").unwrap();
        let end = doc[strokes_at..].find('\n').unwrap() + strokes_at + 1;
        let close = doc.rfind("</g>").unwrap();
        let moved = |dx: f64| {
            let label = "inkscape:label=\"strokes\"";
            doc.replacen(label, &format!("{label} transform=\"translate({dx} 0)\""), 1)
        };
        let mut wrong = vec![
            ("no strokes layer", format!("{}{}", &doc[..strokes_at], &doc[close + 5..])),
            ("an empty strokes layer", format!("{}{}", &doc[..end], &doc[close..])),
            ("strokes one pixel right", moved(1.0)),
        ];
        if mode == "centre_lines" {
            let widths = |factor: f64| {
                let mut out = String::new();
                for line in doc.lines() {
                    match line.find(" stroke-width=\"").map(|k| k + 15) {
                        Some(at) => {
                            let len = line[at..].find('"').unwrap();
                            let w: f64 = line[at..at + len].parse().unwrap();
                            out.push_str(&format!("{}{}{}\n", &line[..at], w * factor, &line[at + len..]));
                        }
                        None => out.push_str(&format!("{line}\n")),
                    }
                }
                out
            };
            wrong.push(("strokes twice as wide", widths(2.0)));
            wrong.push(("strokes half as wide", widths(0.5)));
        } else {
            // The outlines are exact, so half a pixel is already too far.
            wrong.push(("strokes half a pixel right", moved(0.5)));
        }
        for (what, bad) in wrong {
            assert_ne!(bad, doc);
            let (means, far) = difference(&bad, &png);
            println!(
                "{mode}, {what}: mean difference R {:.3} G {:.3} B {:.3}, {:.3}% beyond 64",
                means[0],
                means[1],
                means[2],
                far * 100.0
            );
            assert!(largest(means) > 2.0 * tolerance, "{mode}, {what} should not pass: {means:?}");
        }
    }
}
