//! Stylize + composite of a car-scale drawing at 1920 x 1080 and at 4x (7680 x 4320).
//!
//!   cargo bench -p regionink-stylize --bench stylize
//!
//! The drawing is `regionink_planar::synthetic::busy_drawing` prefiltered and taken as it is
//! (every curve kept: ~1,000 curves and ~300 regions, more than a simplified car keeps), so the
//! figures need nothing from ../shared. Each figure is the median of 5 runs.

use std::time::Instant;

use regionink_planar::{PrefilterParams, planar_map, prefilter};
use regionink_stylize::composite::{SvgStrokes, rasterize_styled, styled_svg};
use regionink_stylize::stage::{encode_png, unsimplified};
use regionink_stylize::style::{NoiseSpace, RegionStyle, StrokeModifier, StyleParams, stylize};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut out = None;
    let t: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            out = Some(f());
            t.elapsed().as_secs_f64()
        })
        .collect();
    (median(t), out.expect("one run"))
}

fn main() {
    let (lines, buffers) = regionink_planar::synthetic::busy_drawing();
    let map = planar_map(&lines, &buffers, &Default::default()).expect("planar map");
    let pre = prefilter(&map, &buffers, &PrefilterParams::default(), &|| Ok(())).expect("prefilter");
    let drawing = unsimplified(&pre, &buffers, 1).expect("unsimplified");
    println!(
        "car-scale synthetic drawing: {} curves, {} regions, {} x {}",
        drawing.map.curves.len(),
        drawing.map.regions.len(),
        drawing.map.width,
        drawing.map.height
    );
    let looks = [
        ("default (smooth, taper, transferred)", StyleParams::default()),
        (
            "sketchy (wobble, 3 passes, palette)",
            StyleParams {
                strokes: vec![
                    StrokeModifier::Wobble { amplitude: 2.0, wavelength: 60.0, seed: 1, space: NoiseSpace::Screen },
                    StrokeModifier::Width(1.6),
                    StrokeModifier::Sketchy {
                        passes: 3,
                        jitter: 1.2,
                        overshoot: 5.0,
                        seed: 1,
                        space: NoiseSpace::Screen,
                    },
                    StrokeModifier::Opacity(0.8),
                ],
                regions: RegionStyle::Palette(vec![[240, 200, 160], [160, 200, 240], [200, 240, 160]]),
                ..StyleParams::default()
            },
        ),
    ];
    for (label, style) in looks {
        let (t_style, styled) = time(5, || stylize(&drawing, &style, None));
        let (t_1, _) = time(5, || rasterize_styled(&styled, 1.0).expect("raster"));
        let (t_4, (w4, h4, px4)) = time(3, || rasterize_styled(&styled, 4.0).expect("raster"));
        let (t_png4, png4) = time(1, || encode_png(w4, h4, &px4).expect("png"));
        let (w1, h1, px1) = rasterize_styled(&styled, 1.0).expect("raster");
        let (t_png1, _) = time(3, || encode_png(w1, h1, &px1).expect("png"));
        let (t_svg, doc) = time(5, || styled_svg(&styled, SvgStrokes::Outlines));
        println!(
            "  {label}: {} strokes, {} fills, {} points; stylize {:.0} ms; composite 1x {:.0} ms, 4x {:.0} ms; \
             stylize + composite 1x {:.0} ms (target 300), 4x {:.2} s (target 3); SVG {:.0} ms, {:.1} MB; PNG encoding 1x {:.0} ms, 4x {:.2} s ({:.1} MB)",
            styled.strokes.len(),
            styled.fills.len(),
            styled.points(),
            t_style * 1e3,
            t_1 * 1e3,
            t_4 * 1e3,
            (t_style + t_1) * 1e3,
            t_style + t_4,
            t_svg * 1e3,
            doc.len() as f64 / 1e6,
            t_png1 * 1e3,
            t_png4,
            png4.len() as f64 / 1e6
        );
    }
}
