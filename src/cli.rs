//! The command line: `run`, `watch`, `check`, `nodes`, `graph --dot`, `trust`.
//!
//! Exit codes: 0 success; 1 a stage failed; 2 the graph or the command line is invalid;
//! 130 interrupted (Ctrl-C during `run`). A plugin crate calls [`main_with`] with a registry
//! holding the built-in stages and its own.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use regionink_core::Registry;

use crate::cache::CacheKey;
use crate::console::{
    ColourChoice, EXIT_INVALID, MessageFormat, finish_run, interrupt_flag, open_cache, print_diagnostics,
};
use crate::diagnostics::Diagnostics;
use crate::engine::{Engine, RunOptions};
use crate::graph::{self, Override};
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
    /// Validate a graph without running anything; says which programs it would run.
    Check(CheckArgs),
    /// List every stage with its ports, parameters and defaults.
    Nodes {
        /// Only this stage.
        stage: Option<String>,
    },
    /// Print the graph.
    Graph {
        #[command(flatten)]
        graph: GraphArgs,
        /// As Graphviz DOT (the only format for now).
        #[arg(long)]
        dot: bool,
    },
    /// Trust folders: graphs in them (or below) may run programs (`exec` nodes) without
    /// --allow-exec. Adds them to the trust file; with no folder, lists the trusted ones.
    Trust {
        /// Folders to trust.
        folders: Vec<PathBuf>,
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
    /// Worker threads [default: the number of cores].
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
        Command::Nodes { stage } => nodes(&registry, stage.as_deref()),
        Command::Trust { folders } => trust(&folders),
        // Printing the DAG runs nothing and writes nothing.
        Command::Graph { graph, dot: _ } => match load(&registry, &graph, &Permissions::everything()) {
            Ok(g) => {
                print!("{}", g.to_dot());
                0
            }
            Err(code) => code,
        },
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
    // A malformed `--set` does not hide the graph's own problems: all are reported together.
    let (overrides, mut problems): (Vec<_>, Vec<_>) =
        args.set.iter().map(|s| Override::parse(s)).partition(Result::is_ok);
    let overrides: Vec<Override> = overrides.into_iter().filter_map(Result::ok).collect();
    let mut problems: Vec<_> = problems.drain(..).filter_map(Result::err).collect();
    match graph::load(&args.graph, registry, &overrides, permissions) {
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
    match load(registry, &args.graph, &args.trust.permissions()) {
        Ok(g) => {
            println!("{}: ok, {} nodes, {} sinks", args.graph.graph.display(), g.nodes.len(), g.sinks().len());
            let programs = g.programs();
            if programs.is_empty() {
                println!("it runs no programs");
            } else {
                let why = g.exec_allowed.as_ref().map(|w| format!(" ({w})")).unwrap_or_default();
                println!("it runs {} program(s){why}:", programs.len());
                for (node, command) in programs {
                    println!("  {node}: {command}");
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
                println!(
                    "it writes {} file(s) outside its folder (given on the command line, or --allow-outside):",
                    outside.len()
                );
                for (node, path) in outside {
                    println!("  {node}: {path}");
                }
            }
            0
        }
        Err(code) => code,
    }
}

fn trust(folders: &[PathBuf]) -> u8 {
    if folders.is_empty() {
        let (permissions, warnings) = Permissions::from_environment(false, false);
        for w in warnings {
            eprintln!("warning: {w}");
        }
        let file = crate::trust::trust_file().map_or_else(|| "(no trust file)".into(), |f| f.display().to_string());
        if permissions.trusted.is_empty() {
            println!("no trusted folders (trust file: {file}; {}: unset or empty)", crate::trust::TRUSTED_ENV);
        }
        for t in &permissions.trusted {
            println!("{}  ({})", t.path.display(), t.source);
        }
        return 0;
    }
    let mut code = 0;
    for folder in folders {
        match crate::trust::add_trusted(folder) {
            Ok((file, true)) => println!("trusted {} (added to {})", folder.display(), file.display()),
            Ok((file, false)) => println!("{} was already trusted ({})", folder.display(), file.display()),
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
    }
}

/// The cache bound: `--cache-max`, else `$REGIONINK_CACHE_MAX` (warning when it does not
/// parse), else [`crate::cache::DEFAULT_LIMIT`].
fn cache_max(args: &RunArgs) -> u64 {
    args.cache_max.unwrap_or_else(|| match std::env::var("REGIONINK_CACHE_MAX") {
        Ok(v) => crate::cache::parse_size(&v).unwrap_or_else(|e| {
            eprintln!("warning: REGIONINK_CACHE_MAX: {e}; using the default bound");
            crate::cache::DEFAULT_LIMIT
        }),
        Err(_) => crate::cache::DEFAULT_LIMIT,
    })
}

fn run(registry: Registry, args: &RunArgs) -> u8 {
    let graph = match load(&registry, &args.graph, &args.trust.permissions()) {
        Ok(g) => g,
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
    options.progress = Progress::for_terminal(args.quiet);
    options.cancel = interrupt_flag();
    match engine.run(&graph, &options) {
        Ok(report) => finish_run(&report, args.report.as_deref(), args.quiet),
        Err(e) => {
            eprintln!("error: {e}");
            EXIT_INVALID
        }
    }
}

fn nodes(registry: &Registry, only: Option<&str>) -> u8 {
    let mut any = false;
    for stage in registry.iter() {
        if only.is_some_and(|o| o != stage.name()) {
            continue;
        }
        any = true;
        print!("{}", describe_stage(stage.as_ref()));
    }
    if !any && let Some(o) = only {
        let hint = crate::diagnostics::nearest(o, registry.names())
            .map(|n| format!("; did you mean `{n}`?"))
            .unwrap_or_default();
        eprintln!("error: unknown stage `{o}`{hint}\n  known stages: {}", registry.names().join(", "));
        return EXIT_INVALID;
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
    let defaults = crate::graph::validate::default_params(stage);
    if defaults.is_empty() {
        out.push_str("  parameters: none\n");
    } else {
        out.push_str("  parameters:\n");
        for (name, default) in defaults {
            let doc = docs.iter().find(|d| d.name == name);
            let req = if doc.is_some_and(|d| d.required) { " (required)" } else { "" };
            out.push_str(&format!("    {name} = {default}{req}  {}\n", doc.map_or("", |d| d.doc)));
        }
    }
    out.push('\n');
    out
}
