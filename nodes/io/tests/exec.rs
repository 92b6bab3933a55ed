//! `exec` end to end with real programs: the Python plugin of `examples/python-plugin`, test
//! scripts in `tests/fixtures`, and shell one-liners for timeouts and process groups.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use glam::DVec3;
use regionink_core::context::NoProgress;
use regionink_core::{Buffers, Camera, Context, ImageData, Inputs, Stage, StageError, Value, ValueKind};
use regionink_io::{Exec, ExecParams, StructuredFormat};

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn plugin() -> PathBuf {
    crate_dir().join("../../examples/python-plugin/posterize.py")
}

fn fixture(name: &str) -> PathBuf {
    crate_dir().join("tests/fixtures").join(name)
}

fn ports(list: &[(&str, ValueKind)]) -> BTreeMap<String, ValueKind> {
    list.iter().map(|(n, k)| (n.to_string(), *k)).collect()
}

fn params(program: &str, args: &[&str], inputs: &[(&str, ValueKind)], outputs: &[(&str, ValueKind)]) -> ExecParams {
    ExecParams {
        program: program.into(),
        args: args.iter().map(|a| a.to_string()).collect(),
        inputs: ports(inputs),
        outputs: ports(outputs),
        ..Default::default()
    }
}

fn inputs(list: Vec<(&str, Value)>) -> Inputs {
    list.into_iter().map(|(n, v)| (n.to_string(), v)).collect()
}

/// Replaces temporary paths by stable names, for snapshots.
fn redact(text: &str, graph_dir: &Path) -> String {
    let mut out = text.replace(&graph_dir.display().to_string(), "[graph]");
    // The scratch folder: /tmp/regionink-exec-XXXXXX (tempfile's random suffix).
    while let Some(start) = out.find("regionink-exec-") {
        let prefix_start = out[..start].rfind(['"', ' ', '\n']).map_or(0, |i| i + 1);
        let suffix = start + "regionink-exec-".len();
        let end = out[suffix..].find(|c: char| !c.is_ascii_alphanumeric()).map_or(out.len(), |i| suffix + i);
        out.replace_range(prefix_start..end, "[scratch]");
    }
    out
}

fn run(dir: &Path, p: &ExecParams, inputs: &Inputs) -> (Context, Result<regionink_core::Outputs, StageError>) {
    let ctx = Context::detached("exec", dir);
    assert!(Exec.validate(p).is_empty(), "{:?}", Exec.validate(p));
    let result = Exec.run(&ctx, inputs, p);
    (ctx, result)
}

/// A 4 x 3 RGBA gradient, with varied alpha.
fn gradient() -> Vec<u8> {
    (0..4 * 3).flat_map(|i| [(i * 23) as u8, (255 - i * 21) as u8, (i * 7 + 100) as u8, (200 + i) as u8]).collect()
}

fn posterize(c: u8, levels: u32) -> u8 {
    let step = (levels - 1) as f64;
    (((c as f64 / 255.0 * step).round() / step) * 255.0).round() as u8
}

#[test]
fn python_plugin_posterizes_an_image_and_its_script_is_a_dependency() {
    let dir = tempfile::tempdir().unwrap();
    // The script sits in the graph folder and is named relative to it.
    std::fs::create_dir(dir.path().join("plugins")).unwrap();
    std::fs::copy(plugin(), dir.path().join("plugins/posterize.py")).unwrap();
    let p = params(
        "python3",
        &["plugins/posterize.py", "{manifest}", "--levels", "4"],
        &[("image", ValueKind::Image)],
        &[("image", ValueKind::Image)],
    );
    let src = gradient();
    let (ctx, result) =
        run(dir.path(), &p, &inputs(vec![("image", Value::image(4, 3, ImageData::Rgba8(src.clone())))]));
    let out = result.unwrap();
    let image = out["image"].as_image().unwrap();
    assert_eq!((image.width, image.height), (4, 3));
    let expected: Vec<u8> =
        src.chunks(4).flat_map(|p| [posterize(p[0], 4), posterize(p[1], 4), posterize(p[2], 4), p[3]]).collect();
    assert_eq!(image.data, ImageData::Rgba8(expected));
    let records = ctx.records();
    assert_eq!(records.reads.len(), 1);
    assert_eq!(records.reads[0].path, dir.path().join("plugins/posterize.py"));
    assert!(records.writes.is_empty(), "scratch files are not outputs of the graph");
    assert!(records.warnings.is_empty(), "{:?}", records.warnings);
}

#[test]
fn python_png_decoder_handles_all_five_filter_types() {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (7u32, 5u32);
    let rgba: Vec<u8> = (0..w * h * 4).map(|i| ((i * 37) ^ (i >> 3)) as u8).collect();
    for (name, filter) in [
        ("none", FilterType::NoFilter),
        ("sub", FilterType::Sub),
        ("up", FilterType::Up),
        ("avg", FilterType::Avg),
        ("paeth", FilterType::Paeth),
    ] {
        let mut png = Vec::new();
        PngEncoder::new_with_quality(&mut png, CompressionType::Fast, filter)
            .write_image(&rgba, w, h, image::ExtendedColorType::Rgba8)
            .unwrap();
        std::fs::write(dir.path().join(format!("{name}.png")), png).unwrap();
    }
    let script = "import sys, json; sys.path.insert(0, sys.argv[1]); import posterize\n\
                  for name in sys.argv[2:]:\n    w, h, px = posterize.read_png(name + '.png')\n    print(json.dumps([w, h, list(px)]))";
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(plugin().parent().unwrap())
        .args(["none", "sub", "up", "avg", "paeth"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<serde_json::Value> =
        String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 5);
    for line in lines {
        assert_eq!(line, serde_json::json!([w, h, rgba]));
    }
}

#[test]
fn the_manifest_describes_every_port_and_structured_values_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let camera = Camera::look_at(DVec3::new(0.3, 2.0, 5.0), DVec3::ZERO, DVec3::Y, 37.5, 640, 480).unwrap();
    let buffers = Buffers {
        width: 2,
        height: 1,
        scale: 2.0,
        depth: vec![0.125, f32::INFINITY],
        depth_range: [1.5, 9.0],
        normal: vec![[0.0, 0.6, 0.8], [0.0; 3]],
        object: vec![4, 0],
        ..Default::default()
    };
    let data = serde_json::json!({"weights": [0.1, 0.2], "name": "x"});
    let script = fixture("passthrough.py");
    let p = params(
        "python3",
        &[script.to_str().unwrap(), "{manifest}"],
        &[
            ("camera", ValueKind::Camera),
            ("buffers", ValueKind::Buffers),
            ("data", ValueKind::Data),
            ("picture", ValueKind::Image),
            ("depth", ValueKind::Image),
        ],
        &[
            ("camera", ValueKind::Camera),
            ("buffers", ValueKind::Buffers),
            ("data", ValueKind::Data),
            ("manifest", ValueKind::Data),
            ("result", ValueKind::Image),
        ],
    );
    // `result` is never written: pass through everything else first, then check that error.
    let mut p_ok = p.clone();
    p_ok.outputs.remove("result");
    let ins = inputs(vec![
        ("camera", Value::Camera(Arc::new(camera.clone()))),
        ("buffers", Value::Buffers(Arc::new(buffers.clone()))),
        ("data", Value::Data(Arc::new(data.clone()))),
        ("picture", Value::image(1, 1, ImageData::Rgba8(vec![1, 2, 3, 4]))),
        ("depth", Value::image(1, 1, ImageData::GrayF32(vec![0.5]))),
    ]);
    let (ctx, result) = run(dir.path(), &p_ok, &ins);
    let out = result.unwrap();
    assert_eq!(out["camera"].as_camera().unwrap().as_ref(), &camera, "f64 survive JSON exactly");
    assert_eq!(out["buffers"].as_buffers().unwrap().as_ref(), &buffers, "null depth comes back as +inf");
    assert_eq!(out["data"].as_data().unwrap().as_ref(), &data);
    assert_eq!(ctx.records().warnings, ["stderr: passthrough: copied 4 outputs"]);
    let seen = out["manifest"].as_data().unwrap();
    // The program works in its scratch folder, the manifest's, not in the graph's.
    let scratch = Path::new(seen["argv"][0].as_str().unwrap()).parent().unwrap();
    assert_eq!(seen["cwd"], serde_json::json!(scratch.to_str().unwrap()), "cwd is the scratch folder");
    // Its environment is the documented minimal set: what the test runner has beyond it (cargo's
    // CARGO_* variables) does not reach the program. (A launcher such as a pyenv shim may add
    // variables of its own, so the program's whole environment is not compared.)
    let env = seen["env"].as_object().unwrap();
    let ours: Vec<String> = std::env::vars().map(|(k, _)| k).filter(|k| k.starts_with("CARGO_")).collect();
    assert!(!ours.is_empty(), "cargo sets CARGO_* variables for its tests");
    for name in ours {
        assert!(!env.contains_key(&name), "the program got `{name}`, which is not in the minimal environment");
    }
    assert!(env.contains_key("PATH") && env.contains_key("REGIONINK_MANIFEST"), "{env:?}");
    assert_eq!(seen["argv"].as_array().unwrap().len(), 1);
    assert!(seen["argv"][0].as_str().unwrap().ends_with("/manifest.json"));
    // The file exactly as the program reads it.
    let manifest = redact(seen["text"].as_str().unwrap(), dir.path());
    insta::assert_snapshot!(manifest);

    let (_, result) = run(dir.path(), &p, &ins);
    let msg = redact(&result.unwrap_err().message, dir.path());
    insta::assert_snapshot!(msg, @"output `result` (Image): the program did not write [scratch]/out/result.png (nor result.exr)");
}

#[test]
fn ron_format_and_float_images_through_exr_files() {
    let dir = tempfile::tempdir().unwrap();
    // A float image goes out as in/depth.exr; the program writes out/depth.exr instead of .png.
    // The RON input is copied to a Data output only to show it was written as RON.
    let script = "import json, shutil, sys\n\
                  shutil.copyfile(sys.argv[1], sys.argv[2][:-len('.png')] + '.exr')\n\
                  json.dump(open(sys.argv[3]).read(), open(sys.argv[4], 'w'))";
    let mut p = params(
        "python3",
        &["-c", script, "{in:depth}", "{out:depth}", "{in:cam}", "{out:text}"],
        &[("depth", ValueKind::Image), ("cam", ValueKind::Data)],
        &[("depth", ValueKind::Image), ("text", ValueKind::Data)],
    );
    p.format = StructuredFormat::Ron;
    let values = vec![0.25, f32::INFINITY, -2.0, 1e-7];
    let ins = inputs(vec![
        ("depth", Value::image(2, 2, ImageData::GrayF32(values.clone()))),
        ("cam", Value::Data(Arc::new(serde_json::json!({"k": 1})))),
    ]);
    let (_, result) = run(dir.path(), &p, &ins);
    let out = result.unwrap();
    let image = out["depth"].as_image().unwrap();
    assert_eq!(image.data, ImageData::GrayF32(values));
    assert_eq!(out["text"].as_data().unwrap().as_str(), Some("{\"k\":1}"));
}

#[test]
fn a_failing_script_shows_its_exit_status_and_the_tail_of_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let script = fixture("fail.py");
    let p = params("python3", &[script.to_str().unwrap()], &[], &[("out", ValueKind::Data)]);
    let (_, result) = run(dir.path(), &p, &Inputs::new());
    let err = result.unwrap_err();
    assert!(!err.cancelled);
    let msg = err.message.replace(script.to_str().unwrap(), "[fixtures]/fail.py");
    assert!(msg.contains("exit status: 3"), "{msg}");
    assert!(msg.contains("fail.py: error: the input has no faces"), "{msg}");
    assert!(!msg.contains("progress line 11\n"), "only the last 20 lines: {msg}");
    insta::assert_snapshot!(msg);
}

#[test]
fn a_program_that_outlives_its_timeout_is_killed_on_time() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = params(
        "python3",
        &["-c", "import sys, time; print('working', file=sys.stderr, flush=True); time.sleep(30)"],
        &[],
        &[],
    );
    // Long enough for python3 to start and print even on a loaded machine.
    p.timeout_s = 2.5;
    let start = Instant::now();
    let (_, result) = run(dir.path(), &p, &Inputs::new());
    let elapsed = start.elapsed();
    let msg = result.unwrap_err().message;
    assert!(elapsed >= Duration::from_millis(2500) && elapsed < Duration::from_secs(6), "{elapsed:?}");
    insta::assert_snapshot!(msg, @r#"
    `python3 -c import sys, time; print('working', file=sys.stderr, flush=True); time.sleep(30)` timed out after 2.5 s and was killed; stderr (1 line):
      working
    "#);
}

/// Waits up to 2 s for process `pid` to be gone (or a zombie waiting for init to reap it).
#[cfg(unix)]
fn assert_dies(pid: &str) {
    let stat = format!("/proc/{}/stat", pid.trim());
    let deadline = Instant::now() + Duration::from_secs(2);
    loop {
        let state = std::fs::read_to_string(&stat)
            .ok()
            .and_then(|s| s.rsplit_once(") ").and_then(|(_, rest)| rest.chars().next()));
        if matches!(state, None | Some('Z')) {
            return;
        }
        assert!(Instant::now() < deadline, "process {} still runs: {state:?}", pid.trim());
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[cfg(unix)]
#[test]
fn a_timeout_kills_the_processes_the_program_started_too() {
    let dir = tempfile::tempdir().unwrap();
    // The shell starts a background sleep that inherits its pipes, records its pid, and waits
    // for it; in the second case it exits at once, leaving the sleep holding its pipes.
    for (script, tail) in [
        ("sleep 30 & echo $! > \"$PID_FILE\"; wait", "timed out after 0.4 s and was killed; it wrote nothing"),
        (
            "sleep 30 & echo $! > \"$PID_FILE\"",
            "timed out after 0.4 s and was killed (it exited, but a process it started",
        ),
    ] {
        // The program runs in its scratch folder: the pid goes to the test's folder by name.
        let script = script.replace("$PID_FILE", dir.path().join("child.pid").to_str().unwrap());
        let mut p = params("sh", &["-c", &script], &[], &[]);
        p.timeout_s = 0.4;
        let start = Instant::now();
        let (_, result) = run(dir.path(), &p, &Inputs::new());
        let msg = result.unwrap_err().message;
        assert!(msg.contains(tail), "{msg}");
        assert!(start.elapsed() < Duration::from_secs(3), "{:?}", start.elapsed());
        assert_dies(&std::fs::read_to_string(dir.path().join("child.pid")).unwrap());
    }
}

#[test]
fn a_program_gets_the_variables_its_node_names_and_files_of_the_graph_folder_by_absolute_path() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("look.py"), "import json, os, sys\njson.dump({'pkg': os.environ.get('CARGO_PKG_NAME'), 'argv': sys.argv}, open(sys.argv[1], 'w'))\n").unwrap();
    let mut p = params("python3", &["look.py", "{out:seen}"], &[], &[("seen", ValueKind::Data)]);
    let (_, result) = run(dir.path(), &p, &Inputs::new());
    let seen = result.unwrap()["seen"].as_data().unwrap().as_ref().clone();
    assert_eq!(seen["pkg"], serde_json::Value::Null, "an unnamed variable is not passed");
    // `look.py`, relative to the graph folder, reaches the program as an absolute path.
    assert_eq!(seen["argv"][0], serde_json::json!(dir.path().join("look.py").to_str().unwrap()));
    p.env = vec!["CARGO_PKG_NAME".into()];
    let (_, result) = run(dir.path(), &p, &Inputs::new());
    let seen = result.unwrap()["seen"].as_data().unwrap().as_ref().clone();
    assert_eq!(seen["pkg"], serde_json::json!(std::env::var("CARGO_PKG_NAME").unwrap()));
}

#[test]
fn cancelling_the_run_kills_the_program() {
    let dir = tempfile::tempdir().unwrap();
    let cancel = Arc::new(AtomicBool::new(false));
    let ctx = Context::new("exec", dir.path(), Arc::new(NoProgress), cancel.clone());
    let p = params("python3", &["-c", "import time; time.sleep(30)"], &[], &[]);
    let flag = cancel.clone();
    let setter = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(300));
        flag.store(true, Ordering::Relaxed);
    });
    let start = Instant::now();
    let err = Exec.run(&ctx, &Inputs::new(), &p).unwrap_err();
    setter.join().unwrap();
    assert!(err.cancelled, "{}", err.message);
    assert!(start.elapsed() < Duration::from_secs(3), "{:?}", start.elapsed());
}

#[test]
fn missing_programs_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = params("regionink-no-such-program", &[], &[], &[]);
    let (_, result) = run(dir.path(), &p, &Inputs::new());
    let err = result.unwrap_err();
    assert_eq!(err.param.as_deref(), Some("program"));
    insta::assert_snapshot!(err.message, @"program `regionink-no-such-program` not found on PATH");

    let p = params("plugins/missing.sh", &[], &[], &[]);
    let (_, result) = run(dir.path(), &p, &Inputs::new());
    let msg = redact(&result.unwrap_err().message, dir.path());
    insta::assert_snapshot!(msg, @"program `plugins/missing.sh` not found: [graph]/plugins/missing.sh is not a file");

    // A script file without the executable bit.
    std::fs::write(dir.path().join("plain.sh"), "#!/bin/sh\necho hi\n").unwrap();
    let p = params("./plain.sh", &[], &[], &[]);
    let (ctx, result) = run(dir.path(), &p, &Inputs::new());
    let msg = redact(&result.unwrap_err().message, dir.path());
    insta::assert_snapshot!(msg, @r#"cannot run [graph]/./plain.sh: it is not executable (chmod +x it, or run it through its interpreter: program: "python3", args: ["./plain.sh"])"#);
    assert_eq!(ctx.records().reads.len(), 1, "the program file is a dependency");
}

#[test]
fn unreadable_outputs_name_the_port_and_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = params(
        "sh",
        &["-c", "echo 'not json' > \"$1\"; echo 'not png' > \"$2\"", "sh", "{out:stats}", "{out:image}"],
        &[],
        &[("stats", ValueKind::Data), ("image", ValueKind::Image)],
    );
    let (_, result) = run(dir.path(), &p, &Inputs::new());
    let msg = redact(&result.unwrap_err().message, dir.path());
    // Outputs are read in port-name order: `image` first.
    assert!(msg.starts_with("output `image`: [scratch]/out/image.png: not a readable PNG"), "{msg}");

    let p =
        params("sh", &["-c", "echo '{\"width\": 1}' > \"$1\"", "sh", "{out:cam}"], &[], &[("cam", ValueKind::Camera)]);
    let (_, result) = run(dir.path(), &p, &Inputs::new());
    let msg = redact(&result.unwrap_err().message, dir.path());
    assert!(msg.starts_with("output `cam`: [scratch]/out/cam.json: not a valid Camera in JSON"), "{msg}");
}
