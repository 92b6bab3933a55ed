//! Region boundaries as closed rings of pieces: whole curves (walked with the region on their
//! left) and straight frame edges. A fill built from the displaced curves of its pieces meets
//! the strokes exactly (SPEC 7, line-driven regions).
//!
//! Every piece has its region on the left, so the pieces form the boundary of the region as a
//! 2-chain: however they are joined into rings, the non-zero winding number of the rings is 1
//! inside the region and 0 outside (holes included).

use std::collections::{BTreeMap, HashSet};

use glam::DVec2;
use regionink_core::PlanarMap;

use crate::geometry::{CurveLine, append_joined};

/// A piece of a region's boundary.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Piece {
    /// A whole curve, walked from its first vertex (or its last, when reversed).
    Curve {
        /// Curve index.
        curve: u32,
        /// Walked last vertex to first.
        reversed: bool,
    },
    /// A straight edge along the image frame between two map vertices.
    Frame(u32, u32),
}

/// Per region, its boundary as rings of pieces.
pub fn region_rings(map: &PlanarMap) -> Vec<Vec<Vec<Piece>>> {
    let n = map.regions.len();
    // Pieces per region, each with its first and last map vertex.
    let mut pieces: Vec<Vec<(u32, u32, Piece)>> = vec![Vec::new(); n];
    for (c, curve) in map.curves.iter().enumerate() {
        if curve.is_interior() || curve.vertices.is_empty() {
            continue;
        }
        let (first, last) = (curve.vertices[0], *curve.vertices.last().expect("a vertex"));
        let (first, last) = if curve.closed { (first, first) } else { (first, last) };
        if (curve.left as usize) < n {
            pieces[curve.left as usize].push((first, last, Piece::Curve { curve: c as u32, reversed: false }));
        }
        if (curve.right as usize) < n {
            pieces[curve.right as usize].push((last, first, Piece::Curve { curve: c as u32, reversed: true }));
        }
    }
    // Frame edges: triangle edges with no triangle on their other side.
    let directed: HashSet<(u32, u32)> =
        map.triangles.iter().flat_map(|t| [(t.v[0], t.v[1]), (t.v[1], t.v[2]), (t.v[2], t.v[0])]).collect();
    for t in &map.triangles {
        for (a, b) in [(t.v[0], t.v[1]), (t.v[1], t.v[2]), (t.v[2], t.v[0])] {
            if !directed.contains(&(b, a)) && (t.region as usize) < n {
                pieces[t.region as usize].push((a, b, Piece::Frame(a, b)));
            }
        }
    }
    pieces
        .into_iter()
        .map(|mut list| {
            // Deterministic: frame pieces come in triangle order, which is the map's.
            list.sort_by_key(|&(a, b, p)| (a, b, matches!(p, Piece::Frame(..)), piece_key(p)));
            let mut outgoing: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
            for (i, &(a, _, _)) in list.iter().enumerate().rev() {
                outgoing.entry(a).or_default().push(i);
            }
            let mut used = vec![false; list.len()];
            let mut rings = Vec::new();
            for start in 0..list.len() {
                if used[start] {
                    continue;
                }
                let mut ring = Vec::new();
                let mut i = start;
                loop {
                    used[i] = true;
                    ring.push(list[i].2);
                    let end = list[i].1;
                    if end == list[start].0 {
                        break;
                    }
                    let Some(next) = outgoing.get_mut(&end).and_then(|o| {
                        while let Some(&j) = o.last() {
                            if used[j] {
                                o.pop();
                            } else {
                                return Some(j);
                            }
                        }
                        None
                    }) else {
                        // An open chain (a map that is not a proper subdivision): keep what was walked.
                        break;
                    };
                    i = next;
                }
                rings.push(ring);
            }
            rings
        })
        .collect()
}

fn piece_key(p: Piece) -> (u32, u32) {
    match p {
        Piece::Curve { curve, reversed } => (curve, u32::from(reversed)),
        Piece::Frame(a, b) => (a, b),
    }
}

/// A ring's points from the curves' (displaced) lines; frame pieces are straight.
pub fn ring_points(ring: &[Piece], lines: &[CurveLine], map: &PlanarMap) -> Vec<DVec2> {
    let mut out: Vec<DVec2> = Vec::new();
    for &piece in ring {
        match piece {
            Piece::Curve { curve, reversed } => append_joined(&mut out, &lines[curve as usize].points, reversed),
            Piece::Frame(a, b) => {
                if out.is_empty() {
                    out.push(map.vertices[a as usize]);
                }
                out.push(map.vertices[b as usize]);
            }
        }
    }
    // The ring closes on its first point.
    if out.len() > 1 && out.first() == out.last() {
        out.pop();
    }
    out
}

/// Signed area (positive counter-clockwise in x-right, y-down pixel coordinates taken as a
/// plain x-y plane).
pub fn signed_area(ring: &[DVec2]) -> f64 {
    let n = ring.len();
    (0..n).map(|i| ring[i].perp_dot(ring[(i + 1) % n])).sum::<f64>() * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::curve_lines;

    #[test]
    fn rings_enclose_exactly_each_regions_area() {
        for seed in 0..4 {
            let map = regionink_planar::synthetic::random_map(seed, 200, 120, 16);
            let lines = curve_lines(&map, 0.0);
            let rings = region_rings(&map);
            for (r, region) in map.regions.iter().enumerate() {
                let area: f64 = rings[r].iter().map(|ring| signed_area(&ring_points(ring, &lines, &map))).sum();
                assert!(
                    (area - region.area).abs() < 1e-6 * (1.0 + region.area),
                    "seed {seed} region {r}: {area} vs {}",
                    region.area
                );
            }
        }
    }
}
