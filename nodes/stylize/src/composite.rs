//! Compositing a [`Styled`] scene: paper, fills, strokes, in that order. [`rasterize_styled`] draws it
//! with tiny-skia (anti-aliased, any scale); [`styled_svg`] writes the same polygons as SVG paths, one
//! per region (`id="region-N"`) and per stroke (`id="curves-A-B-..."`, `-pass-K` for sketchy
//! overdraw), so the two pictures agree.

use glam::DVec2;
use rayon::prelude::*;
use regionink_core::Styled;
use regionink_draw::svg::{PathData, Svg, id, number};
use tiny_skia::{FillRule, Paint, PathBuilder, Pixmap, Transform};

use crate::outline::outline;

/// Flattening tolerance of round joins and caps, in output pixels.
const TOLERANCE: f64 = 0.1;

/// Every stroke's outline polygons at `scale` (computed in parallel, returned in order).
pub fn stroke_outlines(styled: &Styled, scale: f64) -> Vec<Vec<Vec<DVec2>>> {
    styled.strokes.par_iter().map(|s| outline(&s.points, &s.widths, s.closed, scale, TOLERANCE)).collect()
}

fn path_of(polys: impl IntoIterator<Item = impl AsRef<[DVec2]>>) -> Option<tiny_skia::Path> {
    let mut pb = PathBuilder::new();
    for poly in polys {
        let poly = poly.as_ref();
        let Some(first) = poly.first() else { continue };
        pb.move_to(first.x as f32, first.y as f32);
        for q in &poly[1..] {
            pb.line_to(q.x as f32, q.y as f32);
        }
        pb.close();
    }
    pb.finish()
}

fn paint(c: [u8; 4]) -> Paint<'static> {
    let mut paint = Paint::default();
    paint.set_color_rgba8(c[0], c[1], c[2], c[3]);
    paint.anti_alias = true;
    paint
}

/// Problems that stop a scene from being drawn at `scale`.
pub fn check_size(styled: &Styled, scale: f64) -> Result<(u32, u32), String> {
    let (w, h) = (f64::from(styled.width) * scale, f64::from(styled.height) * scale);
    if !(scale.is_finite() && scale > 0.0) {
        return Err(format!("scale must be a positive number, got {scale}"));
    }
    if w < 1.0 || h < 1.0 || w > 32768.0 || h > 32768.0 || w * h > 4.0e8 {
        return Err(format!(
            "a {} x {} drawing at scale {scale} is {w:.0} x {h:.0} pixels: each side must be 1 to 32768 and the \
             whole at most 400 megapixels",
            styled.width, styled.height
        ));
    }
    Ok((w.round() as u32, h.round() as u32))
}

/// The scene drawn at `scale`, as straight (not premultiplied) RGBA8.
pub fn rasterize_styled(styled: &Styled, scale: f64) -> Result<(u32, u32, Vec<u8>), String> {
    let (w, h) = check_size(styled, scale)?;
    let mut pixmap = Pixmap::new(w, h).ok_or("the picture could not be allocated")?;
    let p = styled.paper;
    pixmap.fill(tiny_skia::Color::from_rgba8(p[0], p[1], p[2], p[3]));
    let scaled = Transform::from_scale(scale as f32, scale as f32);
    for fill in &styled.fills {
        if let Some(path) = path_of(&fill.rings) {
            pixmap.fill_path(&path, &paint(fill.colour), FillRule::Winding, scaled, None);
        }
    }
    // Outlines are built at the output scale (round parts flattened for it).
    for (stroke, polys) in styled.strokes.iter().zip(stroke_outlines(styled, scale)) {
        if let Some(path) = path_of(&polys) {
            pixmap.fill_path(&path, &paint(stroke.colour), FillRule::Winding, Transform::identity(), None);
        }
    }
    let mut rgba = pixmap.take();
    for px in rgba.chunks_exact_mut(4) {
        let a = px[3];
        if a != 0 && a != 255 {
            for c in &mut px[..3] {
                *c = ((u16::from(*c) * 255 + u16::from(a) / 2) / u16::from(a)).min(255) as u8;
            }
        }
    }
    Ok((w, h, rgba))
}

fn hex(c: [u8; 4]) -> String {
    regionink_draw::svg::hex([c[0], c[1], c[2]])
}

/// An opacity below 1, to 4 decimals (`None` when opaque).
fn opacity(a: u8) -> Option<String> {
    (a != 255).then(|| number(f64::from(a) / 255.0, 4))
}

/// Outline polygons as path data, every ring closed.
fn path_data(svg: &Svg, polys: impl IntoIterator<Item = impl AsRef<[DVec2]>>) -> PathData {
    let mut d = svg.path();
    for poly in polys {
        d.poly(poly.as_ref().iter().map(|q| (q.x, q.y)), true);
    }
    d
}

/// The scene as an SVG document in pixel units (`width` x `height` at scale 1), written with
/// `regionink_draw::svg`.
pub fn styled_svg(styled: &Styled) -> String {
    let (w, h) = (styled.width, styled.height);
    let mut svg = Svg::new(w, h);
    svg.element("rect")
        .attr("id", "paper")
        .attr("width", w)
        .attr("height", h)
        .attr("fill", hex(styled.paper))
        .attr_opt("fill-opacity", opacity(styled.paper[3]))
        .end();
    svg.element("g").attr("id", "fills").attr("fill-rule", "nonzero").attr("stroke", "none").open();
    for fill in &styled.fills {
        let parts: Vec<String> = fill.parts.iter().map(u32::to_string).collect();
        let d = path_data(&svg, &fill.rings);
        svg.element("path")
            .attr("id", id("region", [fill.region]))
            .attr("data-original-regions", parts.join(" "))
            .attr("fill", hex(fill.colour))
            .attr_opt("fill-opacity", opacity(fill.colour[3]))
            .attr("d", &d)
            .end();
    }
    svg.close();
    svg.element("g").attr("id", "strokes").attr("fill-rule", "nonzero").attr("stroke", "none").open();
    // Outlines at scale 1 are flattened for it; a viewer zooming in sees their facets at
    // TOLERANCE px, which is below what scale 1 can show.
    for (stroke, polys) in styled.strokes.iter().zip(stroke_outlines(styled, 1.0)) {
        let mut name = id("curves", &stroke.curves);
        if stroke.pass > 0 {
            name = id(&name, [format!("pass-{}", stroke.pass)]);
        }
        let d = path_data(&svg, &polys);
        svg.element("path")
            .attr("id", name)
            .attr("fill", hex(stroke.colour))
            .attr_opt("fill-opacity", opacity(stroke.colour[3]))
            .attr("d", &d)
            .end();
    }
    svg.finish()
}
