//! `exec`: runs any external program as a stage — the plugin mechanism of regionink.
//!
//! Owns the exec protocol, which is what plugin authors read:
//!
//! # Ports
//! The node declares its ports in its parameters: `inputs: {"image": Image}` and
//! `outputs: {"image": Image, "stats": Data}` (port names: letters, digits, `_`, `-`).
//!
//! # What the program gets
//! Each run happens in a fresh temporary folder `DIR` (deleted afterwards):
//! - every input is written to `DIR/in/`: an `Image` with 8-bit RGBA pixels as
//!   `in/<name>.png` (8-bit RGBA, non-interlaced), a float (`GrayF32`) image as `in/<name>.exr`
//!   (one `f32` channel `Y`, uncompressed), every other kind as `in/<name>.json` (or
//!   `in/<name>.ron` with `format: Ron`) holding the value's payload — the `Scene`, `Camera`,
//!   `Buffers` or free-form `Data` struct as regionink serializes it. In JSON, non-finite
//!   numbers are `null`: `Buffers.depth` is `null` on background pixels.
//! - `DIR/manifest.json` describes every port with absolute paths:
//!   ```json
//!   {
//!     "protocol": 1,
//!     "dir": "/tmp/regionink-exec-XXXX",
//!     "inputs":  { "image": { "kind": "Image", "path": "/tmp/regionink-exec-XXXX/in/image.png" } },
//!     "outputs": { "image": { "kind": "Image", "path": "/tmp/regionink-exec-XXXX/out/image.png" } }
//!   }
//!   ```
//!   The folder `DIR/out/` exists and is empty.
//! - The program runs with `args`, in which `{manifest}` (the manifest's path), `{dir}`
//!   (`DIR`), `{in:NAME}` and `{out:NAME}` (a port's file) are replaced; other braces are left
//!   as written. An argument that names an existing file relative to the graph folder
//!   (`plugins/posterize.py`) is passed as that file's absolute path.
//! - The working directory is `DIR`; stdin is empty (`/dev/null`).
//! - The environment is only [`BASE_ENV`] (`PATH`, `HOME`, `USER`, `LOGNAME`, `LANG`,
//!   `LANGUAGE`, `TZ`, `TMPDIR`, every `LC_*`, and on Windows what a process needs to start),
//!   `REGIONINK_MANIFEST` (the manifest's path), and the variables the node names in `env`
//!   (`env: ["PYTHONPATH"]`), each passed when regionink has it. Their values are not part of
//!   the cache key.
//! - `program` is a command looked up on `PATH` (`python3`), or, when it contains a `/`, a file
//!   relative to the graph folder (`plugins/posterize.sh`; it must be executable).
//!
//! # Trust
//! An `exec` node runs a program, so a graph holding one is refused before anything runs unless
//! the user allowed it: `--allow-exec`, or the graph's folder listed as trusted (the engine's
//! `trust` module). The stage declares its command line in [`Stage::effects`] for that check.
//!
//! # What the program must do
//! Write every output to the path the manifest gives and exit with status 0:
//! `out/<name>.png` for an `Image` (any PNG; it is read as 8-bit RGBA) — or instead
//! `out/<name>.exr` for a float image (its channel `Y`, or its only channel) — and
//! `out/<name>.json` for every other kind, holding the kind's payload (`Data`: any JSON; for
//! `Buffers`, `null` depth is background). A missing or unreadable output file is an error
//! naming the file and the port.
//!
//! # Failure, time and cancellation
//! - A non-zero exit (or death by a signal) is an error showing the status and the last 20
//!   lines of stderr (of stdout when stderr is empty).
//! - `timeout_s` (default 60) bounds the run: the program is killed and the error says
//!   "timed out after N s". A cancelled run (Ctrl-C, or watch mode saw a newer change) kills
//!   the program too. On Unix the program runs in its own process group and the whole group is
//!   killed, so processes it started die with it.
//! - On success, lines the program wrote to stderr become warnings of the node (the last 20).
//!
//! # Caching
//! The node's cache key covers its inputs and parameters. In addition, `program` when it is a
//! file, and every argument that names an existing file relative to the graph folder (such as
//! `plugins/posterize.py`), are recorded as dependencies: editing the script re-runs the node.
//! A program found on `PATH` and files a script opens on its own are not tracked. Outputs must
//! depend only on the inputs for caching to be correct; a plugin that writes files elsewhere
//! does so outside regionink's bookkeeping.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use regionink_core::stage::{input, require_positive};
use regionink_core::{
    Context, ImageData, Inputs, Outputs, ParamIssue, Params, PortSpec, Stage, StageError, Value, ValueKind,
};
use serde::{Deserialize, Serialize};

use crate::codec::{
    ExrCompression, check_image, decode_exr_gray, decode_png, encode_exr, encode_png, payload_json, payload_ron,
    value_from_json,
};

/// Version of the file protocol, written into every manifest as `protocol`.
pub const PROTOCOL_VERSION: u32 = 1;
/// How many trailing lines of stderr an error shows and a successful run forwards as warnings.
pub const TAIL_LINES: usize = 20;
/// The longest accepted `timeout_s` (about 31 years: "no timeout" in practice).
const MAX_TIMEOUT_S: f64 = 1e9;
/// How often the child is polled for exit, timeout and cancellation.
const POLL: Duration = Duration::from_millis(10);
/// The variables a program gets from regionink's environment whatever its node says (when they
/// are set). `LC_*` variables are passed too.
pub const BASE_ENV: &[&str] = &[
    "PATH",
    "HOME",
    "USER",
    "LOGNAME",
    "LANG",
    "LANGUAGE",
    "TZ",
    "TMPDIR", // Unix
    "SYSTEMROOT",
    "WINDIR",
    "TEMP",
    "TMP",
    "PATHEXT",
    "COMSPEC",
    "USERPROFILE", // Windows
];
/// Bytes kept of each of stdout and stderr (the tail; enough for [`TAIL_LINES`] long lines).
const TAIL_BYTES: usize = 64 * 1024;

/// How structured (non-image) inputs are written for the program.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum StructuredFormat {
    /// `in/<name>.json` (non-finite numbers become `null`).
    #[default]
    Json,
    /// `in/<name>.ron` (keeps `inf` and `NaN`).
    Ron,
}

/// Parameters of `exec`.
#[derive(Serialize, Deserialize, Clone, Debug, Params)]
#[serde(default, deny_unknown_fields)]
pub struct ExecParams {
    /// command on PATH (python3), or a file relative to the graph folder when it contains a /
    #[param(required)]
    pub program: String,
    /// arguments; {manifest}, {dir}, {in:NAME}, {out:NAME} are replaced by paths
    pub args: Vec<String>,
    /// input ports, name: kind, e.g. {"image": Image}
    pub inputs: BTreeMap<String, ValueKind>,
    /// output ports, name: kind, e.g. {"image": Image}
    pub outputs: BTreeMap<String, ValueKind>,
    /// how non-image inputs are written: Json | Ron
    pub format: StructuredFormat,
    /// seconds before the program is killed
    pub timeout_s: f64,
    /// names of environment variables passed to the program besides PATH, HOME, LANG, TZ, TMPDIR,
    /// LC_* and a few more
    pub env: Vec<String>,
}

impl Default for ExecParams {
    fn default() -> Self {
        Self {
            program: String::new(),
            args: Vec::new(),
            inputs: BTreeMap::new(),
            outputs: BTreeMap::new(),
            format: StructuredFormat::Json,
            timeout_s: 60.0,
            env: Vec::new(),
        }
    }
}

/// The `exec` stage.
pub struct Exec;

impl Stage for Exec {
    type Params = ExecParams;

    fn name(&self) -> &'static str {
        "exec"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Runs an external program as a stage: writes the inputs and a manifest.json into a temporary folder \
         (images as PNG/EXR, other values as JSON), runs the program, reads the outputs it wrote back."
    }
    fn validate(&self, p: &Self::Params) -> Vec<ParamIssue> {
        let mut issues = Vec::new();
        if p.program.trim().is_empty() {
            issues.push(ParamIssue::new("program", "must name the program to run"));
        }
        require_positive(&mut issues, "timeout_s", p.timeout_s);
        if p.timeout_s.is_finite() && p.timeout_s > MAX_TIMEOUT_S {
            issues.push(ParamIssue::new("timeout_s", format!("must be at most 1e9 s, got {:e}", p.timeout_s)));
        }
        for (param, ports) in [("inputs", &p.inputs), ("outputs", &p.outputs)] {
            for name in ports.keys() {
                if !valid_port_name(name) {
                    issues.push(ParamIssue::new(
                        param,
                        format!("port name `{name}` must be 1-64 letters, digits, `_` or `-`, not starting with `-`"),
                    ));
                }
            }
        }
        for name in &p.env {
            if name.is_empty() || name.contains(['=', '\0']) {
                issues.push(ParamIssue::new("env", format!("`{name}` is not an environment variable name")));
            }
        }
        for arg in &p.args {
            for placeholder in placeholders(arg) {
                let missing = match placeholder {
                    Placeholder::In(name) => !p.inputs.contains_key(name),
                    Placeholder::Out(name) => !p.outputs.contains_key(name),
                    _ => false,
                };
                if missing {
                    issues.push(ParamIssue::new("args", format!("`{arg}` names a port that is not declared")));
                }
            }
        }
        issues
    }
    fn inputs(&self, p: &Self::Params) -> Vec<PortSpec> {
        p.inputs
            .iter()
            .map(|(name, &kind)| {
                PortSpec::new(
                    name,
                    kind,
                    &format!("written to in/{name}.{} for the program", input_ext(kind, p.format)),
                )
            })
            .collect()
    }
    fn outputs(&self, p: &Self::Params) -> Vec<PortSpec> {
        p.outputs
            .iter()
            .map(|(name, &kind)| {
                let file = if kind == ValueKind::Image {
                    format!("out/{name}.png (or .exr)")
                } else {
                    format!("out/{name}.json")
                };
                PortSpec::new(name, kind, &format!("read from {file} the program writes"))
            })
            .collect()
    }
    fn effects(&self, p: &Self::Params) -> regionink_core::Effects {
        regionink_core::Effects { writes: Vec::new(), runs: Some(command_line(p)) }
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        run_exec(ctx, inputs, p)
    }
}

fn valid_port_name(name: &str) -> bool {
    (1..=64).contains(&name.len())
        && !name.starts_with('-')
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

/// File extension an input of `kind` is written with (`png` stands for "png or exr" of images).
fn input_ext(kind: ValueKind, format: StructuredFormat) -> &'static str {
    match (kind, format) {
        (ValueKind::Image, _) => "png",
        (_, StructuredFormat::Json) => "json",
        (_, StructuredFormat::Ron) => "ron",
    }
}

/// A `{...}` token of an argument.
#[derive(Debug, PartialEq)]
enum Placeholder<'a> {
    Manifest,
    Dir,
    In(&'a str),
    Out(&'a str),
}

fn parse_placeholder(token: &str) -> Option<Placeholder<'_>> {
    match token {
        "manifest" => Some(Placeholder::Manifest),
        "dir" => Some(Placeholder::Dir),
        _ => {
            if let Some(name) = token.strip_prefix("in:") {
                Some(Placeholder::In(name))
            } else {
                token.strip_prefix("out:").map(Placeholder::Out)
            }
        }
    }
}

/// Splits an argument into literal text and placeholders; unknown `{...}` stay literal.
fn segments(arg: &str) -> Vec<Result<&str, Placeholder<'_>>> {
    let mut out = Vec::new();
    let mut rest = arg;
    while let Some(open) = rest.find('{') {
        let Some(len) = rest[open..].find('}') else {
            break;
        };
        let token = &rest[open + 1..open + len];
        if let Some(placeholder) = parse_placeholder(token) {
            if open > 0 {
                out.push(Ok(&rest[..open]));
            }
            out.push(Err(placeholder));
        } else {
            out.push(Ok(&rest[..open + len + 1]));
        }
        rest = &rest[open + len + 1..];
    }
    if !rest.is_empty() {
        out.push(Ok(rest));
    }
    out
}

fn placeholders(arg: &str) -> impl Iterator<Item = Placeholder<'_>> {
    segments(arg).into_iter().filter_map(Result::err)
}

/// One port's entry in the manifest.
#[derive(Serialize, Debug)]
struct PortFile {
    kind: ValueKind,
    path: String,
}

/// `manifest.json`; field order is the file's order.
#[derive(Serialize, Debug)]
struct Manifest {
    protocol: u32,
    dir: String,
    inputs: BTreeMap<String, PortFile>,
    outputs: BTreeMap<String, PortFile>,
}

fn path_text(path: &Path) -> Result<String, StageError> {
    path.to_str()
        .map(str::to_string)
        .ok_or_else(|| StageError::file(path, "exec needs UTF-8 paths for its scratch folder"))
}

/// A spawned program, killed (with its process group) when dropped before it finished.
struct Running {
    child: Child,
    finished: bool,
}

/// The process groups of the programs running now, so that a process about to exit at once
/// (a second Ctrl-C) can kill them first: they are in groups of their own, which the terminal's
/// Ctrl-C does not reach.
static RUNNING_GROUPS: std::sync::Mutex<Vec<u32>> = std::sync::Mutex::new(Vec::new());

/// Kills every program `exec` is running now, with the processes they started.
pub fn kill_running_programs() {
    #[cfg(unix)]
    for &id in RUNNING_GROUPS.lock().unwrap_or_else(|e| e.into_inner()).iter() {
        if let Some(pid) = i32::try_from(id).ok().and_then(rustix::process::Pid::from_raw)
            && id > 1
        {
            let _ = rustix::process::kill_process_group(pid, rustix::process::Signal::KILL);
        }
    }
}

impl Running {
    fn new(child: Child) -> Self {
        RUNNING_GROUPS.lock().unwrap_or_else(|e| e.into_inner()).push(child.id());
        Self { child, finished: false }
    }
}

impl Running {
    /// Kills the program and every process of its group, and reaps the program.
    fn kill(&mut self) {
        #[cfg(unix)]
        {
            // The program leads its own group (`process_group(0)`). While it is unreaped, or
            // while any member of the group lives (one holding our pipes, after a timeout), the
            // kernel does not hand the group id to another process. Never signal group 1.
            let pid = rustix::process::Pid::from_child(&self.child);
            if pid.as_raw_nonzero().get() > 1 {
                let _ = rustix::process::kill_process_group(pid, rustix::process::Signal::KILL);
            }
        }
        if !self.finished {
            let _ = self.child.kill();
            let _ = self.child.wait();
            self.finished = true;
        }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        // An early return (an error while waiting) must not leave the program running.
        if !self.finished {
            self.kill();
        }
        let id = self.child.id();
        RUNNING_GROUPS.lock().unwrap_or_else(|e| e.into_inner()).retain(|&g| g != id);
    }
}

/// Reads a pipe to its end on a thread, keeping the last [`TAIL_BYTES`]..2x bytes, and sends
/// them as `(index, tail)`.
fn read_tail(mut pipe: impl Read + Send + 'static, index: usize, tx: mpsc::Sender<(usize, Vec<u8>)>) {
    std::thread::spawn(move || {
        let mut tail = Vec::new();
        let mut buf = [0u8; 8192];
        loop {
            match pipe.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    tail.extend_from_slice(&buf[..n]);
                    if tail.len() > 2 * TAIL_BYTES {
                        tail.drain(..tail.len() - TAIL_BYTES);
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(_) => break,
            }
        }
        let _ = tx.send((index, tail));
    });
}

/// The last `n` non-empty lines of captured output, and how many lines there were in all.
fn tail_lines(bytes: &[u8], n: usize) -> (Vec<String>, usize) {
    let text = String::from_utf8_lossy(bytes);
    let lines: Vec<&str> = text.lines().map(str::trim_end).filter(|l| !l.is_empty()).collect();
    let total = lines.len();
    (lines[total.saturating_sub(n)..].iter().map(|l| l.to_string()).collect(), total)
}

/// "; last 3 lines of stderr:\n  a\n  b\n  c", or "" when there is nothing to show.
fn describe_output(stderr: &[u8], stdout: &[u8]) -> String {
    for (name, bytes) in [("stderr", stderr), ("stdout", stdout)] {
        let (lines, total) = tail_lines(bytes, TAIL_LINES);
        if lines.is_empty() {
            continue;
        }
        let what = if total > lines.len() {
            format!("last {} of {total} lines", lines.len())
        } else if total == 1 {
            "1 line".to_string()
        } else {
            format!("{total} lines")
        };
        let body: String = lines.iter().map(|l| format!("\n  {l}")).collect();
        return format!("; {name} ({what}):{body}");
    }
    "; it wrote nothing to stderr or stdout".into()
}

/// The program and its arguments as written, each quoted when it has to be.
fn command_line(p: &ExecParams) -> String {
    let quote = |word: &str| {
        if !word.is_empty() && word.bytes().all(|b| b.is_ascii_alphanumeric() || b"{}:/._-=+,@%".contains(&b)) {
            word.to_string()
        } else {
            format!("{word:?}")
        }
    };
    std::iter::once(p.program.as_str())
        .chain(p.args.iter().map(String::as_str))
        .map(quote)
        .collect::<Vec<_>>()
        .join(" ")
}

/// How the program is named in messages: `program arg arg`, shortened.
fn command_text(p: &ExecParams) -> String {
    let mut text = p.program.clone();
    for arg in &p.args {
        text.push(' ');
        text.push_str(arg);
    }
    if text.chars().count() > 120 {
        text = text.chars().take(117).collect::<String>() + "...";
    }
    text
}

fn run_exec(ctx: &Context, inputs: &Inputs, p: &ExecParams) -> Result<Outputs, StageError> {
    let issues = Exec.validate(p);
    if let Some(issue) = issues.into_iter().next() {
        return Err(StageError::param(&issue.param, format!("{}: {}", issue.param, issue.message)));
    }
    let timeout = Duration::try_from_secs_f64(p.timeout_s)
        .map_err(|_| StageError::param("timeout_s", format!("timeout_s: invalid value {}", p.timeout_s)))?;
    let cmd_text = command_text(p);

    let (program_file, file_args) = program_and_file_args(ctx, p)?;

    // Scratch folder: inputs, manifest, room for outputs.
    let scratch = tempfile::Builder::new()
        .prefix("regionink-exec-")
        .tempdir()
        .map_err(|e| StageError::new(format!("exec: cannot create a temporary folder: {e}")))?;
    let dir = scratch.path();
    let out_dir = dir.join("out");
    let Scratch { manifest, manifest_text, port_paths } = write_scratch(dir, inputs, p)?;

    let args: Vec<String> = p
        .args
        .iter()
        .enumerate()
        .map(|(i, arg)| {
            if let Some(absolute) = file_args.get(&i) {
                return absolute.clone();
            }
            segments(arg)
                .into_iter()
                .map(|s| match s {
                    Ok(text) => text.to_string(),
                    Err(Placeholder::Manifest) => manifest_text.clone(),
                    Err(Placeholder::Dir) => manifest.dir.clone(),
                    // Validation guarantees every named port exists.
                    Err(Placeholder::In(n)) => port_paths.get(&(true, n)).cloned().unwrap_or_default(),
                    Err(Placeholder::Out(n)) => port_paths.get(&(false, n)).cloned().unwrap_or_default(),
                })
                .collect()
        })
        .collect();

    // Run.
    let mut command = match &program_file {
        Some(path) => Command::new(path),
        None => Command::new(&p.program),
    };
    command
        .args(&args)
        .current_dir(dir)
        .env_clear()
        .envs(program_env(&p.env))
        .env("REGIONINK_MANIFEST", &manifest_text);
    command.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    #[cfg(unix)]
    {
        use std::os::unix::process::CommandExt;
        command.process_group(0);
    }
    let child = command.spawn().map_err(|e| spawn_error(p, program_file.as_deref(), &e))?;
    let mut running = Running::new(child);
    let (tx, rx) = mpsc::channel();
    if let Some(out) = running.child.stdout.take() {
        read_tail(out, 0, tx.clone());
    }
    if let Some(err) = running.child.stderr.take() {
        read_tail(err, 1, tx.clone());
    }
    drop(tx);

    let (status, stdout, stderr) = wait_for(ctx, &mut running, &rx, timeout, p)?;
    if !status.success() {
        return Err(StageError::new(format!("`{cmd_text}` failed with {status}{}", describe_output(&stderr, &stdout))));
    }
    let (lines, total) = tail_lines(&stderr, TAIL_LINES);
    if total > lines.len() {
        ctx.warn(format!("stderr: ({} earlier lines not shown)", total - lines.len()));
    }
    for line in lines {
        ctx.warn(format!("stderr: {line}"));
    }

    // Read the outputs back.
    let mut outputs = Outputs::new();
    for (name, &kind) in &p.outputs {
        let value = read_output(ctx, &out_dir, name, kind)?;
        outputs.insert(name.clone(), value);
    }
    Ok(outputs)
}

/// The program's file when it names one, and the arguments that name files of the graph
/// folder, made absolute (the program runs in its scratch folder); all recorded as dependencies.
fn program_and_file_args(
    ctx: &Context,
    p: &ExecParams,
) -> Result<(Option<PathBuf>, BTreeMap<usize, String>), StageError> {
    let program_file = if p.program.contains('/') {
        let path = ctx.resolve(&p.program);
        if !path.is_file() {
            return Err(StageError::param(
                "program",
                format!("program `{}` not found: {} is not a file", p.program, path.display()),
            ));
        }
        ctx.depend_on_file(&path)?;
        Some(path)
    } else {
        None
    };
    // Arguments naming files of the graph folder become absolute (the program runs in its
    // scratch folder).
    let mut file_args: BTreeMap<usize, String> = BTreeMap::new();
    for (i, arg) in p.args.iter().enumerate() {
        if !arg.is_empty() && !arg.contains('{') {
            let path = ctx.resolve(arg);
            if path.is_file() {
                ctx.depend_on_file(&path)?;
                file_args.insert(i, path_text(&path)?);
            }
        }
    }

    Ok((program_file, file_args))
}

/// What the program is told: the manifest (and its path), and each port's file by (input?, name).
struct Scratch<'p> {
    manifest: Manifest,
    manifest_text: String,
    port_paths: BTreeMap<(bool, &'p str), String>,
}

/// Writes the inputs and the manifest into the scratch folder `dir`, with an empty `out/`.
fn write_scratch<'p>(dir: &Path, inputs: &Inputs, p: &'p ExecParams) -> Result<Scratch<'p>, StageError> {
    let (in_dir, out_dir) = (dir.join("in"), dir.join("out"));
    for d in [&in_dir, &out_dir] {
        std::fs::create_dir(d).map_err(|e| StageError::file(d, format!("cannot create: {e}")))?;
    }
    let scratch_write = |path: &Path, bytes: &[u8]| {
        std::fs::write(path, bytes).map_err(|e| StageError::file(path, format!("cannot write: {e}")))
    };

    let mut manifest = Manifest {
        protocol: PROTOCOL_VERSION,
        dir: path_text(dir)?,
        inputs: BTreeMap::new(),
        outputs: BTreeMap::new(),
    };
    let mut port_paths: BTreeMap<(bool, &str), String> = BTreeMap::new();
    for (name, &kind) in &p.inputs {
        let value = input(inputs, name)?;
        if value.kind() != kind {
            return Err(StageError::new(format!("input `{name}` is declared {kind} but received {}", value.kind())));
        }
        let (file, bytes) =
            encode_input(value, name, p.format).map_err(|e| StageError::new(format!("input `{name}`: {e}")))?;
        let path = in_dir.join(file);
        scratch_write(&path, &bytes)?;
        let text = path_text(&path)?;
        port_paths.insert((true, name), text.clone());
        manifest.inputs.insert(name.clone(), PortFile { kind, path: text });
    }
    for (name, &kind) in &p.outputs {
        let ext = if kind == ValueKind::Image { "png" } else { "json" };
        let text = path_text(&out_dir.join(format!("{name}.{ext}")))?;
        port_paths.insert((false, name), text.clone());
        manifest.outputs.insert(name.clone(), PortFile { kind, path: text });
    }
    let manifest_path = dir.join("manifest.json");
    let mut manifest_bytes = serde_json::to_vec_pretty(&manifest)
        .map_err(|e| StageError::new(format!("exec: cannot serialize the manifest: {e}")))?;
    manifest_bytes.push(b'\n');
    scratch_write(&manifest_path, &manifest_bytes)?;
    let manifest_text = path_text(&manifest_path)?;
    Ok(Scratch { manifest, manifest_text, port_paths })
}

/// Waits for the program to exit and close its output, polling for cancellation and the
/// timeout (both kill its whole group); its exit status and the tails of stdout and stderr.
fn wait_for(
    ctx: &Context,
    running: &mut Running,
    rx: &mpsc::Receiver<(usize, Vec<u8>)>,
    timeout: Duration,
    p: &ExecParams,
) -> Result<(ExitStatus, Vec<u8>, Vec<u8>), StageError> {
    let cmd_text = command_text(p);
    let started = Instant::now();
    let deadline = started + timeout;
    let mut captured: [Option<Vec<u8>>; 2] = [None, None];
    let mut status: Option<ExitStatus> = None;
    loop {
        if status.is_none() {
            status = running
                .child
                .try_wait()
                .map_err(|e| StageError::new(format!("`{cmd_text}`: cannot wait for the program: {e}")))?;
            if status.is_some() {
                running.finished = true;
            }
        }
        if status.is_some() && captured.iter().all(Option::is_some) {
            break;
        }
        if ctx.is_cancelled() {
            running.kill();
            return Err(StageError::cancelled());
        }
        let now = Instant::now();
        if now >= deadline {
            running.kill();
            // The group is dead, so the pipes close: collect what it said, briefly.
            let grace = Instant::now() + Duration::from_millis(200);
            while captured.iter().any(Option::is_none) {
                let left = grace.saturating_duration_since(Instant::now());
                match rx.recv_timeout(left) {
                    Ok((i, bytes)) => captured[i] = Some(bytes),
                    Err(_) => break,
                }
            }
            let [stdout, stderr] = captured.map(Option::unwrap_or_default);
            let still =
                if status.is_some() { " (it exited, but a process it started kept its output open)" } else { "" };
            return Err(StageError::new(format!(
                "`{cmd_text}` timed out after {} s and was killed{still}{}",
                p.timeout_s,
                describe_output(&stderr, &stdout)
            )));
        }
        let wait = POLL.min(deadline - now);
        match rx.recv_timeout(wait) {
            Ok((i, bytes)) => captured[i] = Some(bytes),
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => std::thread::sleep(wait),
        }
    }
    let [stdout, stderr] = captured.map(Option::unwrap_or_default);
    Ok((status.unwrap_or_default(), stdout, stderr))
}

/// The environment a program gets: [`BASE_ENV`], `LC_*` and the variables its node names, as
/// far as regionink has them.
fn program_env(named: &[String]) -> Vec<(std::ffi::OsString, std::ffi::OsString)> {
    std::env::vars_os()
        .filter(|(key, _)| {
            key.to_str().is_some_and(|k| BASE_ENV.contains(&k) || k.starts_with("LC_") || named.iter().any(|n| n == k))
        })
        .collect()
}

fn spawn_error(p: &ExecParams, file: Option<&Path>, e: &std::io::Error) -> StageError {
    use std::io::ErrorKind;
    let message = match (file, e.kind()) {
        (None, ErrorKind::NotFound) => format!("program `{}` not found on PATH", p.program),
        (Some(path), ErrorKind::NotFound) => format!(
            "cannot run {}: {e} (if it is a script, does its #! line name an installed interpreter?)",
            path.display()
        ),
        (Some(path), ErrorKind::PermissionDenied) => format!(
            "cannot run {}: it is not executable (chmod +x it, or run it through its interpreter: \
             program: \"python3\", args: [\"{}\"])",
            path.display(),
            p.program
        ),
        (_, _) => format!("cannot run program `{}`: {e}", p.program),
    };
    StageError::param("program", message)
}

/// The scratch file name and bytes of one input value.
fn encode_input(value: &Value, name: &str, format: StructuredFormat) -> Result<(String, Vec<u8>), String> {
    Ok(match value {
        Value::Image(image) => {
            check_image(image)?;
            match &image.data {
                ImageData::Rgba8(d) => {
                    (format!("{name}.png"), encode_png(image.width, image.height, d, crate::codec::PngColour::Rgba8)?)
                }
                ImageData::GrayF32(d) => (
                    format!("{name}.exr"),
                    encode_exr(image.width, image.height, vec![("Y", d.clone())], ExrCompression::None)?,
                ),
            }
        }
        other => match format {
            StructuredFormat::Json => (format!("{name}.json"), payload_json(other, false)?),
            StructuredFormat::Ron => (format!("{name}.ron"), payload_ron(other)?),
        },
    })
}

fn read_output(ctx: &Context, out_dir: &Path, name: &str, kind: ValueKind) -> Result<Value, StageError> {
    let read = |path: &PathBuf| {
        std::fs::read(path)
            .map_err(|e| StageError::new(format!("output `{name}`: cannot read {}: {e}", path.display())))
    };
    let fail = |path: &Path, e: String| StageError::new(format!("output `{name}`: {}: {e}", path.display()));
    if kind == ValueKind::Image {
        let (png, exr) = (out_dir.join(format!("{name}.png")), out_dir.join(format!("{name}.exr")));
        if png.exists() {
            if exr.exists() {
                ctx.warn(format!("output `{name}`: the program wrote both {name}.png and {name}.exr; using the PNG"));
            }
            let image = decode_png(&read(&png)?).map_err(|e| fail(&png, e))?;
            Ok(Value::Image(image.into()))
        } else if exr.exists() {
            let image = decode_exr_gray(&read(&exr)?).map_err(|e| fail(&exr, e))?;
            Ok(Value::Image(image.into()))
        } else {
            Err(StageError::new(format!(
                "output `{name}` (Image): the program did not write {} (nor {name}.exr)",
                png.display()
            )))
        }
    } else {
        let path = out_dir.join(format!("{name}.json"));
        if !path.exists() {
            return Err(StageError::new(format!(
                "output `{name}` ({kind}): the program did not write {}",
                path.display()
            )));
        }
        value_from_json(kind, &read(&path)?).map_err(|e| fail(&path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placeholders_are_split_out_and_unknown_braces_stay() {
        let s = segments("--in={in:image},{x}:{out:res}{dir}");
        assert_eq!(
            s,
            vec![
                Ok("--in="),
                Err(Placeholder::In("image")),
                Ok(",{x}"),
                Ok(":"),
                Err(Placeholder::Out("res")),
                Err(Placeholder::Dir)
            ]
        );
        assert_eq!(segments("{unclosed"), vec![Ok("{unclosed")]);
        assert_eq!(segments("{manifest}"), vec![Err(Placeholder::Manifest)]);
        assert!(segments("").is_empty());
    }

    #[test]
    fn validation_catches_bad_ports_placeholders_and_timeouts() {
        let p = ExecParams {
            program: "".into(),
            args: vec!["{in:nope}".into(), "{out:image}".into(), "{json: 1}".into()],
            inputs: BTreeMap::from([("bad name".into(), ValueKind::Image)]),
            outputs: BTreeMap::from([("image".into(), ValueKind::Image)]),
            timeout_s: -1.0,
            ..Default::default()
        };
        let issues: Vec<(String, String)> = Exec.validate(&p).into_iter().map(|i| (i.param, i.message)).collect();
        assert_eq!(
            issues,
            vec![
                ("program".into(), "must name the program to run".into()),
                ("timeout_s".into(), "must be a finite number > 0, got -1".into()),
                (
                    "inputs".into(),
                    "port name `bad name` must be 1-64 letters, digits, `_` or `-`, not starting with `-`".into()
                ),
                ("args".into(), "`{in:nope}` names a port that is not declared".into()),
            ]
        );
        let huge = ExecParams { program: "x".into(), timeout_s: 1e300, ..Default::default() };
        assert_eq!(Exec.validate(&huge)[0].message, "must be at most 1e9 s, got 1e300");
    }

    #[test]
    fn tails_keep_the_last_lines() {
        let text: String = (1..=30).map(|i| format!("line {i}\n")).collect();
        let (lines, total) = tail_lines(text.as_bytes(), 3);
        assert_eq!((lines, total), (vec!["line 28".into(), "line 29".into(), "line 30".into()], 30));
        assert_eq!(describe_output(b"", b""), "; it wrote nothing to stderr or stdout");
        assert_eq!(describe_output(b"", b"oops\n"), "; stdout (1 line):\n  oops");
    }
}
