//! The scale suite (issue 7): time and peak memory of every stage and of the whole pipeline, mesh
//! to composited picture, on the procedural scene, every model in ../shared/models, a
//! 1M-triangle mesh, a 4K image and a drawing of 10,000 curves; then how each stage's cost grows
//! with triangles, pixels and curves (a power-law fit, t ~ n^b).
//!
//!   cargo bench --bench scale                 # everything (about 10 minutes here)
//!   SCALE_QUICK=1 cargo bench --bench scale   # 8 optimization rounds, no growth fits
//!
//! Peak memory is the process's resident high-water mark over the stage (VmHWM, reset before
//! each stage through /proc/self/clear_refs), so it includes what earlier stages still hold.
//! The stages run one after another, each on all cores, as the engine runs a linear pipeline.

use std::path::Path;
use std::time::Instant;

use regionink_core::{Buffers, Camera, Context, Lines, PlanarMap, Scene, Simplified};
use regionink_optimize::optimizer::{OptimizeParams, optimize};
use regionink_planar::threshold::threshold;
use regionink_planar::{PrefilterParams, planar_map, prefilter};
use regionink_scene::camera::{CameraParams, orbit};
use regionink_scene::mesh_util::subdivide;
use regionink_stylize::composite::rasterize_styled;
use regionink_stylize::stage::encode_png;
use regionink_stylize::style::{StyleParams, stylize};

fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

fn peak_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM")).and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

/// One stage's cost.
struct Cost {
    stage: &'static str,
    seconds: f64,
    peak_mb: f64,
}

fn measure<T>(costs: &mut Vec<Cost>, stage: &'static str, f: impl FnOnce() -> T) -> T {
    reset_peak();
    let t = Instant::now();
    let out = f();
    costs.push(Cost { stage, seconds: t.elapsed().as_secs_f64(), peak_mb: peak_mb() });
    out
}

fn ctx() -> Context {
    Context::detached("bench", Path::new("."))
}

fn rounds() -> u32 {
    if std::env::var_os("SCALE_QUICK").is_some() { 8 } else { 80 }
}

/// Planar map to composited PNG, appending each stage's cost; returns the simplified drawing.
fn from_lines(costs: &mut Vec<Cost>, lines: &Lines, buffers: &Buffers, alpha: f64) -> Simplified {
    from_lines_rounds(costs, lines, buffers, alpha, rounds())
}

/// As [`from_lines`] with `rounds` optimization rounds of 5 steps.
fn from_lines_rounds(costs: &mut Vec<Cost>, lines: &Lines, buffers: &Buffers, alpha: f64, rounds: u32) -> Simplified {
    let map: PlanarMap =
        measure(costs, "planar_map", || planar_map(lines, buffers, &Default::default()).expect("planar map"));
    let pre = measure(costs, "prefilter", || {
        prefilter(&map, buffers, &PrefilterParams { alpha, ..Default::default() }, &|| Ok(())).expect("prefilter")
    });
    drop(map);
    let p = OptimizeParams { alpha: Some(alpha), rounds, ..Default::default() };
    let label = if rounds == 80 {
        "optimize"
    } else if rounds == 2 {
        "optimize (10 steps)"
    } else {
        "optimize (reduced)"
    };
    let priorities = measure(costs, label, || optimize(&pre, &p, &mut |_| Ok(())).expect("optimize"));
    let s = measure(costs, "threshold", || threshold(&pre, &priorities, buffers, 0.1, 1).expect("threshold"));
    let styled = measure(costs, "stylize", || stylize(&s, &StyleParams::default(), None));
    measure(costs, "composite (PNG)", || {
        let (w, h, px) = rasterize_styled(&styled, 1.0).expect("raster");
        encode_png(w, h, &px).expect("png").len()
    });
    s
}

/// The whole pipeline on a scene at `width` x `height`.
fn from_scene(costs: &mut Vec<Cost>, scene: &Scene, width: u32, height: u32, alpha: f64) -> (usize, usize, usize) {
    let camera: Camera = measure(costs, "camera", || {
        orbit(scene, &CameraParams { width, height, ..Default::default() }).expect("camera")
    });
    let buffers = measure(costs, "render_buffers", || {
        regionink_scene::rasterize_scene(&ctx(), scene, &camera, 2.0).expect("render")
    });
    let lines = measure(costs, "extract_lines", || {
        regionink_lines::extract(&ctx(), scene, &camera, &buffers, &Default::default()).expect("lines")
    });
    let polylines = lines.polylines.len();
    let s = from_lines(costs, &lines, &buffers, alpha);
    (polylines, s.original_curves, s.map.curves.len())
}

fn triangles(scene: &Scene) -> usize {
    scene.objects.iter().map(|o| o.triangles.len()).sum()
}

fn report(label: &str, detail: &str, costs: &[Cost]) {
    let total: f64 = costs.iter().map(|c| c.seconds).sum();
    let peak = costs.iter().map(|c| c.peak_mb).fold(0.0, f64::max);
    let stages: Vec<String> =
        costs.iter().map(|c| format!("{} {:.3} s / {:.0} MB", c.stage, c.seconds, c.peak_mb)).collect();
    println!("| {label} | {detail} | {total:.2} s | {peak:.0} MB | {} |", stages.join("; "));
}

/// Least-squares slope of log t against log n.
fn exponent(points: &[(f64, f64)]) -> f64 {
    let pts: Vec<(f64, f64)> = points.iter().filter(|p| p.0 > 0.0 && p.1 > 0.0).map(|p| (p.0.ln(), p.1.ln())).collect();
    let n = pts.len() as f64;
    let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    let (sxy, sxx) = pts.iter().fold((0.0, 0.0), |(a, b), p| (a + (p.0 - mx) * (p.1 - my), b + (p.0 - mx).powi(2)));
    sxy / sxx
}

fn growth(title: &str, unit: &str, rows: &[(f64, Vec<Cost>)]) {
    println!("\n{title}\n");
    let stages: Vec<&str> = rows[0].1.iter().map(|c| c.stage).collect();
    println!("| {unit} | {} |", stages.join(" | "));
    println!("|---|{}|", stages.iter().map(|_| "---").collect::<Vec<_>>().join("|"));
    for (n, costs) in rows {
        let cells: Vec<String> = costs.iter().map(|c| format!("{:.3} s", c.seconds)).collect();
        println!("| {n:.0} | {} |", cells.join(" | "));
    }
    let fits: Vec<String> = stages
        .iter()
        .enumerate()
        .map(|(i, s)| {
            format!("{s} n^{:.2}", exponent(&rows.iter().map(|(n, c)| (*n, c[i].seconds)).collect::<Vec<_>>()))
        })
        .collect();
    println!("\nfit t ~ n^b: {}", fits.join(", "));
}

fn main() {
    let quick = std::env::var_os("SCALE_QUICK").is_some();
    println!("optimization rounds: {} x 5 steps; {} threads\n", rounds(), rayon::current_num_threads());
    println!("| input | size | whole pipeline | peak memory | per stage (time / peak RSS) |");
    println!("|---|---|---|---|---|");

    let procedural = regionink_scene::procedural::build(&Default::default());
    let mut costs = Vec::new();
    let (p, c, k) = from_scene(&mut costs, &procedural, 1920, 1080, 35.0);
    report(
        "procedural",
        &format!("{} triangles, 1920 x 1080, {p} polylines, {c} -> {k} curves", triangles(&procedural)),
        &costs,
    );

    let mut costs = Vec::new();
    let (p, c, k) = from_scene(&mut costs, &procedural, 3840, 2160, 70.0);
    report("procedural at 4K", &format!("3840 x 2160 (alpha 70), {p} polylines, {c} -> {k} curves"), &costs);

    let models = regionink_scene::reference::models_dir();
    let mut duck = None;
    if let Some(dir) = &models {
        let mut names: Vec<_> =
            std::fs::read_dir(dir).expect("models").flatten().filter(|e| e.path().is_dir()).collect();
        names.sort_by_key(|e| e.file_name());
        for entry in names {
            let Some(file) = std::fs::read_dir(entry.path()).ok().and_then(|d| {
                let mut files: Vec<_> = d
                    .flatten()
                    .map(|e| e.path())
                    .filter(|p| p.extension().is_some_and(|x| x == "glb" || x == "gltf" || x == "obj"))
                    .collect();
                files.sort();
                files.into_iter().next()
            }) else {
                continue;
            };
            let name = entry.file_name().to_string_lossy().into_owned();
            let mut costs = Vec::new();
            let Ok(scene) = measure(&mut costs, "load_mesh", || {
                regionink_scene::load_mesh::load_scene(&ctx(), &file, regionink_scene::UpAxis::Y)
            }) else {
                println!("| {name} | cannot load | | | |");
                continue;
            };
            let (p, c, k) = from_scene(&mut costs, &scene, 1920, 1080, 35.0);
            report(&name, &format!("{} triangles, {p} polylines, {c} -> {k} curves", triangles(&scene)), &costs);
            if name == "Duck" {
                duck = Some(scene);
            }
        }
    } else {
        println!("| (../shared/models absent) | | | | |");
    }

    // A 1M-triangle mesh: the Duck subdivided four times (or the procedural scene at detail 8).
    let big = match &duck {
        Some(d) => {
            let mut s = d.clone();
            for _ in 0..4 {
                s.objects = s.objects.iter().map(subdivide).collect();
            }
            s
        }
        None => regionink_scene::procedural::build(&regionink_scene::procedural::ProceduralParams {
            detail: 8,
            ..Default::default()
        }),
    };
    let mut costs = Vec::new();
    let (p, c, k) = from_scene(&mut costs, &big, 1920, 1080, 35.0);
    report("1M-triangle mesh", &format!("{} triangles, {p} polylines, {c} -> {k} curves", triangles(&big)), &costs);

    // A drawing of 10,000 curves: 10 optimization steps (the objective's cost per step is what
    // matters here; the whole 400 would take tens of minutes, see the growth table).
    let (lines, buffers) = regionink_planar::synthetic::busy_drawing_with(46, 63, 2500);
    let mut costs = Vec::new();
    let s = from_lines_rounds(&mut costs, &lines, &buffers, 35.0, 2);
    report(
        "10,000-curve drawing",
        &format!("synthetic, {} -> {} curves", s.original_curves, s.map.curves.len()),
        &costs,
    );

    if quick {
        return;
    }
    // Growth with triangles: render and extract on the Duck (or the procedural scene) subdivided.
    let base = duck.unwrap_or_else(|| procedural.clone());
    let mut rows = Vec::new();
    let mut s = base;
    for _ in 0..5 {
        let mut costs = Vec::new();
        let camera = orbit(&s, &CameraParams::default()).expect("camera");
        let buffers = measure(&mut costs, "render_buffers", || {
            regionink_scene::rasterize_scene(&ctx(), &s, &camera, 2.0).expect("render")
        });
        measure(&mut costs, "extract_lines", || {
            regionink_lines::extract(&ctx(), &s, &camera, &buffers, &Default::default()).expect("lines")
        });
        rows.push((triangles(&s) as f64, costs));
        s.objects = s.objects.iter().map(subdivide).collect();
    }
    growth("Growth with triangles (1920 x 1080)", "triangles", &rows);

    // Growth with pixels: the procedural scene at four sizes, through one optimization step per round.
    let mut rows = Vec::new();
    for (w, h) in [(480u32, 270u32), (960, 540), (1920, 1080), (3840, 2160)] {
        let mut costs = Vec::new();
        let alpha = 35.0 * f64::from(w) / 1920.0;
        let camera = orbit(&procedural, &CameraParams { width: w, height: h, ..Default::default() }).expect("camera");
        let buffers = measure(&mut costs, "render_buffers", || {
            regionink_scene::rasterize_scene(&ctx(), &procedural, &camera, 2.0).expect("render")
        });
        let lines = measure(&mut costs, "extract_lines", || {
            regionink_lines::extract(&ctx(), &procedural, &camera, &buffers, &Default::default()).expect("lines")
        });
        from_lines_rounds(&mut costs, &lines, &buffers, alpha, 2);
        rows.push((f64::from(w) * f64::from(h), costs));
    }
    growth(
        "Growth with pixels (procedural scene, alpha scaled with the width, 10 optimization steps)",
        "pixels",
        &rows,
    );

    // Growth with curves: synthetic drawings of about 1,000 to 10,000 curves.
    let mut rows = Vec::new();
    for (r, c, k) in [(14, 19, 450), (23, 31, 900), (33, 45, 1600), (46, 63, 2500)] {
        let (lines, buffers) = regionink_planar::synthetic::busy_drawing_with(r, c, k);
        let mut costs = Vec::new();
        let s = from_lines_rounds(&mut costs, &lines, &buffers, 35.0, 2);
        rows.push((s.original_curves as f64, costs));
    }
    growth(
        "Growth with curves (synthetic 1920 x 1080 drawings, 10 optimization steps; n = curves after prefilter)",
        "curves",
        &rows,
    );
}
