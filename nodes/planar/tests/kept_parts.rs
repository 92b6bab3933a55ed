//! Parts of deleted curves (issue 18): in a shot, a curve that joins at one frame a line its
//! keyframes kept to one they deleted is deleted whole, and `threshold` draws the kept line as a
//! line hanging from the junction it starts at (or ending at the line's free end), while the
//! regions merge as the priorities say. A part that would float (neither a kept junction nor a
//! free end at either end) or a short one is not drawn, nor is a part beside a kept line. The
//! other way round, a kept interior line is drawn without the run they
//! deleted at its free end.

mod common;

use common::*;
use glam::DVec2;
use regionink_core::{Buffers, PlanarMap, Priorities, Simplified};
use regionink_planar::{PlanarMapParams, planar_map, threshold};

const W: u32 = 200;
const H: u32 = 120;

/// A square object with a seam down its middle, drawn as ten 8 px pieces (so the seam is one
/// curve of ten segments), and a second seam 1 px beside its lower half when `doubled`.
fn drawing(doubled: bool) -> (PlanarMap, Buffers) {
    let mut segs = vec![[(40.0, 20.0), (120.0, 20.0)], [(120.0, 20.0), (120.0, 100.0)]];
    segs.extend([[(120.0, 100.0), (40.0, 100.0)], [(40.0, 100.0), (40.0, 20.0)]]);
    for k in 0..10 {
        let y = 20.0 + 8.0 * f64::from(k);
        segs.push([(80.0, y), (80.0, y + 8.0)]);
    }
    if doubled {
        segs.push([(81.0, 60.0), (81.0, 100.0)]);
    }
    let buffers = buffers_with(W, H, 1.0, |x, y| x > 40.0 && x < 120.0 && y > 20.0 && y < 100.0);
    let map = planar_map(&lines_of(W, H, &segs), &buffers, &PlanarMapParams::default()).unwrap();
    check_map(&map, 0);
    (map, buffers)
}

/// The seam: the curve all of whose vertices lie on x = 80.
fn seam(map: &PlanarMap) -> usize {
    map.curves
        .iter()
        .position(|c| {
            c.vertices.len() > 2 && c.vertices.iter().all(|&v| (map.vertices[v as usize].x - 80.0).abs() < 1e-9)
        })
        .expect("the seam is one curve")
}

/// Every curve kept but the seam, whose keyframes kept the segments whose middle `kept_at` holds.
fn simplify(map: &PlanarMap, buffers: &Buffers, kept_at: impl Fn(DVec2) -> bool) -> Simplified {
    let seam = seam(map);
    let mut z = vec![1.0; map.variables.len()];
    z[map.curves[seam].variable as usize] = 0.0;
    let mut part_prior = vec![Vec::new(); map.curves.len()];
    part_prior[seam] = map.curves[seam]
        .segments()
        .map(|[a, b]| {
            let middle = (map.vertices[a as usize] + map.vertices[b as usize]) / 2.0;
            if kept_at(middle) { 1.0 } else { 0.0 }
        })
        .collect();
    let p = Priorities { z, part_prior, ..Default::default() };
    let s = threshold(map, &p, buffers, 0.1, 0).unwrap();
    let c = &map.curves[seam];
    assert_eq!(s.region_of[c.left as usize], s.region_of[c.right as usize], "the seam's regions merge");
    s
}

/// Whether a line of the simplified drawing passes within half a pixel of `p`.
fn drawn_at(s: &Simplified, x: f64, y: f64) -> bool {
    let p = DVec2::new(x, y);
    s.map.curves.iter().flat_map(|c| c.segments()).any(|[a, b]| {
        let (a, b) = (s.map.vertices[a as usize], s.map.vertices[b as usize]);
        let t = ((p - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
        (a + (b - a) * t).distance(p) < 0.5
    })
}

#[test]
fn the_kept_part_hangs_from_its_junction() {
    let (map, buffers) = drawing(false);
    let s = simplify(&map, &buffers, |m| m.y < 60.0);
    assert!(drawn_at(&s, 80.0, 30.0) && drawn_at(&s, 80.0, 55.0), "the upper half is drawn");
    assert!(!drawn_at(&s, 80.0, 70.0) && !drawn_at(&s, 80.0, 90.0), "the lower half is not");
    // Without the keyframes' say, the seam goes whole.
    let p = Priorities { z: simplify_z(&map), ..Default::default() };
    let alone = threshold(&map, &p, &buffers, 0.1, 0).unwrap();
    assert!(!drawn_at(&alone, 80.0, 30.0));
}

fn simplify_z(map: &PlanarMap) -> Vec<f32> {
    let mut z = vec![1.0; map.variables.len()];
    z[map.curves[seam(map)].variable as usize] = 0.0;
    z
}

#[test]
fn a_floating_short_or_doubled_part_is_not_drawn() {
    let (map, buffers) = drawing(false);
    // In the middle, touching neither junction.
    let s = simplify(&map, &buffers, |m| m.y > 40.0 && m.y < 80.0);
    assert!(!drawn_at(&s, 80.0, 60.0), "a floating part");
    // From the junction, but only 16 px long.
    let s = simplify(&map, &buffers, |m| m.y < 36.0);
    assert!(!drawn_at(&s, 80.0, 28.0), "a short part");
    // From the lower junction, beside a kept line 1 px away.
    let (map, buffers) = drawing(true);
    let s = simplify(&map, &buffers, |m| m.y > 60.0);
    assert!(drawn_at(&s, 81.0, 80.0), "the line beside it is kept");
    assert!(!drawn_at(&s, 80.0, 80.0), "a near-duplicate of a kept line");
}

#[test]
fn part_priors_of_another_map_are_an_error() {
    let (map, buffers) = drawing(false);
    let p = Priorities { z: simplify_z(&map), part_prior: vec![vec![1.0]; map.curves.len()], ..Default::default() };
    let e = threshold(&map, &p, &buffers, 0.1, 0).unwrap_err();
    assert!(e.to_string().contains("another map"), "{e}");
}

/// A square object with an interior line from its left side to x = 120 (a free end), drawn as
/// ten 8 px pieces (one curve of ten segments, the same region on both sides).
fn interior_line() -> (PlanarMap, Buffers, usize) {
    let mut segs = vec![[(20.0, 20.0), (180.0, 20.0)], [(180.0, 20.0), (180.0, 100.0)]];
    segs.extend([[(180.0, 100.0), (20.0, 100.0)], [(20.0, 100.0), (20.0, 20.0)]]);
    for k in 0..10 {
        let x = 40.0 + 8.0 * f64::from(k);
        segs.push([(x, 60.0), (x + 8.0, 60.0)]);
    }
    segs.push([(20.0, 60.0), (40.0, 60.0)]);
    let buffers = buffers_with(W, H, 1.0, |x, y| x > 20.0 && x < 180.0 && y > 20.0 && y < 100.0);
    let map = planar_map(&lines_of(W, H, &segs), &buffers, &PlanarMapParams::default()).unwrap();
    check_map(&map, 0);
    let line = map
        .curves
        .iter()
        .position(|c| {
            c.vertices.len() > 2 && c.vertices.iter().all(|&v| (map.vertices[v as usize].y - 60.0).abs() < 1e-9)
        })
        .expect("the interior line is one curve");
    assert_eq!(map.curves[line].left, map.curves[line].right, "an interior curve");
    (map, buffers, line)
}

/// Every curve kept, the interior line's keyframes having kept the segments whose middle
/// `kept_at` holds.
fn keep_all(map: &PlanarMap, buffers: &Buffers, line: usize, kept_at: impl Fn(DVec2) -> bool) -> Simplified {
    let mut part_prior = vec![Vec::new(); map.curves.len()];
    part_prior[line] = map.curves[line]
        .segments()
        .map(|[a, b]| if kept_at((map.vertices[a as usize] + map.vertices[b as usize]) / 2.0) { 1.0 } else { 0.0 })
        .collect();
    let p = Priorities { z: vec![1.0; map.variables.len()], part_prior, ..Default::default() };
    let s = threshold(map, &p, buffers, 0.1, 0).unwrap();
    assert_eq!(s.map.regions.len(), map.regions.len(), "no region changes");
    // What the frames after a keyframe read of it: the same, segment by segment.
    let drawn = regionink_planar::threshold::drawn_segments(map, &p, 0.1).unwrap();
    for (c, curve) in map.curves.iter().enumerate() {
        for ([a, b], &flag) in curve.segments().zip(&drawn[c]) {
            let middle = (map.vertices[a as usize] + map.vertices[b as usize]) / 2.0;
            assert_eq!(flag, drawn_at(&s, middle.x, middle.y), "curve {c}, segment at {middle}");
        }
    }
    s
}

/// A kept interior line whose keyframes deleted its last 40 px (at its free end) is drawn without
/// them; a run they deleted at the end where it meets the outline, or a short one, is drawn.
#[test]
fn a_kept_interior_line_is_drawn_without_the_run_its_keyframes_deleted_at_its_free_end() {
    let (map, buffers, line) = interior_line();
    let s = keep_all(&map, &buffers, line, |m| m.x < 80.0);
    assert!(drawn_at(&s, 30.0, 60.0) && drawn_at(&s, 75.0, 60.0), "the part the keyframes kept is drawn");
    assert!(!drawn_at(&s, 85.0, 60.0) && !drawn_at(&s, 115.0, 60.0), "the run they deleted is not");
    // Deleted where it meets the outline: drawing it in part would leave it floating.
    let s = keep_all(&map, &buffers, line, |m| m.x > 60.0);
    assert!(drawn_at(&s, 30.0, 60.0) && drawn_at(&s, 115.0, 60.0), "drawn whole");
    // A 16 px run at the free end is too short to be the keyframes' say (a grazing lookup).
    let s = keep_all(&map, &buffers, line, |m| m.x < 104.0);
    assert!(drawn_at(&s, 115.0, 60.0), "drawn whole");
    // Without the keyframes' say it is drawn whole.
    let p = Priorities { z: vec![1.0; map.variables.len()], ..Default::default() };
    assert!(drawn_at(&threshold(&map, &p, &buffers, 0.1, 0).unwrap(), 115.0, 60.0));
}

/// A deleted interior line whose keyframes kept its last 40 px (at its free end: the end of a
/// line, where nothing else meets it) has that run drawn, as they drew it; `drawn_segments`, what
/// the frames after a keyframe read, says the same segment by segment.
#[test]
fn a_kept_part_at_a_free_end_is_drawn_and_read_segment_by_segment() {
    let (map, buffers, line) = interior_line();
    let kept_at = |m: DVec2| m.x > 80.0;
    let mut z = vec![1.0; map.variables.len()];
    z[map.curves[line].variable as usize] = 0.0;
    let mut part_prior = vec![Vec::new(); map.curves.len()];
    part_prior[line] = map.curves[line]
        .segments()
        .map(|[a, b]| if kept_at((map.vertices[a as usize] + map.vertices[b as usize]) / 2.0) { 1.0 } else { 0.0 })
        .collect();
    let p = Priorities { z, part_prior, ..Default::default() };
    let s = threshold(&map, &p, &buffers, 0.1, 0).unwrap();
    assert!(drawn_at(&s, 115.0, 60.0) && drawn_at(&s, 85.0, 60.0), "the run at the free end is drawn");
    assert!(!drawn_at(&s, 30.0, 60.0) && !drawn_at(&s, 75.0, 60.0), "the rest is not");
    let drawn = regionink_planar::threshold::drawn_segments(&map, &p, 0.1).unwrap();
    for (c, curve) in map.curves.iter().enumerate() {
        for ([a, b], &flag) in curve.segments().zip(&drawn[c]) {
            let middle = (map.vertices[a as usize] + map.vertices[b as usize]) / 2.0;
            let expected = c != line || kept_at(middle);
            assert_eq!(flag, expected, "curve {c}, segment at {middle}");
        }
    }
}
