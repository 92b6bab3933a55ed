//! The command line: `run`, `watch`, `batch`, `test`, `init`, `check`, `nodes`, `graph --dot`,
//! `flicker`, `trust`.
//!
//! Exit codes: 0 success; 1 a stage failed (`batch`: a task failed; `batch --status`: not every
//! task is done); 2 the graph, the jobs file or the command line is invalid;
//! 130 interrupted (Ctrl-C during `run`). A plugin crate calls [`main_with`] with a registry
//! holding the built-in stages and its own.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, CommandFactory, Parser, Subcommand};
use regionink_core::Registry;

use crate::cache::CacheKey;
use crate::console::{
    ColourChoice, EXIT_INVALID, EXIT_STAGE_FAILED, MessageFormat, emit, finish_run, interrupt_flag, limit_threads,
    open_cache, outln, print_diagnostics,
};
use crate::diagnostics::Diagnostics;
use crate::engine::{Engine, RunOptions};
use crate::graph::{self, FrameRange, Override, Sequence};
use crate::progress::Progress;
use crate::trust::Permissions;
use crate::watch::WatchOptions;

#[derive(Parser)]
#[command(
    name = "regionink",
    version,
    about = "Region-aware simplification and stylization of 3D line drawings, as a node graph"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Colour in diagnostics: auto (on a terminal, unless NO_COLOR is set), always, never.
    #[arg(long, global = true, value_enum, default_value_t = ColourChoice::Auto, value_name = "WHEN")]
    color: ColourChoice,
    /// How problems are printed: human, or json (one object a line on stderr, for editors).
    #[arg(long, global = true, value_enum, default_value_t = MessageFormat::Human, value_name = "FORMAT")]
    message_format: MessageFormat,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate a graph: its sinks, or only --target nodes and their ancestors.
    Run(RunArgs),
    /// Evaluate, then re-evaluate whenever the graph file or a file a node read changes.
    Watch(WatchArgs),
    /// Run a graph for many jobs (a jobs file): its tasks, or this shard's (--shard, a Slurm
    /// array task, a Kubernetes indexed job), each reported in the reports folder; tasks already
    /// done are not run again.
    Batch(BatchArgs),
    /// Run graphs and compare their nodes' outputs with the snapshots kept beside them
    /// (snapshots/GRAPH/NODE.snap): summaries exactly, pictures within a tolerance.
    Test(TestArgs),
    /// Start a studio folder: a shot graph, a look as a node group, and how to test them.
    Init {
        /// The folder (created; it must be empty or absent).
        folder: PathBuf,
    },
    /// Validate a graph without running anything; says which programs it would run.
    Check(CheckArgs),
    /// List every stage with its ports, parameters and defaults.
    Nodes {
        /// Only this stage (or group).
        stage: Option<String>,
        /// As JSON: one object per stage (name, version, doc, inputs, outputs, parameters).
        #[arg(long)]
        json: bool,
        /// Also the node groups this graph or group file defines or loads.
        #[arg(long, value_name = "FILE")]
        groups: Option<PathBuf>,
    },
    /// Print the graph: its nodes and their connections.
    Graph {
        #[command(flatten)]
        graph: GraphArgs,
        /// Graphviz DOT, or JSON (nodes with stage, parameters as written, inputs, outputs).
        #[arg(long, value_enum, default_value_t = GraphFormat::Dot)]
        format: GraphFormat,
        /// The same as `--format dot`.
        #[arg(long, hide = true)]
        dot: bool,
    },
    /// The disk cache: its size, or emptied.
    Cache {
        #[command(subcommand)]
        action: CacheAction,
    },
    /// Print shell completions (bash, zsh, fish, elvish, powershell) to stdout.
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
    /// Print the man page (roff) to stdout: `regionink manpage > regionink.1`.
    Manpage,
    /// Flicker of a drawn sequence: how much its kept lines change from frame to frame,
    /// against how much its extracted lines do (1 = no flicker of its own), and with --fills how
    /// much of its fills' area changes colour.
    Flicker(FlickerArgs),
    /// Trust folders: graphs in them (or below) may run programs (`exec` nodes) without
    /// --allow-exec. Adds them to the trust file; with no folder, lists the trusted ones.
    Trust {
        /// Folders to trust.
        folders: Vec<PathBuf>,
    },
}

#[derive(Args, Clone)]
struct TestArgs {
    /// Graph files, or folders of them (every graph inside, not snapshots/ or out/) [default: .].
    paths: Vec<PathBuf>,
    /// Snapshot only these nodes (repeatable; a group's use: its sinks) [default: the graph's
    /// `test: (nodes: [...])`, else every sink].
    #[arg(long, value_name = "NODE")]
    node: Vec<String>,
    /// Write what differs or is missing as .new files beside the snapshots (to review).
    #[arg(long)]
    update: bool,
    /// Take the pending .new files as the snapshots, then compare.
    #[arg(long)]
    accept: bool,
    /// Frames, as for run: each node's snapshot per frame (NODE@F.snap).
    #[arg(long, value_name = "A..B", value_parser = parse_frames)]
    frames: Option<FrameRange>,
    /// Largest mean difference of a picture's channels, 0-255 [default: the graph's, else 0.5].
    #[arg(long, value_name = "X")]
    mean: Option<f64>,
    /// Largest difference of any pixel's channel, 0-255 [default: the graph's, else 64].
    #[arg(long, value_name = "X")]
    max: Option<f64>,
    /// Largest difference of an SVG number, px [default: the graph's, else 0.05].
    #[arg(long, value_name = "PX")]
    svg: Option<f64>,
    /// Also write a JUnit XML report (CI systems read it).
    #[arg(long, value_name = "FILE")]
    junit: Option<PathBuf>,
    /// Use no disk cache.
    #[arg(long)]
    no_cache: bool,
    /// Only the failures and the last line.
    #[arg(long, short)]
    quiet: bool,
    #[command(flatten)]
    trust: TrustArgs,
}

#[derive(Args, Clone)]
struct BatchArgs {
    /// The jobs file (RON): `(graph: "simplify.ron", jobs: [(name: "front", set: ["camera.azimuth=30"]), ...])`.
    jobs: PathBuf,
    /// Run tasks I, I+N, I+2N, ... of the file's (0-based) [default: from SLURM_ARRAY_TASK_ID and
    /// SLURM_ARRAY_TASK_COUNT, or JOB_COMPLETION_INDEX with --shard-count; else every task].
    #[arg(long, value_name = "I/N", value_parser = parse_shard)]
    shard: Option<crate::batch::Shard>,
    /// How many shards share the tasks, when the index comes from JOB_COMPLETION_INDEX
    /// (a Kubernetes Indexed Job's completions).
    #[arg(long, value_name = "N")]
    shard_count: Option<usize>,
    /// Tasks at once in this process.
    #[arg(long = "jobs", short = 'j', default_value_t = 1, value_name = "N")]
    jobs_at_once: usize,
    /// Threads: nodes at once inside a task, and a stage's threads [default: the cores].
    #[arg(long)]
    threads: Option<usize>,
    /// Say which tasks are done, failed, running, stale or pending (and the slowest); runs nothing.
    #[arg(long, conflicts_with = "check")]
    status: bool,
    /// Validate the jobs file and the graph for every task; runs nothing (before a submission).
    #[arg(long)]
    check: bool,
    /// With --status: as JSON.
    #[arg(long, requires = "status")]
    json: bool,
    /// With --status: serve a page on 127.0.0.1 that follows the batch (counts, every task,
    /// the pictures done tasks wrote), until Ctrl-C.
    #[arg(long, requires = "status")]
    serve: bool,
    /// The status page's port (0: any free one, printed on start).
    #[arg(long, value_name = "PORT", default_value_t = DEFAULT_PREVIEW_PORT, requires = "serve")]
    port: u16,
    /// Run every task of the shard, done or not.
    #[arg(long)]
    force: bool,
    /// Reports folder [default: the file's `reports`, else JOBS.reports beside it].
    #[arg(long, value_name = "DIR")]
    reports: Option<PathBuf>,
    /// Disk cache folder, shared by every task and process [default: .regionink-cache beside the jobs file].
    #[arg(long, value_name = "DIR")]
    cache_dir: Option<PathBuf>,
    /// Use no disk cache.
    #[arg(long)]
    no_cache: bool,
    /// Size bound of the disk cache (e.g. 500MB, 2GB) [default: $REGIONINK_CACHE_MAX, else 4GB].
    #[arg(long, value_name = "SIZE", value_parser = crate::cache::parse_size)]
    cache_max: Option<u64>,
    /// No progress bar and no per-task lines; failures still go to stderr.
    #[arg(long, short)]
    quiet: bool,
    #[command(flatten)]
    trust: TrustArgs,
}

fn parse_shard(text: &str) -> Result<crate::batch::Shard, String> {
    crate::batch::Shard::parse(text)
}

#[derive(Args, Clone)]
struct FlickerArgs {
    /// The extracted lines per frame, a path with {frame} or {frame:04}.
    #[arg(long, value_name = "PATTERN", requires = "kept", required_unless_present = "fills")]
    lines: Option<String>,
    /// The kept (simplified) lines per frame, a path with {frame} or {frame:04}.
    #[arg(long, value_name = "PATTERN", requires = "lines")]
    kept: Option<String>,
    /// Filled pictures per frame (styled frames or regions pictures), a path with {frame} or
    /// {frame:04}: also measure how much of the fills' area changes colour between frames.
    #[arg(long, value_name = "PATTERN")]
    fills: Option<String>,
    /// The smallest fill counted by --fills (px, its interior).
    #[arg(long, default_value_t = 200)]
    min_fill_area: usize,
    /// The frames, A..B (at least two).
    #[arg(long, value_name = "A..B", value_parser = parse_frames)]
    frames: FrameRange,
    /// How far a line pixel may move and still count as the same (px).
    #[arg(long, default_value_t = 2.0)]
    tolerance: f64,
    /// Print JSON: the per-pair changes, their means and the ratio.
    #[arg(long)]
    json: bool,
}

/// How `graph` prints a graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum GraphFormat {
    Dot,
    Json,
}

#[derive(Subcommand)]
enum CacheAction {
    /// How many records the cache holds and how many bytes.
    Size {
        /// The cache folder.
        #[arg(long, value_name = "DIR", default_value = ".regionink-cache")]
        cache_dir: PathBuf,
    },
    /// Delete every record of the cache (nothing else in the folder).
    Clean {
        /// The cache folder.
        #[arg(long, value_name = "DIR", default_value = ".regionink-cache")]
        cache_dir: PathBuf,
    },
}

/// What the user allows a graph beyond drawing inside its own folder.
#[derive(Args, Clone, Default)]
struct TrustArgs {
    /// Let the graph's `exec` nodes run their programs (as does trusting its folder:
    /// `regionink trust FOLDER` or REGIONINK_TRUSTED).
    #[arg(long)]
    allow_exec: bool,
    /// Let paths written in the graph file point outside its folder (paths given with --set
    /// are always allowed).
    #[arg(long)]
    allow_outside: bool,
}

impl TrustArgs {
    /// The permissions these flags and the user's trust list give; warnings are printed.
    fn permissions(&self) -> Permissions {
        let (permissions, warnings) = Permissions::from_environment(self.allow_exec, self.allow_outside);
        for w in warnings {
            eprintln!("warning: {w}");
        }
        permissions
    }
}

#[derive(Args, Clone)]
struct CheckArgs {
    #[command(flatten)]
    graph: GraphArgs,
    #[command(flatten)]
    trust: TrustArgs,
}

#[derive(Args, Clone)]
struct GraphArgs {
    /// The graph file (RON).
    graph: PathBuf,
    /// Override a parameter: NODE.PARAM=VALUE (repeatable). VALUE is RON; a bare word is a string.
    #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
    set: Vec<String>,
    /// Frames to draw: A..B (half-open: A up to B, B excluded) or N (one frame) [default: the
    /// graph's `frames`, else 0]. Parameters may be `Expr("...")` of frame, time and fps; paths
    /// take {frame} and {frame:04}.
    #[arg(long, value_name = "A..B", value_parser = parse_frames)]
    frames: Option<FrameRange>,
    /// The job name `{job}` in the graph's strings (and in --set) stands for, as `batch` fills
    /// it in: to run one job of a jobs file by hand.
    #[arg(long, value_name = "NAME")]
    job: Option<String>,
}

fn parse_frames(text: &str) -> Result<FrameRange, String> {
    FrameRange::parse(text)
}

#[derive(Args, Clone)]
struct RunArgs {
    #[command(flatten)]
    graph: GraphArgs,
    #[command(flatten)]
    trust: TrustArgs,
    /// Evaluate only this node and its ancestors (repeatable).
    #[arg(long, value_name = "NODE")]
    target: Vec<String>,
    /// Write a JSON report of every evaluated node.
    #[arg(long, value_name = "FILE.json")]
    report: Option<PathBuf>,
    /// Disk cache folder [default: .regionink-cache beside the graph].
    #[arg(long, value_name = "DIR")]
    cache_dir: Option<PathBuf>,
    /// Use no disk cache (an in-memory cache still serves watch mode).
    #[arg(long)]
    no_cache: bool,
    /// Size bound of the disk cache, least recently used entries evicted after each run
    /// (e.g. 500MB, 2GB) [default: $REGIONINK_CACHE_MAX, else 4GB].
    #[arg(long, value_name = "SIZE", value_parser = crate::cache::parse_size)]
    cache_max: Option<u64>,
    /// No progress bars and no table; errors and warnings still go to stderr.
    #[arg(long, short)]
    quiet: bool,
    /// Threads: how many nodes run at once, and how many threads a stage uses inside
    /// [default: the number of cores].
    #[arg(long, short)]
    jobs: Option<usize>,
}

#[derive(Args, Clone)]
struct WatchArgs {
    #[command(flatten)]
    run: RunArgs,
    /// Serve a live preview page on 127.0.0.1 (pictures, the graph, node states, errors).
    #[arg(long)]
    serve: bool,
    /// The preview's port (0: any free one, printed on start).
    #[arg(long, value_name = "PORT", default_value_t = DEFAULT_PREVIEW_PORT, requires = "serve")]
    port: u16,
}

/// The preview's port unless `--port` says otherwise.
pub const DEFAULT_PREVIEW_PORT: u16 = 7373;

/// Runs the CLI with the built-in stages.
pub fn main() -> ExitCode {
    main_with(crate::builtin_registry())
}

/// Runs the CLI with the stages in `registry` (a plugin crate's `main` calls this).
pub fn main_with(registry: Registry) -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { EXIT_INVALID } else { 0 });
        }
    };
    crate::console::set_output(cli.color, cli.message_format);
    let code = match cli.command {
        Command::Run(args) => run(registry, &args),
        Command::Watch(args) => crate::watch::watch(
            registry,
            &args.run.graph.graph,
            &parse_overrides(&args.run.graph.set).unwrap_or_default(),
            &WatchOptions { serve: args.serve.then_some(args.port), ..watch_options(&args.run) },
        ),
        Command::Check(args) => check(&registry, &args),
        Command::Batch(args) => batch(&registry, &args),
        Command::Test(args) => test(&registry, &args),
        Command::Init { folder } => init(&folder),
        Command::Nodes { stage, json, groups } => nodes(&registry, stage.as_deref(), json, groups.as_deref()),
        Command::Trust { folders } => trust(&folders),
        Command::Flicker(args) => flicker(&args),
        // Printing the DAG runs nothing and writes nothing.
        Command::Graph { graph, format, dot } => match load(&registry, &graph, &Permissions::everything()) {
            Ok(g) if format == GraphFormat::Json && !dot => {
                outln!("{}", serde_json::to_string_pretty(&graph_json(&g)).unwrap_or_default());
                0
            }
            Ok(g) => {
                emit(&g.to_dot());
                0
            }
            Err(code) => code,
        },
        Command::Cache { action } => cache(&action),
        Command::Completions { shell } => {
            let mut script = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "regionink", &mut script);
            emit(&String::from_utf8_lossy(&script));
            0
        }
        Command::Manpage => {
            let mut page = Vec::new();
            match clap_mangen::Man::new(Cli::command()).render(&mut page) {
                Ok(()) => {
                    emit(&String::from_utf8_lossy(&page));
                    0
                }
                Err(e) => {
                    eprintln!("error: cannot make the man page: {e}");
                    EXIT_STAGE_FAILED
                }
            }
        }
    };
    let _ = std::io::stdout().flush();
    ExitCode::from(code)
}

fn parse_overrides(set: &[String]) -> Result<Vec<Override>, Diagnostics> {
    let mut problems = Vec::new();
    let mut out = Vec::new();
    for s in set {
        match Override::parse(s) {
            Ok(o) => out.push(o),
            Err(d) => problems.push(d),
        }
    }
    if problems.is_empty() { Ok(out) } else { Err(Diagnostics(problems)) }
}

fn load(registry: &Registry, args: &GraphArgs, permissions: &Permissions) -> Result<graph::Graph, u8> {
    load_frames(registry, args, permissions).map(|mut s| s.graphs.swap_remove(0))
}

fn load_frames(registry: &Registry, args: &GraphArgs, permissions: &Permissions) -> Result<Sequence, u8> {
    // A malformed `--set` does not hide the graph's own problems: all are reported together.
    let (overrides, mut problems): (Vec<_>, Vec<_>) =
        args.set.iter().map(|s| Override::parse(s)).partition(Result::is_ok);
    let mut overrides: Vec<Override> = overrides.into_iter().filter_map(Result::ok).collect();
    let mut problems: Vec<_> = problems.drain(..).filter_map(Result::err).collect();
    for o in &mut overrides {
        match &args.job {
            Some(job) => o.value = o.value.replace(graph::frames::JOB_PATTERN, job),
            None if o.value.contains(graph::frames::JOB_PATTERN) => problems.push(
                crate::diagnostics::Diagnostic::new(format!("`{}` holds `{{job}}`, and this run has no job", o.arg))
                    .at(Some(crate::diagnostics::Location::CommandLine(o.arg.clone())))
                    .help("give `--job NAME`, or run the jobs file with `regionink batch`"),
            ),
            None => {}
        }
    }
    match graph::sequence::load_job(&args.graph, registry, &overrides, permissions, args.frames, args.job.as_deref()) {
        Ok(g) if problems.is_empty() => Ok(g),
        Ok(_) => {
            print_diagnostics(&Diagnostics(problems));
            Err(EXIT_INVALID)
        }
        Err(Diagnostics(more)) => {
            problems.extend(more);
            print_diagnostics(&Diagnostics(problems));
            Err(EXIT_INVALID)
        }
    }
}

fn check(registry: &Registry, args: &CheckArgs) -> u8 {
    match load_frames(registry, &args.graph, &args.trust.permissions()) {
        Ok(sequence) => {
            let frames =
                if sequence.range.is_single() { String::new() } else { format!(", frames {}", sequence.range) };
            let g = &sequence.graphs[0];
            outln!("{}: ok, {} nodes, {} sinks{frames}", args.graph.graph.display(), g.nodes.len(), g.sinks().len());
            let programs = g.programs();
            if programs.is_empty() {
                outln!("it runs no programs");
            } else {
                let why = g.exec_allowed.as_ref().map(|w| format!(" ({w})")).unwrap_or_default();
                outln!("it runs {} program(s){why}:", programs.len());
                for (node, command) in programs {
                    outln!("  {node}: {command}");
                }
            }
            let home = regionink_core::WriteScope::within(&g.base_dir, &[]);
            let outside: Vec<(&str, String)> = g
                .nodes
                .iter()
                .flat_map(|n| n.effects.writes.iter().map(|w| (n.name.as_str(), g.base_dir.join(&w.path))))
                .filter(|(_, path)| home.check(path).is_err())
                .map(|(node, path)| (node, path.display().to_string()))
                .collect();
            if !outside.is_empty() {
                outln!(
                    "it writes {} file(s) outside its folder (given on the command line, or --allow-outside):",
                    outside.len()
                );
                for (node, path) in outside {
                    outln!("  {node}: {path}");
                }
            }
            0
        }
        Err(code) => code,
    }
}

fn flicker(args: &FlickerArgs) -> u8 {
    if args.frames.is_single() {
        eprintln!("error: --frames {}: flicker compares consecutive frames, give at least two", args.frames);
        return EXIT_INVALID;
    }
    if !(args.tolerance.is_finite() && args.tolerance >= 0.0) {
        eprintln!("error: --tolerance {}: give a distance in pixels, 0 or more", args.tolerance);
        return EXIT_INVALID;
    }
    let paths = |pattern: &str| -> Result<Vec<PathBuf>, String> {
        if !pattern.contains("{frame") {
            return Err(format!("`{pattern}` names one file: put {{frame}} or {{frame:04}} in it"));
        }
        args.frames.frames().map(|f| graph::frames::fill_frame(pattern, f).map(PathBuf::from)).collect()
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let measured = (|| -> Result<_, String> {
        let lines = match (&args.lines, &args.kept) {
            (Some(lines), Some(kept)) => Some((
                crate::flicker::changes(&paths(lines)?, args.tolerance)?,
                crate::flicker::changes(&paths(kept)?, args.tolerance)?,
            )),
            _ => None,
        };
        let fills = match &args.fills {
            Some(fills) => Some(crate::flicker::fill_changes(&paths(fills)?, args.min_fill_area)?),
            None => None,
        };
        Ok((lines, fills))
    })();
    let (lines, fills) = match measured {
        Ok(m) => m,
        Err(e) => {
            eprintln!("error: {e}");
            return EXIT_INVALID;
        }
    };
    if args.json {
        let mut o = serde_json::json!({ "frames": [args.frames.start, args.frames.end] });
        if let Some((lines, kept)) = &lines {
            o["tolerance"] = args.tolerance.into();
            o["lines_change"] = lines.clone().into();
            o["kept_change"] = kept.clone().into();
            o["lines_mean"] = mean(lines).into();
            o["kept_mean"] = mean(kept).into();
            o["ratio"] = crate::flicker::ratio(kept, lines).into();
        }
        if let Some(fills) = &fills {
            o["min_fill_area"] = args.min_fill_area.into();
            o["fill_change"] = fills.clone().into();
            o["fill_mean"] = mean(fills).into();
        }
        outln!("{}", serde_json::to_string_pretty(&o).unwrap_or_default());
    } else {
        if let Some((lines, kept)) = &lines {
            outln!("frames {}: {} pairs, within {} px", args.frames, lines.len(), args.tolerance);
            outln!("extracted lines: mean change {:.4}", mean(lines));
            outln!("kept lines:      mean change {:.4}", mean(kept));
            outln!("flicker ratio:   {:.3}", crate::flicker::ratio(kept, lines));
        }
        if let Some(fills) = &fills {
            outln!(
                "fills: mean share of area changing colour {:.4} (fills of {} px or more)",
                mean(fills),
                args.min_fill_area
            );
        }
    }
    0
}

fn trust(folders: &[PathBuf]) -> u8 {
    if folders.is_empty() {
        let (permissions, warnings) = Permissions::from_environment(false, false);
        for w in warnings {
            eprintln!("warning: {w}");
        }
        let file = crate::trust::trust_file().map_or_else(|| "(no trust file)".into(), |f| f.display().to_string());
        if permissions.trusted.is_empty() {
            outln!("no trusted folders (trust file: {file}; {}: unset or empty)", crate::trust::TRUSTED_ENV);
        }
        for t in &permissions.trusted {
            outln!("{}  ({})", t.path.display(), t.source);
        }
        return 0;
    }
    let mut code = 0;
    for folder in folders {
        match crate::trust::add_trusted(folder) {
            Ok((file, true)) => outln!("trusted {} (added to {})", folder.display(), file.display()),
            Ok((file, false)) => outln!("{} was already trusted ({})", folder.display(), file.display()),
            Err(e) => {
                eprintln!("error: {e}");
                code = EXIT_INVALID;
            }
        }
    }
    code
}

fn cache_dir(args: &RunArgs) -> Option<PathBuf> {
    if args.no_cache {
        return None;
    }
    Some(args.cache_dir.clone().unwrap_or_else(|| {
        let dir = args.graph.graph.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        dir.join(".regionink-cache")
    }))
}

fn watch_options(args: &RunArgs) -> WatchOptions {
    WatchOptions {
        targets: args.target.clone(),
        report: args.report.clone(),
        cache_dir: cache_dir(args),
        cache_max: cache_max(args),
        quiet: args.quiet,
        jobs: args.jobs,
        bad_overrides: parse_overrides(&args.graph.set).err(),
        serve: None,
        permissions: args.trust.permissions(),
        frames: args.graph.frames,
    }
}

/// The cache bound: `--cache-max`, else `$REGIONINK_CACHE_MAX` (warning when it does not
/// parse), else [`crate::cache::DEFAULT_LIMIT`].
fn cache_max(args: &RunArgs) -> u64 {
    cache_limit(args.cache_max)
}

/// `--cache-max` when given, else `$REGIONINK_CACHE_MAX`, else the default.
fn cache_limit(flag: Option<u64>) -> u64 {
    flag.unwrap_or_else(|| match std::env::var("REGIONINK_CACHE_MAX") {
        Ok(v) => crate::cache::parse_size(&v).unwrap_or_else(|e| {
            eprintln!("warning: REGIONINK_CACHE_MAX: {e}; using the default bound");
            crate::cache::DEFAULT_LIMIT
        }),
        Err(_) => crate::cache::DEFAULT_LIMIT,
    })
}

fn run(registry: Registry, args: &RunArgs) -> u8 {
    let sequence = match load_frames(&registry, &args.graph, &args.trust.permissions()) {
        Ok(s) => s,
        Err(code) => return code,
    };
    let key = match CacheKey::from_env() {
        Ok(key) => key,
        Err(e) => {
            eprintln!("error: {e}");
            return EXIT_INVALID;
        }
    };
    let mut engine = Engine::new(registry, open_cache(cache_dir(args).as_deref(), cache_max(args), key));
    let mut options = RunOptions { targets: args.target.clone(), ..RunOptions::default() };
    if let Some(j) = args.jobs {
        options.jobs = j.max(1);
    }
    limit_threads(args.jobs);
    options.progress = Progress::for_terminal(args.quiet);
    options.cancel = interrupt_flag();
    match engine.run_frames(&sequence, &options, |_, _| true) {
        Ok(report) => finish_run(&report, args.report.as_deref(), args.quiet),
        Err(e) => {
            eprintln!("error: {e}");
            EXIT_INVALID
        }
    }
}

fn batch(registry: &Registry, args: &BatchArgs) -> u8 {
    use crate::batch::{BatchOptions, JobsFile, Shard, reports};
    let mut jobs = match JobsFile::load(&args.jobs) {
        Ok(j) => j,
        Err(problems) => {
            print_diagnostics(&problems);
            return EXIT_INVALID;
        }
    };
    if let Some(dir) = &args.reports {
        jobs.reports = std::path::absolute(dir).unwrap_or_else(|_| dir.clone());
    }
    if args.check {
        return check_jobs(registry, &jobs, &args.trust.permissions());
    }
    if args.status && args.serve {
        let stop = interrupt_flag();
        let served = crate::batch::serve::serve(&jobs, args.port, &stop, |url| {
            outln!("following {} at {url} (Ctrl-C stops)", args.jobs.display());
        });
        return match served {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("error: {e}");
                EXIT_INVALID
            }
        };
    }
    if args.status {
        let states: Vec<reports::TaskState> = jobs.tasks.iter().map(|t| reports::state(&jobs, t)).collect();
        if args.json {
            outln!("{}", serde_json::to_string_pretty(&reports::status_json(&jobs, &states)).unwrap_or_default());
        } else {
            emit(&reports::status_text(&jobs, &states));
        }
        return if states.iter().all(|s| *s == reports::TaskState::Done) { 0 } else { EXIT_STAGE_FAILED };
    }
    let shard = match args.shard.map(Ok).or_else(|| Shard::from_env(args.shard_count).transpose()) {
        None => Shard::ALL,
        Some(Ok(s)) => s,
        Some(Err(e)) => {
            eprintln!("error: {e}");
            return EXIT_INVALID;
        }
    };
    let key = match CacheKey::from_env() {
        Ok(key) => key,
        Err(e) => {
            eprintln!("error: {e}");
            return EXIT_INVALID;
        }
    };
    let cache_dir = (!args.no_cache).then(|| {
        args.cache_dir.clone().unwrap_or_else(|| {
            let dir = args.jobs.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
            dir.join(".regionink-cache")
        })
    });
    let limit = cache_limit(args.cache_max);
    limit_threads(args.threads);
    let cores = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    let workers = args.jobs_at_once.max(1);
    let options = BatchOptions {
        shard,
        workers,
        jobs_per_task: (cores / workers).max(1),
        force: args.force,
        quiet: args.quiet,
        progress: Progress::for_terminal(args.quiet),
        disk: open_cache(cache_dir.as_deref(), limit, key),
        permissions: args.trust.permissions(),
        cancel: interrupt_flag(),
    };
    let summary = crate::batch::run_batch(registry, &jobs, &options);
    if !args.quiet {
        outln!(
            "{}: shard {shard}: {} tasks: {} ran, {} already done, {} failed{}; reports in {}",
            args.jobs.display(),
            summary.tasks,
            summary.ran,
            summary.already_done,
            summary.failed.len(),
            if summary.cancelled > 0 { format!(", {} not finished", summary.cancelled) } else { String::new() },
            jobs.reports.display()
        );
    }
    if summary.cancelled > 0 && options.cancel.load(std::sync::atomic::Ordering::SeqCst) {
        crate::console::EXIT_INTERRUPTED
    } else if !summary.failed.is_empty() {
        EXIT_STAGE_FAILED
    } else {
        0
    }
}

fn test(registry: &Registry, args: &TestArgs) -> u8 {
    use crate::snapshots::{Outcome, TestOptions, graphs_under, junit, run_tests, table};
    for (name, v) in [("--mean", args.mean), ("--max", args.max), ("--svg", args.svg)] {
        if v.is_some_and(|v| !(v.is_finite() && v >= 0.0)) {
            eprintln!("error: {name}: give a tolerance of 0 or more");
            return EXIT_INVALID;
        }
    }
    let paths = if args.paths.is_empty() { vec![PathBuf::from(".")] } else { args.paths.clone() };
    if let Some(missing) = paths.iter().find(|p| !p.exists()) {
        eprintln!("error: {} does not exist", missing.display());
        return EXIT_INVALID;
    }
    let graphs = graphs_under(&paths);
    if graphs.is_empty() {
        eprintln!(
            "error: no graph to test under {}",
            paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        );
        return EXIT_INVALID;
    }
    let options = TestOptions {
        nodes: args.node.clone(),
        update: args.update,
        accept: args.accept,
        frames: args.frames,
        mean: args.mean,
        max: args.max,
        svg: args.svg,
        permissions: args.trust.permissions(),
        no_cache: args.no_cache,
    };
    let cases = run_tests(registry, &graphs, &options);
    let text = table(&cases);
    if args.quiet {
        let failed: Vec<_> = cases.iter().filter(|c| c.outcome.failed()).cloned().collect();
        if !failed.is_empty() {
            eprint!("{}", table(&failed));
        }
        outln!("{}", text.lines().last().unwrap_or(""));
    } else {
        emit(&text);
    }
    if let Some(path) = &args.junit
        && let Err(e) = regionink_core::context::write_atomic(path, junit(&cases).as_bytes())
    {
        eprintln!("error: cannot write {}: {e}", path.display());
        return EXIT_STAGE_FAILED;
    }
    let diffs: Vec<String> = cases
        .iter()
        .filter_map(|c| if let Outcome::Mismatch { diffs, .. } = &c.outcome { Some(diffs) } else { None })
        .flatten()
        .map(|d| d.display().to_string())
        .collect();
    if !diffs.is_empty() {
        eprintln!("diff pictures:\n  {}", diffs.join("\n  "));
    }
    if cases.iter().any(|c| c.outcome.failed()) { EXIT_STAGE_FAILED } else { 0 }
}

/// The studio `init` writes: examples/studio without its snapshots.
const STUDIO: [(&str, &str); 4] = [
    ("shot.ron", include_str!("../examples/studio/shot.ron")),
    ("turntable.ron", include_str!("../examples/studio/turntable.ron")),
    ("looks/ink.ron", include_str!("../examples/studio/looks/ink.ron")),
    (".gitignore", include_str!("../examples/studio/.gitignore")),
];

fn init(folder: &Path) -> u8 {
    if folder.exists() && std::fs::read_dir(folder).map_or(true, |mut d| d.next().is_some()) {
        eprintln!("error: {} exists and is not an empty folder", folder.display());
        return EXIT_INVALID;
    }
    for (name, text) in STUDIO {
        if let Err(e) = regionink_core::context::write_atomic(&folder.join(name), text.as_bytes()) {
            eprintln!("error: cannot write {}: {e}", folder.join(name).display());
            return EXIT_STAGE_FAILED;
        }
    }
    outln!("started a studio in {}: shot.ron and turntable.ron use the look in looks/ink.ron", folder.display());
    outln!(
        "next: cd {} && regionink run shot.ron && regionink test --update && regionink test --accept",
        folder.display()
    );
    0
}

/// `batch --check`: every task's graph validated with its job's overrides and frames.
fn check_jobs(registry: &Registry, jobs: &crate::batch::JobsFile, permissions: &Permissions) -> u8 {
    let mut bad = 0;
    for task in &jobs.tasks {
        let job = &jobs.jobs[task.job];
        let loaded = graph::sequence::load_job(
            &jobs.graph,
            registry,
            &jobs.overrides(task),
            permissions,
            task.frames,
            Some(&job.name),
        );
        if let Err(problems) = loaded {
            eprintln!("task {} ({}):", task.index, task.name);
            print_diagnostics(&problems);
            bad += 1;
        }
    }
    if bad > 0 {
        eprintln!("{}: {bad} of {} tasks are not valid", jobs.path.display(), jobs.tasks.len());
        return EXIT_INVALID;
    }
    outln!(
        "{}: ok, {} jobs, {} tasks, graph {}",
        jobs.path.display(),
        jobs.jobs.len(),
        jobs.tasks.len(),
        jobs.graph.display()
    );
    0
}

fn nodes(registry: &Registry, only: Option<&str>, json: bool, groups: Option<&Path>) -> u8 {
    let library = match groups.map(graph::groups::library).transpose() {
        Ok(l) => l.unwrap_or_default(),
        Err(problems) => {
            print_diagnostics(&problems);
            return EXIT_INVALID;
        }
    };
    let library: Vec<_> = library.into_iter().filter(|g| only.is_none_or(|o| o == g.name.value)).collect();
    let stages: Vec<_> = registry.iter().filter(|s| only.is_none_or(|o| o == s.name())).collect();
    if stages.is_empty()
        && library.is_empty()
        && let Some(o) = only
    {
        let hint = crate::diagnostics::nearest(o, registry.names())
            .map(|n| format!("; did you mean `{n}`?"))
            .unwrap_or_default();
        eprintln!("error: unknown stage `{o}`{hint}\n  known stages: {}", registry.names().join(", "));
        return EXIT_INVALID;
    }
    if json {
        let mut all: Vec<serde_json::Value> = stages.iter().map(|s| stage_json(s.as_ref())).collect();
        all.extend(library.iter().map(graph::groups::to_json));
        outln!("{}", serde_json::to_string_pretty(&all).unwrap_or_default());
    } else {
        for stage in stages {
            emit(&describe_stage(stage.as_ref()));
        }
        for g in &library {
            emit(&graph::groups::describe(g));
        }
    }
    0
}

/// A port as JSON: name, kinds (empty: any), optional, doc.
fn port_json(p: &regionink_core::PortSpec) -> serde_json::Value {
    let kinds: Vec<&str> = p.kinds.iter().map(|k| k.name()).collect();
    serde_json::json!({ "name": p.name, "kinds": kinds, "optional": p.optional, "doc": p.doc })
}

/// A stage as `nodes --json` gives it.
fn stage_json(stage: &dyn regionink_core::DynStage) -> serde_json::Value {
    let docs = stage.param_docs();
    let defaults = stage.parse_params("()").ok();
    let ports = |list: Option<Vec<regionink_core::PortSpec>>| -> Vec<serde_json::Value> {
        list.unwrap_or_default().iter().map(port_json).collect()
    };
    let parameters: Vec<serde_json::Value> = crate::graph::default_params(stage)
        .into_iter()
        .map(|(name, default)| {
            let doc = docs.iter().find(|d| d.name == name);
            serde_json::json!({
                "name": name,
                "default": default,
                "required": doc.is_some_and(|d| d.required),
                "type": doc.map_or("", |d| d.ty),
                "range": doc.and_then(|d| d.range).map(|(lo, hi)| serde_json::json!([lo, hi])),
                "doc": doc.map_or("", |d| d.doc),
            })
        })
        .collect();
    serde_json::json!({
        "name": stage.name(),
        "version": stage.version(),
        "doc": stage.doc(),
        "inputs": ports(defaults.as_ref().map(|d| stage.inputs(d))),
        "outputs": ports(defaults.as_ref().map(|d| stage.outputs(d))),
        "parameters": parameters,
    })
}

/// A validated graph as `graph --format json` gives it.
fn graph_json(g: &graph::Graph) -> serde_json::Value {
    let nodes: Vec<serde_json::Value> = g
        .nodes
        .iter()
        .map(|n| {
            let inputs: Vec<serde_json::Value> = n
                .inputs
                .iter()
                .map(|i| serde_json::json!({ "port": i.port, "from": format!("{}.{}", g.nodes[i.source].name, i.source_port) }))
                .collect();
            serde_json::json!({
                "name": n.name,
                "stage": n.stage.name(),
                "params": n.param_text,
                "inputs": inputs,
                "outputs": n.output_ports.iter().map(port_json).collect::<Vec<_>>(),
                "sink": n.is_sink(),
            })
        })
        .collect();
    serde_json::json!({ "graph": g.path.display().to_string(), "nodes": nodes })
}

fn cache(action: &CacheAction) -> u8 {
    let (CacheAction::Size { cache_dir } | CacheAction::Clean { cache_dir }) = action;
    if !cache_dir.join("v1").is_dir() {
        outln!("{}: no cache here", cache_dir.display());
        return 0;
    }
    let cache = match crate::cache::DiskCache::open(cache_dir) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: cannot open the cache folder {}: {e}", cache_dir.display());
            return EXIT_INVALID;
        }
    };
    let mb = |bytes: u64| bytes as f64 / (1 << 20) as f64;
    match action {
        CacheAction::Size { .. } => {
            let (records, bytes) = cache.usage();
            outln!("{}: {records} records, {:.1} MB", cache_dir.display(), mb(bytes));
        }
        CacheAction::Clean { .. } => {
            let (records, bytes) = cache.clear();
            outln!("{}: deleted {records} records, {:.1} MB", cache_dir.display(), mb(bytes));
        }
    }
    0
}

/// A stage's description: doc, ports (for the default parameters), parameters with defaults.
pub fn describe_stage(stage: &dyn regionink_core::DynStage) -> String {
    let mut out = format!("{} (version {})\n  {}\n", stage.name(), stage.version(), stage.doc());
    if let Ok(defaults) = stage.parse_params("()") {
        let ports = |title: &str, list: Vec<regionink_core::PortSpec>| {
            if list.is_empty() {
                return format!("  {title}: none\n");
            }
            let mut s = format!("  {title}:\n");
            for p in list {
                let opt = if p.optional { ", optional" } else { "" };
                s.push_str(&format!("    {} ({}{opt})  {}\n", p.name, p.kinds_text(), p.doc));
            }
            s
        };
        out.push_str(&ports("inputs", stage.inputs(&defaults)));
        out.push_str(&ports("outputs", stage.outputs(&defaults)));
    }
    let docs = stage.param_docs();
    let defaults = crate::graph::default_params(stage);
    if defaults.is_empty() {
        out.push_str("  parameters: none\n");
    } else {
        out.push_str("  parameters:\n");
        for (name, default) in defaults {
            let doc = docs.iter().find(|d| d.name == name);
            let req = if doc.is_some_and(|d| d.required) { " (required)" } else { "" };
            let range = match doc.and_then(|d| d.range) {
                Some((lo, hi)) => format!(" in [{lo}, {hi}]"),
                None => String::new(),
            };
            out.push_str(&format!("    {name} = {default}{req}{range}  {}\n", doc.map_or("", |d| d.doc)));
        }
    }
    out.push('\n');
    out
}
