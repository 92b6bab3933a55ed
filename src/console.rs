//! What a command does around the engine: its exit codes, the disk cache it opens, the Ctrl-C
//! flag, and the end of a run on the terminal (warnings, failures, the table, the report file).
//! Shared by `run` ([`crate::cli`]) and watch mode ([`crate::watch`]).

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use std::io::IsTerminal;
use std::sync::OnceLock;

use crate::cache::{CacheKey, DiskCache};
use crate::diagnostics::{Diagnostic, Diagnostics};
use crate::engine::{RunReport, Status};

/// When diagnostics are in colour (`--color`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum ColourChoice {
    /// On a terminal, unless `NO_COLOR` is set.
    #[default]
    Auto,
    /// Always.
    Always,
    /// Never.
    Never,
}

/// How problems are printed (`--message-format`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum MessageFormat {
    /// For people: located, with the source line.
    #[default]
    Human,
    /// For editors: one JSON object a line on stderr (`severity`, `message`, `file`, `line`,
    /// `column`, ...).
    Json,
}

static OUTPUT: OnceLock<(ColourChoice, MessageFormat)> = OnceLock::new();

/// Sets how this process prints problems (once, from the command line).
pub fn set_output(colour: ColourChoice, format: MessageFormat) {
    let _ = OUTPUT.set((colour, format));
}

fn output() -> (ColourChoice, MessageFormat) {
    OUTPUT.get().copied().unwrap_or_default()
}

/// Whether stderr gets colour.
fn colour() -> bool {
    match output().0 {
        ColourChoice::Always => true,
        ColourChoice::Never => false,
        ColourChoice::Auto => {
            std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty()) && std::io::stderr().is_terminal()
        }
    }
}

/// Prints problems to stderr, as `--color` and `--message-format` say.
pub fn print_diagnostics(problems: &Diagnostics) {
    match output().1 {
        MessageFormat::Human => eprintln!("{}", problems.render(colour())),
        MessageFormat::Json => eprintln!("{}", problems.to_json_lines()),
    }
}

/// Prints a problem that has no place in a file (a failed node, a warning) to stderr; `node`
/// names the node it is about, if any.
fn print_event(severity: &str, node: Option<(&str, &str)>, message: &str) {
    match output().1 {
        MessageFormat::Human => match node {
            Some((name, stage)) if severity == "error" => eprintln!("error: node `{name}` ({stage}) failed: {message}"),
            Some((name, stage)) => eprintln!("{severity}: node `{name}` ({stage}): {message}"),
            None => eprintln!("{severity}: {message}"),
        },
        MessageFormat::Json => {
            let mut o = serde_json::json!({ "severity": severity, "message": message });
            if let Some((name, stage)) = node {
                o["node"] = serde_json::json!(name);
                o["stage"] = serde_json::json!(stage);
            }
            eprintln!("{o}");
        }
    }
}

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

/// Writes to stdout. A closed pipe (`regionink nodes | head`) ends the process quietly, as
/// Unix tools do, rather than in a panic.
pub fn emit(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: cannot write to stdout: {e}");
        std::process::exit(i32::from(EXIT_STAGE_FAILED));
    }
}

/// `println!` through [`emit`].
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::console::emit(&format!("{}\n", format_args!($($arg)*)))
    };
}
pub(crate) use outln;

/// Bounds the threads stages use inside (rayon's pool) to `jobs`, as `--jobs` promises; with
/// `None`, rayon's own default (the number of cores).
pub fn limit_threads(jobs: Option<usize>) {
    if let Some(j) = jobs {
        // Fails only when the pool already exists (a second call): the first bound stays.
        let _ = rayon::ThreadPoolBuilder::new().num_threads(j.max(1)).build_global();
    }
}

/// A cancel flag set by Ctrl-C (installed once per process). The first Ctrl-C asks the run to
/// stop cleanly (stages see it between units of work, external programs are killed); a second
/// one exits at once with [`EXIT_INTERRUPTED`].
pub fn interrupt_flag() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        let _ = ctrlc::set_handler(move || {
            if f.swap(true, Ordering::SeqCst) {
                eprintln!("interrupted twice: exiting now");
                regionink_io::exec::kill_running_programs();
                std::process::exit(i32::from(EXIT_INTERRUPTED));
            }
        });
        flag
    })
    .clone()
}

/// Prints a run's warnings and failures to stderr and, unless quiet, its table to stdout;
/// writes the report file. Returns the exit code the run deserves.
pub fn finish_run(report: &RunReport, report_path: Option<&Path>, quiet: bool) -> u8 {
    for w in &report.cache_warnings {
        print_event("warning", None, w);
    }
    for n in &report.nodes {
        for w in &n.warnings {
            print_event("warning", Some((&n.name, &n.stage)), w);
        }
        if let Status::Failed(e) = &n.status {
            match &n.location {
                Some(at) => print_diagnostics(&Diagnostics(vec![
                    Diagnostic::new(format!("node `{}` ({}) failed: {e}", n.name, n.stage)).at(Some(at.clone())),
                ])),
                None => print_event("error", Some((&n.name, &n.stage)), e),
            }
        }
    }
    if !quiet {
        outln!("{}", report.table());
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
