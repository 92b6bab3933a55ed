//! `regionink batch JOBS.ron`: one graph run for many jobs, as a good citizen of render farms
//! and clusters rather than a scheduler of its own.
//!
//! - [`jobs`]: the jobs file, its tasks (a job, or one chunk of its frames), numbered in file
//!   order, and the [`Shard`] a process takes (`--shard I/N`, a Slurm array task, a
//!   Kubernetes Indexed Job's completion index).
//! - [`reports`]: each task's report in the reports folder, written when it starts
//!   (`running`) and when it ends (`done`, `failed`); what the reports say together
//!   (`--status`), and whether a task is done (re-running the command does only the rest).
//! - [`serve`]: `--status --serve`, a page on 127.0.0.1 following the reports folder.
//! - here: running a shard's tasks, `-j` at a time in this process, each with its own engine
//!   over the one disk cache. Processes share work only through that cache: a node one of them
//!   computed is a cache hit for every other, and a node two of them need at once is computed
//!   by one while the other waits ([`crate::cache::DiskCache::claim`]).
//!
//! A failing task does not stop the others; the batch's exit code says whether any failed.

pub mod jobs;
pub mod reports;
pub mod serve;

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use regionink_core::Registry;

pub use jobs::{JobsFile, Shard, Task};
use reports::{ReportStatus, TaskReport, TaskState};

use crate::cache::DiskCache;
use crate::engine::{Engine, RunOptions, Status};
use crate::progress::Progress;
use crate::trust::Permissions;

/// How a batch runs.
#[derive(Clone)]
pub struct BatchOptions {
    /// The tasks this process takes.
    pub shard: Shard,
    /// Tasks at once in this process.
    pub workers: usize,
    /// Nodes at once inside a task.
    pub jobs_per_task: usize,
    /// Run tasks that are done too.
    pub force: bool,
    /// No per-task lines (errors still go to stderr).
    pub quiet: bool,
    /// The bar over the tasks.
    pub progress: Progress,
    /// The shared disk cache.
    pub disk: Option<DiskCache>,
    /// What the graph may do.
    pub permissions: Permissions,
    /// Set to stop: running tasks are cancelled (their reports removed: they stay pending), no
    /// new one starts.
    pub cancel: Arc<AtomicBool>,
}

/// What a batch did.
#[derive(Clone, Debug, Default)]
pub struct BatchSummary {
    /// Tasks of the shard.
    pub tasks: usize,
    /// Tasks run now and done.
    pub ran: usize,
    /// Tasks already done (not run again).
    pub already_done: usize,
    /// Tasks that failed, with why.
    pub failed: Vec<(String, String)>,
    /// Tasks not finished because the batch was stopped.
    pub cancelled: usize,
}

/// Runs the tasks of `jobs` that `options.shard` takes and that are not done.
pub fn run_batch(registry: &Registry, jobs: &JobsFile, options: &BatchOptions) -> BatchSummary {
    let mine: Vec<&Task> = jobs.tasks.iter().filter(|t| options.shard.takes(t.index)).collect();
    let mut summary = BatchSummary { tasks: mine.len(), ..BatchSummary::default() };
    let mut todo = VecDeque::new();
    for task in mine {
        if !options.force && reports::state(jobs, task) == TaskState::Done {
            summary.already_done += 1;
        } else {
            todo.push_back(task);
        }
    }
    let total = todo.len();
    let bar = options.progress.tasks(total);
    let queue = Mutex::new(todo);
    let results = Mutex::new((summary, 0usize));
    let workers = options.workers.clamp(1, total.max(1));
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                let mut engine = Engine::new(registry.clone(), options.disk.clone());
                loop {
                    if options.cancel.load(Ordering::SeqCst) {
                        break;
                    }
                    let Some(task) = queue.lock().unwrap_or_else(|e| e.into_inner()).pop_front() else { break };
                    bar.say(&task.name);
                    let outcome = run_task(&mut engine, jobs, task, options);
                    bar.done();
                    let mut guard = results.lock().unwrap_or_else(|e| e.into_inner());
                    let (summary, finished) = &mut *guard;
                    *finished += 1;
                    let counter = format!("[{}/{total}]", *finished);
                    match outcome {
                        None => summary.cancelled += 1,
                        Some(report) if report.status == ReportStatus::Done => {
                            summary.ran += 1;
                            if !options.quiet {
                                crate::console::outln!(
                                    "{counter} {}: done in {:.2} s ({})",
                                    task.name,
                                    report.seconds.unwrap_or(0.0),
                                    node_counts(&report)
                                );
                            }
                        }
                        Some(report) => {
                            let why = report.error.clone().unwrap_or_else(|| "failed".into());
                            eprintln!("{counter} {}: failed: {why}", task.name);
                            summary.failed.push((task.name.clone(), why));
                        }
                    }
                }
            });
        }
    });
    let (mut summary, _) = results.into_inner().unwrap_or_else(|e| e.into_inner());
    summary.cancelled += queue.into_inner().unwrap_or_else(|e| e.into_inner()).len();
    summary
}

/// "3 ran, 5 cached" of a task's nodes.
fn node_counts(report: &TaskReport) -> String {
    let nodes = report.nodes.as_array().map(Vec::as_slice).unwrap_or_default();
    let count = |w: &str| nodes.iter().filter(|n| n["status"] == w).count();
    format!("{} node runs: {} ran, {} cached", nodes.len(), count("ran"), count("cached"))
}

/// Runs one task, its report written when it starts and when it ends; `None` when the batch
/// was stopped before it finished (its report is removed: it is pending again).
fn run_task(engine: &mut Engine, jobs: &JobsFile, task: &Task, options: &BatchOptions) -> Option<TaskReport> {
    let path = reports::report_path(jobs, task);
    let job = &jobs.jobs[task.job];
    let mut report = TaskReport {
        task: task.name.clone(),
        index: task.index,
        job: job.name.clone(),
        frames: task.frames.map(|f| [f.start, f.end]),
        status: ReportStatus::Running,
        error: None,
        host: reports::host_name(),
        pid: std::process::id(),
        started: reports::now(),
        seconds: None,
        fingerprint: reports::fingerprint(jobs, task),
        reads: Vec::new(),
        writes: Vec::new(),
        nodes: serde_json::Value::Array(Vec::new()),
    };
    let started = std::time::Instant::now();
    if let Err(e) = reports::write_report(&path, &report) {
        report.status = ReportStatus::Failed;
        report.error = Some(format!("cannot write its report {}: {e}", path.display()));
        return Some(report);
    }
    let overrides = jobs.overrides(task);
    let loaded = crate::graph::sequence::load_job(
        &jobs.graph,
        engine.registry(),
        &overrides,
        &options.permissions,
        task.frames,
        Some(&job.name),
    );
    let finish = |mut report: TaskReport| {
        report.seconds = Some((started.elapsed().as_secs_f64() * 1e3).round() / 1e3);
        if let Err(e) = reports::write_report(&path, &report) {
            report.status = ReportStatus::Failed;
            report.error = Some(format!("cannot write its report {}: {e}", path.display()));
        }
        Some(report)
    };
    let sequence = match loaded {
        Ok(s) => s,
        Err(problems) => {
            report.status = ReportStatus::Failed;
            let first = problems.0.first().map_or("", |d| d.message.as_str());
            report.error = Some(format!("the graph is not valid for this job: {first}\n{}", problems.render(false)));
            return finish(report);
        }
    };
    let run_options = RunOptions {
        jobs: options.jobs_per_task.max(1),
        progress: Progress::Hidden,
        cancel: options.cancel.clone(),
        ..RunOptions::default()
    };
    let run = match engine.run_frames(&sequence, &run_options, |_, _| !options.cancel.load(Ordering::SeqCst)) {
        Ok(run) => run,
        Err(e) => {
            report.status = ReportStatus::Failed;
            report.error = Some(e.to_string());
            return finish(report);
        }
    };
    if run.cancelled() || options.cancel.load(Ordering::SeqCst) {
        let _ = std::fs::remove_file(&path);
        return None;
    }
    let json = run.to_json();
    report.nodes = json["nodes"].clone();
    report.reads = run.reads.iter().map(Into::into).collect();
    report.writes = run.nodes.iter().flat_map(|n| &n.writes).map(Into::into).collect();
    report.writes.sort_by(|a, b| a.path.cmp(&b.path));
    report.writes.dedup();
    let failure = run.nodes.iter().find_map(|n| match &n.status {
        Status::Failed(e) => Some(format!("node `{}` ({}) at frame {} failed: {e}", n.name, n.stage, n.frame)),
        _ => None,
    });
    report.status = if failure.is_some() { ReportStatus::Failed } else { ReportStatus::Done };
    report.error = failure;
    finish(report)
}
