//! Each task's report (`REPORTS/{task}.json`) and what the reports say together: which tasks
//! are done, failed, running, stale or pending.
//!
//! A task is *done* while its report says so for the same task definition (the fingerprint:
//! the graph file, the job's overrides and frames, the regionink version) and every file its
//! run read or wrote still has the content it had. Anything else is run again by the next
//! `batch` of the same file.

use std::path::{Path, PathBuf};

use regionink_core::{FileRecord, hex};
use serde::{Deserialize, Serialize};

use super::jobs::{JobsFile, Task};

/// How a task stands in its report.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReportStatus {
    /// Started and not finished (or its process died).
    Running,
    /// Every node ran or came from the cache.
    Done,
    /// A node failed (or the graph was invalid for this job).
    Failed,
}

/// A file a task read or wrote, with the hash of its content then.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileHash {
    pub path: PathBuf,
    pub hash: String,
}

impl From<&FileRecord> for FileHash {
    fn from(r: &FileRecord) -> Self {
        Self { path: r.path.clone(), hash: hex(&r.hash) }
    }
}

/// One task's report, as written to `REPORTS/{task}.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TaskReport {
    /// The task's name (`JOB` or `JOB.A-B`).
    pub task: String,
    /// Its number in the jobs file.
    pub index: usize,
    /// Its job.
    pub job: String,
    /// The frames it draws (`null`: the graph's own).
    pub frames: Option<[i64; 2]>,
    pub status: ReportStatus,
    /// Why it failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The machine and process that ran it.
    pub host: String,
    pub pid: u32,
    /// When it started (seconds since the Unix epoch).
    pub started: f64,
    /// How long it took (when it finished).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    /// The task's definition, hashed.
    pub fingerprint: String,
    /// What its run read and wrote.
    #[serde(default)]
    pub reads: Vec<FileHash>,
    #[serde(default)]
    pub writes: Vec<FileHash>,
    /// Its nodes, as `run --report` gives them.
    #[serde(default)]
    pub nodes: serde_json::Value,
}

/// Where a task stands, all reports considered.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskState {
    /// No report.
    Pending,
    /// Done, and nothing it read or wrote changed.
    Done,
    /// Done once, but its definition or a file it read or wrote changed since.
    Stale(String),
    /// Failed, with why.
    Failed(String),
    /// Running on a host (or died there: `alive` false when known).
    Running { host: String, pid: u32, since: f64, alive: Option<bool> },
}

impl TaskState {
    /// The word `--status` uses.
    pub fn word(&self) -> &'static str {
        match self {
            TaskState::Pending => "pending",
            TaskState::Done => "done",
            TaskState::Stale(_) => "stale",
            TaskState::Failed(_) => "failed",
            TaskState::Running { alive: Some(false), .. } => "died",
            TaskState::Running { .. } => "running",
        }
    }
}

/// This machine's name.
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "localhost".into())
}

/// Seconds since the Unix epoch.
pub fn now() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// The fingerprint of `task`'s definition: what, changed, makes its last result not its result.
pub fn fingerprint(jobs: &JobsFile, task: &Task) -> String {
    let mut h = blake3::Hasher::new();
    h.update(b"regionink batch task, version 1\0");
    h.update(env!("CARGO_PKG_VERSION").as_bytes());
    h.update(b"\0");
    h.update(&std::fs::read(&jobs.graph).unwrap_or_default());
    h.update(b"\0");
    h.update(task.name.as_bytes());
    for s in &jobs.jobs[task.job].set {
        h.update(b"\0");
        h.update(s.as_bytes());
    }
    if let Some(f) = task.frames {
        h.update(format!("\0{}..{}", f.start, f.end).as_bytes());
    }
    h.finalize().to_hex().to_string()
}

/// The report file of `task`.
pub fn report_path(jobs: &JobsFile, task: &Task) -> PathBuf {
    jobs.reports.join(format!("{}.json", task.name))
}

/// Reads a task's report; `None` when there is none or it cannot be read (it is then redone).
pub fn read_report(path: &Path) -> Option<TaskReport> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

/// Writes a task's report atomically.
pub fn write_report(path: &Path, report: &TaskReport) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(report).map_err(std::io::Error::other)?;
    regionink_core::context::write_atomic(path, text.as_bytes())
}

fn file_hash(path: &Path) -> Option<String> {
    regionink_core::context::read_regular_file(path).ok().map(|b| hex(&regionink_core::hash_bytes(&b)))
}

/// Where `task` stands.
pub fn state(jobs: &JobsFile, task: &Task) -> TaskState {
    state_of(jobs, task, read_report(&report_path(jobs, task)), true)
}

/// Where `task` stands by its `report`; without `check_files`, a done task is taken at its word
/// (the files it read and wrote are not hashed again: the live status page polls this).
pub fn state_of(jobs: &JobsFile, task: &Task, report: Option<TaskReport>, check_files: bool) -> TaskState {
    let Some(report) = report else { return TaskState::Pending };
    let same_definition = report.fingerprint == fingerprint(jobs, task);
    match report.status {
        ReportStatus::Running => {
            let alive = (report.host == host_name()).then(|| Path::new(&format!("/proc/{}", report.pid)).exists());
            TaskState::Running { host: report.host, pid: report.pid, since: report.started, alive }
        }
        _ if !same_definition => TaskState::Stale("the graph, the job or regionink changed since it ran".into()),
        ReportStatus::Failed => TaskState::Failed(report.error.unwrap_or_else(|| "failed".into())),
        ReportStatus::Done if !check_files => TaskState::Done,
        ReportStatus::Done => {
            let changed =
                report.reads.iter().chain(&report.writes).find(|f| file_hash(&f.path).as_ref() != Some(&f.hash));
            match changed {
                Some(f) => TaskState::Stale(format!("{} changed since it ran", f.path.display())),
                None => TaskState::Done,
            }
        }
    }
}

/// `--status`: every task's state, counted, the failed ones with why, the running ones and the
/// slowest done.
pub fn status_text(jobs: &JobsFile, states: &[TaskState]) -> String {
    let count = |w: &str| states.iter().filter(|s| s.word() == w).count();
    let mut out = format!(
        "{}: {} tasks: {} done, {} failed, {} running, {} pending, {} stale, {} died\n",
        jobs.path.display(),
        states.len(),
        count("done"),
        count("failed"),
        count("running"),
        count("pending"),
        count("stale"),
        count("died"),
    );
    let mut section = |title: &str, lines: Vec<String>| {
        if !lines.is_empty() {
            out.push_str(&format!("{title}:\n"));
            for l in lines {
                out.push_str(&format!("  {l}\n"));
            }
        }
    };
    let named = |want: &dyn Fn(&TaskState) -> Option<String>| -> Vec<String> {
        jobs.tasks.iter().zip(states).filter_map(|(t, s)| want(s).map(|w| format!("{}: {w}", t.name))).collect()
    };
    section("failed", named(&|s| if let TaskState::Failed(e) = s { Some(first_line(e)) } else { None }));
    let t = now();
    section(
        "running",
        named(&|s| match s {
            TaskState::Running { host, pid, since, alive } => Some(format!(
                "on {host} (pid {pid}) for {:.0} s{}",
                (t - since).max(0.0),
                if *alive == Some(false) { ", but that process is gone: the next batch runs it again" } else { "" }
            )),
            _ => None,
        }),
    );
    section("stale", named(&|s| if let TaskState::Stale(why) = s { Some(why.clone()) } else { None }));
    let mut done: Vec<(f64, &str)> = jobs
        .tasks
        .iter()
        .zip(states)
        .filter(|(_, s)| **s == TaskState::Done)
        .filter_map(|(t, _)| Some((read_report(&report_path(jobs, t))?.seconds?, t.name.as_str())))
        .collect();
    done.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(b.1)));
    section("slowest", done.iter().take(5).map(|(s, n)| format!("{n}: {s:.2} s")).collect());
    out
}

/// `--status --json`: per task its name, state and (when it has one) why.
pub fn status_json(jobs: &JobsFile, states: &[TaskState]) -> serde_json::Value {
    let tasks: Vec<serde_json::Value> = jobs
        .tasks
        .iter()
        .zip(states)
        .map(|(t, s)| {
            let mut o = serde_json::json!({ "task": t.name, "index": t.index, "state": s.word() });
            match s {
                TaskState::Failed(why) | TaskState::Stale(why) => o["why"] = why.clone().into(),
                TaskState::Running { host, pid, since, .. } => {
                    o["host"] = host.clone().into();
                    o["pid"] = (*pid).into();
                    o["since"] = (*since).into();
                }
                _ => {}
            }
            o
        })
        .collect();
    serde_json::json!({ "jobs": jobs.path.display().to_string(), "tasks": tasks })
}

fn first_line(text: &str) -> String {
    text.lines().next().unwrap_or("").to_string()
}
