//! glTF animation sampling for `load_mesh`: which animation plays ([`AnimationRef`]), what
//! happens past its end ([`AfterEnd`]), and the [`Pose`] of every node at a time, the local
//! translation, rotation and scale and the morph weights its channels give.
//!
//! Owns the keyframes: every channel's input (times) and output (values) accessors are checked
//! before use (component types and element shapes the glTF 2.0 spec allows, counts that agree
//! with the interpolation and the number of morph targets, finite values, times that never go
//! back), decoded with the loader's bounds-checked reader, and sampled with STEP, LINEAR
//! (rotations by shortest-path slerp) or CUBICSPLINE (Hermite with tangents scaled by the
//! keyframe interval; rotations normalised afterwards). A time before a channel's first key
//! holds its first value; after its last key, its last value.
//!
//! gltf's own `Reader::read_outputs` is not used: it reaches `unreachable!()` on a rotation or
//! weights accessor of a component type the spec forbids, and its iterators underflow on a
//! zero count. Structure (channels, targets, samplers, [`Interpolation`]) comes from
//! `gltf::animation`; the bytes come from [`crate::gltf_load`]'s checked ranges.
//!
//! Vertex deformation by a pose (skins, morph targets) is in [`crate::deform`].

use std::fmt;
use std::path::Path;

use glam::{DMat4, DQuat, DVec3};
use gltf::accessor::{DataType, Dimensions};
use gltf::animation::{Interpolation, Property};
use regionink_core::StageError;
use serde::{Deserialize, Serialize};

use crate::gltf_load::{Limits, check_viewless, read_rows};

/// Which of a file's animations to play: by name (`"Walk"`) or by index (`1`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum AnimationRef {
    /// The animation at this index of the file's `animations` list.
    Index(usize),
    /// The first animation of this name.
    Name(String),
}

impl fmt::Display for AnimationRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AnimationRef::Index(i) => write!(f, "{i}"),
            AnimationRef::Name(n) => write!(f, "`{n}`"),
        }
    }
}

impl Serialize for AnimationRef {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            AnimationRef::Index(i) => s.serialize_u64(*i as u64),
            AnimationRef::Name(n) => s.serialize_str(n),
        }
    }
}

impl<'de> Deserialize<'de> for AnimationRef {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = AnimationRef;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an animation name (a string) or index (an integer, 0 or more)")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<AnimationRef, E> {
                Ok(AnimationRef::Name(v.to_string()))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<AnimationRef, E> {
                usize::try_from(v).map(AnimationRef::Index).map_err(|_| E::custom("animation index too large"))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<AnimationRef, E> {
                u64::try_from(v)
                    .map_err(|_| E::custom(format!("animation index {v} is negative; indices count from 0")))
                    .and_then(|v| self.visit_u64(v))
            }
        }
        d.deserialize_any(V)
    }
}

/// What a looping or held animation does once the time passes its last keyframe.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AfterEnd {
    /// Start again: the time wraps back to the animation's first keyframe, so a walk cycle
    /// keeps walking over any frame range (the default).
    #[default]
    Loop,
    /// Hold the last pose.
    Hold,
}

/// An animation to sample, the time to sample it at (seconds, the frame's time) and what its
/// end does.
#[derive(Clone, Debug, PartialEq)]
pub struct Playback {
    /// The animation.
    pub animation: AnimationRef,
    /// Past the last keyframe.
    pub after_end: AfterEnd,
    /// Seconds from frame 0.
    pub time: f64,
}

/// `q` scaled to unit length, or `None` for a zero (or non-finite) quaternion.
fn unit(q: DQuat) -> Option<DQuat> {
    let len = q.length();
    (len.is_finite() && len > 0.0).then(|| q * (1.0 / len))
}

/// A node's local transform as translation, rotation, scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Trs {
    pub translation: DVec3,
    pub rotation: DQuat,
    pub scale: DVec3,
}

impl Trs {
    fn of(node: &gltf::Node) -> Self {
        let (t, r, s) = node.transform().decomposed();
        let v = |a: [f32; 3]| DVec3::new(a[0].into(), a[1].into(), a[2].into());
        let rotation = DQuat::from_xyzw(r[0].into(), r[1].into(), r[2].into(), r[3].into());
        Self { translation: v(t), rotation: unit(rotation).unwrap_or(DQuat::IDENTITY), scale: v(s) }
    }

    pub fn matrix(&self) -> DMat4 {
        DMat4::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }
}

/// Every node's animated state at one time: `None` where no channel of the animation targets it.
#[derive(Clone, Debug, Default)]
pub(crate) struct Pose {
    /// Per node index: the local transform, when a channel moves it.
    pub trs: Vec<Option<Trs>>,
    /// Per node index: the morph weights, when a `weights` channel animates them.
    pub weights: Vec<Option<Vec<f64>>>,
}

impl Pose {
    /// The local matrix of `node` in this pose: its animated TRS, else its own transform.
    pub fn local(&self, node: &gltf::Node) -> DMat4 {
        match self.trs.get(node.index()).copied().flatten() {
            Some(trs) => trs.matrix(),
            None => DMat4::from_cols_array_2d(&node.transform().matrix().map(|c| c.map(f64::from))),
        }
    }
}

/// The animations of a document as `0 `Survey`, 1 `Walk`` (unnamed ones as `2 (unnamed)`).
fn list(doc: &gltf::Document) -> String {
    let names: Vec<String> = doc
        .animations()
        .map(|a| match a.name() {
            Some(n) => format!("{} `{n}`", a.index()),
            None => format!("{} (unnamed)", a.index()),
        })
        .collect();
    names.join(", ")
}

/// The animation `which` of `doc`; an unknown name or index is an error on the `animation`
/// parameter listing the file's animations.
pub(crate) fn pick<'a>(
    path: &Path,
    doc: &'a gltf::Document,
    which: &AnimationRef,
) -> Result<gltf::Animation<'a>, StageError> {
    let found = match which {
        AnimationRef::Index(i) => doc.animations().nth(*i),
        AnimationRef::Name(n) => doc.animations().find(|a| a.name() == Some(n.as_str())),
    };
    let animation = found.ok_or_else(|| {
        let what = match which {
            AnimationRef::Index(_) => "no animation at index",
            AnimationRef::Name(_) => "no animation named",
        };
        let has = match doc.animations().count() {
            0 => "the file has no animations".to_string(),
            n => format!("the file's {n} animation(s): {}", list(doc)),
        };
        StageError::param("animation", format!("{}: {what} {which}; {has}", path.display()))
    })?;
    check_targets(path, doc, &animation)?;
    Ok(animation)
}

/// Checks that every channel of `animation` targets a node that exists, by a property glTF
/// defines: gltf's validation leaves channel targets unchecked, and its `Target::node` and
/// `Target::property` unwrap them (found by `tests/fuzz_load.rs`).
fn check_targets(path: &Path, doc: &gltf::Document, animation: &gltf::Animation) -> Result<(), StageError> {
    let nodes = doc.nodes().count();
    let Some(json) = doc.as_json().animations.get(animation.index()) else { return Ok(()) };
    for (i, channel) in json.channels.iter().enumerate() {
        let node = channel.target.node.value();
        let what = format!("animation {} channel {i}", animation.index());
        if node >= nodes {
            return Err(StageError::file(
                path,
                format!("{what} targets node {node}, but the file has {nodes} node(s)"),
            ));
        }
        if !matches!(channel.target.path, gltf::json::validation::Checked::Valid(_)) {
            return Err(StageError::file(
                path,
                format!("{what} animates an unknown property (not translation, rotation, scale or weights)"),
            ));
        }
    }
    Ok(())
}

/// One channel's keyframes, decoded and checked.
struct Keys {
    times: Vec<f64>,
    /// `width` numbers per element; CUBICSPLINE stores three elements per key (in-tangent,
    /// value, out-tangent).
    values: Vec<f64>,
    width: usize,
    interpolation: Interpolation,
    rotation: bool,
}

impl Keys {
    /// Element `e` (not key: for CUBICSPLINE key k's value is element 3k + 1).
    fn element(&self, e: usize) -> &[f64] {
        &self.values[e * self.width..(e + 1) * self.width]
    }

    /// The value of key `k`.
    fn value(&self, k: usize) -> &[f64] {
        match self.interpolation {
            Interpolation::CubicSpline => self.element(3 * k + 1),
            _ => self.element(k),
        }
    }

    /// The channel at time `t` into `out` (`width` numbers).
    fn sample(&self, t: f64, out: &mut [f64]) {
        let n = self.times.len();
        // First key later than t: before it, the interval [k, k + 1] holding t.
        let next = self.times.partition_point(|&x| x <= t);
        if next == 0 || next == n {
            out.copy_from_slice(self.value(if next == 0 { 0 } else { n - 1 }));
            return;
        }
        let k = next - 1;
        let dt = self.times[next] - self.times[k];
        let s = (t - self.times[k]) / dt;
        match self.interpolation {
            Interpolation::Step => out.copy_from_slice(self.value(k)),
            Interpolation::Linear if self.rotation => {
                let q = |v: &[f64]| DQuat::from_xyzw(v[0], v[1], v[2], v[3]);
                let r = q(self.value(k)).slerp(q(self.value(next)), s);
                out.copy_from_slice(&r.to_array());
            }
            Interpolation::Linear => {
                let (a, b) = (self.value(k), self.value(next));
                for (o, (a, b)) in out.iter_mut().zip(a.iter().zip(b)) {
                    *o = a + (b - a) * s;
                }
            }
            Interpolation::CubicSpline => {
                let (s2, s3) = (s * s, s * s * s);
                let (h00, h10, h01, h11) =
                    (2.0 * s3 - 3.0 * s2 + 1.0, s3 - 2.0 * s2 + s, -2.0 * s3 + 3.0 * s2, s3 - s2);
                let (v0, b0) = (self.element(3 * k + 1), self.element(3 * k + 2));
                let (a1, v1) = (self.element(3 * next), self.element(3 * next + 1));
                for (i, o) in out.iter_mut().enumerate() {
                    *o = h00 * v0[i] + h10 * dt * b0[i] + h01 * v1[i] + h11 * dt * a1[i];
                }
            }
        }
    }
}

/// The number of morph targets of `node`'s mesh (that of its first primitive), if it has a mesh.
pub(crate) fn target_count(node: &gltf::Node) -> Option<usize> {
    node.mesh().map(|m| m.primitives().next().map_or(0, |p| p.morph_targets().len()))
}

fn check_accessor(
    path: &Path,
    what: &str,
    accessor: &gltf::Accessor,
    dims: Dimensions,
    normalized_ints: bool,
) -> Result<(), StageError> {
    let t = accessor.data_type();
    let ok_type = t == DataType::F32
        || (normalized_ints
            && accessor.normalized()
            && matches!(t, DataType::I8 | DataType::U8 | DataType::I16 | DataType::U16));
    if accessor.dimensions() != dims || !ok_type {
        let allowed = if normalized_ints { "float or normalized 8/16-bit integers" } else { "float" };
        return Err(StageError::file(
            path,
            format!(
                "accessor {} ({what}) is {:?} of {:?}{}; expected {dims:?} of {allowed}",
                accessor.index(),
                accessor.dimensions(),
                t,
                if accessor.normalized() { " (normalized)" } else { "" }
            ),
        ));
    }
    Ok(())
}

/// Reads and checks the keyframes of `channel`.
fn read_keys(
    path: &Path,
    buffers: &[Vec<u8>],
    limits: Limits,
    channel: &gltf::animation::Channel,
) -> Result<Keys, StageError> {
    let anim = channel.animation().index();
    let what = format!("animation {anim} channel {}", channel.index());
    let err = |m: String| StageError::file(path, format!("{what}: {m}"));
    let sampler = channel.sampler();
    let input = sampler.input();
    let output = sampler.output();
    let interpolation = sampler.interpolation();
    let node = channel.target().node();
    let property = channel.target().property();

    check_accessor(path, &format!("times of {what}"), &input, Dimensions::Scalar, false)?;
    check_viewless(path, &input, &format!("times of {what}"), limits.viewless)?;
    let times: Vec<f64> = read_rows::<1>(path, &input, buffers)?.into_iter().map(|r| r[0]).collect();
    if times.is_empty() {
        return Err(err(format!("its times (accessor {}) have no keyframe", input.index())));
    }
    if let Some(i) = times.iter().position(|t| !t.is_finite()) {
        return Err(err(format!("keyframe time {i} is {} (accessor {})", times[i], input.index())));
    }
    if let Some(i) = times.windows(2).position(|w| w[1] < w[0]) {
        return Err(err(format!(
            "keyframe times go back: time {} is {} after {} (accessor {}); they must increase",
            i + 1,
            times[i + 1],
            times[i],
            input.index()
        )));
    }

    let out_what = format!("values of {what}");
    let (width, rotation) = match property {
        Property::Translation | Property::Scale => {
            check_accessor(path, &out_what, &output, Dimensions::Vec3, false)?;
            (3, false)
        }
        Property::Rotation => {
            check_accessor(path, &out_what, &output, Dimensions::Vec4, true)?;
            (4, true)
        }
        Property::MorphTargetWeights => {
            let targets = target_count(&node).ok_or_else(|| {
                err(format!("it animates the morph weights of node {}, which has no mesh", node.index()))
            })?;
            if targets == 0 {
                return Err(err(format!(
                    "it animates the morph weights of node {}, whose mesh has no morph targets",
                    node.index()
                )));
            }
            check_accessor(path, &out_what, &output, Dimensions::Scalar, true)?;
            (targets, false)
        }
    };
    check_viewless(path, &output, &out_what, limits.viewless)?;
    let per_key = if interpolation == Interpolation::CubicSpline { 3 } else { 1 };
    let weights = property == Property::MorphTargetWeights;
    // Weights are scalars, `width` of them (one per target) per element.
    let rows_per_element = if weights { width } else { 1 };
    let expected =
        times.len().checked_mul(per_key * rows_per_element).ok_or_else(|| err("keyframe count overflows".into()))?;
    if output.count() != expected {
        let shape = match (per_key, rows_per_element) {
            (1, 1) => String::new(),
            (3, 1) => " x 3 (in-tangent, value, out-tangent)".into(),
            (1, w) => format!(" x {w} morph targets"),
            (_, w) => format!(" x 3 (in-tangent, value, out-tangent) x {w} morph targets"),
        };
        return Err(err(format!(
            "{:?} needs {} values ({} keyframe(s){shape}) but accessor {} has {}",
            interpolation,
            expected,
            times.len(),
            output.index(),
            output.count()
        )));
    }
    let values: Vec<f64> = if rotation {
        read_rows::<4>(path, &output, buffers)?.into_iter().flatten().collect()
    } else if weights {
        read_rows::<1>(path, &output, buffers)?.into_iter().map(|r| r[0]).collect()
    } else {
        read_rows::<3>(path, &output, buffers)?.into_iter().flatten().collect()
    };
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(err(format!("value {} of accessor {} is {}", i / width, output.index(), values[i])));
    }
    let mut keys = Keys { times, values, width, interpolation, rotation };
    if rotation && interpolation != Interpolation::CubicSpline {
        for e in 0..keys.times.len() {
            let v = &mut keys.values[4 * e..4 * e + 4];
            let q = unit(DQuat::from_xyzw(v[0], v[1], v[2], v[3])).ok_or_else(|| {
                err(format!("rotation keyframe {e} (accessor {}) is a zero quaternion", output.index()))
            })?;
            v.copy_from_slice(&q.to_array());
        }
    }
    Ok(keys)
}

/// The animation's time at the frame's `time`: as it is, or wrapped into its keyframe span
/// `[start, end]` once past `end` when looping.
fn animation_time(time: f64, start: f64, end: f64, after_end: AfterEnd) -> f64 {
    match after_end {
        AfterEnd::Loop if time > end && end > start => start + (time - start).rem_euclid(end - start),
        _ => time,
    }
}

/// The pose of every node of `doc` under `animation` at `playback`'s time.
pub(crate) fn sample(
    path: &Path,
    doc: &gltf::Document,
    buffers: &[Vec<u8>],
    limits: Limits,
    animation: &gltf::Animation,
    playback: &Playback,
) -> Result<Pose, StageError> {
    let node_count = doc.nodes().count();
    let channels: Vec<(gltf::animation::Channel, Keys)> =
        animation.channels().map(|c| read_keys(path, buffers, limits, &c).map(|k| (c, k))).collect::<Result<_, _>>()?;
    let start = channels.iter().map(|(_, k)| k.times[0]).fold(f64::INFINITY, f64::min);
    let end = channels.iter().map(|(_, k)| k.times[k.times.len() - 1]).fold(f64::NEG_INFINITY, f64::max);
    let t = animation_time(playback.time, start, end, playback.after_end);

    let mut pose = Pose { trs: vec![None; node_count], weights: vec![None; node_count] };
    for (channel, keys) in &channels {
        let node = channel.target().node();
        let mut v = vec![0.0; keys.width];
        keys.sample(t, &mut v);
        let n = node.index();
        if channel.target().property() == Property::MorphTargetWeights {
            pose.weights[n] = Some(v);
            continue;
        }
        let trs = pose.trs[n].get_or_insert_with(|| Trs::of(&node));
        match channel.target().property() {
            Property::Translation => trs.translation = DVec3::new(v[0], v[1], v[2]),
            Property::Scale => trs.scale = DVec3::new(v[0], v[1], v[2]),
            _ => {
                trs.rotation = unit(DQuat::from_xyzw(v[0], v[1], v[2], v[3])).ok_or_else(|| {
                    StageError::file(
                        path,
                        format!(
                            "animation {} channel {}: the rotation of node {n} at {t} s is a zero quaternion",
                            animation.index(),
                            channel.index()
                        ),
                    )
                })?;
            }
        }
    }
    Ok(pose)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(times: &[f64], values: &[f64], width: usize, interpolation: Interpolation) -> Keys {
        Keys { times: times.to_vec(), values: values.to_vec(), width, interpolation, rotation: false }
    }

    fn at(k: &Keys, t: f64) -> Vec<f64> {
        let mut out = vec![0.0; k.width];
        k.sample(t, &mut out);
        out
    }

    #[test]
    fn linear_step_and_the_ends() {
        let k = keys(&[1.0, 2.0, 4.0], &[0.0, 10.0, 30.0], 1, Interpolation::Linear);
        assert_eq!(at(&k, 0.0), [0.0]);
        assert_eq!(at(&k, 1.5), [5.0]);
        assert_eq!(at(&k, 3.0), [20.0]);
        assert_eq!(at(&k, 9.0), [30.0]);
        let k = keys(&[1.0, 2.0, 4.0], &[0.0, 10.0, 30.0], 1, Interpolation::Step);
        assert_eq!(at(&k, 1.999), [0.0]);
        assert_eq!(at(&k, 2.0), [10.0]);
    }

    #[test]
    fn equal_times_do_not_divide_by_zero() {
        let k = keys(&[0.0, 1.0, 1.0, 2.0], &[0.0, 1.0, 5.0, 6.0], 1, Interpolation::Linear);
        assert_eq!(at(&k, 1.0), [5.0]);
        assert_eq!(at(&k, 0.5), [0.5]);
    }

    #[test]
    fn loop_wraps_past_the_end_only() {
        assert_eq!(animation_time(0.5, 0.0, 2.0, AfterEnd::Loop), 0.5);
        assert_eq!(animation_time(2.0, 0.0, 2.0, AfterEnd::Loop), 2.0);
        assert_eq!(animation_time(2.5, 0.0, 2.0, AfterEnd::Loop), 0.5);
        assert_eq!(animation_time(5.0, 1.0, 2.0, AfterEnd::Loop), 1.0);
        assert_eq!(animation_time(5.0, 0.0, 2.0, AfterEnd::Hold), 5.0);
        assert_eq!(animation_time(-1.0, 0.0, 2.0, AfterEnd::Loop), -1.0);
        assert_eq!(animation_time(3.0, 1.0, 1.0, AfterEnd::Loop), 3.0);
    }

    #[test]
    fn animation_ref_parses_from_names_and_indices() {
        let p = |s: &str| ron::from_str::<AnimationRef>(s);
        assert_eq!(p("\"Walk\"").unwrap(), AnimationRef::Name("Walk".into()));
        assert_eq!(p("2").unwrap(), AnimationRef::Index(2));
        assert!(p("-1").unwrap_err().to_string().contains("negative"));
        assert!(p("1.5").is_err());
        assert_eq!(ron::to_string(&AnimationRef::Index(3)).unwrap(), "3");
        assert_eq!(ron::to_string(&AnimationRef::Name("Run".into())).unwrap(), "\"Run\"");
    }
}
