//! `Value` and `ValueKind`: the closed set of values that travel along graph edges.
//!
//! A port declares the kinds it accepts; the engine checks every edge before any work starts.
//! Every value can describe itself as a small `summary` (the counts a report shows) and is
//! serde-serializable, which is what the disk cache and the `exec` stage rely on.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use serde_json::{Map, json};

use crate::{Buffers, Camera, Image, ImageData, LineKind, Lines, PlanarMap, Priorities, Scene, Simplified, Styled};

/// The type of a port or value.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum ValueKind {
    /// Triangle meshes in world space ([`Scene`]).
    Scene,
    /// A resolved camera ([`Camera`]).
    Camera,
    /// Depth, normal and object-id rasters ([`Buffers`]).
    Buffers,
    /// A picture ([`Image`]).
    Image,
    /// Visible feature lines as image-space polylines ([`Lines`]).
    Lines,
    /// Regions, curves and variables of a drawing ([`PlanarMap`]).
    PlanarMap,
    /// Optimized priorities and the objective's history ([`Priorities`]).
    Priorities,
    /// A thresholded drawing: kept curves and merged regions ([`Simplified`]).
    Simplified,
    /// A stylized drawing: fills and strokes as vectors ([`Styled`]).
    Styled,
    /// Free-form structured data (JSON), e.g. from a plugin.
    Data,
}

impl ValueKind {
    /// Every kind, for listings.
    pub const ALL: [ValueKind; 10] = [
        Self::Scene,
        Self::Camera,
        Self::Buffers,
        Self::Image,
        Self::Lines,
        Self::PlanarMap,
        Self::Priorities,
        Self::Simplified,
        Self::Styled,
        Self::Data,
    ];

    /// The kind's name as written in graph files and listings.
    pub fn name(self) -> &'static str {
        match self {
            Self::Scene => "Scene",
            Self::Camera => "Camera",
            Self::Buffers => "Buffers",
            Self::Image => "Image",
            Self::Lines => "Lines",
            Self::PlanarMap => "PlanarMap",
            Self::Priorities => "Priorities",
            Self::Simplified => "Simplified",
            Self::Styled => "Styled",
            Self::Data => "Data",
        }
    }

    /// Parses a kind name (as written by [`ValueKind::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }
}

impl std::fmt::Display for ValueKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A value on a graph edge. Cheap to clone: the payload is shared.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum Value {
    /// See [`ValueKind::Scene`].
    Scene(Arc<Scene>),
    /// See [`ValueKind::Camera`].
    Camera(Arc<Camera>),
    /// See [`ValueKind::Buffers`].
    Buffers(Arc<Buffers>),
    /// See [`ValueKind::Image`].
    Image(Arc<Image>),
    /// See [`ValueKind::Lines`].
    Lines(Arc<Lines>),
    /// See [`ValueKind::PlanarMap`].
    PlanarMap(Arc<PlanarMap>),
    /// See [`ValueKind::Priorities`].
    Priorities(Arc<Priorities>),
    /// See [`ValueKind::Simplified`].
    Simplified(Arc<Simplified>),
    /// See [`ValueKind::Styled`].
    Styled(Arc<Styled>),
    /// See [`ValueKind::Data`]. Serialized as JSON text, so non-self-describing formats
    /// (the disk cache's postcard) can carry it.
    Data(#[serde(with = "json_text")] Arc<serde_json::Value>),
}

mod json_text {
    use std::sync::Arc;

    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &Arc<serde_json::Value>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&v.to_string())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Arc<serde_json::Value>, D::Error> {
        let text = String::deserialize(d)?;
        serde_json::from_str(&text).map(Arc::new).map_err(serde::de::Error::custom)
    }
}

impl Value {
    /// This value's kind.
    pub fn kind(&self) -> ValueKind {
        match self {
            Self::Scene(_) => ValueKind::Scene,
            Self::Camera(_) => ValueKind::Camera,
            Self::Buffers(_) => ValueKind::Buffers,
            Self::Image(_) => ValueKind::Image,
            Self::Lines(_) => ValueKind::Lines,
            Self::PlanarMap(_) => ValueKind::PlanarMap,
            Self::Priorities(_) => ValueKind::Priorities,
            Self::Simplified(_) => ValueKind::Simplified,
            Self::Styled(_) => ValueKind::Styled,
            Self::Data(_) => ValueKind::Data,
        }
    }

    /// The counts a report shows for this value.
    pub fn summary(&self) -> Map<String, serde_json::Value> {
        let v = match self {
            Self::Scene(s) => json!({
                "objects": s.objects.len(),
                "triangles": s.triangle_count(),
                "vertices": s.vertex_count(),
                "cameras": s.cameras.len(),
            }),
            Self::Camera(c) => json!({
                "width": c.width,
                "height": c.height,
                "vfov_deg": c.vfov_deg,
            }),
            Self::Buffers(b) => {
                let covered = b.object.iter().filter(|&&o| o != 0).count();
                let mut objects: Vec<u32> = b.object.iter().copied().filter(|&o| o != 0).collect();
                objects.sort_unstable();
                objects.dedup();
                json!({
                    "width": b.width,
                    "height": b.height,
                    "coverage": round4(covered as f64 / (b.object.len().max(1)) as f64),
                    "visible_objects": objects.len(),
                })
            }
            Self::Image(i) => json!({ "width": i.width, "height": i.height, "channels": i.channels() }),
            Self::Lines(l) => {
                let mut m = json!({
                    "polylines": l.polylines.len(),
                    "vertices": l.vertex_count(),
                    "length_px": (l.length_px() * 10.0).round() / 10.0,
                });
                for kind in LineKind::ALL {
                    m[kind.name()] = json!(l.count(kind));
                }
                m
            }
            Self::PlanarMap(p) => {
                let mut m = json!({
                    "regions": p.regions.len(),
                    "curves": p.curves.len(),
                    "variables": p.variables.len(),
                    "islands": p.island_count(),
                    "background_regions": p.background_count(),
                    "interior_curves": p.interior_curve_count(),
                    "triangles": p.triangles.len(),
                    "snapped_ends": p.stats.snapped_ends,
                    "dangling_ends": p.stats.dangling_ends,
                    "z": p.z.len(),
                });
                if let Some(f) = &p.prefilter {
                    m["removed_short_interior_curves"] = json!(f.short_interior_curves);
                    m["removed_islands"] = json!(f.islands);
                    m["removed_island_curves"] = json!(f.island_curves);
                    m["removed_slivers"] = json!(f.slivers);
                    m["removed_sliver_curves"] = json!(f.sliver_curves);
                    m["curves_before"] = json!(f.curves_before);
                    m["regions_before"] = json!(f.regions_before);
                    m["passes"] = json!(f.passes);
                }
                m
            }
            Self::Priorities(p) => {
                let last = p.history.last().copied().unwrap_or_default();
                let mut m = json!({
                    "z": p.z.len(),
                    "rounds": last.round,
                    "zeros": last.zeros,
                    "ones": last.ones,
                    "below_tau": last.below_tau,
                    "total": significant4(last.total),
                    "region": significant4(last.region),
                    "perceptual": significant4(last.perceptual),
                    "density": significant4(last.density),
                });
                // Frames of a coherent shot: how many priorities took their keyframes' decision.
                if !p.prior.is_empty() {
                    m["with_prior"] = json!(p.prior.iter().filter(|z| !z.is_nan()).count());
                }
                m
            }
            Self::Simplified(s) => {
                let mut m = json!({
                    "regions": s.map.regions.len(),
                    "curves": s.map.curves.len(),
                    "kept_original_curves": s.kept_curves.len(),
                    "original_regions": s.original_regions,
                    "original_curves": s.original_curves,
                    "background_regions": s.map.background_count(),
                    "tau": (f64::from(s.tau) * 1e6).round() / 1e6,
                });
                // Only when the silhouette rule changed something, as the prefilter's counts
                // appear only on a prefiltered map.
                if s.restored_outlines > 0 {
                    m["restored_outlines"] = json!(s.restored_outlines);
                    m["restored_outline_curves"] = json!(s.restored_outline_curves);
                }
                m
            }
            Self::Styled(s) => json!({
                "width": s.width,
                "height": s.height,
                "fills": s.fills.len(),
                "fill_rings": s.fills.iter().map(|f| f.rings.len()).sum::<usize>(),
                "strokes": s.strokes.len(),
                "passes": s.strokes.iter().map(|k| k.pass + 1).max().unwrap_or(0),
                "chained_curves": s.strokes.iter().filter(|k| k.pass == 0).map(|k| k.curves.len()).sum::<usize>(),
                "points": s.points(),
            }),
            Self::Data(d) => match d.as_ref() {
                serde_json::Value::Object(m) => json!({ "keys": m.len() }),
                serde_json::Value::Array(a) => json!({ "items": a.len() }),
                _ => json!({}),
            },
        };
        match v {
            serde_json::Value::Object(m) => m,
            _ => Map::new(),
        }
    }

    /// Wraps an image.
    pub fn image(width: u32, height: u32, data: ImageData) -> Self {
        Self::Image(Arc::new(Image { width, height, data }))
    }
}

/// `x` to 4 significant digits (the terms of the objective span many decades).
fn significant4(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(3 - x.abs().log10().floor() as i32);
    (x * scale).round() / scale
}

fn round4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

/// A value type that travels on graph edges as one [`Value`] variant.
pub trait Carried: Sized {
    /// Its kind.
    const KIND: ValueKind;
    /// The value inside `v`, if `v` carries this type.
    fn carried(v: &Value) -> Option<&Arc<Self>>;
}

macro_rules! carried {
    ($($variant:ident => $fn:ident,)*) => {
        impl Value {
            $(
                #[doc = concat!("The [`", stringify!($variant), "`] inside, if this is one.")]
                pub fn $fn(&self) -> Option<&Arc<$variant>> {
                    <$variant as Carried>::carried(self)
                }
            )*
        }
        $(
            impl Carried for $variant {
                const KIND: ValueKind = ValueKind::$variant;
                fn carried(v: &Value) -> Option<&Arc<Self>> {
                    if let Value::$variant(x) = v { Some(x) } else { None }
                }
            }
        )*
    };
}

carried! {
    Scene => as_scene,
    Camera => as_camera,
    Buffers => as_buffers,
    Image => as_image,
    Lines => as_lines,
    PlanarMap => as_planar_map,
    Priorities => as_priorities,
    Simplified => as_simplified,
    Styled => as_styled,
}

impl Value {
    /// The data inside, if this is one.
    pub fn as_data(&self) -> Option<&Arc<serde_json::Value>> {
        if let Self::Data(d) = self { Some(d) } else { None }
    }
}
