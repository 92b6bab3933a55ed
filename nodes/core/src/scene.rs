//! `Scene`: triangle meshes in world space, and the cameras a file carried.

use glam::{DVec3, Vec2, Vec3};

use crate::material::{Material, Texture};
use serde::{Deserialize, Serialize};

/// One object: a triangle mesh in world space (node transforms already applied).
///
/// Positions are as loaded (not welded); stages that need adjacency weld them by position.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshObject {
    /// The object's name (OBJ group or glTF node/mesh name), for messages and SVG ids.
    pub name: String,
    /// Vertex positions in world space.
    pub positions: Vec<Vec3>,
    /// Triangles as indices into `positions`, counter-clockwise seen from the front.
    #[serde(with = "crate::pod")]
    pub triangles: Vec<[u32; 3]>,
    /// Per vertex, where it is in the scene's rest pose (no animation playing: no skin, no
    /// morph, every node at its stored transform), when an animation moved it; empty when the
    /// positions are the rest pose. What is attached to the surface (surface-space noise)
    /// follows these, so it moves with the object however the animation deforms it.
    #[serde(default)]
    pub rest: Vec<Vec3>,
    /// Per vertex, the texture coordinates its material's base colour texture reads (the UV set
    /// that texture names); empty when the object has none.
    #[serde(default)]
    pub uvs: Vec<Vec2>,
    /// Per triangle, its material as an index into [`Scene::materials`]; empty when the object
    /// has no material (each triangle then has glTF's default material, white).
    #[serde(default, with = "crate::pod")]
    pub triangle_materials: Vec<u32>,
}

impl MeshObject {
    /// Triangle `t`'s material index into [`Scene::materials`], `None` for the default material.
    pub fn material_of(&self, t: usize) -> Option<u32> {
        self.triangle_materials.get(t).copied()
    }

    /// Vertex `i`'s texture coordinates (zero when the object has none).
    pub fn uv(&self, i: u32) -> Vec2 {
        self.uvs.get(i as usize).copied().unwrap_or(Vec2::ZERO)
    }

    /// Vertex `i`'s rest-pose position (its position when the object is not animated).
    pub fn rest_position(&self, i: u32) -> Option<Vec3> {
        let i = i as usize;
        if self.rest.len() == self.positions.len() { self.rest.get(i) } else { self.positions.get(i) }.copied()
    }
}

/// A camera stored in a model file (glTF), in world space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneCamera {
    /// The camera's node name, or its index when unnamed.
    pub name: String,
    /// Eye position.
    pub eye: DVec3,
    /// Unit view direction (the camera's local -Z in world space).
    pub forward: DVec3,
    /// Unit up direction (the camera's local +Y in world space).
    pub up: DVec3,
    /// Vertical field of view in degrees; `None` for an orthographic camera.
    pub yfov_deg: Option<f64>,
}

/// Everything a model file or the procedural generator produced.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// The meshes, one per object.
    pub objects: Vec<MeshObject>,
    /// Cameras found in the file, in file order.
    pub cameras: Vec<SceneCamera>,
    /// The materials the objects' triangles name ([`MeshObject::triangle_materials`]).
    #[serde(default)]
    pub materials: Vec<Material>,
    /// The texture images the materials sample.
    #[serde(default)]
    pub textures: Vec<Texture>,
}

impl Scene {
    /// Whether any triangle has a material of its own (else every surface is the default white).
    pub fn has_materials(&self) -> bool {
        !self.materials.is_empty() && self.objects.iter().any(|o| !o.triangle_materials.is_empty())
    }

    /// The linear RGBA base colour of `object`'s triangle `t` at texture coordinates `uv`
    /// ([`Material::base_colour_at`]); the default material's white when it has none.
    pub fn base_colour(&self, object: &MeshObject, t: usize, uv: Vec2, minifying: bool) -> [f32; 4] {
        match object.material_of(t).and_then(|m| self.materials.get(m as usize)) {
            Some(m) => m.base_colour_at(&self.textures, uv, minifying),
            None => Material::default().base_colour,
        }
    }

    /// Total triangle count over all objects.
    pub fn triangle_count(&self) -> usize {
        self.objects.iter().map(|o| o.triangles.len()).sum()
    }

    /// Total stored vertex count over all objects.
    pub fn vertex_count(&self) -> usize {
        self.objects.iter().map(|o| o.positions.len()).sum()
    }

    /// The axis-aligned bounding box of all vertices referenced by a triangle, in world space,
    /// or `None` for an empty scene.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        self.bounds_by(|object, i| object.positions.get(i as usize).copied())
    }

    /// [`Scene::bounds`] of the rest pose ([`MeshObject::rest_position`]).
    pub fn rest_bounds(&self) -> Option<(Vec3, Vec3)> {
        self.bounds_by(MeshObject::rest_position)
    }

    fn bounds_by(&self, position: impl Fn(&MeshObject, u32) -> Option<Vec3>) -> Option<(Vec3, Vec3)> {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        let mut any = false;
        for object in &self.objects {
            for tri in &object.triangles {
                for &i in tri {
                    if let Some(p) = position(object, i) {
                        lo = lo.min(p);
                        hi = hi.max(p);
                        any = true;
                    }
                }
            }
        }
        any.then_some((lo, hi))
    }

    /// The eight corners of [`Scene::bounds`] (corner `i` takes `hi` on axis `k` where bit `k`
    /// of `i` is set), and the box's diagonal length.
    pub fn bounding_corners(&self) -> Option<([glam::DVec3; 8], f64)> {
        let (lo, hi) = self.bounds()?;
        let (lo, hi) = (lo.as_dvec3(), hi.as_dvec3());
        let pick = |i: usize, k: usize, l: f64, h: f64| if i & (1 << k) == 0 { l } else { h };
        let corners = std::array::from_fn(|i| {
            glam::DVec3::new(pick(i, 0, lo.x, hi.x), pick(i, 1, lo.y, hi.y), pick(i, 2, lo.z, hi.z))
        });
        Some((corners, (hi - lo).length()))
    }
}
