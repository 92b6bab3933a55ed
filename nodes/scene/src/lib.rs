//! Scene stages of regionink: where triangles and cameras come from, and the rasters the line
//! extraction samples.
//!
//! - [`load_mesh`]: OBJ (tobj) and glTF/GLB (gltf) files into a [`Scene`](regionink_core::Scene),
//!   every byte read through the stage `Context`; glTF animations sampled at the frame's time
//!   ([`animation`], with skins and morph targets in `deform`).
//! - [`procedural`]: a deterministic built-in mechanical part, several closed meshes.
//! - [`camera`]: the orbit camera of SPEC 1, an explicit look-at, or a camera from the file.
//! - [`render_buffers`]: a CPU rasterizer producing depth, normal and object-id buffers.
//!
//! **Invariant:** no stage here touches the file system except through its `Context`.
//!
//! **Invariant:** every `Scene` this crate produces has only finite vertices, in-range indices
//! and no triangle that repeats an index (see [`mesh_util::sanitize`]).

pub mod animation;
pub mod camera;
pub mod load_mesh;
pub mod mesh_util;
pub mod procedural;
pub mod reference;
pub mod render_buffers;

mod deform;
mod gltf_load;
mod gltf_materials;
mod obj_load;
mod obj_materials;
mod textures;

pub use camera::{CameraMode, CameraParams, CameraStage};
pub use load_mesh::{LoadMesh, LoadMeshParams, UpAxis};
pub use procedural::{Procedural, ProceduralParams};
pub use render_buffers::{RenderBuffers, RenderBuffersParams, rasterize_scene};

/// Registers the four scene stages: `load_mesh`, `procedural`, `camera`, `render_buffers`.
pub fn register(registry: &mut regionink_core::Registry) {
    registry.register(LoadMesh);
    registry.register(Procedural);
    registry.register(CameraStage);
    registry.register(RenderBuffers);
}

#[cfg(test)]
mod tests {
    #[test]
    fn registers_all_four_stages() {
        // `load_mesh` needs its `path`.
        let (names, problems) = regionink_core::Registry::check_registration(super::register, &["load_mesh"]);
        assert_eq!(names, ["camera", "load_mesh", "procedural", "render_buffers"]);
        assert_eq!(problems, Vec::<String>::new());
    }
}
