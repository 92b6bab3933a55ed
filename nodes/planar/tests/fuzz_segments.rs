//! Fuzz-style property test of the planar map on hostile segment soups: duplicates, reversed
//! copies, zero-length segments, collinear overlaps, points exactly on the frame, points 1e-9
//! apart, T-junctions that just miss, huge and out-of-frame coordinates, NaN and infinities,
//! and odd tolerances (zero, negative, huge, NaN, infinite). `build_topology` then
//! `labels::finish` must return `Ok` or `Err`, never panic (nor hang: a case without a result
//! in 30 s is printed and stops the run); when `Ok`, the region areas sum to the frame, and
//! every triangle, label and curve side names a region that exists.
//!
//! Cases: `REGIONINK_FUZZ_CASES` (default below: ~20 s in the dev profile on two quiet cores,
//! ~45 s on busy ones); the seed is fixed (`REGIONINK_FUZZ_SEED` picks another), and no
//! failure file is written: a crash found here becomes an explicit unit test next to the fixed
//! code. Run it in release builds too (spade's debug assertions off): that is where spade
//! 2.15.1 looped forever on near-collinear overlaps before the clean-up's step 5 (see
//! `src/build.rs`).
//!
//! ```text
//! REGIONINK_FUZZ_CASES=100000 cargo test --release -p regionink-planar --test fuzz_segments -- --nocapture
//! ```

use std::sync::atomic::{AtomicUsize, Ordering};

use glam::DVec2;
use proptest::prelude::*;
use regionink_core::{Buffers, StageError};
use regionink_planar::{Tolerances, Topology, build_topology, labels};

const DEFAULT_CASES: u32 = 10_000;

#[path = "../../../tests/common/fuzz.rs"]
mod fuzz;
use fuzz::runner;

/// A coordinate along a side of length `max`: mostly ordinary, often exactly on a grid line or
/// the frame, sometimes a hair off it, sometimes far outside or not finite at all.
fn coord(max: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => 0.0..=max,
        4 => (0u32..=8).prop_map(move |k| k as f64 * max / 8.0),
        2 => prop_oneof![Just(0.0), Just(-0.0), Just(max)],
        2 => (prop_oneof![Just(0.0), Just(max), (0u32..=4).prop_map(move |k| k as f64 * max / 4.0)],
              prop_oneof![Just(1e-9), Just(-1e-9), Just(1e-12), Just(-1e-12), Just(5e-324), Just(1e-300), Just(2e-9)])
            .prop_map(|(c, d)| c + d),
        2 => -max..2.0 * max,
        1 => prop_oneof![
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(f64::MAX),
            Just(-f64::MAX),
            Just(1e300),
            Just(-1e300),
            Just(1e155),
            Just(f64::MIN_POSITIVE),
            any::<f64>(),
        ],
    ]
}

fn point(w: f64, h: f64) -> impl Strategy<Value = DVec2> {
    (coord(w), coord(h)).prop_map(|(x, y)| DVec2::new(x, y))
}

/// How a segment is derived from the soup so far.
#[derive(Clone, Debug)]
enum Derive {
    /// An independent segment.
    Fresh([DVec2; 2]),
    /// A copy of segment `i`, optionally reversed.
    Copy(prop::sample::Index, bool),
    /// Zero length at an end of segment `i`, or at a fresh point.
    Zero(prop::sample::Index, DVec2),
    /// A collinear piece of segment `i`'s line between parameters `t0` and `t1`.
    Collinear(prop::sample::Index, f64, f64),
    /// Segment `i` with each end moved by a tiny offset.
    Near(prop::sample::Index, f64, f64),
    /// From a fresh point to just short of (or just past) a point of segment `i`.
    Tee(prop::sample::Index, DVec2, f64, f64),
    /// From an end of segment `i` to a fresh point (a shared vertex: polylines and junctions).
    Chain(prop::sample::Index, DVec2),
}

fn derive(w: f64, h: f64) -> impl Strategy<Value = Derive> {
    let tiny =
        prop_oneof![Just(0.0), Just(1e-9), Just(-1e-9), Just(1e-7), Just(3e-4), Just(-0.2), Just(0.49), Just(1e-15)];
    prop_oneof![
        6 => (point(w, h), point(w, h)).prop_map(|(a, b)| Derive::Fresh([a, b])),
        2 => (any::<prop::sample::Index>(), any::<bool>()).prop_map(|(i, r)| Derive::Copy(i, r)),
        1 => (any::<prop::sample::Index>(), point(w, h)).prop_map(|(i, p)| Derive::Zero(i, p)),
        2 => (any::<prop::sample::Index>(), -1.0..2.0f64, -1.0..2.0f64).prop_map(|(i, a, b)| Derive::Collinear(i, a, b)),
        2 => (any::<prop::sample::Index>(), tiny.clone(), tiny.clone()).prop_map(|(i, a, b)| Derive::Near(i, a, b)),
        2 => (any::<prop::sample::Index>(), point(w, h), 0.0..=1.0f64, tiny).prop_map(|(i, p, t, d)| Derive::Tee(i, p, t, d)),
        3 => (any::<prop::sample::Index>(), point(w, h)).prop_map(|(i, p)| Derive::Chain(i, p)),
    ]
}

fn build_soup(steps: &[Derive]) -> Vec<[DVec2; 2]> {
    let mut out: Vec<[DVec2; 2]> = Vec::with_capacity(steps.len());
    for step in steps {
        let seg = match (step, out.is_empty()) {
            (Derive::Fresh(s), _) => *s,
            (Derive::Zero(_, p), true) => [*p, *p],
            (_, true) => continue,
            (Derive::Copy(i, rev), false) => {
                let s = *i.get(&out);
                if *rev { [s[1], s[0]] } else { s }
            }
            (Derive::Zero(i, p), false) => {
                let s = *i.get(&out);
                let q = if p.x < p.y { s[0] } else { s[1] };
                [q, q]
            }
            (Derive::Collinear(i, t0, t1), false) => {
                let s = *i.get(&out);
                [s[0].lerp(s[1], *t0), s[0].lerp(s[1], *t1)]
            }
            (Derive::Near(i, a, b), false) => {
                let s = *i.get(&out);
                [s[0] + DVec2::new(*a, *b), s[1] + DVec2::new(*b, -*a)]
            }
            (Derive::Tee(i, p, t, d), false) => {
                let s = *i.get(&out);
                let q = s[0].lerp(s[1], *t);
                let dir = (q - *p).normalize_or_zero();
                [*p, q - dir * *d]
            }
            (Derive::Chain(i, p), false) => {
                let s = *i.get(&out);
                [s[1], *p]
            }
        };
        out.push(seg);
    }
    out
}

fn tolerance() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => prop_oneof![Just(0.0), Just(0.05), Just(0.5), Just(3.0)],
        3 => 0.0..8.0f64,
        1 => prop_oneof![
            Just(-1.0),
            Just(-0.0),
            Just(1e-12),
            Just(1e9),
            Just(1e300),
            Just(f64::MAX),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(f64::NAN),
            Just(f64::MIN_POSITIVE),
        ],
    ]
}

/// A frame size: mostly small, some slivers of a frame, a few huge ones (their buffers are
/// kept small by the scale, see [`check`]).
fn side() -> impl Strategy<Value = u32> {
    prop_oneof![
        12 => 8u32..=96,
        4 => 1u32..=4,
        2 => 97u32..=160,
        1 => prop_oneof![161u32..100_000, Just(1 << 24), Just(u32::MAX)],
    ]
}

/// Buffers at `scale` with an ellipse of object pixels (depth grows with x), like the stage's.
fn buffers(width: u32, height: u32, scale: f32) -> Buffers {
    let bw = ((width as f32 * scale).round() as u32).max(1);
    let bh = ((height as f32 * scale).round() as u32).max(1);
    let n = (bw * bh) as usize;
    let (mut depth, mut object) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for y in 0..bh {
        for x in 0..bw {
            let (u, v) = ((x as f64 + 0.5) / bw as f64 - 0.5, (y as f64 + 0.5) / bh as f64 - 0.5);
            if u * u + v * v < 0.16 {
                depth.push((u + 0.5) as f32);
                object.push(1);
            } else {
                depth.push(f32::INFINITY);
                object.push(0);
            }
        }
    }
    Buffers {
        width: bw,
        height: bh,
        scale,
        depth,
        depth_range: [1.0, 2.0],
        normal: vec![[0.0, 0.0, 1.0]; n],
        object,
        ..Default::default()
    }
}

#[derive(Debug, Clone)]
struct Case {
    width: u32,
    height: u32,
    steps: Vec<Derive>,
    tol: Tolerances,
    scale: f32,
}

fn case() -> impl Strategy<Value = Case> {
    (side(), side(), prop_oneof![Just(1.0f32), Just(2.0), Just(0.5), Just(1.5)]).prop_flat_map(
        |(width, height, scale)| {
            let (w, h) = (f64::from(width), f64::from(height));
            (prop::collection::vec(derive(w, h), 0..48), tolerance(), tolerance()).prop_map(
                move |(steps, snap_tolerance, merge_distance)| Case {
                    width,
                    height,
                    steps,
                    tol: Tolerances { snap_tolerance, merge_distance, extend_tolerance: 0.0 },
                    scale,
                },
            )
        },
    )
}

#[derive(Default)]
struct Counts {
    ok: AtomicUsize,
    build_err: AtomicUsize,
    finish_err: AtomicUsize,
    caught_panics: AtomicUsize,
}

/// `build_topology` on another thread: a case that gives no result in `HANG_SECS` is a hang
/// (spade can loop forever); it is printed and the run stops at once (no shrinking, which would
/// hang again). A panic is re-raised here, for proptest to report and shrink.
fn build_with_deadline(c: &Case, segments: &[[DVec2; 2]], counts: &Counts) -> Result<Topology, StageError> {
    const HANG_SECS: u64 = 30;
    let (tx, rx) = std::sync::mpsc::channel();
    let (w, h, tol, s) = (c.width, c.height, c.tol, segments.to_vec());
    std::thread::spawn(move || tx.send(build_topology(w, h, &s, tol)));
    match rx.recv_timeout(std::time::Duration::from_secs(HANG_SECS)) {
        Ok(r) => r,
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => panic!("build_topology panicked"),
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
            let done = counts.ok.load(Ordering::Relaxed)
                + counts.build_err.load(Ordering::Relaxed)
                + counts.finish_err.load(Ordering::Relaxed);
            eprintln!(
                "fuzz_segments: HANG after {done} cases: build_topology gave no result in {HANG_SECS} s on {c:?}"
            );
            eprintln!("  {} x {}, {:?}, segments: {segments:?}", c.width, c.height, c.tol);
            std::process::exit(3);
        }
    }
}

/// Runs one case: `Ok` or `Err`, and the basic invariants when `Ok`.
fn check(c: &Case, counts: &Counts) -> Result<(), TestCaseError> {
    let segments = build_soup(&c.steps);
    let topo = match build_with_deadline(c, &segments, counts) {
        Ok(t) => t,
        Err(e) => {
            prop_assert!(!e.message.is_empty());
            if e.message.contains("internal panic") {
                counts.caught_panics.fetch_add(1, Ordering::Relaxed);
            }
            counts.build_err.fetch_add(1, Ordering::Relaxed);
            return Ok(());
        }
    };
    // Buffers of at most 256 pixels a side, whatever the frame.
    let scale = c.scale.min(256.0 / c.width.max(c.height) as f32);
    let map = match labels::finish(topo, &buffers(c.width, c.height, scale)) {
        Ok(m) => m,
        Err(e) => {
            prop_assert!(!e.message.is_empty());
            counts.finish_err.fetch_add(1, Ordering::Relaxed);
            return Ok(());
        }
    };
    counts.ok.fetch_add(1, Ordering::Relaxed);
    let (w, h) = (f64::from(map.width), f64::from(map.height));
    let total: f64 = map.regions.iter().map(|r| r.area).sum();
    prop_assert!((total - w * h).abs() <= 1e-6 * w * h, "areas sum to {total}, frame {}", w * h);
    let n = map.regions.len() as u32;
    prop_assert!(n >= 1, "no region");
    for (i, t) in map.triangles.iter().enumerate() {
        prop_assert!(t.region < n, "triangle {i} names region {} of {n}", t.region);
        prop_assert!(t.v.iter().all(|&v| (v as usize) < map.vertices.len()), "triangle {i} vertex out of range");
    }
    for (i, cv) in map.curves.iter().enumerate() {
        prop_assert!(cv.left < n && cv.right < n, "curve {i}: left {} right {} of {n} regions", cv.left, cv.right);
        prop_assert!((cv.variable as usize) < map.variables.len(), "curve {i}: variable out of range");
        prop_assert!(cv.vertices.iter().all(|&v| (v as usize) < map.vertices.len()), "curve {i}: vertex out of range");
    }
    prop_assert!(map.vertices.iter().all(|v| v.is_finite() && v.x >= 0.0 && v.y >= 0.0 && v.x <= w && v.y <= h));
    prop_assert!(map.labels.labels.iter().all(|&l| l < n), "a label names no region");
    Ok(())
}

#[test]
fn segment_soups_never_panic() {
    let counts = Counts::default();
    let start = std::time::Instant::now();
    let mut runner = runner(DEFAULT_CASES, 11);
    let cases = runner.config().cases;
    let result = runner.run(&case(), |c| check(&c, &counts));
    eprintln!(
        "fuzz_segments: {cases} cases in {:.1} s: {} ok, {} build errors ({} of them spade panics caught), {} finish errors",
        start.elapsed().as_secs_f64(),
        counts.ok.load(Ordering::Relaxed),
        counts.build_err.load(Ordering::Relaxed),
        counts.caught_panics.load(Ordering::Relaxed),
        counts.finish_err.load(Ordering::Relaxed),
    );
    result.unwrap();
}
