//! The one PNG encoder setting every stage uses: default compression, adaptive filtering, no
//! metadata chunks. Deterministic: the same samples give the same bytes.

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder};

/// The 8-bit sample layouts a PNG is written from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PngColour {
    /// One grey sample per pixel.
    L8,
    /// Red, green, blue.
    Rgb8,
    /// Red, green, blue and straight (not premultiplied) alpha.
    Rgba8,
}

impl PngColour {
    /// Samples per pixel.
    pub fn channels(self) -> usize {
        match self {
            Self::L8 => 1,
            Self::Rgb8 => 3,
            Self::Rgba8 => 4,
        }
    }
}

/// Encodes `width` x `height` pixels of `samples` (row-major, `colour`'s layout) as a PNG.
pub fn encode_png(width: u32, height: u32, samples: &[u8], colour: PngColour) -> Result<Vec<u8>, String> {
    let expected = width as usize * height as usize * colour.channels();
    if samples.len() != expected {
        return Err(format!("{} samples do not fill {width} x {height} pixels x {}", samples.len(), colour.channels()));
    }
    let kind = match colour {
        PngColour::L8 => ExtendedColorType::L8,
        PngColour::Rgb8 => ExtendedColorType::Rgb8,
        PngColour::Rgba8 => ExtendedColorType::Rgba8,
    };
    let mut out = Vec::new();
    let encoder = PngEncoder::new_with_quality(&mut out, CompressionType::Default, FilterType::Adaptive);
    encoder.write_image(samples, width, height, kind).map_err(|e| format!("cannot encode PNG: {e}"))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_is_deterministic() {
        let rgba: Vec<u8> = (0..4 * 3 * 2).map(|i| (i * 11) as u8).collect();
        let a = encode_png(3, 2, &rgba, PngColour::Rgba8).unwrap();
        assert_eq!(a, encode_png(3, 2, &rgba, PngColour::Rgba8).unwrap());
        let back = image::load_from_memory(&a).unwrap().to_rgba8();
        assert_eq!(back.into_raw(), rgba);
        assert!(encode_png(3, 3, &rgba, PngColour::Rgba8).unwrap_err().contains("do not fill"));
    }
}
