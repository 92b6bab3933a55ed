//! Watch mode: evaluate, then re-evaluate whenever the graph file or a file a node read (or
//! tried to read) changes, until Ctrl-C.
//!
//! The watcher sits at the edge of the program: it watches the *folders* of those files (an
//! editor that saves by write-then-rename replaces the file, which would end a watch on the
//! file itself) and filters events by path. The engine and its in-memory cache live across
//! runs, so only nodes whose keys changed recompute. A broken edit prints its located errors
//! and keeps the last good outputs; the next good edit resumes.
//!
//! With `--serve`, a [`Preview`] follows every step (graph refused, run started, node
//! computing, run finished) and a loopback server shows it in the browser ([`crate::preview`]).
//! The page's overrides (its tuning, [`crate::preview::tune`]) join the command line's `--set`s
//! at every load; a change of them wakes the loop at once through the same channel as the file
//! watcher's events (no poll, no debounce), and an edit of the graph file while they are
//! pending is told to the preview, which shows it instead of merging.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Duration;

use notify::RecursiveMode;
use notify_debouncer_full::new_debouncer;
use regionink_core::Registry;

use crate::console::{EXIT_INVALID, finish_run, interrupt_flag, open_cache, print_diagnostics};
use crate::diagnostics::Diagnostics;
use crate::engine::{Engine, RunOptions};
use crate::graph::{self, FrameRange, Override, Sequence};
use crate::preview::Preview;
use crate::preview::server::PreviewServer;
use crate::preview::tune::Tuner;
use crate::progress::Progress;
use crate::trust::Permissions;

/// A status line of watch mode on stderr (stdout keeps the runs' tables), unless `--quiet`.
macro_rules! status {
    ($quiet:expr, $($arg:tt)*) => {
        if !$quiet {
            eprintln!($($arg)*);
        }
    };
}

/// What watch mode runs, and how (the options of `run`, and the preview).
pub struct WatchOptions {
    /// `--target` nodes.
    pub targets: Vec<String>,
    /// `--report` file.
    pub report: Option<PathBuf>,
    /// Disk cache folder, `None` for none.
    pub cache_dir: Option<PathBuf>,
    /// Disk cache size bound (bytes).
    pub cache_max: u64,
    /// `--quiet`.
    pub quiet: bool,
    /// Worker threads.
    pub jobs: Option<usize>,
    /// `--set` arguments that did not parse (reported by watch on start).
    pub bad_overrides: Option<Diagnostics>,
    /// `--serve`: the live preview's port.
    pub serve: Option<u16>,
    /// What the user allowed the graph (read once, when watch mode starts).
    pub permissions: Permissions,
    /// `--frames`: the frames drawn after each change (else the graph's `frames`, else 0).
    pub frames: Option<FrameRange>,
}

/// What wakes the watch loop: the file watcher's events, or a change of the page's overrides.
enum Wake {
    Files(notify_debouncer_full::DebounceEventResult),
    Page,
}

/// What a wait for a change found: files, or the page (`Page`).
#[derive(Debug)]
enum Change {
    Files(BTreeSet<PathBuf>),
    Page,
}

/// A path with its folder resolved (symlinks, `..`), so event paths and dependency paths compare.
fn normalize(path: &Path) -> PathBuf {
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    match (absolute.parent(), absolute.file_name()) {
        (Some(dir), Some(name)) => std::fs::canonicalize(dir).map(|d| d.join(name)).unwrap_or(absolute),
        _ => absolute,
    }
}

/// The nearest existing folder holding `path` (a missing model's folder may not exist yet).
fn watch_dir(path: &Path) -> Option<PathBuf> {
    let mut dir = path.parent()?.to_path_buf();
    while !dir.is_dir() {
        dir = dir.parent()?.to_path_buf();
    }
    std::fs::canonicalize(&dir).ok()
}

/// Runs watch mode; returns the exit code (0 after Ctrl-C).
pub fn watch(registry: Registry, graph_path: &Path, overrides: &[Override], options: &WatchOptions) -> u8 {
    if let Some(d) = &options.bad_overrides {
        print_diagnostics(d);
        return EXIT_INVALID;
    }
    let interrupted = interrupt_flag();
    crate::console::limit_threads(options.jobs);
    let preview = if options.serve.is_some() { Preview::new(graph_path) } else { Preview::off(graph_path) };
    // Dropped at the end of watch mode, which stops the server.
    let _server = match options.serve {
        Some(port) => match PreviewServer::start(preview.clone(), port) {
            Ok(server) => {
                eprintln!("[watch] preview: {}", server.url());
                Some(server)
            }
            Err(e) => {
                eprintln!("error: {e}; choose another port with --port");
                return EXIT_INVALID;
            }
        },
        None => None,
    };
    let key = match crate::cache::CacheKey::from_env() {
        Ok(key) => key,
        Err(e) => {
            eprintln!("error: {e}");
            return EXIT_INVALID;
        }
    };
    let mut engine = Engine::new(registry, open_cache(options.cache_dir.as_deref(), options.cache_max, key));
    // One channel for the watcher and the page, so a page change wakes the loop at once.
    let (tx, rx) = crossbeam_channel::unbounded::<Wake>();
    if options.serve.is_some() {
        let tuner = Tuner {
            graph_path: graph_path.to_path_buf(),
            registry: engine.registry().clone(),
            cli: overrides.to_vec(),
            permissions: options.permissions.clone(),
            frames: options.frames,
        };
        let page_tx = tx.clone();
        preview.enable_tuning(
            tuner,
            std::sync::Arc::new(move || {
                let _ = page_tx.send(Wake::Page);
            }),
        );
    }
    let files_tx = tx.clone();
    let handler = move |res: notify_debouncer_full::DebounceEventResult| {
        let _ = files_tx.send(Wake::Files(res));
    };
    drop(tx);
    let mut debouncer = match new_debouncer(Duration::from_millis(100), None, handler) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("error: cannot start the file watcher: {e}");
            return EXIT_INVALID;
        }
    };
    let graph_file = normalize(graph_path);
    let mut deps: BTreeSet<PathBuf> = BTreeSet::from([graph_file.clone()]);
    let mut dirs: BTreeSet<PathBuf> = BTreeSet::new();
    let mut run_options = RunOptions { targets: options.targets.clone(), ..RunOptions::default() };
    if let Some(j) = options.jobs {
        run_options.jobs = j.max(1);
    }
    run_options.progress = Progress::for_terminal(options.quiet);
    run_options.cancel = interrupted.clone();
    if options.serve.is_some() {
        let p = preview.clone();
        run_options.on_start = Some(std::sync::Arc::new(move |node: &str| p.node_started(node)));
    }
    let mut run = 0u64;
    let mut last_report: Option<crate::engine::RunReport> = None;
    // The graph's folder is watched from the start, so edits during the first run are seen.
    if let Some(dir) = watch_dir(&graph_file)
        && debouncer.watch(&dir, RecursiveMode::NonRecursive).is_ok()
    {
        dirs.insert(dir);
    }
    loop {
        run += 1;
        let all_overrides = preview.overrides(overrides);
        let step =
            Step { graph_path, overrides: &all_overrides, options, run_options: &run_options, preview: &preview };
        let mut pending: Option<Change> = None;
        // Between the frames of a range, a change to what the frames read stops the rest.
        let mut changed_meanwhile = |report: &crate::engine::RunReport| {
            let watched: BTreeSet<PathBuf> =
                report.watched.iter().map(|p| normalize(p)).chain(deps.iter().cloned()).collect();
            while let Ok(wake) = rx.try_recv() {
                match wake {
                    Wake::Files(Ok(events)) => {
                        let hits = hits(&events, &watched);
                        if hits.contains(&graph_file) {
                            preview.graph_file_changed();
                        }
                        if !hits.is_empty() {
                            match &mut pending {
                                Some(Change::Files(p)) => p.extend(hits),
                                _ => pending = Some(Change::Files(hits)),
                            }
                        }
                    }
                    Wake::Files(Err(_)) => {}
                    Wake::Page => {
                        if pending.is_none() {
                            pending = Some(Change::Page);
                        }
                    }
                }
            }
            pending.is_none()
        };
        if let Some(report) = run_once(&mut engine, &step, run, &mut changed_meanwhile) {
            deps = report.watched.iter().map(|p| normalize(p)).collect();
            deps.insert(graph_file.clone());
            last_report = Some(report);
        } else {
            // The graph did not load: what may need fixing includes its group files.
            deps.extend(graph::groups::listed_files(graph_path).iter().map(|p| normalize(p)));
        }
        if interrupted.load(Ordering::SeqCst) {
            break;
        }
        let wanted: BTreeSet<PathBuf> = deps.iter().filter_map(|p| watch_dir(p)).collect();
        for dir in dirs.difference(&wanted) {
            let _ = debouncer.unwatch(dir);
        }
        for dir in wanted.difference(&dirs) {
            if let Err(e) = debouncer.watch(dir, RecursiveMode::NonRecursive) {
                eprintln!("warning: cannot watch {}: {e}", dir.display());
            }
        }
        dirs = wanted;
        status!(options.quiet, "[watch] watching {} file(s); Ctrl-C to stop", deps.len());
        // A file that changed while the run read it (before its folder was watched) is a change.
        let stale: BTreeSet<PathBuf> = last_report
            .as_ref()
            .map_or_else(BTreeSet::new, |report| Engine::changed_reads(report).iter().map(|p| normalize(p)).collect());
        // Wait for a change to one of the files.
        let changed = if let Some(p) = pending {
            Some(p)
        } else if !stale.is_empty() {
            Some(Change::Files(stale))
        } else {
            wait_for_change(&rx, &deps, &graph_file, &preview, &interrupted)
        };
        let Some(changed) = changed else { break };
        match changed {
            Change::Files(changed) => {
                // Let a burst of saves settle, then take everything that arrived (a page change
                // among them is read at the next load anyway).
                std::thread::sleep(Duration::from_millis(50));
                while let Ok(wake) = rx.try_recv() {
                    if let Wake::Files(Ok(events)) = wake
                        && hits(&events, &deps).contains(&graph_file)
                    {
                        preview.graph_file_changed();
                    }
                }
                let names: Vec<String> = changed.iter().map(|p| p.display().to_string()).collect();
                status!(options.quiet, "[watch] changed: {}", names.join(", "));
            }
            Change::Page => {
                // Page changes in a burst (a slider dragged) are all read at the next load.
                while let Ok(Wake::Page) = rx.try_recv() {}
                status!(options.quiet, "[watch] changed: the preview page's overrides");
            }
        }
    }
    status!(options.quiet, "[watch] stopped");
    0
}

/// What one step of watch mode runs.
struct Step<'a> {
    graph_path: &'a Path,
    overrides: &'a [Override],
    options: &'a WatchOptions,
    run_options: &'a RunOptions,
    preview: &'a Preview,
}

/// Loads the graph and runs it once, printing (and showing in the preview) how it went; the
/// report when it ran. Over a range of frames the first frame is run and reported first, then
/// the others in order while `go_on` says so (it is asked after each frame).
fn run_once(
    engine: &mut Engine,
    step: &Step,
    run: u64,
    go_on: &mut dyn FnMut(&crate::engine::RunReport) -> bool,
) -> Option<crate::engine::RunReport> {
    let options = step.options;
    match graph::load_sequence(step.graph_path, engine.registry(), step.overrides, &options.permissions, options.frames)
        .map(|s| (s.graphs[0].clone(), s))
    {
        Err(diagnostics) => {
            print_diagnostics(&diagnostics);
            step.preview.graph_invalid(run, diagnostics.to_string());
            status!(
                options.quiet,
                "[watch] run {run}: the graph is invalid; the last good outputs stay; waiting for a fix"
            );
        }
        Ok((g, all)) => {
            step.preview.run_started(run, &g);
            match engine.run_frame(&all, &g, step.run_options) {
                Err(e) => {
                    eprintln!("error: {e}");
                    step.preview.run_refused(run, e.to_string());
                    status!(options.quiet, "[watch] run {run}: cannot run; waiting for a fix");
                }
                Ok(mut report) => {
                    // A group file's edit is a change of the graph.
                    report.watched.extend(g.group_files.iter().cloned());
                    // Before the terminal's report, so the page is current once it is printed.
                    step.preview.run_finished(&report, engine);
                    let code = finish_run(&report, options.report.as_deref(), options.quiet);
                    let recomputed = report.recomputed();
                    let cached = report.nodes.len() - recomputed.len();
                    let outcome = if code == 0 { "ok" } else { "FAILED" };
                    let frame = if all.graphs.len() < 2 { String::new() } else { format!(" frame {}", g.frame.frame) };
                    status!(
                        options.quiet,
                        "[watch] run {run}:{frame} {outcome}; recomputed {} node(s): [{}]; {cached} unchanged; {:.3} s",
                        recomputed.len(),
                        recomputed.join(", "),
                        report.seconds
                    );
                    if all.graphs.len() < 2 || code != 0 || !go_on(&report) {
                        return Some(report);
                    }
                    return Some(run_rest(engine, step, run, report, &all, go_on));
                }
            }
        }
    }
    None
}

/// The whole range once its first frame is on disk (that frame is cached by then, so it costs
/// nothing; a sink that gathers every frame, `write_animation`, needs it).
fn run_rest(
    engine: &mut Engine,
    step: &Step,
    run: u64,
    first: crate::engine::RunReport,
    all: &Sequence,
    go_on: &mut dyn FnMut(&crate::engine::RunReport) -> bool,
) -> crate::engine::RunReport {
    let quiet = step.options.quiet;
    let total = all.graphs.len();
    let mut frames_seen = 0;
    let first_frame = all.range.start;
    let ran = engine.run_frames(all, step.run_options, |r, engine| {
        step.preview.frame_finished(r, engine, first_frame + frames_seen);
        frames_seen += 1;
        // The first frame was asked about already.
        frames_seen == 1 || go_on(r)
    });
    match ran {
        Err(e) => {
            eprintln!("error: {e}");
            first
        }
        Ok(report) => {
            let drawn = report.frames().into_iter().filter(|&f| all.range.contains(f)).count();
            let code = finish_run(&report, step.options.report.as_deref(), true);
            let outcome = if code != 0 {
                "FAILED"
            } else if drawn < total {
                "stopped by a change"
            } else {
                "ok"
            };
            status!(
                quiet,
                "[watch] run {run}: frames {}: {outcome}; {drawn} of {total} frame(s) drawn; {:.3} s",
                all.range,
                report.seconds
            );
            report
        }
    }
}

/// The files among `deps` that `events` touched.
fn hits(events: &[notify_debouncer_full::DebouncedEvent], deps: &BTreeSet<PathBuf>) -> BTreeSet<PathBuf> {
    events.iter().flat_map(|e| e.paths.iter()).map(|p| normalize(p)).filter(|p| deps.contains(p)).collect()
}

/// Waits until a file among `deps` changes (its paths) or the page's overrides do, or Ctrl-C
/// (`None`). The timeout only polls Ctrl-C: both kinds of change arrive on `rx` at once.
fn wait_for_change(
    rx: &crossbeam_channel::Receiver<Wake>,
    deps: &BTreeSet<PathBuf>,
    graph_file: &Path,
    preview: &Preview,
    interrupted: &std::sync::atomic::AtomicBool,
) -> Option<Change> {
    loop {
        if interrupted.load(Ordering::SeqCst) {
            return None;
        }
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(Wake::Files(Ok(events))) => {
                let hits = hits(&events, deps);
                if hits.contains(graph_file) {
                    preview.graph_file_changed();
                }
                if !hits.is_empty() {
                    return Some(Change::Files(hits));
                }
            }
            Ok(Wake::Files(Err(errors))) => {
                for e in errors {
                    eprintln!("warning: file watcher: {e}");
                }
            }
            Ok(Wake::Page) => return Some(Change::Page),
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
            Err(crossbeam_channel::RecvTimeoutError::Disconnected) => return None,
        }
    }
}
