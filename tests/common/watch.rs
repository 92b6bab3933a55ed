//! A `regionink watch` child process driven by the watch tests and the soak: its output lines
//! collected from both pipes, waits for a line, file saves the way editors do them.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

pub struct Watch {
    pub child: Child,
    lines: Receiver<String>,
    seen: Vec<String>,
    /// Lines before this index belong to earlier steps.
    from: usize,
}

impl Watch {
    pub fn start(graph: &Path) -> Self {
        Self::start_with(graph, &[])
    }

    /// With more arguments (`--serve`, say).
    pub fn start_with(graph: &Path, args: &[&str]) -> Self {
        let mut child = super::regionink()
            .args(["watch", "--no-cache"])
            .args(args)
            .arg(graph)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (tx, rx) = channel();
        for stream in [
            Box::new(child.stdout.take().unwrap()) as Box<dyn std::io::Read + Send>,
            Box::new(child.stderr.take().unwrap()),
        ] {
            let tx = tx.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(stream).lines().map_while(Result::ok) {
                    let _ = tx.send(line);
                }
            });
        }
        Self { child, lines: rx, seen: Vec::new(), from: 0 }
    }

    /// Starts a new step: later `expect`s look only at lines from here on. (stdout and stderr
    /// arrive on two pipes, so lines of one step may come in either order.)
    pub fn mark(&mut self) {
        while let Ok(line) = self.lines.try_recv() {
            self.seen.push(line);
        }
        self.from = self.seen.len();
    }

    /// Waits for a line of the current step containing `needle`; returns it.
    pub fn expect(&mut self, needle: &str) -> String {
        if let Some(line) = self.seen[self.from..].iter().find(|l| l.contains(needle)) {
            return line.clone();
        }
        let deadline = Instant::now() + Duration::from_secs(60);
        while Instant::now() < deadline {
            if let Ok(line) = self.lines.recv_timeout(Duration::from_millis(100)) {
                self.seen.push(line.clone());
                if line.contains(needle) {
                    return line;
                }
            }
        }
        panic!("no line with {needle:?}; saw:\n{}", self.seen.join("\n"));
    }
}

impl Watch {
    /// Waits for the next line (from the cursor on) containing `needle`, and moves the cursor past
    /// it, so successive calls see successive lines.
    pub fn next_containing(&mut self, needle: &str) -> String {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            if let Some(i) = self.seen[self.from..].iter().position(|l| l.contains(needle)) {
                self.from += i + 1;
                return self.seen[self.from - 1].clone();
            }
            if Instant::now() > deadline {
                panic!("no line with {needle:?}; saw:\n{}", self.seen.join("\n"));
            }
            if let Ok(line) = self.lines.recv_timeout(Duration::from_millis(100)) {
                self.seen.push(line);
            }
        }
    }
}

impl Drop for Watch {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Replaces a file the way many editors save: write a new file, rename it over the old one.
pub fn save(path: &Path, text: &str) {
    let tmp = path.with_extension("swp");
    std::fs::write(&tmp, text).unwrap();
    std::fs::rename(&tmp, path).unwrap();
}

/// A small simplification: lines, planar map, a short optimization, thresholding, and the
/// kept lines as a picture (what the page tunes `tau` on).
pub const TUNE_GRAPH: &str = r#"(
    version: 1,
    nodes: {
        "scene": (stage: "procedural", params: (seed: 1)),
        "camera": (stage: "camera", inputs: (scene: "scene"), params: (azimuth: 30.0, width: 160, height: 90)),
        "buffers": (stage: "render_buffers", inputs: (scene: "scene", camera: "camera")),
        "lines": (stage: "extract_lines", inputs: (scene: "scene", camera: "camera", buffers: "buffers")),
        "planar_map": (stage: "planar_map", inputs: (lines: "lines", buffers: "buffers")),
        "prefilter": (stage: "prefilter", inputs: (map: "planar_map", buffers: "buffers"), params: (alpha: 6.0)),
        // The optimization runs once; tau re-thresholds.
        "optimize": (stage: "optimize", inputs: (map: "prefilter"), params: (alpha: 6.0, rounds: 4)),
        "threshold": (
            stage: "threshold",
            inputs: (map: "prefilter", priorities: "optimize", buffers: "buffers"),
            params: (tau: 0.1, colour_seed: 1),
        ),
        "kept": (stage: "simplified_image", inputs: (simplified: "threshold"), params: (picture: Lines)),
        "kept_png": (stage: "write_png", inputs: (image: "kept"), params: (path: "out/kept.png")),
    },
)"#;

/// The lines that differ between two texts of the same line count, as (before, after).
pub fn changed_lines(a: &str, b: &str) -> Vec<(String, String)> {
    assert_eq!(a.lines().count(), b.lines().count());
    a.lines().zip(b.lines()).filter(|(x, y)| x != y).map(|(x, y)| (x.into(), y.into())).collect()
}
