//! The region-label image at depth-buffer resolution, and what it gives each region: pixel
//! counts, the background flag and the 25th/75th depth percentiles (SPEC 3, paper 3.5).

use glam::DVec2;
use rayon::prelude::*;
use regionink_core::planar::{LabelImage, PlanarMap, Region, Triangle};
use regionink_core::{Buffers, StageError};

use crate::build::Topology;

const UNSET: u32 = u32::MAX;

/// Pixel rows per unit of parallel work in [`rasterize_region_labels`].
const BAND_ROWS: usize = 64;

/// A triangle's corners in pixels, counter-clockwise.
fn corners(vertices: &[DVec2], t: &Triangle, scale: f64) -> [DVec2; 3] {
    let mut p = t.v.map(|i| vertices[i as usize] * scale);
    if (p[1] - p[0]).perp_dot(p[2] - p[0]) < 0.0 {
        p.swap(1, 2);
    }
    p
}

/// The pixel rows (first, last) whose centre `y + 0.5` lies in the triangle's y range, the
/// last clipped to the `h` rows of the image; `first > last` when there is none.
fn rows_of(p: &[DVec2; 3], h: usize) -> (usize, usize) {
    let ymin = p.iter().map(|q| q.y).fold(f64::INFINITY, f64::min);
    let ymax = p.iter().map(|q| q.y).fold(f64::NEG_INFINITY, f64::max);
    let y0 = ((ymin - 0.5).ceil().max(0.0)) as usize;
    let y1 = (ymax - 0.5).floor();
    if y1 < 0.0 {
        return (1, 0);
    }
    (y0, (y1 as usize).min(h.saturating_sub(1)))
}

/// The pixels `x0..=x1` of row `y` whose centre is inside the triangle, if any.
fn row_span(p: &[DVec2; 3], y: usize, w: usize) -> Option<(usize, usize)> {
    let yc = y as f64 + 0.5;
    // The x interval of the triangle on this row: intersect the three half-planes.
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for k in 0..3 {
        let (a, b) = (p[k], p[(k + 1) % 3]);
        // Counter-clockwise: inside is cross(b - a, q - a) >= 0.
        // (b.x - a.x) (yc - a.y) - (b.y - a.y) (x - a.x) >= 0
        let dy = b.y - a.y;
        let c = (b.x - a.x) * (yc - a.y);
        if dy == 0.0 {
            if c < -1e-9 * (1.0 + c.abs()) {
                return None;
            }
        } else if dy > 0.0 {
            // x <= a.x + c / dy
            hi = hi.min(a.x + c / dy);
        } else {
            lo = lo.max(a.x + c / dy);
        }
    }
    if !(lo <= hi + 1e-9) {
        return None;
    }
    let x0 = ((lo - 1e-9 - 0.5).ceil().max(0.0)) as usize;
    let x1 = (hi + 1e-9 - 0.5).floor();
    if x1 < 0.0 {
        return None;
    }
    let x1 = (x1 as usize).min(w.saturating_sub(1));
    (x0 <= x1).then_some((x0, x1))
}

/// Scan-converts the triangles: pixel `(x, y)` gets the region of a triangle containing its
/// centre `((x + 0.5) / scale, (y + 0.5) / scale)` (boundaries inclusive, later triangles win,
/// so the result is deterministic). Returns the labels and the number of pixels no triangle
/// claimed (filled from the previous pixel in scan order, or the next). Bands of rows are
/// filled in parallel, each by every triangle in order, so the result is the same for any
/// thread count.
pub fn rasterize_region_labels(
    vertices: &[DVec2],
    triangles: &[Triangle],
    width: u32,
    height: u32,
    scale: f64,
) -> (Vec<u32>, usize) {
    let (w, h) = (width as usize, height as usize);
    if w == 0 || h == 0 {
        return (Vec::new(), 0);
    }
    let spans: Vec<(usize, usize)> = triangles.par_iter().map(|t| rows_of(&corners(vertices, t, scale), h)).collect();
    let mut labels = vec![UNSET; w * h];
    labels.par_chunks_mut(w * BAND_ROWS).enumerate().for_each(|(band, rows)| {
        let (first, last) = (band * BAND_ROWS, band * BAND_ROWS + rows.len() / w - 1);
        for (t, &(y0, y1)) in triangles.iter().zip(&spans) {
            let (y0, y1) = (y0.max(first), y1.min(last));
            if y0 > y1 {
                continue;
            }
            let p = corners(vertices, t, scale);
            for y in y0..=y1 {
                if let Some((x0, x1)) = row_span(&p, y, w) {
                    let row = (y - first) * w;
                    rows[row + x0..=row + x1].fill(t.region);
                }
            }
        }
    });
    let mut unclaimed = 0;
    let mut last = UNSET;
    for l in labels.iter_mut() {
        if *l == UNSET {
            unclaimed += 1;
            *l = last;
        } else {
            last = *l;
        }
    }
    if unclaimed > 0 {
        // Leading unclaimed pixels take the first claimed label.
        let first = labels.iter().copied().find(|&l| l != UNSET).unwrap_or(0);
        for l in labels.iter_mut().take_while(|l| **l == UNSET) {
            *l = first;
        }
    }
    (labels, unclaimed)
}

fn percentile(sorted_len: usize, q: f64) -> usize {
    (((sorted_len - 1) as f64) * q).round() as usize
}

/// The full planar map: topology plus label image, pixel counts, background flags and depth
/// percentiles from `buffers`.
pub fn finish(topo: Topology, buffers: &Buffers) -> Result<PlanarMap, StageError> {
    let (bw, bh) = (buffers.width as usize, buffers.height as usize);
    if bw == 0 || bh == 0 {
        return Err(StageError::new(format!("buffers: {bw} x {bh} is empty")));
    }
    if buffers.depth.len() != bw * bh || buffers.object.len() != bw * bh {
        return Err(StageError::new("buffers: raster sizes do not match width x height"));
    }
    let scale = f64::from(buffers.scale);
    if !(scale.is_finite() && scale > 0.0) {
        return Err(StageError::new(format!("buffers: scale {scale} is not a positive number")));
    }
    let (labels, unclaimed) =
        rasterize_region_labels(&topo.vertices, &topo.triangles, buffers.width, buffers.height, scale);
    finish_labelled(topo, buffers, labels, unclaimed)
}

/// [`finish`] with the label image given (`unclaimed`: how many of its pixels no triangle
/// claimed): a map rebuilt from a subset of another's curves maps the other's labels instead of
/// rasterizing its own.
pub fn finish_labelled(
    topo: Topology,
    buffers: &Buffers,
    labels: Vec<u32>,
    unclaimed: usize,
) -> Result<PlanarMap, StageError> {
    let (bw, bh) = (buffers.width as usize, buffers.height as usize);
    let scale = f64::from(buffers.scale);
    if labels.len() != bw * bh || buffers.depth.len() != bw * bh || buffers.object.len() != bw * bh {
        return Err(StageError::new("buffers: raster sizes do not match width x height"));
    }
    let n = topo.areas.len();
    let mut pixels = vec![0u32; n];
    let mut bg = vec![0u32; n];
    let mut obj = vec![0usize; n];
    for (i, &l) in labels.iter().enumerate() {
        let l = l as usize;
        if l >= n {
            continue;
        }
        pixels[l] += 1;
        if buffers.is_background(i) || !buffers.depth[i].is_finite() {
            bg[l] += 1;
        } else {
            obj[l] += 1;
        }
    }
    // Object depths bucketed by region (counting sort), then nearest-rank percentiles.
    let mut offsets = vec![0usize; n + 1];
    for r in 0..n {
        offsets[r + 1] = offsets[r] + obj[r];
    }
    let mut fill = offsets.clone();
    let mut depths = vec![0f32; offsets[n]];
    for (i, &l) in labels.iter().enumerate() {
        let l = l as usize;
        if l < n && !buffers.is_background(i) && buffers.depth[i].is_finite() {
            depths[fill[l]] = buffers.depth[i];
            fill[l] += 1;
        }
    }
    // For regions without a pixel: the pixel under the centroid of their largest triangle.
    let mut largest: Vec<(f64, DVec2)> = vec![(-1.0, DVec2::ZERO); n];
    for t in &topo.triangles {
        let p = t.v.map(|i| topo.vertices[i as usize]);
        let a = ((p[1] - p[0]).perp_dot(p[2] - p[0]) * 0.5).abs();
        let r = t.region as usize;
        if r < n && a > largest[r].0 {
            largest[r] = (a, (p[0] + p[1] + p[2]) / 3.0);
        }
    }
    let mut regions = Vec::with_capacity(n);
    for r in 0..n {
        let slice = &mut depths[offsets[r]..offsets[r + 1]];
        let (p25, p75, background, bg_frac) = if pixels[r] > 0 {
            let (p25, p75) = if slice.is_empty() {
                (f32::INFINITY, f32::INFINITY)
            } else {
                // The two ranks by selection (linear time): the values a full sort gives.
                let (i25, i75) = (percentile(slice.len(), 0.25), percentile(slice.len(), 0.75));
                let (_, &mut p25, upper) = slice.select_nth_unstable_by(i25, f32::total_cmp);
                let p75 = if i75 == i25 { p25 } else { *upper.select_nth_unstable_by(i75 - i25 - 1, f32::total_cmp).1 };
                (p25, p75)
            };
            (p25, p75, 2 * bg[r] > pixels[r], bg[r] as f32 / pixels[r] as f32)
        } else {
            let c = largest[r].1 * scale;
            let x = (c.x.floor().max(0.0) as usize).min(bw.saturating_sub(1));
            let y = (c.y.floor().max(0.0) as usize).min(bh.saturating_sub(1));
            let i = y * bw + x;
            if bw == 0 || bh == 0 || buffers.is_background(i) || !buffers.depth[i].is_finite() {
                (f32::INFINITY, f32::INFINITY, true, 1.0)
            } else {
                (buffers.depth[i], buffers.depth[i], false, 0.0)
            }
        };
        let neighbours = topo.neighbours[r].clone();
        regions.push(Region {
            area: topo.areas[r],
            pixels: pixels[r],
            island: neighbours.len() == 1,
            neighbours,
            background,
            touches_frame: topo.touches_frame[r],
            background_fraction: bg_frac,
            depth_p25: p25,
            depth_p75: p75,
        });
    }
    let mut stats = topo.stats;
    stats.unclaimed_pixels = unclaimed;
    Ok(PlanarMap {
        width: topo.width,
        height: topo.height,
        vertices: topo.vertices,
        triangles: topo.triangles,
        regions,
        curves: topo.curves,
        variables: topo.variables,
        labels: LabelImage { width: buffers.width, height: buffers.height, scale: buffers.scale, labels },
        z: Vec::new(),
        stats,
        prefilter: None,
    })
}
