//! Silhouettes before details (issue 17): hand-made objects on a background — bodies with windows,
//! panels split by a seam, objects nested in objects, an object cut by the frame — whose
//! priorities remove an outline and keep what is inside it, and a grid of 25 cars with low random
//! priorities where the rule must hold for every car.

mod common;

use std::collections::HashSet;

use common::*;
use glam::DVec2;
use regionink_core::rng::SplitMix64;
use regionink_core::{Buffers, PlanarMap, Priorities, Simplified};
use regionink_planar::{PlanarMapParams, planar_map, threshold_with};

type Segments = Vec<[(f64, f64); 2]>;

const W: u32 = 200;
const H: u32 = 100;

fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Segments {
    vec![[(x0, y0), (x1, y0)], [(x1, y0), (x1, y1)], [(x1, y1), (x0, y1)], [(x0, y1), (x0, y0)]]
}

/// A drawing of `segs` whose object pixels are inside `bodies` (x0, y0, x1, y1).
struct Drawing {
    map: PlanarMap,
    buffers: Buffers,
}

impl Drawing {
    fn new(width: u32, height: u32, segs: &[[(f64, f64); 2]], bodies: &[[f64; 4]]) -> Self {
        let bodies = bodies.to_vec();
        let buffers = buffers_with(width, height, 1.0, move |x, y| {
            bodies.iter().any(|b| x > b[0] && x < b[2] && y > b[1] && y < b[3])
        });
        let map = planar_map(&lines_of(width, height, segs), &buffers, &PlanarMapParams::default()).unwrap();
        check_map(&map, 0);
        Self { map, buffers }
    }

    /// The region at `(x, y)`.
    fn at(&self, x: f64, y: f64) -> u32 {
        let r = Locator::new(&self.map).regions_at(DVec2::new(x, y));
        assert_eq!(r.len(), 1, "one region at ({x}, {y})");
        r[0]
    }

    /// Priorities of 1, except 0 for the variables between the given pairs of points' regions
    /// (a pair of one point twice: that region's interior curves).
    fn priorities(&self, deleted: &[[(f64, f64); 2]]) -> Priorities {
        let mut z = vec![1.0; self.map.variables.len()];
        for [a, b] in deleted {
            let (ra, rb) = (self.at(a.0, a.1), self.at(b.0, b.1));
            let pair = [ra.min(rb), ra.max(rb)];
            let mut found = false;
            for (i, v) in self.map.variables.iter().enumerate() {
                if v.regions == pair {
                    z[i] = 0.0;
                    found = true;
                }
            }
            assert!(found, "no variable between {a:?} and {b:?}");
        }
        Priorities { z, ..Default::default() }
    }

    fn threshold(&self, deleted: &[[(f64, f64); 2]], silhouettes: bool) -> Simplified {
        let s = threshold_with(&self.map, &self.priorities(deleted), &self.buffers, 0.1, 0, silhouettes).unwrap();
        assert_invariant(&self.map, &s);
        s
    }

    /// Whether the regions at two points were merged.
    fn merged(&self, s: &Simplified, a: (f64, f64), b: (f64, f64)) -> bool {
        s.region_of[self.at(a.0, a.1) as usize] == s.region_of[self.at(b.0, b.1) as usize]
    }
}

/// SPEC 6's invariant, from outside the crate: deleted curves separate nothing, kept ones
/// separate their merged regions or lie inside one, label pixels agree.
fn assert_invariant(map: &PlanarMap, s: &Simplified) {
    let kept: HashSet<u32> = s.kept_curves.iter().copied().collect();
    for (i, c) in map.curves.iter().enumerate() {
        if !kept.contains(&(i as u32)) {
            assert_eq!(s.region_of[c.left as usize], s.region_of[c.right as usize], "deleted curve {i} separates");
        }
    }
    let mut used = vec![false; s.map.regions.len()];
    for &r in &s.region_of {
        used[r as usize] = true;
    }
    assert!(used.iter().all(|&u| u), "a rebuilt region holds no original region");
    let (a, b) = (&map.labels.labels, &s.map.labels.labels);
    let disagree = a.iter().zip(b).filter(|(o, n)| s.region_of[**o as usize] != **n).count();
    assert!(disagree * 1000 <= a.len(), "{disagree} label pixels disagree");
}

const BG: (f64, f64) = (5.0, 5.0);

/// A car body (20..120 x 20..70) with two windows.
fn car() -> Drawing {
    let mut segs = rect(20.0, 20.0, 120.0, 70.0);
    segs.extend(rect(30.0, 30.0, 60.0, 50.0));
    segs.extend(rect(75.0, 30.0, 110.0, 50.0));
    Drawing::new(W, H, &segs, &[[20.0, 20.0, 120.0, 70.0]])
}

#[test]
fn a_body_merged_into_the_background_keeps_its_outline_while_its_windows_stay() {
    let d = car();
    assert_eq!(d.map.regions.len(), 4);
    let body = (25.0, 60.0);
    let off = d.threshold(&[[body, BG]], false);
    assert!(d.merged(&off, body, BG), "without the rule the body merges into the background");
    assert_eq!((off.map.regions.len(), off.restored_outlines), (3, 0));
    let on = d.threshold(&[[body, BG]], true);
    assert!(!d.merged(&on, body, BG));
    assert_eq!((on.map.regions.len(), on.restored_outlines, on.restored_outline_curves), (4, 1, 1));
    assert_eq!(on.kept_curves.len(), d.map.curves.len());
    let summary = regionink_core::Value::Simplified(on.into()).summary();
    assert_eq!(summary["restored_outlines"], 1);
}

#[test]
fn nothing_changes_when_the_outline_stays_or_the_inside_goes_too() {
    let d = car();
    let (body, w1, w2) = ((25.0, 60.0), (40.0, 40.0), (90.0, 40.0));
    for deleted in [vec![[w1, body]], vec![[w1, body], [w2, body]], vec![[body, BG], [w1, body], [w2, body]], vec![]] {
        let (on, off) = (d.threshold(&deleted, true), d.threshold(&deleted, false));
        assert_eq!(on.restored_outlines, 0, "{deleted:?}");
        assert_eq!((&on.region_of, &on.kept_curves), (&off.region_of, &off.kept_curves), "{deleted:?}");
        let summary = regionink_core::Value::Simplified(off.into()).summary();
        assert!(summary.get("restored_outlines").is_none());
    }
}

#[test]
fn a_crease_inside_a_merged_body_keeps_its_outline() {
    let mut segs = rect(20.0, 20.0, 120.0, 70.0);
    segs.push([(20.0, 45.0), (70.0, 45.0)]);
    let d = Drawing::new(W, H, &segs, &[[20.0, 20.0, 120.0, 70.0]]);
    assert_eq!((d.map.regions.len(), d.map.interior_curve_count()), (2, 1));
    let on = d.threshold(&[[(25.0, 60.0), BG]], true);
    assert_eq!(on.restored_outlines, 1);
    assert!(!d.merged(&on, (25.0, 60.0), BG));
    // The crease deleted too: the body goes as a whole.
    let both = d.threshold(&[[(25.0, 60.0), BG], [(25.0, 60.0), (25.0, 60.0)]], true);
    assert_eq!((both.restored_outlines, both.map.regions.len()), (0, 1));
}

/// A body, an object nested in it, a detail nested in that.
fn nested() -> Drawing {
    let mut segs = rect(20.0, 10.0, 180.0, 90.0);
    segs.extend(rect(40.0, 25.0, 150.0, 75.0));
    segs.extend(rect(60.0, 40.0, 90.0, 60.0));
    Drawing::new(W, H, &segs, &[[20.0, 10.0, 180.0, 90.0]])
}

#[test]
fn an_object_merged_into_the_object_it_is_nested_in_keeps_its_outline() {
    let d = nested();
    let (body, object, detail) = ((30.0, 15.0), (45.0, 30.0), (75.0, 50.0));
    let inner = d.threshold(&[[object, body]], true);
    assert_eq!(inner.restored_outlines, 1);
    assert!(!d.merged(&inner, object, body) && !d.merged(&inner, body, BG));
    // Both outlines gone, the detail kept: both come back, the outer one first.
    let both = d.threshold(&[[object, body], [body, BG]], true);
    assert_eq!((both.restored_outlines, both.map.regions.len()), (2, 4));
    // The detail merged too: nothing inside the object is kept, it goes.
    let all = d.threshold(&[[object, body], [detail, object]], true);
    assert_eq!((all.restored_outlines, all.map.regions.len()), (0, 2));
    // The object's outline kept, the body's gone: the object's outline is inside the body.
    let outer = d.threshold(&[[body, BG]], true);
    assert_eq!(outer.restored_outlines, 1);
    assert!(!d.merged(&outer, body, BG));
}

/// A body split by a seam at x = 70 into two panels; a window in the left panel and, when
/// `straddling`, one across the seam.
fn panels(straddling: bool) -> Drawing {
    let mut segs = rect(20.0, 20.0, 120.0, 70.0);
    segs.push([(70.0, 20.0), (70.0, 70.0)]);
    segs.extend(rect(30.0, 30.0, 50.0, 50.0));
    if straddling {
        segs.extend(rect(60.0, 35.0, 85.0, 60.0));
    }
    Drawing::new(W, H, &segs, &[[20.0, 20.0, 120.0, 70.0]])
}

#[test]
fn a_panel_may_merge_into_the_background_when_nothing_inside_it_is_kept() {
    let d = panels(false);
    let (left, right) = ((25.0, 25.0), (100.0, 40.0));
    let s = d.threshold(&[[right, BG]], true);
    assert_eq!(s.restored_outlines, 0, "the seam is the new silhouette");
    assert!(d.merged(&s, right, BG) && !d.merged(&s, left, BG));
    let s = d.threshold(&[[left, BG]], true);
    assert_eq!(s.restored_outlines, 1, "the left panel holds a window");
    assert!(!d.merged(&s, left, BG) && !d.merged(&s, right, BG));
}

#[test]
fn a_window_across_a_seam_keeps_both_panels_outlines() {
    let d = panels(true);
    let (left, right) = ((25.0, 25.0), (100.0, 40.0));
    let off = d.threshold(&[[left, BG], [right, BG]], false);
    assert!(d.merged(&off, left, BG) && d.merged(&off, right, BG));
    let on = d.threshold(&[[left, BG], [right, BG]], true);
    assert_eq!(on.restored_outlines, 2);
    assert!(!d.merged(&on, left, BG) && !d.merged(&on, right, BG));
    // The seam deleted too: the body is one part, one outline.
    let one = d.threshold(&[[left, BG], [right, BG], [left, right]], true);
    assert_eq!(one.restored_outlines, 1);
}

#[test]
fn an_object_cut_by_the_frame_keeps_its_outline() {
    let segs: Segments =
        vec![[(20.0, 100.0), (20.0, 40.0)], [(20.0, 40.0), (120.0, 40.0)], [(120.0, 40.0), (120.0, 100.0)]]
            .into_iter()
            .chain(rect(40.0, 55.0, 70.0, 85.0))
            .collect();
    let d = Drawing::new(W, H, &segs, &[[20.0, 40.0, 120.0, 100.0]]);
    let body = (25.0, 95.0);
    assert!(
        !d.map.regions[d.at(body.0, body.1) as usize].background && d.map.regions[d.at(BG.0, BG.1) as usize].background
    );
    let off = d.threshold(&[[body, BG]], false);
    assert!(d.merged(&off, body, BG));
    let on = d.threshold(&[[body, BG]], true);
    assert_eq!(on.restored_outlines, 1);
    assert!(!d.merged(&on, body, BG));
}

/// A grid of 5 x 5 cars: octagonal bodies, two windows each, every other car split by a seam
/// (its second window across the seam), every third with a crease.
struct Grid {
    drawing: Drawing,
    /// Per car: its body polygon's bounding box, inset by the chamfer for the octagon test.
    cars: Vec<[f64; 4]>,
}

const CHAMFER: f64 = 8.0;

fn inside_car(car: &[f64; 4], p: DVec2) -> bool {
    let [x0, y0, x1, y1] = *car;
    let inside_box = p.x > x0 && p.x < x1 && p.y > y0 && p.y < y1;
    let corner = |cx: f64, cy: f64| (p.x - cx).abs() + (p.y - cy).abs() < CHAMFER;
    inside_box && !corner(x0, y0) && !corner(x1, y0) && !corner(x1, y1) && !corner(x0, y1)
}

fn grid() -> Grid {
    let (w, h) = (800u32, 450u32);
    let mut segs = Segments::new();
    let mut cars = Vec::new();
    for i in 0..25 {
        let (cx, cy) = (20.0 + (i % 5) as f64 * 156.0, 15.0 + (i / 5) as f64 * 86.0);
        let [x0, y0, x1, y1] = [cx, cy, cx + 120.0, cy + 64.0];
        let c = CHAMFER;
        let octagon = [
            (x0 + c, y0),
            (x1 - c, y0),
            (x1, y0 + c),
            (x1, y1 - c),
            (x1 - c, y1),
            (x0 + c, y1),
            (x0, y1 - c),
            (x0, y0 + c),
        ];
        for k in 0..8 {
            segs.push([octagon[k], octagon[(k + 1) % 8]]);
        }
        segs.extend(rect(x0 + 12.0, y0 + 12.0, x0 + 40.0, y0 + 34.0));
        if i % 2 == 0 {
            segs.push([(x0 + 60.0, y0), (x0 + 60.0, y1)]);
            segs.extend(rect(x0 + 50.0, y0 + 14.0, x0 + 75.0, y0 + 40.0));
        } else {
            segs.extend(rect(x0 + 70.0, y0 + 12.0, x0 + 105.0, y0 + 34.0));
        }
        if i % 3 == 0 {
            segs.push([(x0, y0 + 48.0), (x0 + 45.0, y0 + 48.0)]);
        }
        cars.push([x0, y0, x1, y1]);
    }
    let bodies: Vec<[f64; 4]> = cars.clone();
    Grid { drawing: Drawing::new(w, h, &segs, &bodies), cars }
}

/// A point inside each region: the centroid of its largest triangle.
fn region_points(map: &PlanarMap) -> Vec<DVec2> {
    let mut best = vec![(-1.0, DVec2::ZERO); map.regions.len()];
    for t in &map.triangles {
        let [a, b, c] = t.v.map(|i| map.vertices[i as usize]);
        let area = (b - a).perp_dot(c - a).abs();
        if area > best[t.region as usize].0 {
            best[t.region as usize] = (area, (a + b + c) / 3.0);
        }
    }
    best.into_iter().map(|(_, p)| p).collect()
}

/// The rule, checked car by car from the drawing's own geometry: with M the car's regions merged
/// into the background and N those of its other regions every path to the background reaches
/// through M, no kept curve has both sides in M or N; and so, the outline of a car whose inside
/// keeps a curve is never entirely removed. Returns the cars that break it.
fn cars_breaking_the_rule(g: &Grid, s: &Simplified) -> Vec<usize> {
    let map = &g.drawing.map;
    let points = region_points(map);
    let bg = g.drawing.at(BG.0, BG.1);
    let kept: HashSet<u32> = s.kept_curves.iter().copied().collect();
    let mut breaking = Vec::new();
    for (i, car) in g.cars.iter().enumerate() {
        let regions: HashSet<u32> =
            (0..map.regions.len() as u32).filter(|&r| inside_car(car, points[r as usize])).collect();
        assert!(regions.len() >= 3, "car {i} has {} regions", regions.len());
        let merged: HashSet<u32> =
            regions.iter().copied().filter(|&r| s.region_of[r as usize] == s.region_of[bg as usize]).collect();
        let mut reached: HashSet<u32> = HashSet::new();
        let mut stack: Vec<u32> = regions
            .iter()
            .copied()
            .filter(|r| !merged.contains(r) && map.regions[*r as usize].neighbours.contains(&bg))
            .collect();
        while let Some(r) = stack.pop() {
            if reached.insert(r) {
                for &q in &map.regions[r as usize].neighbours {
                    if regions.contains(&q) && !merged.contains(&q) && !reached.contains(&q) {
                        stack.push(q);
                    }
                }
            }
        }
        let stranded_side = |r: u32| regions.contains(&r) && !reached.contains(&r);
        let mut inside_kept = false;
        let mut outline_kept = false;
        for (c, curve) in map.curves.iter().enumerate() {
            let (l, r) = (curve.left, curve.right);
            if !kept.contains(&(c as u32)) {
                continue;
            }
            if regions.contains(&l) && regions.contains(&r) {
                inside_kept = true;
                if stranded_side(l) && stranded_side(r) {
                    breaking.push(i);
                    break;
                }
            } else if regions.contains(&l) || regions.contains(&r) {
                outline_kept = true;
            }
        }
        if inside_kept && !outline_kept && breaking.last() != Some(&i) {
            breaking.push(i);
        }
    }
    breaking
}

#[test]
fn every_car_of_a_grid_of_25_keeps_its_outline_while_its_inside_is_kept() {
    let g = grid();
    let map = &g.drawing.map;
    let (mut restored, mut broken_without) = (0, 0);
    for seed in 0..8 {
        let mut rng = SplitMix64(seed);
        let z: Vec<f32> = map.variables.iter().map(|_| (rng.next_f64() * 0.25) as f32).collect();
        let p = Priorities { z, ..Default::default() };
        let on = threshold_with(map, &p, &g.drawing.buffers, 0.1, 0, true).unwrap();
        let off = threshold_with(map, &p, &g.drawing.buffers, 0.1, 0, false).unwrap();
        assert_invariant(map, &on);
        assert_eq!(cars_breaking_the_rule(&g, &on), Vec::<usize>::new(), "seed {seed}");
        assert!(on.kept_curves.len() >= off.kept_curves.len());
        assert_eq!(on.kept_curves.len() - off.kept_curves.len(), on.restored_outline_curves);
        let again = threshold_with(map, &p, &g.drawing.buffers, 0.1, 0, true).unwrap();
        assert_eq!(again, on, "deterministic");
        restored += on.restored_outlines;
        broken_without += cars_breaking_the_rule(&g, &off).len();
    }
    assert!(broken_without > 20, "the scene shows the issue without the rule ({broken_without} cars)");
    assert!(restored > 20, "{restored} outlines restored");
}

#[test]
fn a_piece_of_outline_left_around_a_body_that_merged_away_brings_the_rest_back() {
    // A body split by a seam into two panels, nothing inside: the left panel's outline and the
    // seam deleted, the right panel's outline kept. Without the rule the right panel merges into
    // the background through the left one and its outline floats on the paper.
    let d = panels(false);
    let (left, right) = ((25.0, 25.0), (100.0, 40.0));
    let deleted = [[left, BG], [left, right]];
    let off = d.threshold(&deleted, false);
    assert!(d.merged(&off, right, BG) && off.map.interior_curve_count() > 0, "the right outline floats");
    let on = d.threshold(&deleted, true);
    assert_eq!(on.restored_outlines, 1);
    assert!(!d.merged(&on, left, BG) && !d.merged(&on, right, BG) && d.merged(&on, left, right));
    assert_eq!(on.map.interior_curve_count(), 0, "nothing floats");
}

#[test]
fn a_fin_whose_body_merged_away_brings_the_body_back_and_a_fin_may_go_alone() {
    // A body (20..120 x 40..70) with a fin on its top edge (30..45 x 25..40).
    let mut segs = rect(20.0, 40.0, 120.0, 70.0);
    segs.extend([[(30.0, 40.0), (30.0, 25.0)], [(30.0, 25.0), (45.0, 25.0)], [(45.0, 25.0), (45.0, 40.0)]]);
    let d = Drawing::new(W, H, &segs, &[[20.0, 40.0, 120.0, 70.0], [30.0, 25.0, 45.0, 40.0]]);
    assert_eq!(d.map.regions.len(), 3);
    let (body, fin) = ((60.0, 60.0), (37.0, 30.0));
    let off = d.threshold(&[[body, BG]], false);
    assert!(d.merged(&off, body, BG) && !d.merged(&off, fin, BG), "without the rule the fin floats");
    let on = d.threshold(&[[body, BG]], true);
    assert_eq!(on.restored_outlines, 1);
    assert!(!d.merged(&on, body, BG));
    // The fin is a detail: it may merge into the background while the body stays (the body's
    // edge under it is then the silhouette).
    let fin_gone = d.threshold(&[[fin, BG]], true);
    assert_eq!(fin_gone.restored_outlines, 0);
    assert!(d.merged(&fin_gone, fin, BG) && !d.merged(&fin_gone, body, BG));
}

#[test]
fn a_sliver_at_a_junction_is_measured_by_what_it_is_attached_to() {
    // A body (20..120 x 40..70) beside a panel (120..180): the body may merge into the background
    // while the panel stays (the panel is over half its size: the border between them is the new
    // silhouette). A notch of 4 x 3 px where they meet, a sliver between kept lines, touches the
    // body, the panel and the background. In a prefiltered map (alpha 35) the sliver is smaller
    // than an island the prefilter deletes and counts with the panel it is attached to, so the body
    // still merges away; below that scale it is a fin of its own and brings the body back.
    let mut segs = rect(20.0, 40.0, 120.0, 70.0);
    segs.extend([[(120.0, 40.0), (180.0, 40.0)], [(180.0, 40.0), (180.0, 70.0)], [(180.0, 70.0), (120.0, 70.0)]]);
    segs.extend([[(118.0, 40.0), (118.0, 37.0)], [(118.0, 37.0), (122.0, 37.0)], [(122.0, 37.0), (122.0, 40.0)]]);
    let mut d = Drawing::new(W, H, &segs, &[[20.0, 40.0, 180.0, 70.0], [118.0, 37.0, 122.0, 40.0]]);
    assert_eq!(d.map.regions.len(), 4);
    let (body, panel, notch) = ((60.0, 60.0), (150.0, 60.0), (120.0, 38.5));
    let notch_area = d.map.regions[d.at(notch.0, notch.1) as usize].area;
    assert!(notch_area > 5.0 && notch_area < 35.0, "notch area {notch_area}");
    for (alpha, restored) in [(35.0, 0), (5.0, 1)] {
        d.map.prefilter = Some(regionink_core::planar::PrefilterStats { alpha, ..Default::default() });
        let s = d.threshold(&[[body, BG]], true);
        assert_eq!(s.restored_outlines, restored, "alpha {alpha}");
        assert_eq!(d.merged(&s, body, BG), restored == 0, "alpha {alpha}");
        assert!(!d.merged(&s, panel, BG) && !d.merged(&s, notch, BG), "alpha {alpha}");
    }
}

#[test]
fn a_small_fin_that_would_float_alone_still_brings_its_body_back() {
    // The fin of the test above at 4 x 3 px, touching only the body and the background: once the
    // body merges away it would float on the paper, however small, so the body comes back.
    let mut segs = rect(20.0, 40.0, 120.0, 70.0);
    segs.extend([[(30.0, 40.0), (30.0, 37.0)], [(30.0, 37.0), (34.0, 37.0)], [(34.0, 37.0), (34.0, 40.0)]]);
    let mut d = Drawing::new(W, H, &segs, &[[20.0, 40.0, 120.0, 70.0], [30.0, 37.0, 34.0, 40.0]]);
    d.map.prefilter = Some(regionink_core::planar::PrefilterStats { alpha: 35.0, ..Default::default() });
    let (body, fin) = ((60.0, 60.0), (32.0, 38.5));
    assert!(d.map.regions[d.at(fin.0, fin.1) as usize].area < 35.0);
    let s = d.threshold(&[[body, BG]], true);
    assert_eq!(s.restored_outlines, 1);
    assert!(!d.merged(&s, body, BG));
}
