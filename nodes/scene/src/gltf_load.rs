//! glTF 2.0 / GLB reading for `load_mesh`.
//!
//! The document is parsed with `gltf::Gltf::from_slice` on bytes the `Context` read; buffers
//! are resolved here (GLB binary chunk, `data:` base64 URIs, external files relative to the
//! model's folder, read through the `Context`); materials and the images of their base colour
//! textures are read by `gltf_materials`.
//!
//! Before any data is read, every buffer is checked to be at least its declared `byteLength`,
//! every buffer view to fit in its buffer and every accessor (and sparse block) to fit in its
//! view, with overflow-checked arithmetic: a short or lying file is an error naming the file and
//! the accessor, never a panic. Accessor data is then decoded by hand from the checked ranges.
//!
//! Memory stays bounded by what the file holds. An accessor with a view cannot claim more
//! elements than its view's bytes; one without a view (zeros, sparse values aside) is bounded
//! by nothing in the file, so one read as POSITION or indices may have at most
//! [`MAX_VIEWLESS_ELEMENTS`]. A node that is the child of two nodes (the glTF hierarchy must be
//! a tree) is an error, since each extra parent would place its subtree again (2^n times for a
//! chain of n such nodes), and the whole scene may place at most [`MAX_SCENE_VERTICES`]
//! vertices and [`MAX_SCENE_TRIANGLES`] triangles (summed over every placement of every mesh).
//!
//! The default scene's node hierarchy is walked with node transforms applied (in f64): each
//! placed mesh becomes one `MeshObject` (named by node, else mesh, else `mesh<index>`), all its
//! triangle primitives merged (strips and fans converted, points and lines skipped with a
//! warning; non-indexed primitives read as consecutive triples). Skinned meshes are taken in
//! their stored bind pose, placed by their node's transform. A node transform with a negative
//! determinant (a mirror) has its triangles reversed so they stay counter-clockwise from the
//! front. Every node with a camera becomes a `SceneCamera` in world space.
//!
//! When an animation plays (a [`Playback`]), the walk is the same but each node's local
//! transform comes from the animation's pose ([`crate::animation`]), so placed meshes and
//! cameras move; morph targets are blended and skinned meshes placed by their joints
//! ([`crate::deform`]). Without one nothing of this runs: the rest pose is read exactly as
//! described above.

use std::path::{Path, PathBuf};

use glam::{DMat4, DVec3, DVec4, Vec3};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::{Mode, Semantic};
use regionink_core::{Context, MeshObject, Scene, SceneCamera, StageError};

use crate::animation::{self, Playback, Pose};
use crate::deform;

/// The most elements an accessor without a buffer view may have where it is read (as POSITION
/// or indices): 2^24 = 16,777,216. Such an accessor is `count` zeros, sparse values aside, so a
/// tiny file could otherwise ask for billions of rows (24 bytes each once decoded). Real
/// view-less accessors are sparse edits or morph targets sized like their mesh; this is far
/// above any real mesh stored that way, and keeps the rows of one under 400 MB.
pub(crate) const MAX_VIEWLESS_ELEMENTS: usize = 1 << 24;

/// The most vertices the scene may place, summed over every placement of every mesh:
/// 2^27 = 134,217,728 (1.5 GB of positions), two orders of magnitude above the largest models
/// this project draws (a million triangles); beyond it a model is an error, not an
/// out-of-memory kill.
pub(crate) const MAX_SCENE_VERTICES: usize = 1 << 27;

/// The most triangles the scene may place, summed like [`MAX_SCENE_VERTICES`]: 2^27.
pub(crate) const MAX_SCENE_TRIANGLES: usize = 1 << 27;

/// The bounds a load keeps to (the constants above; smaller in tests).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Limits {
    pub(crate) viewless: usize,
    vertices: usize,
    triangles: usize,
}

const LIMITS: Limits =
    Limits { viewless: MAX_VIEWLESS_ELEMENTS, vertices: MAX_SCENE_VERTICES, triangles: MAX_SCENE_TRIANGLES };

/// Parses glTF or GLB `bytes` (the content of `path`) into a scene (not yet sanitized), in
/// the rest pose, or posed by `playback`.
pub(crate) fn load_gltf(
    ctx: &Context,
    path: &Path,
    bytes: &[u8],
    playback: Option<&Playback>,
) -> Result<Scene, StageError> {
    load_gltf_within(ctx, path, bytes, LIMITS, playback)
}

fn load_gltf_within(
    ctx: &Context,
    path: &Path,
    bytes: &[u8],
    limits: Limits,
    playback: Option<&Playback>,
) -> Result<Scene, StageError> {
    check_glb_header(path, bytes)?;
    // gltf is third-party code fed untrusted bytes: its header is pre-checked above, and a panic
    // inside it (there should be none) still becomes an error naming the file.
    let parsed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| gltf::Gltf::from_slice(bytes)))
        .map_err(|_| StageError::file(path, "the glTF parser failed on this file (malformed data)"))?;
    let gltf = parsed.map_err(|e| StageError::file(path, format!("invalid glTF: {e}")))?;
    let doc = &gltf.document;
    let buffers = resolve_buffers(ctx, path, doc, gltf.blob.as_deref())?;
    check_views_and_accessors(path, doc, &buffers)?;
    check_cameras(path, doc)?;
    check_tree(path, doc)?;
    let materials = crate::gltf_materials::read_materials(ctx, path, doc, &buffers)?;
    let animated = match playback {
        Some(playback) => {
            let animation = animation::pick(path, doc, &playback.animation)?;
            let pose = animation::sample(path, doc, &buffers, limits, &animation, playback)?;
            let world = world_matrices(doc, &pose);
            let skins = vec![None; doc.skins().count()];
            Some(Animated { pose, world, skins })
        }
        None => None,
    };
    ctx.check_cancelled()?;

    let mut walker = Walker {
        path,
        buffers: &buffers,
        objects: Vec::new(),
        cameras: Vec::new(),
        skipped_modes: 0,
        limits,
        placed_vertices: 0,
        placed_triangles: 0,
        animated,
        materials: &materials,
    };
    let roots: Vec<gltf::Node> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(scene) => scene.nodes().collect(),
        None => {
            // No scene: show every root node (a node that is nobody's child).
            let mut is_child = vec![false; doc.nodes().count()];
            for n in doc.nodes() {
                for c in n.children() {
                    if let Some(f) = is_child.get_mut(c.index()) {
                        *f = true;
                    }
                }
            }
            doc.nodes().filter(|n| !is_child.get(n.index()).copied().unwrap_or(true)).collect()
        }
    };
    let node_count = doc.nodes().count();
    ctx.progress_length(node_count as u64);
    // Iterative walk; a path deeper than the node count can only be a cycle.
    // Each node with its parent's world matrix in the pose and in the rest pose.
    let mut stack: Vec<(gltf::Node, DMat4, DMat4, usize)> =
        roots.into_iter().rev().map(|n| (n, DMat4::IDENTITY, DMat4::IDENTITY, 0)).collect();
    let mut visits = 0usize;
    while let Some((node, parent, rest_parent, depth)) = stack.pop() {
        if depth > node_count {
            return Err(StageError::file(
                path,
                format!("the node hierarchy has a cycle (through node {})", node.index()),
            ));
        }
        visits += 1;
        if visits.is_multiple_of(64) {
            ctx.check_cancelled()?;
        }
        ctx.progress_inc(1);
        let stored = DMat4::from_cols_array_2d(&node.transform().matrix().map(|c| c.map(f64::from)));
        let local = match &walker.animated {
            Some(a) => a.pose.local(&node),
            None => stored,
        };
        let (world, rest_world) = (parent * local, rest_parent * stored);
        if let Some(mesh) = node.mesh() {
            walker.place_mesh(&node, &mesh, &world, &rest_world)?;
        }
        if let Some(camera) = node.camera() {
            walker.place_camera(ctx, &node, &camera, &world);
        }
        let children: Vec<gltf::Node> = node.children().collect();
        for child in children.into_iter().rev() {
            stack.push((child, world, rest_world, depth + 1));
        }
    }
    if walker.skipped_modes > 0 {
        ctx.warn(format!(
            "{}: skipped {} primitive(s) of points or lines (only triangles, strips and fans are drawn)",
            path.display(),
            walker.skipped_modes
        ));
    }
    let mut scene = Scene { objects: walker.objects, cameras: walker.cameras, ..Default::default() };
    if doc.materials().next().is_some() {
        scene.materials = materials.materials;
        scene.textures = materials.textures;
    } else {
        // No material in the file: every surface is the default, and nothing is stored.
        scene.objects.iter_mut().for_each(|o| {
            o.triangle_materials.clear();
            o.uvs.clear();
        });
    }
    Ok(scene)
}

/// Checks a GLB header before gltf parses it (its own check underflows on a length below 12).
fn check_glb_header(path: &Path, bytes: &[u8]) -> Result<(), StageError> {
    if !bytes.starts_with(b"glTF") {
        return Ok(());
    }
    let word = |i: usize| bytes.get(i..i + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
    let (Some(version), Some(length)) = (word(4), word(8)) else {
        return Err(StageError::file(
            path,
            format!("truncated GLB: {} bytes, shorter than the 12-byte header", bytes.len()),
        ));
    };
    if version != 2 {
        return Err(StageError::file(path, format!("GLB version {version} is not supported (only glTF 2.0)")));
    }
    if (length as usize) < 20 {
        return Err(StageError::file(
            path,
            format!("invalid GLB: header length {length} is too small for a JSON chunk"),
        ));
    }
    if length as usize > bytes.len() {
        return Err(StageError::file(
            path,
            format!("truncated GLB: the header says {length} bytes but the file has {}", bytes.len()),
        ));
    }
    Ok(())
}

/// The bytes of every buffer, in document order, each checked against its `byteLength`.
fn resolve_buffers(
    ctx: &Context,
    path: &Path,
    doc: &gltf::Document,
    blob: Option<&[u8]>,
) -> Result<Vec<Vec<u8>>, StageError> {
    let folder = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut out = Vec::new();
    for buffer in doc.buffers() {
        let i = buffer.index();
        let (data, source): (Vec<u8>, String) = match buffer.source() {
            gltf::buffer::Source::Bin => {
                let blob = blob.ok_or_else(|| {
                    StageError::file(path, format!("buffer {i} refers to the GLB binary chunk, but the file has none"))
                })?;
                (blob.to_vec(), "the GLB binary chunk".into())
            }
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                let data = decode_data_uri(uri).map_err(|e| StageError::file(path, format!("buffer {i}: {e}")))?;
                (data, "its data: URI".into())
            }
            gltf::buffer::Source::Uri(uri) => {
                let rel = percent_decode(uri);
                if rel.contains("://") {
                    return Err(StageError::file(path, format!("buffer {i}: URI `{uri}` is not a local file")));
                }
                let file: PathBuf = folder.join(&rel);
                let data = ctx.read_file(&file).map_err(|e| {
                    StageError::file(path, format!("buffer {i}: cannot read external buffer `{uri}`: {}", e.message))
                })?;
                (data, format!("`{}`", file.display()))
            }
        };
        if data.len() < buffer.length() {
            return Err(StageError::file(
                path,
                format!(
                    "buffer {i} declares byteLength {} but {source} has only {} bytes",
                    buffer.length(),
                    data.len()
                ),
            ));
        }
        out.push(data);
    }
    Ok(out)
}

/// Decodes `data:[<media type>][;base64],<data>`: strict standard base64 (RFC 4648, padded, no
/// whitespace, no URL-safe letters) or percent-encoded bytes; an error says what is malformed.
pub(crate) fn decode_data_uri(uri: &str) -> Result<Vec<u8>, String> {
    let Some((head, payload)) = uri.strip_prefix("data:").and_then(|rest| rest.split_once(',')) else {
        return Err("malformed `data:` URI (no `,` before its data)".into());
    };
    if head.ends_with(";base64") {
        data_encoding::BASE64
            .decode(payload.as_bytes())
            .map_err(|e| format!("malformed base64 in its `data:` URI: {e}"))
    } else {
        Ok(percent_encoding::percent_decode_str(payload).collect())
    }
}

/// Decodes `%XX` escapes (URIs of external buffers); invalid escapes are kept as they are.
pub(crate) fn percent_decode(s: &str) -> String {
    percent_encoding::percent_decode_str(s).decode_utf8_lossy().into_owned()
}

fn component_size(t: DataType) -> usize {
    match t {
        DataType::I8 | DataType::U8 => 1,
        DataType::I16 | DataType::U16 => 2,
        DataType::U32 | DataType::F32 => 4,
    }
}

fn dims(d: Dimensions) -> usize {
    match d {
        Dimensions::Scalar => 1,
        Dimensions::Vec2 => 2,
        Dimensions::Vec3 => 3,
        Dimensions::Vec4 | Dimensions::Mat2 => 4,
        Dimensions::Mat3 => 9,
        Dimensions::Mat4 => 16,
    }
}

/// A checked, strided byte range of one accessor or sparse block.
#[derive(Clone, Copy)]
struct Range {
    buffer: usize,
    start: usize,
    stride: usize,
    count: usize,
}

/// Checks that `count` elements of `elem` bytes at `offset` into `view` (stride `stride`) fit
/// in the view, and the view in its buffer. Returns the absolute range.
#[allow(clippy::too_many_arguments)]
fn checked_range(
    path: &Path,
    what: &str,
    view: &gltf::buffer::View,
    offset: usize,
    elem: usize,
    stride: usize,
    count: usize,
    buffers: &[Vec<u8>],
) -> Result<Range, StageError> {
    let err = |m: String| StageError::file(path, format!("{what}: {m}"));
    let buffer = view.buffer().index();
    let blen = buffers.get(buffer).map_or(0, Vec::len);
    let view_end = view
        .offset()
        .checked_add(view.length())
        .ok_or_else(|| err(format!("buffer view {} range overflows", view.index())))?;
    if view_end > blen {
        return Err(err(format!(
            "buffer view {} spans bytes {}..{} but buffer {buffer} has {blen} bytes",
            view.index(),
            view.offset(),
            view_end
        )));
    }
    if count == 0 {
        return Ok(Range { buffer, start: view.offset(), stride, count });
    }
    let need = stride
        .checked_mul(count - 1)
        .and_then(|n| n.checked_add(elem))
        .and_then(|n| n.checked_add(offset))
        .ok_or_else(|| err("byte range overflows".into()))?;
    if need > view.length() {
        return Err(err(format!(
            "needs {need} bytes from offset 0 of buffer view {} ({count} element(s)), which has only {}",
            view.index(),
            view.length()
        )));
    }
    Ok(Range { buffer, start: view.offset() + offset, stride, count })
}

/// Checks every accessor (and its sparse blocks) against its view, and every view against its
/// buffer, before any data is read.
fn check_views_and_accessors(path: &Path, doc: &gltf::Document, buffers: &[Vec<u8>]) -> Result<(), StageError> {
    for view in doc.views() {
        let blen = buffers.get(view.buffer().index()).map_or(0, Vec::len);
        match view.offset().checked_add(view.length()) {
            Some(end) if end <= blen => {}
            _ => {
                return Err(StageError::file(
                    path,
                    format!(
                        "buffer view {} (offset {}, length {}) does not fit in buffer {} of {blen} bytes",
                        view.index(),
                        view.offset(),
                        view.length(),
                        view.buffer().index()
                    ),
                ));
            }
        }
    }
    for accessor in doc.accessors() {
        accessor_ranges(path, &accessor, buffers)?;
    }
    Ok(())
}

/// Checks that no node is the child of two nodes (or listed twice among one node's children):
/// glTF requires the hierarchy to be a set of disjoint trees, and the walk would place such a
/// node's subtree once per path to it, exponentially many times through a chain of them.
fn check_tree(path: &Path, doc: &gltf::Document) -> Result<(), StageError> {
    let mut parent: Vec<Option<usize>> = vec![None; doc.nodes().count()];
    for node in doc.nodes() {
        for child in node.children() {
            let Some(slot) = parent.get_mut(child.index()) else { continue };
            match *slot {
                Some(first) if first == node.index() => {
                    return Err(StageError::file(
                        path,
                        format!(
                            "node {} is listed twice among the children of node {first} \
                             (the glTF node hierarchy must be a tree)",
                            child.index()
                        ),
                    ));
                }
                Some(first) => {
                    return Err(StageError::file(
                        path,
                        format!(
                            "node {} is a child of both node {first} and node {} \
                             (the glTF node hierarchy must be a tree: a node has at most one parent)",
                            child.index(),
                            node.index()
                        ),
                    ));
                }
                None => *slot = Some(node.index()),
            }
        }
    }
    Ok(())
}

/// Checks that every camera has the projection its `type` names: gltf's `Camera::projection`
/// unwraps it, and its validation does not check that they agree (found by `tests/fuzz_load.rs`).
fn check_cameras(path: &Path, doc: &gltf::Document) -> Result<(), StageError> {
    use gltf::json::camera::Type;
    use gltf::json::validation::Checked;
    for (i, camera) in doc.as_json().cameras.iter().enumerate() {
        let (name, present) = match camera.type_ {
            Checked::Valid(Type::Perspective) => ("perspective", camera.perspective.is_some()),
            Checked::Valid(Type::Orthographic) => ("orthographic", camera.orthographic.is_some()),
            Checked::Invalid => ("unknown", false),
        };
        if !present {
            return Err(StageError::file(path, format!("camera {i} is of type {name} but has no `{name}` projection")));
        }
    }
    Ok(())
}

/// The checked ranges of an accessor: its dense data (if it has a view) and its sparse indices
/// and values (if sparse).
struct AccessorRanges {
    dense: Option<Range>,
    sparse: Option<(Range, DataType, Range)>,
}

fn accessor_ranges(path: &Path, accessor: &gltf::Accessor, buffers: &[Vec<u8>]) -> Result<AccessorRanges, StageError> {
    let what = format!("accessor {}", accessor.index());
    let csize = component_size(accessor.data_type());
    let elem = csize * dims(accessor.dimensions());
    let dense = match accessor.view() {
        Some(view) => {
            let stride = view.stride().unwrap_or(elem).max(1);
            Some(checked_range(path, &what, &view, accessor.offset(), elem, stride, accessor.count(), buffers)?)
        }
        // No view: `count` zeros (sparse values aside), bounded by nothing in the file.
        None if accessor.count() > u32::MAX as usize => {
            return Err(StageError::file(
                path,
                format!("{what}: {} elements without a buffer view (more than 4 billion)", accessor.count()),
            ));
        }
        None => None,
    };
    let sparse = match accessor.sparse() {
        Some(sparse) => {
            let n = sparse.count();
            let idx = sparse.indices();
            let itype = match idx.index_type() {
                gltf::accessor::sparse::IndexType::U8 => DataType::U8,
                gltf::accessor::sparse::IndexType::U16 => DataType::U16,
                gltf::accessor::sparse::IndexType::U32 => DataType::U32,
            };
            let isize = component_size(itype);
            let ir = checked_range(
                path,
                &format!("{what} sparse indices"),
                &idx.view(),
                idx.offset(),
                isize,
                isize,
                n,
                buffers,
            )?;
            let vals = sparse.values();
            let vr = checked_range(
                path,
                &format!("{what} sparse values"),
                &vals.view(),
                vals.offset(),
                elem,
                elem,
                n,
                buffers,
            )?;
            Some((ir, itype, vr))
        }
        None => None,
    };
    Ok(AccessorRanges { dense, sparse })
}

/// Reads component `k` of element `i` of a checked range as f64 (normalized when asked).
fn component(buffers: &[Vec<u8>], r: &Range, t: DataType, normalized: bool, i: usize, k: usize) -> f64 {
    let size = component_size(t);
    let at = r.start + r.stride * i + size * k;
    let Some(b) = buffers.get(r.buffer).and_then(|b| b.get(at..at + size)) else {
        return f64::NAN; // cannot happen after the range checks; NaN is dropped later
    };
    match t {
        DataType::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        DataType::U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        DataType::U16 => {
            let v = f64::from(u16::from_le_bytes([b[0], b[1]]));
            if normalized { v / 65535.0 } else { v }
        }
        DataType::I16 => {
            let v = f64::from(i16::from_le_bytes([b[0], b[1]]));
            if normalized { (v / 32767.0).max(-1.0) } else { v }
        }
        DataType::U8 => {
            let v = f64::from(b[0]);
            if normalized { v / 255.0 } else { v }
        }
        DataType::I8 => {
            let v = f64::from(b[0] as i8);
            if normalized { (v / 127.0).max(-1.0) } else { v }
        }
    }
}

/// Checks that `adding` more `kind` (vertices, triangles) from `what` keep the scene's total,
/// `placed` so far, within `limit`.
fn check_scene_total(
    path: &Path,
    what: &str,
    kind: &str,
    adding: usize,
    placed: usize,
    limit: usize,
) -> Result<(), StageError> {
    if placed.saturating_add(adding) <= limit {
        return Ok(());
    }
    Err(StageError::file(
        path,
        format!(
            "{what}: its {adding} {kind} would bring the scene past {limit} {kind} ({placed} placed so far), the most \
             load_mesh reads"
        ),
    ))
}

/// Checks that an accessor about to be read as `role` (`POSITION of mesh 0 primitive 1`) is
/// not a view-less one of more than `max` elements (see [`MAX_VIEWLESS_ELEMENTS`]).
pub(crate) fn check_viewless(path: &Path, accessor: &gltf::Accessor, role: &str, max: usize) -> Result<(), StageError> {
    let count = accessor.count();
    if accessor.view().is_some() || count <= max {
        return Ok(());
    }
    Err(StageError::file(
        path,
        format!(
            "accessor {} ({role}): {count} elements without a buffer view (all zeros but for {} sparse \
             value(s)); at most {max} are read from an accessor without a view",
            accessor.index(),
            accessor.sparse().map_or(0, |s| s.count())
        ),
    ))
}

/// Reads an accessor as rows of `N` f64 components (sparse substitutions applied), after
/// [`check_viewless`].
pub(crate) fn read_rows<const N: usize>(
    path: &Path,
    accessor: &gltf::Accessor,
    buffers: &[Vec<u8>],
) -> Result<Vec<[f64; N]>, StageError> {
    let ranges = accessor_ranges(path, accessor, buffers)?;
    let t = accessor.data_type();
    let norm = accessor.normalized();
    let count = accessor.count();
    let mut rows = Vec::new();
    rows.try_reserve_exact(count).map_err(|_| {
        StageError::file(path, format!("accessor {}: not enough memory for its {count} elements", accessor.index()))
    })?;
    rows.resize(count, [0.0f64; N]);
    if let Some(r) = &ranges.dense {
        for (i, row) in rows.iter_mut().enumerate() {
            for (k, v) in row.iter_mut().enumerate() {
                *v = component(buffers, r, t, norm, i, k);
            }
        }
    }
    if let Some((ir, itype, vr)) = &ranges.sparse {
        for j in 0..ir.count {
            let target = component(buffers, ir, *itype, false, j, 0);
            let Some(row) = (target >= 0.0).then(|| rows.get_mut(target as usize)).flatten() else {
                return Err(StageError::file(
                    path,
                    format!("accessor {}: sparse index {target} is out of range (count {count})", accessor.index()),
                ));
            };
            for (k, v) in row.iter_mut().enumerate() {
                *v = component(buffers, vr, t, norm, j, k);
            }
        }
    }
    Ok(rows)
}

struct Walker<'a> {
    path: &'a Path,
    buffers: &'a [Vec<u8>],
    objects: Vec<MeshObject>,
    cameras: Vec<SceneCamera>,
    skipped_modes: usize,
    limits: Limits,
    /// Vertices and triangles placed so far, bounded by `MAX_SCENE_VERTICES` / `_TRIANGLES`.
    placed_vertices: usize,
    placed_triangles: usize,
    /// The pose when an animation plays; `None` is the rest pose, skins and morph targets not
    /// applied.
    animated: Option<Animated>,
    /// The file's materials (and the UV set each one's texture reads).
    materials: &'a crate::gltf_materials::Materials,
}

/// An animation's pose and what follows from it for the whole load.
struct Animated {
    pose: Pose,
    /// Every node's world matrix in the pose (`None` for a node in a cycle).
    world: Vec<Option<DMat4>>,
    /// Per skin index: its joint matrices, once computed.
    skins: Vec<Option<Vec<DMat4>>>,
}

/// The world matrix of every node of `doc` in `pose`, through each node's parent chain (the
/// hierarchy is a tree, [`check_tree`]); `None` for a node on or below a cycle.
fn world_matrices(doc: &gltf::Document, pose: &Pose) -> Vec<Option<DMat4>> {
    let nodes: Vec<gltf::Node> = doc.nodes().collect();
    let mut parent: Vec<Option<usize>> = vec![None; nodes.len()];
    for node in &nodes {
        for child in node.children() {
            if let Some(slot) = parent.get_mut(child.index()) {
                *slot = Some(node.index());
            }
        }
    }
    let mut world: Vec<Option<DMat4>> = vec![None; nodes.len()];
    let mut done = vec![false; nodes.len()];
    for start in 0..nodes.len() {
        // Climb to a known ancestor or a root, then come back down.
        let mut chain = Vec::new();
        let mut at = Some(start);
        while let Some(n) = at {
            if done[n] || chain.len() > nodes.len() {
                break;
            }
            chain.push(n);
            at = parent[n];
        }
        let cyclic = chain.len() > nodes.len();
        let mut above = match at {
            Some(n) if done[n] => world[n],
            _ if cyclic => None,
            _ => Some(DMat4::IDENTITY),
        };
        for &n in chain.iter().rev() {
            if done[n] {
                continue;
            }
            above = if cyclic { None } else { above.map(|m| m * pose.local(&nodes[n])) };
            world[n] = above;
            done[n] = true;
        }
    }
    world
}

impl Walker<'_> {
    /// Places `mesh` by `node` (its world matrix `world` in the pose, `rest_world` in the rest
    /// pose); when an animation plays, each vertex's rest-pose position goes to `rest`.
    fn place_mesh(
        &mut self,
        node: &gltf::Node,
        mesh: &gltf::Mesh,
        world: &DMat4,
        rest_world: &DMat4,
    ) -> Result<(), StageError> {
        let path = self.path;
        let mirror = world.determinant() < 0.0;
        let mut object = MeshObject {
            name: node.name().or(mesh.name()).map_or_else(|| format!("mesh{}", mesh.index()), str::to_string),
            ..Default::default()
        };
        for prim in mesh.primitives() {
            let mode = prim.mode();
            if !matches!(mode, Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) {
                self.skipped_modes += 1;
                continue;
            }
            let Some(pos_acc) = prim.get(&Semantic::Positions) else {
                return Err(StageError::file(
                    path,
                    format!("mesh {} primitive {} has no POSITION attribute", mesh.index(), prim.index()),
                ));
            };
            if pos_acc.dimensions() != Dimensions::Vec3 {
                return Err(StageError::file(path, format!("accessor {}: POSITION must be VEC3", pos_acc.index())));
            }
            // Bounds first, before anything is allocated.
            let (m, p) = (mesh.index(), prim.index());
            let limits = self.limits;
            check_viewless(path, &pos_acc, &format!("POSITION of mesh {m} primitive {p}"), limits.viewless)?;
            if let Some(acc) = prim.indices() {
                check_viewless(path, &acc, &format!("indices of mesh {m} primitive {p}"), limits.viewless)?;
            }
            let what = format!("mesh {m} primitive {p} (placed by node {})", node.index());
            let vertices = pos_acc.count();
            check_scene_total(path, &what, "vertices", vertices, self.placed_vertices, limits.vertices)?;
            let corners = prim.indices().map_or(vertices, |a| a.count());
            let triangles = if matches!(mode, Mode::Triangles) { corners / 3 } else { corners.saturating_sub(2) };
            check_scene_total(path, &what, "triangles", triangles, self.placed_triangles, limits.triangles)?;
            self.placed_vertices += vertices;
            self.placed_triangles += triangles;
            let rows = read_rows::<3>(path, &pos_acc, self.buffers)?;
            let base = object.positions.len();
            if base + rows.len() > u32::MAX as usize {
                return Err(StageError::file(path, "more than 4 billion vertices in one mesh"));
            }
            let to_f32 = |p: DVec3| Vec3::new(p.x as f32, p.y as f32, p.z as f32);
            if self.animated.is_some() {
                object.rest.extend(rows.iter().map(|r| to_f32(rest_world.transform_point3(DVec3::from_array(*r)))));
            }
            let mirror = match self.deformed(node, mesh, &prim, &what, world, &rows)? {
                None => {
                    object.positions.extend(rows.iter().map(|r| {
                        let p = world.transform_point3(DVec3::new(r[0], r[1], r[2]));
                        Vec3::new(p.x as f32, p.y as f32, p.z as f32)
                    }));
                    mirror
                }
                Some((points, mirrored)) => {
                    object.positions.extend(points.iter().map(|p| Vec3::new(p.x as f32, p.y as f32, p.z as f32)));
                    mirrored
                }
            };
            let idx: Vec<u32> = match prim.indices() {
                Some(acc) => {
                    if acc.dimensions() != Dimensions::Scalar
                        || !matches!(acc.data_type(), DataType::U8 | DataType::U16 | DataType::U32)
                    {
                        return Err(StageError::file(
                            path,
                            format!("accessor {}: indices must be unsigned integer scalars", acc.index()),
                        ));
                    }
                    // u32::MAX marks an index that cannot exist; it is dropped as out of range.
                    read_rows::<1>(path, &acc, self.buffers)?
                        .iter()
                        .map(|r| if r[0] < u32::MAX as f64 { r[0] as u32 } else { u32::MAX })
                        .collect()
                }
                None => (0..rows.len() as u32).collect(),
            };
            let material = self.materials.index_of(prim.material().index());
            let uv_set = self.materials.uv_sets.get(material as usize).copied().flatten();
            let uvs = match uv_set.and_then(|set| prim.get(&Semantic::TexCoords(set))) {
                Some(acc) if acc.count() == rows.len() && acc.dimensions() == Dimensions::Vec2 => {
                    check_viewless(path, &acc, &format!("TEXCOORD of {what}"), limits.viewless)?;
                    read_rows::<2>(path, &acc, self.buffers)?
                }
                Some(acc) => {
                    return Err(StageError::file(
                        path,
                        format!("accessor {}: TEXCOORD of {what} must be VEC2 with one row per vertex", acc.index()),
                    ));
                }
                None => Vec::new(),
            };
            if !uvs.is_empty() || !object.uvs.is_empty() {
                // Every vertex of the object gets coordinates once any primitive has them.
                object.uvs.resize(base, glam::Vec2::ZERO);
                object.uvs.extend(uvs.iter().map(|r| glam::Vec2::new(r[0] as f32, r[1] as f32)));
                object.uvs.resize(base + rows.len(), glam::Vec2::ZERO);
            }
            let off = |i: u32| if (i as usize) < rows.len() { i + base as u32 } else { u32::MAX };
            let mut push = |a: u32, b: u32, c: u32| {
                let t = [off(a), off(b), off(c)];
                object.triangles.push(if mirror { [t[0], t[2], t[1]] } else { t });
            };
            match mode {
                Mode::Triangles => idx.chunks_exact(3).for_each(|c| push(c[0], c[1], c[2])),
                Mode::TriangleStrip => {
                    for i in 0..idx.len().saturating_sub(2) {
                        if i % 2 == 0 {
                            push(idx[i], idx[i + 1], idx[i + 2]);
                        } else {
                            push(idx[i + 1], idx[i], idx[i + 2]);
                        }
                    }
                }
                _ => {
                    for i in 1..idx.len().saturating_sub(1) {
                        push(idx[i], idx[i + 1], idx[0]);
                    }
                }
            }
            object.triangle_materials.resize(object.triangles.len(), material);
        }
        if !object.triangles.is_empty() {
            self.objects.push(object);
        }
        Ok(())
    }

    /// The world positions of `prim`'s vertices (`rows`, in the mesh's space) when an
    /// animation plays, morphed and skinned, and whether they are mirrored; `None` in the rest
    /// pose, where the caller places them by `world` as they are stored.
    fn deformed(
        &mut self,
        node: &gltf::Node,
        mesh: &gltf::Mesh,
        prim: &gltf::Primitive,
        what: &str,
        world: &DMat4,
        rows: &[[f64; 3]],
    ) -> Result<Option<(Vec<DVec3>, bool)>, StageError> {
        let (path, buffers, limits) = (self.path, self.buffers, self.limits);
        let Some(animated) = &mut self.animated else { return Ok(None) };
        let mut local: Vec<DVec3> = rows.iter().map(|r| DVec3::from_array(*r)).collect();
        let weights = animated
            .pose
            .weights
            .get(node.index())
            .cloned()
            .flatten()
            .or_else(|| node.weights().or(mesh.weights()).map(|w| w.iter().map(|&x| f64::from(x)).collect()));
        if let Some(weights) = weights {
            deform::morph(path, buffers, limits, what, prim, &weights, &mut local)?;
        }
        let Some(skin) = node.skin() else {
            let placed = local.iter().map(|p| world.transform_point3(*p)).collect();
            return Ok(Some((placed, world.determinant() < 0.0)));
        };
        let slot = animated.skins.get_mut(skin.index()).ok_or_else(|| {
            StageError::file(path, format!("node {} uses skin {}, which does not exist", node.index(), skin.index()))
        })?;
        let joints = match slot {
            Some(joints) => joints,
            None => slot.insert(deform::joint_matrices(path, buffers, limits, &skin, &animated.world)?),
        };
        deform::skin(path, buffers, limits, what, prim, joints, world, &local).map(Some)
    }

    fn place_camera(&mut self, ctx: &Context, node: &gltf::Node, camera: &gltf::Camera, world: &DMat4) {
        let eye = world.transform_point3(DVec3::ZERO);
        let forward = (*world * DVec4::new(0.0, 0.0, -1.0, 0.0)).truncate().try_normalize();
        let up = (*world * DVec4::new(0.0, 1.0, 0.0, 0.0)).truncate();
        let name =
            node.name().or(camera.name()).map_or_else(|| format!("camera{}", self.cameras.len()), str::to_string);
        let Some(forward) = forward else {
            ctx.warn(format!("{}: camera node `{name}` has a degenerate transform; skipped", self.path.display()));
            return;
        };
        let Some(up) = (up - forward * up.dot(forward)).try_normalize() else {
            ctx.warn(format!("{}: camera node `{name}` has a degenerate transform; skipped", self.path.display()));
            return;
        };
        let yfov_deg = match camera.projection() {
            gltf::camera::Projection::Perspective(p) => Some(f64::from(p.yfov()).to_degrees()),
            gltf::camera::Projection::Orthographic(_) => None,
        };
        self.cameras.push(SceneCamera { name, eye, forward, up, yfov_deg });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_and_data_uris() {
        let b64 = |text: &str| decode_data_uri(&format!("data:application/octet-stream;base64,{text}"));
        assert_eq!(b64("aGVsbG8=").unwrap(), b"hello");
        assert_eq!(b64("AAECAw==").unwrap(), vec![0, 1, 2, 3]);
        // Strict: no missing padding, no foreign letters, no URL-safe alphabet mixed in.
        for bad in ["aGVsbG8", "a$b=", "AA-_", "AA E="] {
            assert!(b64(bad).unwrap_err().contains("malformed base64"), "{bad}");
        }
        assert!(decode_data_uri("data:nocomma").unwrap_err().contains("no `,`"));
        assert_eq!(decode_data_uri("data:,a%20b").unwrap(), b"a b");
        assert_eq!(percent_decode("a%20b%zz%2"), "a b%zz%2");
    }

    /// Found by `tests/fuzz_load.rs`: an accessor without a buffer view is `count` zeros, and a
    /// huge `count` overflowed the allocation of its rows (a panic, or an abort).
    #[test]
    fn huge_count_without_a_view_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let ctx = Context::detached("t", dir.path());
        for count in [u64::MAX, 1 << 32, 1 << 40] {
            let json = format!(
                r#"{{"asset":{{"version":"2.0"}},"nodes":[{{"mesh":0}}],
                "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}}}}]}}],
                "buffers":[{{"byteLength":16,"uri":"data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAAAAAA=="}}],
                "bufferViews":[{{"buffer":0,"byteLength":1}},{{"buffer":0,"byteOffset":4,"byteLength":12}}],
                "accessors":[{{"componentType":5126,"count":{count},"type":"VEC3","min":[0,0,0],"max":[0,0,0],
                    "sparse":{{"count":1,"indices":{{"bufferView":0,"componentType":5121}},"values":{{"bufferView":1}}}}}}]}}"#
            );
            let e = load_gltf(&ctx, Path::new("m.gltf"), json.as_bytes(), None).expect_err("an error");
            assert!(e.message.starts_with("m.gltf: accessor 0: "), "{count}: {}", e.message);
        }
    }

    fn b64(bytes: &[u8]) -> String {
        const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
        let mut out = String::new();
        for c in bytes.chunks(3) {
            let n = (u32::from(c[0]) << 16)
                | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
                | u32::from(*c.get(2).unwrap_or(&0));
            for k in 0..4 {
                out.push(if k <= c.len() { A[(n >> (18 - 6 * k) & 63) as usize] as char } else { '=' });
            }
        }
        out
    }

    /// A glTF whose mesh 0 is one primitive with a view-less, sparse POSITION accessor of
    /// `count` elements, its first three set to a triangle by sparse values, placed by
    /// `nodes` root nodes; `indices`, if given, is the JSON of a second accessor used as
    /// its indices.
    fn viewless_gltf(count: u64, nodes: usize, indices: Option<&str>) -> String {
        let mut bin = vec![0u8, 1, 2, 0];
        for v in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
            bin.extend(v.to_le_bytes());
        }
        let prim = if indices.is_some() {
            r#""attributes":{"POSITION":0},"indices":1"#
        } else {
            r#""attributes":{"POSITION":0}"#
        };
        let extra = indices.map_or(String::new(), |i| format!(",{i}"));
        let node_list = vec![r#"{"mesh":0}"#; nodes].join(",");
        format!(
            r#"{{"asset":{{"version":"2.0"}},"nodes":[{node_list}],"meshes":[{{"primitives":[{{{prim}}}]}}],
            "buffers":[{{"byteLength":{},"uri":"data:application/octet-stream;base64,{}"}}],
            "bufferViews":[{{"buffer":0,"byteLength":3}},{{"buffer":0,"byteOffset":4,"byteLength":36}}],
            "accessors":[{{"componentType":5126,"count":{count},"type":"VEC3","min":[0,0,0],"max":[1,1,0],
                "sparse":{{"count":3,"indices":{{"bufferView":0,"componentType":5121}},"values":{{"bufferView":1}}}}}}{extra}]}}"#,
            bin.len(),
            b64(&bin)
        )
    }

    fn load_within(json: &str, limits: Limits) -> Result<Scene, StageError> {
        let dir = tempfile::tempdir().unwrap();
        let ctx = Context::detached("t", dir.path());
        load_gltf_within(&ctx, Path::new("m.gltf"), json.as_bytes(), limits, None)
    }

    #[test]
    fn a_sparse_accessor_without_a_view_loads() {
        assert_eq!(b64(b"hello"), "aGVsbG8=");
        let s = load_within(&viewless_gltf(3, 1, None), LIMITS).unwrap();
        assert_eq!(s.objects.len(), 1);
        assert_eq!(s.objects[0].positions, [Vec3::ZERO, Vec3::X, Vec3::Y]);
        assert_eq!(s.objects[0].triangles, [[0, 1, 2]]);
    }

    /// A tiny file asking for billions of zero rows (an accessor without a view) fails before
    /// anything is allocated; it used to allocate 24 bytes per row (12 GB for 500 million).
    #[test]
    fn billions_of_rows_without_a_view_fail_fast() {
        for count in [MAX_VIEWLESS_ELEMENTS as u64 + 1, 500_000_000, 4_000_000_000] {
            let json = viewless_gltf(count, 1, None);
            assert!(json.len() < 1000);
            let t = std::time::Instant::now();
            let e = load_within(&json, LIMITS).expect_err("an error");
            assert!(t.elapsed().as_secs_f64() < 1.0, "{count}: took {:?}", t.elapsed());
            assert_eq!(
                e.message,
                format!(
                    "m.gltf: accessor 0 (POSITION of mesh 0 primitive 0): {count} elements without a buffer view \
                     (all zeros but for 3 sparse value(s)); at most 16777216 are read from an accessor without a view"
                )
            );
        }
        // The same for indices.
        let idx = r#"{"componentType":5125,"count":30000000,"type":"SCALAR",
            "sparse":{"count":1,"indices":{"bufferView":0,"componentType":5121},"values":{"bufferView":1}}}"#;
        let e = load_within(&viewless_gltf(3, 1, Some(idx)), LIMITS).expect_err("an error");
        assert_eq!(
            e.message,
            "m.gltf: accessor 1 (indices of mesh 0 primitive 0): 30000000 elements without a buffer view \
             (all zeros but for 1 sparse value(s)); at most 16777216 are read from an accessor without a view"
        );
    }

    /// The scene's totals, over every placement of every mesh, are bounded too.
    #[test]
    fn the_scene_places_at_most_its_bound_of_vertices_and_triangles() {
        let json = viewless_gltf(3, 5, None);
        assert_eq!(load_within(&json, LIMITS).unwrap().objects.len(), 5);
        let e = load_within(&json, Limits { vertices: 10, ..LIMITS }).expect_err("an error");
        assert_eq!(
            e.message,
            "m.gltf: mesh 0 primitive 0 (placed by node 3): its 3 vertices would bring the scene past 10 vertices \
             (9 placed so far), the most load_mesh reads"
        );
        let e = load_within(&json, Limits { triangles: 2, ..LIMITS }).expect_err("an error");
        assert_eq!(
            e.message,
            "m.gltf: mesh 0 primitive 0 (placed by node 2): its 1 triangles would bring the scene past 2 triangles \
             (2 placed so far), the most load_mesh reads"
        );
    }

    /// A node with two parents would be placed once per path: through a chain of 40 nodes each
    /// listing the next twice, 2^40 times. The hierarchy must be a tree.
    #[test]
    fn a_node_with_two_parents_is_an_error() {
        let tri = viewless_gltf(3, 1, None);
        let with_nodes = |nodes: &str| tri.replacen(r#""nodes":[{"mesh":0}]"#, &format!(r#""nodes":[{nodes}]"#), 1);
        let diamond = with_nodes(r#"{"children":[1,2]},{"children":[3]},{"children":[3]},{"mesh":0}"#);
        assert_eq!(
            load_within(&diamond, LIMITS).expect_err("an error").message,
            "m.gltf: node 3 is a child of both node 1 and node 2 (the glTF node hierarchy must be a tree: a node \
             has at most one parent)"
        );
        let chain: Vec<String> = (0..40).map(|i| format!(r#"{{"children":[{},{}]}}"#, i + 1, i + 1)).collect();
        let chain = with_nodes(&format!(r#"{},{{"mesh":0}}"#, chain.join(",")));
        let t = std::time::Instant::now();
        assert_eq!(
            load_within(&chain, LIMITS).expect_err("an error").message,
            "m.gltf: node 1 is listed twice among the children of node 0 (the glTF node hierarchy must be a tree)"
        );
        assert!(t.elapsed().as_secs_f64() < 1.0);
        // A plain tree loads.
        let tree = with_nodes(r#"{"children":[1,2]},{"mesh":0},{"children":[3]},{"mesh":0}"#);
        assert_eq!(load_within(&tree, LIMITS).unwrap().objects.len(), 2);
    }

    /// Found by `tests/fuzz_load.rs`: a camera whose `type` names a projection it does not have
    /// (gltf's validation lets it through) panicked in gltf's `Camera::projection`.
    #[test]
    fn camera_without_the_projection_of_its_type_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let ctx = Context::detached("t", dir.path());
        let json = r#"{"asset":{"version":"2.0"},"nodes":[{"camera":0}],
            "cameras":[{"type":"orthographic","perspective":{"yfov":0.8,"znear":0.1}}]}"#;
        let e = load_gltf(&ctx, Path::new("c.gltf"), json.as_bytes(), None).expect_err("an error");
        assert_eq!(e.message, "c.gltf: camera 0 is of type orthographic but has no `orthographic` projection");
    }

    #[test]
    fn glb_header_checks() {
        let p = Path::new("x.glb");
        assert!(check_glb_header(p, b"glTF\x02\0").unwrap_err().message.contains("truncated GLB"));
        let mut h = b"glTF".to_vec();
        h.extend(2u32.to_le_bytes());
        h.extend(4u32.to_le_bytes());
        assert!(check_glb_header(p, &h).unwrap_err().message.contains("too small"));
        let mut h = b"glTF".to_vec();
        h.extend(2u32.to_le_bytes());
        h.extend(1000u32.to_le_bytes());
        assert!(check_glb_header(p, &h).unwrap_err().message.contains("header says 1000"));
        assert!(check_glb_header(p, b"{}").is_ok());
    }
}
