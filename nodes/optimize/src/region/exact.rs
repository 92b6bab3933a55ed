//! The exact closure: a full Dijkstra from every region on `-ln(1 - z)`, every pair counted.
//! Quadratic in the regions (and then some); kept as the reference [`super::closure`] is
//! checked against, in the tests and in the optimization benchmark.
//!
//! Its gradient is the interior formula's: a variable at exactly z = 1 gets nothing (its edge
//! is infinite and skipped), unlike the bounded closure, which takes the one-sided derivative.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use rayon::prelude::*;

use super::{Components, RegionCost, RegionGradient, lengths};

#[derive(PartialEq)]
struct Entry(f64, u32);
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on distance, ties by region index: deterministic trees.
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

/// Sources per parallel chunk (fixed, so sums never depend on scheduling).
const SOURCES_PER_CHUNK: usize = 8;

/// R and its path (or direct) gradient through the exact closure.
pub fn evaluate(r: &RegionCost, z: &[f32], mode: RegionGradient, grad: Option<&mut [f64]>) -> f64 {
    let n = r.regions();
    let want = grad.is_some();
    let lengths = lengths(z);
    // Per source, the regions above it it can reach: its search stops once all are settled.
    let above = Components::new(r, &lengths).above;
    let chunks: Vec<(f64, Vec<(u32, f64)>)> = (0..n.div_ceil(SOURCES_PER_CHUNK))
        .into_par_iter()
        .map(|chunk| {
            let mut value = 0.0;
            let mut local = Vec::new();
            let mut dist = vec![f64::INFINITY; n];
            let mut parent: Vec<(u32, u32)> = vec![(u32::MAX, u32::MAX); n];
            let mut order = Vec::with_capacity(n);
            let mut acc = vec![0.0f64; n];
            for source in chunk * SOURCES_PER_CHUNK..((chunk + 1) * SOURCES_PER_CHUNK).min(n) {
                dist.iter_mut().for_each(|d| *d = f64::INFINITY);
                order.clear();
                let mut heap = BinaryHeap::new();
                dist[source] = 0.0;
                parent[source] = (u32::MAX, u32::MAX);
                heap.push(Entry(0.0, source as u32));
                let mut remaining = above[source];
                while let Some(Entry(d, u)) = heap.pop() {
                    let u = u as usize;
                    if d > dist[u] {
                        continue;
                    }
                    order.push(u as u32);
                    if u > source {
                        remaining -= 1;
                    }
                    if remaining == 0 {
                        break;
                    }
                    for &(w, v) in r.neighbours(u) {
                        let len = lengths[v as usize];
                        if len == f64::INFINITY {
                            continue;
                        }
                        let nd = d + len;
                        let w = w as usize;
                        if nd < dist[w] {
                            dist[w] = nd;
                            parent[w] = (u as u32, v);
                            heap.push(Entry(nd, w as u32));
                        }
                    }
                }
                // Each unordered pair once: targets above the source.
                for &t in &order {
                    let t = t as usize;
                    acc[t] = 0.0;
                    if t > source {
                        let term = (-dist[t]).exp() * r.pair_cost(source, t);
                        value += term;
                        acc[t] = term;
                    }
                }
                if !want || mode == RegionGradient::Direct {
                    continue;
                }
                for &t in order.iter().rev() {
                    let t = t as usize;
                    if t == source || acc[t] == 0.0 {
                        continue;
                    }
                    let (p, v) = parent[t];
                    let keep = 1.0 - f64::from(z[v as usize]);
                    local.push((v, -acc[t] / keep));
                    acc[p as usize] += acc[t];
                }
            }
            (value, local)
        })
        .collect();
    let mut total = 0.0;
    let mut grad = grad;
    for (value, local) in chunks {
        total += value;
        if let Some(g) = grad.as_deref_mut() {
            for (v, d) in local {
                g[v as usize] += d;
            }
        }
    }
    if let (Some(g), RegionGradient::Direct) = (grad, mode) {
        r.add_direct_gradient(g);
    }
    total
}
