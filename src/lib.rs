//! regionink: the engine and the CLI.
//!
//! A graph file (RON) names nodes, each a [`regionink_core::Stage`] with parameters and inputs.
//! [`graph`] turns the file into a validated DAG, [`engine`] evaluates it lazily with
//! content-keyed caching ([`cache`] on disk), [`watch`] re-runs it when its files change ([`preview`]
//! shows it live in the browser), [`batch`] runs it for many jobs on farms and clusters, and [`cli`] is the command line. Stages live in the `nodes/` crates; [`builtin_registry`] collects them.

pub mod batch;
pub mod cache;
pub mod cli;
pub mod console;
pub mod diagnostics;
pub mod engine;
pub mod flicker;
pub mod graph;
pub mod http;
pub mod preview;
pub mod progress;
pub mod snapshots;
pub mod trust;
pub mod watch;

/// Every built-in stage.
pub fn builtin_registry() -> regionink_core::Registry {
    let mut registry = regionink_core::Registry::new();
    regionink_scene::register(&mut registry);
    regionink_io::register(&mut registry);
    regionink_lines::register(&mut registry);
    regionink_planar::register(&mut registry);
    regionink_optimize::register(&mut registry);
    regionink_stylize::register(&mut registry);
    registry
}
