//! A many-instance scene (issue 17): one model from `../shared/models` written as a GLB whose
//! K x K nodes all place the same mesh (real glTF instancing, translations under one parent
//! node), then the pipeline up to the prefilter on it, stage by stage: load, camera,
//! render_buffers, extract_lines, planar_map, prefilter, each with its time (median of the runs)
//! and peak RSS, and the counts of the planar map before and after the prefilter.
//!
//!   cargo bench -p regionink-planar --bench many_instances
//!   MANY_INSTANCES_K=7 MANY_INSTANCES_RUNS=5 cargo bench -p regionink-planar --bench many_instances
//!   MANY_INSTANCES_WRITE=/tmp/grid.glb cargo bench -p regionink-planar --bench many_instances
//!
//! Environment:
//! - `MANY_INSTANCES_K` (default 5): the grid side, K x K instances;
//! - `MANY_INSTANCES_RUNS` (default 3): the pipeline runs, each stage's median reported;
//! - `MANY_INSTANCES_MODEL`: a model file to instance instead of the default (ToyCar if
//!   `../shared/models` has it, else `plane_holes`, the only vehicle there);
//! - `MANY_INSTANCES_SUBDIVIDE`: midpoint subdivisions of the model before it is written
//!   (default: as many as bring it to 60,000 triangles, so 25 instances make ~1.7M or more);
//! - `MANY_INSTANCES_WRITE=path`: only write the GLB there and print the `regionink run`
//!   command for the whole graph on it.
//!
//! The GLB goes to Cargo's target tmp folder unless `MANY_INSTANCES_WRITE` says where; nothing
//! is written into the repository. Without `../shared/models` the bench says so and exits 0.
//! Peak RSS is the process's high-water mark over the stage (VmHWM, reset before each stage
//! through /proc/self/clear_refs), so it includes what earlier stages still hold.

use std::path::{Path, PathBuf};
use std::time::Instant;

use regionink_core::{Context, MeshObject, PlanarMap, Scene};
use regionink_planar::{PrefilterParams, planar_map, prefilter};
use regionink_scene::UpAxis;
use regionink_scene::camera::{CameraParams, orbit};

/// Candidate models, best first: (file inside `models/`, its up axis).
const MODELS: [(&str, UpAxis); 3] = [
    ("ToyCar/ToyCar.glb", UpAxis::Y),
    ("ToyCar/glTF/ToyCar.gltf", UpAxis::Y),
    ("plane_holes/plane_holes.obj", UpAxis::Z),
];

/// Default subdivisions bring the instanced model to at least this many triangles.
const TARGET_TRIANGLES: usize = 60_000;

fn env_usize(name: &str, default: usize) -> Result<usize, String> {
    match std::env::var(name) {
        Ok(v) => v.trim().parse().map_err(|_| format!("{name}={v} is not a whole number")),
        Err(_) => Ok(default),
    }
}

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

/// The stages' costs over the runs: (stage, seconds per run, peak MB per run).
#[derive(Default)]
struct Costs(Vec<(&'static str, Vec<f64>, Vec<f64>)>);

impl Costs {
    fn measure<T>(&mut self, stage: &'static str, f: impl FnOnce() -> T) -> T {
        reset_peak();
        let t = Instant::now();
        let out = f();
        let (s, mb) = (t.elapsed().as_secs_f64(), peak_mb());
        match self.0.iter_mut().find(|c| c.0 == stage) {
            Some(c) => {
                c.1.push(s);
                c.2.push(mb);
            }
            None => self.0.push((stage, vec![s], vec![mb])),
        }
        out
    }

    fn print(&self) {
        let median = |v: &[f64]| {
            let mut v = v.to_vec();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        println!("| stage | median time | runs (s) | peak RSS |");
        println!("|---|---|---|---|");
        for (stage, secs, mb) in &self.0 {
            let runs: Vec<String> = secs.iter().map(|s| format!("{s:.3}")).collect();
            println!(
                "| {stage} | {:.3} s | {} | {:.0} MB |",
                median(secs),
                runs.join(" "),
                mb.iter().fold(0.0, |a: f64, &b| a.max(b))
            );
        }
    }
}

/// The model to instance, its up axis and its name, or `None` when `../shared/models` is absent.
fn pick_model() -> Result<Option<(PathBuf, UpAxis, String)>, String> {
    if let Ok(path) = std::env::var("MANY_INSTANCES_MODEL") {
        let path = PathBuf::from(path);
        if !path.is_file() {
            return Err(format!("MANY_INSTANCES_MODEL={} is not a file", path.display()));
        }
        let name = path.file_stem().map_or_else(|| "model".into(), |s| s.to_string_lossy().into_owned());
        return Ok(Some((path, UpAxis::Y, name)));
    }
    let Some(dir) = regionink_scene::reference::models_dir() else {
        return Ok(None);
    };
    for (file, up) in MODELS {
        let path = dir.join(file);
        if path.is_file() {
            let name = file.split('/').next().unwrap_or(file).to_string();
            return Ok(Some((path, up, name)));
        }
    }
    Err(format!("none of {:?} is in {}", MODELS.map(|m| m.0), dir.display()))
}

/// All objects of `scene` as one mesh (world positions, indices offset).
fn merged(scene: &Scene) -> MeshObject {
    let mut out = MeshObject { name: "model".into(), ..Default::default() };
    for o in &scene.objects {
        let base = out.positions.len() as u32;
        out.positions.extend_from_slice(&o.positions);
        out.triangles.extend(o.triangles.iter().map(|t| t.map(|i| i + base)));
    }
    out
}

/// A GLB of `mesh` placed `k` x `k` times on a grid in the XZ plane, every placement a child
/// node of one `grid` node, all referencing mesh 0.
fn grid_glb(mesh: &MeshObject, k: usize, name: &str) -> Vec<u8> {
    let (mut lo, mut hi) = (glam::Vec3::splat(f32::INFINITY), glam::Vec3::splat(f32::NEG_INFINITY));
    for p in &mesh.positions {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let step = 1.15 * f64::from((hi.x - lo.x).max(hi.z - lo.z));
    let mut bin: Vec<u8> = Vec::with_capacity(mesh.positions.len() * 12 + mesh.triangles.len() * 12);
    for p in &mesh.positions {
        for c in p.to_array() {
            bin.extend(c.to_le_bytes());
        }
    }
    let positions_len = bin.len();
    for t in &mesh.triangles {
        for i in t {
            bin.extend(i.to_le_bytes());
        }
    }
    let indices_len = bin.len() - positions_len;
    let mut nodes = vec![serde_json::json!({ "name": "grid", "children": (1..=k * k).collect::<Vec<_>>() })];
    for r in 0..k {
        for c in 0..k {
            let (x, z) = ((c as f64 - (k as f64 - 1.0) / 2.0) * step, (r as f64 - (k as f64 - 1.0) / 2.0) * step);
            nodes.push(serde_json::json!({ "name": format!("{name} {r} {c}"), "mesh": 0, "translation": [x, 0.0, z] }));
        }
    }
    let json = serde_json::json!({
        "asset": { "version": "2.0", "generator": "regionink many_instances bench" },
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": nodes,
        "meshes": [{ "name": name, "primitives": [{ "attributes": { "POSITION": 0 }, "indices": 1, "mode": 4 }] }],
        "buffers": [{ "byteLength": bin.len() }],
        "bufferViews": [
            { "buffer": 0, "byteOffset": 0, "byteLength": positions_len, "target": 34962 },
            { "buffer": 0, "byteOffset": positions_len, "byteLength": indices_len, "target": 34963 }
        ],
        "accessors": [
            { "bufferView": 0, "componentType": 5126, "count": mesh.positions.len(), "type": "VEC3",
              "min": lo.to_array(), "max": hi.to_array() },
            { "bufferView": 1, "componentType": 5125, "count": mesh.triangles.len() * 3, "type": "SCALAR" }
        ]
    });
    let mut json = serde_json::to_vec(&json).expect("JSON of plain values");
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((json.len() as u32).to_le_bytes());
    out.extend(0x4E4F_534Au32.to_le_bytes());
    out.extend(json);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(0x004E_4942u32.to_le_bytes());
    out.extend(bin);
    out
}

/// Writes the grid GLB to `path`; returns the instanced mesh's triangle count.
fn write_scene(model: &Path, up: UpAxis, name: &str, k: usize, path: &Path) -> Result<usize, String> {
    let ctx = Context::detached("bench", Path::new("."));
    let scene = regionink_scene::load_mesh::load_scene(&ctx, model, up).map_err(|e| e.message)?;
    let mut mesh = merged(&scene);
    let subdivisions = match std::env::var("MANY_INSTANCES_SUBDIVIDE") {
        Ok(_) => env_usize("MANY_INSTANCES_SUBDIVIDE", 0)?,
        Err(_) => (0..6).find(|&s| mesh.triangles.len() << (2 * s) >= TARGET_TRIANGLES).unwrap_or(6),
    };
    for _ in 0..subdivisions {
        mesh = regionink_scene::mesh_util::subdivide(&mesh);
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    std::fs::write(path, grid_glb(&mesh, k, name)).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    println!(
        "wrote {}: {name} ({} triangles after {subdivisions} subdivision(s)) placed {k} x {k} times",
        path.display(),
        mesh.triangles.len()
    );
    Ok(mesh.triangles.len())
}

/// What one run of the pipeline found.
struct Counts {
    triangles: usize,
    polylines: usize,
    line_vertices: usize,
    map: (usize, usize, usize),
    prefiltered: (usize, usize, usize),
}

fn counts(m: &PlanarMap) -> (usize, usize, usize) {
    (m.curves.len(), m.regions.len(), m.variables.len())
}

/// Load to prefilter on the GLB at `path`, each stage measured into `costs`.
fn run(costs: &mut Costs, path: &Path) -> Result<Counts, String> {
    let ctx = Context::detached("bench", Path::new("."));
    let scene = costs.measure("load_mesh", || regionink_scene::load_mesh::load_scene(&ctx, path, UpAxis::Y));
    let scene = scene.map_err(|e| e.message)?;
    let camera = costs.measure("camera", || orbit(&scene, &CameraParams::default())).map_err(|e| e.message)?;
    let buffers = costs
        .measure("render_buffers", || regionink_scene::rasterize_scene(&ctx, &scene, &camera, 2.0))
        .map_err(|e| e.message)?;
    let lines = costs
        .measure("extract_lines", || regionink_lines::extract(&ctx, &scene, &camera, &buffers, &Default::default()))
        .map_err(|e| e.message)?;
    let map =
        costs.measure("planar_map", || planar_map(&lines, &buffers, &Default::default())).map_err(|e| e.message)?;
    let pre = costs
        .measure("prefilter", || prefilter(&map, &buffers, &PrefilterParams::default(), &|| Ok(())))
        .map_err(|e| e.message)?;
    Ok(Counts {
        triangles: scene.triangle_count(),
        polylines: lines.polylines.len(),
        line_vertices: lines.vertex_count(),
        map: counts(&map),
        prefiltered: counts(&pre),
    })
}

fn main() -> Result<(), String> {
    let k = env_usize("MANY_INSTANCES_K", 5)?.max(1);
    let runs = env_usize("MANY_INSTANCES_RUNS", 3)?.max(1);
    let Some((model, up, name)) = pick_model()? else {
        println!("many_instances: ../shared/models is absent; nothing to measure");
        return Ok(());
    };
    let only_write = std::env::var_os("MANY_INSTANCES_WRITE").map(PathBuf::from);
    let path = only_write
        .clone()
        .unwrap_or_else(|| Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("many_instances_{name}_{k}x{k}.glb")));
    let path = std::path::absolute(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    write_scene(&model, up, &name, k, &path)?;
    println!("whole graph: regionink run graphs/simplify.ron --set model.path={}", path.display());
    if only_write.is_some() {
        return Ok(());
    }
    let threads = std::thread::available_parallelism().map_or(1, usize::from);
    println!("{runs} run(s), {threads} hardware thread(s), 1920 x 1080 orbit camera, 2x buffers\n");
    let mut costs = Costs::default();
    let mut last = None;
    for _ in 0..runs {
        last = Some(run(&mut costs, &path)?);
    }
    costs.print();
    let c = last.expect("at least one run");
    println!(
        "\n{} triangles; {} polylines ({} vertices); planar_map: {} curves / {} regions / {} variables; \
         prefilter: {} curves / {} regions / {} variables",
        c.triangles,
        c.polylines,
        c.line_vertices,
        c.map.0,
        c.map.1,
        c.map.2,
        c.prefiltered.0,
        c.prefiltered.1,
        c.prefiltered.2
    );
    Ok(())
}
