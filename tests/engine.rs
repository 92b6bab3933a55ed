//! The engine on small test stages: caching (memory and disk), invalidation by parameters and
//! file content, corrupt cache records, failures, panics, targets and parallel branches.
//! Each test logs which stages ran (salsa-style) and asserts the log.

use regionink::trust::Permissions;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use regionink::cache::DiskCache;
use regionink::diagnostics::SourceFile;
use regionink::engine::{Engine, RunOptions, RunReport, Status};
use regionink::graph::{self, Override};
use regionink_core::stage::{input, outputs};
use regionink_core::{Context, Inputs, Outputs, Params, PortSpec, Registry, Stage, StageError, Value, ValueKind};
use serde::{Deserialize, Serialize};

type Log = Arc<Mutex<Vec<String>>>;

#[derive(Clone, Default)]
struct Probe {
    log: Log,
    active: Arc<AtomicUsize>,
    max_active: Arc<AtomicUsize>,
}

impl Probe {
    fn enter(&self, ctx: &Context) {
        self.log.lock().unwrap().push(ctx.node().to_string());
        let now = self.active.fetch_add(1, Ordering::SeqCst) + 1;
        self.max_active.fetch_max(now, Ordering::SeqCst);
    }
    fn leave(&self) {
        self.active.fetch_sub(1, Ordering::SeqCst);
    }
    fn take(&self) -> Vec<String> {
        let mut v = std::mem::take(&mut *self.log.lock().unwrap());
        v.sort();
        v
    }
}

#[derive(Serialize, Deserialize, Default, Clone, Debug, Params)]
#[serde(default, deny_unknown_fields)]
struct NumberParams {
    /// the number
    value: f64,
    /// pause, to overlap branches
    sleep_ms: u64,
}

#[derive(Serialize, Deserialize, Default, Clone, Debug, Params)]
#[serde(default, deny_unknown_fields)]
struct NoParams {}

#[derive(Serialize, Deserialize, Default, Clone, Debug, Params)]
#[serde(default, deny_unknown_fields)]
struct PathParams {
    /// the file
    #[param(required)]
    path: String,
}

/// What a test stage does; it logs itself through the probe.
type Work<P> = fn(&Probe, &Context, &Inputs, &P) -> Result<Outputs, StageError>;

/// A test stage: a name, its ports and its work, over the parameters `P`.
struct TestStage<P> {
    name: &'static str,
    doc: &'static str,
    inputs: Vec<PortSpec>,
    outputs: Vec<PortSpec>,
    probe: Probe,
    work: Work<P>,
}

impl<P> TestStage<P> {
    fn new(
        name: &'static str,
        doc: &'static str,
        inputs: Vec<PortSpec>,
        outputs: Vec<PortSpec>,
        probe: &Probe,
        work: Work<P>,
    ) -> Self {
        Self { name, doc, inputs, outputs, probe: probe.clone(), work }
    }
}

impl<P> Stage for TestStage<P>
where
    P: Serialize + serde::de::DeserializeOwned + Default + regionink_core::ParamTable + Send + Sync + 'static,
{
    type Params = P;
    fn name(&self) -> &'static str {
        self.name
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        self.doc
    }
    fn inputs(&self, _: &P) -> Vec<PortSpec> {
        self.inputs.clone()
    }
    fn outputs(&self, _: &P) -> Vec<PortSpec> {
        self.outputs.clone()
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &P) -> Result<Outputs, StageError> {
        (self.work)(&self.probe, ctx, inputs, p)
    }
}

fn data(port: &str, doc: &str) -> PortSpec {
    PortSpec::new(port, ValueKind::Data, doc)
}

fn number(probe: &Probe, ctx: &Context, _: &Inputs, p: &NumberParams) -> Result<Outputs, StageError> {
    probe.enter(ctx);
    std::thread::sleep(std::time::Duration::from_millis(p.sleep_ms));
    probe.leave();
    Ok(outputs([("out", Value::Data(Arc::new(p.value.into())))]))
}

fn add(probe: &Probe, ctx: &Context, inputs: &Inputs, _: &NoParams) -> Result<Outputs, StageError> {
    probe.enter(ctx);
    probe.leave();
    let get = |v: Option<&Value>| v.and_then(|v| v.as_data()).and_then(|d| d.as_f64()).unwrap_or(0.0);
    let sum = get(Some(input(inputs, "a")?)) + get(inputs.get("b"));
    Ok(outputs([("out", Value::Data(Arc::new(sum.into())))]))
}

fn read_text(probe: &Probe, ctx: &Context, _: &Inputs, p: &PathParams) -> Result<Outputs, StageError> {
    probe.enter(ctx);
    probe.leave();
    let path = ctx.resolve(&p.path);
    let text = String::from_utf8_lossy(&ctx.read_file(&path)?).trim().to_string();
    let v: f64 = text.parse().map_err(|_| StageError::file(&path, format!("`{text}` is not a number")))?;
    Ok(outputs([("out", Value::Data(Arc::new(v.into())))]))
}

fn write_text(probe: &Probe, ctx: &Context, inputs: &Inputs, p: &PathParams) -> Result<Outputs, StageError> {
    probe.enter(ctx);
    probe.leave();
    let value = input(inputs, "value")?.as_data().map(|d| d.as_ref()).unwrap_or(&serde_json::Value::Null);
    ctx.write_file(&ctx.resolve(&p.path), serde_json::to_string(value).unwrap().as_bytes())?;
    Ok(Outputs::new())
}

fn fail(probe: &Probe, ctx: &Context, _: &Inputs, _: &NoParams) -> Result<Outputs, StageError> {
    probe.enter(ctx);
    probe.leave();
    ctx.warn("about to fail");
    Err(StageError::new("it failed on purpose"))
}

fn boom(probe: &Probe, ctx: &Context, _: &Inputs, _: &NoParams) -> Result<Outputs, StageError> {
    probe.enter(ctx);
    probe.leave();
    ctx.warn("about to fail");
    panic!("kaboom");
}

fn registry(probe: &Probe) -> Registry {
    let mut r = Registry::new();
    let (out, never) = (|| vec![data("out", "the number")], || vec![data("out", "never")]);
    r.register(TestStage::new("number", "A constant.", vec![], out(), probe, number));
    let sum = vec![data("a", "a"), data("b", "b").optional()];
    r.register(TestStage::new("add", "a + b", sum, vec![data("out", "sum")], probe, add));
    r.register(TestStage::new("read_text", "Reads a number from a text file.", vec![], out(), probe, read_text));
    let value = vec![PortSpec::any_of("value", &[], "anything")];
    r.register(TestStage::new("write_text", "Writes a value as JSON.", value, vec![], probe, write_text));
    r.register(TestStage::new("fail", "Fails.", vec![], never(), probe, fail));
    r.register(TestStage::new("boom", "Panics.", vec![], never(), probe, boom));
    r
}

const GRAPH: &str = r#"(
    version: 1,
    nodes: {
        "x": (stage: "number", params: (value: 2.0)),
        "y": (stage: "number", params: (value: 3.0)),
        "sum": (stage: "add", inputs: (a: "x", b: "y.out")),
        "file": (stage: "read_text", params: (path: "input.txt")),
        "total": (stage: "add", inputs: (a: "sum", b: "file")),
        "out": (stage: "write_text", inputs: (value: "total"), params: (path: "out/total.json")),
        "side": (stage: "write_text", inputs: (value: "y"), params: (path: "out/y.json")),
    },
)"#;

struct Fixture {
    dir: tempfile::TempDir,
    probe: Probe,
}

impl Fixture {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("input.txt"), "10").unwrap();
        std::fs::write(dir.path().join("g.ron"), GRAPH).unwrap();
        Self { dir, probe: Probe::default() }
    }
    /// A fixture, and an engine (with a disk cache in the fixture's folder if `disk`) that has
    /// run its graph once (the log emptied).
    fn after_one_run(disk: bool) -> (Self, Engine) {
        let f = Self::new();
        let mut engine = f.engine(disk);
        f.run(&mut engine, &[]);
        f.probe.take();
        (f, engine)
    }
    fn path(&self, p: &str) -> std::path::PathBuf {
        self.dir.path().join(p)
    }
    fn engine(&self, disk: bool) -> Engine {
        let cache = disk.then(|| DiskCache::open(&self.path(".regionink-cache")).unwrap());
        Engine::new(registry(&self.probe), cache)
    }
    fn graph(&self, engine: &Engine, overrides: &[&str]) -> graph::Graph {
        let o: Vec<Override> = overrides.iter().map(|s| Override::parse(s).unwrap()).collect();
        graph::load(&self.path("g.ron"), engine.registry(), &o, &Permissions::none()).unwrap_or_else(|d| panic!("{d}"))
    }
    fn run(&self, engine: &mut Engine, overrides: &[&str]) -> RunReport {
        let g = self.graph(engine, overrides);
        engine.run(&g, &RunOptions::default()).unwrap()
    }
    fn read(&self, p: &str) -> String {
        std::fs::read_to_string(self.path(p)).unwrap()
    }
}

/// A memory-cached engine on the test stages, its probe, and `text` as the graph `t.ron` of the
/// folder `dir`.
fn engine_on_text(dir: &Path, text: &str) -> (Probe, Engine, graph::Graph) {
    let probe = Probe::default();
    let engine = Engine::new(registry(&probe), None);
    let src = SourceFile { path: "t.ron".into(), text: text.into() };
    let g = graph::load_text(src, dir, engine.registry(), &[], &Permissions::none()).unwrap();
    (probe, engine, g)
}

fn status(report: &RunReport, name: &str) -> Status {
    report.nodes.iter().find(|n| n.name == name).unwrap_or_else(|| panic!("no node {name}")).status.clone()
}

#[test]
fn second_run_is_cached_and_overrides_recompute_only_downstream() {
    let f = Fixture::new();
    let mut engine = f.engine(false);
    let r = f.run(&mut engine, &[]);
    assert!(!r.failed());
    assert_eq!(f.read("out/total.json"), "15.0");
    assert_eq!(f.probe.take(), ["file", "out", "side", "sum", "total", "x", "y"]);

    let r = f.run(&mut engine, &[]);
    assert!(f.probe.take().is_empty(), "nothing runs the second time");
    assert!(r.nodes.iter().all(|n| n.cached), "{}", r.table());
    assert_eq!(r.nodes.len(), 7);

    // Changing x recomputes x and what depends on it, not y, file or side.
    let r = f.run(&mut engine, &["x.value=4"]);
    assert_eq!(f.probe.take(), ["out", "sum", "total", "x"]);
    assert_eq!(f.read("out/total.json"), "17.0");
    assert_eq!(status(&r, "y"), Status::Cached);

    // Back to the original value: every entry is still cached, but the sink's file now holds
    // the other result, so the sink writes it again (from the cached `total`).
    f.run(&mut engine, &[]);
    assert_eq!(f.probe.take(), ["out"]);
    assert_eq!(f.read("out/total.json"), "15.0");
}

#[test]
fn file_content_is_part_of_the_key() {
    let (f, mut engine) = Fixture::after_one_run(false);
    std::fs::write(f.path("input.txt"), "20").unwrap();
    let r = f.run(&mut engine, &[]);
    assert_eq!(f.probe.take(), ["file", "out", "total"]);
    assert_eq!(f.read("out/total.json"), "25.0");
    assert!(r.watched.iter().any(|p| p.ends_with("input.txt")), "{:?}", r.watched);
}

#[test]
fn an_unchanged_output_keeps_downstream_cached() {
    let (f, mut engine) = Fixture::after_one_run(false);
    // Same number, different text: `file` re-runs (the file it read changed), but its output
    // is byte-identical, and keys are made of input contents: nothing after it runs.
    std::fs::write(f.path("input.txt"), "10.0").unwrap();
    let r = f.run(&mut engine, &[]);
    assert_eq!(f.probe.take(), ["file"]);
    assert_eq!(status(&r, "total"), Status::Cached);
    assert_eq!(status(&r, "out"), Status::Cached);
}

#[test]
fn early_cutoff_an_edit_that_leaves_a_node_output_unchanged_reruns_nothing_after_it() {
    for disk in [false, true] {
        let f = Fixture::new();
        let mut engine = f.engine(disk);
        let first = f.run(&mut engine, &[]);
        f.probe.take();
        // `sleep_ms` is a parameter of `x` that does not change its output: `x` runs (its
        // parameters changed), `sum`, `total` and the sink `out` do not.
        let r = f.run(&mut engine, &["x.sleep_ms=1"]);
        assert_eq!(f.probe.take(), ["x"], "disk cache: {disk}");
        for name in ["sum", "total", "out"] {
            assert_eq!(status(&r, name), Status::Cached, "{name}, disk cache: {disk}");
            let key = |report: &RunReport| report.nodes.iter().find(|n| n.name == name).unwrap().key;
            assert_eq!(key(&r), key(&first), "{name} keeps its key");
        }
        // A fresh engine on the same disk cache sees the same.
        if disk {
            let mut fresh = f.engine(true);
            f.run(&mut fresh, &["x.sleep_ms=2"]);
            assert_eq!(f.probe.take(), ["x"]);
        }
    }
}

#[test]
fn deleted_output_is_written_again() {
    let f = Fixture::new();
    let mut engine = f.engine(false);
    let first = f.run(&mut engine, &[]);
    f.probe.take();
    let total = f.read("out/total.json");
    std::fs::remove_file(f.path("out/y.json")).unwrap();
    let second = f.run(&mut engine, &[]);
    // (On a failure, what both runs said of `out`: this test once failed under load in CI with
    // `out` run again, and did not again in hundreds of runs.)
    let said = |r: &RunReport| {
        let out = r.nodes.iter().find(|n| n.name == "out").unwrap();
        format!(
            "status {:?}, key {:?}, warnings {:?}, cache warnings {:?}",
            out.status,
            out.key.map(|k| k[0]),
            out.warnings,
            r.cache_warnings
        )
    };
    assert_eq!(
        f.probe.take(),
        ["side"],
        "only the sink whose file vanished runs; y is loaded from the cache (out/total.json {total:?} -> {:?}; \
         first run: {}; second run: {})",
        f.read("out/total.json"),
        said(&first),
        said(&second)
    );
    assert_eq!(f.read("out/y.json"), "3.0");
}

#[test]
fn disk_cache_serves_a_new_engine_and_survives_corruption() {
    // A fresh engine on the same disk cache for the second run.
    let (f, _) = Fixture::after_one_run(true);
    let r = f.run(&mut f.engine(true), &[]);
    assert!(f.probe.take().is_empty(), "a fresh engine finds everything on disk");
    assert!(r.nodes.iter().all(|n| n.cached));

    // Damage every values record; then change the sink so it needs `total` again.
    let values = f.path(".regionink-cache/v1/values");
    for e in std::fs::read_dir(&values).unwrap() {
        let p = e.unwrap().path();
        let mut b = std::fs::read(&p).unwrap();
        let last = b.len() - 1;
        b[last] ^= 1;
        std::fs::write(&p, b).unwrap();
    }
    let r = f.run(&mut f.engine(true), &["out.path=out/again.json"]);
    assert!(!r.failed());
    assert!(!r.cache_warnings.is_empty(), "corruption is reported");
    assert!(r.cache_warnings.iter().all(|w| w.contains("corrupt")), "{:?}", r.cache_warnings);
    assert_eq!(f.read("out/again.json"), "15.0");
    assert!(f.probe.take().contains(&"total".to_string()));
    // The next run is clean again.
    let r = f.run(&mut f.engine(true), &["out.path=out/again.json"]);
    assert!(r.cache_warnings.is_empty(), "{:?}", r.cache_warnings);
    assert!(f.probe.take().is_empty());
}

#[test]
fn truncated_meta_record_is_recomputed() {
    // A fresh engine on the same disk cache for the second run.
    let (f, _) = Fixture::after_one_run(true);
    for e in std::fs::read_dir(f.path(".regionink-cache/v1/meta")).unwrap() {
        let p = e.unwrap().path();
        let b = std::fs::read(&p).unwrap();
        std::fs::write(&p, &b[..b.len() / 2]).unwrap();
    }
    let r = f.run(&mut f.engine(true), &[]);
    assert!(!r.failed());
    assert!(r.cache_warnings.iter().any(|w| w.contains("truncated")), "{:?}", r.cache_warnings);
    assert_eq!(f.read("out/total.json"), "15.0");
}

#[test]
fn failure_stops_only_what_depends_on_it_and_panics_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    let text = r#"(version: 1, nodes: {
        "bad": (stage: "fail"),
        "worse": (stage: "boom"),
        "after": (stage: "add", inputs: (a: "bad")),
        "sink": (stage: "write_text", inputs: (value: "after"), params: (path: "a.json")),
        "sink2": (stage: "write_text", inputs: (value: "worse"), params: (path: "b.json")),
        "ok": (stage: "number", params: (value: 1)),
        "fine": (stage: "write_text", inputs: (value: "ok"), params: (path: "ok.json")),
    })"#;
    let (probe, mut engine, g) = engine_on_text(dir.path(), text);
    let r = engine.run(&g, &RunOptions::default()).unwrap();
    assert!(r.failed());
    assert_eq!(status(&r, "bad"), Status::Failed("it failed on purpose".into()));
    assert!(matches!(status(&r, "worse"), Status::Failed(m) if m.contains("panicked: kaboom")));
    assert_eq!(status(&r, "after"), Status::Skipped("bad".into()));
    assert_eq!(status(&r, "sink"), Status::Skipped("bad".into()));
    assert_eq!(status(&r, "fine"), Status::Ran);
    assert!(dir.path().join("ok.json").exists() && !dir.path().join("a.json").exists());
    let bad = r.nodes.iter().find(|n| n.name == "bad").unwrap();
    assert_eq!(bad.warnings, ["about to fail"]);
    let json = r.to_json();
    assert_eq!(json["nodes"].as_array().unwrap().len(), 7);
    // A failure is not cached: the next run tries again.
    engine.run(&g, &RunOptions::default()).unwrap();
    assert!(probe.take().contains(&"bad".to_string()));
}

#[test]
fn targets_evaluate_only_their_ancestors() {
    let f = Fixture::new();
    let mut engine = f.engine(false);
    let g = f.graph(&engine, &[]);
    let options = RunOptions { targets: vec!["sum".into()], ..RunOptions::default() };
    let r = engine.run(&g, &options).unwrap();
    let names: Vec<_> = r.nodes.iter().map(|n| n.name.as_str()).collect();
    assert_eq!(names, ["x", "y", "sum"]);
    assert_eq!(f.probe.take(), ["sum", "x", "y"]);
    assert!(!f.path("out").exists(), "no sink ran");
    let bad = RunOptions { targets: vec!["summ".into()], ..RunOptions::default() };
    let err = engine.run(&g, &bad).err().unwrap().to_string();
    assert!(err.contains("did you mean `sum`"), "{err}");
}

#[test]
fn independent_branches_run_in_parallel() {
    let dir = tempfile::tempdir().unwrap();
    let text = r#"(version: 1, nodes: {
        "a": (stage: "number", params: (value: 1, sleep_ms: 300)),
        "b": (stage: "number", params: (value: 2, sleep_ms: 300)),
        "sa": (stage: "write_text", inputs: (value: "a"), params: (path: "a.json")),
        "sb": (stage: "write_text", inputs: (value: "b"), params: (path: "b.json")),
    })"#;
    let (probe, mut engine, g) = engine_on_text(dir.path(), text);
    let options = RunOptions { jobs: 2, ..RunOptions::default() };
    engine.run(&g, &options).unwrap();
    assert_eq!(probe.max_active.load(Ordering::SeqCst), 2, "the two branches overlapped");
    let (probe, mut engine, g) = engine_on_text(dir.path(), text);
    let options = RunOptions { jobs: 1, ..RunOptions::default() };
    engine.run(&g, &options).unwrap();
    assert_eq!(probe.max_active.load(Ordering::SeqCst), 1);
}

#[test]
fn relative_paths_resolve_against_the_graph_folder() {
    let f = Fixture::new();
    let mut engine = f.engine(false);
    let cwd_before = std::env::current_dir().unwrap();
    let report = f.run(&mut engine, &[]);
    assert!(f.path("out/total.json").exists(), "no out/total.json after {report:#?}");
    assert!(!Path::new("out/total.json").exists() || cwd_before == f.dir.path());
}

#[test]
fn the_same_graph_in_two_folders_does_not_share_results() {
    let a = Fixture::new();
    let b = Fixture::new();
    std::fs::write(b.path("input.txt"), "100").unwrap();
    let shared = tempfile::tempdir().unwrap();
    let engine = |f: &Fixture| Engine::new(registry(&f.probe), Some(DiskCache::open(shared.path()).unwrap()));
    a.run(&mut engine(&a), &[]);
    b.run(&mut engine(&b), &[]);
    assert_eq!(a.read("out/total.json"), "15.0");
    assert_eq!(b.read("out/total.json"), "105.0", "b's own input and own outputs, not a's cached ones");
}

#[test]
fn a_values_record_that_cannot_be_read_or_deleted_is_recomputed_once() {
    // A fresh engine on the same disk cache for the second run.
    let (f, _) = Fixture::after_one_run(true);
    // Every values record becomes a directory: unreadable, and remove_file cannot delete it.
    let values = f.path(".regionink-cache/v1/values");
    for e in std::fs::read_dir(&values).unwrap() {
        let p = e.unwrap().path();
        std::fs::remove_file(&p).unwrap();
        std::fs::create_dir(&p).unwrap();
    }
    let r = f.run(&mut f.engine(true), &["out.path=out/other.json"]);
    assert!(!r.failed(), "{}", r.table());
    assert_eq!(f.read("out/other.json"), "15.0");
    let ran = f.probe.take();
    assert_eq!(ran.iter().filter(|n| *n == "total").count(), 1, "each node runs once: {ran:?}");
}

#[test]
fn a_record_copied_onto_another_key_is_not_trusted() {
    // A fresh engine on the same disk cache for the second run.
    let (f, _) = Fixture::after_one_run(true);
    let values = f.path(".regionink-cache/v1/values");
    // Every record gets the (valid) record of another key.
    let files: Vec<_> = std::fs::read_dir(&values).unwrap().map(|e| e.unwrap().path()).collect();
    assert!(files.len() > 1);
    let contents: Vec<Vec<u8>> = files.iter().map(|p| std::fs::read(p).unwrap()).collect();
    for (i, p) in files.iter().enumerate() {
        std::fs::write(p, &contents[(i + 1) % files.len()]).unwrap();
    }
    let r = f.run(&mut f.engine(true), &["out.path=out/other.json"]);
    assert!(!r.failed(), "{}", r.table());
    assert_eq!(f.read("out/other.json"), "15.0");
    assert!(r.cache_warnings.iter().any(|w| w.contains("checksum")), "{:?}", r.cache_warnings);
}

#[test]
fn two_sinks_writing_one_file_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let text = r#"(version: 1, nodes: {
        "a": (stage: "number", params: (value: 1)),
        "b": (stage: "number", params: (value: 2)),
        "sa": (stage: "write_text", inputs: (value: "a"), params: (path: "same.json")),
        "sb": (stage: "write_text", inputs: (value: "b"), params: (path: "same.json")),
    })"#;
    let (_probe, mut engine, g) = engine_on_text(dir.path(), text);
    let r = engine.run(&g, &RunOptions::default()).unwrap();
    assert!(r.failed());
    let failed: Vec<_> = r.nodes.iter().filter(|n| matches!(n.status, Status::Failed(_))).collect();
    assert_eq!(failed.len(), 1);
    assert!(matches!(&failed[0].status, Status::Failed(m) if m.contains("writes too")), "{:?}", failed[0].status);
}
