//! Terminal progress: one bar per running stage, drawn by indicatif on stderr; nothing at all
//! when stderr is not a terminal or with `--quiet`.

use std::io::IsTerminal;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use regionink_core::ProgressSink;
use regionink_core::context::NoProgress;

/// Where stage progress goes.
#[derive(Clone)]
pub enum Progress {
    /// Bars on stderr.
    Bars(MultiProgress),
    /// Nothing.
    Hidden,
}

impl Progress {
    /// Bars when stderr is a terminal and `quiet` is false, else hidden.
    pub fn for_terminal(quiet: bool) -> Self {
        if quiet || !std::io::stderr().is_terminal() {
            Self::Hidden
        } else {
            Self::Bars(MultiProgress::with_draw_target(ProgressDrawTarget::stderr()))
        }
    }

    /// A sink for one running node. Its bar appears only once the stage has run for
    /// [`SHOW_AFTER`], so quick stages do not flicker.
    pub fn start(&self, node: &str, stage: &str) -> Arc<dyn ProgressSink> {
        match self {
            Self::Hidden => Arc::new(NoProgress),
            Self::Bars(multi) => {
                let bar = ProgressBar::hidden();
                bar.set_style(
                    ProgressStyle::with_template("{spinner} {prefix:.bold} {elapsed:>4} {msg}")
                        .unwrap_or_else(|_| ProgressStyle::default_spinner()),
                );
                bar.set_prefix(format!("{node} ({stage})"));
                let done = Arc::new(AtomicBool::new(false));
                let (multi, shown, flag) = (multi.clone(), bar.clone(), done.clone());
                std::thread::spawn(move || {
                    std::thread::sleep(SHOW_AFTER);
                    if !flag.load(Ordering::SeqCst) {
                        let shown = multi.add(shown);
                        shown.enable_steady_tick(Duration::from_millis(120));
                    }
                });
                Arc::new(Bar(bar, done))
            }
        }
    }
}

impl Progress {
    /// A bar over the frames of a range (none for one frame): `frames [====>   ] 5/12`.
    pub fn frames(&self, total: usize) -> FramesBar {
        self.counter("frames", total)
    }

    /// A bar over the tasks of a batch (none for one task): `tasks [====>   ] 5/12`.
    pub fn tasks(&self, total: usize) -> FramesBar {
        self.counter("tasks", total)
    }

    fn counter(&self, prefix: &'static str, total: usize) -> FramesBar {
        match self {
            Self::Bars(multi) if total > 1 => {
                let bar = multi.add(ProgressBar::new(total as u64));
                bar.set_style(
                    ProgressStyle::with_template("{prefix:.bold} {elapsed:>4} [{bar:30}] {pos}/{len} {msg}")
                        .unwrap_or_else(|_| ProgressStyle::default_bar())
                        .progress_chars("=> "),
                );
                bar.set_prefix(prefix);
                FramesBar(Some(bar))
            }
            _ => FramesBar(None),
        }
    }
}

/// The bar of [`Progress::frames`] and [`Progress::tasks`]; cleared when dropped.
pub struct FramesBar(Option<ProgressBar>);

impl FramesBar {
    /// Frame `frame` starts.
    pub fn start(&self, frame: i64) {
        self.say(&format!("frame {frame}"));
    }

    /// Shows `message` beside the bar.
    pub fn say(&self, message: &str) {
        if let Some(bar) = &self.0 {
            bar.set_message(message.to_string());
        }
    }

    /// A frame is done.
    pub fn done(&self) {
        if let Some(bar) = &self.0 {
            bar.inc(1);
        }
    }
}

impl Drop for FramesBar {
    fn drop(&mut self) {
        if let Some(bar) = &self.0 {
            bar.finish_and_clear();
        }
    }
}

/// How long a stage runs before its bar is drawn.
pub const SHOW_AFTER: Duration = Duration::from_millis(300);

struct Bar(ProgressBar, Arc<AtomicBool>);

impl ProgressSink for Bar {
    fn set_length(&self, len: u64) {
        self.0.set_style(
            ProgressStyle::with_template("{spinner} {prefix:.bold} {elapsed:>4} [{bar:30}] {pos}/{len} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        self.0.set_length(len);
    }
    fn inc(&self, delta: u64) {
        self.0.inc(delta);
    }
    fn set_message(&self, message: &str) {
        self.0.set_message(message.to_string());
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        self.1.store(true, Ordering::SeqCst);
        self.0.finish_and_clear();
    }
}
