//! glTF materials for `load_mesh`: each material's PBR base colour (factor, texture with its
//! UV set, sampler wrap and filter, KHR_texture_transform), and the images those textures use,
//! decoded (PNG, JPEG) from the GLB chunk, a buffer view, a `data:` URI or a file beside the
//! model read through the `Context`. Only images a base colour texture uses are decoded.
//!
//! The scene's material list is the file's materials in order, then one default material (glTF's
//! white) for primitives that name none. A texture whose image cannot be decoded is an error
//! naming the file and the image: a drawing that silently loses its paint is worse than none.

use std::path::{Path, PathBuf};

use regionink_core::{Context, Filter, Material, Sampler, StageError, Texture, TextureRef, UvTransform, Wrap};

use crate::textures::decode_texture;

/// The materials and textures of `doc`, and per material the UV set its base colour texture
/// reads (`None` without a texture).
pub(crate) struct Materials {
    pub(crate) materials: Vec<Material>,
    pub(crate) textures: Vec<Texture>,
    pub(crate) uv_sets: Vec<Option<u32>>,
}

impl Materials {
    /// The material index a primitive with `material` (the file's index) gets.
    pub(crate) fn index_of(&self, material: Option<usize>) -> u32 {
        match material {
            Some(i) if i + 1 < self.materials.len() => i as u32,
            _ => (self.materials.len() - 1) as u32,
        }
    }
}

fn wrap(mode: gltf::texture::WrappingMode) -> Wrap {
    match mode {
        gltf::texture::WrappingMode::ClampToEdge => Wrap::ClampToEdge,
        gltf::texture::WrappingMode::MirroredRepeat => Wrap::MirroredRepeat,
        gltf::texture::WrappingMode::Repeat => Wrap::Repeat,
    }
}

fn sampler(s: &gltf::texture::Sampler) -> Sampler {
    use gltf::texture::{MagFilter, MinFilter};
    let mag = match s.mag_filter() {
        Some(MagFilter::Nearest) => Filter::Nearest,
        _ => Filter::Linear,
    };
    // Without mipmaps a `*_MIPMAP_*` mode reads its base level with its first filter.
    let min = match s.min_filter() {
        Some(MinFilter::Nearest | MinFilter::NearestMipmapNearest | MinFilter::NearestMipmapLinear) => Filter::Nearest,
        _ => Filter::Linear,
    };
    Sampler { wrap_s: wrap(s.wrap_s()), wrap_t: wrap(s.wrap_t()), mag, min }
}

/// Reads every material of `doc` (and decodes the images their base colour textures use).
pub(crate) fn read_materials(
    ctx: &Context,
    path: &Path,
    doc: &gltf::Document,
    buffers: &[Vec<u8>],
) -> Result<Materials, StageError> {
    let mut out = Materials { materials: Vec::new(), textures: Vec::new(), uv_sets: Vec::new() };
    // Image index -> texture index, decoded once however many materials use it.
    let mut decoded: Vec<Option<u32>> = vec![None; doc.images().count()];
    for material in doc.materials() {
        let index = out.materials.len();
        let pbr = material.pbr_metallic_roughness();
        let base_colour = pbr.base_color_factor();
        if !base_colour.iter().all(|c| c.is_finite()) {
            return Err(StageError::file(path, format!("material {index}: baseColorFactor is not finite")));
        }
        let mut texture = None;
        let mut uv_set = None;
        if let Some(info) = pbr.base_color_texture() {
            let image = info.texture().source();
            let slot = decoded.get_mut(image.index()).ok_or_else(|| {
                StageError::file(path, format!("material {index}: image {} does not exist", image.index()))
            })?;
            let texture_index = match slot {
                Some(t) => *t,
                None => {
                    let bytes = image_bytes(ctx, path, &image, buffers)?;
                    let name = image.name().map_or_else(|| format!("image{}", image.index()), str::to_string);
                    let t = decode_texture(&bytes, &name)
                        .map_err(|e| StageError::file(path, format!("image {} (`{name}`): {e}", image.index())))?;
                    out.textures.push(t);
                    *slot.insert((out.textures.len() - 1) as u32)
                }
            };
            let transform = info.texture_transform();
            uv_set = Some(transform.as_ref().and_then(|t| t.tex_coord()).unwrap_or(info.tex_coord()));
            let transform = transform.map_or_else(UvTransform::default, |t| UvTransform {
                offset: t.offset(),
                rotation: t.rotation(),
                scale: t.scale(),
            });
            if !(transform.offset.iter().chain(&transform.scale).all(|v| v.is_finite())
                && transform.rotation.is_finite())
            {
                return Err(StageError::file(path, format!("material {index}: KHR_texture_transform is not finite")));
            }
            texture =
                Some(TextureRef { texture: texture_index, sampler: sampler(&info.texture().sampler()), transform });
        }
        let name = material.name().map_or_else(|| format!("material{index}"), str::to_string);
        out.materials.push(Material { name, base_colour, texture });
        out.uv_sets.push(uv_set);
    }
    out.materials.push(Material::default());
    out.uv_sets.push(None);
    Ok(out)
}

/// The encoded bytes of `image`: a buffer view (checked against its buffer), a `data:` URI, or
/// a file beside the model.
fn image_bytes(ctx: &Context, path: &Path, image: &gltf::Image, buffers: &[Vec<u8>]) -> Result<Vec<u8>, StageError> {
    let i = image.index();
    match image.source() {
        gltf::image::Source::View { view, .. } => {
            let buffer = buffers.get(view.buffer().index());
            let end = view.offset().checked_add(view.length());
            match (buffer, end) {
                (Some(b), Some(end)) if end <= b.len() => Ok(b[view.offset()..end].to_vec()),
                _ => Err(StageError::file(path, format!("image {i}: its buffer view lies outside its buffer"))),
            }
        }
        gltf::image::Source::Uri { uri, .. } if uri.starts_with("data:") => {
            crate::gltf_load::decode_data_uri(uri).map_err(|e| StageError::file(path, format!("image {i}: {e}")))
        }
        gltf::image::Source::Uri { uri, .. } => {
            let rel = crate::gltf_load::percent_decode(uri);
            if rel.contains("://") {
                return Err(StageError::file(path, format!("image {i}: URI `{uri}` is not a local file")));
            }
            let file: PathBuf = path.parent().map(Path::to_path_buf).unwrap_or_default().join(&rel);
            ctx.read_file(&file)
                .map_err(|e| StageError::file(path, format!("image {i}: cannot read `{uri}`: {}", e.message)))
        }
    }
}
