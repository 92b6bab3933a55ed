//! Materials: a surface's base colour (a linear factor times an optional texture), as a model file
//! gave it, and how a texture is sampled (wrap, filter, UV transform).
//!
//! What reads them: `render_buffers` (the albedo and material-id buffers), `extract_lines`
//! (material and colour boundaries) and, through the albedo buffer, the `Material` region style.
//! Textures are stored as the file's sRGB 8-bit texels and decoded to linear when sampled, so a
//! scene stays as small as its files.

use glam::Vec2;
use serde::{Deserialize, Serialize};

/// One material of a scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// The material's name in the file (glTF material name, OBJ `newmtl`), or `material<index>`.
    pub name: String,
    /// Linear RGBA base colour factor (glTF `baseColorFactor`; OBJ `Kd`, alpha 1).
    pub base_colour: [f32; 4],
    /// The base colour texture, multiplied with the factor.
    pub texture: Option<TextureRef>,
}

impl Default for Material {
    /// glTF's default material: white, untextured.
    fn default() -> Self {
        Self { name: "default".into(), base_colour: [1.0; 4], texture: None }
    }
}

/// A material's use of a texture image.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TextureRef {
    /// Index into [`crate::Scene::textures`].
    pub texture: u32,
    /// How texels are fetched.
    pub sampler: Sampler,
    /// KHR_texture_transform (identity when absent), applied to the UVs before sampling.
    pub transform: UvTransform,
}

/// How a texture repeats outside 0..1.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Wrap {
    /// Tile (glTF's default).
    #[default]
    Repeat,
    /// Hold the edge texel.
    ClampToEdge,
    /// Tile, every other copy mirrored.
    MirroredRepeat,
}

/// How a texel is read between texel centres.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Filter {
    /// The nearest texel.
    Nearest,
    /// Bilinear between the four nearest texels, in linear colour.
    #[default]
    Linear,
}

/// A texture's sampler. There are no mipmaps: a minifying read uses `min`'s base filter (glTF's
/// `*_MIPMAP_*` modes read as their base level).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sampler {
    /// Wrap along u.
    pub wrap_s: Wrap,
    /// Wrap along v.
    pub wrap_t: Wrap,
    /// Filter when a texel covers more than a pixel.
    pub mag: Filter,
    /// Filter when a pixel covers more than a texel.
    pub min: Filter,
}

/// KHR_texture_transform: `uv' = offset + R(rotation) * (scale * uv)`, with `R` turning the UVs
/// counter-clockwise (`u' = cos u + sin v`, `v' = -sin u + cos v`, as the extension's examples
/// read with the UV origin at the image's top left).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UvTransform {
    /// Added last.
    pub offset: [f32; 2],
    /// Radians.
    pub rotation: f32,
    /// Applied first.
    pub scale: [f32; 2],
}

impl Default for UvTransform {
    fn default() -> Self {
        Self { offset: [0.0; 2], rotation: 0.0, scale: [1.0; 2] }
    }
}

impl UvTransform {
    /// The transformed coordinates of `uv`.
    pub fn apply(&self, uv: Vec2) -> Vec2 {
        if *self == Self::default() {
            return uv;
        }
        let (s, c) = self.rotation.sin_cos();
        let (u, v) = (uv.x * self.scale[0], uv.y * self.scale[1]);
        Vec2::new(c * u + s * v + self.offset[0], -s * u + c * v + self.offset[1])
    }
}

/// A texture image: sRGB-encoded RGBA8 texels, row-major from the top-left.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Texture {
    /// Where it came from (file name or `image<index>`), for messages.
    pub name: String,
    /// Width in texels (>= 1).
    pub width: u32,
    /// Height in texels (>= 1).
    pub height: u32,
    /// `width * height` texels.
    #[serde(with = "crate::pod")]
    pub texels: Vec<[u8; 4]>,
}

/// sRGB-encoded 8-bit value to linear.
pub fn srgb_to_linear(v: u8) -> f32 {
    SRGB_TO_LINEAR[v as usize]
}

/// Linear value (clamped to 0..=1) to its sRGB-encoded 8-bit value.
pub fn linear_to_srgb(v: f32) -> u8 {
    let v = if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
    let s = if v <= 0.003_130_8 { v * 12.92 } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 };
    (s * 255.0).round() as u8
}

static SRGB_TO_LINEAR: std::sync::LazyLock<[f32; 256]> = std::sync::LazyLock::new(|| {
    std::array::from_fn(|i| {
        let s = i as f32 / 255.0;
        if s <= 0.04045 { s / 12.92 } else { ((s + 0.055) / 1.055).powf(2.4) }
    })
});

fn wrap(i: i64, n: u32, mode: Wrap) -> u32 {
    let n = i64::from(n);
    let j = match mode {
        Wrap::Repeat => i.rem_euclid(n),
        Wrap::ClampToEdge => i.clamp(0, n - 1),
        Wrap::MirroredRepeat => {
            let k = i.rem_euclid(2 * n);
            if k < n { k } else { 2 * n - 1 - k }
        }
    };
    j as u32
}

impl Texture {
    /// The linear RGBA texel at integer coordinates, wrapped.
    fn texel(&self, x: i64, y: i64, sampler: &Sampler) -> [f32; 4] {
        let (x, y) = (wrap(x, self.width, sampler.wrap_s), wrap(y, self.height, sampler.wrap_t));
        let t = self.texels.get((y as usize) * self.width as usize + x as usize).copied().unwrap_or([255; 4]);
        [srgb_to_linear(t[0]), srgb_to_linear(t[1]), srgb_to_linear(t[2]), f32::from(t[3]) / 255.0]
    }

    /// The linear RGBA colour at `uv` (0..1 spans the image, origin top-left) with `filter`.
    pub fn sample(&self, uv: Vec2, sampler: &Sampler, filter: Filter) -> [f32; 4] {
        if self.width == 0 || self.height == 0 || !uv.is_finite() {
            return [1.0; 4];
        }
        // Texel space with texel centres at integers.
        let x = f64::from(uv.x) * f64::from(self.width) - 0.5;
        let y = f64::from(uv.y) * f64::from(self.height) - 0.5;
        // Keep far-away coordinates representable (every wrap mode is periodic in 2n).
        let period = |v: f64, n: u32| {
            let p = 2.0 * f64::from(n);
            if v.abs() > 1e9 { v.rem_euclid(p) } else { v }
        };
        let (x, y) = (period(x, self.width), period(y, self.height));
        match filter {
            Filter::Nearest => self.texel(x.round() as i64, y.round() as i64, sampler),
            Filter::Linear => {
                let (x0, y0) = (x.floor(), y.floor());
                let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
                let (x0, y0) = (x0 as i64, y0 as i64);
                let t00 = self.texel(x0, y0, sampler);
                let t10 = self.texel(x0 + 1, y0, sampler);
                let t01 = self.texel(x0, y0 + 1, sampler);
                let t11 = self.texel(x0 + 1, y0 + 1, sampler);
                std::array::from_fn(|k| {
                    let top = t00[k] + (t10[k] - t00[k]) * fx;
                    let bottom = t01[k] + (t11[k] - t01[k]) * fx;
                    top + (bottom - top) * fy
                })
            }
        }
    }
}

impl Material {
    /// The linear RGBA base colour at texture coordinates `uv` (ignored without a texture);
    /// `minifying` picks the sampler's `min` filter over its `mag` one.
    pub fn base_colour_at(&self, textures: &[Texture], uv: Vec2, minifying: bool) -> [f32; 4] {
        let Some(t) = &self.texture else { return self.base_colour };
        let Some(texture) = textures.get(t.texture as usize) else { return self.base_colour };
        let filter = if minifying { t.sampler.min } else { t.sampler.mag };
        let texel = texture.sample(t.transform.apply(uv), &t.sampler, filter);
        std::array::from_fn(|k| self.base_colour[k] * texel[k])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checker() -> Texture {
        // 2 x 2: black, white / white, black.
        Texture {
            name: "c".into(),
            width: 2,
            height: 2,
            texels: vec![[0, 0, 0, 255], [255; 4], [255; 4], [0, 0, 0, 255]],
        }
    }

    #[test]
    fn srgb_round_trips_every_byte() {
        for v in 0..=255u8 {
            assert_eq!(linear_to_srgb(srgb_to_linear(v)), v);
        }
    }

    #[test]
    fn nearest_and_linear_sampling_with_every_wrap() {
        let t = checker();
        let nearest = Sampler { mag: Filter::Nearest, min: Filter::Nearest, ..Default::default() };
        assert_eq!(t.sample(Vec2::new(0.25, 0.25), &nearest, Filter::Nearest)[0], 0.0);
        assert_eq!(t.sample(Vec2::new(0.75, 0.25), &nearest, Filter::Nearest)[0], 1.0);
        // Repeat: u = 1.25 is u = 0.25.
        assert_eq!(t.sample(Vec2::new(1.25, 0.25), &nearest, Filter::Nearest)[0], 0.0);
        // Clamp: far right reads the right column.
        let clamp = Sampler { wrap_s: Wrap::ClampToEdge, ..nearest };
        assert_eq!(t.sample(Vec2::new(7.9, 0.25), &clamp, Filter::Nearest)[0], 1.0);
        // Mirrored: u = 1.25 mirrors to 0.75.
        let mirror = Sampler { wrap_s: Wrap::MirroredRepeat, ..nearest };
        assert_eq!(t.sample(Vec2::new(1.25, 0.25), &mirror, Filter::Nearest)[0], 1.0);
        // Linear at the image centre: the mean of the four texels.
        let mid = t.sample(Vec2::new(0.5, 0.5), &Sampler::default(), Filter::Linear);
        assert!((mid[0] - 0.5).abs() < 1e-6, "{mid:?}");
    }

    #[test]
    fn texture_transform_follows_the_extension_example() {
        // KHR_texture_transform's example: offset (0, 1), rotation 90 degrees, scale 0.5 uses the
        // lower-left quadrant of the image.
        let t = UvTransform { offset: [0.0, 1.0], rotation: std::f32::consts::FRAC_PI_2, scale: [0.5, 0.5] };
        for (u, v) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (0.3, 0.7)] {
            let p = t.apply(Vec2::new(u, v));
            assert!((-1e-6..=0.5 + 1e-6).contains(&p.x) && (0.5 - 1e-6..=1.0 + 1e-6).contains(&p.y), "{p:?}");
        }
        assert_eq!(UvTransform::default().apply(Vec2::new(0.2, 3.0)), Vec2::new(0.2, 3.0));
    }

    #[test]
    fn base_colour_is_factor_times_texel() {
        let m = Material {
            name: "m".into(),
            base_colour: [0.5, 1.0, 1.0, 1.0],
            texture: Some(TextureRef { texture: 0, sampler: Sampler::default(), transform: UvTransform::default() }),
        };
        let c = m.base_colour_at(&[checker()], Vec2::new(0.75, 0.25), false);
        assert!((c[0] - 0.5).abs() < 1e-6 && (c[1] - 1.0).abs() < 1e-6, "{c:?}");
        assert_eq!(Material::default().base_colour_at(&[], Vec2::ZERO, false), [1.0; 4]);
    }
}
