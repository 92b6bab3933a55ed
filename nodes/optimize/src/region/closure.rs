//! The bounded closure R is evaluated with.
//!
//! One Dijkstra per source region on `-ln(1 - z)`, as the exact closure, with three changes:
//!
//! - **Bounded searches.** A source's share of R is the sum over the regions above it (by index)
//!   in its component. A settled region `u` is not expanded when everything beyond it provably
//!   adds less than the tolerance `eps` of the share found so far: every region reached only
//!   through `u` has a product `m <= m_u / k_u` for each of its gradient contributions (`k_u` the
//!   smallest `1 - z` on `u`'s path, so a single near-1 variable on the path does not hide the
//!   region behind it), and all of them together cost at most `Delta_max min(A_s N, A)` (N and A
//!   the number and area of the regions above the source not yet settled). So the dropped part
//!   of each source's share is below `eps` of it, and R is within `eps` of the exact R, from
//!   below. The gradient's dropped contributions are each below the same bound times their
//!   pair cost; the tests check both against [`super::exact`] on random maps.
//! - **Products, not exponentials.** `m` is carried down the search tree as the product of
//!   `1 - z`, and the gradient is accumulated over the tree in one backward pass.
//! - **The one-sided derivative at z = 1.** A variable at exactly 1 joining two components of
//!   the mergeable graph (so nothing else joins them: a variable at 1 inside one component has
//!   derivative 0 from below, the other path wins) has `dR / dz_e = -sum over s on u's side, t on
//!   w's side of A_st Delta_st m_su m_wt`: its endpoints' searches run in full (not only the
//!   regions above them) and their neighbourhoods are paired.
//!
//! Sums are over fixed chunks of sources combined in order: the same bits whatever the thread
//! count.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use rayon::prelude::*;

use super::{Components, RegionCost, RegionGradient, lengths};

/// Sources per parallel chunk, and chunks per batch (fixed, so sums never depend on
/// scheduling; a batch bounds the per-chunk gradients held at once).
const SOURCES_PER_CHUNK: usize = 8;
const CHUNKS_PER_BATCH: usize = 64;

/// One search's working arrays, reused from source to source (only touched entries are reset).
struct Scratch {
    dist: Vec<f64>,
    /// Product of `1 - z` along the tree path, and its smallest factor.
    m: Vec<f64>,
    k: Vec<f64>,
    parent: Vec<(u32, u32)>,
    /// Subtree mass (value terms of the targets below), for the backward pass.
    acc: Vec<f64>,
    order: Vec<u32>,
    touched: Vec<u32>,
    /// (distance as its bits, monotone for non-negative floats; region): ties by region index.
    heap: BinaryHeap<Reverse<(u64, u32)>>,
}

impl Scratch {
    fn new(n: usize) -> Self {
        Self {
            dist: vec![f64::INFINITY; n],
            m: vec![0.0; n],
            k: vec![1.0; n],
            parent: vec![(u32::MAX, u32::MAX); n],
            acc: vec![0.0; n],
            order: Vec::new(),
            touched: Vec::new(),
            heap: BinaryHeap::new(),
        }
    }

    fn reset(&mut self) {
        for &u in &self.touched {
            self.dist[u as usize] = f64::INFINITY;
        }
        self.touched.clear();
        self.order.clear();
        self.heap.clear();
    }
}

/// The evaluation's per-variable data.
struct Weights<'a> {
    keep: Vec<f64>,
    lengths: Vec<f64>,
    components: Components,
    /// Regions whose search runs in full: endpoints of a variable at 1 between two components.
    full: Vec<bool>,
    r: &'a RegionCost,
}

/// What one chunk of sources found.
#[derive(Default)]
struct ChunkResult {
    value: f64,
    grad: Vec<f64>,
    /// Per fully searched source: (region, m) of every region it settled, itself first.
    neighbourhoods: Vec<(u32, Vec<(u32, f64)>)>,
}

/// R and its gradient through the bounded closure (the module doc says how it is bounded).
pub fn evaluate(r: &RegionCost, z: &[f32], mode: RegionGradient, grad: Option<&mut [f64]>) -> f64 {
    let n = r.regions();
    let path_gradient = grad.is_some() && mode == RegionGradient::Path;
    let lengths = lengths(z);
    let keep: Vec<f64> = z.iter().map(|&z| 1.0 - f64::from(z).clamp(0.0, 1.0)).collect();
    let components = Components::new(r, &lengths);
    let cuts = if path_gradient { cut_variables(r, &keep, &components) } else { Vec::new() };
    let mut full = vec![false; n];
    for &(_, u, w) in &cuts {
        full[u as usize] = true;
        full[w as usize] = true;
    }
    let weights = Weights { keep, lengths, components, full, r };
    let variables = z.len();
    let mut total = 0.0;
    let mut grad = grad;
    let mut neighbourhood: Vec<Vec<(u32, f64)>> = vec![Vec::new(); n];
    let chunks = n.div_ceil(SOURCES_PER_CHUNK);
    for batch in (0..chunks).step_by(CHUNKS_PER_BATCH) {
        let results: Vec<ChunkResult> = (batch..(batch + CHUNKS_PER_BATCH).min(chunks))
            .into_par_iter()
            .map_init(
                || Scratch::new(n),
                |scratch, chunk| {
                    let mut out = ChunkResult {
                        grad: if path_gradient { vec![0.0; variables] } else { Vec::new() },
                        ..Default::default()
                    };
                    for source in chunk * SOURCES_PER_CHUNK..((chunk + 1) * SOURCES_PER_CHUNK).min(n) {
                        search(&weights, source, scratch, path_gradient, &mut out);
                    }
                    out
                },
            )
            .collect();
        for result in results {
            total += result.value;
            if let (Some(g), true) = (grad.as_deref_mut(), path_gradient) {
                g.iter_mut().zip(&result.grad).for_each(|(g, d)| *g += d);
            }
            for (source, list) in result.neighbourhoods {
                neighbourhood[source as usize] = list;
            }
        }
    }
    if let Some(g) = grad {
        match mode {
            RegionGradient::Direct => r.add_direct_gradient(g),
            RegionGradient::Path => {
                let derivatives: Vec<f64> = cuts
                    .par_iter()
                    .map(|&(_, u, w)| cut_derivative(r, &neighbourhood[u as usize], &neighbourhood[w as usize]))
                    .collect();
                for (&(v, _, _), d) in cuts.iter().zip(derivatives) {
                    g[v as usize] += d;
                }
            }
        }
    }
    total
}

/// Variables at z = 1 whose two regions lie in different components: (variable, u, w).
fn cut_variables(r: &RegionCost, keep: &[f64], components: &Components) -> Vec<(u32, u32, u32)> {
    let mut cuts = Vec::new();
    for u in 0..r.regions() {
        for &(w, v) in r.neighbours(u) {
            let crosses = components.root[u] != components.root[w as usize];
            if (w as usize) > u && keep[v as usize] == 0.0 && crosses {
                cuts.push((v, u as u32, w));
            }
        }
    }
    cuts.sort_unstable();
    cuts
}

/// `-sum over s, t of A_st Delta_st m_su m_wt`: the one-sided derivative of a variable at 1
/// between the components of `u` and `w`, from their neighbourhoods.
fn cut_derivative(r: &RegionCost, side_u: &[(u32, f64)], side_w: &[(u32, f64)]) -> f64 {
    let mut sum = 0.0;
    for &(s, ms) in side_u {
        for &(t, mt) in side_w {
            sum += ms * mt * r.pair_cost(s as usize, t as usize);
        }
    }
    -sum
}

/// One source's bounded search: its share of R into `out.value`, its path gradient into
/// `out.grad`, and (for a fully searched source) its neighbourhood.
fn search(w: &Weights, source: usize, s: &mut Scratch, path_gradient: bool, out: &mut ChunkResult) {
    let r = w.r;
    let eps = r.tolerance;
    let comp = w.components.root[source] as usize;
    let full = w.full[source];
    let a_source = r.area[source];
    // Regions above the source not yet settled (its share), and all others (a full search).
    let (mut above_left, mut above_area) = (w.components.above[source], w.components.above_area[source]);
    let (mut all_left, mut all_area) = (w.components.size[comp] - 1, w.components.area[comp] - a_source);
    let (mut share, mut reach) = (0.0f64, 0.0f64);
    let mut neighbourhood = Vec::new();
    s.reset();
    s.dist[source] = 0.0;
    s.m[source] = 1.0;
    s.k[source] = 1.0;
    s.parent[source] = (u32::MAX, u32::MAX);
    s.touched.push(source as u32);
    s.heap.push(Reverse((0, source as u32)));
    while let Some(Reverse((key, u))) = s.heap.pop() {
        let u = u as usize;
        if key != s.dist[u].to_bits() {
            continue;
        }
        s.order.push(u as u32);
        s.acc[u] = 0.0;
        if u != source {
            let cost = if u > source || full { r.pair_cost(source, u) } else { 0.0 };
            if u > source {
                let term = s.m[u] * cost;
                share += term;
                s.acc[u] = term;
                above_left -= 1;
                above_area -= r.area[u];
            }
            if full {
                reach += s.m[u] * cost;
                all_left -= 1;
                all_area -= r.area[u];
                neighbourhood.push((u as u32, s.m[u]));
            }
        }
        if above_left == 0 && (!full || all_left == 0) {
            break;
        }
        // Everything reached only through u: each term at most m_u / k_u times its pair cost.
        let reach_u = s.m[u] / s.k[u];
        let negligible = |found: f64, left: u32, area: f64| {
            left == 0 || (found > 0.0 && reach_u * r.delta_max * (a_source * f64::from(left)).min(area) < eps * found)
        };
        if negligible(share, above_left, above_area) && (!full || negligible(reach, all_left, all_area)) {
            continue;
        }
        let d = s.dist[u];
        for &(t, v) in r.neighbours(u) {
            let len = w.lengths[v as usize];
            if len == f64::INFINITY {
                continue;
            }
            let nd = d + len;
            let t = t as usize;
            if nd < s.dist[t] {
                if s.dist[t] == f64::INFINITY {
                    s.touched.push(t as u32);
                }
                s.dist[t] = nd;
                let keep = w.keep[v as usize];
                s.m[t] = s.m[u] * keep;
                s.k[t] = s.k[u].min(keep);
                s.parent[t] = (u as u32, v);
                s.heap.push(Reverse((nd.to_bits(), t as u32)));
            }
        }
    }
    out.value += share;
    if full {
        neighbourhood.insert(0, (source as u32, 1.0));
        out.neighbourhoods.push((source as u32, neighbourhood));
    }
    if !path_gradient {
        return;
    }
    for &t in s.order.iter().rev() {
        let t = t as usize;
        if t == source || s.acc[t] == 0.0 {
            continue;
        }
        let (p, v) = s.parent[t];
        out.grad[v as usize] -= s.acc[t] / w.keep[v as usize];
        s.acc[p as usize] += s.acc[t];
    }
}
