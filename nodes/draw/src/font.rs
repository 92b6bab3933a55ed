//! The 5x7 bitmap font chart labels are drawn with in rasters (tiny-skia draws no text): digits,
//! both cases of the Latin letters and the punctuation labels use; anything else draws as `?`.

use tiny_skia::{Pixmap, Rect, Transform};

use crate::chart::{Anchor, Rgb, paint};

/// The 5x7 font: eight rows of a glyph, top row in the high byte, the leftmost column in bit 4
/// of each row. Rows 0 to 6 stand on the baseline; row 7 is the descender of g, j, p, q, y, ','.
pub const FONT: &[(char, u64)] = &[
    (' ', 0),
    ('0', 0x0E11_1315_1911_0E00),
    ('1', 0x040C_0404_0404_0E00),
    ('2', 0x0E11_0102_0408_1F00),
    ('3', 0x1F02_0402_0111_0E00),
    ('4', 0x0206_0A12_1F02_0200),
    ('5', 0x1F10_1E01_0111_0E00),
    ('6', 0x0608_101E_1111_0E00),
    ('7', 0x1F01_0204_0808_0800),
    ('8', 0x0E11_110E_1111_0E00),
    ('9', 0x0E11_110F_0102_0C00),
    ('A', 0x0E11_1111_1F11_1100),
    ('B', 0x1E11_111E_1111_1E00),
    ('C', 0x0E11_1010_1011_0E00),
    ('D', 0x1C12_1111_1112_1C00),
    ('E', 0x1F10_101E_1010_1F00),
    ('F', 0x1F10_101E_1010_1000),
    ('G', 0x0E11_1017_1111_0F00),
    ('H', 0x1111_111F_1111_1100),
    ('I', 0x0E04_0404_0404_0E00),
    ('J', 0x0702_0202_0212_0C00),
    ('K', 0x1112_1418_1412_1100),
    ('L', 0x1010_1010_1010_1F00),
    ('M', 0x111B_1515_1111_1100),
    ('N', 0x1111_1915_1311_1100),
    ('O', 0x0E11_1111_1111_0E00),
    ('P', 0x1E11_111E_1010_1000),
    ('Q', 0x0E11_1111_1512_0D00),
    ('R', 0x1E11_111E_1412_1100),
    ('S', 0x0F10_100E_0101_1E00),
    ('T', 0x1F04_0404_0404_0400),
    ('U', 0x1111_1111_1111_0E00),
    ('V', 0x1111_1111_110A_0400),
    ('W', 0x1111_1115_1515_0A00),
    ('X', 0x1111_0A04_0A11_1100),
    ('Y', 0x1111_110A_0404_0400),
    ('Z', 0x1F01_0204_0810_1F00),
    ('a', 0x0000_0E01_0F11_0F00),
    ('b', 0x1010_1619_1111_1E00),
    ('c', 0x0000_0E10_1011_0E00),
    ('d', 0x0101_0D13_1111_0F00),
    ('e', 0x0000_0E11_1F10_0E00),
    ('f', 0x0609_081C_0808_0800),
    ('g', 0x0000_0F11_110F_010E),
    ('h', 0x1010_1619_1111_1100),
    ('i', 0x0400_0C04_0404_0E00),
    ('j', 0x0200_0602_0202_120C),
    ('k', 0x1010_1214_1814_1200),
    ('l', 0x0C04_0404_0404_0E00),
    ('m', 0x0000_1A15_1511_1100),
    ('n', 0x0000_1619_1111_1100),
    ('o', 0x0000_0E11_1111_0E00),
    ('p', 0x0000_1E11_111E_1010),
    ('q', 0x0000_0F11_110F_0101),
    ('r', 0x0000_1619_1010_1000),
    ('s', 0x0000_0E10_0E01_1E00),
    ('t', 0x0808_1C08_0809_0600),
    ('u', 0x0000_1111_1113_0D00),
    ('v', 0x0000_1111_110A_0400),
    ('w', 0x0000_1111_1515_0A00),
    ('x', 0x0000_110A_040A_1100),
    ('y', 0x0000_1111_110F_010E),
    ('z', 0x0000_1F02_0408_1F00),
    ('.', 0x0000_0000_000C_0C00),
    (',', 0x0000_0000_000C_0408),
    ('-', 0x0000_001F_0000_0000),
    ('+', 0x0004_041F_0404_0000),
    ('=', 0x0000_1F00_1F00_0000),
    ('(', 0x0204_0808_0804_0200),
    (')', 0x0804_0202_0204_0800),
    (':', 0x000C_0C00_0C0C_0000),
    ('/', 0x0001_0204_0810_0000),
    ('<', 0x0204_0810_0804_0200),
    ('>', 0x0804_0201_0204_0800),
    ('_', 0x0000_0000_0000_1F00),
    ('%', 0x1819_0204_0813_0300),
    ('\'', 0x0C04_0800_0000_0000),
    ('*', 0x0004_150E_1504_0000),
    ('?', 0x0E11_0102_0400_0400),
];

/// The rows of `c`'s glyph, if the font has it.
pub fn glyph(c: char) -> Option<u64> {
    FONT.iter().find(|g| g.0 == c).map(|g| g.1)
}

/// Draws `text` in the 5x7 font at `scale` pixels per font pixel, its baseline through `at`
/// (or, `vertical`, turned a quarter counter-clockwise about `at`, reading upwards).
pub fn draw_text(
    pixmap: &mut Pixmap,
    at: (f64, f64),
    text: &str,
    anchor: Anchor,
    vertical: bool,
    colour: Rgb,
    scale: u32,
) {
    let k = scale as i64;
    let n = text.chars().count() as i64;
    let width = if n == 0 { 0 } else { n * 6 * k - k };
    let shift = match anchor {
        Anchor::Start => 0,
        Anchor::Middle => -(width / 2),
        Anchor::End => -width,
    };
    let (ox, oy) = (at.0.round() as i64, at.1.round() as i64);
    let paint = paint(colour, false);
    for (i, c) in text.chars().enumerate() {
        let bits = glyph(c).or_else(|| glyph('?')).unwrap_or(0);
        let pen = shift + i as i64 * 6 * k;
        for row in 0..8i64 {
            let line = (bits >> (56 - 8 * row)) & 0x1F;
            let mut col = 0;
            while col < 5 {
                if line & (0x10 >> col) == 0 {
                    col += 1;
                    continue;
                }
                let start = col;
                while col < 5 && line & (0x10 >> col) != 0 {
                    col += 1;
                }
                // The run, as offsets from the pen on the baseline, before any turn.
                let (dx, dy, run) = (pen + start * k, (row - 7) * k, (col - start) * k);
                let (x, y, w, h) = if vertical { (ox + dy, oy - dx - run, k, run) } else { (ox + dx, oy + dy, run, k) };
                if let Some(rect) = Rect::from_xywh(x as f32, y as f32, w as f32, h as f32) {
                    pixmap.fill_rect(rect, &paint, Transform::identity(), None);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glyphs_are_five_columns_wide() {
        assert!(FONT.iter().all(|g| g.1 & 0xE0E0_E0E0_E0E0_E0E0 == 0), "5 columns only");
        assert!(glyph('?').is_some() && glyph('é').is_none());
    }
}
