//! Texture images decoded for materials (PNG and JPEG, through `image`), bounded in size so a
//! hostile file is an error rather than an out-of-memory kill.

use regionink_core::Texture;

/// The largest texture side accepted, in texels.
pub(crate) const MAX_TEXTURE_SIDE: u32 = 16384;

/// Decodes an encoded image (`name` only for messages) to sRGB RGBA8 texels.
pub(crate) fn decode_texture(bytes: &[u8], name: &str) -> Result<Texture, String> {
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| format!("cannot read the image: {e}"))?;
    if reader.format().is_none() {
        return Err("not a PNG or JPEG image".into());
    }
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_TEXTURE_SIDE);
    limits.max_image_height = Some(MAX_TEXTURE_SIDE);
    limits.max_alloc = Some(2 << 30);
    reader.limits(limits);
    let decoded = reader.decode().map_err(|e| format!("cannot decode the image: {e}"))?;
    let rgba = decoded.to_rgba8();
    let (width, height) = rgba.dimensions();
    if width == 0 || height == 0 {
        return Err("the image is empty".into());
    }
    let texels = rgba.pixels().map(|p| p.0).collect();
    Ok(Texture { name: name.to_string(), width, height, texels })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_decodes_and_garbage_is_an_error() {
        let mut png = Vec::new();
        let img = image::RgbaImage::from_fn(3, 2, |x, y| image::Rgba([x as u8 * 100, y as u8 * 100, 7, 255]));
        img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).unwrap();
        let t = decode_texture(&png, "t").unwrap();
        assert_eq!((t.width, t.height), (3, 2));
        assert_eq!(t.texels[4], [100, 100, 7, 255]);
        assert!(decode_texture(b"not an image", "x").unwrap_err().contains("PNG or JPEG"));
        // JPEG (glTF's other image type), lossy: a flat colour comes back close.
        let mut jpeg = Vec::new();
        let flat = image::RgbImage::from_pixel(16, 16, image::Rgb([200, 120, 40]));
        flat.write_to(&mut std::io::Cursor::new(&mut jpeg), image::ImageFormat::Jpeg).unwrap();
        let t = decode_texture(&jpeg, "j").unwrap();
        assert_eq!((t.width, t.height), (16, 16));
        assert!(t.texels.iter().all(|p| p[0].abs_diff(200) < 6 && p[1].abs_diff(120) < 6 && p[2].abs_diff(40) < 6));
        assert!(decode_texture(&png[..png.len() / 2], "x").is_err());
    }
}
