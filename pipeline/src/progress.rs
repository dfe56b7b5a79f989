//! Progress display: indicatif bars on a terminal, plain log lines otherwise.

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::sync::Mutex;
use std::time::Instant;

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProgressMode {
    /// One bar per running stage (terminal).
    Bars,
    /// A line when a stage starts and ends (logs, CI).
    Lines,
    /// Nothing.
    Quiet,
}

/// Progress for a whole run.
pub struct Progress {
    mode: ProgressMode,
    multi: Option<MultiProgress>,
    total: usize,
    started: Mutex<usize>,
}

impl Progress {
    /// A run expected to execute `total` nodes.
    pub fn new(mode: ProgressMode, total: usize) -> Self {
        Progress {
            mode,
            multi: (mode == ProgressMode::Bars).then(MultiProgress::new),
            total,
            started: Mutex::new(0),
        }
    }

    /// A node starts.
    pub fn start(&self, name: &str) -> NodeProgress {
        let k = self
            .started
            .lock()
            .map(|mut s| {
                *s += 1;
                *s
            })
            .unwrap_or(0);
        let bar = self.multi.as_ref().map(|m| {
            let b = m.add(ProgressBar::new(0));
            let style = ProgressStyle::with_template(
                "{prefix:>28} [{bar:30}] {pos}/{len} {elapsed_precise} eta {eta}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar());
            b.set_style(style.progress_chars("=> "));
            b.set_prefix(name.to_string());
            b
        });
        if self.mode == ProgressMode::Lines {
            eprintln!("[{k}/{}] {name}: running", self.total);
        }
        NodeProgress {
            name: name.to_string(),
            bar,
            lines: self.mode == ProgressMode::Lines,
            last_line: Mutex::new(Instant::now()),
        }
    }

    /// The run ended.
    pub fn finish(&self) {
        if let Some(m) = &self.multi {
            let _ = m.clear();
        }
    }
}

/// Progress of one running node.
pub struct NodeProgress {
    name: String,
    bar: Option<ProgressBar>,
    lines: bool,
    last_line: Mutex<Instant>,
}

impl NodeProgress {
    /// Work done so far.
    pub fn set(&self, done: u64, total: u64) {
        if let Some(b) = &self.bar {
            b.set_length(total);
            b.set_position(done);
        } else if self.lines
            && let Ok(mut last) = self.last_line.lock()
            && last.elapsed().as_secs_f64() > 10.0
        {
            *last = Instant::now();
            eprintln!("    {}: {done}/{total}", self.name);
        }
    }

    /// The node ended.
    pub fn finish(&self, ok: bool, wall_s: f64) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
        if self.lines {
            let what = if ok { "done" } else { "FAILED" };
            eprintln!("    {}: {what} in {wall_s:.2} s", self.name);
        }
    }
}
