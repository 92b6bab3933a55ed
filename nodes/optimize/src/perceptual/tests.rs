//! The NLPD against the transcription of `NLP_dist.m` (`matlab`), its gradient against finite differences of it,
//! and the white-paper skip against computing every pixel, bit for bit.

use std::borrow::Cow;

use super::Perceptual;
use super::matlab;
use super::nlpd::{LEVELS, Nlpd, Scratch};
use super::taps::{Regular, Taps};

/// A small deterministic generator (xorshift64*), uniform in [0, 1).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40) as f32) / (1u64 << 24) as f32
    }

    fn below(&mut self, n: usize) -> usize {
        ((self.next() * n as f32) as usize).min(n.saturating_sub(1))
    }
}

/// A segment of grey `value`, `thickness` px wide, from `a` to `b` (pixel centres at half-integers).
fn stroke(image: &mut [f32], w: usize, a: (f32, f32), b: (f32, f32), thickness: f32, value: f32) {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = (dx * dx + dy * dy).max(1e-6);
    for (p, v) in image.iter_mut().enumerate() {
        let (px, py) = ((p % w) as f32 + 0.5 - a.0, (p / w) as f32 + 0.5 - a.1);
        let t = ((px * dx + py * dy) / len2).clamp(0.0, 1.0);
        if (px - t * dx).hypot(py - t * dy) <= thickness / 2.0 {
            *v = value;
        }
    }
}

/// Grey noise in [0.3, 1] with `strokes` dark random strokes (none on an image narrower than 8 px, which they
/// would flatten, and flat regions are the kink of `|band|`).
fn noisy(rng: &mut Rng, w: usize, h: usize, strokes: usize) -> Vec<f32> {
    let mut image: Vec<f32> = (0..w * h).map(|_| 0.3 + 0.7 * rng.next()).collect();
    for _ in 0..if w.min(h) < 8 { 0 } else { strokes } {
        let a = (rng.next() * w as f32, rng.next() * h as f32);
        let b = (rng.next() * w as f32, rng.next() * h as f32);
        let (thickness, value) = (1.0 + 2.0 * rng.next(), 0.1 * rng.next());
        stroke(&mut image, w, a, b, thickness, value);
    }
    image
}

/// A random reference and a random image with a few strokes.
fn pair(rng: &mut Rng, w: usize, h: usize) -> (Vec<f32>, Vec<f32>) {
    (noisy(rng, w, h, 2), noisy(rng, w, h, 4))
}

fn gradient(nlpd: &Nlpd, image: &[f32]) -> (f64, Vec<f32>) {
    let mut g = vec![f32::NAN; image.len()];
    let v = nlpd.distance_and_gradient(image, &mut g);
    (v, g)
}

/// Compares `grad` with central differences of the `f64` transcription at up to `count` random pixels, each
/// moved by ±1e-5; a pixel whose step moves a band coefficient across the kink of `|.|` is skipped. Returns
/// the number of pixels compared, or the first disagreement.
fn check_gradient(
    nlpd: &Nlpd,
    reference: &[f32],
    image: &[f32],
    grad: &[f32],
    count: usize,
    rng: &mut Rng,
) -> Result<usize, String> {
    let (w, h) = nlpd.size();
    let step = 1e-5;
    let wide = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
    let (target, _) = matlab::nlp(&wide(reference), w, h);
    let signs = |bands: &[matlab::Plane]| -> Vec<i8> {
        bands.iter().flat_map(|b| b.v.iter().map(|&v| (v > 0.0) as i8 - (v < 0.0) as i8)).collect()
    };
    let base = wide(image);
    let base_signs = signs(&matlab::nlp(&base, w, h).1);
    let largest = grad.iter().fold(0.0f64, |m, &g| m.max(f64::from(g).abs()));
    let mut pixels: Vec<usize> = (0..image.len()).collect();
    for k in 0..count.min(pixels.len()) {
        let pick = k + rng.below(pixels.len() - k);
        pixels.swap(k, pick);
    }
    pixels.truncate(count);
    let mut compared = 0;
    for p in pixels {
        let moved = |by: f64| {
            let mut x = base.clone();
            x[p] += by;
            matlab::nlp(&x, w, h)
        };
        let (plus, minus) = (moved(step), moved(-step));
        if signs(&plus.1) != base_signs || signs(&minus.1) != base_signs {
            continue;
        }
        let frame = nlpd.frame_pixels;
        let fd =
            (matlab::distance(&plus.0, &target, frame) - matlab::distance(&minus.0, &target, frame)) / (2.0 * step);
        let analytic = f64::from(grad[p]);
        if (fd - analytic).abs() > 1e-3 * fd.abs().max(analytic.abs()) + 1e-6 * largest {
            return Err(format!("pixel {p}: finite difference {fd:e}, analytic {analytic:e}"));
        }
        compared += 1;
    }
    Ok(compared)
}

#[test]
fn follows_the_matlab_reference() {
    let mut rng = Rng(9);
    for (w, h) in [(23, 17), (16, 9), (1, 1), (2, 3), (1, 6), (37, 2), (70, 41)] {
        let (reference, image) = pair(&mut rng, w, h);
        let frame = (w * h) as f64 * 1.5;
        let fast = Nlpd::new(w, h, &reference, frame).distance(&image);
        let wide = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
        let slow =
            matlab::distance(&matlab::nlp(&wide(&image), w, h).0, &matlab::nlp(&wide(&reference), w, h).0, frame);
        assert!(((fast - slow) / slow).abs() < 1e-5, "{w}x{h}: {fast} vs {slow}");
    }
}

#[test]
fn identical_images_give_zero() {
    let mut rng = Rng(7);
    for (w, h) in [(1, 1), (1, 7), (7, 1), (2, 3), (23, 17), (65, 33)] {
        let (reference, _) = pair(&mut rng, w, h);
        let nlpd = Nlpd::new(w, h, &reference, (w * h) as f64);
        let (v, g) = gradient(&nlpd, &reference);
        assert_eq!(v, 0.0, "{w}x{h}");
        assert_eq!(nlpd.distance(&reference), 0.0, "{w}x{h}");
        assert!(g.iter().all(|&g| g == 0.0), "{w}x{h}");
    }
}

#[test]
fn gradient_matches_finite_differences() {
    let mut rng = Rng(42);
    for (w, h) in [(23, 17), (40, 33), (5, 3), (1, 9), (2, 2)] {
        let (reference, image) = pair(&mut rng, w, h);
        let nlpd = Nlpd::new(w, h, &reference, (w * h) as f64 * 1.3);
        let (v, g) = gradient(&nlpd, &image);
        assert!(v > 0.0);
        let compared =
            check_gradient(&nlpd, &reference, &image, &g, 30, &mut rng).unwrap_or_else(|e| panic!("{w}x{h}: {e}"));
        assert!(compared >= (w * h).min(30) * 2 / 3, "{w}x{h}: only {compared} pixels away from the kink");
    }
}

#[test]
fn finite_differences_catch_a_wrong_adjoint() {
    let mut rng = Rng(5);
    let (w, h) = (23, 17);
    let (reference, image) = pair(&mut rng, w, h);
    let frame = (w * h) as f64;
    let mut flipped = Nlpd::new(w, h, &reference, frame);
    for tap in &mut flipped.levels[1].kernel_t {
        tap.2 = -tap.2;
    }
    let (_, g) = gradient(&flipped, &image);
    assert!(check_gradient(&flipped, &reference, &image, &g, 30, &mut rng).is_err());
    let mut swapped = Nlpd::new(w, h, &reference, frame);
    swapped.steps[2].down_y_t = Taps::upsample(3, 5);
    let (_, g) = gradient(&swapped, &image);
    assert!(check_gradient(&swapped, &reference, &image, &g, 30, &mut rng).is_err());
}

#[test]
fn distance_grows_as_a_stroke_fades() {
    let (w, h) = (96, 64);
    let line = |value: f32| {
        let mut image = vec![1.0f32; w * h];
        stroke(&mut image, w, (10.0, 12.0), (85.0, 50.0), 2.0, value);
        image
    };
    let nlpd = Nlpd::new(w, h, &line(0.0), (w * h) as f64);
    let distances: Vec<f64> = [0.9f32, 0.5, 0.1].iter().map(|&opacity| nlpd.distance(&line(1.0 - opacity))).collect();
    assert!(distances[0] > 0.0 && distances[0] < distances[1] && distances[1] < distances[2], "{distances:?}");
}

#[test]
fn a_window_with_a_white_margin_gives_the_frame_value() {
    let (fw, fh) = (480, 400);
    let draw = |faded: bool| {
        let mut image = vec![1.0f32; fw * fh];
        stroke(&mut image, fw, (170.0, 165.0), (230.0, 215.0), 2.0, 0.0);
        stroke(&mut image, fw, (175.0, 213.0), (225.0, 167.0), 1.5, if faded { 0.6 } else { 0.0 });
        if faded {
            stroke(&mut image, fw, (190.0, 175.0), (190.0, 205.0), 1.0, 0.3);
        }
        image
    };
    let (reference, image) = (draw(false), draw(true));
    // The drawing lies in x 169..231, y 164..216: the window from (32, 32) keeps 128 px of white around it.
    let (x0, y0, ww, wh) = (32, 32, 328, 312);
    let cut =
        |frame: &[f32]| -> Vec<f32> { (0..wh).flat_map(|y| frame[(y0 + y) * fw + x0..][..ww].to_vec()).collect() };
    let full = Nlpd::new(fw, fh, &reference, (fw * fh) as f64);
    let window = Nlpd::new(ww, wh, &cut(&reference), (fw * fh) as f64);
    let (vf, gf) = gradient(&full, &image);
    let (vw, gw) = gradient(&window, &cut(&image));
    assert!(vf > 0.0);
    assert!(((vf - vw) / vf).abs() < 1e-6, "frame {vf}, window {vw}");
    // Past the drawing's 64 px the window's border folds back what lies beyond it (a pixel there is never drawn).
    let largest = gf.iter().fold(0.0f32, |m, &g| m.max(g.abs()));
    for (y, row) in gw.chunks_exact(ww).enumerate().skip(64).take(wh - 128) {
        for (x, &g) in row.iter().enumerate().skip(64).take(ww - 128) {
            let f = gf[(y0 + y) * fw + x0 + x];
            assert!((g - f).abs() <= 1e-5 * largest, "gradient at ({x}, {y}): window {g}, frame {f}");
        }
    }
    // With 64 px of white only, the coarsest level's normalization (which reads 32 px neighbours of a
    // low-pass image that is 1 on white paper, 0 past the window) still sees the drawing: close, not equal.
    let (x0, y0, ww, wh) = (96, 96, 200, 184);
    let cut =
        |frame: &[f32]| -> Vec<f32> { (0..wh).flat_map(|y| frame[(y0 + y) * fw + x0..][..ww].to_vec()).collect() };
    let window = Nlpd::new(ww, wh, &cut(&reference), (fw * fh) as f64);
    let v64 = window.distance(&cut(&image));
    assert!(((vf - v64) / vf).abs() < 1e-3, "frame {vf}, window with 64 px {v64}");
}

#[test]
fn results_are_the_same_bits_whatever_the_thread_count() {
    let mut rng = Rng(11);
    let (w, h) = (257, 131);
    let (reference, image) = pair(&mut rng, w, h);
    let nlpd = Nlpd::new(w, h, &reference, (w * h) as f64);
    let (v, g) = gradient(&nlpd, &image);
    let (v2, g2) = gradient(&nlpd, &image);
    assert_eq!(v.to_bits(), v2.to_bits());
    assert!(g.iter().zip(&g2).all(|(a, b)| a.to_bits() == b.to_bits()));
    for threads in [1, 3] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool");
        let (v3, g3) = pool.install(|| gradient(&nlpd, &image));
        assert_eq!(v.to_bits(), v3.to_bits(), "{threads} threads");
        assert!(g.iter().zip(&g3).all(|(a, b)| a.to_bits() == b.to_bits()), "{threads} threads");
        assert_eq!(pool.install(|| nlpd.distance(&image)).to_bits(), v.to_bits());
    }
}

#[test]
fn task_seams_change_nothing() {
    let mut rng = Rng(17);
    let (w, h) = (40, 33);
    let (reference, image) = pair(&mut rng, w, h);
    let whole = Nlpd::new(w, h, &reference, (w * h) as f64);
    let (v, g) = gradient(&whole, &image);
    for rows in [1, 2, 5] {
        let mut seamed = Nlpd::new(w, h, &reference, (w * h) as f64);
        seamed.band_task_pixels = rows * w;
        let (vs, gs) = gradient(&seamed, &image);
        assert!(((vs - v) / v).abs() < 1e-12, "{rows} rows a task: {vs} vs {v}");
        let largest = g.iter().fold(0.0f32, |m, &g| m.max(g.abs()));
        assert!(g.iter().zip(&gs).all(|(a, b)| (a - b).abs() <= 1e-6 * largest), "{rows} rows a task");
        assert_eq!(seamed.distance(&image).to_bits(), vs.to_bits());
        if rows == 2 {
            check_gradient(&seamed, &reference, &image, &gs, 30, &mut rng).unwrap();
        }
    }
}

/// Whether two gradients hold the same bits (any NaN as any NaN).
fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
}

fn same_value(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// `nlpd` with every pixel computed.
fn dense(w: usize, h: usize, reference: &[f32], frame: f64) -> Nlpd {
    let mut nlpd = Nlpd::new(w, h, reference, frame);
    nlpd.reference_free = None;
    nlpd.reference_activity = None;
    nlpd
}

/// Segments (from, to, thickness) in `region` (x0, y0, x1, y1), drawn with darkness `depth(k)` (1 black).
type Segment = ((f32, f32), (f32, f32), f32);

fn segments(rng: &mut Rng, region: (f32, f32, f32, f32), count: usize) -> Vec<Segment> {
    let (x0, y0, x1, y1) = region;
    let mut at = || (x0 + rng.next() * (x1 - x0), y0 + rng.next() * (y1 - y0));
    (0..count).map(|_| (at(), at(), 1.0)).map(|(a, b, t)| (a, b, t + (a.0 - b.0).abs() % 1.0)).collect()
}

fn draw(w: usize, h: usize, segments: &[Segment], depth: impl Fn(usize) -> f32) -> Vec<f32> {
    let mut image = vec![1.0f32; w * h];
    for (k, &(a, b, thickness)) in segments.iter().enumerate() {
        stroke(&mut image, w, a, b, thickness, 1.0 - depth(k));
    }
    image
}

#[test]
fn skipping_white_paper_changes_no_bit() {
    let mut rng = Rng(29);
    let (w, h) = (331, 229);
    let strokes = segments(&mut rng, (120.0, 80.0, 230.0, 150.0), 24);
    let reference = draw(w, h, &strokes, |_| 1.0);
    let faded = draw(w, h, &strokes, |k| 0.15 + 0.85 * ((k * 7) % 10) as f32 / 10.0);
    let mut outside = faded.clone();
    stroke(&mut outside, w, (20.0, 200.0), (60.0, 215.0), 1.5, 0.4);
    // Along a stroke of the reference, a few pixels off it: near its chunks, maybe in none of them.
    let mut beside = faded.clone();
    let ((ax, ay), (bx, by), _) = strokes[0];
    stroke(&mut beside, w, (ax + 5.0, ay + 6.0), (bx + 5.0, by + 6.0), 1.0, 0.7);
    let mut spoilt = faded.clone();
    spoilt[150 * w + 170] = f32::NAN;
    let mut huge = faded.clone();
    huge[100 * w + 150] = 1e30;
    let white = vec![1.0f32; w * h];
    let frame = (w * h) as f64 * 1.7;
    let masked = Nlpd::new(w, h, &reference, frame);
    let every = dense(w, h, &reference, frame);
    assert!(masked.reference_activity.is_some());
    assert!(matches!(masked.activity(&faded, true), Cow::Borrowed(_)));
    assert!(matches!(masked.activity(&outside, true), Cow::Owned(_)));
    // In turn on one instance (its buffers hold what the one before computed), and again.
    let images = [&faded, &outside, &beside, &white, &reference, &spoilt, &huge, &faded, &beside, &faded];
    for (k, image) in images.into_iter().enumerate() {
        let (vm, gm) = gradient(&masked, image);
        let (vd, gd) = gradient(&every, image);
        assert!(same_value(vm, vd), "image {k}: {vm} vs {vd}");
        assert!(same_bits(&gm, &gd), "image {k}");
        assert!(same_value(masked.distance(image), every.distance(image)), "image {k}");
        assert!(same_value(masked.distance(image), vd), "image {k}");
    }
    let (vd, gd) = gradient(&every, &faded);
    assert!(vd > 0.0 && gd.iter().any(|&g| g != 0.0));
    // Whatever the rows of a task and the threads.
    for rows in [2, 6, 64] {
        let mut seamed = Nlpd::new(w, h, &reference, frame);
        seamed.band_task_rows = rows;
        for image in [&faded, &outside] {
            let (vs, gs) = gradient(&seamed, image);
            let (vd, gd) = gradient(&every, image);
            assert!(same_value(vs, vd) && same_bits(&gs, &gd), "{rows} rows a task");
        }
    }
    for threads in [1, 3] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool");
        let (vt, gt) = pool.install(|| gradient(&masked, &faded));
        assert!(same_value(vt, vd) && same_bits(&gt, &gd), "{threads} threads");
    }
}

#[test]
fn an_infinite_scale_changes_no_bit() {
    // The reference but for one pixel amid black, the least above 0: a sum so small that its level's scale is
    // infinite, and the gradient not finite; every column is then computed.
    let (w, h) = (160, 120);
    let mut reference = vec![1.0f32; w * h];
    for y in 50..80 {
        reference[y * w + 60..y * w + 90].fill(0.0);
    }
    let mut tiny = reference.clone();
    tiny[65 * w + 75] = f32::from_bits(1);
    let (masked, every) = (Nlpd::new(w, h, &reference, (w * h) as f64), dense(w, h, &reference, (w * h) as f64));
    let (vm, gm) = gradient(&masked, &tiny);
    let (vd, gd) = gradient(&every, &tiny);
    assert!(vd > 0.0 && gd.iter().any(|g| !g.is_finite()));
    assert!(same_value(vm, vd) && same_bits(&gm, &gd));
}

#[test]
fn skipping_white_paper_follows_the_matlab_reference() {
    let mut rng = Rng(31);
    let (w, h) = (150, 97);
    let strokes = segments(&mut rng, (50.0, 30.0, 100.0, 70.0), 8);
    let reference = draw(w, h, &strokes, |_| 1.0);
    let image = draw(w, h, &strokes, |k| 0.2 + 0.1 * k as f32);
    let nlpd = Nlpd::new(w, h, &reference, (w * h) as f64);
    assert!(matches!(nlpd.activity(&image, true), Cow::Borrowed(_)));
    let (v, g) = gradient(&nlpd, &image);
    let wide = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
    let slow =
        matlab::distance(&matlab::nlp(&wide(&image), w, h).0, &matlab::nlp(&wide(&reference), w, h).0, (w * h) as f64);
    assert!(((v - slow) / slow).abs() < 1e-5, "{v} vs {slow}");
    // On white paper most steps cross the kink of |band| (0 there): whichever do not must agree.
    check_gradient(&nlpd, &reference, &image, &g, 40, &mut rng).unwrap();
}

#[test]
fn spans_of_an_operator_give_its_values() {
    let mut rng = Rng(37);
    for n in [1usize, 2, 5, 8, 17, 40, 41] {
        let m = n.div_ceil(2);
        for taps in [
            Taps::downsample(n),
            Taps::upsample(m, n),
            Taps::downsample(n).transpose(n),
            Taps::upsample(m, n).transpose(m),
        ] {
            let inputs = taps.sources.iter().map(|&s| s as usize + 1).max().unwrap_or(0);
            let input: Vec<f32> = (0..inputs).map(|_| rng.next() - 0.5).collect();
            let mut whole = vec![0.0; taps.outputs()];
            taps.apply(&input, &mut whole);
            for _ in 0..20 {
                let a = rng.below(taps.outputs() + 1);
                let b = a + rng.below(taps.outputs() + 1 - a);
                let mut part = vec![f32::NAN; taps.outputs()];
                taps.apply_in(&input, &mut part, a..b);
                assert!(same_bits(&part[a..b], &whole[a..b]), "n = {n}, {a}..{b}");
                assert!(part[..a].iter().chain(&part[b..]).all(|v| v.is_nan()), "n = {n}, {a}..{b}");
                let (lo, hi) = taps.source_span(a..b);
                assert!((a..b).all(|i| taps.of(i).0.iter().all(|&s| (lo..hi).contains(&(s as usize)))));
            }
        }
    }
}

#[test]
fn regular_interiors_match_the_tap_lists() {
    let mut rng = Rng(23);
    for n in 1..40usize {
        let m = n.div_ceil(2);
        let down = Taps::downsample(n);
        let up = Taps::upsample(m, n);
        for taps in [Taps::downsample(n), Taps::upsample(m, n), down.transpose(n), up.transpose(m)] {
            let inputs = taps.sources.iter().map(|&s| s as usize + 1).max().unwrap_or(0);
            let input: Vec<f32> = (0..inputs).map(|_| rng.next()).collect();
            let (mut fast, mut slow) = (vec![0.0; taps.outputs()], vec![0.0; taps.outputs()]);
            taps.apply(&input, &mut fast);
            taps.gather(&input, &mut slow, 0);
            assert_eq!(fast, slow, "n = {n}");
            if n >= 8 {
                assert!(!matches!(taps.regular, Regular::None), "n = {n}: no regular interior found");
            }
        }
    }
}

#[test]
fn white_paper_has_no_band() {
    let (w, h) = (64, 48);
    let white = vec![1.0f32; w * h];
    let nlpd = Nlpd::new(w, h, &white, (w * h) as f64);
    let bands = nlpd.pyramid(&white, &mut Scratch::new(&nlpd.levels));
    for band in &bands[..LEVELS - 1] {
        assert!(band.iter().all(|&v| v == 0.0));
    }
    assert!(bands[LEVELS - 1].iter().all(|&v| v == 1.0));
}

#[test]
fn any_size_and_any_length_is_handled() {
    let mut rng = Rng(3);
    for (w, h) in [(0, 0), (0, 5), (5, 0), (1, 1), (1, 2), (2, 1), (3, 5), (33, 1), (1, 70)] {
        let (reference, image) = pair(&mut rng, w, h);
        let nlpd = Nlpd::new(w, h, &reference, 0.0);
        assert_eq!(nlpd.size(), (w, h));
        let (v, g) = gradient(&nlpd, &image);
        assert!(v.is_finite() && g.iter().all(|g| g.is_finite()), "{w}x{h}");
        assert_eq!(v, nlpd.distance(&image));
        let short = &image[..image.len() / 2];
        let mut g = vec![f32::NAN; 2];
        assert!(nlpd.distance_and_gradient(short, &mut g).is_finite() && g.iter().all(|g| g.is_finite()));
        assert!(nlpd.distance(&[image.clone(), vec![1.0; 3]].concat()).is_finite());
        assert!(Nlpd::new(w, h, &[], f64::NAN).distance(&image).is_finite());
    }
    let huge = Nlpd::new(usize::MAX, 3, &[0.5], 1.0);
    let mut g = vec![f32::NAN; 4];
    assert_eq!(huge.distance_and_gradient(&[0.0; 4], &mut g), 0.0);
    assert!(g.iter().all(|&g| g == 0.0));
}
