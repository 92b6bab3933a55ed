//! The reference data beside the repository, for tests and benchmarks: the third-party models
//! in `../shared/models` and Blender Freestyle's drawings of them in `../shared/freestyle`
//! (never copied into the repository). Absent on a machine without `../shared`: callers skip,
//! except under CI (`CI` set), where its absence is a failure, so a test cannot pass there by
//! skipping.

use std::path::{Path, PathBuf};

/// The models with a Freestyle drawing: (name, file inside `models/`).
pub const REFERENCE_MODELS: [(&str, &str); 9] = [
    ("Box", "Box/Box.glb"),
    ("Duck", "Duck/Duck.glb"),
    ("Fox", "Fox/Fox.glb"),
    ("GlassBrokenWindow", "GlassBrokenWindow/GlassBrokenWindow.glb"),
    ("GlassVaseFlowers", "GlassVaseFlowers/GlassVaseFlowers.glb"),
    ("Suzanne", "Suzanne/Suzanne.gltf"),
    ("plane_holes", "plane_holes/plane_holes.obj"),
    ("scorpion", "scorpion/scorpion_low_resolution.obj"),
    ("spot", "spot/spot.obj"),
];

/// `../shared/<name>` beside the repository, or `None` (with a printed note) when absent.
///
/// # Panics
/// Under CI (`CI` set) when the folder is absent: there, a test must not pass by skipping.
pub fn shared(name: &str) -> Option<PathBuf> {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared")).join(name);
    present_or_skipped(dir, std::env::var_os("CI").is_some())
}

fn present_or_skipped(dir: PathBuf, under_ci: bool) -> Option<PathBuf> {
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(
        !under_ci,
        "{} is absent, and under CI (CI is set) a test needing it must not pass by skipping",
        dir.display()
    );
    println!("note: {} is absent; skipping what needs it", dir.display());
    None
}

/// The models folder, when present.
pub fn models_dir() -> Option<PathBuf> {
    shared("models")
}

/// Every reference model loaded (Y up), in [`REFERENCE_MODELS`] order, when the models folder is
/// present.
///
/// # Panics
/// When a model does not load (the reference models are known good), or as [`shared`].
pub fn reference_scenes() -> Option<impl Iterator<Item = (&'static str, regionink_core::Scene)>> {
    let dir = models_dir()?;
    let ctx = regionink_core::Context::detached("reference", &dir);
    Some(REFERENCE_MODELS.into_iter().map(move |(name, file)| {
        let scene = crate::load_mesh::load_scene(&ctx, &dir.join(file), crate::UpAxis::Y);
        (name, scene.unwrap_or_else(|e| panic!("{name}: {}", e.message)))
    }))
}

/// The Freestyle drawings folder, when present.
pub fn freestyle_dir() -> Option<PathBuf> {
    shared("freestyle")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_absent_folder_is_skipped_outside_ci() {
        assert_eq!(present_or_skipped(PathBuf::from("/nonexistent/shared/models"), false), None);
        let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        assert_eq!(present_or_skipped(here.clone(), true), Some(here));
    }

    #[test]
    #[should_panic(expected = "must not pass by skipping")]
    fn an_absent_folder_is_a_failure_under_ci() {
        present_or_skipped(PathBuf::from("/nonexistent/shared/models"), true);
    }
}
