//! Where in a sequence a stage runs: [`FrameTime`], the frame and the rate its time counts at.
//! A stage that samples an animation reads it from its [`crate::Context`] and says so with
//! [`crate::Stage::reads_time`], which puts the time in its cache key.

use serde::{Deserialize, Serialize};

use crate::stage::{Inputs, Outputs};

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

/// A node's inputs and outputs at another frame of the shot, which it reads to stay coherent with
/// it ([`crate::Stage::keyframes`]): the engine evaluates the node there first.
#[derive(Clone, Debug)]
pub struct Keyframe {
    /// The frame.
    pub frame: i64,
    /// The node's inputs at that frame, by port.
    pub inputs: Inputs,
    /// What the node gave at that frame, by port.
    pub outputs: Outputs,
    /// The node's cache key at that frame (it enters the key of every frame that reads it).
    pub key: crate::Hash,
}

/// The keyframes of `frame` at `stride` frames apart, counted from frame 0 of the shot (never
/// from where a worker's range starts, so a shot split among processes gives the same frames):
/// none when `frame` is one itself, else the two that bracket it.
pub fn bracketing_keyframes(frame: i64, stride: u32) -> Vec<i64> {
    let stride = i64::from(stride.max(1));
    let before = frame.div_euclid(stride) * stride;
    if before == frame { Vec::new() } else { vec![before, before + stride] }
}

/// The keyframes `frame` reads when keyframes are chained from frame 0 at `stride` frames apart:
/// between keyframes the two that bracket it ([`bracketing_keyframes`]); at a keyframe, the one
/// before it on the way to frame 0; at frame 0, none. Every frame's chain ends at frame 0, so its
/// result does not depend on where a worker's range starts.
pub fn chained_keyframes(frame: i64, stride: u32) -> Vec<i64> {
    let bracket = bracketing_keyframes(frame, stride);
    let step = i64::from(stride.max(1));
    match frame {
        _ if !bracket.is_empty() => bracket,
        0 => Vec::new(),
        f if f > 0 => vec![f - step],
        f => vec![f + step],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keyframes_bracket_a_frame_from_frame_zero_of_the_shot() {
        assert_eq!(bracketing_keyframes(0, 6), Vec::<i64>::new());
        assert_eq!(bracketing_keyframes(12, 6), Vec::<i64>::new());
        assert_eq!(bracketing_keyframes(7, 6), vec![6, 12]);
        assert_eq!(bracketing_keyframes(5, 6), vec![0, 6]);
        assert_eq!(bracketing_keyframes(-1, 6), vec![-6, 0]);
        assert_eq!(bracketing_keyframes(3, 1), Vec::<i64>::new());
    }

    #[test]
    fn keyframes_chain_towards_frame_zero() {
        assert_eq!(chained_keyframes(0, 6), Vec::<i64>::new());
        assert_eq!(chained_keyframes(7, 6), vec![6, 12]);
        assert_eq!(chained_keyframes(12, 6), vec![6]);
        assert_eq!(chained_keyframes(-6, 6), vec![0]);
        assert_eq!(chained_keyframes(5, 1), vec![4]);
    }
}
