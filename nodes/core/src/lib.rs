//! The stage contract and the value types of regionink.
//!
//! This crate owns what every other crate agrees on:
//! - [`Stage`]: the one trait a pipeline stage implements (ports, parameters, `run`), and
//!   [`Registry`], where stage crates register their stages.
//! - [`Value`] and [`ValueKind`]: the closed set of values that travel along graph edges
//!   (scenes, cameras, buffers, images, lines, planar maps, priorities, simplified drawings,
//!   structured data).
//! - [`rng::SplitMix64`], the one seeded generator, and [`union_find::UnionFind`], the one
//!   union-find, shared by the stage crates; [`frame::clip_to_frame`], the one segment clipper.
//! - [`Context`]: what a running stage may touch of the world — files it reads and writes
//!   (recorded, so the engine can key caches on their content and watch them), progress,
//!   cancellation and warnings.
//!
//! **Invariant:** a stage does no file I/O except through its [`Context`]; that is what makes
//! content-keyed caching and hot reload correct.
//!
//! **Invariant:** nothing here knows about graph files, caching or the CLI; the engine in the
//! `regionink` crate depends on this crate, never the reverse.

pub mod camera;
pub mod context;
pub mod error;
pub mod frame;
pub mod image;
pub mod lines;
pub mod material;
pub mod planar;
pub mod pod;
pub mod registry;
pub mod rng;
pub mod scene;
pub mod simplify;
pub mod stage;
pub mod styled;
pub mod time;
pub mod union_find;
pub mod value;

pub mod buffers;

pub use buffers::{Buffers, NO_TRIANGLE};
pub use camera::Camera;
pub use context::{Context, FileRecord, ProgressSink, Records, RunInputs, WriteScope};
pub use error::StageError;
pub use image::{Image, ImageData};
pub use lines::{LineKind, LineVertex, Lines, MeshEdge, Polyline};
pub use material::{Filter, Material, Sampler, Texture, TextureRef, UvTransform, Wrap};
pub use planar::PlanarMap;
pub use regionink_derive::Params;
pub use registry::Registry;
pub use scene::{MeshObject, Scene, SceneCamera};
pub use simplify::{Priorities, PriorityIndex, RoundRecord, Simplified, SimplifiedRegion};
pub use stage::{DynStage, Effects, Inputs, Outputs, ParamDoc, ParamIssue, ParamTable, PortSpec, Stage, WrittenFile};
pub use styled::{Fill, Stroke, Styled};
pub use time::{FrameTime, Keyframe, bracketing_keyframes, chained_keyframes};
pub use value::{Value, ValueKind};

/// The version of the value types' serialized layout. It is part of every cache key, so a
/// build whose `Value` layout changed never decodes an older build's cache records: bump it
/// whenever a value type in this crate changes shape.
pub const VALUE_SCHEMA: u32 = 11;

/// A 32-byte content hash (blake3), used for cache keys and file contents.
pub type Hash = [u8; 32];

/// Hashes bytes with blake3.
pub fn hash_bytes(bytes: &[u8]) -> Hash {
    *blake3::hash(bytes).as_bytes()
}

/// Lower-case hex of a hash, as used in cache file names and reports.
pub fn hex(hash: &Hash) -> String {
    blake3::Hash::from_bytes(*hash).to_hex().to_string()
}
