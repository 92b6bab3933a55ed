//! The one PNG encoder setting every stage uses (and the animated PNG of a frame range): default compression, adaptive filtering, no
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

/// Encodes frames of `width` x `height` RGBA8 pixels as an animated PNG (APNG) that loops
/// forever, each frame shown `delay.0 / delay.1` seconds. Deterministic like [`encode_png`].
pub fn encode_apng(width: u32, height: u32, frames: &[Vec<u8>], delay: (u16, u16)) -> Result<Vec<u8>, String> {
    let expected = width as usize * height as usize * 4;
    if frames.is_empty() {
        return Err("an animation needs at least one frame".into());
    }
    if let Some((k, f)) = frames.iter().enumerate().find(|(_, f)| f.len() != expected) {
        return Err(format!("frame {k}: {} samples do not fill {width} x {height} RGBA pixels", f.len()));
    }
    let bad = |e: png::EncodingError| format!("cannot encode the animation: {e}");
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_animated(frames.len() as u32, 0).map_err(bad)?;
    encoder.set_frame_delay(delay.0, delay.1.max(1)).map_err(bad)?;
    let mut writer = encoder.write_header().map_err(bad)?;
    for f in frames {
        writer.write_image_data(f).map_err(bad)?;
    }
    writer.finish().map_err(bad)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn animations_hold_every_frame_and_their_delay() {
        let frames: Vec<Vec<u8>> = (0..3u8).map(|k| vec![k * 40; 4 * 2 * 2]).collect();
        let bytes = encode_apng(2, 2, &frames, (1, 12)).unwrap();
        assert_eq!(bytes, encode_apng(2, 2, &frames, (1, 12)).unwrap());
        let mut reader = png::Decoder::new(std::io::Cursor::new(&bytes)).read_info().unwrap();
        let control = reader.info().animation_control.unwrap();
        assert_eq!((control.num_frames, control.num_plays), (3, 0));
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        for k in 0..3u8 {
            reader.next_frame(&mut buf).unwrap();
            let fc = reader.info().frame_control.unwrap();
            assert_eq!((fc.delay_num, fc.delay_den), (1, 12));
            assert!(buf.iter().all(|&v| v == k * 40));
        }
        assert!(encode_apng(2, 2, &[vec![0; 3]], (1, 12)).unwrap_err().contains("frame 0"));
        assert!(encode_apng(2, 2, &[], (1, 12)).is_err());
    }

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
