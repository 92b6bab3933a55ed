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
