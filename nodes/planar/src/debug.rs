//! Debug pictures of a planar map (paper figure 6): the region map with a random colour per
//! region (6a) and the topology with the curves coloured by variable (6b), as RGBA images and SVG;
//! [`stroke_curves`], the one way a map's curves are stroked onto a raster.

use regionink_core::planar::PlanarMap;
use regionink_draw::svg::{DECIMALS, PathData, Svg, hex, points};
use serde::{Deserialize, Serialize};
use tiny_skia::{LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, Transform};

use regionink_core::rng::SplitMix64;

/// What to draw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Picture {
    /// One random colour per region (figure 6a).
    #[default]
    Regions,
    /// Curves on white, one random colour per variable (figure 6b).
    Topology,
}

/// A deterministic colour for item `i` under `seed`: mid-bright, saturated enough to tell apart.
pub fn colour(seed: u64, i: u32) -> [u8; 3] {
    let mut rng = SplitMix64(seed ^ (u64::from(i).wrapping_mul(0xA24B_AED4_963E_E407)));
    rng.next_u64();
    let v = rng.next_u64();
    [(40 + (v & 0xFF) % 200) as u8, (40 + ((v >> 8) & 0xFF) % 200) as u8, (40 + ((v >> 16) & 0xFF) % 200) as u8]
}

/// The picture at image resolution, straight RGBA.
pub fn picture(map: &PlanarMap, which: Picture, seed: u64) -> Result<Vec<u8>, String> {
    let (w, h) = (map.width as usize, map.height as usize);
    match which {
        Picture::Regions => {
            let l = &map.labels;
            let mut out = vec![255u8; w * h * 4];
            if l.labels.is_empty() {
                return Ok(out);
            }
            let s = f64::from(l.scale);
            for y in 0..h {
                let ly = (((y as f64 + 0.5) * s) as usize).min(l.height as usize - 1);
                for x in 0..w {
                    let lx = (((x as f64 + 0.5) * s) as usize).min(l.width as usize - 1);
                    let c = colour(seed, l.labels[ly * l.width as usize + lx]);
                    out[(y * w + x) * 4..(y * w + x) * 4 + 3].copy_from_slice(&c);
                }
            }
            Ok(out)
        }
        Picture::Topology => {
            let mut pixmap = Pixmap::new(map.width, map.height).ok_or("cannot allocate the picture")?;
            pixmap.fill(tiny_skia::Color::WHITE);
            stroke_curves(&mut pixmap, map, 2.0, &|i| {
                let [r, g, b] = colour(seed, map.curves[i].variable);
                Some([r, g, b, 255])
            });
            // Opaque white background, so premultiplied equals straight alpha.
            Ok(pixmap.take())
        }
    }
}

/// Strokes every curve of `map` onto `pixmap`, anti-aliased with round caps and joins, `width` px
/// wide, in the straight RGBA colour `colour_of(curve index)` gives (`None`: not drawn).
pub fn stroke_curves(pixmap: &mut Pixmap, map: &PlanarMap, width: f32, colour_of: &dyn Fn(usize) -> Option<[u8; 4]>) {
    let stroke = Stroke { width, line_cap: LineCap::Round, line_join: LineJoin::Round, ..Default::default() };
    for (i, c) in map.curves.iter().enumerate() {
        let Some([r, g, b, a]) = colour_of(i) else { continue };
        let pts = map.curve_points(c);
        let mut pb = PathBuilder::new();
        pb.move_to(pts[0].x as f32, pts[0].y as f32);
        for p in &pts[1..] {
            pb.line_to(p.x as f32, p.y as f32);
        }
        if c.closed {
            pb.close();
        }
        let Some(path) = pb.finish() else { continue };
        let mut paint = Paint::default();
        paint.set_color_rgba8(r, g, b, a);
        paint.anti_alias = true;
        pixmap.stroke_path(&path, &paint, &stroke, Transform::identity(), None);
    }
}

/// The picture as SVG (written with `regionink_draw::svg`): regions as filled triangles (one path
/// per region), curves as polylines.
pub fn svg(map: &PlanarMap, which: Picture, seed: u64) -> String {
    let mut svg = Svg::new(map.width, map.height);
    match which {
        Picture::Regions => {
            let mut per_region: Vec<PathData> = vec![svg.path(); map.regions.len()];
            for t in &map.triangles {
                let Some(d) = per_region.get_mut(t.region as usize) else { continue };
                d.poly(t.v.map(|i| map.vertices[i as usize]).map(|p| (p.x, p.y)), true);
            }
            for (r, d) in per_region.iter().enumerate() {
                let c = hex(colour(seed, r as u32));
                svg.element("path")
                    .attr("class", "region")
                    .attr("data-region", r)
                    .attr("fill", &c)
                    .attr("stroke", &c)
                    .attr("stroke-width", "0.5")
                    .attr("d", d)
                    .end();
            }
        }
        Picture::Topology => {
            svg.element("rect").attr("width", "100%").attr("height", "100%").attr("fill", "white").end();
            for (i, c) in map.curves.iter().enumerate() {
                let pts = points(map.curve_points(c).iter().map(|p| (p.x, p.y)), DECIMALS);
                svg.element(if c.closed { "polygon" } else { "polyline" })
                    .attr("class", "curve")
                    .attr("data-curve", i)
                    .attr("data-variable", c.variable)
                    .attr("fill", "none")
                    .attr("stroke", hex(colour(seed, c.variable)))
                    .attr("stroke-width", "2")
                    .attr("stroke-linecap", "round")
                    .attr("stroke-linejoin", "round")
                    .attr("points", pts)
                    .end();
            }
        }
    }
    svg.finish()
}
