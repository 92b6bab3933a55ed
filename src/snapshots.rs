//! `regionink test`: a folder of graphs pinned by snapshots kept beside them, without writing
//! Rust.
//!
//! For graph `DIR/shot.ron`, node `look/picture` (at frame F of a range: `look/picture@F`) is
//! snapshotted in `DIR/snapshots/shot/look/picture.snap`: insta's file format (a `---` header with
//! `source` and `expression`, then the body), the body a JSON record of the node: its stage, its
//! report summary, and each file it wrote (its name, kind, and for a picture its size). The
//! files themselves are kept beside it, `picture.snap.1.png`, `picture.snap.2.svg`, ... insta
//! has no format for pictures compared by tolerance, so the pictures live beside the `.snap`.
//!
//! Compared: the record exactly; a PNG by its pixels (mean and largest difference of the RGBA
//! channels, 0-255, within `mean` and `max`; a diff picture `....diff.png` is written beside a
//! failure); an SVG by its parsed elements and attributes, every number within `svg` (px); any
//! other file byte for byte. `--update` writes what differs (and what is missing) as `.new`
//! files beside the snapshots, as insta does; `--accept` renames them over the snapshots.
//! Tolerances and the nodes come from the command line, else the graph's
//! `test: (nodes: [...], mean: 0.5, max: 64, svg: 0.05)`, else the defaults (every sink).

use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_json::{Value as Json, json};

use crate::engine::{Engine, NodeReport, RunOptions, Status};
use crate::graph::{self, FrameRange};
use crate::trust::Permissions;

/// Default largest mean difference of a picture's channels (0-255).
pub const DEFAULT_MEAN: f64 = 0.5;
/// Default largest difference of any channel of any pixel (0-255).
pub const DEFAULT_MAX: f64 = 64.0;
/// Default largest difference of an SVG number (px).
pub const DEFAULT_SVG: f64 = 0.05;

/// A graph's `test: (...)` block.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TestBlock {
    /// The nodes to snapshot (a group's use: all its sinks); empty: every sink.
    pub nodes: Vec<String>,
    pub mean: Option<f64>,
    pub max: Option<f64>,
    pub svg: Option<f64>,
}

/// How `regionink test` runs.
#[derive(Clone, Debug, Default)]
pub struct TestOptions {
    pub nodes: Vec<String>,
    pub update: bool,
    pub accept: bool,
    pub frames: Option<FrameRange>,
    pub mean: Option<f64>,
    pub max: Option<f64>,
    pub svg: Option<f64>,
    pub permissions: Permissions,
    pub no_cache: bool,
}

/// One snapshot's result.
#[derive(Clone, Debug)]
pub struct Case {
    pub graph: PathBuf,
    /// `node` or `node@frame`.
    pub name: String,
    pub outcome: Outcome,
    pub seconds: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Matches its snapshot.
    Pass,
    /// Matches once the pending `.new` files were accepted.
    Accepted,
    /// No snapshot yet (with `--update`: written as `.new`).
    New { written: bool },
    /// Differs: why, the diff pictures written, and whether `.new` files were written.
    Mismatch { why: String, diffs: Vec<PathBuf>, written: bool },
    /// The graph or the node could not be run.
    Error(String),
}

impl Outcome {
    pub fn failed(&self) -> bool {
        !matches!(self, Outcome::Pass | Outcome::Accepted)
    }
}

/// The graph files under `paths` (a folder: every graph in it and below, not `snapshots/` and
/// not files of groups only or jobs files).
pub fn graphs_under(paths: &[PathBuf]) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut found = Vec::new();
            walk(p, &mut found);
            found.sort();
            out.extend(found);
        } else {
            out.push(p.clone());
        }
    }
    out
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if p.is_dir() {
            if !name.starts_with('.') && name != "snapshots" && name != "out" {
                walk(&p, out);
            }
        } else if name.ends_with(".ron") && !name.ends_with(".jobs.ron") && is_runnable(&p) {
            out.push(p);
        }
    }
}

/// Whether a file is a graph with nodes (not a file of groups only).
fn is_runnable(path: &Path) -> bool {
    let Ok(source) = crate::diagnostics::SourceFile::read(path) else { return false };
    matches!(graph::file::parse(source), Ok((raw, _)) if !raw.nodes.is_empty())
}

/// Where the snapshots of `graph` live.
pub fn snapshot_dir(graph: &Path) -> PathBuf {
    let stem = graph.file_stem().map_or("graph".into(), |s| s.to_string_lossy().into_owned());
    graph.parent().unwrap_or(Path::new(".")).join("snapshots").join(stem)
}

fn add_suffix(p: &Path, suffix: &str) -> PathBuf {
    let mut s = p.as_os_str().to_os_string();
    s.push(suffix);
    PathBuf::from(s)
}

/// Renames every pending `.new` file under `dir` over its snapshot; how many.
pub fn accept_pending(dir: &Path) -> usize {
    let mut n = 0;
    for f in files(dir) {
        if let Some(target) = f.to_str().and_then(|s| s.strip_suffix(".new"))
            && std::fs::rename(&f, target).is_ok()
        {
            n += 1;
        }
    }
    n
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() { out.extend(files(&p)) } else { out.push(p) }
        }
    }
    out.sort();
    out
}

/// The test block of a graph file, if it has one (`Err`: it does not parse).
fn test_block(path: &Path) -> Result<TestBlock, String> {
    let source = crate::diagnostics::SourceFile::read(path).map_err(|e| e.to_string())?;
    let Ok((raw, _)) = graph::file::parse(source) else { return Ok(TestBlock::default()) };
    match raw.test {
        None => Ok(TestBlock::default()),
        Some(t) => graph::file::ron_options()
            .from_str::<TestBlock>(&t.value)
            .map_err(|e| format!("{}: its `test` block: {}", path.display(), e.code)),
    }
}

/// Runs every graph of `graphs` and compares the snapshotted nodes.
pub fn run_tests(registry: &regionink_core::Registry, graphs: &[PathBuf], opts: &TestOptions) -> Vec<Case> {
    let mut cases = Vec::new();
    for path in graphs {
        let started = std::time::Instant::now();
        let error = |why: String| Case {
            graph: path.clone(),
            name: "(graph)".into(),
            outcome: Outcome::Error(why),
            seconds: started.elapsed().as_secs_f64(),
        };
        let block = match test_block(path) {
            Ok(b) => b,
            Err(e) => {
                cases.push(error(e));
                continue;
            }
        };
        let dir = snapshot_dir(path);
        let accepted = if opts.accept { accept_pending(&dir) } else { 0 };
        let sequence = match graph::load_sequence(path, registry, &[], &opts.permissions, opts.frames) {
            Ok(s) => s,
            Err(problems) => {
                cases.push(error(problems.render(false)));
                continue;
            }
        };
        let cache = (!opts.no_cache).then(|| path.parent().unwrap_or(Path::new(".")).join(".regionink-cache"));
        let disk = crate::console::open_cache(cache.as_deref(), crate::cache::DEFAULT_LIMIT, None);
        let mut engine = Engine::new(registry.clone(), disk);
        let targets = if opts.nodes.is_empty() { block.nodes.clone() } else { opts.nodes.clone() };
        let run_options = RunOptions { targets: targets.clone(), ..RunOptions::default() };
        let report = match engine.run_frames(&sequence, &run_options, |_, _| true) {
            Ok(r) => r,
            Err(e) => {
                cases.push(error(e.to_string()));
                continue;
            }
        };
        let first = &sequence.graphs[0];
        let sinks: std::collections::HashSet<&str> =
            first.sinks().into_iter().map(|i| first.nodes[i].name.as_str()).collect();
        let wanted = |n: &NodeReport| {
            let sink = sinks.contains(n.name.as_str());
            if targets.is_empty() {
                sink
            } else {
                targets.iter().any(|t| n.name == *t || n.name.starts_with(&format!("{t}/")))
                    && (sink || targets.contains(&n.name))
            }
        };
        let tol = Tolerance {
            mean: opts.mean.or(block.mean).unwrap_or(DEFAULT_MEAN),
            max: opts.max.or(block.max).unwrap_or(DEFAULT_MAX),
            svg: opts.svg.or(block.svg).unwrap_or(DEFAULT_SVG),
        };
        let frames = report.frames().len();
        for n in report.nodes.iter().filter(|n| wanted(n)) {
            let name = if frames > 1 { format!("{}@{}", n.name, n.frame) } else { n.name.clone() };
            let started = std::time::Instant::now();
            let snap = dir.join(format!("{name}.snap"));
            let mut outcome = match &n.status {
                Status::Ran | Status::Cached => compare(path, n, &snap, &tol, opts.update),
                Status::Failed(e) => Outcome::Error(format!("node failed: {e}")),
                Status::Skipped(by) => Outcome::Error(format!("node not run: input `{by}` failed")),
                Status::Cancelled => Outcome::Error("cancelled".into()),
            };
            if accepted > 0 && outcome == Outcome::Pass {
                outcome = Outcome::Accepted;
            }
            cases.push(Case { graph: path.clone(), name, outcome, seconds: started.elapsed().as_secs_f64() });
        }
    }
    cases
}

/// Tolerances of one graph's comparisons.
#[derive(Clone, Copy, Debug)]
pub struct Tolerance {
    pub mean: f64,
    pub max: f64,
    pub svg: f64,
}

/// The snapshot record of a node, and the files it wrote (kind, path).
fn record(graph: &Path, n: &NodeReport) -> (Json, Vec<(String, PathBuf)>) {
    let base = graph.parent().unwrap_or(Path::new("."));
    let base = std::fs::canonicalize(base).unwrap_or(base.to_path_buf());
    let mut files = Vec::new();
    let mut listed = Vec::new();
    for (k, w) in n.writes.iter().enumerate() {
        let kind = w.path.extension().map_or("file".to_string(), |e| e.to_string_lossy().to_lowercase());
        let shown = w.path.strip_prefix(&base).unwrap_or(&w.path).display().to_string();
        let mut entry = json!({ "file": shown, "kind": kind, "snapshot": format!("{}", k + 1) });
        if kind == "png"
            && let Ok(img) = image::open(&w.path)
        {
            entry["width"] = img.width().into();
            entry["height"] = img.height().into();
        }
        listed.push(entry);
        files.push((kind, w.path.clone()));
    }
    (json!({ "node": n.name, "frame": n.frame, "stage": n.stage, "summary": n.summary, "files": listed }), files)
}

fn snap_text(graph: &Path, n: &NodeReport, body: &Json) -> String {
    let body = serde_json::to_string_pretty(body).unwrap_or_default();
    format!(
        "---\nsource: regionink test\nexpression: \"node `{}` of {}\"\n---\n{body}\n",
        n.name,
        graph.file_name().map_or(String::new(), |f| f.to_string_lossy().into_owned())
    )
}

/// The body of a `.snap` file (after its header).
fn snap_body(text: &str) -> Option<Json> {
    let rest = text.strip_prefix("---\n")?;
    let end = rest.find("\n---\n")?;
    serde_json::from_str(&rest[end + 5..]).ok()
}

fn compare(graph: &Path, n: &NodeReport, snap: &Path, tol: &Tolerance, update: bool) -> Outcome {
    let (body, files) = record(graph, n);
    let write_new = || -> std::io::Result<()> {
        regionink_core::context::write_atomic(&add_suffix(snap, ".new"), snap_text(graph, n, &body).as_bytes())?;
        for (k, (kind, path)) in files.iter().enumerate() {
            let bytes = std::fs::read(path)?;
            regionink_core::context::write_atomic(&add_suffix(snap, &format!(".{}.{kind}.new", k + 1)), &bytes)?;
        }
        Ok(())
    };
    let Some(stored) = std::fs::read_to_string(snap).ok().and_then(|t| snap_body(&t)) else {
        let written = update && write_new().is_ok();
        return Outcome::New { written };
    };
    let mut why = Vec::new();
    let mut diffs = Vec::new();
    if stored != body {
        why.push(format!("its record differs:\n{}", json_diff(&stored, &body)));
    }
    for (k, (kind, path)) in files.iter().enumerate() {
        let kept = add_suffix(snap, &format!(".{}.{kind}", k + 1));
        let (Ok(old), Ok(new)) = (std::fs::read(&kept), std::fs::read(path)) else {
            why.push(format!("{} or its snapshot {} cannot be read", path.display(), kept.display()));
            continue;
        };
        let verdict = match kind.as_str() {
            "png" => compare_png(&old, &new, tol, &add_suffix(snap, &format!(".{}.diff.png", k + 1))),
            "svg" => compare_svg(&old, &new, tol.svg),
            _ if old == new => Ok(()),
            _ => Err(format!("{} differs byte for byte", path.display())),
        };
        match verdict {
            Ok(()) => {}
            Err(e) => {
                let diff = add_suffix(snap, &format!(".{}.diff.png", k + 1));
                if diff.is_file() {
                    diffs.push(diff);
                }
                why.push(format!("{}: {e}", path.display()));
            }
        }
    }
    if why.is_empty() {
        // A stale diff picture from an earlier failure goes.
        for (k, _) in files.iter().enumerate() {
            let _ = std::fs::remove_file(add_suffix(snap, &format!(".{}.diff.png", k + 1)));
        }
        return Outcome::Pass;
    }
    let written = update && write_new().is_ok();
    Outcome::Mismatch { why: why.join("\n"), diffs, written }
}

/// The lines of two JSON values' pretty forms that differ.
fn json_diff(old: &Json, new: &Json) -> String {
    let a = serde_json::to_string_pretty(old).unwrap_or_default();
    let b = serde_json::to_string_pretty(new).unwrap_or_default();
    let (a, b): (Vec<&str>, Vec<&str>) = (a.lines().collect(), b.lines().collect());
    let mut out = Vec::new();
    for k in 0..a.len().max(b.len()) {
        match (a.get(k), b.get(k)) {
            (Some(x), Some(y)) if x == y => {}
            (x, y) => {
                if let Some(x) = x {
                    out.push(format!("    - {}", x.trim()));
                }
                if let Some(y) = y {
                    out.push(format!("    + {}", y.trim()));
                }
            }
        }
        if out.len() > 12 {
            out.push("    ...".into());
            break;
        }
    }
    out.join("\n")
}

/// Pictures within tolerance: `Ok`; else why, with a diff picture written to `diff_path`.
fn compare_png(old: &[u8], new: &[u8], tol: &Tolerance, diff_path: &Path) -> Result<(), String> {
    let decode = |b: &[u8]| image::load_from_memory(b).map(|i| i.to_rgba8()).map_err(|e| e.to_string());
    let (a, b) = (decode(old)?, decode(new)?);
    if a.dimensions() != b.dimensions() {
        return Err(format!("size {}x{} where the snapshot is {}x{}", b.width(), b.height(), a.width(), a.height()));
    }
    let (mut sum, mut max) = (0u64, 0u8);
    let mut diff = image::RgbaImage::new(a.width(), a.height());
    for ((pa, pb), pd) in a.pixels().zip(b.pixels()).zip(diff.pixels_mut()) {
        let d = (0..4).map(|c| pa[c].abs_diff(pb[c])).max().unwrap_or(0);
        sum += (0..4).map(|c| u64::from(pa[c].abs_diff(pb[c]))).sum::<u64>();
        max = max.max(d);
        // The snapshot faded, what differs in red (brighter: more).
        let grey = (u16::from(pa[0]) + u16::from(pa[1]) + u16::from(pa[2])) / 3;
        let faded = (200 + grey / 5).min(255) as u8;
        *pd = if d > 0 { image::Rgba([255, 255 - d, 255 - d, 255]) } else { image::Rgba([faded, faded, faded, 255]) };
    }
    let mean = sum as f64 / (4.0 * f64::from(a.width()) * f64::from(a.height())).max(1.0);
    if mean <= tol.mean && f64::from(max) <= tol.max {
        return Ok(());
    }
    let mut png = Vec::new();
    if image::DynamicImage::ImageRgba8(diff)
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .is_ok()
    {
        let _ = regionink_core::context::write_atomic(diff_path, &png);
    }
    Err(format!(
        "pixels differ: mean {mean:.3}, largest {max} (tolerance mean {}, largest {}); diff {}",
        tol.mean,
        tol.max,
        diff_path.display()
    ))
}

/// SVGs with the same elements and attributes, numbers within `tol`.
fn compare_svg(old: &[u8], new: &[u8], tol: f64) -> Result<(), String> {
    let text = |b: &[u8]| String::from_utf8(b.to_vec()).map_err(|_| "not UTF-8".to_string());
    let (a, b) = (text(old)?, text(new)?);
    let parse = |t| roxmltree::Document::parse(t).map_err(|e| format!("not an SVG: {e}"));
    let (da, db) = (parse(&a)?, parse(&b)?);
    let ea: Vec<_> = da.descendants().filter(|n| n.is_element()).collect();
    let eb: Vec<_> = db.descendants().filter(|n| n.is_element()).collect();
    if ea.len() != eb.len() {
        return Err(format!("{} elements where the snapshot has {}", eb.len(), ea.len()));
    }
    for (k, (x, y)) in ea.iter().zip(&eb).enumerate() {
        if x.tag_name() != y.tag_name() {
            return Err(format!(
                "element {k} is <{}> where the snapshot has <{}>",
                y.tag_name().name(),
                x.tag_name().name()
            ));
        }
        let attrs = |n: &roxmltree::Node| -> Vec<(String, String)> {
            n.attributes().map(|a| (a.name().to_string(), a.value().to_string())).collect()
        };
        let (ax, ay) = (attrs(x), attrs(y));
        if ax.len() != ay.len() || ax.iter().zip(&ay).any(|(p, q)| p.0 != q.0) {
            return Err(format!("element {k} (<{}>) has other attributes", x.tag_name().name()));
        }
        for ((name, v1), (_, v2)) in ax.iter().zip(&ay) {
            if let Some(d) = numbers_differ(v1, v2, tol) {
                return Err(format!("element {k} (<{}>), attribute `{name}`: {d}", x.tag_name().name()));
            }
        }
    }
    Ok(())
}

/// Where two attribute values differ beyond `tol` (numbers) or at all (the rest).
fn numbers_differ(a: &str, b: &str, tol: f64) -> Option<String> {
    let (ta, tb) = (tokens(a), tokens(b));
    if ta.len() != tb.len() {
        return Some(format!("{} parts where the snapshot has {}", tb.len(), ta.len()));
    }
    for (x, y) in ta.iter().zip(&tb) {
        match (x, y) {
            (Token::Number(p), Token::Number(q)) if (p - q).abs() <= tol => {}
            (Token::Number(p), Token::Number(q)) => return Some(format!("{q} where the snapshot has {p}")),
            (Token::Text(p), Token::Text(q)) if p == q => {}
            _ => return Some(format!("`{}` where the snapshot has `{}`", shorten(b), shorten(a))),
        }
    }
    None
}

fn shorten(s: &str) -> String {
    if s.len() > 60 { format!("{}...", &s[..s.floor_char_boundary(60)]) } else { s.to_string() }
}

#[derive(Debug, PartialEq)]
enum Token {
    Number(f64),
    Text(String),
}

/// A value split into numbers and the text between them.
fn tokens(s: &str) -> Vec<Token> {
    let mut out = Vec::new();
    let bytes = s.as_bytes();
    let mut i = 0;
    let mut text = String::new();
    while i < bytes.len() {
        let c = bytes[i];
        let starts_number = c.is_ascii_digit()
            || ((c == b'-' || c == b'.' || c == b'+')
                && bytes.get(i + 1).is_some_and(|d| d.is_ascii_digit() || *d == b'.'));
        if starts_number {
            let mut j = i + 1;
            while j < bytes.len()
                && (bytes[j].is_ascii_digit() || bytes[j] == b'.' || bytes[j] == b'e' || bytes[j] == b'E')
            {
                j += 1;
            }
            if let Ok(v) = s[i..j].parse::<f64>() {
                if !text.trim().is_empty() {
                    out.push(Token::Text(std::mem::take(&mut text).trim().to_string()));
                }
                text.clear();
                out.push(Token::Number(v));
                i = j;
                continue;
            }
        }
        text.push(c as char);
        i += 1;
    }
    if !text.trim().is_empty() {
        out.push(Token::Text(text.trim().to_string()));
    }
    out
}

/// The per-case table.
pub fn table(cases: &[Case]) -> String {
    let w = cases.iter().map(|c| c.name.len()).max().unwrap_or(4).max(4);
    let mut out = String::new();
    let mut graph: Option<&Path> = None;
    for c in cases {
        if graph != Some(c.graph.as_path()) {
            out.push_str(&format!("{}\n", c.graph.display()));
            graph = Some(&c.graph);
        }
        let (word, detail) = match &c.outcome {
            Outcome::Pass => ("ok", String::new()),
            Outcome::Accepted => ("accepted", String::new()),
            Outcome::New { written: true } => ("new", "written as .new: review, then --accept".to_string()),
            Outcome::New { written: false } => {
                ("MISSING", "no snapshot: run with --update, review, --accept".to_string())
            }
            Outcome::Mismatch { why, written, .. } => {
                ("FAILED", format!("{why}{}", if *written { "\n    new snapshot written as .new" } else { "" }))
            }
            Outcome::Error(e) => ("ERROR", e.clone()),
        };
        out.push_str(&format!("  {:w$}  {word:>8}", c.name));
        if !detail.is_empty() {
            let mut lines = detail.lines();
            out.push_str(&format!("  {}", lines.next().unwrap_or("")));
            for l in lines {
                out.push_str(&format!("\n  {:w$}            {l}", ""));
            }
        }
        out.push('\n');
    }
    let failed = cases.iter().filter(|c| c.outcome.failed()).count();
    out.push_str(&format!("{} snapshots, {} passed, {failed} failed\n", cases.len(), cases.len() - failed));
    out
}

/// JUnit XML: a test suite per graph, a test case per snapshot.
pub fn junit(cases: &[Case]) -> String {
    let esc = |s: &str| s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;");
    let mut graphs: Vec<&Path> = cases.iter().map(|c| c.graph.as_path()).collect();
    graphs.dedup();
    let mut out = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let failures = cases.iter().filter(|c| c.outcome.failed()).count();
    out.push_str(&format!("<testsuites name=\"regionink test\" tests=\"{}\" failures=\"{failures}\">\n", cases.len()));
    for g in graphs {
        let mine: Vec<&Case> = cases.iter().filter(|c| c.graph == g).collect();
        let f = mine.iter().filter(|c| c.outcome.failed()).count();
        let time: f64 = mine.iter().map(|c| c.seconds).sum();
        out.push_str(&format!(
            "  <testsuite name=\"{}\" tests=\"{}\" failures=\"{f}\" time=\"{time:.3}\">\n",
            esc(&g.display().to_string()),
            mine.len()
        ));
        for c in mine {
            out.push_str(&format!(
                "    <testcase classname=\"{}\" name=\"{}\" time=\"{:.3}\"",
                esc(&g.display().to_string()),
                esc(&c.name),
                c.seconds
            ));
            let failure = match &c.outcome {
                Outcome::Pass | Outcome::Accepted => None,
                Outcome::New { .. } => Some("no snapshot".to_string()),
                Outcome::Mismatch { why, .. } => Some(why.clone()),
                Outcome::Error(e) => Some(e.clone()),
            };
            match failure {
                None => out.push_str("/>\n"),
                Some(why) => {
                    let first = why.lines().next().unwrap_or("").to_string();
                    out.push_str(&format!(
                        ">\n      <failure message=\"{}\">{}</failure>\n    </testcase>\n",
                        esc(&first),
                        esc(&why)
                    ));
                }
            }
        }
        out.push_str("  </testsuite>\n");
    }
    out.push_str("</testsuites>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svg_numbers_compare_within_the_tolerance_and_text_exactly() {
        assert_eq!(numbers_differ("M1.00 2.00L3 4Z", "M1.02 2.00L3 4Z", 0.05), None);
        assert!(numbers_differ("M1.00 2.00L3 4Z", "M1.20 2.00L3 4Z", 0.05).is_some());
        assert!(numbers_differ("M1 2L3 4Z", "M1 2L3 4", 0.05).is_some());
        assert!(numbers_differ("rgb(1,2,3)", "rgb(1,2,3)", 0.0).is_none());
        assert!(numbers_differ("fill:red", "fill:blue", 1.0).is_some());
        assert_eq!(tokens("-1.5e2,3"), vec![Token::Number(-150.0), Token::Text(",".into()), Token::Number(3.0)]);
    }

    #[test]
    fn a_snap_file_is_insta_shaped() {
        let text = "---\nsource: regionink test\nexpression: \"x\"\n---\n{\"a\": 1}\n";
        assert_eq!(snap_body(text), Some(json!({"a": 1})));
        assert_eq!(snap_body("{\"a\": 1}"), None);
    }
}
