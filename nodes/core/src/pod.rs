//! Serde for large arrays of plain numbers (pixel rasters, texels, triangle lists): in a binary
//! format (the disk cache, the content hashes of outputs) one byte string of the numbers'
//! little-endian bytes instead of one call per number, which made hashing a frame's buffers a
//! quarter of `render_buffers`; in a human-readable format (JSON, RON) the usual list.
//!
//! Use as `#[serde(with = "crate::pod")]` on a `Vec<T>` of a [`bytemuck::Pod`] type whose
//! scalars are all the same width (u8, u32, f32 and arrays of them). On a big-endian machine the
//! binary form is the list, as without this module (a cache is not shared across endianness).

use std::fmt;
use std::marker::PhantomData;

use bytemuck::Pod;
use serde::de::{self, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Serializes `v` as one byte string (binary formats) or as a list (human-readable ones).
pub fn serialize<T: Pod + Serialize, S: Serializer>(v: &[T], s: S) -> Result<S::Ok, S::Error> {
    if s.is_human_readable() || cfg!(target_endian = "big") {
        return v.serialize(s);
    }
    s.serialize_bytes(bytemuck::cast_slice(v))
}

/// The inverse of [`serialize`].
pub fn deserialize<'de, T: Pod + Deserialize<'de>, D: Deserializer<'de>>(d: D) -> Result<Vec<T>, D::Error> {
    if d.is_human_readable() || cfg!(target_endian = "big") {
        return Vec::<T>::deserialize(d);
    }
    d.deserialize_bytes(PodVisitor(PhantomData))
}

struct PodVisitor<T>(PhantomData<T>);

impl<T: Pod> Visitor<'_> for PodVisitor<T> {
    type Value = Vec<T>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "a byte string of {}-byte items", std::mem::size_of::<T>())
    }

    fn visit_bytes<E: de::Error>(self, bytes: &[u8]) -> Result<Vec<T>, E> {
        let size = std::mem::size_of::<T>();
        if size == 0 || !bytes.len().is_multiple_of(size) {
            return Err(E::invalid_length(bytes.len(), &self));
        }
        let mut out = vec![T::zeroed(); bytes.len() / size];
        bytemuck::cast_slice_mut::<T, u8>(&mut out).copy_from_slice(bytes);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use serde::{Deserialize, Serialize};

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Raster {
        #[serde(with = "super")]
        depth: Vec<f32>,
        #[serde(with = "super")]
        normal: Vec<[f32; 3]>,
        #[serde(with = "super")]
        rgba: Vec<u8>,
    }

    fn raster() -> Raster {
        Raster {
            depth: vec![0.0, -1.5, f32::INFINITY, 1e-30],
            normal: vec![[0.0, 1.0, -0.0], [0.25, 0.5, 0.75]],
            rgba: vec![0, 1, 254, 255, 7],
        }
    }

    /// The binary form round-trips bit for bit and is the numbers' bytes (a length and then
    /// 4 bytes per float, not one varint or call each); JSON keeps its lists.
    #[test]
    fn binary_is_bytes_and_human_readable_is_lists() {
        let r = raster();
        let bytes = postcard::to_stdvec(&r).unwrap();
        let back: Raster = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(
            back.depth.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            r.depth.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(back.normal[0][2].to_bits(), (-0.0f32).to_bits());
        assert_eq!(back, r);
        if cfg!(target_endian = "little") {
            // Three length prefixes of one byte, 16 + 24 + 5 bytes of data.
            assert_eq!(bytes.len(), 3 + 16 + 24 + 5);
            assert_eq!(&bytes[1..5], &0.0f32.to_le_bytes());
            assert_eq!(&bytes[5..9], &(-1.5f32).to_le_bytes());
        }
        let json = serde_json::to_string(&r.normal.iter().map(|n| n.to_vec()).collect::<Vec<_>>()).unwrap();
        // (JSON has no infinity.)
        let r = Raster { depth: vec![0.5, -1.5], ..raster() };
        let r_json = serde_json::to_value(&r).unwrap();
        assert_eq!(r_json["normal"].to_string(), json);
        assert_eq!(r_json["rgba"].to_string(), "[0,1,254,255,7]");
        let back: Raster = serde_json::from_value(r_json).unwrap();
        assert_eq!(back, r);
    }

    /// A byte string that is not a whole number of items is an error, not a panic.
    #[test]
    fn a_truncated_byte_string_is_an_error() {
        let mut bytes = postcard::to_stdvec(&raster()).unwrap();
        bytes[0] = 15; // 15 bytes for the depths: not a multiple of 4
        assert!(postcard::from_bytes::<Raster>(&bytes).is_err());
    }
}
