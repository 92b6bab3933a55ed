//! The jobs file and the tasks it makes: which graph, which jobs (a name, `--set` overrides, a
//! frame range cut into chunks), tasks numbered in file order, and which of them a shard runs.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::diagnostics::{Diagnostic, Diagnostics, Location, SourceFile};
use crate::graph::{FrameRange, Override};

/// A jobs file as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename = "Jobs")]
struct JobsText {
    graph: String,
    #[serde(default)]
    reports: Option<String>,
    jobs: Vec<JobText>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename = "Job")]
struct JobText {
    name: String,
    #[serde(default)]
    set: Vec<String>,
    #[serde(default)]
    frames: Option<(i64, i64)>,
    #[serde(default)]
    chunk: Option<u32>,
}

/// One job: a run of the graph with its own overrides (and frames).
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    /// Its name: letters, digits, `_` and `-`; unique in the file.
    pub name: String,
    /// `NODE.PARAM=VALUE` overrides, `{job}` already filled in.
    pub set: Vec<String>,
    /// Its frames (half-open), else the graph's own (else frame 0).
    pub frames: Option<FrameRange>,
    /// Frames per task (`None`: the whole range is one task).
    pub chunk: Option<u32>,
}

/// One task: a job, or one chunk of a job's frames.
#[derive(Clone, Debug, PartialEq)]
pub struct Task {
    /// Its number: tasks are numbered in file order, chunks in frame order.
    pub index: usize,
    /// The job it belongs to (index into [`JobsFile::jobs`]).
    pub job: usize,
    /// `JOB` for a job of one task, `JOB.A-B` for the chunk of frames `A..B`; its report is
    /// `REPORTS/{name}.json`.
    pub name: String,
    /// The frames it draws (`None`: the graph's own).
    pub frames: Option<FrameRange>,
}

/// A jobs file, read and checked.
#[derive(Clone, Debug)]
pub struct JobsFile {
    /// The file.
    pub path: PathBuf,
    /// The graph every job runs (relative paths in the file resolve against the file's folder).
    pub graph: PathBuf,
    /// Where each task's report goes: `reports` in the file, else `JOBS.reports` beside it.
    pub reports: PathBuf,
    /// The jobs, in file order.
    pub jobs: Vec<Job>,
    /// The tasks, in order.
    pub tasks: Vec<Task>,
}

/// The most tasks one jobs file makes.
pub const MAX_TASKS: usize = 1_000_000;

fn valid_name(name: &str) -> bool {
    !name.is_empty() && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

impl JobsFile {
    /// Reads `path`; every problem at once, located in the file.
    pub fn load(path: &Path) -> Result<Self, Diagnostics> {
        let source = SourceFile::read(path).map_err(|e| {
            Diagnostics(vec![Diagnostic::new(format!("cannot read jobs file {}: {e}", path.display()))])
        })?;
        let options = ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME);
        let text: JobsText = options.from_str(&source.text).map_err(|e| {
            Diagnostics(vec![
                Diagnostic::new(format!("{} is not a jobs file: {}", path.display(), e.code))
                    .at(Some(source.locate_line_col(e.span.start.line, e.span.start.col)))
                    .help(
                        "a jobs file is `(graph: \"simplify.ron\", jobs: [(name: \"front\", set: [\"camera.azimuth=30\"]), \
                         (name: \"shot\", frames: (0, 240), chunk: 24)])`",
                    ),
            ])
        })?;
        let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let dir = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
        let at = |needle: &str| locate_text(&source, needle);
        let mut problems = Vec::new();
        let mut jobs: Vec<Job> = Vec::new();
        for j in &text.jobs {
            let here = at(&format!("\"{}\"", j.name));
            if !valid_name(&j.name) {
                problems.push(
                    Diagnostic::new(format!("job name `{}` is not allowed", j.name))
                        .at(here.clone())
                        .help("use letters, digits, `_` and `-`: the name is part of file names ({job}, reports)"),
                );
            }
            if jobs.iter().any(|k| k.name == j.name) {
                problems.push(Diagnostic::new(format!("two jobs are named `{}`", j.name)).at(here.clone()));
            }
            let frames = match j.frames {
                None => None,
                Some((a, b)) => match FrameRange::parse(&format!("{a}..{b}")) {
                    Ok(r) => Some(r),
                    Err(e) => {
                        problems.push(
                            Diagnostic::new(format!("job `{}`: frames ({a}, {b}): {e}", j.name)).at(here.clone()),
                        );
                        None
                    }
                },
            };
            if j.chunk == Some(0) {
                problems.push(
                    Diagnostic::new(format!("job `{}`: chunk 0 holds no frame", j.name))
                        .at(here.clone())
                        .help("chunk is the number of frames per task, 1 or more"),
                );
            }
            let mut set = Vec::new();
            for s in &j.set {
                let filled = s.replace(crate::graph::frames::JOB_PATTERN, &j.name);
                match Override::parse(&filled) {
                    Ok(_) => set.push(filled),
                    Err(_) => problems.push(
                        Diagnostic::new(format!("job `{}`: `{s}` is not of the form NODE.PARAM=VALUE", j.name))
                            .at(at(&format!("\"{s}\"")).or(here.clone()))
                            .help("e.g. \"camera.azimuth=30\" or \"model.path=models/{job}.obj\""),
                    ),
                }
            }
            jobs.push(Job { name: j.name.clone(), set, frames, chunk: j.chunk.filter(|&c| c > 0) });
        }
        if jobs.is_empty() && problems.is_empty() {
            problems.push(Diagnostic::new(format!("{} has no jobs", path.display())).at(at("jobs")));
        }
        let graph = dir.join(&text.graph);
        if !graph.is_file() {
            problems.push(
                Diagnostic::new(format!("the graph {} is not a file", graph.display()))
                    .at(at(&format!("\"{}\"", text.graph)))
                    .help("`graph` is relative to the jobs file's folder"),
            );
        }
        let reports = match &text.reports {
            Some(r) => dir.join(r),
            None => {
                let stem = path.file_stem().map_or("jobs".into(), |s| s.to_string_lossy().into_owned());
                dir.join(format!("{stem}.reports"))
            }
        };
        // A job that chunks the graph's own range needs that range.
        let own_range =
            if jobs.iter().any(|j| j.chunk.is_some() && j.frames.is_none()) { graph_frames(&graph) } else { None };
        let mut tasks = Vec::new();
        for (k, job) in jobs.iter().enumerate() {
            let range = job.frames.or(own_range);
            match (job.chunk, range) {
                (Some(chunk), Some(range)) => {
                    let mut start = range.start;
                    while start < range.end {
                        let end = (start + i64::from(chunk)).min(range.end);
                        let frames = FrameRange { start, end };
                        tasks.push(Task {
                            index: tasks.len(),
                            job: k,
                            name: format!("{}.{start}-{end}", job.name),
                            frames: Some(frames),
                        });
                        start = end;
                        if tasks.len() > MAX_TASKS {
                            break;
                        }
                    }
                }
                _ => tasks.push(Task { index: tasks.len(), job: k, name: job.name.clone(), frames: job.frames }),
            }
            if tasks.len() > MAX_TASKS {
                problems.push(Diagnostic::new(format!("{} makes more than {MAX_TASKS} tasks", path.display())));
                break;
            }
        }
        if !problems.is_empty() {
            return Err(Diagnostics(problems));
        }
        Ok(Self { path: path.to_path_buf(), graph, reports, jobs, tasks })
    }

    /// The overrides of `task`'s job, marked as coming from this file.
    pub fn overrides(&self, task: &Task) -> Vec<Override> {
        let job = &self.jobs[task.job];
        job.set
            .iter()
            .filter_map(|s| Override::parse(s).ok())
            .map(|mut o| {
                o.arg = format!(
                    "{}: job `{}`: set \"{}\"",
                    self.path.display(),
                    job.name,
                    o.arg.trim_start_matches("--set ")
                );
                o.from_jobs_file = true;
                o
            })
            .collect()
    }
}

/// The first place `needle` is written in the file.
fn locate_text(source: &SourceFile, needle: &str) -> Option<Location> {
    source.text.find(needle).map(|at| source.locate(at, needle.len()))
}

/// The graph file's own `frames`, when it declares a range.
fn graph_frames(graph: &Path) -> Option<FrameRange> {
    let source = SourceFile::read(graph).ok()?;
    let (raw, _) = crate::graph::file::parse(source).ok()?;
    raw.frames.as_ref().and_then(|f| FrameRange::parse(&f.value).ok())
}

/// Which tasks this process runs: task `i` when `i % count == index`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 0-based.
    pub index: usize,
    /// How many shards share the tasks.
    pub count: usize,
}

impl Shard {
    /// Every task.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses `I/N` (0 <= I < N).
    pub fn parse(text: &str) -> Result<Self, String> {
        let (i, n) = text.split_once('/').ok_or_else(|| format!("`{text}` is not a shard: write I/N, e.g. 0/4"))?;
        let number =
            |s: &str| s.trim().parse::<usize>().map_err(|_| format!("`{s}` in `{text}` is not a whole number"));
        Self::new(number(i)?, number(n)?).map_err(|e| format!("`{text}`: {e}"))
    }

    fn new(index: usize, count: usize) -> Result<Self, String> {
        if count == 0 {
            return Err("a shard count of 0 shares the tasks among no one".into());
        }
        if index >= count {
            return Err(format!("shard {index} of {count}: shards are numbered 0 to {}", count - 1));
        }
        Ok(Self { index, count })
    }

    /// The shard the environment gives: a Slurm array task (`SLURM_ARRAY_TASK_ID` from
    /// `SLURM_ARRAY_TASK_MIN` in steps of `SLURM_ARRAY_TASK_STEP`, of `SLURM_ARRAY_TASK_COUNT`),
    /// else a Kubernetes Indexed Job (`JOB_COMPLETION_INDEX` of `shard_count`); `None` when
    /// neither is set. `Err` says what is inconsistent.
    pub fn from_env(shard_count: Option<usize>) -> Result<Option<Self>, String> {
        Self::from_vars(|name| std::env::var(name).ok(), shard_count)
    }

    /// [`Shard::from_env`] with the variables from `get`.
    pub fn from_vars(get: impl Fn(&str) -> Option<String>, shard_count: Option<usize>) -> Result<Option<Self>, String> {
        let var = |name: &str| get(name).filter(|v| !v.trim().is_empty());
        let number =
            |name: &str, v: String| v.trim().parse::<usize>().map_err(|_| format!("{name}={v} is not a whole number"));
        if let Some(id) = var("SLURM_ARRAY_TASK_ID") {
            let id = number("SLURM_ARRAY_TASK_ID", id)?;
            let count = match (var("SLURM_ARRAY_TASK_COUNT"), shard_count) {
                (Some(c), _) => number("SLURM_ARRAY_TASK_COUNT", c)?,
                (None, Some(c)) => c,
                (None, None) => {
                    return Err("SLURM_ARRAY_TASK_ID is set without SLURM_ARRAY_TASK_COUNT: give --shard-count".into());
                }
            };
            let min = var("SLURM_ARRAY_TASK_MIN").map(|v| number("SLURM_ARRAY_TASK_MIN", v)).transpose()?.unwrap_or(0);
            let step = var("SLURM_ARRAY_TASK_STEP")
                .map(|v| number("SLURM_ARRAY_TASK_STEP", v))
                .transpose()?
                .unwrap_or(1)
                .max(1);
            let index = id
                .checked_sub(min)
                .ok_or_else(|| format!("SLURM_ARRAY_TASK_ID {id} is below SLURM_ARRAY_TASK_MIN {min}"))?
                / step;
            return Self::new(index, count).map(Some).map_err(|e| format!("the Slurm array: {e}"));
        }
        if let Some(index) = var("JOB_COMPLETION_INDEX") {
            let index = number("JOB_COMPLETION_INDEX", index)?;
            let count = shard_count.ok_or("JOB_COMPLETION_INDEX is set: give --shard-count (the Job's completions)")?;
            return Self::new(index, count).map(Some).map_err(|e| format!("the indexed job: {e}"));
        }
        Ok(None)
    }

    /// Whether this shard runs task `index`.
    pub fn takes(&self, index: usize) -> bool {
        index % self.count == self.index
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn jobs_become_tasks_in_file_order_and_chunks_in_frame_order() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "g.ron", "(version: 1, nodes: {})");
        let path = write(
            dir.path(),
            "jobs.ron",
            r#"(graph: "g.ron", jobs: [
                (name: "boot-front", set: ["model.path=models/{job}.obj", "camera.azimuth=30"]),
                (name: "shot-12", set: ["model.path=shot12.glb"], frames: Some((0, 50)), chunk: 24),
                (name: "one", frames: (3, 5)),
            ])"#,
        );
        let jobs = JobsFile::load(&path).unwrap();
        let names: Vec<&str> = jobs.tasks.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(names, ["boot-front", "shot-12.0-24", "shot-12.24-48", "shot-12.48-50", "one"]);
        assert_eq!(jobs.tasks[3].frames, Some(FrameRange { start: 48, end: 50 }));
        assert_eq!(jobs.tasks[4].frames, Some(FrameRange { start: 3, end: 5 }));
        assert_eq!(jobs.jobs[0].set[0], "model.path=models/boot-front.obj");
        assert_eq!(jobs.reports, std::path::absolute(dir.path()).unwrap().join("jobs.reports"));
        let o = jobs.overrides(&jobs.tasks[0]);
        assert!(o[0].from_jobs_file && o[0].arg.contains("job `boot-front`"), "{}", o[0].arg);
    }

    #[test]
    fn a_bad_jobs_file_is_reported_where_it_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let path = write(
            dir.path(),
            "jobs.ron",
            "(graph: \"none.ron\", jobs: [\n  (name: \"a\", chunk: 0),\n  (name: \"a b\", set: [\"nodot\"]),\n  (name: \"a\"),\n])",
        );
        let Diagnostics(problems) = JobsFile::load(&path).unwrap_err();
        let text: Vec<String> = problems.iter().map(|d| d.render(false)).collect();
        let all = text.join("\n");
        assert!(all.contains("chunk 0"), "{all}");
        assert!(all.contains("job name `a b` is not allowed"), "{all}");
        assert!(all.contains("`nodot` is not of the form"), "{all}");
        assert!(all.contains("two jobs are named `a`"), "{all}");
        assert!(all.contains("jobs.ron:3:"), "located on its line: {all}");
        assert!(all.contains("none.ron is not a file") && all.contains("jobs.ron:1:"), "{all}");
        let path = write(dir.path(), "bad.ron", "(graph: \"g.ron\",\n jobs: [(nam: \"a\")])");
        let all = JobsFile::load(&path).unwrap_err().render(false);
        assert!(all.contains("bad.ron:2:") && all.contains("nam"), "{all}");
    }

    #[test]
    fn shards_split_the_tasks_and_come_from_the_environment() {
        assert_eq!(Shard::parse("1/4").unwrap(), Shard { index: 1, count: 4 });
        for bad in ["4/4", "1", "a/2", "0/0"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |name: &str| vars.iter().find(|(k, _)| *k == name).map(|(_, v)| v.to_string())
        };
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "6"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "2"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
        ]);
        assert_eq!(Shard::from_vars(slurm, None).unwrap(), Some(Shard { index: 2, count: 4 }));
        let k8s = env(&[("JOB_COMPLETION_INDEX", "3")]);
        assert_eq!(Shard::from_vars(k8s, Some(5)).unwrap(), Some(Shard { index: 3, count: 5 }));
        assert!(Shard::from_vars(k8s, None).unwrap_err().contains("--shard-count"));
        assert!(Shard::from_vars(env(&[("JOB_COMPLETION_INDEX", "5")]), Some(5)).is_err());
        assert_eq!(Shard::from_vars(env(&[]), Some(5)).unwrap(), None);
        let s = Shard { index: 1, count: 3 };
        let taken: Vec<usize> = (0..10).filter(|&i| s.takes(i)).collect();
        assert_eq!(taken, [1, 4, 7]);
    }
}
