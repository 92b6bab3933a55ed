//! Hand-made drawings with known topology, the robustness cases of the issue, and the
//! cross-check against raster connected components.

mod common;

use common::*;
use glam::DVec2;
use regionink_core::PlanarMap;
use regionink_planar::{PlanarMapParams, PrefilterParams, planar_map, prefilter};

const W: u32 = 200;
const H: u32 = 100;

fn map_with(segs: &[[(f64, f64); 2]], p: &PlanarMapParams) -> PlanarMap {
    let map = planar_map(&lines_of(W, H, segs), &empty_buffers(W, H), p).expect("planar map");
    check_map(&map, 0);
    map
}

fn map_of(segs: &[[(f64, f64); 2]]) -> PlanarMap {
    map_with(segs, &PlanarMapParams::default())
}

fn square(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<[(f64, f64); 2]> {
    vec![[(x0, y0), (x1, y0)], [(x1, y0), (x1, y1)], [(x1, y1), (x0, y1)], [(x0, y1), (x0, y0)]]
}

fn counts(m: &PlanarMap) -> (usize, usize, usize) {
    (m.regions.len(), m.curves.len(), m.variables.len())
}

#[test]
fn an_empty_drawing_is_one_region() {
    let m = map_of(&[]);
    assert_eq!(counts(&m), (1, 0, 0));
    assert_eq!(m.regions[0].area, 20_000.0);
    assert!(m.regions[0].background && m.regions[0].touches_frame && !m.regions[0].island);
}

#[test]
fn a_line_across_the_frame_makes_two_regions() {
    let m = map_of(&[[(0.0, 40.0), (200.0, 40.0)]]);
    assert_eq!(counts(&m), (2, 1, 1));
    let mut areas: Vec<f64> = m.regions.iter().map(|r| r.area).collect();
    areas.sort_by(f64::total_cmp);
    assert_eq!(areas, [8000.0, 12000.0]);
}

#[test]
fn a_closed_square_is_an_island_with_one_closed_curve() {
    let m = map_of(&square(50.0, 20.0, 90.0, 60.0));
    assert_eq!(counts(&m), (2, 1, 1));
    assert!(m.curves[0].closed);
    let inner = m.regions.iter().find(|r| (r.area - 1600.0).abs() < 1e-9).expect("inner square");
    assert!(inner.island && !inner.touches_frame);
}

#[test]
fn crossing_diagonals_make_four_regions_and_four_curves() {
    let m = map_of(&[[(0.0, 0.0), (200.0, 100.0)], [(0.0, 100.0), (200.0, 0.0)]]);
    assert_eq!(counts(&m), (4, 4, 4));
    assert_eq!(m.stats.split_vertices, 1);
    assert!(m.regions.iter().all(|r| r.neighbours.len() == 2 && (r.area - 5000.0).abs() < 1e-6));
}

#[test]
fn curves_between_the_same_two_regions_share_a_variable() {
    // A roof with a spike up to the frame: three regions, three curves, three pairs.
    let m = map_of(&[[(0.0, 50.0), (100.0, 10.0)], [(100.0, 10.0), (200.0, 50.0)], [(100.0, 0.0), (100.0, 10.0)]]);
    // Regions: below the roof, left of the spike, right of the spike.
    assert_eq!(m.regions.len(), 3);
    assert_eq!(m.curves.len(), 3);
    assert_eq!(m.variables.len(), 3);
    // A zero-length spur changes nothing.
    let m = map_of(&[[(0.0, 50.0), (200.0, 50.0)], [(60.0, 50.0), (60.0, 50.0)]]);
    assert_eq!(counts(&m), (2, 1, 1));
    // Two separate curves between the same pair: a line with a dangling spur splits it in two.
    let m = map_of(&[[(0.0, 50.0), (200.0, 50.0)], [(60.0, 50.0), (60.0, 60.0)]]);
    assert_eq!(m.regions.len(), 2);
    assert_eq!(m.curves.len(), 3);
    let pair_vars: Vec<_> = m.variables.iter().filter(|v| !v.is_interior()).collect();
    assert_eq!(pair_vars.len(), 1);
    assert_eq!(pair_vars[0].curves.len(), 2);
    assert_eq!(m.variables.len(), 2, "one pair variable, one for the interior spur");
}

#[test]
fn a_t_junction_that_misses_by_under_half_a_pixel_closes() {
    let segs = [[(0.0, 50.0), (200.0, 50.0)], [(80.0, 0.0), (80.0, 49.7)]];
    let snapped = map_of(&segs);
    assert_eq!(snapped.regions.len(), 3);
    assert_eq!(snapped.stats.snapped_ends, 1);
    assert_eq!(snapped.stats.dangling_ends, 0);
    let open = map_with(&segs, &PlanarMapParams { snap_tolerance: 0.0, extend_tolerance: 0.0, ..Default::default() });
    assert_eq!(open.regions.len(), 2);
    assert_eq!(open.stats.dangling_ends, 1);
    // Missing by more than the tolerance stays open, unless the end points at the line (it is
    // then extended onto it, within `extend_tolerance`).
    let short = [[(0.0, 50.0), (200.0, 50.0)], [(80.0, 0.0), (80.0, 49.0)]];
    let far = map_with(&short, &PlanarMapParams { extend_tolerance: 0.0, ..Default::default() });
    assert_eq!(far.regions.len(), 2);
    assert_eq!(map_of(&short).regions.len(), 3);
    let beyond = map_of(&[[(0.0, 50.0), (200.0, 50.0)], [(80.0, 0.0), (80.0, 47.5)]]);
    assert_eq!(beyond.regions.len(), 2, "2.5 px short is beyond the 2 px default");
    // Ends near another end, and near the frame, snap too.
    let m = map_of(&[[(0.0, 50.0), (99.8, 50.0)], [(100.1, 50.2), (200.0, 50.0)], [(30.0, 0.3), (30.0, 50.0)]]);
    assert_eq!(m.regions.len(), 3);
}

#[test]
fn a_densely_sampled_end_snaps_onto_the_line_it_misses_not_onto_itself() {
    // A vertical polyline sampled every 0.2 px ends 0.3 px above a horizontal line: its own last
    // segments are nearer than the line, but only another line is a snap target.
    let mut segs = vec![[(0.0, 50.0), (200.0, 50.0)]];
    let mut y = 0.0;
    while y + 0.2 < 49.7 {
        segs.push([(80.0, y), (80.0, y + 0.2)]);
        y += 0.2;
    }
    segs.push([(80.0, y), (80.0, 49.7)]);
    let m = map_of(&segs);
    assert_eq!(m.regions.len(), 3, "the T-junction closes");
    assert_eq!(m.stats.snapped_ends, 1);
    assert_eq!(m.stats.dangling_ends, 0);
}

#[test]
fn huge_coordinates_are_dropped_not_fatal() {
    let m = map_of(&[[(-1e308, 50.0), (1e308, 50.0)], [(-1e300, 20.0), (1e300, 20.0)], [(0.0, 80.0), (200.0, 80.0)]]);
    assert_eq!(m.regions.len(), 2, "only the ordinary line divides the frame");
}

#[test]
fn duplicate_and_overlapping_collinear_segments_are_one_line() {
    let mut segs = square(50.0, 20.0, 90.0, 60.0);
    segs.extend(square(50.0, 20.0, 90.0, 60.0));
    segs.push([(50.0, 20.0), (70.0, 20.0)]);
    segs.push([(60.0, 20.0), (90.0, 20.0)]);
    segs.push([(90.0, 60.0), (50.0, 60.0)]);
    let m = map_of(&segs);
    assert_eq!(counts(&m), (2, 1, 1));
}

#[test]
fn segments_on_or_touching_the_frame() {
    // Along the frame: nothing changes.
    let m = map_of(&[[(0.0, 0.0), (200.0, 0.0)], [(20.0, 100.0), (150.0, 100.0)], [(200.0, 10.0), (200.0, 90.0)]]);
    assert_eq!(counts(&m), (1, 0, 0));
    // Touching the frame at one point: a triangle cut off a corner.
    let m = map_of(&[[(0.0, 20.0), (20.0, 0.0)]]);
    assert_eq!(counts(&m), (2, 1, 1));
    // A hair off the frame (1e-12): on it.
    let m = map_of(&[[(1e-12, 20.0), (20.0, 1e-12)]]);
    assert_eq!(counts(&m), (2, 1, 1));
    // Slightly outside the frame: clamped.
    let m = map_of(&[[(-5.0, 50.0), (205.0, 50.0)]]);
    assert_eq!(counts(&m), (2, 1, 1));
}

#[test]
fn near_parallel_crossings_and_zero_length_segments() {
    let segs = [[(0.0, 50.0), (200.0, 50.0)], [(0.0, 49.999), (200.0, 50.001)], [(30.0, 30.0), (30.0, 30.0)]];
    let m = map_with(&segs, &PlanarMapParams { merge_distance: 0.0, ..Default::default() });
    assert_eq!(m.regions.len(), 4);
    let tiny = m.regions.iter().filter(|r| r.area < 1.0).count();
    assert_eq!(tiny, 2, "two slivers beside the crossing");
    // With the default merge distance the ends 0.001 px apart merge: one line.
    assert_eq!(counts(&map_of(&segs)), (2, 1, 1));
    let m = map_of(&[[(30.0, 30.0), (30.0, 30.0)], [(10.0, 10.0), (10.0 + 1e-300, 10.0)]]);
    assert_eq!(counts(&m), (1, 0, 0));
    // Non-finite coordinates are dropped, not a panic.
    let m =
        map_of(&[[(f64::NAN, 3.0), (20.0, 30.0)], [(f64::INFINITY, 3.0), (20.0, 30.0)], [(0.0, 50.0), (200.0, 50.0)]]);
    assert_eq!(counts(&m), (2, 1, 1));
    assert_eq!(m.stats.non_finite_segments, 2);
}

#[test]
fn interior_curves_have_their_own_variable() {
    let mut segs = square(20.0, 20.0, 120.0, 80.0);
    segs.push([(40.0, 50.0), (100.0, 50.0)]);
    let m = map_of(&segs);
    assert_eq!(m.regions.len(), 2);
    assert_eq!(m.curves.len(), 2);
    let interior: Vec<_> = m.curves.iter().filter(|c| c.is_interior()).collect();
    assert_eq!(interior.len(), 1);
    assert!((interior[0].length - 60.0).abs() < 1e-9);
    assert!(m.variables[interior[0].variable as usize].is_interior());
}

#[test]
fn background_regions_and_depth_percentiles_come_from_the_buffers() {
    // Object on the left half, depth = x / 200; a line at x = 100.
    let b = buffers_with(W, H, 2.0, |x, _| x < 100.0);
    let m = planar_map(&lines_of(W, H, &[[(100.0, 0.0), (100.0, 100.0)]]), &b, &Default::default()).unwrap();
    check_map(&m, 0);
    let left = m.regions.iter().find(|r| !r.background).expect("the object's region");
    assert_eq!(m.background_count(), 1);
    assert!((left.depth_p25 - 0.125).abs() < 0.01, "{}", left.depth_p25);
    assert!((left.depth_p75 - 0.375).abs() < 0.01, "{}", left.depth_p75);
    assert_eq!(left.pixels, 200 * 200);
    let right = m.regions.iter().find(|r| r.background).unwrap();
    assert!(right.depth_p25.is_infinite());
}

#[test]
fn prefilter_removes_small_islands_short_interior_curves_and_slivers() {
    let mut segs = square(10.0, 10.0, 190.0, 90.0); // the big region
    segs.extend(square(30.0, 30.0, 35.0, 35.0)); // island of 25 px^2 < 35
    segs.extend(square(60.0, 30.0, 70.0, 40.0)); // island of 100 px^2: kept
    segs.push([(100.0, 50.0), (103.0, 50.0)]); // interior curve 3 px < sqrt(35): goes
    segs.push([(100.0, 70.0), (130.0, 70.0)]); // interior curve 30 px: kept
    // A sliver: the line y = 20 and a near-duplicate, 0.002 px apart, from x = 120 to 180.
    segs.push([(120.0, 20.0), (180.0, 20.0)]);
    segs.push([(120.0, 20.0), (150.0, 20.002)]);
    segs.push([(150.0, 20.002), (180.0, 20.0)]);
    segs.push([(120.0, 20.0), (120.0, 10.0)]);
    segs.push([(180.0, 20.0), (180.0, 10.0)]);
    let before = map_of(&segs);
    let b = empty_buffers(W, H);
    let after = prefilter(&before, &b, &PrefilterParams::default(), &|| Ok(())).unwrap();
    check_map(&after, 0);
    let stats = after.prefilter.clone().unwrap();
    assert_eq!(stats.islands, 1, "{stats:?}");
    assert_eq!(stats.short_interior_curves, 1, "{stats:?}");
    assert!(stats.slivers >= 1, "{stats:?}");
    assert!(after.regions.iter().all(|r| r.area >= 1.0));
    assert!(after.regions.iter().any(|r| (r.area - 100.0).abs() < 1e-9), "the 100 px^2 island stays");
    assert!(after.curves.iter().any(|c| c.is_interior() && (c.length - 30.0).abs() < 1e-9));
    assert!(!after.curves.iter().any(|c| c.is_interior() && c.length < 35f64.sqrt()));
    // outside frame ring, inner big, island 100, region above the sliver line (one of the two
    // near-duplicates gone).
    assert_eq!(after.regions.len(), 4, "{:?}", after.regions.iter().map(|r| r.area).collect::<Vec<_>>());
    assert_eq!(after.z.len(), after.variables.len());
    // Deterministic from the seed; another seed differs.
    let again = prefilter(&before, &b, &PrefilterParams::default(), &|| Ok(())).unwrap();
    assert_eq!(again, after);
    let other = prefilter(&before, &b, &PrefilterParams { seed: 7, ..Default::default() }, &|| Ok(())).unwrap();
    assert_ne!(other.z, after.z);
}

/// A tiny deterministic generator for the test drawings.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Independent computation: rasterize the segments at 4x as walls (every raster pixel a segment
/// passes within 0.75 raster px of), flood-fill the rest (4-connected, own code), and check
/// (a) every raster component lies in one map region and (b) every map region bigger than
/// 20 px^2 contains a component.
#[test]
fn regions_agree_with_raster_connected_components() {
    for seed in 1..=5u64 {
        let mut rng = Lcg(seed);
        let mut segs = Vec::new();
        for _ in 0..12 {
            // Chords from frame side to frame side: a generic line arrangement.
            let a = (rng.next() * 200.0, 0.0);
            let b = (rng.next() * 200.0, 100.0);
            segs.push([a, b]);
            let c = (0.0, rng.next() * 100.0);
            let d = (200.0, rng.next() * 100.0);
            segs.push([c, d]);
        }
        for _ in 0..10 {
            let a = (rng.next() * 200.0, rng.next() * 100.0);
            segs.push([a, (a.0 + rng.next() * 40.0 - 20.0, a.1 + rng.next() * 40.0 - 20.0)]);
        }
        let m = map_with(&segs, &PlanarMapParams { snap_tolerance: 0.0, merge_distance: 0.0, extend_tolerance: 0.0 });
        let loc = Locator::new(&m);
        let k = 4.0;
        let (rw, rh) = ((W as f64 * k) as usize, (H as f64 * k) as usize);
        let mut wall = vec![false; rw * rh];
        for s in &segs {
            let (a, b) = (DVec2::new(s[0].0, s[0].1) * k, DVec2::new(s[1].0, s[1].1) * k);
            for y in 0..rh {
                for x in 0..rw {
                    let p = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                    let d = b - a;
                    let t = if d.length_squared() > 0.0 {
                        ((p - a).dot(d) / d.length_squared()).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    if (a + d * t).distance(p) <= 0.75 {
                        wall[y * rw + x] = true;
                    }
                }
            }
        }
        let mut comp = vec![u32::MAX; rw * rh];
        let mut ncomp = 0;
        let mut hit = vec![false; m.regions.len()];
        for start in 0..rw * rh {
            if wall[start] || comp[start] != u32::MAX {
                continue;
            }
            let mut stack = vec![start];
            comp[start] = ncomp;
            let mut region = None;
            while let Some(i) = stack.pop() {
                let (x, y) = (i % rw, i / rw);
                let p = DVec2::new((x as f64 + 0.5) / k, (y as f64 + 0.5) / k);
                let rs = loc.regions_at(p);
                assert_eq!(rs.len(), 1, "seed {seed}: a wall-free pixel centre lies on a map edge");
                match region {
                    None => region = Some(rs[0]),
                    Some(r) => assert_eq!(r, rs[0], "seed {seed}: raster component {ncomp} spans two regions at {p:?}"),
                }
                let mut push = |j: usize| {
                    if !wall[j] && comp[j] == u32::MAX {
                        comp[j] = ncomp;
                        stack.push(j);
                    }
                };
                if x > 0 {
                    push(i - 1);
                }
                if x + 1 < rw {
                    push(i + 1);
                }
                if y > 0 {
                    push(i - rw);
                }
                if y + 1 < rh {
                    push(i + rw);
                }
            }
            hit[region.unwrap() as usize] = true;
            ncomp += 1;
        }
        for (r, reg) in m.regions.iter().enumerate() {
            if reg.area > 20.0 {
                assert!(hit[r], "seed {seed}: region {r} of {} px^2 has no raster component", reg.area);
            }
        }
        assert!(m.regions.len() > 50, "seed {seed}: a busy arrangement ({} regions)", m.regions.len());
    }
}

/// The bytes of `v` as JSON (f64s printed exactly, so equal bytes mean bitwise-equal numbers,
/// signed zeros included).
fn json_bytes<T: serde::Serialize>(v: &T) -> Vec<u8> {
    serde_json::to_vec(v).expect("serializable")
}

/// The busy drawing has several chunks of segments to split and many bands of label rows:
/// planar_map and prefilter give the same bytes on 1 and 3 threads.
#[test]
fn planar_map_and_prefilter_do_not_depend_on_the_thread_count() {
    let (lines, buffers) = regionink_planar::synthetic::busy_drawing();
    assert!(regionink_planar::segments_of(&lines).len() > 4 * 2048);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let map = planar_map(&lines, &buffers, &PlanarMapParams::default()).unwrap();
            let pre = prefilter(&map, &buffers, &PrefilterParams::default(), &|| Ok(())).unwrap();
            (map, pre)
        })
    };
    let (map1, pre1) = run(1);
    assert!(map1.curves.len() > 1000 && pre1.prefilter.is_some(), "{} curves", map1.curves.len());
    let (map3, pre3) = run(3);
    assert_eq!(map1, map3);
    assert!(json_bytes(&map1) == json_bytes(&map3), "planar_map: the same values, but not bit for bit");
    assert_eq!(pre1, pre3);
    assert!(json_bytes(&pre1) == json_bytes(&pre3), "prefilter: the same values, but not bit for bit");
}

/// An object's outline left open by more than `extend_tolerance` (an occluded line stopping 3 px
/// short of the contour that hides it) leaks the object into the background region; the map is
/// built again with the ends reaching farther, and the object is a region of its own.
#[test]
fn an_outline_open_by_a_few_pixels_is_closed_when_the_object_leaks_into_the_background() {
    let (w, h) = (200u32, 120u32);
    // A body 40..160 x 30..90 whose right side stops 3 px short of its top.
    let segs = [
        [(40.0, 30.0), (160.0, 30.0)],
        [(40.0, 30.0), (40.0, 90.0)],
        [(40.0, 90.0), (160.0, 90.0)],
        [(160.0, 90.0), (160.0, 33.0)],
    ];
    let buffers = buffers_with(w, h, 1.0, |x, y| x > 40.0 && x < 160.0 && y > 30.0 && y < 90.0);
    let lines = lines_of(w, h, &segs);
    let body_in = |map: &PlanarMap| {
        let r = Locator::new(map).regions_at(glam::DVec2::new(100.0, 60.0));
        !map.regions[r[0] as usize].background
    };
    let map = planar_map(&lines, &buffers, &PlanarMapParams::default()).unwrap();
    check_map(&map, 0);
    assert!(body_in(&map), "the body is a region of its own");
    assert_eq!(map.regions.len(), 2);
    // Without a longer reach (extend_tolerance 0 turns the ends' reach off) it stays open.
    let off = planar_map(&lines, &buffers, &PlanarMapParams { extend_tolerance: 0.0, ..Default::default() }).unwrap();
    assert!(!body_in(&off), "with no reach the body is one region with the background");
    // A gap the longer reach cannot close (12 px) is left as the lines draw it.
    let wide = [segs[0], segs[1], segs[2], [(160.0, 90.0), (160.0, 42.0)]];
    let map = planar_map(&lines_of(w, h, &wide), &buffers, &PlanarMapParams::default()).unwrap();
    assert!(!body_in(&map));
    // Only the ends at the gap reach farther: an interior line that stops as short of the top
    // (5 px, closed at 3 x extend_tolerance) keeps its free end, the body one region.
    let open = [segs[0], segs[1], segs[2], [(160.0, 90.0), (160.0, 35.0)], [(100.0, 90.0), (100.0, 35.0)]];
    let map = planar_map(&lines_of(w, h, &open), &buffers, &PlanarMapParams::default()).unwrap();
    check_map(&map, 0);
    assert!(body_in(&map), "the gap is closed");
    assert_eq!(map.regions.len(), 2, "the interior line still ends inside the body");
    assert_eq!(map.stats.dangling_ends, 1);
}
