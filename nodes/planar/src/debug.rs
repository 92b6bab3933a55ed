//! Debug pictures of a planar map (paper figure 6): the region map with a random colour per
//! region (6a) and the topology with the curves coloured by variable (6b), as RGBA images and SVG.

use std::fmt::Write as _;

use regionink_core::planar::PlanarMap;
use serde::{Deserialize, Serialize};
use tiny_skia::{LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, Transform};

use crate::prefilter::SplitMix64;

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
            let stroke =
                Stroke { width: 2.0, line_cap: LineCap::Round, line_join: LineJoin::Round, ..Default::default() };
            for c in &map.curves {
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
                let [r, g, b] = colour(seed, c.variable);
                let mut paint = Paint::default();
                paint.set_color_rgba8(r, g, b, 255);
                paint.anti_alias = true;
                pixmap.stroke_path(&path, &paint, &stroke, Transform::identity(), None);
            }
            // Opaque white background, so premultiplied equals straight alpha.
            Ok(pixmap.take())
        }
    }
}

/// The picture as SVG: regions as filled triangles (one path per region), curves as polylines.
pub fn svg(map: &PlanarMap, which: Picture, seed: u64) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">",
        w = map.width,
        h = map.height
    );
    let hex = |[r, g, b]: [u8; 3]| format!("#{r:02x}{g:02x}{b:02x}");
    match which {
        Picture::Regions => {
            let mut per_region: Vec<String> = vec![String::new(); map.regions.len()];
            for t in &map.triangles {
                let Some(d) = per_region.get_mut(t.region as usize) else { continue };
                let p = t.v.map(|i| map.vertices[i as usize]);
                let _ =
                    write!(d, "M{:.3} {:.3}L{:.3} {:.3}L{:.3} {:.3}Z", p[0].x, p[0].y, p[1].x, p[1].y, p[2].x, p[2].y);
            }
            for (r, d) in per_region.iter().enumerate() {
                let c = hex(colour(seed, r as u32));
                let _ = writeln!(
                    s,
                    "<path class=\"region\" data-region=\"{r}\" fill=\"{c}\" stroke=\"{c}\" stroke-width=\"0.5\" d=\"{d}\"/>"
                );
            }
        }
        Picture::Topology => {
            let _ = writeln!(s, "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>");
            for (i, c) in map.curves.iter().enumerate() {
                let pts: Vec<String> = map.curve_points(c).iter().map(|p| format!("{:.3},{:.3}", p.x, p.y)).collect();
                let tag = if c.closed { "polygon" } else { "polyline" };
                let _ = writeln!(
                    s,
                    "<{tag} class=\"curve\" data-curve=\"{i}\" data-variable=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"2\" stroke-linecap=\"round\" stroke-linejoin=\"round\" points=\"{}\"/>",
                    c.variable,
                    hex(colour(seed, c.variable)),
                    pts.join(" ")
                );
            }
        }
    }
    s.push_str("</svg>\n");
    s
}
