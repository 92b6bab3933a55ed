//! `Context`: what a running stage may touch of the world.
//!
//! Files go through the context: every read is recorded with its content hash (so the engine
//! keys the node's cache entry on it and watches it), every write is atomic (temp file in the
//! same folder, then rename) and recorded (so a cached sink can check its output is still there).

use crate::time::{FrameTime, Keyframe};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};

use crate::{Hash, StageError, hash_bytes};

/// A file a node read or wrote, with the blake3 hash of its content.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileRecord {
    /// Absolute (or graph-relative resolved) path.
    pub path: PathBuf,
    /// Content hash at the time of the read or write.
    pub hash: Hash,
}

/// Where a stage reports progress; the engine draws it as a bar (or not at all).
pub trait ProgressSink: Send + Sync {
    /// Sets the amount of work, in the stage's own units.
    fn set_length(&self, len: u64);
    /// Advances by `delta` units.
    fn inc(&self, delta: u64);
    /// Sets a short status message (e.g. the current loss).
    fn set_message(&self, message: &str);
}

/// A progress sink that shows nothing.
pub struct NoProgress;

impl ProgressSink for NoProgress {
    fn set_length(&self, _len: u64) {}
    fn inc(&self, _delta: u64) {}
    fn set_message(&self, _message: &str) {}
}

/// Prefix of the temporary files an atomic write creates beside its target.
pub const TEMP_PREFIX: &str = ".regionink-tmp-";

/// The files a run must not overwrite, shared by all of its nodes' contexts: its graph file,
/// the files its nodes read in earlier runs, and every file a node has read so far in this one.
/// Kept as canonical paths, so `./m.obj` and a link to it are the same file.
#[derive(Debug, Default)]
pub struct RunInputs {
    paths: Mutex<std::collections::HashSet<PathBuf>>,
}

impl RunInputs {
    /// Marks `path` as an input (nothing happens when it does not exist).
    pub fn protect(&self, path: &Path) {
        if let Ok(canonical) = std::fs::canonicalize(path) {
            self.paths.lock().unwrap_or_else(|e| e.into_inner()).insert(canonical);
        }
    }

    /// Whether `path` names an input.
    pub fn contains(&self, path: &Path) -> bool {
        std::fs::canonicalize(path)
            .is_ok_and(|canonical| self.paths.lock().unwrap_or_else(|e| e.into_inner()).contains(&canonical))
    }
}

/// Where a running node may write files. The engine gives every node the scope its graph was
/// validated with: the graph's folder tree plus the paths the user gave on the command line, or
/// anywhere when the user allowed it (`--allow-outside`). Validation refuses the writes a stage
/// declares ([`crate::Stage::effects`]); this scope also stops a write a stage did not declare.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum WriteScope {
    /// No restriction: the user allowed writes anywhere (and stages run outside the engine).
    #[default]
    Anywhere,
    /// The folder tree `root` (a real path) and the files `also` (real paths).
    Within {
        /// The graph's folder, links resolved.
        root: PathBuf,
        /// Files outside it the user named on the command line, links resolved.
        also: Vec<PathBuf>,
    },
}

impl WriteScope {
    /// The folder tree of `root` (resolved now) and the files `also`.
    pub fn within(root: &Path, also: &[PathBuf]) -> Self {
        let real = |p: &Path| real_path(p).unwrap_or_else(|_| p.to_path_buf());
        Self::Within { root: real(root), also: also.iter().map(|p| real(p)).collect() }
    }

    /// Whether a file may be written at `path`; `Err` says why not.
    pub fn check(&self, path: &Path) -> Result<(), String> {
        let Self::Within { root, also } = self else { return Ok(()) };
        let real = real_path(path)?;
        if real.starts_with(root) || also.contains(&real) {
            Ok(())
        } else {
            Err(format!("resolves to {}, outside the graph's folder {}", real.display(), root.display()))
        }
    }
}

/// The file a write to `path` reaches: the path made absolute, every link and `..` resolved
/// (as far as the path exists; the rest is taken as written). A path through a link that
/// leads nowhere is an error, since where it would write cannot be told.
pub fn real_path(path: &Path) -> Result<PathBuf, String> {
    use std::path::Component;
    let mut current = std::path::absolute(path).map_err(|e| format!("cannot make {} absolute: {e}", path.display()))?;
    // The first pass resolves `..` lexically below the part that exists; the second resolves
    // links the first pass's result now reaches (`missing/../link/x`).
    for _ in 0..2 {
        let parts: Vec<Component> = current.components().collect();
        let mut resolved = None;
        for split in (1..=parts.len()).rev() {
            let prefix: PathBuf = parts[..split].iter().collect();
            match std::fs::canonicalize(&prefix) {
                Ok(real) => {
                    resolved = Some((real, split));
                    break;
                }
                Err(_) if std::fs::symlink_metadata(&prefix).is_ok() => {
                    return Err(format!("goes through {}, a link that leads nowhere", prefix.display()));
                }
                Err(_) => {}
            }
        }
        let (mut out, split) = resolved.ok_or_else(|| format!("cannot resolve {}", current.display()))?;
        for part in &parts[split..] {
            match part {
                Component::ParentDir => {
                    out.pop();
                }
                Component::Normal(name) => out.push(name),
                Component::CurDir | Component::RootDir | Component::Prefix(_) => {}
            }
        }
        current = out;
    }
    Ok(current)
}

/// The running stage's view of the world.
pub struct Context {
    node: String,
    base_dir: PathBuf,
    progress: Arc<dyn ProgressSink>,
    cancel: Arc<AtomicBool>,
    run_inputs: Arc<RunInputs>,
    write_scope: WriteScope,
    reads: Mutex<Vec<FileRecord>>,
    writes: Mutex<Vec<FileRecord>>,
    warnings: Mutex<Vec<String>>,
    attempted: Mutex<Vec<PathBuf>>,
    frame: FrameTime,
    keyframes: Vec<Arc<Keyframe>>,
}

/// What a finished stage read, wrote and warned about.
#[derive(Clone, Debug, Default)]
pub struct Records {
    /// Files read, in order, without repeats.
    pub reads: Vec<FileRecord>,
    /// Files written, in order.
    pub writes: Vec<FileRecord>,
    /// Warnings, in order.
    pub warnings: Vec<String>,
    /// Every file the stage tried to read, whether or not it could: watch mode watches these,
    /// so a missing model file that appears later triggers a re-run.
    pub attempted: Vec<PathBuf>,
}

impl Context {
    /// A context for node `node` whose relative paths resolve against `base_dir`.
    pub fn new(node: &str, base_dir: &Path, progress: Arc<dyn ProgressSink>, cancel: Arc<AtomicBool>) -> Self {
        Self {
            node: node.to_string(),
            base_dir: base_dir.to_path_buf(),
            progress,
            cancel,
            run_inputs: Arc::default(),
            write_scope: WriteScope::Anywhere,
            reads: Mutex::default(),
            writes: Mutex::default(),
            warnings: Mutex::default(),
            attempted: Mutex::default(),
            frame: FrameTime::default(),
            keyframes: Vec::new(),
        }
    }

    /// The same context, running at `frame` of a sequence.
    pub fn with_frame(mut self, frame: FrameTime) -> Self {
        self.frame = frame;
        self
    }

    /// The frame the stage runs at (frame 0 at 24 fps outside a sequence). A stage that reads it
    /// must say so with [`crate::Stage::reads_time`], or its cached outputs would serve every
    /// frame.
    pub fn frame(&self) -> FrameTime {
        self.frame
    }

    /// The same context, with the node's results at the keyframes it asked for
    /// ([`crate::Stage::keyframes`]), in the order it asked.
    pub fn with_keyframes(mut self, keyframes: Vec<Arc<Keyframe>>) -> Self {
        self.keyframes = keyframes;
        self
    }

    /// The node's inputs and outputs at the keyframes its stage asked for at this frame; empty
    /// outside a sequence run and at a keyframe itself.
    pub fn keyframes(&self) -> &[Arc<Keyframe>] {
        &self.keyframes
    }

    /// The same context, sharing `inputs` with the other nodes of its run: what it reads joins
    /// them, and it refuses to write over any of them.
    pub fn with_run_inputs(mut self, inputs: Arc<RunInputs>) -> Self {
        self.run_inputs = inputs;
        self
    }

    /// The same context, writing only where `scope` permits.
    pub fn with_write_scope(mut self, scope: WriteScope) -> Self {
        self.write_scope = scope;
        self
    }

    /// A context for tests and tools: no progress, never cancelled, writes anywhere.
    pub fn detached(node: &str, base_dir: &Path) -> Self {
        Self::new(node, base_dir, Arc::new(NoProgress), Arc::new(AtomicBool::new(false)))
    }

    /// The node's name.
    pub fn node(&self) -> &str {
        &self.node
    }

    /// The folder relative paths resolve against (the graph file's folder).
    pub fn base_dir(&self) -> &Path {
        &self.base_dir
    }

    /// Resolves a path parameter against the graph file's folder.
    pub fn resolve(&self, path: impl AsRef<Path>) -> PathBuf {
        let path = path.as_ref();
        if path.is_absolute() { path.to_path_buf() } else { self.base_dir.join(path) }
    }

    /// Reads a whole file (path already resolved) and records it as a dependency.
    pub fn read_file(&self, path: &Path) -> Result<Vec<u8>, StageError> {
        {
            let mut attempted = self.attempted.lock().unwrap_or_else(|e| e.into_inner());
            if !attempted.iter().any(|p| p == path) {
                attempted.push(path.to_path_buf());
            }
        }
        let bytes = read_regular_file(path).map_err(|e| StageError::file(path, e))?;
        self.run_inputs.protect(path);
        self.record_read(path, &bytes);
        Ok(bytes)
    }

    /// Records a file the stage depends on but does not read itself (a script an external
    /// program runs, for example).
    pub fn depend_on_file(&self, path: &Path) -> Result<(), StageError> {
        self.read_file(path).map(|_| ())
    }

    fn record_read(&self, path: &Path, bytes: &[u8]) {
        let mut reads = self.reads.lock().unwrap_or_else(|e| e.into_inner());
        if !reads.iter().any(|r| r.path == path) {
            reads.push(FileRecord { path: path.to_path_buf(), hash: hash_bytes(bytes) });
        }
    }

    /// Writes a file atomically (temp file beside it, then rename), creating its folder, and
    /// records it. On failure nothing is left at `path` that was not there before.
    pub fn write_file(&self, path: &Path, bytes: &[u8]) -> Result<(), StageError> {
        if self.run_inputs.contains(path) {
            return Err(StageError::file(
                path,
                "is an input of this run (its graph file, or a file a node reads): an output must not overwrite it",
            ));
        }
        self.write_scope.check(path).map_err(|why| {
            StageError::file(
                path,
                format!(
                    "{why}: a graph may write only inside its folder unless the user allows it \
                     (--allow-outside, or the path given on the command line)"
                ),
            )
        })?;
        write_atomic(path, bytes).map_err(|e| StageError::file(path, format!("cannot write: {e}")))?;
        let mut writes = self.writes.lock().unwrap_or_else(|e| e.into_inner());
        writes.retain(|w| w.path != path);
        writes.push(FileRecord { path: path.to_path_buf(), hash: hash_bytes(bytes) });
        Ok(())
    }

    /// Sets the amount of work for the progress bar.
    pub fn progress_length(&self, len: u64) {
        self.progress.set_length(len);
    }

    /// Advances the progress bar.
    pub fn progress_inc(&self, delta: u64) {
        self.progress.inc(delta);
    }

    /// Sets the progress bar's message.
    pub fn progress_message(&self, message: &str) {
        self.progress.set_message(message);
    }

    /// Whether the run was cancelled.
    pub fn is_cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// Returns `Err(cancelled)` once the run is cancelled; call it between units of work.
    pub fn check_cancelled(&self) -> Result<(), StageError> {
        if self.is_cancelled() { Err(StageError::cancelled()) } else { Ok(()) }
    }

    /// Records a warning; the engine prints it with the node's name and puts it in the report.
    pub fn warn(&self, message: impl Into<String>) {
        self.warnings.lock().unwrap_or_else(|e| e.into_inner()).push(message.into());
    }

    /// Everything recorded so far.
    pub fn records(&self) -> Records {
        Records {
            reads: self.reads.lock().unwrap_or_else(|e| e.into_inner()).clone(),
            writes: self.writes.lock().unwrap_or_else(|e| e.into_inner()).clone(),
            warnings: self.warnings.lock().unwrap_or_else(|e| e.into_inner()).clone(),
            attempted: self.attempted.lock().unwrap_or_else(|e| e.into_inner()).clone(),
        }
    }
}

/// Temp files of atomic writes older than this are leftovers of a killed process.
pub const STALE_TEMP_AGE: std::time::Duration = std::time::Duration::from_secs(600);

/// Removes the temp files of atomic writes in `dir` that are older than [`STALE_TEMP_AGE`]:
/// what a killed process left behind, never a write still in progress. Errors are ignored.
pub fn sweep_stale_temp_files(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        if !entry.file_name().to_string_lossy().starts_with(TEMP_PREFIX) {
            continue;
        }
        let old = entry.metadata().and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok());
        if old.is_some_and(|age| age > STALE_TEMP_AGE) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// Reads a whole input file. Only a regular file (or a link to one) is read: a device, pipe or
/// socket is refused before it is opened, since `/dev/zero` would be read forever, opening a
/// pipe blocks until someone writes to it, and neither can be read again to check a cache key
/// or to see whether watch mode's input changed. A file bigger than the memory that can be
/// reserved for it is an error, not an abort.
pub fn read_regular_file(path: &Path) -> std::io::Result<Vec<u8>> {
    use std::io::{Error, ErrorKind, Read};
    let meta = std::fs::metadata(path)?;
    if meta.is_dir() {
        return Err(Error::new(ErrorKind::InvalidInput, "is a directory, expected a file"));
    }
    if !meta.is_file() {
        return Err(Error::new(ErrorKind::InvalidInput, "is not a regular file (a device, pipe or socket?)"));
    }
    let mut file = std::fs::File::open(path)?;
    let mut bytes = Vec::new();
    let len = usize::try_from(meta.len()).unwrap_or(usize::MAX);
    bytes.try_reserve_exact(len).map_err(|_| {
        Error::new(ErrorKind::OutOfMemory, format!("is {} bytes, more than can be held in memory", meta.len()))
    })?;
    file.read_to_end(&mut bytes)?;
    Ok(bytes)
}

/// Writes `bytes` to `path` atomically: a temp file in the same folder, flushed and synced,
/// then renamed over `path`. Creates missing parent folders.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir)?;
    if path.is_dir() {
        return Err(std::io::Error::other("is a directory"));
    }
    let mut tmp = tempfile::Builder::new().prefix(TEMP_PREFIX).tempfile_in(dir)?;
    #[cfg(unix)]
    {
        // tempfile creates 0600 files; an output is an ordinary file.
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file().set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    tmp.write_all(bytes)?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_never_writes_over_its_inputs() {
        let dir = tempfile::tempdir().unwrap();
        let (graph, model, out) = (dir.path().join("g.ron"), dir.path().join("m.obj"), dir.path().join("o.png"));
        std::fs::write(&graph, b"graph").unwrap();
        std::fs::write(&model, b"model").unwrap();
        let inputs = Arc::new(RunInputs::default());
        inputs.protect(&graph);
        let reader = Context::detached("load", dir.path()).with_run_inputs(inputs.clone());
        reader.read_file(&model).unwrap();
        let writer = Context::detached("sink", dir.path()).with_run_inputs(inputs);
        for (path, what) in [(&graph, "graph"), (&model, "model")] {
            let e = writer.write_file(path, b"png").unwrap_err();
            assert!(e.message.contains("is an input of this run"), "{}", e.message);
            assert_eq!(std::fs::read(path).unwrap(), what.as_bytes());
        }
        // The same file by another name.
        let alias = dir.path().join("alias.obj");
        std::os::unix::fs::symlink(&model, &alias).unwrap();
        assert!(writer.write_file(&alias, b"png").is_err());
        assert!(writer.write_file(&dir.path().join(".").join("m.obj"), b"png").is_err());
        assert_eq!(std::fs::read(&model).unwrap(), b"model");
        writer.write_file(&out, b"png").unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"png");
    }

    #[test]
    fn writes_stay_in_their_scope_through_dots_and_links() {
        let dir = tempfile::tempdir().unwrap();
        let (home, away) = (dir.path().join("home"), dir.path().join("away"));
        std::fs::create_dir_all(home.join("out")).unwrap();
        std::fs::create_dir_all(&away).unwrap();
        std::os::unix::fs::symlink(&away, home.join("link")).unwrap();
        std::os::unix::fs::symlink(home.join("nowhere"), home.join("dangling")).unwrap();
        let named = away.join("named.png");
        let scope = WriteScope::within(&home, std::slice::from_ref(&named));
        for inside in ["out/a.png", "new/deeper/a.png", "out/../b.png", "missing/../out/c.png", "./d.png"] {
            assert_eq!(scope.check(&home.join(inside)), Ok(()), "{inside}");
        }
        for outside in ["../away/a.png", "link/a.png", "missing/../link/a.png", "out/../../e.png", "/tmp/x.png"] {
            let e = scope.check(&home.join(outside)).unwrap_err();
            assert!(e.contains("outside the graph's folder"), "{outside}: {e}");
        }
        assert!(scope.check(&home.join("dangling/a.png")).unwrap_err().contains("a link that leads nowhere"));
        // A file the user named is allowed, by any name; its neighbours are not.
        assert_eq!(scope.check(&home.join("link/named.png")), Ok(()));
        assert!(scope.check(&away.join("other.png")).is_err());
        let ctx = Context::detached("sink", &home).with_write_scope(scope);
        let e = ctx.write_file(&away.join("x.png"), b"png").unwrap_err();
        assert!(e.message.contains("--allow-outside"), "{}", e.message);
        assert!(!away.join("x.png").exists());
        ctx.write_file(&named, b"png").unwrap();
        ctx.write_file(&home.join("out/ok.png"), b"png").unwrap();
        assert_eq!(WriteScope::Anywhere.check(Path::new("/anything")), Ok(()));
    }

    #[test]
    fn only_regular_files_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a.obj");
        std::fs::write(&file, b"v 0 0 0").unwrap();
        assert_eq!(read_regular_file(&file).unwrap(), b"v 0 0 0");
        let e = read_regular_file(dir.path()).unwrap_err();
        assert_eq!(e.to_string(), "is a directory, expected a file");
        // A device would be read forever; it is refused at once.
        let e = read_regular_file(Path::new("/dev/zero")).unwrap_err();
        assert_eq!(e.to_string(), "is not a regular file (a device, pipe or socket?)");
        let e = read_regular_file(&dir.path().join("none.obj")).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::NotFound);
    }

    #[test]
    fn only_stale_temp_files_are_swept() {
        let dir = tempfile::tempdir().unwrap();
        let old = dir.path().join(format!("{TEMP_PREFIX}old"));
        let fresh = dir.path().join(format!("{TEMP_PREFIX}fresh"));
        let output = dir.path().join("out.png");
        for p in [&old, &fresh, &output] {
            std::fs::write(p, b"x").unwrap();
        }
        let long_ago = std::time::SystemTime::now() - STALE_TEMP_AGE * 2;
        std::fs::File::options().write(true).open(&old).unwrap().set_modified(long_ago).unwrap();
        std::fs::File::options().write(true).open(&output).unwrap().set_modified(long_ago).unwrap();
        sweep_stale_temp_files(dir.path());
        assert!(!old.exists() && fresh.exists() && output.exists());
    }

    #[test]
    fn reads_and_writes_are_recorded_and_writes_are_atomic() {
        let dir = tempfile::tempdir().unwrap();
        let ctx = Context::detached("n", dir.path());
        let out = ctx.resolve("sub/out.txt");
        ctx.write_file(&out, b"hello").unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"hello");
        let back = ctx.read_file(&out).unwrap();
        assert_eq!(back, b"hello");
        let rec = ctx.records();
        assert_eq!(rec.reads.len(), 1);
        assert_eq!(rec.writes[0].hash, hash_bytes(b"hello"));
        let leftovers: Vec<_> = std::fs::read_dir(out.parent().unwrap())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().starts_with(TEMP_PREFIX))
            .collect();
        assert!(leftovers.is_empty());
        let err = ctx.read_file(dir.path()).unwrap_err();
        assert!(err.message.contains("is a directory"), "{}", err.message);
    }
}
