//! Where in a sequence a stage runs: [`FrameTime`], the frame and the rate its time counts at.
//! A stage that samples an animation reads it from its [`crate::Context`] and says so with
//! [`crate::Stage::reads_time`], which puts the time in its cache key.

use serde::{Deserialize, Serialize};

/// Frames per second when the graph does not say.
pub const DEFAULT_FPS: f64 = 24.0;

/// One frame of a sequence and the rate its time is counted at.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameTime {
    /// The frame number.
    pub frame: i64,
    /// Frames per second.
    pub fps: f64,
}

impl FrameTime {
    /// Frame `frame` at `fps`.
    pub fn new(frame: i64, fps: f64) -> Self {
        Self { frame, fps }
    }

    /// Seconds from frame 0.
    pub fn time(&self) -> f64 {
        self.frame as f64 / self.fps
    }
}

impl Default for FrameTime {
    fn default() -> Self {
        Self { frame: 0, fps: DEFAULT_FPS }
    }
}
