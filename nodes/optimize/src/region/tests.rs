use regionink_core::PlanarMap;
use regionink_core::planar::{Region, Variable};
use regionink_core::rng::SplitMix64;

use super::*;

/// A map with `n` regions, the given adjacencies (one variable each), random areas and depths.
fn graph_map(n: usize, pairs: &[(u32, u32)], seed: u64) -> PlanarMap {
    let mut rng = SplitMix64(seed);
    let regions = (0..n)
        .map(|i| {
            let p25 = rng.next_f64() as f32 * 0.7;
            Region {
                area: 1000.0 + rng.next_f64() * 50_000.0,
                pixels: 0,
                neighbours: Vec::new(),
                island: false,
                background: i == 0,
                touches_frame: i == 0,
                background_fraction: 0.0,
                depth_p25: p25,
                depth_p75: p25 + rng.next_f64() as f32 * 0.3,
            }
        })
        .collect();
    let variables = pairs.iter().map(|&(a, b)| Variable { regions: [a.min(b), a.max(b)], curves: vec![] }).collect();
    PlanarMap { width: 400, height: 300, regions, variables, ..Default::default() }
}

fn random_pairs(n: u32, extra: usize, seed: u64) -> Vec<(u32, u32)> {
    let mut rng = SplitMix64(seed);
    let mut pairs: Vec<(u32, u32)> = (1..n).map(|i| ((rng.next_u64() % u64::from(i)) as u32, i)).collect();
    while pairs.len() < (n as usize - 1) + extra {
        let (a, b) = ((rng.next_u64() % u64::from(n)) as u32, (rng.next_u64() % u64::from(n)) as u32);
        let p = (a.min(b), a.max(b));
        if a != b && !pairs.contains(&p) {
            pairs.push(p);
        }
    }
    pairs
}

/// A drawing-like map: a `w` x `h` grid of regions (4-neighbours, some diagonals) inside a
/// background region 0 that touches every border cell.
fn grid_pairs(w: u32, h: u32, seed: u64) -> Vec<(u32, u32)> {
    let mut rng = SplitMix64(seed);
    let id = |x: u32, y: u32| 1 + y * w + x;
    let mut pairs = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if x + 1 < w {
                pairs.push((id(x, y), id(x + 1, y)));
            }
            if y + 1 < h {
                pairs.push((id(x, y), id(x, y + 1)));
            }
            if x + 1 < w && y + 1 < h && rng.next_u64().is_multiple_of(3) {
                pairs.push((id(x, y), id(x + 1, y + 1)));
            }
            if x == 0 || y == 0 || x + 1 == w || y + 1 == h {
                pairs.push((0, id(x, y)));
            }
        }
    }
    pairs
}

/// Priorities drawn the ways a run sees them: the paper's start, mid-run, and thresholded.
fn priorities(kind: usize, count: usize, seed: u64) -> Vec<f32> {
    let mut rng = SplitMix64(seed);
    (0..count)
        .map(|_| {
            let u = rng.next_f64() as f32;
            match kind {
                0 => 0.1 + 0.1 * u,
                1 => 0.05 + 0.9 * u,
                _ => {
                    if u < 0.3 {
                        1.0
                    } else if u < 0.4 {
                        0.0
                    } else {
                        0.2 + 0.79 * rng.next_f64() as f32
                    }
                }
            }
        })
        .collect()
}

#[test]
fn closure_is_the_best_product_path() {
    // 0 - 1 - 2 and 0 - 2 directly: m_02 = max(1 - z02, (1 - z01)(1 - z12)).
    let map = graph_map(3, &[(0, 1), (1, 2), (0, 2)], 1);
    let r = RegionCost::new(&map, 1.0, 1.0, PairCost::AreaOnly);
    let z = [0.2f32, 0.5, 0.9];
    let a = |i: usize, j: usize| r.pair_cost(i, j);
    let m02 = (0.1f64).max(0.8 * 0.5);
    let expect = 0.8 * a(0, 1) + 0.5 * a(1, 2) + m02 * a(0, 2);
    for got in [r.evaluate(&z, RegionGradient::Path, None), exact::evaluate(&r, &z, RegionGradient::Path, None)] {
        assert!((got - expect).abs() < 1e-6 * expect, "{got} vs {expect}");
    }
    // z = 1 everywhere: nothing merges, R = 0.
    assert_eq!(r.evaluate(&[1.0; 3], RegionGradient::Path, None), 0.0);
}

#[test]
fn path_gradient_matches_central_differences() {
    for seed in 0..4 {
        let pairs = random_pairs(12, 10, seed);
        let map = graph_map(12, &pairs, seed + 100);
        let r = RegionCost::new(&map, 35.0, 1.0, PairCost::AreaAndDepth);
        let mut rng = SplitMix64(seed + 7);
        let z: Vec<f32> = pairs.iter().map(|_| 0.05 + 0.9 * rng.next_f64() as f32).collect();
        let mut grad = vec![0.0; z.len()];
        r.evaluate(&z, RegionGradient::Path, Some(&mut grad));
        for v in 0..z.len() {
            let h = 2e-4f32;
            let (mut zp, mut zm) = (z.clone(), z.clone());
            zp[v] += h;
            zm[v] -= h;
            let fd = (r.evaluate(&zp, RegionGradient::Path, None) - r.evaluate(&zm, RegionGradient::Path, None))
                / f64::from(zp[v] - zm[v]);
            // Best paths can switch within the step; random z makes that rare.
            let tol = 1e-2 * fd.abs().max(grad[v].abs()) + 1e-9;
            assert!((fd - grad[v]).abs() < tol, "seed {seed} var {v}: fd {fd} vs {}", grad[v]);
        }
    }
}

/// One-sided differences at z = 0 and z = 1, the values thresholding sets: the derivative of a
/// variable at 1 that alone joins two parts of the map is finite and not 0.
#[test]
fn path_gradient_matches_one_sided_differences_at_the_bounds() {
    let mut cut_seen = 0;
    for seed in 0..6 {
        let pairs = random_pairs(14, 6, seed);
        let map = graph_map(14, &pairs, seed + 300);
        let r = RegionCost::new(&map, 35.0, 1.0, PairCost::AreaAndDepth);
        let z = priorities(2, pairs.len(), seed + 9);
        let mut grad = vec![0.0; z.len()];
        r.evaluate(&z, RegionGradient::Path, Some(&mut grad));
        for v in 0..z.len() {
            if z[v] != 0.0 && z[v] != 1.0 {
                continue;
            }
            let h = 1e-5f32;
            let mut moved = z.clone();
            moved[v] = if z[v] == 1.0 { 1.0 - h } else { h };
            let step = f64::from(moved[v] - z[v]);
            let fd =
                (r.evaluate(&moved, RegionGradient::Path, None) - r.evaluate(&z, RegionGradient::Path, None)) / step;
            let tol = 2e-3 * fd.abs().max(grad[v].abs()) + 1e-9;
            assert!((fd - grad[v]).abs() < tol, "seed {seed} var {v} at z = {}: fd {fd} vs {}", z[v], grad[v]);
            if z[v] == 1.0 && fd.abs() > 1e-6 {
                cut_seen += 1;
            }
        }
    }
    assert!(cut_seen > 3, "the maps must have variables at 1 that alone join two parts ({cut_seen})");
}

#[test]
fn direct_gradient_is_minus_the_pair_cost_of_adjacent_regions() {
    let map = graph_map(4, &[(0, 1), (1, 2), (2, 3)], 3);
    let r = RegionCost::new(&map, 35.0, 1.0, PairCost::AreaAndDepth);
    let mut grad = vec![0.0; 3];
    r.evaluate(&[0.3, 0.3, 0.3], RegionGradient::Direct, Some(&mut grad));
    assert!((grad[0] + r.pair_cost(0, 1)).abs() < 1e-12);
    assert!((grad[2] + r.pair_cost(2, 3)).abs() < 1e-12);
}

/// Relative errors of the bounded closure against the exact one: (R, gradient in the max norm).
/// Variables at exactly 1 are left out of the gradient's comparison (the exact closure gives them
/// the interior formula's 0; the one-sided test above checks them).
fn errors(r: &RegionCost, z: &[f32]) -> (f64, f64) {
    let (mut g_exact, mut g_bounded) = (vec![0.0; z.len()], vec![0.0; z.len()]);
    let exact = exact::evaluate(r, z, RegionGradient::Path, Some(&mut g_exact));
    let bounded = r.evaluate(z, RegionGradient::Path, Some(&mut g_bounded));
    let interior = |v: &usize| z[*v] < 1.0;
    let scale = (0..z.len()).filter(interior).map(|v| g_exact[v].abs()).fold(0.0, f64::max);
    let worst = (0..z.len()).filter(interior).map(|v| (g_exact[v] - g_bounded[v]).abs()).fold(0.0, f64::max);
    ((exact - bounded).abs() / exact.max(f64::MIN_POSITIVE), worst / scale.max(f64::MIN_POSITIVE))
}

#[test]
fn bounded_closure_is_within_its_tolerance_of_the_exact_one_on_random_maps() {
    for (seed, (w, h)) in [(12u32, 9u32), (20, 15), (31, 24)].into_iter().enumerate() {
        let seed = seed as u64;
        let pairs = grid_pairs(w, h, seed);
        let map = graph_map((w * h + 1) as usize, &pairs, seed + 40);
        for kind in 0..3 {
            let z = priorities(kind, pairs.len(), seed * 3 + kind as u64);
            let default = RegionCost::new(&map, 35.0, 1.0, PairCost::AreaAndDepth);
            let (value, gradient) = errors(&default, &z);
            assert!(value <= CLOSURE_TOLERANCE, "{w}x{h} kind {kind}: R off by {value:e}");
            assert!(gradient <= 1e-3, "{w}x{h} kind {kind}: gradient off by {gradient:e}");
            // A loose tolerance cuts much more; the bound still holds.
            let loose = default.clone().with_tolerance(1e-2);
            let (value, _) = errors(&loose, &z);
            assert!(value <= 1e-2, "{w}x{h} kind {kind}, tolerance 1e-2: R off by {value:e}");
        }
    }
}

#[test]
fn bounded_closure_gives_the_same_bits_on_any_thread_count() {
    let pairs = grid_pairs(30, 30, 5);
    let map = graph_map(901, &pairs, 6);
    let r = RegionCost::new(&map, 35.0, 1.0, PairCost::AreaAndDepth);
    let z = priorities(2, pairs.len(), 7);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
        pool.install(|| {
            let mut g = vec![0.0; z.len()];
            let value = r.evaluate(&z, RegionGradient::Path, Some(&mut g));
            (value.to_bits(), g.iter().map(|g| g.to_bits()).collect::<Vec<_>>())
        })
    };
    assert_eq!(run(1), run(3));
}
