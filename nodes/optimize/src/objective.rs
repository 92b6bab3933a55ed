//! The objective S(Z) = w1 R + w2 P + w3 D (SPEC 5) over one planar map, and its gradient.
//!
//! Everything that depends only on geometry is built once in [`Objective::new`]: the strokes'
//! coverage lists, the density kernel, the region graph with its pair costs, the reference
//! drawing's pyramid. Each evaluation then composites through the coverage lists.

use std::sync::Mutex;

use glam::DVec2;
use regionink_core::{PlanarMap, PriorityIndex};
use serde::{Deserialize, Serialize};

use crate::coverage::{Composite, Coverage, StrokePath, composite, composite_backward};
use crate::density::Density;
use crate::perceptual::{Nlpd, Perceptual};
use crate::region::{PairCost, RegionCost, RegionGradient};

/// The paper's figure 9 ablations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Ablation {
    /// S = w1 R + w2 P + w3 D (figure 9e).
    #[default]
    All,
    /// One z per curve, S = w2 P + w3 D (figure 9a; run it on the map without prefilter).
    NoRegionGrouping,
    /// S = w2 P + w3 D (figure 9b).
    PdOnly,
    /// S = w1 R_Delta + w3 D, the pair cost without areas (figure 9c).
    DepthOnlyR,
    /// S = w1 R_A + w3 D, the pair cost without depths (figure 9d).
    AreaOnlyR,
}

impl Ablation {
    /// Which priorities the ablation optimizes.
    pub fn index(self) -> PriorityIndex {
        if self == Self::NoRegionGrouping { PriorityIndex::Curves } else { PriorityIndex::Variables }
    }

    /// The weights in effect, from the configured ones.
    pub fn weights(self, [w1, w2, w3]: [f64; 3]) -> [f64; 3] {
        match self {
            Self::All => [w1, w2, w3],
            Self::NoRegionGrouping | Self::PdOnly => [0.0, w2, w3],
            Self::DepthOnlyR | Self::AreaOnlyR => [w1, 0.0, w3],
        }
    }

    fn pair_cost(self) -> PairCost {
        match self {
            Self::DepthOnlyR => PairCost::DepthOnly,
            Self::AreaOnlyR => PairCost::AreaOnly,
            _ => PairCost::AreaAndDepth,
        }
    }
}

/// Settings of the objective.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectiveSettings {
    /// Scale alpha (px).
    pub alpha: f64,
    /// Stroke-width threshold v of D (px).
    pub v: f64,
    /// w1, w2, w3.
    pub weights: [f64; 3],
    /// Depth of the background regions.
    pub b: f64,
    /// Which terms and priorities.
    pub ablation: Ablation,
    /// How R's gradient is taken.
    pub region_gradient: RegionGradient,
    /// Width of the strokes P and D see (px).
    pub stroke_width: f64,
}

/// The value of each term (unweighted) and the total.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Terms {
    /// R.
    pub region: f64,
    /// P.
    pub perceptual: f64,
    /// D.
    pub density: f64,
    /// w1 R + w2 P + w3 D.
    pub total: f64,
}

/// One term, for evaluating them separately (tests, benchmarks).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Term {
    /// R.
    Region,
    /// P.
    Perceptual,
    /// D.
    Density,
}

/// The objective over one map.
pub struct Objective {
    /// The stroke coverage lists (one stroke per curve).
    pub coverage: Coverage,
    /// Per stroke: the index of its priority.
    stroke_priority: Vec<u32>,
    priorities: usize,
    /// Per priority: the variable of the map whose regions it separates (R's variables).
    region: Option<RegionCost>,
    density: Density,
    perceptual: Option<Box<dyn Perceptual>>,
    settings: ObjectiveSettings,
    /// The weights in effect.
    pub weights: [f64; 3],
    /// Window-sized buffers kept between evaluations (page-faulting 2 x 8 MB afresh each step
    /// costs more than some terms): the image, white outside the covered pixels, and its gradient.
    window_buffers: Mutex<Vec<(Vec<f32>, Vec<f32>)>>,
}

/// Margin of the working window around the strokes (px): covers the perceptual pyramid's
/// coarsest level and the density blur.
fn margin(alpha: f64) -> u32 {
    let sigma = crate::density::density_sigma(alpha);
    128u32.max((3.0 * sigma).ceil() as u32 + 8)
}

impl Objective {
    /// The scale alpha the objective was built with (px).
    pub fn alpha(&self) -> f64 {
        self.settings.alpha
    }

    /// Builds the objective of `map` (its curves are the strokes).
    pub fn new(map: &PlanarMap, settings: ObjectiveSettings) -> Self {
        let paths: Vec<StrokePath> = map
            .curves
            .iter()
            .map(|c| StrokePath {
                points: c.vertices.iter().map(|&v| map.vertices[v as usize]).collect(),
                closed: c.closed,
            })
            .collect();
        Self::from_paths(map, &paths, settings)
    }

    fn from_paths(map: &PlanarMap, paths: &[StrokePath], settings: ObjectiveSettings) -> Self {
        let weights = settings.ablation.weights(settings.weights);
        let coverage = Coverage::rasterize_strokes(
            paths,
            (map.width, map.height),
            settings.stroke_width,
            margin(settings.alpha),
            32,
        );
        let (stroke_priority, priorities) = match settings.ablation.index() {
            PriorityIndex::Variables => (map.curves.iter().map(|c| c.variable).collect(), map.variables.len()),
            PriorityIndex::Curves => ((0..map.curves.len() as u32).collect(), map.curves.len()),
        };
        let region = (weights[0] != 0.0)
            .then(|| RegionCost::new(map, settings.alpha, settings.b, settings.ablation.pair_cost()));
        let density = Density::new(&coverage, settings.alpha, settings.v);
        let perceptual: Option<Box<dyn Perceptual>> = (weights[1] != 0.0).then(|| {
            let reference = Self::render_window(&coverage, |_| 1.0);
            let frame = f64::from(map.width) * f64::from(map.height);
            Box::new(Nlpd::new(coverage.window.width as usize, coverage.window.height as usize, &reference, frame))
                as Box<dyn Perceptual>
        });
        Self {
            coverage,
            stroke_priority,
            priorities,
            region,
            density,
            perceptual,
            settings,
            weights,
            window_buffers: Mutex::default(),
        }
    }

    /// R's fixed data, when the weights use R (the benchmark times the exact closure with it).
    pub fn region_cost(&self) -> Option<&RegionCost> {
        self.region.as_ref()
    }

    /// Number of priorities (the length of z).
    pub fn priorities(&self) -> usize {
        self.priorities
    }

    /// The drawing inside the window with stroke opacity `opacity(entry)`.
    fn render_window(cov: &Coverage, opacity: impl Fn(usize) -> f32 + Sync) -> Vec<f32> {
        Self::window_image(cov, &composite(cov, opacity))
    }

    /// White paper with a composite's covered pixels.
    fn window_image(cov: &Coverage, comp: &Composite) -> Vec<f32> {
        let mut image = vec![1.0f32; cov.window.pixels()];
        for (k, &p) in cov.pixels.iter().enumerate() {
            image[p as usize] = comp.value[k];
        }
        image
    }

    fn stroke_z(&self, z: &[f32]) -> Vec<f32> {
        self.stroke_priority.iter().map(|&p| z[p as usize]).collect()
    }

    fn to_priorities(&self, per_stroke: &[f64], scale: f64, grad: &mut [f64]) {
        for (s, &g) in per_stroke.iter().enumerate() {
            grad[self.stroke_priority[s] as usize] += scale * g;
        }
    }

    /// One term (unweighted), and its gradient (unweighted) added into `grad`. A term the
    /// ablation switched off is 0.
    pub fn term(&self, term: Term, z: &[f32], grad: Option<&mut [f64]>) -> f64 {
        match term {
            Term::Region => {
                let Some(region) = &self.region else { return 0.0 };
                region.evaluate(z, self.settings.region_gradient, grad)
            }
            Term::Density => {
                let zs = self.stroke_z(z);
                let mut per_stroke = vec![0.0; self.coverage.strokes];
                let want = grad.is_some();
                let value = self.density.evaluate(&self.coverage, &zs, want.then_some(&mut per_stroke[..]));
                if let Some(grad) = grad {
                    self.to_priorities(&per_stroke, 1.0, grad);
                }
                value
            }
            Term::Perceptual => {
                let Some(metric) = &self.perceptual else { return 0.0 };
                let zs = self.stroke_z(z);
                let cov = &self.coverage;
                let opacity = |e: usize| zs[cov.stroke[e] as usize];
                let comp = composite(cov, opacity);
                let pooled = self.window_buffers.lock().ok().and_then(|mut pool| pool.pop());
                let (mut image, mut g_image) =
                    pooled.unwrap_or_else(|| (vec![1.0f32; cov.window.pixels()], vec![0.0f32; cov.window.pixels()]));
                for (k, &p) in cov.pixels.iter().enumerate() {
                    image[p as usize] = comp.value[k];
                }
                let value = match grad {
                    None => metric.distance(&image),
                    Some(grad) => {
                        let value = metric.distance_and_gradient(&image, &mut g_image);
                        let upstream: Vec<f32> = cov.pixels.iter().map(|&p| g_image[p as usize]).collect();
                        let mut per_stroke = vec![0.0; cov.strokes];
                        composite_backward(cov, &comp, opacity, |_| 1.0, &upstream, &mut per_stroke);
                        self.to_priorities(&per_stroke, 1.0, grad);
                        value
                    }
                };
                // Back to white paper, for the next evaluation.
                for &p in &cov.pixels {
                    image[p as usize] = 1.0;
                }
                if let Ok(mut pool) = self.window_buffers.lock() {
                    pool.push((image, g_image));
                }
                value
            }
        }
    }

    /// All terms, and (when `grad` is given) the weighted total's gradient written into it.
    pub fn evaluate(&self, z: &[f32], grad: Option<&mut [f64]>) -> Terms {
        let [w1, w2, w3] = self.weights;
        let mut terms = Terms::default();
        match grad {
            None => {
                terms.region = if w1 != 0.0 { self.term(Term::Region, z, None) } else { 0.0 };
                terms.perceptual = if w2 != 0.0 { self.term(Term::Perceptual, z, None) } else { 0.0 };
                terms.density = if w3 != 0.0 { self.term(Term::Density, z, None) } else { 0.0 };
            }
            Some(grad) => {
                // R (graph search) runs beside P and D (image passes, with serial stretches the
                // search fills). Each term's own sums are fixed in order, so the result does not
                // depend on scheduling.
                let n = grad.len();
                let weighted = |term: Term, w: f64| {
                    let mut part = vec![0.0; n];
                    let value = if w == 0.0 { 0.0 } else { self.term(term, z, Some(&mut part)) };
                    (value, part)
                };
                let ((region, g_region), ((perceptual, g_perceptual), (density, g_density))) = rayon::join(
                    || weighted(Term::Region, w1),
                    || (weighted(Term::Perceptual, w2), weighted(Term::Density, w3)),
                );
                (terms.region, terms.perceptual, terms.density) = (region, perceptual, density);
                for (v, g) in grad.iter_mut().enumerate() {
                    *g = w1 * g_region[v] + w2 * g_perceptual[v] + w3 * g_density[v];
                }
            }
        }
        terms.total = w1 * terms.region + w2 * terms.perceptual + w3 * terms.density;
        terms
    }

    /// Axis-aligned bounds (min, max) of each priority's curves.
    pub fn bounds(&self, map: &PlanarMap) -> Vec<(DVec2, DVec2)> {
        let mut out = vec![(DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)); self.priorities];
        for (s, c) in map.curves.iter().enumerate() {
            let b = &mut out[self.stroke_priority[s] as usize];
            for &v in &c.vertices {
                let p = map.vertices[v as usize];
                b.0 = b.0.min(p);
                b.1 = b.1.max(p);
            }
        }
        out
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The planar map of a small random drawing, prefiltered, with random z.
    pub(crate) fn small_map(seed: u64) -> PlanarMap {
        crate::testutil::random_map(seed, 160, 96, 14)
    }

    fn settings(ablation: Ablation) -> ObjectiveSettings {
        ObjectiveSettings {
            alpha: 8.0,
            v: 1.0,
            weights: [1e3, 0.1, 10.0],
            b: 1.0,
            ablation,
            region_gradient: RegionGradient::Path,
            stroke_width: 1.0,
        }
    }

    #[test]
    fn every_terms_gradient_matches_central_differences() {
        for seed in 0..3 {
            let map = small_map(seed);
            let obj = Objective::new(&map, settings(Ablation::All));
            let n = obj.priorities();
            assert!(n >= 5, "seed {seed}: {n} variables");
            // Away from 0 and 1 and dense enough for D to be active.
            // Distinct values, so no two best paths tie.
            let mut rng = regionink_core::rng::SplitMix64(seed + 17);
            let z: Vec<f32> = (0..n).map(|_| 0.55 + 0.4 * rng.next_f64() as f32).collect();
            for term in [Term::Region, Term::Perceptual, Term::Density] {
                let mut grad = vec![0.0; n];
                let value = obj.term(term, &z, Some(&mut grad));
                assert!(value > 0.0, "seed {seed} {term:?}: the test needs the term active");
                let mut checked = 0;
                let scale = grad.iter().fold(0.0f64, |m, g| m.max(g.abs()));
                for v in 0..n {
                    // R (f64) and D have kinks (best-path switches, the ReLU) a large step would
                    // cross; P is computed in f32, whose rounding a tiny step amplifies.
                    let h = if term == Term::Perceptual { 2e-3f32 } else { 2e-4f32 };
                    let (mut zp, mut zm) = (z.clone(), z.clone());
                    zp[v] += h;
                    zm[v] -= h;
                    let (fp, fm) = (obj.term(term, &zp, None), obj.term(term, &zm, None));
                    let fd = (fp - fm) / f64::from(zp[v] - zm[v]);
                    // Relative, plus the finite difference's rounding noise on a tiny entry.
                    let tol = 3e-2 * fd.abs().max(grad[v].abs()) + 1e-3 * scale;
                    // At a kink (P's |.|, D's ReLU) the gradient is one of the one-sided slopes or between them.
                    let (right, left) =
                        ((fp - value) / f64::from(zp[v] - z[v]), (value - fm) / f64::from(z[v] - zm[v]));
                    let between = grad[v] >= right.min(left) - tol && grad[v] <= right.max(left) + tol;
                    assert!(
                        (fd - grad[v]).abs() < tol || between,
                        "seed {seed} {term:?} var {v}: fd {fd} (one-sided {left}, {right}) vs analytic {}",
                        grad[v]
                    );
                    checked += usize::from(grad[v] != 0.0);
                }
                assert!(checked > 0, "seed {seed} {term:?}: all gradients zero");
            }
            // The weighted total is the weighted sum.
            let mut total = vec![0.0; n];
            let t = obj.evaluate(&z, Some(&mut total));
            let mut sum = vec![0.0; n];
            for (term, w) in [(Term::Region, 1e3), (Term::Perceptual, 0.1), (Term::Density, 10.0)] {
                let mut g = vec![0.0; n];
                obj.term(term, &z, Some(&mut g));
                sum.iter_mut().zip(&g).for_each(|(s, g)| *s += w * g);
            }
            assert!((t.total - (1e3 * t.region + 0.1 * t.perceptual + 10.0 * t.density)).abs() < 1e-9);
            for v in 0..n {
                assert!((total[v] - sum[v]).abs() < 1e-9 * (1.0 + sum[v].abs()));
            }
        }
    }

    #[test]
    fn ablations_switch_terms_off_and_per_curve_priorities_on() {
        let map = small_map(5);
        let pd = Objective::new(&map, settings(Ablation::PdOnly));
        let z = vec![0.6f32; pd.priorities()];
        let t = pd.evaluate(&z, None);
        assert_eq!(t.region, 0.0);
        assert!(t.perceptual > 0.0);
        let per_curve = Objective::new(&map, settings(Ablation::NoRegionGrouping));
        assert_eq!(per_curve.priorities(), map.curves.len());
        let depth = Objective::new(&map, settings(Ablation::DepthOnlyR));
        let t = depth.evaluate(&vec![0.6f32; depth.priorities()], None);
        assert!(t.region > 0.0 && t.perceptual == 0.0);
    }
}
