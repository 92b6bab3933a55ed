//! Chaining (SPEC 7): the map's curves joined through junctions into long strokes. At each
//! junction the curve ends are paired greedily, straightest continuation first, while the turn
//! stays within the angle limit; a stroke follows the pairs.

use glam::DVec2;
use regionink_core::PlanarMap;

/// One curve of a chain and the direction it is walked in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Step {
    /// Curve index in the map.
    pub curve: u32,
    /// Walked from its last vertex to its first.
    pub reversed: bool,
}

/// A chain of curves: a stroke's skeleton.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Chain {
    /// The curves in walking order.
    pub steps: Vec<Step>,
    /// The chain comes back to its start (a closed curve, or a cycle of curves).
    pub closed: bool,
}

/// Unit direction leaving `points[0]` into the curve, measured over about `reach` px.
fn leaving(points: &[DVec2], reach: f64) -> DVec2 {
    let start = points[0];
    let mut walked = 0.0;
    let mut end = start;
    for w in points.windows(2) {
        walked += w[0].distance(w[1]);
        end = w[1];
        if walked >= reach {
            break;
        }
    }
    (end - start).normalize_or_zero()
}

/// Chains the curves of `map`; `angle_limit` in degrees is the largest turn a stroke takes at a
/// junction (0: no chaining).
pub fn chain(map: &PlanarMap, angle_limit: f64) -> Vec<Chain> {
    let n = map.curves.len();
    // End 2c is curve c's first vertex, 2c + 1 its last.
    let mut partner = vec![u32::MAX; 2 * n];
    let mut at_vertex: std::collections::BTreeMap<u32, Vec<(u32, DVec2)>> = Default::default();
    for (c, curve) in map.curves.iter().enumerate() {
        if curve.closed || curve.vertices.len() < 2 {
            continue;
        }
        let pts = map.curve_points(curve);
        let reach = (curve.length * 0.5).min(8.0);
        let mut rev = pts.clone();
        rev.reverse();
        at_vertex.entry(curve.vertices[0]).or_default().push((2 * c as u32, leaving(&pts, reach)));
        at_vertex
            .entry(*curve.vertices.last().expect("two vertices"))
            .or_default()
            .push((2 * c as u32 + 1, leaving(&rev, reach)));
    }
    let cos_limit = (180.0 - angle_limit.clamp(0.0, 180.0)).to_radians().cos();
    for ends in at_vertex.values().filter(|_| angle_limit > 0.0) {
        // Continuing from end a into end b is straight when a's and b's leaving directions are opposite.
        let mut pairs: Vec<(f64, u32, u32)> = Vec::new();
        for (i, &(a, da)) in ends.iter().enumerate() {
            for &(b, db) in &ends[i + 1..] {
                // A curve whose two ends meet here cannot continue into itself.
                if a / 2 == b / 2 {
                    continue;
                }
                let cos = da.dot(db);
                if cos <= cos_limit + 1e-12 {
                    pairs.push((cos, a, b));
                }
            }
        }
        pairs.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
        for (_, a, b) in pairs {
            if partner[a as usize] == u32::MAX && partner[b as usize] == u32::MAX {
                partner[a as usize] = b;
                partner[b as usize] = a;
            }
        }
    }
    let mut used = vec![false; n];
    let mut chains = Vec::new();
    // Walks from curve `c` entered at end `entry`; returns the steps and whether it came back.
    let walk = |start: u32, entry_end: u32, used: &mut [bool]| -> (Vec<Step>, bool) {
        let mut steps = Vec::new();
        let (mut c, mut entry) = (start, entry_end);
        loop {
            used[c as usize] = true;
            steps.push(Step { curve: c, reversed: entry % 2 == 1 });
            let exit = entry ^ 1;
            let next = partner[exit as usize];
            if next == u32::MAX {
                return (steps, false);
            }
            if next / 2 == start {
                return (steps, true);
            }
            c = next / 2;
            entry = next;
        }
    };
    // Open chains first, from an end with no partner, in curve order.
    for c in 0..n as u32 {
        if used[c as usize] {
            continue;
        }
        let curve = &map.curves[c as usize];
        if curve.closed {
            used[c as usize] = true;
            chains.push(Chain { steps: vec![Step { curve: c, reversed: false }], closed: true });
            continue;
        }
        for entry in [2 * c, 2 * c + 1] {
            if partner[entry as usize] == u32::MAX && !used[c as usize] {
                let (steps, closed) = walk(c, entry, &mut used);
                chains.push(Chain { steps, closed });
            }
        }
    }
    // What is left are cycles.
    for c in 0..n as u32 {
        if !used[c as usize] {
            let (steps, closed) = walk(c, 2 * c, &mut used);
            chains.push(Chain { steps, closed });
        }
    }
    chains
}

#[cfg(test)]
mod tests {
    use regionink_core::planar::Curve;

    use super::*;

    fn map_of(vertices: &[(f64, f64)], curves: &[&[u32]]) -> PlanarMap {
        let vertices: Vec<DVec2> = vertices.iter().map(|&(x, y)| DVec2::new(x, y)).collect();
        let curves = curves
            .iter()
            .map(|vs| {
                let length = vs.windows(2).map(|w| vertices[w[0] as usize].distance(vertices[w[1] as usize])).sum();
                Curve { vertices: vs.to_vec(), closed: false, left: 0, right: 0, variable: 0, length }
            })
            .collect();
        PlanarMap { width: 100, height: 100, vertices, curves, ..Default::default() }
    }

    #[test]
    fn a_t_junction_continues_straight_and_leaves_the_stem_alone() {
        // Vertex 1 is a T: 0-1 and 1-2 are collinear, 1-3 the stem.
        let map = map_of(&[(0.0, 50.0), (50.0, 50.0), (100.0, 50.0), (50.0, 100.0)], &[&[0, 1], &[1, 2], &[1, 3]]);
        let chains = chain(&map, 40.0);
        assert_eq!(chains.len(), 2);
        assert_eq!(chains[0].steps, [Step { curve: 0, reversed: false }, Step { curve: 1, reversed: false }]);
        assert_eq!(chains[1].steps, [Step { curve: 2, reversed: false }]);
        // No chaining at all with a zero limit.
        assert_eq!(chain(&map, 0.0).len(), 3);
    }

    #[test]
    fn a_square_of_four_curves_is_one_closed_chain_and_every_curve_is_used_once() {
        let map =
            map_of(&[(10.0, 10.0), (60.0, 10.0), (60.0, 60.0), (10.0, 60.0)], &[&[0, 1], &[2, 1], &[2, 3], &[0, 3]]);
        let chains = chain(&map, 95.0);
        assert_eq!(chains.len(), 1);
        assert!(chains[0].closed);
        let mut curves: Vec<u32> = chains[0].steps.iter().map(|s| s.curve).collect();
        curves.sort();
        assert_eq!(curves, [0, 1, 2, 3]);
        // At 80 degrees the corners stop the chain.
        assert_eq!(chain(&map, 80.0).len(), 4);
    }
}
