//! The `load_mesh` stage: a model file (OBJ, glTF, GLB) into a [`Scene`] in world space.
//!
//! Owns the stage's parameters, the choice of format by file extension, the optional Z-up to
//! Y-up turn, and the final clean-up every loader shares ([`sanitize`]): triangles with
//! NaN/infinite vertices, out-of-range or repeated indices are dropped with one warning giving
//! the counts, and a file that ends up with no triangle is an error naming it. The formats
//! themselves live in `obj_load` (tobj) and `gltf_load` (gltf, buffers resolved here), their
//! materials in `obj_materials` and `gltf_materials` (textures decoded by `textures`).
//!
//! With `animation` set, a glTF file is posed by that animation at the frame's time
//! ([`crate::animation`], `deform`) and the stage reads the time; unset, it loads the rest
//! pose and does not.
//!
//! **Invariant:** every byte is read through `Context::read_file`, so the cache keys on the
//! content of the model and of every external buffer it uses.

use std::path::Path;
use std::sync::Arc;

use regionink_core::stage::outputs;
use regionink_core::{
    Context, Inputs, Outputs, ParamIssue, Params, PortSpec, Scene, Stage, StageError, Value, ValueKind,
};
use serde::{Deserialize, Serialize};

pub use crate::animation::{AfterEnd, AnimationRef, Playback};
use crate::mesh_util::{sanitize, z_up_to_y_up, z_up_to_y_up_d};

/// Which axis is up in the file.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum UpAxis {
    /// +Y is up (glTF's convention, and how OBJ is read by default): nothing changes.
    #[default]
    Y,
    /// +Z is up: the model is turned `(x, y, z) -> (x, z, -y)` so that it stands on +Y.
    Z,
}

/// Parameters of `load_mesh`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq, Params)]
#[serde(default, deny_unknown_fields)]
pub struct LoadMeshParams {
    /// model file (.obj, .gltf, .glb), relative to the graph file's folder
    #[param(required)]
    pub path: String,
    /// up axis of the file: Y (default, no change) or Z (turned so +Z becomes +Y)
    pub up: UpAxis,
    /// glTF animation to play at the frame's time, by name ("Walk") or index (0, 1, ...); unset (default): the rest pose, skins and morph targets not applied
    pub animation: Option<AnimationRef>,
    /// past the animation's last keyframe: Loop (default: start again, so a walk cycle keeps walking) or Hold (keep the last pose)
    pub after_end: AfterEnd,
}

/// The `load_mesh` stage.
pub struct LoadMesh;

impl Stage for LoadMesh {
    type Params = LoadMeshParams;

    fn name(&self) -> &'static str {
        "load_mesh"
    }

    fn version(&self) -> u32 {
        2
    }

    fn doc(&self) -> &'static str {
        "Loads a triangle model (.obj through tobj; .gltf/.glb through gltf with node transforms \
         applied, instanced meshes placed each time, skinned meshes in their stored bind pose) into \
         a scene of world-space meshes, one object per OBJ group/object or per placed glTF mesh, plus \
         the file's cameras. With `animation`, a glTF animation is sampled at the frame's time: node \
         transforms, skins, morph targets and cameras move. Materials are kept: glTF base colour \
         (factor, texture with its UV set, sampler and KHR_texture_transform) and OBJ .mtl (Kd, \
         map_Kd), their files read like the model. Invalid triangles are dropped with a warning; \
         no triangle at all is an error."
    }

    fn validate(&self, params: &Self::Params) -> Vec<ParamIssue> {
        let mut issues = Vec::new();
        if params.path.trim().is_empty() {
            issues.push(ParamIssue::new("path", "is required: the model file to load (.obj, .gltf or .glb)"));
        } else if format_of(Path::new(&params.path)).is_none() {
            issues.push(ParamIssue::new(
                "path",
                format!("`{}` has an unknown extension; expected .obj, .gltf or .glb", params.path),
            ));
        }
        if let Some(animation) = &params.animation {
            if format_of(Path::new(&params.path)) == Some(Format::Obj) {
                issues.push(ParamIssue::new("animation", "needs a .gltf or .glb file: OBJ files carry no animations"));
            }
            if *animation == AnimationRef::Name(String::new()) {
                issues.push(ParamIssue::new("animation", "is an empty name; give an animation's name or index"));
            }
        }
        issues
    }

    fn reads_time(&self, params: &Self::Params) -> bool {
        params.animation.is_some()
    }

    fn outputs(&self, _params: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("scene", ValueKind::Scene, "the model's meshes in world space, and its cameras")]
    }

    fn run(&self, ctx: &Context, _inputs: &Inputs, params: &Self::Params) -> Result<Outputs, StageError> {
        let path = ctx.resolve(&params.path);
        let playback = params.animation.as_ref().map(|animation| Playback {
            animation: animation.clone(),
            after_end: params.after_end,
            time: ctx.frame().time(),
        });
        let scene = load_scene_at(ctx, &path, params.up, playback.as_ref())?;
        Ok(outputs([("scene", Value::Scene(Arc::new(scene)))]))
    }
}

/// The model formats `load_mesh` reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Wavefront OBJ.
    Obj,
    /// glTF 2.0, JSON or binary (the content decides).
    Gltf,
}

/// The format of `path` by its extension (case-insensitive).
pub fn format_of(path: &Path) -> Option<Format> {
    let ext = path.extension()?.to_str()?.to_ascii_lowercase();
    match ext.as_str() {
        "obj" => Some(Format::Obj),
        "gltf" | "glb" => Some(Format::Gltf),
        _ => None,
    }
}

/// Loads the model at `path` (already resolved) through `ctx` in its rest pose: `load_mesh`
/// without `animation`.
pub fn load_scene(ctx: &Context, path: &Path, up: UpAxis) -> Result<Scene, StageError> {
    load_scene_at(ctx, path, up, None)
}

/// Loads the model at `path` (already resolved) through `ctx`, posed by `playback` when given
/// (glTF only): the whole of `load_mesh`.
pub fn load_scene_at(ctx: &Context, path: &Path, up: UpAxis, playback: Option<&Playback>) -> Result<Scene, StageError> {
    let format = format_of(path)
        .ok_or_else(|| StageError::file(path, "unknown model format (by extension); expected .obj, .gltf or .glb"))?;
    let bytes = ctx.read_file(path)?;
    if bytes.is_empty() {
        return Err(StageError::file(path, "the file is empty"));
    }
    let mut scene = match format {
        Format::Obj if playback.is_some() => {
            return Err(StageError::param(
                "animation",
                format!(
                    "{}: an OBJ file carries no animations; `animation` needs a .gltf or .glb file",
                    path.display()
                ),
            ));
        }
        Format::Obj => crate::obj_load::load_obj(ctx, path, &bytes)?,
        Format::Gltf => crate::gltf_load::load_gltf(ctx, path, &bytes, playback)?,
    };
    ctx.check_cancelled()?;
    let dropped = sanitize(&mut scene.objects);
    if let Some(w) = dropped.warning(&path.display().to_string()) {
        ctx.warn(w);
    }
    if scene.triangle_count() == 0 {
        return Err(StageError::file(
            path,
            format!(
                "no triangles to draw (after dropping {} invalid triangle(s)); the file has no triangle \
                 faces, or only points/lines",
                dropped.triangles()
            ),
        ));
    }
    if up == UpAxis::Z {
        for object in &mut scene.objects {
            for p in object.positions.iter_mut().chain(object.rest.iter_mut()) {
                *p = z_up_to_y_up(*p);
            }
        }
        for camera in &mut scene.cameras {
            camera.eye = z_up_to_y_up_d(camera.eye);
            camera.forward = z_up_to_y_up_d(camera.forward);
            camera.up = z_up_to_y_up_d(camera.up);
        }
    }
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_validate_and_parse() {
        let s = LoadMesh;
        assert_eq!(s.validate(&LoadMeshParams::default())[0].param, "path");
        let p: LoadMeshParams = ron::from_str("(path: \"a.OBJ\", up: Z)").unwrap();
        assert_eq!(p.up, UpAxis::Z);
        assert!(s.validate(&p).is_empty());
        let bad = LoadMeshParams { path: "a.stl".into(), ..Default::default() };
        assert!(s.validate(&bad)[0].message.contains("unknown extension"));
        assert!(ron::from_str::<LoadMeshParams>("(path: \"a.obj\", scale: 2)").is_err());
        assert_eq!(regionink_core::DynStage::param_docs(&s).len(), 4);
        assert!(!s.reads_time(&p));
        let walk: LoadMeshParams =
            ron::from_str("(path: \"a.glb\", animation: Some(\"Walk\"), after_end: Hold)").unwrap();
        assert_eq!(walk.animation, Some(AnimationRef::Name("Walk".into())));
        assert_eq!(walk.after_end, AfterEnd::Hold);
        assert!(s.reads_time(&walk) && s.validate(&walk).is_empty());
        let obj =
            LoadMeshParams { path: "a.obj".into(), animation: Some(AnimationRef::Index(0)), ..Default::default() };
        assert_eq!(s.validate(&obj)[0].param, "animation");
        assert!(regionink_core::DynStage::param_docs(&s)[0].required);
    }

    #[test]
    fn z_up_obj_stands_on_y() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("z.obj");
        std::fs::write(&f, "v 0 0 0\nv 1 0 0\nv 0 1 3\nf 1 2 3\n").unwrap();
        let ctx = Context::detached("t", dir.path());
        let s = load_scene(&ctx, &f, UpAxis::Z).unwrap();
        let (lo, hi) = s.bounds().unwrap();
        assert_eq!((lo.y, hi.y), (0.0, 3.0));
        assert_eq!((lo.z, hi.z), (-1.0, 0.0));
    }

    #[test]
    fn unknown_extension_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let ctx = Context::detached("t", dir.path());
        let e = load_scene(&ctx, &dir.path().join("m.stl"), UpAxis::Y).unwrap_err();
        assert!(e.message.contains("m.stl") && e.message.contains("unknown model format"), "{}", e.message);
    }
}
