//! Flicker: how much a sequence's drawing changes from frame to frame, against how much its
//! extracted lines do (issue 18's measure).
//!
//! For two consecutive frames, `change = 1 - (precision + recall) / 2` of their line pixels
//! (darker than 200 of 255) within `tolerance` px: precision is the share of the second frame's
//! line pixels within the tolerance of a line pixel of the first, recall the reverse. Two empty
//! frames have not changed; an empty frame beside a drawn one has changed entirely.
//!
//! The flicker ratio is `(mean change of the kept lines + 0.005) / (mean change of the
//! extracted lines + 0.005)`: 1 when simplification adds no flicker of its own; the 0.005 keeps a
//! near-static shot from dividing by almost nothing.

use std::path::{Path, PathBuf};

/// The smoothing term of the ratio.
pub const RATIO_FLOOR: f64 = 0.005;

/// A frame's line pixels.
pub struct Ink {
    width: usize,
    height: usize,
    on: Vec<bool>,
}

impl Ink {
    /// Reads a PNG's line pixels (luma below 200).
    pub fn read(path: &Path) -> Result<Self, String> {
        let image = image::open(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?.to_luma8();
        let (width, height) = (image.width() as usize, image.height() as usize);
        Ok(Self { width, height, on: image.pixels().map(|p| p.0[0] < 200).collect() })
    }

    /// From a mask, row-major.
    pub fn from_mask(width: usize, height: usize, on: Vec<bool>) -> Self {
        assert_eq!(on.len(), width * height);
        Self { width, height, on }
    }

    /// Each pixel within `tolerance` px (Euclidean) of a line pixel.
    fn near(&self, tolerance: f64) -> Vec<bool> {
        let r = tolerance.floor() as isize;
        let offsets: Vec<(isize, isize)> = (-r..=r)
            .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
            .filter(|&(dx, dy)| ((dx * dx + dy * dy) as f64) <= tolerance * tolerance)
            .collect();
        let (w, h) = (self.width as isize, self.height as isize);
        let mut near = vec![false; self.on.len()];
        for y in 0..h {
            for x in 0..w {
                if !self.on[(y * w + x) as usize] {
                    continue;
                }
                for &(dx, dy) in &offsets {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx >= 0 && ny >= 0 && nx < w && ny < h {
                        near[(ny * w + nx) as usize] = true;
                    }
                }
            }
        }
        near
    }
}

/// The change between two frames' line pixels (see the module documentation).
pub fn change(a: &Ink, b: &Ink, tolerance: f64) -> Result<f64, String> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(format!("frames differ in size: {}x{} and {}x{}", a.width, a.height, b.width, b.height));
    }
    let (count_a, count_b) = (a.on.iter().filter(|&&v| v).count(), b.on.iter().filter(|&&v| v).count());
    if count_a == 0 && count_b == 0 {
        return Ok(0.0);
    }
    if count_a == 0 || count_b == 0 {
        return Ok(1.0);
    }
    let (near_a, near_b) = (a.near(tolerance), b.near(tolerance));
    let precision = b.on.iter().zip(&near_a).filter(|&(&on, &n)| on && n).count() as f64 / count_b as f64;
    let recall = a.on.iter().zip(&near_b).filter(|&(&on, &n)| on && n).count() as f64 / count_a as f64;
    Ok(1.0 - (precision + recall) / 2.0)
}

/// The changes between consecutive frames of a sequence of pictures.
pub fn changes(frames: &[PathBuf], tolerance: f64) -> Result<Vec<f64>, String> {
    let mut out = Vec::new();
    let mut previous: Option<Ink> = None;
    for path in frames {
        let ink = Ink::read(path)?;
        if let Some(p) = &previous {
            out.push(change(p, &ink, tolerance).map_err(|e| format!("{}: {e}", path.display()))?);
        }
        previous = Some(ink);
    }
    Ok(out)
}

/// The flicker ratio of kept lines against extracted lines, from their per-pair changes.
pub fn ratio(kept: &[f64], extracted: &[f64]) -> f64 {
    let mean = |v: &[f64]| if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 };
    (mean(kept) + RATIO_FLOOR) / (mean(extracted) + RATIO_FLOOR)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(width: usize, height: usize, x0: usize, len: usize, y: usize) -> Ink {
        let mut on = vec![false; width * height];
        for x in x0..x0 + len {
            on[y * width + x] = true;
        }
        Ink::from_mask(width, height, on)
    }

    #[test]
    fn change_counts_pixels_that_moved_beyond_the_tolerance() {
        let a = line(40, 20, 5, 20, 10);
        assert_eq!(change(&a, &a, 2.0).unwrap(), 0.0);
        // Two pixels down: within 2 px.
        assert_eq!(change(&a, &line(40, 20, 5, 20, 12), 2.0).unwrap(), 0.0);
        // Three down: every pixel moved.
        assert_eq!(change(&a, &line(40, 20, 5, 20, 13), 2.0).unwrap(), 1.0);
        // Half the line gone: precision 1, recall 0.5 (give or take the 2 px at its end).
        let half = change(&a, &line(40, 20, 5, 10, 10), 2.0).unwrap();
        assert!((half - 0.2).abs() < 1e-9, "{half}");
        let empty = Ink::from_mask(40, 20, vec![false; 800]);
        assert_eq!(change(&empty, &empty, 2.0).unwrap(), 0.0);
        assert_eq!(change(&a, &empty, 2.0).unwrap(), 1.0);
        assert!(change(&a, &line(41, 20, 5, 20, 10), 2.0).is_err());
    }

    #[test]
    fn the_ratio_is_one_when_kept_lines_change_as_the_extracted_ones_do() {
        assert!((ratio(&[0.1, 0.2], &[0.1, 0.2]) - 1.0).abs() < 1e-12);
        assert!((ratio(&[0.0], &[0.0]) - 1.0).abs() < 1e-12);
        assert!((ratio(&[0.095], &[0.0]) - 20.0).abs() < 1e-9);
    }
}
