//! The drawing layer of regionink: what every stage that writes a picture shares. No stages.
//!
//! - [`png`]: the one PNG encoder setting (fixed compression and filter, no metadata), so the
//!   same pixels always give the same bytes, whichever stage writes them.
//! - [`svg`]: the one SVG writer: the document header, number formatting (fixed decimals, no
//!   trailing zeros, no `-0`), XML escaping of attribute values and text, element ids.
//! - [`chart`]: chart primitives laid out once and rendered twice, as SVG and as a tiny-skia
//!   raster (nice ticks, linear and log axes, panels, legends, series); [`font`]: the 5x7 bitmap
//!   font the raster's labels are drawn with (tiny-skia draws no text).
//!
//! **Invariant:** deterministic: the same primitives give the same bytes; nothing here reads or
//! writes files (stages write what this returns through their `Context`).

pub mod chart;
pub mod font;
pub mod png;
pub mod svg;

pub use png::{PngColour, encode_apng, encode_png};
pub use svg::Svg;
