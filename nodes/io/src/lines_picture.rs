//! Drawing [`Lines`] as a picture and as SVG: black anti-aliased strokes on white.
//!
//! The raster drawing (tiny-skia, anti-aliased, round caps and joins, 1 px wide at scale 1) is
//! what `write_png` and `visualize` produce for a `Lines` input; the SVG (one `<path>` per
//! polyline, `class` its kind, `id` its index) is what `write_svg` writes. Both use the same
//! geometry and the same stroke, so the SVG renders to the PNG's picture. Line styling proper
//! (widths, tapering, colours) belongs to the stylize stage; this is the preview of raw lines.

use regionink_core::{Image, ImageData, Lines};
use regionink_draw::svg::{Svg, id};
use tiny_skia::{LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, Transform};

/// Stroke width of the preview, in image pixels.
pub const LINE_WIDTH: f32 = 1.0;

/// The largest side, in pixels, of a drawing (keeps a bad `scale` from exhausting memory).
pub const MAX_SIDE: u32 = 1 << 15;

/// Draws `lines` at `scale` times their image size: black strokes `LINE_WIDTH x scale` wide on
/// white, as opaque RGBA.
pub fn draw_lines(lines: &Lines, scale: f32) -> Result<Image, String> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(format!("scale must be a finite number > 0, got {scale}"));
    }
    let width = ((lines.width as f64 * scale as f64).round() as u32).max(1);
    let height = ((lines.height as f64 * scale as f64).round() as u32).max(1);
    if width > MAX_SIDE || height > MAX_SIDE {
        return Err(format!("a {width} x {height} drawing is larger than {MAX_SIDE} pixels a side"));
    }
    let mut pixmap =
        Pixmap::new(width, height).ok_or_else(|| format!("cannot allocate a {width} x {height} picture"))?;
    pixmap.fill(tiny_skia::Color::WHITE);
    let mut paint = Paint::default();
    paint.set_color_rgba8(0, 0, 0, 255);
    paint.anti_alias = true;
    let stroke =
        Stroke { width: LINE_WIDTH * scale, line_cap: LineCap::Round, line_join: LineJoin::Round, ..Stroke::default() };
    let transform = Transform::from_scale(scale, scale);
    for polyline in &lines.polylines {
        let mut pb = PathBuilder::new();
        let mut points = polyline.vertices.iter().map(|v| v.pos).filter(|p| p.x.is_finite() && p.y.is_finite());
        let Some(first) = points.next() else { continue };
        pb.move_to(first.x as f32, first.y as f32);
        for p in points {
            pb.line_to(p.x as f32, p.y as f32);
        }
        if polyline.closed {
            pb.close();
        }
        if let Some(path) = pb.finish() {
            pixmap.stroke_path(&path, &paint, &stroke, transform, None);
        }
    }
    // Opaque everywhere (white background), so premultiplied equals straight RGBA.
    Ok(Image { width, height, data: ImageData::Rgba8(pixmap.take()) })
}

/// The SVG of `lines` (written with `regionink_draw::svg`): one `<path>` per polyline with
/// `class` = its kind and `id` = `line-N`, `data-object` its object; black 1 px strokes on a
/// white background.
pub fn lines_svg(lines: &Lines) -> String {
    let (w, h) = (lines.width, lines.height);
    let mut svg = Svg::new(w, h);
    svg.element("rect").attr("width", w).attr("height", h).attr("fill", "white").end();
    svg.element("g")
        .attr("fill", "none")
        .attr("stroke", "black")
        .attr("stroke-width", LINE_WIDTH)
        .attr("stroke-linecap", "round")
        .attr("stroke-linejoin", "round")
        .open();
    for (i, polyline) in lines.polylines.iter().enumerate() {
        let mut d = svg.path();
        let finite = polyline.vertices.iter().filter(|v| v.pos.x.is_finite() && v.pos.y.is_finite());
        d.poly(finite.map(|v| (v.pos.x, v.pos.y)), polyline.closed);
        if d.is_empty() {
            continue;
        }
        svg.element("path")
            .attr("id", id("line", [i]))
            .attr("class", polyline.kind.name())
            .attr("data-object", polyline.object)
            .attr("d", &d)
            .end();
    }
    svg.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DVec2, Vec3};
    use regionink_core::{LineKind, LineVertex, MeshEdge, Polyline};

    fn lines() -> Lines {
        let v = |x: f64, y: f64| LineVertex {
            pos: DVec2::new(x, y),
            point: Vec3::ZERO,
            depth: 0.5,
            edge: MeshEdge { a: 0, b: 1 },
            object: 0,
            rest: Vec3::ZERO,
        };
        Lines {
            width: 40,
            height: 20,
            rest_units_per_px: 0.0,
            patches: Vec::new(),
            polylines: vec![
                Polyline {
                    kind: LineKind::Contour,
                    object: 0,
                    closed: false,
                    vertices: vec![v(5.0, 10.5), v(35.0, 10.5)],
                },
                Polyline {
                    kind: LineKind::Crease,
                    object: 1,
                    closed: true,
                    vertices: vec![v(2.0, 2.0), v(8.0, 2.0), v(8.0, 6.0)],
                },
            ],
        }
    }

    #[test]
    fn draws_black_lines_on_white() {
        let img = draw_lines(&lines(), 1.0).unwrap();
        let ImageData::Rgba8(px) = &img.data else { panic!() };
        let at = |x: u32, y: u32| px[((y * img.width + x) * 4) as usize];
        assert_eq!((img.width, img.height), (40, 20));
        assert!(at(20, 10) < 60, "on the horizontal line");
        assert_eq!(at(20, 15), 255, "white away from lines");
        assert_eq!(at(0, 19), 255);
        let big = draw_lines(&lines(), 2.0).unwrap();
        assert_eq!((big.width, big.height), (80, 40));
        assert!(draw_lines(&lines(), f32::NAN).is_err());
        assert_eq!(draw_lines(&lines(), 1.0).unwrap(), img, "deterministic");
    }

    #[test]
    fn svg_has_one_path_per_polyline_with_kind_classes() {
        let svg = lines_svg(&lines());
        assert_eq!(svg.matches("<path ").count(), 2);
        assert!(svg.contains(r#"<path id="line-0" class="contour" data-object="0" d="M5 10.5L35 10.5"/>"#), "{svg}");
        assert!(svg.contains(r#"class="crease""#) && svg.contains("Z\""));
        assert!(svg.contains(r#"viewBox="0 0 40 20""#));
    }
}
