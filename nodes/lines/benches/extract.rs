//! Times `render_buffers` and `extract_lines` separately (plain timing binary, no harness) at
//! 1920 x 1080 with 2x depth buffers (3840 x 2160), orbit camera azimuth 30, elevation 20:
//! scorpion (12.6k triangles, the size Freestyle needs ~0.1 s for), spot subdivided twice
//! (94k), Duck subdivided four times (1.08M), and the procedural scene. Prints the peak RSS of
//! the process (VmHWM) at the end. Run: `cargo bench -p regionink-lines --bench extract`.

use std::path::Path;
use std::time::Instant;

use regionink_core::{Context, Scene};
use regionink_lines::{ExtractLinesParams, extract_with_stats};
use regionink_scene::camera::{CameraParams, orbit};
use regionink_scene::load_mesh::{UpAxis, load_scene};
use regionink_scene::mesh_util::subdivide;
use regionink_scene::rasterize_scene;

fn best<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..runs {
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        last = Some(v);
    }
    (best, last.expect("runs > 0"))
}

fn time(label: &str, scene: &Scene, runs: usize, freestyle_s: Option<f64>) {
    let ctx = Context::detached("bench", Path::new("."));
    let camera = orbit(scene, &CameraParams::default()).expect("camera");
    let (t_render, buffers) = best(runs, || rasterize_scene(&ctx, scene, &camera, 2.0).expect("render"));
    let params = ExtractLinesParams::default();
    let (t_extract, (lines, stats)) =
        best(runs, || extract_with_stats(&ctx, scene, &camera, &buffers, &params).expect("extract"));
    let speedup = freestyle_s.map_or(String::new(), |f| format!("; Freestyle ~{f} s: {:.0}x faster", f / t_extract));
    println!(
        "{label}: {} triangles: render_buffers {t_render:.3} s, extract_lines {t_extract:.3} s (best of {runs}, {} threads); \
         {} candidate edges, {} pieces, {} polylines, {:.0} px{speedup}",
        scene.triangle_count(),
        rayon::current_num_threads(),
        stats.candidates.iter().sum::<usize>(),
        stats.pieces,
        lines.polylines.len(),
        lines.length_px(),
    );
}

fn peak_rss() -> String {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM"))
                .map(|l| l.split_whitespace().skip(1).collect::<Vec<_>>().join(" "))
        })
        .unwrap_or_else(|| "unknown".into())
}

fn main() {
    let models = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models"));
    let ctx = Context::detached("bench", Path::new("."));
    time("procedural (default)", &regionink_scene::procedural::build(&Default::default()), 10, None);
    if !models.is_dir() {
        println!("(shared/models absent: only the procedural scene; detail 8 stands in for the large mesh)");
        let big =
            regionink_scene::procedural::build(&regionink_scene::ProceduralParams { detail: 8, ..Default::default() });
        time("procedural detail 8", &big, 3, None);
        println!("peak RSS (VmHWM): {}", peak_rss());
        return;
    }
    let load = |f: &str| load_scene(&ctx, &models.join(f), UpAxis::Y).expect("model loads");
    time("scorpion", &load("scorpion/scorpion_low_resolution.obj"), 10, Some(0.0947));
    let mut spot = load("spot/spot.obj");
    for _ in 0..2 {
        spot.objects = spot.objects.iter().map(subdivide).collect();
    }
    time("spot subdivided x2", &spot, 10, None);
    drop(spot);
    let mut duck = load("Duck/Duck.glb");
    for _ in 0..4 {
        duck.objects = duck.objects.iter().map(subdivide).collect();
    }
    time("Duck subdivided x4", &duck, 5, Some(5.5));
    println!("peak RSS (VmHWM): {}", peak_rss());
}
