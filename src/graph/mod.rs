//! Graph files: parsing ([`file`]), validation against a registry ([`validate`], each node's
//! own checks in `node_check`), and the validated [`Graph`] the evaluator runs ([`model`]).
//!
//! **Invariant:** a [`Graph`] is only ever built by [`load`] or [`validate::validate`], after
//! every check passed; the evaluator never re-checks ports, kinds or cycles.

pub mod edit;
pub mod file;
pub mod frames;
pub mod groups;
pub mod model;
mod node_check;
pub mod sequence;
pub mod validate;

pub use frames::{FrameRange, FrameTime};
pub use model::{Graph, Node, NodeInput, Override};
pub use node_check::{default_params, params_listing};
pub use sequence::{Sequence, load_sequence};
pub use validate::{load, load_text};
