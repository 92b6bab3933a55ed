//! Stylization on the procedural scene, mesh to picture: what a user relies on. Fills stay inside
//! the drawing's closed regions and meet their strokes (measured on the rendered pictures, for
//! every look, after wobble and smoothing), while the naive comparison does not; the SVG renders
//! (resvg) to the PNG; the same parameters give the same bytes; snapshots of each look.

use std::path::Path;
use std::sync::OnceLock;

use regionink_core::{Buffers, Context, PlanarMap, Simplified, Styled, Value};
use regionink_optimize::Ablation;
use regionink_optimize::optimizer::{OptimizeParams, optimize};
use regionink_planar::threshold::threshold;
use regionink_planar::{PrefilterParams, planar_map, prefilter};
use regionink_scene::camera::{CameraParams, orbit};
use regionink_stylize::composite::{SvgStrokes, rasterize_styled, styled_svg};
use regionink_stylize::stage::{encode_png, unsimplified};
use regionink_stylize::style::{Base, Light, NoiseSpace, RegionStyle, StrokeModifier, StyleParams, stylize};

struct Drawings {
    original: PlanarMap,
    ours: Simplified,
    naive: Simplified,
    original_regions: Simplified,
}

/// The procedural scene at 960 x 540 (alpha 17.5, the paper's 35 at 1920 x 1080): our
/// simplification, and the naive one (one z per curve, P + D, no prefilter: paper figure 9a).
fn drawings() -> &'static Drawings {
    static CELL: OnceLock<Drawings> = OnceLock::new();
    CELL.get_or_init(|| {
        let ctx = Context::detached("test", Path::new("."));
        let scene = regionink_scene::procedural::build(&Default::default());
        let camera = orbit(&scene, &CameraParams { width: 960, height: 540, ..Default::default() }).unwrap();
        let buffers: Buffers = regionink_scene::rasterize_scene(&ctx, &scene, &camera, 2.0).unwrap();
        let lines = regionink_lines::extract(&ctx, &scene, &camera, &buffers, &Default::default()).unwrap();
        let original = planar_map(&lines, &buffers, &Default::default()).unwrap();
        let pre =
            prefilter(&original, &buffers, &PrefilterParams { alpha: 17.5, ..Default::default() }, &|| Ok(())).unwrap();
        let p = OptimizeParams { alpha: Some(17.5), rounds: 40, ..Default::default() };
        let ours = threshold(&pre, &optimize(&pre, &p, &mut |_| Ok(())).unwrap(), &buffers, 0.1, 1).unwrap();
        let naive_p = OptimizeParams { ablation: Ablation::NoRegionGrouping, ..p };
        let naive =
            threshold(&original, &optimize(&original, &naive_p, &mut |_| Ok(())).unwrap(), &buffers, 0.1, 1).unwrap();
        let original_regions = unsimplified(&original, &buffers, 1).unwrap();
        Drawings { original, ours, naive, original_regions }
    })
}

fn lights() -> Vec<Light> {
    vec![
        Light { direction: [-0.5, 0.8, 0.4], colour: [255, 244, 230], intensity: 0.75 },
        Light { direction: [0.7, 0.2, 0.6], colour: [190, 210, 255], intensity: 0.35 },
    ]
}

/// The looks of the gallery (graphs/gallery), at this test's scale.
fn looks() -> Vec<(&'static str, StyleParams)> {
    let ink = StrokeModifier::Colour([28, 28, 32]);
    vec![
        ("transferred", StyleParams::default()),
        (
            "palette",
            StyleParams {
                regions: RegionStyle::Palette(vec![[244, 208, 160], [160, 200, 236], [196, 230, 170], [236, 170, 180]]),
                ..StyleParams::default()
            },
        ),
        (
            "shaded",
            StyleParams {
                regions: RegionStyle::Shaded { base: Base::Flat([222, 196, 160]), lights: lights(), ambient: 0.25 },
                ..StyleParams::default()
            },
        ),
        (
            "toon",
            StyleParams {
                regions: RegionStyle::Toon { base: Base::Transferred, lights: lights(), ambient: 0.3, bands: 3 },
                strokes: vec![StrokeModifier::Smooth { radius: 3.0 }, StrokeModifier::Width(3.0), ink.clone()],
                ..StyleParams::default()
            },
        ),
        (
            "sketchy",
            StyleParams {
                strokes: vec![
                    StrokeModifier::Smooth { radius: 1.5 },
                    StrokeModifier::Wobble { amplitude: 3.0, wavelength: 40.0, seed: 2, space: NoiseSpace::Screen },
                    StrokeModifier::Width(1.6),
                    StrokeModifier::Taper { length: 12.0, min: 0.5 },
                    StrokeModifier::Sketchy {
                        passes: 3,
                        jitter: 1.2,
                        overshoot: 4.0,
                        seed: 1,
                        space: NoiseSpace::Screen,
                    },
                    ink,
                    StrokeModifier::Opacity(0.85),
                ],
                regions: RegionStyle::Palette(vec![[250, 226, 190], [200, 222, 246], [214, 240, 200]]),
                ..StyleParams::default()
            },
        ),
    ]
}

/// Coverage (alpha, 0 to 1) of a scene's fills alone and strokes alone (first pass: the line
/// the fills meet), at scale 1.
fn coverage(styled: &Styled) -> (Vec<f32>, Vec<f32>, usize, usize) {
    let fills = Styled { strokes: Vec::new(), paper: [0; 4], ..styled.clone() };
    let strokes = Styled {
        fills: Vec::new(),
        paper: [0; 4],
        strokes: styled.strokes.iter().filter(|s| s.pass == 0).cloned().collect(),
        ..styled.clone()
    };
    let alpha = |s: &Styled| {
        let (w, h, px) = rasterize_styled(s, 1.0).unwrap();
        (px.chunks_exact(4).map(|p| f32::from(p[3]) / 255.0).collect::<Vec<f32>>(), w as usize, h as usize)
    };
    let (f, w, h) = alpha(&fills);
    let (s, _, _) = alpha(&strokes);
    (f, s, w, h)
}

/// Fill pixels outside the regions the strokes close: flood from the frame through pixels no
/// stroke touches (strokes thickened by a pixel, so a hairline's anti-aliasing holds), then
/// count fill pixels the flood reached.
fn spill(styled: &Styled) -> usize {
    let (fill, stroke, w, h) = coverage(styled);
    let wall: Vec<bool> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            (y.saturating_sub(1)..(y + 2).min(h))
                .any(|yy| (x.saturating_sub(1)..(x + 2).min(w)).any(|xx| stroke[yy * w + xx] > 0.1))
        })
        .collect();
    let mut outside = vec![false; w * h];
    let mut stack: Vec<usize> =
        (0..w).flat_map(|x| [x, (h - 1) * w + x]).chain((0..h).flat_map(|y| [y * w, y * w + w - 1])).collect();
    while let Some(i) = stack.pop() {
        if outside[i] || wall[i] {
            continue;
        }
        outside[i] = true;
        let (x, y) = (i % w, i / w);
        if x > 0 {
            stack.push(i - 1);
        }
        if x + 1 < w {
            stack.push(i + 1);
        }
        if y > 0 {
            stack.push(i - w);
        }
        if y + 1 < h {
            stack.push(i + w);
        }
    }
    (0..w * h).filter(|&i| outside[i] && fill[i] > 0.5).count()
}

/// Fill pixels not under a line (fill coverage above 1/2, stroke below 1/4) next to paper (no
/// fill, no stroke): places where a fill does not meet its stroke. (A fill pixel a line mostly
/// covers may touch the paper beyond a hairline: that is no gap.)
fn gaps(styled: &Styled) -> usize {
    let (fill, stroke, w, h) = coverage(styled);
    let paper = |i: usize| fill[i] < 0.05 && stroke[i] < 0.05;
    (0..w * h)
        .filter(|&i| {
            if fill[i] <= 0.5 || stroke[i] >= 0.25 {
                return false;
            }
            let (x, y) = (i % w, i / w);
            (x > 0 && paper(i - 1))
                || (x + 1 < w && paper(i + 1))
                || (y > 0 && paper(i - w))
                || (y + 1 < h && paper(i + w))
        })
        .count()
}

#[test]
fn fills_stay_inside_the_closed_regions_and_meet_their_strokes_in_every_look() {
    let d = drawings();
    assert!(d.ours.map.curves.len() < d.original.curves.len());
    for (name, style) in looks() {
        let styled = stylize(&d.ours, &style, None);
        if !matches!(style.regions, RegionStyle::None) {
            assert!(!styled.fills.is_empty(), "{name}: no fills");
        }
        // Chaining joins curves: fewer first-pass strokes than curves.
        let first = styled.strokes.iter().filter(|s| s.pass == 0).count();
        assert!(first < d.ours.map.curves.len(), "{name}: {first} strokes for {} curves", d.ours.map.curves.len());
        if std::env::var_os("STYLIZE_DEBUG").is_some() {
            let (w, h, px) = rasterize_styled(&styled, 1.0).unwrap();
            std::fs::write(format!("/tmp/stylize-{name}.png"), encode_png(w, h, &px).unwrap()).unwrap();
        }
        assert_eq!(spill(&styled), 0, "{name}: fill pixels outside the closed regions");
        assert_eq!(gaps(&styled), 0, "{name}: fills that do not meet their strokes");
    }
}

#[test]
fn the_naive_comparison_spills_and_leaves_gaps() {
    let d = drawings();
    // Figure 8b: the naive simplification's lines over the original regions.
    let style = looks().remove(4).1;
    let naive = stylize(&d.naive, &style, Some(&d.original_regions));
    let (s, g) = (spill(&naive), gaps(&naive));
    assert!(s > 0 && g > 100, "the naive drawing should be inconsistent: spill {s}, gaps {g}");
    // And ours, same look, is not.
    let ours = stylize(&d.ours, &style, None);
    assert_eq!((spill(&ours), gaps(&ours)), (0, 0));
}

/// Mean over pixels of the largest channel difference (0-255) between the PNG of `styled` at
/// `scale` and `doc` rendered by resvg at that scale, and how many pixels differ by more than 48.
fn svg_against_png(styled: &Styled, doc: &str, scale: f32) -> (f64, usize, u32) {
    let tree = resvg::usvg::Tree::from_str(doc, &Default::default()).unwrap();
    let (w, h, png) = rasterize_styled(styled, f64::from(scale)).unwrap();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(w, h).unwrap();
    resvg::render(&tree, resvg::tiny_skia::Transform::from_scale(scale, scale), &mut pixmap.as_mut());
    // resvg's pixels are premultiplied; everything here is opaque (white paper).
    let (mut total, mut far) = (0u64, 0usize);
    for (a, b) in png.chunks_exact(4).zip(pixmap.data().chunks_exact(4)) {
        let diff = (0..3).map(|c| a[c].abs_diff(b[c])).max().unwrap();
        total += u64::from(diff);
        far += usize::from(diff > 48);
    }
    (total as f64 / f64::from(w * h), far, w * h)
}

#[test]
fn the_svg_renders_to_the_png() {
    let d = drawings();
    for (name, style) in looks() {
        let styled = stylize(&d.ours, &style, None);
        let doc = styled_svg(&styled, SvgStrokes::Outlines);
        for scale in [1.0f32, 0.5] {
            let (mean, far, pixels) = svg_against_png(&styled, &doc, scale);
            eprintln!("{name} outlines at {scale}: mean {mean:.3}, {far} pixels beyond 48");
            assert!(mean < 0.5, "{name} at {scale}: mean difference {mean}");
            assert!(far * 1000 < pixels as usize, "{name} at {scale}: {far} pixels differ by more than 48");
        }
        // One path per region and per stroke, with ids naming them, in three layers.
        assert_eq!(doc.matches("<path id=\"region-").count(), styled.fills.len());
        assert_eq!(doc.matches("<path id=\"curves-").count(), styled.strokes.len());
        for layer in ["paper", "fills", "strokes"] {
            let g = format!("<g inkscape:groupmode=\"layer\" inkscape:label=\"{layer}\" id=\"layer-{layer}\"");
            assert_eq!(doc.matches(&g).count(), 1, "{name}: layer {layer}");
        }
    }
}

#[test]
fn centre_lines_render_close_to_the_png_and_keep_the_profile() {
    let d = drawings();
    for (name, style) in looks() {
        let styled = stylize(&d.ours, &style, None);
        let doc = styled_svg(&styled, SvgStrokes::CentreLines);
        // One width stands for a tapered profile: looser than the outlines' (0.1 to 0.3 here
        // where outlines give 0.001; a look without taper matches as closely as outlines).
        let (mean, far, pixels) = svg_against_png(&styled, &doc, 1.0);
        eprintln!("{name} centre lines: mean {mean:.3}, {far} pixels beyond 48 of {pixels}");
        assert!(mean < 0.6, "{name}: mean difference {mean}");
        assert!(far * 200 < pixels as usize, "{name}: {far} pixels differ by more than 48");
        // The same ids and layers as the outlines, each stroke a centre line with its profile.
        let outlines = styled_svg(&styled, SvgStrokes::Outlines);
        let ids =
            |doc: &str| doc.split(" id=\"").skip(1).map(|s| s[..s.find('"').unwrap()].to_string()).collect::<Vec<_>>();
        assert_eq!(ids(&doc), ids(&outlines), "{name}");
        let tree = roxml(&doc);
        let lines: Vec<_> = tree.descendants().filter(|n| n.attribute("data-widths").is_some()).collect();
        assert_eq!(lines.len(), styled.strokes.len(), "{name}");
        for (node, stroke) in lines.iter().zip(&styled.strokes) {
            assert_eq!(node.attribute("fill"), Some("none"));
            assert_eq!(node.attribute("stroke-linecap"), Some("round"));
            assert_eq!(node.attribute("stroke-linejoin"), Some("round"));
            let widths: Vec<f32> =
                node.attribute("data-widths").unwrap().split(' ').map(|w| w.parse().unwrap()).collect();
            assert_eq!(widths.len(), stroke.points.len());
            assert!(widths.iter().zip(&stroke.widths).all(|(a, b)| (a - b).abs() <= 5e-4));
            let width: f64 = node.attribute("stroke-width").unwrap().parse().unwrap();
            let (lo, hi) = stroke.widths.iter().fold((f32::MAX, 0f32), |(lo, hi), &w| (lo.min(w), hi.max(w)));
            assert!(width >= f64::from(lo) - 1e-3 && width <= f64::from(hi) + 1e-3, "{name}: {width} in {lo}..{hi}");
            let d = node.attribute("d").unwrap();
            let commands = if stroke.points.len() == 1 { 2 } else { stroke.points.len() };
            assert_eq!(d.matches(['M', 'L']).count(), commands, "{name}");
            assert_eq!(d.ends_with('Z'), stroke.closed && stroke.points.len() >= 3, "{name}");
        }
    }
}

fn roxml(doc: &str) -> roxmltree::Document<'_> {
    roxmltree::Document::parse(doc).unwrap()
}

#[test]
fn same_parameters_give_the_same_bytes() {
    let d = drawings();
    for (name, style) in looks() {
        let a = stylize(&d.ours, &style, None);
        let b = stylize(&d.ours, &style, None);
        for mode in [SvgStrokes::Outlines, SvgStrokes::CentreLines] {
            assert_eq!(styled_svg(&a, mode), styled_svg(&b, mode), "{name}");
        }
        assert_eq!(rasterize_styled(&a, 0.5).unwrap().2, rasterize_styled(&b, 0.5).unwrap().2, "{name}");
    }
    // A different seed changes a wobbled drawing.
    let mut style = looks().remove(4).1;
    let a = styled_svg(&stylize(&d.ours, &style, None), SvgStrokes::Outlines);
    style.strokes[1] = StrokeModifier::Wobble { amplitude: 3.0, wavelength: 40.0, seed: 3, space: NoiseSpace::Screen };
    assert_ne!(a, styled_svg(&stylize(&d.ours, &style, None), SvgStrokes::Outlines));
}

#[test]
fn shading_follows_the_normals_and_the_lights() {
    let d = drawings();
    let shaded = |lights: Vec<Light>| {
        let style = StyleParams {
            regions: RegionStyle::Shaded { base: Base::Flat([200, 200, 200]), lights, ambient: 0.2 },
            ..StyleParams::default()
        };
        stylize(&d.ours, &style, None).fills.iter().map(|f| f.colour).collect::<Vec<_>>()
    };
    let from_left = shaded(vec![Light { direction: [-1.0, 0.3, 0.5], ..Light::default() }]);
    let from_right = shaded(vec![Light { direction: [1.0, 0.3, 0.5], ..Light::default() }]);
    let distinct: std::collections::BTreeSet<_> = from_left.iter().collect();
    assert!(distinct.len() >= 3, "regions facing different ways are shaded differently: {distinct:?}");
    assert_ne!(from_left, from_right);
}

#[test]
fn snapshots_of_each_look() {
    let d = drawings();
    for (name, style) in looks() {
        let styled = stylize(&d.ours, &style, None);
        let summary = Value::Styled(std::sync::Arc::new(styled.clone())).summary();
        insta::assert_json_snapshot!(format!("{name}_summary"), summary);
        let (w, h, px) = rasterize_styled(&styled, 0.5).unwrap();
        insta::assert_binary_snapshot!(&format!("{name}_render.png"), encode_png(w, h, &px).unwrap());
    }
}
