//! `Image`: a raster picture, 8-bit RGBA or single-channel float.

use serde::{Deserialize, Serialize};

/// Pixel storage of an [`Image`], row-major from the top-left.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ImageData {
    /// Straight (not premultiplied) RGBA, 4 bytes per pixel.
    Rgba8(#[serde(with = "crate::pod")] Vec<u8>),
    /// One float per pixel (depth, coverage, ...).
    GrayF32(#[serde(with = "crate::pod")] Vec<f32>),
}

/// A picture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The pixels.
    pub data: ImageData,
}

impl Image {
    /// Number of channels per pixel.
    pub fn channels(&self) -> u32 {
        match self.data {
            ImageData::Rgba8(_) => 4,
            ImageData::GrayF32(_) => 1,
        }
    }
}
