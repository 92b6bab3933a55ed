//! Slurm, for real: a single-node cluster on this machine (`scripts/slurm/local-cluster.sh`,
//! started here when it is not running), a job array over a catalogue of `../shared` models and
//! views submitted with `scripts/slurm/batch.sbatch`, and every output byte-identical to one
//! `regionink batch` process of the same jobs file.
//!
//! Needs Debian's `slurm-wlm` and `munge`, root, and `../shared`: without them the test says so
//! and passes, except under CI (`CI` set), where that is a failure (`.ci/run` installs them).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use common::{files_under, regionink};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Why the test cannot run here, if it cannot.
fn missing() -> Option<String> {
    if Command::new("sbatch").arg("--version").output().is_err() {
        return Some("Slurm's sbatch is not installed (apt-get install slurm-wlm munge)".into());
    }
    if regionink_scene::reference::models_dir().is_none() {
        return Some("../shared/models is not beside the checkout".into());
    }
    let uid = Command::new("id").arg("-u").output().ok().map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    if uid.as_deref() != Some("0") {
        return Some("the local cluster runs as root".into());
    }
    None
}

fn outputs(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut files: Vec<(PathBuf, Vec<u8>)> = files_under(&dir.join("out"))
        .into_iter()
        .filter(|p| !p.components().any(|c| c.as_os_str() == "reports"))
        .map(|p| (p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap()))
        .collect();
    files.sort();
    files
}

/// A catalogue folder: the repo's catalogue graph and a jobs file of three models from two sides.
fn catalogue(models: &Path) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(repo().join("graphs/catalogue.ron"), dir.path().join("catalogue.ron")).unwrap();
    let mut jobs = String::from("(graph: \"catalogue.ron\", reports: \"out/reports\", jobs: [\n");
    for (name, file) in [("duck", "Duck/Duck.glb"), ("spot", "spot/spot.obj"), ("box", "Box/Box.glb")] {
        for azimuth in [30, 200] {
            jobs.push_str(&format!(
                "  (name: \"{name}-{azimuth}\", set: [\"model.path={}\", \"camera.azimuth={azimuth}.0\", \
                 \"camera.width=480\", \"camera.height=270\"]),\n",
                models.join(file).display()
            ));
        }
    }
    jobs.push_str("])\n");
    std::fs::write(dir.path().join("jobs.ron"), jobs).unwrap();
    dir
}

#[test]
fn a_slurm_array_draws_what_one_process_draws() {
    if common::skip("Slurm", missing()) {
        return;
    }
    let start = Command::new("bash").arg(repo().join("scripts/slurm/local-cluster.sh")).arg("start").output().unwrap();
    assert!(start.status.success(), "the local cluster did not start: {}", String::from_utf8_lossy(&start.stderr));
    let models = regionink_scene::reference::models_dir().unwrap();

    let single = catalogue(&models);
    let out = regionink().current_dir(single.path()).args(["batch", "jobs.ron", "--quiet"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let reference = outputs(single.path());
    assert_eq!(reference.len(), 12, "a PNG and an SVG per task");

    let array = catalogue(&models);
    let mut sbatch = Command::new("sbatch")
        .args(["--wait", "--array=0-2", "--time=10", "--parsable"])
        .arg(format!("--chdir={}", array.path().display()))
        .arg(repo().join("scripts/slurm/batch.sbatch"))
        .arg("jobs.ron")
        .env("REGIONINK", env!("CARGO_BIN_EXE_regionink"))
        .env("XDG_CONFIG_HOME", "/nonexistent/regionink-tests-config")
        .env_remove("REGIONINK_TRUSTED")
        .env_remove("REGIONINK_CACHE_KEY")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let status = loop {
        if let Some(status) = sbatch.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > Duration::from_secs(600) {
            let _ = sbatch.kill();
            let _ = Command::new("scancel").arg("--user=root").status();
            panic!("the array did not finish in 10 minutes");
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    let logs: String = std::fs::read_dir(array.path())
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".log"))
        .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
        .collect();
    assert!(status.success(), "the array failed: {logs}");
    assert_eq!(outputs(array.path()), reference, "the array's outputs are the single process's, byte for byte");

    // Each array task took its own shard (tasks i, i + 3): three processes, two tasks each.
    let mut pids = std::collections::BTreeSet::new();
    for f in files_under(&array.path().join("out/reports")) {
        let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
        assert_eq!(r["status"], "done", "{r}");
        pids.insert(r["pid"].as_u64().unwrap());
    }
    assert_eq!(pids.len(), 3, "three array tasks ran the six tasks");
    let status = regionink().current_dir(array.path()).args(["batch", "jobs.ron", "--status"]).output().unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stdout));
    assert!(String::from_utf8_lossy(&status.stdout).contains("6 tasks: 6 done"));
}
