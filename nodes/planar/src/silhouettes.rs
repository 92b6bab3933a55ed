//! Silhouettes before details (issue 17, an extension of SPEC 6): a post-pass on a keep-set so
//! that an object's outline is never removed while lines inside it stay. Without it, an object
//! whose outline the optimizer lets go merges into the background while its windows, creases or
//! stickers stay, floating on the paper.
//!
//! **Nesting, from the original map.** Curves sharing a vertex form *line components*. The
//! components that touch the image frame are together the *frame component*; every other
//! component lies in one region, its *outer region* (the region just left of its leftmost
//! vertex). The other regions along a component are its *faces*, and a region is *inside* a
//! component when it is one of its faces or nested, at any depth, in one of them. Each component
//! gives a *scope*: its outer set O (its outer region) and its inside set I. The frame component's
//! scope has the background faces of the frame component as O and its other faces with
//! everything nested in them as I (an object cut by the frame, a ground plane). A region's
//! neighbours are in I or O when it is in I, so a region of I reaches the rest of the map only
//! through O.
//!
//! **Rule (SPEC style).** Given a keep-set and the regions it merges, for each scope (O, I):
//! - M: the regions of I merged with a region of O (the parts of the object that merged into
//!   what encloses it);
//! - N: the other regions of I that every path to O in the region-adjacency graph crosses M to
//!   reach (enclosed by M: a window of a body panel in M);
//! - a kept curve with both sides in M ∪ N is *stranded*: it lay inside an object whose outline
//!   around it is gone (a window outline, a seam between two merged panels, a crease of a merged
//!   panel).
//!
//! A *part* of M (its regions connected through deleted curves) *leaves something behind* when it
//! is a side of a stranded curve, or of a kept curve to a region outside I (a piece of its outline
//! that would float on the paper once the rest of it is gone: the part merged through another
//! side), or of a kept curve to a region of I outside M whose merged region is under half the
//! part's area (a fin, an engine, a window frame that stayed while the body around it merged
//! away). In a prefiltered map, a merged region under alpha px² (smaller than an island the
//! prefilter deletes) is measured with everything of I outside M it is attached to: a sliver
//! between kept lines at a junction beside a panel that stayed counts as that panel, and does not
//! bring a whole outline back for a few pixels (nor flip it from frame to frame of a shot), while
//! one that would float alone (the tip of a wing) is still a fin. A part whose kept borders
//! within I are all with regions at least half its size is a piece of the object that went: those
//! borders are the object's new silhouette.
//!
//! For every part that leaves something behind, every deleted curve between that part and O is
//! kept again: one *restored outline*. The part becomes its own region again, with its outline.
//! Scopes are visited from the outermost in, the merged regions recomputed after each
//! restoration, until no part leaves anything behind. Parts of an object that merge into the
//! background with nothing of theirs kept, and whole objects merged with everything inside
//! them, are left as the optimizer decided.
//!
//! (The two later conditions were added after a 25-instance scene: a distant object whose body
//! outline the optimizer let go kept its tail fin, a window and pieces of its outline, floating.)
//!
//! **Why the outline is restored rather than the inner curves dropped.** The optimizer kept the
//! inner curves (z >= tau): they are what it found worth drawing, and a window only reads as a
//! window inside its body. The silhouette is what keeps a drawing recognisable (SPEC 5's
//! calibration keeps silhouettes), so it comes before the details. Restoring never deletes a
//! curve the optimizer kept, and it only adds back curves along the object's own outline.
//!
//! **Consequences, by design.** The rule is topological: a thin ring between a doubled outline
//! and the object merging into the background while the inner line stays counts as a body losing
//! its outline around a kept curve, and its outer line is kept; a ground plane cut by the frame
//! keeps its horizon while a car on it is kept. Interior curves of a region that merged with
//! nothing are not its business (they are the optimizer's).
//!
//! Cost: building the nesting is linear in the map; a visit of all scopes is linear in the sum of
//! their inside sets (the map's size times its nesting depth), one union-find over the curves
//! after each restoration. Deterministic: everything in index order.

use std::collections::HashMap;

use glam::DVec2;
use regionink_core::PlanarMap;
use regionink_core::union_find::UnionFind;

/// What the post-pass did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Restored {
    /// Outlines restored (parts of an object separated again from what encloses it).
    pub outlines: usize,
    /// Curves kept again along those outlines.
    pub curves: usize,
}

/// One scope: an object (a line component and what is inside it) and what encloses it.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Scope {
    /// O: the enclosing regions.
    outer: Vec<u32>,
    /// I: the regions inside, ascending.
    inside: Vec<u32>,
}

/// The scopes of a map, outermost first, and each region's curves.
#[derive(Clone, Debug)]
struct Nesting {
    scopes: Vec<Scope>,
    region_curves: Vec<Vec<u32>>,
}

/// No component, no region.
const NONE: u32 = u32::MAX;

/// Line components: per curve its component, per component whether it touches the frame and its
/// leftmost vertex (least x, then least y, then least index).
struct Components {
    of_curve: Vec<u32>,
    on_frame: Vec<bool>,
    leftmost: Vec<u32>,
}

fn components(map: &PlanarMap) -> Components {
    let mut sets = UnionFind::new(map.vertices.len());
    for c in &map.curves {
        for pair in c.vertices.windows(2) {
            sets.union(pair[0], pair[1]);
        }
    }
    let (w, h) = (f64::from(map.width), f64::from(map.height));
    let on_frame = |p: DVec2| p.x == 0.0 || p.y == 0.0 || p.x == w || p.y == h;
    let left_of = |a: u32, b: u32| {
        let (pa, pb) = (map.vertices[a as usize], map.vertices[b as usize]);
        (pa.x, pa.y, a) < (pb.x, pb.y, b)
    };
    let mut index_of_set = vec![NONE; map.vertices.len()];
    let mut out =
        Components { of_curve: Vec::with_capacity(map.curves.len()), on_frame: Vec::new(), leftmost: Vec::new() };
    for c in &map.curves {
        let Some(&first) = c.vertices.first() else {
            out.of_curve.push(NONE);
            continue;
        };
        let set = sets.find(first) as usize;
        if index_of_set[set] == NONE {
            index_of_set[set] = out.leftmost.len() as u32;
            out.on_frame.push(false);
            out.leftmost.push(first);
        }
        let k = index_of_set[set] as usize;
        out.of_curve.push(k as u32);
        for &v in &c.vertices {
            out.on_frame[k] |= on_frame(map.vertices[v as usize]);
            if left_of(v, out.leftmost[k]) {
                out.leftmost[k] = v;
            }
        }
    }
    out
}

/// Per component off the frame, its outer region: the region of the triangle at its leftmost
/// vertex whose corner holds the direction -x (nothing of the component lies there, and no
/// other constraint meets that vertex). `NONE` for the frame component's parts.
fn outer_regions(map: &PlanarMap, comps: &Components) -> Vec<u32> {
    let mut outer = vec![NONE; comps.leftmost.len()];
    let mut wanted = vec![NONE; map.vertices.len()];
    for (k, &v) in comps.leftmost.iter().enumerate() {
        if !comps.on_frame[k] {
            wanted[v as usize] = k as u32;
        }
    }
    for t in &map.triangles {
        for corner in 0..3 {
            let v = t.v[corner];
            let k = wanted[v as usize];
            if k == NONE || outer[k as usize] != NONE {
                continue;
            }
            let p = map.vertices[v as usize];
            let a = map.vertices[t.v[(corner + 1) % 3] as usize] - p;
            let b = map.vertices[t.v[(corner + 2) % 3] as usize] - p;
            let s = a.perp_dot(b).signum();
            let d = DVec2::new(-1.0, 0.0);
            if a.perp_dot(b) != 0.0 && s * a.perp_dot(d) >= 0.0 && s * d.perp_dot(b) >= 0.0 {
                outer[k as usize] = t.region;
            }
        }
    }
    outer
}

impl Nesting {
    fn new(map: &PlanarMap) -> Self {
        let n = map.regions.len();
        let comps = components(map);
        let outer = outer_regions(map, &comps);
        // Each region's component when it is a face of one off the frame (first curve wins on a
        // map that is not planar, which only a bug gives).
        let mut face_of = vec![NONE; n];
        let mut region_curves = vec![Vec::new(); n];
        for (i, c) in map.curves.iter().enumerate() {
            region_curves[c.left as usize].push(i as u32);
            if c.right != c.left {
                region_curves[c.right as usize].push(i as u32);
            }
            let k = comps.of_curve[i];
            if k == NONE || outer[k as usize] == NONE {
                continue;
            }
            for side in [c.left, c.right] {
                if side != outer[k as usize] && face_of[side as usize] == NONE {
                    face_of[side as usize] = k;
                }
            }
        }
        let k_count = comps.leftmost.len();
        let frame = k_count; // the frame component's scope
        let mut inside = vec![Vec::new(); k_count + 1];
        let mut depth = vec![0usize; k_count + 1];
        for r in 0..n {
            // Walk up: face of k, k's outer region, its component, ... to the top level (a
            // bounded walk, so a cycle a bug could make ends).
            let (mut region, mut k, mut steps) = (r, face_of[r], 0usize);
            let mut chain = Vec::new();
            while k != NONE && steps <= k_count {
                chain.push(k as usize);
                region = outer[k as usize] as usize;
                k = face_of[region];
                steps += 1;
            }
            if !map.regions[region].background {
                chain.push(frame);
            }
            for (up, &k) in chain.iter().enumerate() {
                inside[k].push(r as u32);
                if up == 0 {
                    depth[k] = chain.len() - 1;
                }
            }
        }
        let top_background: Vec<u32> =
            (0..n).filter(|&r| face_of[r] == NONE && map.regions[r].background).map(|r| r as u32).collect();
        let mut order: Vec<usize> = (0..=k_count).filter(|&k| !inside[k].is_empty()).collect();
        order.sort_by_key(|&k| (if k == frame { 0 } else { depth[k] + 1 }, k));
        let scopes = order
            .into_iter()
            .filter_map(|k| {
                let o = if k == frame { top_background.clone() } else { vec![outer[k]] };
                (!o.is_empty()).then(|| Scope { outer: o, inside: std::mem::take(&mut inside[k]) })
            })
            .collect();
        Self { scopes, region_curves }
    }
}

/// A part of an object that stayed beside one that merged away is a detail of it (its outline
/// comes back) when the merged part is over this many times its area; otherwise the merged part
/// is a piece of the object that went and the border between them its new silhouette.
const DETAIL_SHARE: f64 = 2.0;

/// Per-region scratch of a scope visit, stamped so that nothing is cleared between scopes.
struct Scratch {
    stamp: u32,
    member: Vec<u32>,
    outer: Vec<u32>,
    outer_group: Vec<u32>,
    class: Vec<Class>,
    /// Per region of M: the index of its part (`NONE` until the parts are walked).
    part: Vec<u32>,
    /// Per merged group (its representative), stamped: the area of its regions in I outside M.
    group_stamp: Vec<u32>,
    group_area: Vec<f64>,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Class {
    /// In M.
    Merged,
    /// In I, neither in M nor yet reached from O.
    Unreached,
    /// In I, reached from O without crossing M.
    Reached,
}

/// Keeps, in `keep` (one flag per curve of `map`), every outline the rule of the module
/// documentation needs, and says how many it restored.
pub fn keep_silhouettes(map: &PlanarMap, keep: &mut [bool]) -> Restored {
    let mut restored = Restored::default();
    if keep.len() != map.curves.len() || map.curves.is_empty() {
        return restored;
    }
    let nesting = Nesting::new(map);
    let n = map.regions.len();
    let mut scratch = Scratch {
        stamp: 0,
        member: vec![0; n],
        outer: vec![0; n],
        outer_group: vec![0; n],
        class: vec![Class::Unreached; n],
        part: vec![NONE; n],
        group_stamp: vec![0; n],
        group_area: vec![0.0; n],
    };
    let mut group = groups(map, keep);
    loop {
        let before = restored;
        for scope in &nesting.scopes {
            let r = restore_scope(map, &nesting, scope, keep, &group, &mut scratch);
            if r.outlines > 0 {
                restored.outlines += r.outlines;
                restored.curves += r.curves;
                group = groups(map, keep);
            }
        }
        if restored == before {
            return restored;
        }
    }
}

/// Each region's merged group (its representative) under `keep`.
fn groups(map: &PlanarMap, keep: &[bool]) -> Vec<u32> {
    let mut sets = UnionFind::new(map.regions.len());
    for (c, &kept) in map.curves.iter().zip(keep) {
        if !kept {
            sets.union(c.left, c.right);
        }
    }
    (0..map.regions.len() as u32).map(|r| sets.find(r)).collect()
}

/// One scope's check and restorations (see the module documentation).
fn restore_scope(
    map: &PlanarMap,
    nesting: &Nesting,
    scope: &Scope,
    keep: &mut [bool],
    group: &[u32],
    s: &mut Scratch,
) -> Restored {
    s.stamp += 1;
    let stamp = s.stamp;
    for &o in &scope.outer {
        s.outer[o as usize] = stamp;
        s.outer_group[group[o as usize] as usize] = stamp;
    }
    let mut any_merged = false;
    for &r in &scope.inside {
        let merged = s.outer_group[group[r as usize] as usize] == stamp;
        s.member[r as usize] = stamp;
        s.class[r as usize] = if merged { Class::Merged } else { Class::Unreached };
        s.part[r as usize] = NONE;
        any_merged |= merged;
    }
    if !any_merged {
        return Restored::default();
    }
    // Reach I from O without crossing M; what stays unreached is N.
    let is = |s: &Scratch, r: u32, c: Class| s.member[r as usize] == stamp && s.class[r as usize] == c;
    let mut queue: Vec<u32> = Vec::new();
    for &r in &scope.inside {
        let touches_outer = || map.regions[r as usize].neighbours.iter().any(|&q| s.outer[q as usize] == stamp);
        if is(s, r, Class::Unreached) && touches_outer() {
            s.class[r as usize] = Class::Reached;
            queue.push(r);
        }
    }
    while let Some(r) = queue.pop() {
        for &q in &map.regions[r as usize].neighbours {
            if is(s, q, Class::Unreached) {
                s.class[q as usize] = Class::Reached;
                queue.push(q);
            }
        }
    }
    // The parts of M (their regions connected through deleted curves) with their areas, and the
    // area of each merged region of I outside M.
    let mut parts: Vec<Vec<u32>> = Vec::new();
    let mut part_area: Vec<f64> = Vec::new();
    for &r in &scope.inside {
        if !is(s, r, Class::Merged) || s.part[r as usize] != NONE {
            continue;
        }
        let id = parts.len() as u32;
        let (mut part, mut area, mut next) = (vec![r], 0.0, 0);
        s.part[r as usize] = id;
        while next < part.len() {
            let u = part[next];
            next += 1;
            area += map.regions[u as usize].area;
            for &c in &nesting.region_curves[u as usize] {
                let curve = &map.curves[c as usize];
                let other = if curve.left == u { curve.right } else { curve.left };
                if !keep[c as usize] && is(s, other, Class::Merged) && s.part[other as usize] == NONE {
                    s.part[other as usize] = id;
                    part.push(other);
                }
            }
        }
        parts.push(part);
        part_area.push(area);
    }
    for &r in &scope.inside {
        if !is(s, r, Class::Merged) {
            let g = group[r as usize] as usize;
            if s.group_stamp[g] != stamp {
                s.group_stamp[g] = stamp;
                s.group_area[g] = 0.0;
            }
            s.group_area[g] += map.regions[r as usize].area;
        }
    }
    // Parts of M that leave something of the object drawn on its own: beside a kept curve with
    // both sides in M or N (stranded: a window, a seam, a crease), a kept curve between them and
    // what encloses the object (a piece of their outline, floating once the rest of it is gone),
    // or a kept curve between them and a smaller part of the object that stayed (a fin whose
    // body merged away; a part that merges beside a larger one that stayed is left merged).
    let stranded_side = |s: &Scratch, r: u32| is(s, r, Class::Merged) || is(s, r, Class::Unreached);
    // A part that stayed smaller than an island the prefilter deletes is measured with what it is
    // attached to (a sliver at a junction is no fin; the tip of a wing floating alone is).
    let min_detail = map.prefilter.as_ref().map_or(0.0, |p| p.alpha);
    let attached = attached_areas(map, scope, s, group, min_detail);
    let leaves_something = |s: &Scratch, r: u32, area: f64| {
        nesting.region_curves[r as usize].iter().any(|&c| {
            let curve = &map.curves[c as usize];
            if !keep[c as usize] {
                return false;
            }
            let other = if curve.left == r { curve.right } else { curve.left };
            let stranded = stranded_side(s, curve.left) && stranded_side(s, curve.right);
            let fragment = s.member[other as usize] != stamp;
            let own = s.group_area[group[other as usize] as usize];
            let stayed = if own < min_detail { attached.get(&other).copied().unwrap_or(own) } else { own };
            let smaller_part = is(s, other, Class::Reached) && stayed * DETAIL_SHARE < area;
            stranded || fragment || smaller_part
        })
    };
    let leaving: Vec<bool> =
        parts.iter().zip(&part_area).map(|(part, &area)| part.iter().any(|&r| leaves_something(s, r, area))).collect();
    let mut restored = Restored::default();
    for (part, _) in parts.iter().zip(leaving).filter(|(_, l)| *l) {
        // Restoring keeps curves between a part and the regions outside I only, which never
        // join or split the parts of M: every part is found above, once.
        let curves = restore_part(map, nesting, part, keep, s.stamp, &s.member);
        if curves > 0 {
            restored.outlines += 1;
            restored.curves += curves;
        }
    }
    restored
}

/// Per region of I reached from O whose merged group is under `min_detail` (px²), the area of all
/// the reached regions it touches, at any remove, through the others: a sliver of a few pixels
/// between kept lines at a junction is measured by what it is attached to, while one that floats
/// alone (the tip of a wing) is still a fin. Empty when there is no such region.
fn attached_areas(map: &PlanarMap, scope: &Scope, s: &Scratch, group: &[u32], min_detail: f64) -> HashMap<u32, f64> {
    let reached = |r: u32| s.member[r as usize] == s.stamp && s.class[r as usize] == Class::Reached;
    let small: Vec<u32> = scope
        .inside
        .iter()
        .copied()
        .filter(|&r| reached(r) && s.group_area[group[r as usize] as usize] < min_detail)
        .collect();
    let mut out = HashMap::new();
    if small.is_empty() {
        return out;
    }
    let local: HashMap<u32, u32> =
        scope.inside.iter().copied().filter(|&r| reached(r)).enumerate().map(|(i, r)| (r, i as u32)).collect();
    let mut clusters = UnionFind::new(local.len());
    for (&r, &i) in &local {
        for q in &map.regions[r as usize].neighbours {
            if let Some(&j) = local.get(q) {
                clusters.union(i, j);
            }
        }
    }
    let mut area: HashMap<u32, f64> = HashMap::new();
    let mut order: Vec<(u32, u32)> = local.iter().map(|(&r, &i)| (r, i)).collect();
    order.sort_unstable();
    for &(r, i) in &order {
        *area.entry(clusters.find(i)).or_default() += map.regions[r as usize].area;
    }
    for r in small {
        out.insert(r, area[&clusters.find(local[&r])]);
    }
    out
}

/// Keeps every deleted curve between `part` (regions of M connected through deleted curves)
/// and the regions outside I (`member` not stamped `stamp`); returns how many.
fn restore_part(
    map: &PlanarMap,
    nesting: &Nesting,
    part: &[u32],
    keep: &mut [bool],
    stamp: u32,
    member: &[u32],
) -> usize {
    let mut outline: Vec<u32> = part
        .iter()
        .flat_map(|&r| nesting.region_curves[r as usize].iter().map(move |&c| (r, c)))
        .filter(|&(r, c)| {
            let curve = &map.curves[c as usize];
            let other = if curve.left == r { curve.right } else { curve.left };
            !keep[c as usize] && member[other as usize] != stamp
        })
        .map(|(_, c)| c)
        .collect();
    outline.sort_unstable();
    outline.dedup();
    for &c in &outline {
        keep[c as usize] = true;
    }
    outline.len()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::random_map;
    use regionink_core::rng::SplitMix64;

    fn random_keep(map: &PlanarMap, seed: u64, p: f64) -> Vec<bool> {
        let mut rng = SplitMix64(seed);
        map.curves.iter().map(|_| rng.next_f64() >= p).collect()
    }

    #[test]
    fn the_pass_reaches_a_fixpoint_and_only_adds_curves() {
        let mut restored_any = 0;
        for (seed, alpha) in (0..12).flat_map(|seed| [(seed, None), (seed, Some(35.0))]) {
            let mut map = random_map(seed, 160, 96, 14);
            // With the prefilter's alpha, slivers are measured with what they are attached to.
            map.prefilter = alpha.map(|alpha| regionink_core::planar::PrefilterStats { alpha, ..Default::default() });
            for p in [0.2, 0.5, 0.8] {
                let before = random_keep(&map, seed + 100, p);
                let mut keep = before.clone();
                let r = keep_silhouettes(&map, &mut keep);
                assert!(before.iter().zip(&keep).all(|(b, k)| !b || *k), "a kept curve was deleted");
                assert_eq!(keep.iter().zip(&before).filter(|(k, b)| **k && !**b).count(), r.curves);
                assert!(r.outlines <= r.curves);
                let mut again = keep.clone();
                assert_eq!(keep_silhouettes(&map, &mut again), Restored::default(), "seed {seed}, p {p}");
                restored_any += r.outlines;
            }
        }
        assert!(restored_any > 0, "random maps exercise the rule");
    }

    #[test]
    fn every_curve_kept_or_none_restores_nothing() {
        let map = random_map(4, 160, 96, 14);
        for flag in [true, false] {
            let mut keep = vec![flag; map.curves.len()];
            assert_eq!(keep_silhouettes(&map, &mut keep), Restored::default());
        }
    }

    #[test]
    fn every_region_off_the_top_level_is_inside_the_scope_of_its_outer_component() {
        let map = random_map(2, 160, 96, 14);
        let nesting = Nesting::new(&map);
        for scope in &nesting.scopes {
            assert!(!scope.outer.is_empty() && !scope.inside.is_empty());
            assert!(scope.inside.windows(2).all(|w| w[0] < w[1]));
            let inside: std::collections::HashSet<u32> = scope.inside.iter().copied().collect();
            for &r in &scope.inside {
                assert!(!scope.outer.contains(&r));
                for q in &map.regions[r as usize].neighbours {
                    assert!(inside.contains(q) || scope.outer.contains(q), "region {r}'s neighbour {q} escapes");
                }
            }
        }
    }
}
