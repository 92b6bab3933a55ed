//! `NLP_dist.m` transcribed literally, in `f64`: padded arrays, 2-D filters, `conv2` 'full' then its central
//! part; the mean at level `k` over `frame / 4^k`.

use super::nlpd::LEVELS;
use super::normalize::{DN_FILTERS, SIGMAS};
use super::taps::{FILTER, mirror};

#[derive(Clone)]
pub struct Plane {
    pub v: Vec<f64>,
    pub w: usize,
    pub h: usize,
}

impl Plane {
    fn at(&self, y: usize, x: usize) -> f64 {
        self.v[y * self.w + x]
    }

    fn from_fn(w: usize, h: usize, f: impl Fn(usize, usize) -> f64) -> Self {
        Self { v: (0..h).flat_map(|y| (0..w).map(move |x| (y, x))).map(|(y, x)| f(y, x)).collect(), w, h }
    }
}

fn f2(ky: usize, kx: usize) -> f64 {
    f64::from(FILTER[ky]) * f64::from(FILTER[kx])
}

/// `imfilter(I, f'*f, 'symmetric')`, or with zero padding.
fn imfilter(i: &Plane, symmetric: bool) -> Plane {
    Plane::from_fn(i.w, i.h, |y, x| {
        let mut sum = 0.0;
        for ky in 0..5 {
            for kx in 0..5 {
                let (sy, sx) = (y as isize + ky as isize - 2, x as isize + kx as isize - 2);
                if symmetric {
                    sum += f2(ky, kx) * i.at(mirror(sy, i.h), mirror(sx, i.w));
                } else if sy >= 0 && sx >= 0 && (sy as usize) < i.h && (sx as usize) < i.w {
                    sum += f2(ky, kx) * i.at(sy as usize, sx as usize);
                }
            }
        }
        sum
    })
}

fn downsample(j: &Plane) -> Plane {
    let r = imfilter(j, true);
    Plane::from_fn(j.w.div_ceil(2), j.h.div_ceil(2), |y, x| r.at(2 * y, 2 * x))
}

fn upsample(i: &Plane, odd: (usize, usize)) -> Plane {
    let padded = Plane::from_fn(i.w + 2, i.h + 2, |y, x| {
        i.at(y.saturating_sub(1).min(i.h - 1), x.saturating_sub(1).min(i.w - 1))
    });
    let (r, c) = (2 * padded.h, 2 * padded.w);
    let z = Plane::from_fn(c, r, |y, x| if y % 2 == 0 && x % 2 == 0 { 4.0 * padded.at(y / 2, x / 2) } else { 0.0 });
    let f = imfilter(&z, false);
    Plane::from_fn(c - 4 - odd.0, r - 4 - odd.1, |y, x| f.at(y + 2, x + 2))
}

/// The bands of `laplacian_pyramid_s` and their normalized values.
pub fn nlp(image: &[f64], w: usize, h: usize) -> (Vec<Plane>, Vec<Plane>) {
    let mut j = Plane { v: image.to_vec(), w, h };
    let mut bands = Vec::new();
    for _ in 0..LEVELS - 1 {
        let i = downsample(&j);
        let up = upsample(&i, (2 * i.w - j.w, 2 * i.h - j.h));
        bands.push(Plane { v: j.v.iter().zip(&up.v).map(|(a, b)| a - b).collect(), w: j.w, h: j.h });
        j = i;
    }
    bands.push(j);
    let normalized = bands
        .iter()
        .enumerate()
        .map(|(l, p)| {
            let mut k = [[0.0f64; 5]; 5];
            for &(r, c, v) in DN_FILTERS[l] {
                k[r][c] = f64::from(v);
            }
            Plane::from_fn(p.w, p.h, |oy, ox| {
                let (fy, fx) = (oy + 2, ox + 2);
                let mut a = 0.0;
                for sy in fy.saturating_sub(4)..=fy.min(p.h - 1) {
                    for sx in fx.saturating_sub(4)..=fx.min(p.w - 1) {
                        a += p.at(sy, sx).abs() * k[fy - sy][fx - sx];
                    }
                }
                p.at(oy, ox) / (f64::from(SIGMAS[l]) + a)
            })
        })
        .collect();
    (normalized, bands)
}

pub fn distance(a: &[Plane], b: &[Plane], frame: f64) -> f64 {
    a.iter()
        .zip(b)
        .enumerate()
        .map(|(l, (p, q))| {
            let sum: f64 = p.v.iter().zip(&q.v).map(|(a, b)| (a - b) * (a - b)).sum();
            (sum / (frame / 4f64.powi(l as i32))).sqrt()
        })
        .sum::<f64>()
        / LEVELS as f64
}
