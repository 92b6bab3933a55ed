//! What a command does around the engine: its exit codes, the disk cache it opens, the Ctrl-C
//! flag, and the end of a run on the terminal (warnings, failures, the table, the report file).
//! Shared by `run` ([`crate::cli`]) and watch mode ([`crate::watch`]).

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::cache::{CacheKey, DiskCache};
use crate::engine::{RunReport, Status};

/// Exit code: a stage failed.
pub const EXIT_STAGE_FAILED: u8 = 1;
/// Exit code: the graph or the command line is invalid.
pub const EXIT_INVALID: u8 = 2;
/// Exit code: interrupted.
pub const EXIT_INTERRUPTED: u8 = 130;

/// Opens the disk cache bounded to `limit` bytes and authenticated with `key`, warning (not
/// failing) when it cannot be used.
pub fn open_cache(dir: Option<&Path>, limit: u64, key: Option<CacheKey>) -> Option<DiskCache> {
    let dir = dir?;
    match DiskCache::open(dir) {
        Ok(c) => Some(c.with_limit(Some(limit)).with_key(key)),
        Err(e) => {
            eprintln!("warning: cannot use the cache folder {}: {e}; running without a disk cache", dir.display());
            None
        }
    }
}

/// A cancel flag set by Ctrl-C (installed once per process).
pub fn interrupt_flag() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
        flag
    })
    .clone()
}

/// Prints a run's warnings and failures to stderr and, unless quiet, its table to stdout;
/// writes the report file. Returns the exit code the run deserves.
pub fn finish_run(report: &RunReport, report_path: Option<&Path>, quiet: bool) -> u8 {
    for w in &report.cache_warnings {
        eprintln!("warning: {w}");
    }
    for n in &report.nodes {
        for w in &n.warnings {
            eprintln!("warning: node `{}` ({}): {w}", n.name, n.stage);
        }
        if let Status::Failed(e) = &n.status {
            eprintln!("error: node `{}` ({}) failed: {e}", n.name, n.stage);
        }
    }
    if !quiet {
        println!("{}", report.table());
    }
    if let Some(path) = report_path {
        let text = serde_json::to_string_pretty(&report.to_json()).unwrap_or_default();
        if let Err(e) = regionink_core::context::write_atomic(path, text.as_bytes()) {
            eprintln!("error: cannot write the report {}: {e}", path.display());
            return EXIT_STAGE_FAILED;
        }
    }
    if report.cancelled() {
        EXIT_INTERRUPTED
    } else if report.failed() {
        EXIT_STAGE_FAILED
    } else {
        0
    }
}
