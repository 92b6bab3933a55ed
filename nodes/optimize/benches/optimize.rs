//! The optimization on a car-scale drawing and on the procedural scene: setup, milliseconds per
//! step for R, P and D (value and gradient), the whole 80 x 5 run, thresholding, peak memory;
//! and the per-step terms alone on a 10,000-curve drawing (its 400 steps would take minutes).
//!
//!   cargo bench -p regionink-optimize --bench optimize
//!
//! The car-scale drawing is `regionink_planar::synthetic::busy_drawing`, the planar bench's
//! (1920 x 1080, 2x buffers; ~1,000 curves and ~300 regions after prefilter), so the figures
//! need nothing from ../shared.

use std::path::Path;
use std::time::Instant;

use regionink_core::{Buffers, Context, Lines, PlanarMap};
use regionink_optimize::objective::{Objective, Term};
use regionink_optimize::optimizer::{OptimizeParams, run};
use regionink_planar::threshold::threshold;
use regionink_planar::{PrefilterParams, planar_map, prefilter};

fn procedural() -> (Lines, Buffers) {
    use regionink_scene::camera::{CameraParams, orbit};
    let ctx = Context::detached("bench", Path::new("."));
    let scene = regionink_scene::procedural::build(&Default::default());
    let camera = orbit(&scene, &CameraParams::default()).expect("camera");
    let buffers = regionink_scene::rasterize_scene(&ctx, &scene, &camera, 2.0).expect("render");
    let lines = regionink_lines::extract(&ctx, &scene, &camera, &buffers, &Default::default()).expect("lines");
    (lines, buffers)
}

fn model(file: &str) -> Option<(Lines, Buffers)> {
    use regionink_scene::camera::{CameraParams, orbit};
    let path = regionink_scene::reference::models_dir()?.join(file);
    let ctx = Context::detached("bench", Path::new("."));
    let scene = regionink_scene::load_mesh::load_scene(&ctx, &path, regionink_scene::UpAxis::Y).ok()?;
    let camera =
        orbit(&scene, &CameraParams { azimuth: 30.0, elevation: 20.0, fov: 40.0, ..Default::default() }).ok()?;
    let buffers = regionink_scene::rasterize_scene(&ctx, &scene, &camera, 2.0).ok()?;
    let lines = regionink_lines::extract(&ctx, &scene, &camera, &buffers, &Default::default()).ok()?;
    Some((lines, buffers))
}

/// Root-mean-square of each weighted term's gradient at `z`: the balance SPEC 5 asks about.
fn balance(objective: &Objective, z: &[f32]) -> String {
    let [w1, w2, w3] = objective.weights;
    let rms = |term: Term, w: f64| {
        let mut g = vec![0.0; z.len()];
        objective.term(term, z, Some(&mut g));
        (g.iter().map(|g| (w * g).powi(2)).sum::<f64>() / z.len().max(1) as f64).sqrt()
    };
    format!(
        "w1 R {:.2e}, w2 P {:.2e}, w3 D {:.2e}",
        rms(Term::Region, w1),
        rms(Term::Perceptual, w2),
        rms(Term::Density, w3)
    )
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn per_step(objective: &Objective, term: Term, z: &[f32]) -> f64 {
    let mut grad = vec![0.0; z.len()];
    median(
        (0..9)
            .map(|_| {
                let t = Instant::now();
                grad.iter_mut().for_each(|g| *g = 0.0);
                objective.term(term, z, Some(&mut grad));
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    )
}

fn peak_rss() -> String {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM")).map(|l| l.split_whitespace().nth(1).unwrap_or("?").to_owned())
        })
        .map_or("unknown".into(), |kb| format!("{} MB", kb.parse::<f64>().map_or(0.0, |k| k / 1024.0).round()))
}

fn bench(label: &str, lines: &Lines, buffers: &Buffers) {
    let t = Instant::now();
    let map = planar_map(lines, buffers, &Default::default()).expect("planar map");
    let pre: PlanarMap = prefilter(&map, buffers, &PrefilterParams::default(), &|| Ok(())).expect("prefilter");
    let t_map = t.elapsed().as_secs_f64();
    let p = OptimizeParams::default();
    let t = Instant::now();
    let objective = Objective::new(&pre, p.settings_for(&pre).expect("settings"));
    let t_setup = t.elapsed().as_secs_f64();
    let z = pre.z.clone();
    let (r, pp, d) = (
        per_step(&objective, Term::Region, &z),
        per_step(&objective, Term::Perceptual, &z),
        per_step(&objective, Term::Density, &z),
    );
    // The whole run, median of 3 (the machine's timings wander by 10%).
    let mut runs = Vec::new();
    let mut priorities = None;
    for _ in 0..3 {
        let t = Instant::now();
        priorities = Some(run(&pre, &objective, &p, &mut |_| Ok(())).expect("optimize"));
        runs.push(t.elapsed().as_secs_f64());
    }
    let priorities = priorities.expect("three runs");
    let (t_fastest, t_run) = (runs.iter().copied().fold(f64::INFINITY, f64::min), median(runs));
    let t = Instant::now();
    let s = threshold(&pre, &priorities, buffers, 0.1, 0).expect("threshold");
    let t_threshold = t.elapsed().as_secs_f64();
    let steps = p.rounds * p.steps;
    let ones = vec![1.0f32; z.len()];
    println!(
        "  rms gradient per variable: at the initial z {}; at z = 1 {}; at the result {}",
        balance(&objective, &z),
        balance(&objective, &ones),
        balance(&objective, &priorities.z)
    );
    let pairs = pre.variables.iter().filter(|v| !v.is_interior()).count();
    println!("  {pairs} region-pair variables, {} interior-curve variables", pre.variables.len() - pairs);
    println!(
        "{label}: {} curves / {} regions / {} variables -> {} curves / {} regions; window {} x {}, {} coverage entries\n  \
         planar_map + prefilter {:.2} s; setup {:.0} ms; per step (value + gradient, initial z): R {r:.2} ms, P {pp:.2} ms, \
         D {d:.2} ms; {steps} steps {:.2} s ({:.1} ms/step; median of 3, fastest {t_fastest:.2} s); threshold {:.0} ms; {} threads",
        pre.curves.len(),
        pre.regions.len(),
        pre.variables.len(),
        s.map.curves.len(),
        s.map.regions.len(),
        objective.coverage.window.width,
        objective.coverage.window.height,
        objective.coverage.entries(),
        t_map,
        t_setup * 1e3,
        t_run,
        t_run * 1e3 / f64::from(steps),
        t_threshold * 1e3,
        rayon::current_num_threads(),
    );
}

/// R, P and D per step at the initial z, without the whole run.
fn terms_only(label: &str, lines: &Lines, buffers: &Buffers) {
    let map = planar_map(lines, buffers, &Default::default()).expect("planar map");
    let pre: PlanarMap = prefilter(&map, buffers, &PrefilterParams::default(), &|| Ok(())).expect("prefilter");
    let objective = Objective::new(&pre, OptimizeParams::default().settings_for(&pre).expect("settings"));
    let z = pre.z.clone();
    let adjacencies = pre.variables.iter().filter(|v| !v.is_interior()).count();
    println!(
        "{label}: {} curves / {} regions / {adjacencies} region-pair variables; per step (value + gradient, initial \
         z): R {:.1} ms, P {:.1} ms, D {:.1} ms",
        pre.curves.len(),
        pre.regions.len(),
        per_step(&objective, Term::Region, &z),
        per_step(&objective, Term::Perceptual, &z),
        per_step(&objective, Term::Density, &z),
    );
}

fn main() {
    let (lines, buffers) = regionink_planar::synthetic::busy_drawing();
    bench("car-scale synthetic drawing", &lines, &buffers);
    // The scale suite's 10,000-curve drawing.
    let (lines, buffers) = regionink_planar::synthetic::busy_drawing_with(46, 63, 2500);
    terms_only("10,000-curve synthetic drawing", &lines, &buffers);
    let (lines, buffers) = procedural();
    bench("procedural scene", &lines, &buffers);
    if let Some((lines, buffers)) = model("GlassVaseFlowers/GlassVaseFlowers.glb") {
        bench("GlassVaseFlowers (../shared/models)", &lines, &buffers);
    }
    println!("peak RSS (VmHWM): {}", peak_rss());
}
