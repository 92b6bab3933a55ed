//! Flicker: how much a sequence's drawing changes from frame to frame, against how much its
//! extracted lines do (issue 18's measure), and how much its fills change colour.
//!
//! For two consecutive frames, `change = 1 - (precision + recall) / 2` of their line pixels
//! (darker than 200 of 255) within `tolerance` px: precision is the share of the second frame's
//! line pixels within the tolerance of a line pixel of the first, recall the reverse. Two empty
//! frames have not changed; an empty frame beside a drawn one has changed entirely.
//!
//! The flicker ratio is `(mean change of the kept lines + 0.005) / (mean change of the
//! extracted lines + 0.005)`: 1 when simplification adds no flicker of its own; the 0.005 keeps a
//! near-static shot from dividing by almost nothing.
//!
//! Fill change, between two consecutive pictures of filled regions (a styled frame or a regions
//! picture): a fill is a 4-connected set of *interior* pixels of one colour (pixels whose 5 x 5
//! neighbourhood is that colour alone, so strokes up to 4 px wide, their antialiasing and what a
//! moving stroke covers are left out), not the paper's (the first frame's top-left pixel), of
//! at least `min_area` pixels. A fill of the first frame keeps its colour when that colour is the
//! most common one on its pixels in the second; the fill change is the share of the fills' area
//! whose colour changed.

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
    pairwise(frames, Ink::read, |a, b| change(a, b, tolerance))
}

/// `compare` of each two consecutive pictures of `frames`, each read once by `read`; an error
/// of a comparison names the second picture.
fn pairwise<T>(
    frames: &[PathBuf],
    read: impl Fn(&Path) -> Result<T, String>,
    compare: impl Fn(&T, &T) -> Result<f64, String>,
) -> Result<Vec<f64>, String> {
    let mut out = Vec::new();
    let mut previous: Option<T> = None;
    for path in frames {
        let picture = read(path)?;
        if let Some(p) = &previous {
            out.push(compare(p, &picture).map_err(|e| format!("{}: {e}", path.display()))?);
        }
        previous = Some(picture);
    }
    Ok(out)
}

/// A picture's colours, row-major.
pub struct Fills {
    width: usize,
    height: usize,
    rgb: Vec<[u8; 3]>,
}

/// How far (px) a pixel's neighbourhood must be its colour alone for the pixel to count in a fill.
const FILL_MARGIN: usize = 2;

impl Fills {
    /// Reads a PNG's colours.
    pub fn read(path: &Path) -> Result<Self, String> {
        let image = image::open(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?.to_rgb8();
        let (width, height) = (image.width() as usize, image.height() as usize);
        Ok(Self { width, height, rgb: image.pixels().map(|p| p.0).collect() })
    }

    /// From colours, row-major.
    pub fn from_colours(width: usize, height: usize, rgb: Vec<[u8; 3]>) -> Self {
        assert_eq!(rgb.len(), width * height);
        Self { width, height, rgb }
    }

    /// Whether every pixel within `FILL_MARGIN` (a square) has the colour of pixel `i`.
    fn interior(&self, i: usize) -> bool {
        let (x, y, m) = (i % self.width, i / self.width, FILL_MARGIN);
        if x < m || y < m || x + m >= self.width || y + m >= self.height {
            return false;
        }
        let c = self.rgb[i];
        (y - m..=y + m).all(|yy| (x - m..=x + m).all(|xx| self.rgb[yy * self.width + xx] == c))
    }

    /// The fills (see the module documentation): each one's pixels.
    fn fills(&self, paper: [u8; 3], min_area: usize) -> Vec<Vec<usize>> {
        let n = self.rgb.len();
        let inside: Vec<bool> = (0..n).map(|i| self.rgb[i] != paper && self.interior(i)).collect();
        let mut seen = vec![false; n];
        let mut fills = Vec::new();
        for start in 0..n {
            if !inside[start] || seen[start] {
                continue;
            }
            let colour = self.rgb[start];
            let (mut pixels, mut stack) = (Vec::new(), vec![start]);
            seen[start] = true;
            while let Some(i) = stack.pop() {
                pixels.push(i);
                let (x, y) = (i % self.width, i / self.width);
                let mut visit = |j: usize| {
                    if inside[j] && !seen[j] && self.rgb[j] == colour {
                        seen[j] = true;
                        stack.push(j);
                    }
                };
                if x > 0 {
                    visit(i - 1);
                }
                if x + 1 < self.width {
                    visit(i + 1);
                }
                if y > 0 {
                    visit(i - self.width);
                }
                if y + 1 < self.height {
                    visit(i + self.width);
                }
            }
            if pixels.len() >= min_area {
                fills.push(pixels);
            }
        }
        fills
    }
}

/// The share of `a`'s fills' area whose colour changed in `b` (see the module documentation);
/// 0 when `a` has no fill.
pub fn fill_change(a: &Fills, b: &Fills, min_area: usize) -> Result<f64, String> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(format!("frames differ in size: {}x{} and {}x{}", a.width, a.height, b.width, b.height));
    }
    let Some(&paper) = a.rgb.first() else { return Ok(0.0) };
    let (mut total, mut changed) = (0usize, 0usize);
    for fill in a.fills(paper, min_area) {
        let colour = a.rgb[fill[0]];
        let mut counts = std::collections::BTreeMap::new();
        for &i in &fill {
            *counts.entry(b.rgb[i]).or_insert(0usize) += 1;
        }
        // The most common colour, ties to the smallest, so the measure is deterministic.
        let most = counts.iter().max_by(|x, y| x.1.cmp(y.1).then(y.0.cmp(x.0))).map(|(c, _)| *c);
        total += fill.len();
        if most != Some(colour) {
            changed += fill.len();
        }
    }
    Ok(if total == 0 { 0.0 } else { changed as f64 / total as f64 })
}

/// The fill changes between consecutive frames of a sequence of pictures.
pub fn fill_changes(frames: &[PathBuf], min_area: usize) -> Result<Vec<f64>, String> {
    pairwise(frames, Fills::read, |a, b| fill_change(a, b, min_area))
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

    /// A picture of white paper (its top-left pixel white) with filled rectangles (x0, y0, x1, y1, colour) and a black
    /// stroke along row `stroke_y`.
    fn picture(rects: &[(usize, usize, usize, usize, [u8; 3])], stroke_y: usize) -> Fills {
        let (w, h) = (60, 40);
        let mut rgb = vec![[255u8; 3]; w * h];
        for &(x0, y0, x1, y1, c) in rects {
            for y in y0..y1 {
                for x in x0..x1 {
                    rgb[y * w + x] = c;
                }
            }
        }
        for x in 0..w {
            rgb[stroke_y * w + x] = [0; 3];
            rgb[(stroke_y + 1) * w + x] = [0; 3];
        }
        Fills::from_colours(w, h, rgb)
    }

    #[test]
    fn fill_change_is_the_share_of_filled_area_that_changed_colour() {
        let (red, blue, green) = ([200, 40, 40], [40, 40, 200], [40, 200, 40]);
        let a = picture(&[(0, 4, 30, 40, red), (30, 4, 60, 40, blue)], 20);
        // A stroke that moves, over fills that keep their colours: no change.
        let moved = picture(&[(0, 4, 30, 40, red), (30, 4, 60, 40, blue)], 24);
        assert_eq!(fill_change(&a, &moved, 50).unwrap(), 0.0);
        // The right half turns green: half the fills' area changed.
        let recoloured = picture(&[(0, 4, 30, 40, red), (30, 4, 60, 40, green)], 20);
        let half = fill_change(&a, &recoloured, 50).unwrap();
        assert!((half - 0.5).abs() < 1e-9, "{half}");
        // A small fill under the minimum area does not count; paper is not a fill.
        let small = picture(&[(10, 5, 16, 11, red)], 30);
        assert_eq!(fill_change(&small, &picture(&[], 30), 50).unwrap(), 0.0);
        assert_eq!(fill_change(&small, &picture(&[], 30), 1).unwrap(), 1.0);
        assert!(fill_change(&a, &Fills::from_colours(2, 2, vec![[0; 3]; 4]), 50).is_err());
    }

    #[test]
    fn the_ratio_is_one_when_kept_lines_change_as_the_extracted_ones_do() {
        assert!((ratio(&[0.1, 0.2], &[0.1, 0.2]) - 1.0).abs() < 1e-12);
        assert!((ratio(&[0.0], &[0.0]) - 1.0).abs() < 1e-12);
        assert!((ratio(&[0.095], &[0.0]) - 20.0).abs() < 1e-9);
    }
}
