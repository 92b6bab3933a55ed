//! Times `render_buffers` (plain timing binary, no harness): the procedural scene, and a real
//! mesh (Duck.glb, subdivided 4 times: about 1.08M triangles), at 1920 x 1080 x depth_scale 2
//! (3840 x 2160 buffers). Run: `cargo bench -p regionink-scene --bench render`.

use std::path::Path;
use std::time::Instant;

use regionink_core::{Context, Scene};
use regionink_scene::camera::{CameraParams, orbit};
use regionink_scene::load_mesh::{UpAxis, load_scene};
use regionink_scene::mesh_util::subdivide;
use regionink_scene::procedural::{ProceduralParams, build};
use regionink_scene::rasterize_scene;

fn time(label: &str, scene: &Scene, runs: usize) {
    let ctx = Context::detached("bench", Path::new("."));
    let camera = orbit(scene, &CameraParams::default()).expect("camera");
    let _ = rasterize_scene(&ctx, scene, &camera, 2.0).expect("warm-up render");
    let mut best = f64::INFINITY;
    let mut total = 0.0;
    let mut coverage = 0.0;
    for _ in 0..runs {
        let t = Instant::now();
        let b = rasterize_scene(&ctx, scene, &camera, 2.0).expect("render");
        let s = t.elapsed().as_secs_f64();
        best = best.min(s);
        total += s;
        coverage = b.object.iter().filter(|&&o| o != 0).count() as f64 / b.object.len() as f64;
    }
    println!(
        "{label}: {} triangles, 3840x2160, coverage {:.3}: best {best:.3} s, mean {:.3} s over {runs} runs ({} threads)",
        scene.triangle_count(),
        coverage,
        total / runs as f64,
        rayon::current_num_threads()
    );
}

fn main() {
    // `cargo bench` passes `--bench`; nothing to parse.
    time("procedural (default)", &build(&ProceduralParams::default()), 10);
    let duck = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models/Duck/Duck.glb"));
    let big = if duck.exists() {
        let ctx = Context::detached("bench", Path::new("."));
        let mut s = load_scene(&ctx, duck, UpAxis::Y).expect("Duck loads");
        for _ in 0..4 {
            s.objects = s.objects.iter().map(subdivide).collect();
        }
        ("Duck.glb subdivided x4", s)
    } else {
        println!("(shared/models absent: using procedural detail 8 instead of the Duck)");
        ("procedural detail 8", build(&ProceduralParams { detail: 8, ..Default::default() }))
    };
    time(big.0, &big.1, 5);
    let mut tiny = big.1.clone();
    tiny.objects.iter_mut().for_each(|o| o.triangles.truncate(100_000));
    time("first 100k triangles of the same", &tiny, 10);
}
