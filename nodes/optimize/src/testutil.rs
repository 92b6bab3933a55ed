//! Small random drawings for the tests (shared with other crates' tests in
//! `regionink_planar::synthetic`).

pub use regionink_planar::synthetic::{fake_buffers, random_map};
