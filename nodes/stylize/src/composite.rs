//! Compositing a [`Styled`] scene: paper, fills, strokes, in that order. [`rasterize_styled`] draws it
//! with tiny-skia (anti-aliased, any scale); [`styled_svg`] writes it as SVG, one path per region
//! (`id="region-N"`) and per stroke (`id="curves-A-B-..."`, `-pass-K` for sketchy overdraw), in
//! three Inkscape layers (`paper`, `fills`, `strokes`). Its strokes are either the same outline
//! polygons the PNG fills ([`SvgStrokes::Outlines`], so the two pictures agree) or editable centre
//! lines with one stroke width each ([`SvgStrokes::CentreLines`]).

use glam::DVec2;
use rayon::prelude::*;
use regionink_core::Styled;
use regionink_core::styled::Stroke;
use regionink_draw::svg::{INKSCAPE_ROOT, PathData, Svg, id, number};
use serde::{Deserialize, Serialize};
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

/// How [`styled_svg`] writes strokes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum SvgStrokes {
    /// Each stroke as the filled outline polygons the PNG draws (its width profile exact, the
    /// pieces overlapping): the SVG renders as the PNG, but a centre line cannot be moved or a
    /// width changed without a boolean union first.
    #[default]
    Outlines,
    /// Each stroke as its centre line, `<path fill="none">` with round caps and joins and one
    /// `stroke-width`: the length-weighted mean of its width profile, so the line carries as much
    /// ink as the profile does (a taper's thin ends make the max too heavy). The full profile,
    /// one width per point, is in `data-widths`. Editable in any SVG editor; a varying profile
    /// (tapers, pressure) is drawn at one width.
    CentreLines,
}

/// The width (px) a centre line is drawn with: the mean of the profile along the line, each
/// point weighted by half the length of the segments beside it (the plain mean when the line
/// has no length). Negative widths count as 0, as in the outline.
pub fn centre_line_width(stroke: &Stroke) -> f64 {
    let p = &stroke.points;
    let w = |i: usize| f64::from(stroke.widths.get(i).copied().unwrap_or(0.0).max(0.0));
    let n = p.len().min(stroke.widths.len());
    if n == 0 {
        return 0.0;
    }
    let segment = |i: usize| p[i].distance(p[(i + 1) % n]);
    let segments = if stroke.closed && n >= 3 { n } else { n - 1 };
    let (mut total, mut length) = (0.0, 0.0);
    for i in 0..segments {
        let l = segment(i);
        total += 0.5 * l * (w(i) + w((i + 1) % n));
        length += l;
    }
    if length > 1e-9 { total / length } else { (0..n).map(w).sum::<f64>() / n as f64 }
}

/// A stroke's id: `curves-A-B-...`, then `-pass-K` for a sketchy overdraw pass.
fn stroke_id(stroke: &Stroke) -> String {
    let name = id("curves", &stroke.curves);
    if stroke.pass > 0 { id(&name, [format!("pass-{}", stroke.pass)]) } else { name }
}

/// The scene as an SVG document in pixel units (`width` x `height` at scale 1), written with
/// `regionink_draw::svg`: the paper, the fills and the strokes each an Inkscape layer
/// (`id="layer-paper"`, `layer-fills`, `layer-strokes`), the strokes as `strokes` says.
pub fn styled_svg(styled: &Styled, strokes: SvgStrokes) -> String {
    let (w, h) = (styled.width, styled.height);
    let mut svg = Svg::with_root(w, h, &[INKSCAPE_ROOT], regionink_draw::svg::DECIMALS);
    svg.layer("paper").open();
    svg.element("rect")
        .attr("id", "paper")
        .attr("width", w)
        .attr("height", h)
        .attr("fill", hex(styled.paper))
        .attr_opt("fill-opacity", opacity(styled.paper[3]))
        .end();
    svg.close();
    svg.layer("fills").attr("fill-rule", "nonzero").attr("stroke", "none").open();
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
    match strokes {
        SvgStrokes::Outlines => outline_strokes(&mut svg, styled),
        SvgStrokes::CentreLines => centre_line_strokes(&mut svg, styled),
    }
    svg.finish()
}

fn outline_strokes(svg: &mut Svg, styled: &Styled) {
    svg.layer("strokes").attr("fill-rule", "nonzero").attr("stroke", "none").open();
    // Outlines at scale 1 are flattened for it; a viewer zooming in sees their facets at
    // TOLERANCE px, which is below what scale 1 can show.
    for (stroke, polys) in styled.strokes.iter().zip(stroke_outlines(styled, 1.0)) {
        let d = path_data(svg, &polys);
        svg.element("path")
            .attr("id", stroke_id(stroke))
            .attr("fill", hex(stroke.colour))
            .attr_opt("fill-opacity", opacity(stroke.colour[3]))
            .attr("d", &d)
            .end();
    }
    svg.close();
}

/// Every attribute on the path itself, so a line moved to another layer or file keeps its look.
fn centre_line_strokes(svg: &mut Svg, styled: &Styled) {
    svg.layer("strokes").open();
    for stroke in &styled.strokes {
        let n = stroke.points.len().min(stroke.widths.len());
        let points = &stroke.points[..n];
        let mut d = svg.path();
        d.poly(points.iter().map(|q| (q.x, q.y)), stroke.closed && n >= 3);
        // A lone point is a zero-length line, which round caps draw as a dot.
        if let [q] = points {
            d.line_to(q.x, q.y);
        }
        let widths: Vec<String> = stroke.widths[..n].iter().map(|&w| number(f64::from(w), 3)).collect();
        svg.element("path")
            .attr("id", stroke_id(stroke))
            .attr("fill", "none")
            .attr("stroke", hex(stroke.colour))
            .attr_opt("stroke-opacity", opacity(stroke.colour[3]))
            .num("stroke-width", centre_line_width(stroke))
            .attr("stroke-linecap", "round")
            .attr("stroke-linejoin", "round")
            .attr("data-widths", widths.join(" "))
            .attr("d", &d)
            .end();
    }
    svg.close();
}

#[cfg(test)]
mod tests {
    use regionink_core::styled::Fill;

    use super::*;

    fn stroke(points: &[(f64, f64)], widths: &[f32], closed: bool) -> Stroke {
        Stroke {
            curves: vec![3, 4],
            points: points.iter().map(|&(x, y)| DVec2::new(x, y)).collect(),
            widths: widths.to_vec(),
            closed,
            colour: [10, 20, 30, 255],
            ..Stroke::default()
        }
    }

    #[test]
    fn a_centre_line_is_as_wide_as_its_profile_on_average_along_its_length() {
        assert_eq!(centre_line_width(&stroke(&[(0.0, 0.0), (10.0, 0.0)], &[2.0, 2.0], false)), 2.0);
        // 10 px from 1 to 3 (mean 2), then 30 px at 3: 2.75, where the plain mean is 2.33.
        let s = stroke(&[(0.0, 0.0), (10.0, 0.0), (40.0, 0.0)], &[1.0, 3.0, 3.0], false);
        assert_eq!(centre_line_width(&s), 2.75);
        // A closed stroke's closing segment counts: a square with one side at 4 and three at 2.
        let square = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)];
        let s = stroke(&square, &[4.0, 4.0, 2.0, 2.0], true);
        assert_eq!(centre_line_width(&s), (4.0 + 3.0 + 2.0 + 3.0) / 4.0);
        // No length: the plain mean; negative widths count as 0; nothing: 0.
        assert_eq!(centre_line_width(&stroke(&[(5.0, 5.0), (5.0, 5.0)], &[1.0, -3.0], false)), 0.5);
        assert_eq!(centre_line_width(&stroke(&[], &[], false)), 0.0);
    }

    #[test]
    fn centre_lines_are_unfilled_round_paths_with_their_profile_in_layers() {
        let styled = Styled {
            width: 40,
            height: 20,
            paper: [255, 255, 255, 255],
            fills: vec![Fill {
                region: 7,
                parts: vec![1, 7],
                colour: [200, 100, 0, 255],
                rings: vec![vec![DVec2::ZERO, DVec2::new(40.0, 0.0), DVec2::new(40.0, 20.0)]],
            }],
            strokes: vec![
                stroke(&[(1.0, 2.0), (11.0, 2.0), (41.0, 2.0)], &[1.0, 3.0, 3.0], false),
                Stroke {
                    pass: 1,
                    colour: [0, 0, 0, 128],
                    ..stroke(&[(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)], &[1.5, 1.5, 1.5], true)
                },
                Stroke { curves: vec![9], ..stroke(&[(5.5, 6.25)], &[2.0], false) },
            ],
        };
        let doc = styled_svg(&styled, SvgStrokes::CentreLines);
        assert_eq!(
            doc,
            "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
             <svg xmlns=\"http://www.w3.org/2000/svg\" width=\"40\" height=\"20\" viewBox=\"0 0 40 20\" \
             xmlns:inkscape=\"http://www.inkscape.org/namespaces/inkscape\">\n\
             <g inkscape:groupmode=\"layer\" inkscape:label=\"paper\" id=\"layer-paper\">\n\
             <rect id=\"paper\" width=\"40\" height=\"20\" fill=\"#ffffff\"/>\n\
             </g>\n\
             <g inkscape:groupmode=\"layer\" inkscape:label=\"fills\" id=\"layer-fills\" fill-rule=\"nonzero\" \
             stroke=\"none\">\n\
             <path id=\"region-7\" data-original-regions=\"1 7\" fill=\"#c86400\" d=\"M0 0L40 0L40 20Z\"/>\n\
             </g>\n\
             <g inkscape:groupmode=\"layer\" inkscape:label=\"strokes\" id=\"layer-strokes\">\n\
             <path id=\"curves-3-4\" fill=\"none\" stroke=\"#0a141e\" stroke-width=\"2.75\" stroke-linecap=\"round\" \
             stroke-linejoin=\"round\" data-widths=\"1 3 3\" d=\"M1 2L11 2L41 2\"/>\n\
             <path id=\"curves-3-4-pass-1\" fill=\"none\" stroke=\"#000000\" stroke-opacity=\"0.502\" \
             stroke-width=\"1.5\" stroke-linecap=\"round\" stroke-linejoin=\"round\" data-widths=\"1.5 1.5 1.5\" \
             d=\"M0 0L10 0L10 10Z\"/>\n\
             <path id=\"curves-9\" fill=\"none\" stroke=\"#0a141e\" stroke-width=\"2\" stroke-linecap=\"round\" \
             stroke-linejoin=\"round\" data-widths=\"2\" d=\"M5.5 6.25L5.5 6.25\"/>\n\
             </g>\n\
             </svg>\n"
        );
        // The outlines have the same layers and ids, every stroke a filled outline.
        let outlines = styled_svg(&styled, SvgStrokes::Outlines);
        let ids =
            |doc: &str| doc.split(" id=\"").skip(1).map(|s| s[..s.find('"').unwrap()].to_string()).collect::<Vec<_>>();
        assert_eq!(ids(&outlines), ids(&doc));
        assert!(outlines.contains(
            "<g inkscape:groupmode=\"layer\" inkscape:label=\"strokes\" id=\"layer-strokes\" fill-rule=\"nonzero\" stroke=\"none\">"
        ));
        assert!(!outlines.contains("stroke-width") && !outlines.contains("data-widths"));
    }
}
