//! OBJ materials for `load_mesh`: the `.mtl` libraries an OBJ names (`mtllib`), each
//! material's `Kd` (read as linear, as Blender's importer does) and `map_Kd` texture, which
//! face uses which (`usemtl`), and the texture coordinates of each face corner (`vt`, with the
//! OBJ's bottom-left origin turned to the top-left one textures are sampled with).
//!
//! Geometry stays tobj's (see `obj_load`); this pass only runs when the file names a material
//! library, so files without one load exactly as before. Libraries and textures are read
//! through the `Context`, relative to the OBJ's (and the library's) folder, so the cache keys on
//! them and watch mode sees them change. A missing library or texture is an error naming it; a
//! `usemtl` naming no material of the libraries is a warning, and those faces get the default.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::Vec2;
use regionink_core::{Context, Material, MeshObject, Sampler, StageError, Texture, TextureRef, UvTransform};

use crate::textures::decode_texture;

/// What the material pass found: per face of 3 or more corners (in file order, the order tobj
/// triangulates them), its material and its corners' texture coordinates.
pub(crate) struct ObjSurface {
    pub(crate) materials: Vec<Material>,
    pub(crate) textures: Vec<Texture>,
    /// Per face: material index into `materials`, and per corner the `vt` it names.
    faces: Vec<(u32, Vec<Option<u32>>)>,
    uvs: Vec<Vec2>,
}

fn located(path: &Path, n: usize, line: &str, at: usize, message: impl std::fmt::Display) -> StageError {
    StageError::new(format!("{}:{}:{}: {message}", path.display(), n + 1, line[..at].chars().count() + 1))
}

fn words(line: &str) -> impl Iterator<Item = (usize, &str)> {
    let base = line.as_ptr() as usize;
    line.split(char::is_whitespace).filter(|w| !w.is_empty()).map(move |w| (w.as_ptr() as usize - base, w))
}

/// Reads the materials of the OBJ `text` (the content of `path`); `None` when it names no
/// material library.
pub(crate) fn read_surface(ctx: &Context, path: &Path, text: &str) -> Result<Option<ObjSurface>, StageError> {
    let libraries: Vec<(usize, &str, usize, &str)> = text
        .lines()
        .enumerate()
        .filter_map(|(n, line)| {
            let mut w = words(line);
            (w.next()?.1 == "mtllib").then(|| w.next().map(|(at, name)| (n, line, at, name))).flatten()
        })
        .collect();
    if libraries.is_empty() {
        return Ok(None);
    }
    let folder = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut materials: Vec<Material> = Vec::new();
    let mut textures: Vec<Texture> = Vec::new();
    let mut by_name: HashMap<String, u32> = HashMap::new();
    let mut texture_files: HashMap<PathBuf, u32> = HashMap::new();
    for (n, line, at, name) in libraries {
        let file = folder.join(name);
        let bytes = ctx
            .read_file(&file)
            .map_err(|e| located(path, n, line, at, format!("cannot read material library `{name}`: {}", e.message)))?;
        let (mtl, _) = tobj::load_mtl_buf(&mut std::io::Cursor::new(bytes))
            .map_err(|e| located(path, n, line, at, format!("invalid material library `{name}`: {e}")))?;
        let mtl_folder = file.parent().map(Path::to_path_buf).unwrap_or_default();
        for m in mtl {
            let kd = m.diffuse.unwrap_or([1.0; 3]);
            if !kd.iter().all(|c| c.is_finite()) {
                return Err(StageError::file(&file, format!("material `{}`: Kd is not finite", m.name)));
            }
            let texture = match m.diffuse_texture.as_deref().map(str::trim).filter(|t| !t.is_empty()) {
                None => None,
                Some(spec) => {
                    // `map_Kd -o 0 0 file.png`: options come first, the file name last.
                    let image = spec.split_whitespace().last().unwrap_or(spec);
                    let image_file = mtl_folder.join(image);
                    let index = match texture_files.get(&image_file) {
                        Some(&i) => i,
                        None => {
                            let bytes = ctx.read_file(&image_file).map_err(|e| {
                                StageError::file(
                                    &file,
                                    format!("material `{}`: cannot read map_Kd `{image}`: {}", m.name, e.message),
                                )
                            })?;
                            let t = decode_texture(&bytes, image).map_err(|e| {
                                StageError::file(&file, format!("material `{}`: map_Kd `{image}`: {e}", m.name))
                            })?;
                            textures.push(t);
                            let i = (textures.len() - 1) as u32;
                            texture_files.insert(image_file, i);
                            i
                        }
                    };
                    Some(TextureRef { texture: index, sampler: Sampler::default(), transform: UvTransform::default() })
                }
            };
            by_name.entry(m.name.clone()).or_insert(materials.len() as u32);
            materials.push(Material { name: m.name, base_colour: [kd[0], kd[1], kd[2], 1.0], texture });
        }
    }
    let default = materials.len() as u32;
    materials.push(Material::default());

    let mut uvs: Vec<Vec2> = Vec::new();
    let mut faces: Vec<(u32, Vec<Option<u32>>)> = Vec::new();
    // Forward `vt` references (positive, beyond those defined so far) are checked at the end.
    let mut forward: Vec<(usize, usize, u64)> = Vec::new();
    let mut current = default;
    let mut unknown: Vec<String> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let mut w = words(line);
        let Some((_, first)) = w.next() else { continue };
        match first {
            "vt" => {
                let mut c = [0.0f32; 2];
                for (k, (at, x)) in w.take(2).enumerate() {
                    c[k] = x.parse::<f32>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                        located(path, n, line, at, format!("texture coordinate `{x}` is not a number"))
                    })?;
                }
                uvs.push(Vec2::new(c[0], 1.0 - c[1]));
            }
            "usemtl" => {
                let name = w.next().map_or("", |(_, name)| name);
                current = match by_name.get(name) {
                    Some(&i) => i,
                    None => {
                        if !unknown.iter().any(|u| u == name) {
                            unknown.push(name.to_string());
                        }
                        default
                    }
                };
            }
            "f" => {
                let corners: Vec<(usize, &str)> = w.collect();
                if corners.len() < 3 {
                    continue;
                }
                let mut vts = Vec::with_capacity(corners.len());
                for (at, corner) in corners {
                    let vt = corner.split('/').nth(1).filter(|s| !s.is_empty());
                    let Some(vt) = vt else {
                        vts.push(None);
                        continue;
                    };
                    let k = vt
                        .parse::<i64>()
                        .map_err(|_| located(path, n, line, at, format!("texture index `{vt}` is not an integer")))?;
                    let defined = uvs.len() as i64;
                    let index = match k {
                        0 => {
                            return Err(located(
                                path,
                                n,
                                line,
                                at,
                                "texture index 0 is invalid: OBJ indices start at 1",
                            ));
                        }
                        k if k < 0 && -k > defined => {
                            return Err(located(
                                path,
                                n,
                                line,
                                at,
                                format!(
                                    "texture index {k} is out of range: only {defined} are defined before this line"
                                ),
                            ));
                        }
                        k if k < 0 => defined + k,
                        k => {
                            if k > defined {
                                forward.push((n, at, k as u64));
                            }
                            k - 1
                        }
                    };
                    vts.push(u32::try_from(index).ok());
                }
                faces.push((current, vts));
            }
            _ => {}
        }
    }
    if let Some(&(n, at, k)) = forward.iter().find(|&&(_, _, k)| k > uvs.len() as u64) {
        let line = text.lines().nth(n).unwrap_or("");
        return Err(located(
            path,
            n,
            line,
            at,
            format!("texture index {k} is out of range: the file defines only {} texture coordinates", uvs.len()),
        ));
    }
    if !unknown.is_empty() {
        ctx.warn(format!(
            "{}: usemtl names materials no library defines ({}); their faces get the default material",
            path.display(),
            unknown.join(", ")
        ));
    }
    Ok(Some(ObjSurface { materials, textures, faces, uvs }))
}

impl ObjSurface {
    /// Gives `objects` (tobj's, one per group, triangles in file order) their materials, and
    /// texture coordinates, splitting vertices where a position has several (UV seams). `None`
    /// when the faces do not line up with tobj's triangles (then nothing is changed).
    pub(crate) fn apply(&self, objects: &mut [MeshObject]) -> Option<()> {
        let total: usize = self.faces.iter().map(|(_, c)| c.len() - 2).sum();
        if total != objects.iter().map(|o| o.triangles.len()).sum::<usize>() {
            return None;
        }
        let mut faces = self.faces.iter();
        let mut rebuilt = Vec::with_capacity(objects.len());
        for object in objects.iter() {
            let mut remap: HashMap<(u32, Option<u32>), u32> = HashMap::new();
            let (mut positions, mut uvs) = (Vec::new(), Vec::new());
            let mut triangles = Vec::with_capacity(object.triangles.len());
            let mut materials = Vec::with_capacity(object.triangles.len());
            let mut t = 0usize;
            while t < object.triangles.len() {
                let (material, corners) = faces.next()?;
                // The face's fan, as tobj made it: (0, i, i + 1).
                for i in 1..corners.len() - 1 {
                    let tri = *object.triangles.get(t)?;
                    let vts = [corners[0], corners[i], corners[i + 1]];
                    let mut out = [0u32; 3];
                    for k in 0..3 {
                        let key = (tri[k], vts[k]);
                        out[k] = match remap.get(&key) {
                            Some(&v) => v,
                            None => {
                                positions.push(*object.positions.get(tri[k] as usize)?);
                                uvs.push(vts[k].and_then(|v| self.uvs.get(v as usize)).copied().unwrap_or(Vec2::ZERO));
                                let v = (positions.len() - 1) as u32;
                                remap.insert(key, v);
                                v
                            }
                        };
                    }
                    triangles.push(out);
                    materials.push(*material);
                    t += 1;
                }
            }
            rebuilt.push((positions, triangles, materials, uvs));
        }
        for (object, (positions, triangles, materials, uvs)) in objects.iter_mut().zip(rebuilt) {
            object.positions = positions;
            object.triangles = triangles;
            object.triangle_materials = materials;
            object.uvs = uvs;
        }
        Some(())
    }
}
