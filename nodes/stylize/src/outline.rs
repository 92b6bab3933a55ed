//! A stroke's outline with its width profile, as polygons to fill with the non-zero rule. The
//! PNG and the SVG draw the same polygons, so they agree.
//!
//! Runs of segments that turn gently become one polygon (both sides offset along the mitred
//! normal of each point); a sharp turn, a quad that would fold, and the ends get round joins
//! and caps (discs). Every polygon has the same orientation, so overlaps add and the union is
//! filled once: a translucent stroke is not darker where its pieces overlap.

use glam::DVec2;

/// Largest turn at a point (radians) that is mitred rather than given a round join.
const MITRE_TURN: f64 = 0.6;

/// A disc of radius `r` around `c`, as a polygon with edges of about `tolerance` px error.
fn disc(c: DVec2, r: f64, tolerance: f64) -> Vec<DVec2> {
    let k = ((std::f64::consts::PI / (1.0 - tolerance / r.max(tolerance * 2.0)).acos()).ceil() as usize).clamp(8, 128);
    (0..k)
        .map(|i| {
            let a = i as f64 / k as f64 * std::f64::consts::TAU;
            c + DVec2::new(a.cos(), a.sin()) * r
        })
        .collect()
}

fn area2(poly: &[DVec2]) -> f64 {
    let n = poly.len();
    (0..n).map(|i| poly[i].perp_dot(poly[(i + 1) % n])).sum()
}

/// Whether quad a, b, c, d is strictly convex with positive orientation.
fn convex(q: [DVec2; 4]) -> bool {
    (0..4).all(|i| {
        let (a, b, c) = (q[i], q[(i + 1) % 4], q[(i + 2) % 4]);
        (b - a).perp_dot(c - b) > 0.0
    })
}

/// The outline polygons of a polyline with per-point widths (px), scaled by `scale`. `tolerance`
/// is the flattening error of round parts at that scale.
pub fn outline(points: &[DVec2], widths: &[f32], closed: bool, scale: f64, tolerance: f64) -> Vec<Vec<DVec2>> {
    // Consecutive duplicates carry no direction.
    let mut p: Vec<DVec2> = Vec::with_capacity(points.len());
    let mut w: Vec<f64> = Vec::with_capacity(points.len());
    for (&q, &width) in points.iter().zip(widths) {
        if p.last().is_none_or(|&l: &DVec2| l.distance(q * scale) > 1e-9) {
            p.push(q * scale);
            w.push(f64::from(width.max(0.0)) * scale * 0.5);
        }
    }
    let closed = closed && p.len() >= 3;
    if closed && p.first().zip(p.last()).is_some_and(|(a, b)| a.distance(*b) <= 1e-9) {
        p.pop();
        w.pop();
    }
    let n = p.len();
    let mut out: Vec<Vec<DVec2>> = Vec::new();
    if n == 0 {
        return out;
    }
    if n == 1 {
        if w[0] > 0.0 {
            out.push(disc(p[0], w[0], tolerance));
        }
        return out;
    }
    let segments = if closed { n } else { n - 1 };
    // Left normal of segment i (from p[i] to p[i + 1]); y-down pixels read as an x-y plane.
    let seg_normal: Vec<DVec2> = (0..segments)
        .map(|i| {
            let d = (p[(i + 1) % n] - p[i]).normalize_or_zero();
            DVec2::new(-d.y, d.x)
        })
        .collect();
    // Per point: the mitred offset direction when the turn there is gentle.
    let mitre: Vec<Option<DVec2>> = (0..n)
        .map(|i| {
            let (before, after) = if closed {
                (Some(seg_normal[(i + segments - 1) % segments]), Some(seg_normal[i % segments]))
            } else {
                (i.checked_sub(1).map(|k| seg_normal[k]), (i < segments).then(|| seg_normal[i]))
            };
            match (before, after) {
                (Some(a), Some(b)) => {
                    let turn = a.dot(b).clamp(-1.0, 1.0).acos();
                    if turn > MITRE_TURN {
                        return None;
                    }
                    let m = (a + b).normalize_or_zero();
                    let c = m.dot(a);
                    (c > 1e-6).then(|| m / c)
                }
                (Some(a), None) | (None, Some(a)) => Some(a),
                (None, None) => None,
            }
        })
        .collect();
    let mut discs: Vec<usize> = Vec::new();
    if !closed {
        discs.push(0);
        discs.push(n - 1);
    }
    // Runs of quads sharing mitred edges, each closed into one polygon.
    let mut left: Vec<DVec2> = Vec::new();
    let mut right: Vec<DVec2> = Vec::new();
    let flush = |left: &mut Vec<DVec2>, right: &mut Vec<DVec2>, out: &mut Vec<Vec<DVec2>>| {
        if left.len() >= 2 {
            let mut poly = std::mem::take(left);
            poly.extend(right.drain(..).rev());
            out.push(poly);
        }
        left.clear();
        right.clear();
    };
    for (i, &m) in seg_normal.iter().enumerate() {
        let (a, b) = (i, (i + 1) % n);
        let na = mitre[a].unwrap_or(m);
        let nb = mitre[b].unwrap_or(m);
        // Quad corners: right side (p - n w) forward, then left side back, so the orientation
        // matches the discs' (positive area).
        let (ra, rb, lb, la) = (p[a] - na * w[a], p[b] - nb * w[b], p[b] + nb * w[b], p[a] + na * w[a]);
        let quad = [ra, rb, lb, la];
        let joins_previous = !left.is_empty() && mitre[a].is_some();
        if convex(quad) {
            if !joins_previous {
                flush(&mut left, &mut right, &mut out);
                left.push(ra);
                right.push(la);
            }
            left.push(rb);
            right.push(lb);
            if mitre[b].is_none() {
                discs.push(b);
                flush(&mut left, &mut right, &mut out);
            }
        } else {
            // A plain rectangle (always convex) with round ends where its neighbours meet it.
            flush(&mut left, &mut right, &mut out);
            let rect = vec![p[a] - m * w[a], p[b] - m * w[b], p[b] + m * w[b], p[a] + m * w[a]];
            if area2(&rect) > 0.0 {
                out.push(rect);
            }
            discs.push(a);
            discs.push(b);
        }
    }
    // A closed stroke's last run ends on the edge its first run began with: two polygons
    // sharing that edge, whose union is seamless.
    flush(&mut left, &mut right, &mut out);
    discs.sort_unstable();
    discs.dedup();
    for i in discs {
        if w[i] > 0.0 {
            out.push(disc(p[i], w[i], tolerance));
        }
    }
    out.retain(|poly| area2(poly) > 0.0);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn covers(polys: &[Vec<DVec2>], q: DVec2) -> i32 {
        // Winding number of all polygons around q.
        polys
            .iter()
            .map(|poly| {
                let n = poly.len();
                let mut wn = 0;
                for i in 0..n {
                    let (a, b) = (poly[i], poly[(i + 1) % n]);
                    let cross = (b - a).perp_dot(q - a);
                    if a.y <= q.y && b.y > q.y && cross > 0.0 {
                        wn += 1;
                    } else if a.y > q.y && b.y <= q.y && cross < 0.0 {
                        wn -= 1;
                    }
                }
                wn
            })
            .sum()
    }

    #[test]
    fn every_polygon_is_positive_and_the_outline_covers_exactly_the_stroke() {
        // A zigzag with sharp and gentle turns and a varying width.
        let pts: Vec<DVec2> = (0..40)
            .map(|i| {
                let x = i as f64 * 2.0;
                DVec2::new(
                    x,
                    20.0 + if i % 10 < 5 { (i % 10) as f64 * 3.0 } else { (10 - i % 10) as f64 * 3.0 }
                        + (x * 0.3).sin(),
                )
            })
            .collect();
        let widths: Vec<f32> = (0..40).map(|i| 1.0 + (i as f32 * 0.2).sin().abs() * 4.0).collect();
        let polys = outline(&pts, &widths, false, 1.0, 0.05);
        assert!(polys.iter().all(|p| area2(p) > 0.0));
        // Distance to the polyline vs coverage: well inside is covered, well outside is not.
        let dist = |q: DVec2| {
            let mut best = (f64::INFINITY, 0.0);
            for k in 0..pts.len() - 1 {
                let (a, b) = (pts[k], pts[k + 1]);
                let t = ((q - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
                let d = q.distance(a.lerp(b, t));
                if d < best.0 {
                    best = (d, f64::from(widths[k]) * (1.0 - t) + f64::from(widths[k + 1]) * t);
                }
            }
            best
        };
        let mut checked = 0;
        for y in 0..60 {
            for x in 0..90 {
                let q = DVec2::new(x as f64 + 0.25, y as f64 + 0.5);
                let (d, width) = dist(q);
                let inside = covers(&polys, q) > 0;
                if d < 0.5 * width - 0.3 {
                    assert!(inside, "{q} at {d} from the line, width {width}");
                    checked += 1;
                } else if d > 0.5 * 5.0 + 0.3 {
                    assert!(!inside, "{q} at {d}");
                }
            }
        }
        assert!(checked > 200);
    }
}
