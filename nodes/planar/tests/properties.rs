//! Random segment soups (proptest, fixed seed): no panic, every invariant holds, before and
//! after the prefilter.

mod common;

use common::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use regionink_planar::{PlanarMapParams, PrefilterParams, planar_map, prefilter};

fn coord(max: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => 0.0..max,
        // Grid points: exact duplicates, collinear overlaps, frame contacts.
        3 => (0u32..=8).prop_map(move |k| k as f64 * max / 8.0),
        1 => -10.0..max + 10.0,
    ]
}

fn soup() -> impl Strategy<Value = Vec<[(f64, f64); 2]>> {
    let seg = (coord(120.0), coord(80.0), coord(120.0), coord(80.0), 0u8..4).prop_map(|(x0, y0, x1, y1, kind)| {
        match kind {
            // Short segments: near misses and slivers.
            0 => [(x0, y0), (x0 + (x1 - 60.0) * 0.02, y0 + (y1 - 40.0) * 0.02)],
            // Zero-length.
            1 if x0 < 10.0 => [(x0, y0), (x0, y0)],
            _ => [(x0, y0), (x1, y1)],
        }
    });
    prop::collection::vec(seg, 0..40)
        .prop_flat_map(|segs| {
            // Repeat some segments (duplicates, reversed duplicates, near-duplicates).
            let n = segs.len();
            (Just(segs), prop::collection::vec((0..n.max(1), 0u8..3), 0..6))
        })
        .prop_map(|(mut segs, dups)| {
            for (i, how) in dups {
                if let Some(&s) = segs.get(i) {
                    segs.push(match how {
                        0 => s,
                        1 => [s[1], s[0]],
                        _ => [(s[0].0 + 1e-7, s[0].1), (s[1].0, s[1].1 - 3e-4)],
                    });
                }
            }
            segs
        })
}

#[test]
fn random_segment_soups_keep_every_invariant() {
    let config = Config { cases: 200, failure_persistence: None, ..Config::default() };
    let mut runner = TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]));
    let buffers = buffers_with(120, 80, 2.0, |x, y| (x - 60.0).hypot(y - 40.0) < 30.0);
    runner
        .run(&(soup(), 0u8..3), |(segs, tol)| {
            let p = match tol {
                0 => PlanarMapParams::default(),
                1 => PlanarMapParams { snap_tolerance: 0.0, merge_distance: 0.0, extend_tolerance: 0.0 },
                _ => PlanarMapParams { snap_tolerance: 3.0, merge_distance: 0.5, extend_tolerance: 3.0 },
            };
            let map = planar_map(&lines_of(120, 80, &segs), &buffers, &p).expect("planar map");
            check_map(&map, 0);
            let after = prefilter(&map, &buffers, &PrefilterParams::default(), &|| Ok(())).expect("prefilter");
            check_map(&after, 0);
            prop_assert!(after.curves.len() <= map.curves.len());
            prop_assert!(after.regions.iter().all(|r| !(r.island && r.area < 35.0)));
            prop_assert!(!after.curves.iter().any(|c| c.is_interior() && c.length < 35f64.sqrt()));
            Ok(())
        })
        .unwrap();
}
