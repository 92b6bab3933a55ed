//! `Material` fills on textured real models, mesh to picture: every filled region of the
//! simplified drawing shows, in the composited PNG, the mean of the model's rendered base colour
//! (the albedo buffer, averaged in linear light) over that region's pixels, within 8/255 (the
//! issue's bar); `Shaded(base: Material)` starts from the same colour; and a scene without
//! materials fills white. Needs `../shared/models` (skips outside CI without it).

use std::path::Path;

use regionink_core::material::linear_to_srgb;
use regionink_core::{Buffers, Context, Simplified};
use regionink_optimize::optimizer::{OptimizeParams, optimize};
use regionink_planar::threshold::threshold;
use regionink_planar::{PrefilterParams, planar_map, prefilter};
use regionink_scene::camera::{CameraParams, orbit};
use regionink_scene::load_mesh::{UpAxis, load_scene};
use regionink_stylize::composite::rasterize_styled;
use regionink_stylize::style::{Base, Light, RegionStyle, StyleParams, stylize};

/// The model simplified at 960 x 540 (alpha 17.5, the paper's 35 at 1920 x 1080).
fn simplified(path: &Path) -> (Buffers, Simplified) {
    let ctx = Context::detached("test", path.parent().unwrap());
    let scene = load_scene(&ctx, path, UpAxis::Y).unwrap();
    let camera = orbit(&scene, &CameraParams { width: 960, height: 540, ..Default::default() }).unwrap();
    let buffers = regionink_scene::rasterize_scene(&ctx, &scene, &camera, 2.0).unwrap();
    let lines = regionink_lines::extract(&ctx, &scene, &camera, &buffers, &Default::default()).unwrap();
    let map = planar_map(&lines, &buffers, &Default::default()).unwrap();
    let pre = prefilter(&map, &buffers, &PrefilterParams { alpha: 17.5, ..Default::default() }, &|| Ok(())).unwrap();
    let p = OptimizeParams { alpha: Some(17.5), rounds: 40, ..Default::default() };
    let s = threshold(&pre, &optimize(&pre, &p, &mut |_| Ok(())).unwrap(), &buffers, 0.1, 1).unwrap();
    (buffers, s)
}

/// Per region, the mean albedo of its object pixels in sRGB (averaged in linear light), or in
/// sRGB space, computed here from the buffers and the label image alone.
fn expected(buffers: &Buffers, s: &Simplified, linear: bool) -> Vec<Option<[f64; 3]>> {
    let n = s.map.regions.len();
    let mut sums = vec![([0.0f64; 3], 0usize); n];
    for (i, &l) in s.map.labels.labels.iter().enumerate() {
        if buffers.is_background(i) {
            continue;
        }
        let a = buffers.albedo_at(i);
        let e = &mut sums[l as usize];
        for k in 0..3 {
            e.0[k] += if linear { f64::from(a[k]) } else { f64::from(linear_to_srgb(a[k])) };
        }
        e.1 += 1;
    }
    sums.into_iter()
        .map(|(sum, count)| {
            (count > 0).then(|| {
                let mean = sum.map(|v| v / count as f64);
                if linear { mean.map(|v| f64::from(linear_to_srgb(v as f32))) } else { mean }
            })
        })
        .collect()
}

/// Per region with enough interior, the mean absolute difference (sRGB units, mean over the
/// channels) between the picture's pixels well inside it and `want`.
fn fill_errors(
    buffers: &Buffers,
    s: &Simplified,
    rgba: &[u8],
    width: u32,
    want: &[Option<[f64; 3]>],
) -> Vec<(usize, f64)> {
    let labels = &s.map.labels;
    let (lw, lh) = (labels.width as i64, labels.height as i64);
    let scale = f64::from(labels.scale);
    let height = rgba.len() as u32 / 4 / width;
    let label_at =
        |x: i64, y: i64| (x >= 0 && y >= 0 && x < lw && y < lh).then(|| labels.labels[(y * lw + x) as usize]);
    let mut sums = vec![(0.0f64, 0usize); want.len()];
    // Image pixels whose label neighbourhood (5 image px around, clear of strokes and their
    // anti-aliasing) is one region, on object pixels.
    let reach = (5.0 * scale) as i64;
    for y in 0..height as i64 {
        for x in 0..width as i64 {
            let (bx, by) = ((x as f64 * scale) as i64, (y as f64 * scale) as i64);
            let Some(l) = label_at(bx, by) else { continue };
            if buffers.is_background((by * lw + bx) as usize) {
                continue;
            }
            let inside = (-reach..=reach)
                .step_by(2)
                .all(|dy| (-reach..=reach).step_by(2).all(|dx| label_at(bx + dx, by + dy) == Some(l)));
            let Some(w) = want[l as usize] else { continue };
            if !inside {
                continue;
            }
            let p = &rgba[((y * i64::from(width) + x) * 4) as usize..][..3];
            let diff: f64 = (0..3).map(|k| (f64::from(p[k]) - w[k]).abs()).sum::<f64>() / 3.0;
            sums[l as usize].0 += diff;
            sums[l as usize].1 += 1;
        }
    }
    sums.into_iter().enumerate().filter(|(_, (_, n))| *n >= 20).map(|(r, (sum, n))| (r, sum / n as f64)).collect()
}

#[test]
fn material_fills_show_the_models_own_paint() {
    let Some(models) = regionink_scene::reference::models_dir() else { return };
    for model in ["Duck/Duck.glb", "Fox/Fox.glb", "Box/Box.glb", "Suzanne/Suzanne.gltf"] {
        let (buffers, s) = simplified(&models.join(model));
        assert!(!buffers.albedo.is_empty(), "{model} has materials");
        let styled = stylize(&s, &StyleParams { regions: RegionStyle::Material, ..Default::default() }, None);
        let (width, _, rgba) = rasterize_styled(&styled, 1.0).unwrap();
        let want = expected(&buffers, &s, true);
        let errors = fill_errors(&buffers, &s, &rgba, width, &want);
        assert!(!errors.is_empty(), "{model}: no region measured");
        let worst = errors.iter().map(|e| e.1).fold(0.0, f64::max);
        let srgb_mean = expected(&buffers, &s, false);
        let srgb_gap = fill_errors(&buffers, &s, &rgba, width, &srgb_mean).iter().map(|e| e.1).fold(0.0, f64::max);
        println!(
            "{model}: {} regions measured, worst fill error {worst:.2}/255 (against an sRGB-space mean: {srgb_gap:.2}/255)",
            errors.len()
        );
        assert!(worst <= 8.0, "{model}: a region's fill is {worst:.1}/255 from its mean base colour: {errors:?}");
    }
}

#[test]
fn shaded_material_starts_from_the_paint_and_no_materials_fill_white() {
    let Some(models) = regionink_scene::reference::models_dir() else { return };
    let (_, s) = simplified(&models.join("Box/Box.glb"));
    // Lit head-on by a light of intensity 1 with no ambient, a face keeps its paint times the
    // cosine: Box's red (0.8 linear) never turns green or blue.
    let lit = StyleParams {
        regions: RegionStyle::Shaded {
            base: Base::Material,
            lights: vec![Light { direction: [0.3, 0.6, 0.7], colour: [255, 255, 255], intensity: 1.0 }],
            ambient: 0.2,
        },
        ..Default::default()
    };
    let styled = stylize(&s, &lit, None);
    let filled: Vec<_> = styled.fills.iter().collect();
    assert!(!filled.is_empty());
    for f in &filled {
        assert!(f.colour[0] > 40 && f.colour[1] == 0 && f.colour[2] == 0, "{:?}", f.colour);
    }
    assert!(s.regions.iter().any(|r| r.albedo.is_some()));

    // The procedural scene has no materials: Material fills are white.
    let ctx = Context::detached("test", Path::new("."));
    let scene = regionink_scene::procedural::build(&Default::default());
    let camera = orbit(&scene, &CameraParams { width: 320, height: 180, ..Default::default() }).unwrap();
    let buffers = regionink_scene::rasterize_scene(&ctx, &scene, &camera, 2.0).unwrap();
    assert!(buffers.albedo.is_empty());
    let lines = regionink_lines::extract(&ctx, &scene, &camera, &buffers, &Default::default()).unwrap();
    let map = planar_map(&lines, &buffers, &Default::default()).unwrap();
    let s = regionink_stylize::stage::unsimplified(&map, &buffers, 1).unwrap();
    let styled = stylize(&s, &StyleParams { regions: RegionStyle::Material, ..Default::default() }, None);
    assert!(!styled.fills.is_empty() && styled.fills.iter().all(|f| f.colour[..3] == [255, 255, 255]));
}
