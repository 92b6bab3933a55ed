//! The optimization on a car-scale drawing and on the procedural scene: setup, milliseconds per
//! step for R, P and D (value and gradient), the whole 80 x 5 run with and without
//! `stop_when_done`, thresholding, peak memory; the per-step terms and a whole step on a
//! 10,000-curve drawing, R's bounded closure beside the exact one (the old implementation); and,
//! when ../shared is present, every model there run to the end both ways, with the kept sets
//! compared.
//!
//!   cargo bench -p regionink-optimize --bench optimize
//!   OPTIMIZE_BENCH=models cargo bench -p regionink-optimize --bench optimize   # only the models
//!   OPTIMIZE_BENCH=growth cargo bench -p regionink-optimize --bench optimize   # only R's growth
//!   OPTIMIZE_BENCH=car cargo bench -p regionink-optimize --bench optimize      # only the car-scale drawing
//!   OPTIMIZE_BENCH=tolerance cargo bench -p regionink-optimize --bench optimize # only the 10,000-curve terms
//!
//! The car-scale drawing is `regionink_planar::synthetic::busy_drawing`, the planar bench's
//! (1920 x 1080, 2x buffers; ~1,000 curves and ~300 regions after prefilter), so the figures
//! need nothing from ../shared.

use std::path::Path;
use std::time::Instant;

use regionink_core::{Buffers, Context, Lines, PlanarMap};
use regionink_optimize::objective::{Objective, Term};
use regionink_optimize::optimizer::{OptimizeParams, run};
use regionink_optimize::region::{RegionGradient, exact};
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
    // The whole run, median of 3 (the machine's timings wander by 10%), the full schedule and
    // stopping when done taken in turn.
    let full_schedule = OptimizeParams { stop_when_done: false, ..p.clone() };
    let (mut runs, mut full_runs) = (Vec::new(), Vec::new());
    let (mut priorities, mut full) = (None, None);
    for _ in 0..3 {
        let t = Instant::now();
        full = Some(run(&pre, &objective, &full_schedule, &mut |_| Ok(())).expect("optimize"));
        full_runs.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        priorities = Some(run(&pre, &objective, &p, &mut |_| Ok(())).expect("optimize"));
        runs.push(t.elapsed().as_secs_f64());
    }
    let (priorities, full) = (priorities.expect("three runs"), full.expect("three runs"));
    let rounds_run = priorities.history.last().map_or(0, |r| r.round);
    println!(
        "  full schedule {:.2} s; stop when done {:.2} s after {rounds_run} of {} rounds; kept sets differ in {} of {} \
         variables",
        median(full_runs),
        median(runs.clone()),
        p.rounds,
        kept_difference(&priorities.z, &full.z),
        priorities.z.len()
    );
    let (t_fastest, t_run) = (runs.iter().copied().fold(f64::INFINITY, f64::min), median(runs));
    let t = Instant::now();
    let s = threshold(&pre, &priorities, buffers, 0.1, 0).expect("threshold");
    let t_threshold = t.elapsed().as_secs_f64();
    let steps = rounds_run * p.steps;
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

/// Variables kept (z >= tau) by one run and not the other.
fn kept_difference(a: &[f32], b: &[f32]) -> usize {
    let tau = regionink_planar::threshold::TAU;
    a.iter().zip(b).filter(|(a, b)| (**a >= tau) != (**b >= tau)).count()
}

/// Milliseconds of `f`, median of `runs`.
fn time_ms(runs: usize, mut f: impl FnMut()) -> f64 {
    median(
        (0..runs)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    )
}

/// R, P and D per step, a whole step, and R's exact closure (the old implementation) beside the
/// bounded one, at the initial z and at the z after `later` rounds, without the whole run.
fn terms_only(label: &str, lines: &Lines, buffers: &Buffers, later: u32) {
    let map = planar_map(lines, buffers, &Default::default()).expect("planar map");
    let pre: PlanarMap = prefilter(&map, buffers, &PrefilterParams::default(), &|| Ok(())).expect("prefilter");
    let p = OptimizeParams { rounds: later, stop_when_done: false, ..Default::default() };
    let objective = Objective::new(&pre, p.settings_for(&pre).expect("settings"));
    let adjacencies = pre.variables.iter().filter(|v| !v.is_interior()).count();
    println!(
        "{label}: {} curves / {} regions / {adjacencies} region-pair variables",
        pre.curves.len(),
        pre.regions.len()
    );
    let after = run(&pre, &objective, &p, &mut |_| Ok(())).expect("optimize").z;
    let region = objective.region_cost().expect("R is on");
    for (at, z) in [("initial z".to_string(), pre.z.clone()), (format!("z after {later} rounds"), after)] {
        let mut grad = vec![0.0; z.len()];
        let step = time_ms(5, || {
            grad.iter_mut().for_each(|g| *g = 0.0);
            objective.evaluate(&z, Some(&mut grad));
        });
        let exact_r = time_ms(3, || {
            grad.iter_mut().for_each(|g| *g = 0.0);
            exact::evaluate(region, &z, RegionGradient::Path, Some(&mut grad));
        });
        let bounded = region.evaluate(&z, RegionGradient::Path, None);
        let reference = exact::evaluate(region, &z, RegionGradient::Path, None);
        println!(
            "  {at}: whole step (value + gradient) {step:.1} ms; R {:.1} ms (exact closure {exact_r:.1} ms, R within \
             {:.1e} of it), P {:.1} ms, D {:.1} ms",
            per_step(&objective, Term::Region, &z),
            (bounded - reference).abs() / reference.max(f64::MIN_POSITIVE),
            per_step(&objective, Term::Perceptual, &z),
            per_step(&objective, Term::Density, &z),
        );
        // R at other tolerances of the bounded closure: its time and its error (value, and the
        // gradient in the max norm relative to the exact gradient's largest entry).
        let mut g_exact = vec![0.0; z.len()];
        let reference = exact::evaluate(region, &z, RegionGradient::Path, Some(&mut g_exact));
        let scale = g_exact.iter().map(|g: &f64| g.abs()).fold(0.0, f64::max).max(f64::MIN_POSITIVE);
        for tolerance in [1e-4, 3e-4, 1e-3] {
            let loose = region.clone().with_tolerance(tolerance);
            let mut g = vec![0.0; z.len()];
            let ms = time_ms(5, || {
                g.iter_mut().for_each(|g| *g = 0.0);
                loose.evaluate(&z, RegionGradient::Path, Some(&mut g));
            });
            let value = loose.evaluate(&z, RegionGradient::Path, None);
            let interior = |v: &usize| z[*v] < 1.0;
            let worst = (0..z.len()).filter(interior).map(|v| (g[v] - g_exact[v]).abs()).fold(0.0, f64::max);
            println!(
                "    R at tolerance {tolerance:e}: {ms:.1} ms, value within {:.1e}, gradient within {:.1e}",
                (value - reference).abs() / reference.max(f64::MIN_POSITIVE),
                worst / scale
            );
        }
    }
}

/// How R's cost grows with the drawing: the bounded closure against the exact one at the z
/// after two rounds, on synthetic drawings from ~1,000 to ~10,000 curves, with the exponent b
/// of a power-law fit t ~ regions^b.
fn growth() {
    println!("R's growth with the drawing (value + gradient at the z after 2 rounds):");
    let mut points = Vec::new();
    for (rows, cols, strokes) in [(14, 19, 450), (24, 33, 900), (34, 46, 1600), (46, 63, 2500)] {
        let (lines, buffers) = regionink_planar::synthetic::busy_drawing_with(rows, cols, strokes);
        let map = planar_map(&lines, &buffers, &Default::default()).expect("planar map");
        let pre = prefilter(&map, &buffers, &PrefilterParams::default(), &|| Ok(())).expect("prefilter");
        let p = OptimizeParams { rounds: 2, stop_when_done: false, ..Default::default() };
        let objective = Objective::new(&pre, p.settings_for(&pre).expect("settings"));
        let z = run(&pre, &objective, &p, &mut |_| Ok(())).expect("optimize").z;
        let region = objective.region_cost().expect("R is on");
        let mut grad = vec![0.0; z.len()];
        let bounded = time_ms(5, || {
            region.evaluate(&z, RegionGradient::Path, Some(&mut grad));
        });
        let exact_ms = time_ms(3, || {
            exact::evaluate(region, &z, RegionGradient::Path, Some(&mut grad));
        });
        println!(
            "  {} curves / {} regions: bounded {bounded:.1} ms, exact {exact_ms:.1} ms",
            pre.curves.len(),
            pre.regions.len()
        );
        points.push((pre.regions.len() as f64, bounded, exact_ms));
    }
    let fit = |t: &dyn Fn(&(f64, f64, f64)) -> f64| {
        let (first, last) = (points[0], points[points.len() - 1]);
        (t(&last) / t(&first)).ln() / (last.0 / first.0).ln()
    };
    println!("  growth exponent (first to last): bounded {:.2}, exact {:.2}", fit(&|p| p.1), fit(&|p| p.2));
}

/// Every model in ../shared/models to the end, the full schedule against stopping when done.
fn models() {
    let Some(dir) = regionink_scene::reference::models_dir() else { return };
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("models folder")
        .filter_map(|e| {
            let folder = e.ok()?.path();
            std::fs::read_dir(&folder)
                .ok()?
                .filter_map(|f| f.ok().map(|f| f.path()))
                .find(|f| matches!(f.extension().and_then(|x| x.to_str()), Some("glb" | "gltf" | "obj")))
        })
        .collect();
    files.sort();
    println!("stop when done against the full 80 x 5 schedule, every model in {}:", dir.display());
    for file in files {
        let name = file.strip_prefix(&dir).unwrap_or(&file).display().to_string();
        let Some((lines, buffers)) = model(&name) else {
            println!("  {name}: does not load or draw with the bench's camera");
            continue;
        };
        let map = planar_map(&lines, &buffers, &Default::default()).expect("planar map");
        let pre = prefilter(&map, &buffers, &PrefilterParams::default(), &|| Ok(())).expect("prefilter");
        let p = OptimizeParams::default();
        let objective = Objective::new(&pre, p.settings_for(&pre).expect("settings"));
        let t = Instant::now();
        let full = run(&pre, &objective, &OptimizeParams { stop_when_done: false, ..p.clone() }, &mut |_| Ok(()))
            .expect("optimize");
        let t_full = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let early = run(&pre, &objective, &p, &mut |_| Ok(())).expect("optimize");
        let t_early = t.elapsed().as_secs_f64();
        let (a, b) = (
            threshold(&pre, &full, &buffers, 0.1, 0).expect("threshold"),
            threshold(&pre, &early, &buffers, 0.1, 0).expect("threshold"),
        );
        println!(
            "  {name}: {} variables; full {t_full:.2} s, stop when done {t_early:.2} s after {} rounds; kept sets \
             differ in {} variables; thresholded {} / {} curves / regions (full) vs {} / {}",
            pre.variables.len(),
            early.history.last().map_or(0, |r| r.round),
            kept_difference(&early.z, &full.z),
            a.map.curves.len(),
            a.map.regions.len(),
            b.map.curves.len(),
            b.map.regions.len(),
        );
    }
}

fn main() {
    match std::env::var("OPTIMIZE_BENCH").as_deref() {
        Ok("models") => return models(),
        Ok("growth") => return growth(),
        Ok("tolerance") => {
            let (lines, buffers) = regionink_planar::synthetic::busy_drawing_with(46, 63, 2500);
            return terms_only("10,000-curve synthetic drawing", &lines, &buffers, 2);
        }
        Ok("car") => {
            let (lines, buffers) = regionink_planar::synthetic::busy_drawing();
            return bench("car-scale synthetic drawing", &lines, &buffers);
        }
        _ => {}
    }
    let (lines, buffers) = regionink_planar::synthetic::busy_drawing();
    bench("car-scale synthetic drawing", &lines, &buffers);
    // The scale suite's 10,000-curve drawing.
    let (lines, buffers) = regionink_planar::synthetic::busy_drawing_with(46, 63, 2500);
    terms_only("10,000-curve synthetic drawing", &lines, &buffers, 2);
    let (lines, buffers) = procedural();
    bench("procedural scene", &lines, &buffers);
    if let Some((lines, buffers)) = model("GlassVaseFlowers/GlassVaseFlowers.glb") {
        bench("GlassVaseFlowers (../shared/models)", &lines, &buffers);
    }
    if let Some((lines, buffers)) = model("Box/Box.glb") {
        bench("Box (../shared/models): nothing to decide", &lines, &buffers);
    }
    growth();
    models();
    println!("peak RSS (VmHWM): {}", peak_rss());
}
