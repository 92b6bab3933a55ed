//! The look of a drawing: an ordered stack of stroke modifiers and a region style (SPEC 7), and
//! [`stylize`], which applies them to a simplified drawing to give a [`Styled`] scene.

use glam::{DVec2, DVec3, Vec3};
use regionink_core::Params;
use regionink_core::material::{linear_to_srgb, srgb_to_linear};
use regionink_core::rng::SplitMix64;
use regionink_core::{Fill, Simplified, Stroke, Styled};
use serde::{Deserialize, Serialize};

use crate::geometry::{CurveLine, NoiseAt, NoiseField, append_joined, curve_lines, normals, smooth, wobble_at};
use crate::long_strokes::{Chain, chain};
use crate::rings::{region_rings, ring_points};
use crate::surface::Surface;

/// One stroke modifier. The stack is applied in order: geometric modifiers (`Smooth`, `Wobble`)
/// move the curves (and so the fills they bound); the others shape the strokes drawn over them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum StrokeModifier {
    /// Gaussian smoothing along each curve, `radius` px (its standard deviation); ends pinned.
    Smooth {
        /// Standard deviation along the curve (px).
        radius: f64,
    },
    /// Seeded wobble along the normal: up to `amplitude` px, features `wavelength` px long.
    Wobble {
        /// Largest displacement (px).
        amplitude: f64,
        /// Length of the wobble's features (px).
        wavelength: f64,
        /// Seed of the wobble.
        seed: u64,
        /// Where the noise lives: Screen, or Surface (it moves with the object; needs `lines`).
        #[serde(default)]
        space: NoiseSpace,
    },
    /// Multiplies the width (px; strokes start 1 px wide).
    Width(f64),
    /// Tapered ends: the width grows from `min` times itself at a stroke's ends to full over
    /// `length` px.
    Taper {
        /// Length of the taper (px).
        length: f64,
        /// Width at the very end, as a fraction of the full width.
        min: f64,
    },
    /// Sketchy overdraw: `passes` lines in all; the extra ones wander up to `jitter` px and run
    /// `overshoot` px past the ends. The first pass is the line the fills meet.
    Sketchy {
        /// Lines drawn per stroke (at least 1).
        passes: u32,
        /// Largest wander of the extra passes (px).
        jitter: f64,
        /// How far the extra passes run past the ends (px).
        overshoot: f64,
        /// Seed of the extra passes.
        seed: u64,
        /// Where the passes' wander lives: Screen, or Surface (it moves with the object).
        #[serde(default)]
        space: NoiseSpace,
    },
    /// Stroke colour (sRGB).
    Colour([u8; 3]),
    /// Stroke opacity in [0, 1].
    Opacity(f64),
}

/// A directional light for shaded and toon regions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Light {
    /// Direction towards the light, in world space (the normals' space); need not be unit length.
    pub direction: [f32; 3],
    /// Light colour (sRGB).
    pub colour: [u8; 3],
    /// Strength.
    pub intensity: f32,
}

impl Default for Light {
    fn default() -> Self {
        Self { direction: [-0.4, 0.8, 0.6], colour: [255, 255, 255], intensity: 0.8 }
    }
}

/// Where a modifier's noise lives.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum NoiseSpace {
    /// On the screen: the same on every frame wherever the object is (a still's choice; in a
    /// sequence the lines slide through a fixed pattern, the "shower door").
    #[default]
    Screen,
    /// On the object's rest-pose surface, read through the extracted lines (the `lines` input
    /// of `stylize`): the pattern moves with the object, through camera moves and animation.
    /// `wavelength` is in px at the depth of the scene's centre (rounded to a quarter octave, so
    /// the same through an orbit; a zoom changes it in steps).
    Surface,
}

/// The colour a shaded region starts from.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Base {
    /// Transferred from the original regions.
    #[default]
    Transferred,
    /// One colour for every region (sRGB).
    Flat([u8; 3]),
    /// The model's own base colour: the region's mean albedo (as `Material` fills).
    Material,
}

/// How regions are filled.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum RegionStyle {
    /// No fills: lines on paper.
    None,
    /// Each region takes the colour of its largest original region (paper figure 6c).
    Transferred,
    /// Colours from a palette, neighbours different where the palette allows.
    Palette(Vec<[u8; 3]>),
    /// The model's own paint: the mean base colour (material factor times texture, the
    /// buffers' albedo) over the region's pixels, each pixel weighing its area, averaged in
    /// linear light and written in sRGB. A region with no object pixel is not filled.
    Material,
    /// The region's mean normal under directional lights, Lambert, plus ambient (figure 14).
    Shaded {
        /// The colour lit.
        base: Base,
        /// The lights.
        lights: Vec<Light>,
        /// Ambient term in [0, 1].
        ambient: f32,
    },
    /// As `Shaded`, with the light quantized into `bands` steps.
    Toon {
        /// The colour lit.
        base: Base,
        /// The lights.
        lights: Vec<Light>,
        /// Ambient term in [0, 1].
        ambient: f32,
        /// Number of light levels (at least 2).
        bands: u32,
    },
}

/// Parameters of [`stylize`] (and of the `stylize` stage).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Params)]
#[serde(default, deny_unknown_fields)]
pub struct StyleParams {
    /// largest turn (degrees) a stroke takes through a junction (0: none)
    pub chain_angle: f64,
    /// px between the samples of the resampled curves
    pub spacing: f64,
    /// stroke modifiers in order, e.g. [Smooth(radius: 2.0), Wobble(amplitude: 2.0, wavelength:
    /// 60.0, seed: 1), Width(2.5), Taper(length: 24.0, min: 0.35), Sketchy(passes: 3, jitter: 1.2,
    /// overshoot: 5.0, seed: 1), Colour((28, 28, 32)), Opacity(0.9)]
    pub strokes: Vec<StrokeModifier>,
    /// None | Transferred | Material | Palette([(r, g, b), ...]) | Shaded(base: Transferred |
    /// Material | Flat((r, g, b)),
    /// lights: [(direction: (x, y, z), colour: (r, g, b), intensity: 0.8)], ambient: 0.3) |
    /// Toon(base, lights, ambient, bands: 3); light directions point towards
    /// the light, in world space
    pub regions: RegionStyle,
    /// fill background regions too
    pub fill_background: bool,
    /// opacity of the fills, 0 to 1
    pub fill_opacity: f64,
    /// paper colour
    pub paper: [u8; 3],
    /// seed of the region colours of a PlanarMap input
    pub colour_seed: u64,
}

impl Default for StyleParams {
    fn default() -> Self {
        Self {
            chain_angle: 40.0,
            spacing: 1.5,
            strokes: vec![
                StrokeModifier::Smooth { radius: 2.0 },
                StrokeModifier::Width(2.5),
                StrokeModifier::Taper { length: 24.0, min: 0.35 },
                StrokeModifier::Colour([28, 28, 32]),
            ],
            regions: RegionStyle::Transferred,
            fill_background: false,
            fill_opacity: 1.0,
            paper: [255, 255, 255],
            colour_seed: 1,
        }
    }
}

impl StyleParams {
    /// Problems with the parameters, as (parameter, message).
    /// Whether a modifier's noise lives on the surface (so the stage needs the lines).
    pub fn uses_surface(&self) -> bool {
        self.strokes.iter().any(|m| {
            matches!(
                m,
                StrokeModifier::Wobble { space: NoiseSpace::Surface, .. }
                    | StrokeModifier::Sketchy { space: NoiseSpace::Surface, .. }
            )
        })
    }

    pub fn issues(&self) -> Vec<(&'static str, String)> {
        let mut out = Vec::new();
        let finite = regionink_core::stage::in_range;
        if !finite(self.chain_angle, 0.0, 180.0) {
            out.push(("chain_angle", format!("must be in [0, 180] degrees, got {}", self.chain_angle)));
        }
        if !finite(self.spacing, 0.05, 100.0) {
            out.push(("spacing", format!("must be in [0.05, 100] px, got {}", self.spacing)));
        }
        if !finite(self.fill_opacity, 0.0, 1.0) {
            out.push(("fill_opacity", format!("must be in [0, 1], got {}", self.fill_opacity)));
        }
        for (k, m) in self.strokes.iter().enumerate() {
            let bad = match m {
                StrokeModifier::Smooth { radius } => {
                    (!finite(*radius, 0.0, 1000.0)).then(|| "radius must be in [0, 1000] px".to_owned())
                }
                StrokeModifier::Wobble { amplitude, wavelength, .. } => {
                    if !finite(*amplitude, 0.0, 1000.0) {
                        Some("amplitude must be in [0, 1000] px".into())
                    } else if !finite(*wavelength, 1.0, 10_000.0) {
                        Some("wavelength must be in [1, 10000] px".into())
                    } else {
                        None
                    }
                }
                StrokeModifier::Width(w) => (!finite(*w, 0.0, 1000.0)).then(|| "width must be in [0, 1000]".to_owned()),
                StrokeModifier::Taper { length, min } => (!(finite(*length, 0.0, 10_000.0) && finite(*min, 0.0, 1.0)))
                    .then(|| "length must be in [0, 10000] px and min in [0, 1]".to_owned()),
                StrokeModifier::Sketchy { passes, jitter, overshoot, .. } => (!(*passes >= 1
                    && *passes <= 16
                    && finite(*jitter, 0.0, 1000.0)
                    && finite(*overshoot, 0.0, 1000.0)))
                .then(|| "passes must be in 1..=16, jitter and overshoot in [0, 1000] px".to_owned()),
                StrokeModifier::Colour(_) => None,
                StrokeModifier::Opacity(a) => (!finite(*a, 0.0, 1.0)).then(|| "opacity must be in [0, 1]".to_owned()),
            };
            if let Some(msg) = bad {
                out.push(("strokes", format!("modifier {k} ({m:?}): {msg}")));
            }
        }
        let lights_ok = |lights: &[Light], ambient: f32| {
            (0.0..=1.0).contains(&ambient)
                && lights.iter().all(|l| {
                    l.intensity.is_finite()
                        && l.intensity >= 0.0
                        && l.direction.iter().all(|d| d.is_finite())
                        && Vec3::from(l.direction).length() > 1e-6
                })
        };
        match &self.regions {
            RegionStyle::Palette(p) if p.is_empty() => {
                out.push(("regions", "the palette needs at least one colour".into()))
            }
            RegionStyle::Shaded { lights, ambient, .. } if !lights_ok(lights, *ambient) => out.push((
                "regions",
                "ambient must be in [0, 1]; each light a non-zero finite direction and intensity >= 0".into(),
            )),
            RegionStyle::Toon { lights, ambient, bands, .. }
                if !lights_ok(lights, *ambient) || *bands < 2 || *bands > 64 =>
            {
                out.push(("regions", "bands must be in 2..=64; ambient in [0, 1]; lights finite and non-zero".into()))
            }
            _ => {}
        }
        out
    }
}

/// Lambert light on `normal` from `lights` (no ambient), per colour channel, linear.
fn diffuse(normal: Vec3, lights: &[Light]) -> Vec3 {
    lights
        .iter()
        .map(|l| {
            let d = Vec3::from(l.direction).normalize_or_zero();
            let colour =
                Vec3::new(srgb_to_linear(l.colour[0]), srgb_to_linear(l.colour[1]), srgb_to_linear(l.colour[2]));
            colour * l.intensity * normal.dot(d).max(0.0)
        })
        .fold(Vec3::ZERO, |a, b| a + b)
}

/// Per region, its fill colour (sRGB), or none.
fn region_colours(s: &Simplified, style: &RegionStyle) -> Vec<Option<[u8; 3]>> {
    let n = s.regions.len();
    let material = |r: usize| s.regions[r].albedo.map(|a| a.map(linear_to_srgb));
    let base = |r: usize, b: &Base| match b {
        Base::Transferred => s.regions[r].colour,
        Base::Flat(c) => *c,
        // A region with no object pixel is lit as white paint.
        Base::Material => material(r).unwrap_or([255; 3]),
    };
    let lit = |r: usize, b: &Base, lights: &[Light], ambient: f32, bands: Option<u32>| {
        let c = base(r, b);
        let normal = Vec3::from(s.regions[r].mean_normal);
        let mut light = diffuse(normal, lights);
        if let Some(bands) = bands {
            // Quantize the light's brightness, keep its hue.
            let level = light.max_element();
            if level > 0.0 {
                let q = (level * bands as f32).floor().min(bands as f32 - 1.0) / (bands as f32 - 1.0);
                light *= q / level;
            }
        }
        let k = light + Vec3::splat(ambient);
        Some([0, 1, 2].map(|i| linear_to_srgb(srgb_to_linear(c[i]) * k[i])))
    };
    match style {
        RegionStyle::None => vec![None; n],
        RegionStyle::Transferred => s.regions.iter().map(|r| Some(r.colour)).collect(),
        RegionStyle::Material => (0..n).map(material).collect(),
        RegionStyle::Palette(palette) => {
            // Greedy colouring: the first palette colour no coloured neighbour has; when every
            // colour is taken, the one fewest neighbours have. Regions whose colours are keyed to
            // what persists (threshold's BySurface, ByPatch) go in key order, each starting from
            // a colour its key picks, so a region keeps its colour from frame to frame while its
            // neighbours do not claim it; the others go largest first, from the first colour.
            let keyed = s.regions.iter().any(|r| r.key.is_some());
            let mut order: Vec<usize> = (0..n).collect();
            if keyed {
                order.sort_by_key(|&r| (s.regions[r].key.is_none(), s.regions[r].key, r));
            } else {
                order.sort_by(|&a, &b| s.regions[b].area.total_cmp(&s.regions[a].area).then(a.cmp(&b)));
            }
            let len = palette.len().max(1);
            let mut chosen: Vec<Option<usize>> = vec![None; n];
            for r in order {
                let mut count = vec![0usize; palette.len()];
                for &nb in &s.map.regions[r].neighbours {
                    if let Some(c) = chosen.get(nb as usize).copied().flatten() {
                        count[c] += 1;
                    }
                }
                let start = s.regions[r].key.map_or(0, |k| (SplitMix64(u64::from(k)).next_u64() % len as u64) as usize);
                let pick = (0..palette.len()).map(|i| (start + i) % len).min_by_key(|&c| count[c]).unwrap_or(0);
                chosen[r] = Some(pick);
            }
            chosen.into_iter().map(|c| c.map(|c| palette[c])).collect()
        }
        RegionStyle::Shaded { base: b, lights, ambient } => (0..n).map(|r| lit(r, b, lights, *ambient, None)).collect(),
        RegionStyle::Toon { base: b, lights, ambient, bands } => {
            (0..n).map(|r| lit(r, b, lights, *ambient, Some(*bands))).collect()
        }
    }
}

fn rgba(c: [u8; 3], opacity: f64) -> [u8; 4] {
    [c[0], c[1], c[2], (opacity.clamp(0.0, 1.0) * 255.0).round() as u8]
}

/// The displaced curve lines of `s`'s map after the geometric modifiers.
pub fn displaced_curves(s: &Simplified, p: &StyleParams) -> Vec<CurveLine> {
    displaced_curves_on(s, p, None).0
}

/// Per curve, its points' anchors on `surface` (`None` for a curve with no line near, whose
/// noise stays on the screen).
type Anchors = Vec<Option<Vec<DVec3>>>;

/// Where points with `anchors` (one each, or none) read noise in `space`.
fn noise_at<'a>(space: NoiseSpace, surface: Option<&'a Surface>, anchors: Option<&'a [DVec3]>) -> NoiseAt<'a> {
    match (space, surface, anchors) {
        (NoiseSpace::Surface, Some(surface), Some(anchors)) => NoiseAt::Surface { anchors, surface },
        _ => NoiseAt::Screen,
    }
}

/// [`displaced_curves`], with surface-space noise read on `surface`; also each curve's anchors
/// (taken on the undisplaced curves; empty without a surface).
pub fn displaced_curves_on(s: &Simplified, p: &StyleParams, surface: Option<&Surface>) -> (Vec<CurveLine>, Anchors) {
    let frame = (f64::from(s.map.width), f64::from(s.map.height));
    let mut lines = curve_lines(&s.map, p.spacing);
    let anchors: Anchors = match surface {
        Some(surface) if p.uses_surface() => lines.iter().map(|l| surface.anchors(&l.points)).collect(),
        _ => Vec::new(),
    };
    for m in &p.strokes {
        match *m {
            StrokeModifier::Smooth { radius } => {
                for l in &mut lines {
                    l.points = smooth(&l.points, l.closed, radius, p.spacing);
                }
            }
            StrokeModifier::Wobble { amplitude, wavelength, seed, space } => {
                let field = NoiseField::new(seed, wavelength);
                for (c, l) in lines.iter_mut().enumerate() {
                    let at = noise_at(space, surface, anchors.get(c).and_then(Option::as_deref));
                    l.points = wobble_at(l, &field, at, amplitude, frame);
                }
            }
            _ => {}
        }
    }
    (lines, anchors)
}

/// The stroke shape a stack describes beyond geometry.
struct StrokeLook {
    width: f64,
    taper: Option<(f64, f64)>,
    sketchy: Option<(u32, f64, f64, u64, NoiseSpace)>,
    colour: [u8; 3],
    opacity: f64,
}

fn look(p: &StyleParams) -> StrokeLook {
    let mut look = StrokeLook { width: 1.0, taper: None, sketchy: None, colour: [0, 0, 0], opacity: 1.0 };
    for m in &p.strokes {
        match *m {
            StrokeModifier::Width(w) => look.width *= w,
            StrokeModifier::Taper { length, min } => look.taper = Some((length, min)),
            StrokeModifier::Sketchy { passes, jitter, overshoot, seed, space } => {
                look.sketchy = Some((passes, jitter, overshoot, seed, space))
            }
            StrokeModifier::Colour(c) => look.colour = c,
            StrokeModifier::Opacity(a) => look.opacity = a,
            StrokeModifier::Smooth { .. } | StrokeModifier::Wobble { .. } => {}
        }
    }
    look
}

/// A chain's points from the displaced curves.
fn chain_points(chain: &Chain, lines: &[CurveLine]) -> Vec<DVec2> {
    let mut out: Vec<DVec2> = Vec::new();
    for step in &chain.steps {
        append_joined(&mut out, &lines[step.curve as usize].points, step.reversed);
    }
    if chain.closed && out.len() > 2 && out.first() == out.last() {
        out.pop();
    }
    out
}

fn widths(points: &[DVec2], closed: bool, look: &StrokeLook) -> Vec<f32> {
    let n = points.len();
    let mut along = vec![0.0f64; n];
    for i in 1..n {
        along[i] = along[i - 1] + points[i].distance(points[i - 1]);
    }
    let total = along.last().copied().unwrap_or(0.0);
    (0..n)
        .map(|i| {
            let f = match look.taper {
                Some((length, min)) if !closed && length > 0.0 => {
                    let t = (along[i].min(total - along[i]) / length).clamp(0.0, 1.0);
                    min + (1.0 - min) * (t * (2.0 - t))
                }
                _ => 1.0,
            };
            (look.width * f) as f32
        })
        .collect()
}

/// An extra sketchy pass of a stroke: jittered along its normal (the noise read where `at`
/// says), run past its ends.
fn sketch_pass(
    points: &[DVec2],
    closed: bool,
    pass: u32,
    jitter: f64,
    overshoot: f64,
    seed: u64,
    at: NoiseAt,
) -> Vec<DVec2> {
    let field = NoiseField::new(seed.wrapping_add(u64::from(pass).wrapping_mul(0x51_7CC1_B727_220A)), 30.0);
    let normal = normals(points, closed);
    let mut out: Vec<DVec2> = points
        .iter()
        .zip(&normal)
        .enumerate()
        .map(|(i, (&p, &n))| p + n * (at.field(&field, i, p).x * jitter))
        .collect();
    if !closed && out.len() >= 2 && overshoot > 0.0 {
        let n = out.len();
        let d0 = (out[0] - out[1]).normalize_or_zero();
        let d1 = (out[n - 1] - out[n - 2]).normalize_or_zero();
        let (a, b) = (out[0] + d0 * overshoot, out[n - 1] + d1 * overshoot);
        out.insert(0, a);
        out.push(b);
    }
    out
}

/// Stylizes `s`: strokes from its kept curves, chained; fills from its regions, bounded by the
/// same displaced curves. With `fills_from`, the fills are that drawing's regions instead, on its
/// own undisplaced geometry (the naive comparison of paper figure 8b).
pub fn stylize(s: &Simplified, p: &StyleParams, fills_from: Option<&Simplified>) -> Styled {
    stylize_on(s, p, fills_from, None)
}

/// [`stylize`], with the noise of `space: Surface` modifiers read on `surface` (without one it
/// stays on the screen).
pub fn stylize_on(
    s: &Simplified,
    p: &StyleParams,
    fills_from: Option<&Simplified>,
    surface: Option<&Surface>,
) -> Styled {
    let (lines, anchors) = displaced_curves_on(s, p, surface);
    let look = look(p);
    let mut strokes = Vec::new();
    for chain in chain(&s.map, p.chain_angle) {
        let points = chain_points(&chain, &lines);
        if points.len() < 2 {
            continue;
        }
        // For sketchy passes on the surface, the chain's anchors, joined as its points are (when
        // every curve of it has some).
        let chain_anchors: Option<Vec<DVec3>> = match look.sketchy {
            Some((.., NoiseSpace::Surface)) => chain
                .steps
                .iter()
                .try_fold(Vec::new(), |mut out, step| {
                    append_joined(&mut out, anchors.get(step.curve as usize)?.as_ref()?, step.reversed);
                    Some(out)
                })
                .map(|mut a| {
                    a.truncate(points.len());
                    a
                })
                .filter(|a| a.len() == points.len()),
            _ => None,
        };
        let curves: Vec<u32> = chain.steps.iter().map(|st| st.curve).collect();
        let colour = rgba(look.colour, look.opacity);
        let passes = look.sketchy.map_or(1, |k| k.0);
        for pass in 0..passes {
            let pts = match (pass, look.sketchy) {
                (0, _) | (_, None) => points.clone(),
                (_, Some((_, jitter, overshoot, seed, space))) => {
                    let at = noise_at(space, surface, chain_anchors.as_deref());
                    sketch_pass(&points, chain.closed, pass, jitter, overshoot, seed, at)
                }
            };
            let w = widths(&pts, chain.closed, &look);
            strokes.push(Stroke { curves: curves.clone(), pass, points: pts, widths: w, closed: chain.closed, colour });
        }
    }
    let (source, fill_lines) = match fills_from {
        Some(f) => (f, curve_lines(&f.map, 0.0)),
        None => (s, lines),
    };
    let colours = region_colours(source, &p.regions);
    let rings = region_rings(&source.map);
    let fills = rings
        .iter()
        .enumerate()
        .filter_map(|(r, region_rings)| {
            let colour = colours[r]?;
            if source.regions[r].background && !p.fill_background {
                return None;
            }
            let rings: Vec<Vec<DVec2>> = region_rings
                .iter()
                .map(|ring| ring_points(ring, &fill_lines, &source.map))
                .filter(|ring| ring.len() >= 3)
                .collect();
            Some(Fill {
                region: r as u32,
                parts: source.regions[r].parts.clone(),
                colour: rgba(colour, p.fill_opacity),
                rings,
            })
        })
        .collect();
    Styled { width: s.map.width, height: s.map.height, paper: rgba(p.paper, 1.0), fills, strokes }
}
