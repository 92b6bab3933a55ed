//! The crate graph matches ARCHITECTURE.md's map: reads `cargo metadata` and fails when a node
//! crate (a workspace member under `nodes/`) has a normal or build dependency on a regionink
//! crate its row of [`ALLOWED`] does not name. Dev-dependencies are free: a crate's tests may run
//! a whole pipeline.
//!
//! The rule, as ARCHITECTURE.md states it: node crates depend on the layers `regionink-core` and
//! `regionink-draw` only; the one exception is `regionink-planar`, which owns every algorithm
//! that builds or rebuilds a planar map, and which `regionink-optimize` and `regionink-stylize`
//! may use. `regionink-core` depends on `regionink-derive` (its proc macro) alone, which depends on none, `regionink-draw` on core alone, and
//! no node crate depends on the engine (`regionink`).

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Every regionink crate a node crate may depend on; a node crate not listed gets [`DEFAULT`].
const ALLOWED: &[(&str, &[&str])] = &[
    ("regionink-core", &["regionink-derive"]),
    ("regionink-derive", &[]),
    ("regionink-draw", &["regionink-core"]),
    ("regionink-optimize", &["regionink-core", "regionink-draw", "regionink-planar"]),
    ("regionink-stylize", &["regionink-core", "regionink-draw", "regionink-planar"]),
];

/// A stage crate's row: the two layers.
const DEFAULT: &[&str] = &["regionink-core", "regionink-draw"];

/// Every node crate's regionink dependencies (normal and build), by crate name.
fn node_crate_dependencies() -> BTreeMap<String, BTreeSet<String>> {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .current_dir(root)
        .output()
        .expect("cargo metadata runs");
    assert!(out.status.success(), "cargo metadata failed: {}", String::from_utf8_lossy(&out.stderr));
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON");
    let nodes = std::path::Path::new(root).join("nodes");
    let mut graph = BTreeMap::new();
    for package in meta["packages"].as_array().expect("packages") {
        let manifest = std::path::Path::new(package["manifest_path"].as_str().expect("manifest_path"));
        if !manifest.starts_with(&nodes) {
            continue;
        }
        let deps = package["dependencies"]
            .as_array()
            .expect("dependencies")
            .iter()
            .filter(|d| d["kind"].as_str() != Some("dev"))
            .filter_map(|d| d["name"].as_str())
            .filter(|name| name.starts_with("regionink"))
            .map(str::to_string)
            .collect();
        graph.insert(package["name"].as_str().expect("name").to_string(), deps);
    }
    graph
}

#[test]
fn node_crates_depend_only_on_what_the_map_allows() {
    let graph = node_crate_dependencies();
    for crate_name in ["regionink-core", "regionink-draw", "regionink-planar", "regionink-stylize"] {
        assert!(graph.contains_key(crate_name), "{crate_name} is not a node crate: {:?}", graph.keys());
    }
    for (name, _) in ALLOWED {
        assert!(graph.contains_key(*name), "ALLOWED names `{name}`, which is not a crate under nodes/");
    }
    let mut broken = Vec::new();
    for (name, deps) in &graph {
        let allowed = ALLOWED.iter().find(|(n, _)| n == name).map_or(DEFAULT, |(_, a)| a);
        for dep in deps.iter().filter(|d| !allowed.contains(&d.as_str())) {
            broken.push(format!("{name} -> {dep}"));
        }
    }
    assert!(
        broken.is_empty(),
        "node crates depend on crates ARCHITECTURE.md's map does not allow (node crates: core and draw only; \
         optimize and stylize also planar):\n  {}",
        broken.join("\n  ")
    );
}
