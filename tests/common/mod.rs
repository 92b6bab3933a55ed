//! Helpers shared by the integration tests.

#![allow(dead_code)]

pub mod watch;

use std::path::{Path, PathBuf};
use std::process::Command;

/// The `regionink` binary, independent of the user running the tests: no trusted folders (an
/// empty config folder, no `REGIONINK_TRUSTED`) and no cache key.
pub fn regionink() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_regionink"));
    c.env("XDG_CONFIG_HOME", "/nonexistent/regionink-tests-config")
        .env_remove("REGIONINK_TRUSTED")
        .env_remove("REGIONINK_CACHE_KEY");
    c
}

/// Whether a test that needs what this machine may lack (a program, the reference models, root)
/// must skip: `missing` says why it cannot run, `None` when it can. Outside CI it prints that
/// and the test passes; under CI (`CI` set, where `.ci/run` installs everything) it fails.
pub fn skip(test: &str, missing: Option<String>) -> bool {
    let Some(why) = missing else { return false };
    assert!(std::env::var_os("CI").is_none(), "CI must run the {test} test: {why}");
    eprintln!("skipped: {why}");
    true
}

/// Every file under `dir`, recursively (nothing when it does not exist).
pub fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() { out.extend(files_under(&p)) } else { out.push(p) }
        }
    }
    out
}
