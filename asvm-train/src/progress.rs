//! Progress on standard error, as cargo shows it: for a step that takes more than a moment (a fit,
//! per class; a grid search, folds × σ; a report's grid and r_ROA; the demo; the robot's model
//! training) a bar with the elapsed time and an ETA when standard error is a terminal, and nothing
//! when it is not (a log file, a pipe, CI), so that captured output stays clean. `asvm --quiet`
//! ([`set_quiet`]) hides the bars and the informational lines ([`info`]) as well; warnings and
//! errors are always printed. Standard output never carries progress.

use std::collections::HashSet;
use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

static QUIET: AtomicBool = AtomicBool::new(false);

/// Hides progress and informational lines from now on (`asvm --quiet`).
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// Whether [`set_quiet`] hid progress and informational lines.
pub fn quiet() -> bool {
    QUIET.load(Ordering::Relaxed)
}

/// Whether bars are drawn: standard error is a terminal and not [`quiet`].
pub fn visible() -> bool {
    !quiet() && std::io::stderr().is_terminal()
}

fn target() -> ProgressDrawTarget {
    if quiet() {
        ProgressDrawTarget::hidden()
    } else {
        // Hidden by indicatif itself when standard error is not a terminal.
        ProgressDrawTarget::stderr()
    }
}

/// A bar of `len` steps labelled `what`, with the elapsed time and an ETA (hidden when `show` is
/// false, and as the module documentation says).
pub fn bar(len: u64, what: &str, show: bool) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::with_draw_target(Some(len), target());
    b.set_style(
        ProgressStyle::with_template("{msg:>14} [{bar:30}] {pos}/{len} {elapsed:>4}, ETA {eta:>4}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    b.set_message(what.to_string());
    b
}

/// A line on standard error that is information, not a warning: `asvm: sigma = …`, the robot
/// model's training. Nothing with [`quiet`].
pub fn info(line: &str) {
    if !quiet() {
        crate::note!("{line}");
    }
}

/// [`info`] while `bar` may be drawn: printed above it (a hidden bar prints nothing itself).
pub fn info_above(bar: &ProgressBar, line: &str) {
    if quiet() {
        return;
    }
    if bar.is_hidden() {
        crate::note!("{line}");
    } else {
        bar.println(line);
    }
}

/// The progress of a fit ([`crate::train::train`]'s `progress(label, message)`): one spinner line
/// per class (and one for the certification, label `certify`) with its latest message and time,
/// under a bar of the classes done with an ETA. [`Self::report`] is the callback;
/// [`Self::finish`] clears the lines.
pub struct FitProgress {
    multi: MultiProgress,
    total: ProgressBar,
    lines: Mutex<Vec<(String, ProgressBar)>>,
    done: Mutex<HashSet<String>>,
    style: ProgressStyle,
}

impl FitProgress {
    /// The progress of a fit of `classes` classes.
    pub fn new(classes: usize) -> Self {
        let multi = MultiProgress::with_draw_target(target());
        let total = multi.add(bar(classes as u64, "classes fitted", true));
        let style =
            ProgressStyle::with_template("{spinner} {prefix:>12} {elapsed:>4} {wide_msg}").expect("valid template");
        FitProgress { multi, total, lines: Mutex::new(vec![]), done: Mutex::new(HashSet::new()), style }
    }

    /// Shows `msg` on the line of `label`; a class's `done: …` message counts it done (once).
    pub fn report(&self, label: &str, msg: String) {
        if label != "certify" && msg.starts_with("done") {
            let mut done = self.done.lock().unwrap_or_else(|e| e.into_inner());
            if done.insert(label.to_string()) {
                self.total.set_position(done.len() as u64);
            }
        }
        let mut lines = self.lines.lock().unwrap_or_else(|e| e.into_inner());
        let line = match lines.iter().find(|(l, _)| l == label) {
            Some((_, b)) => b.clone(),
            None => {
                let b = self.multi.add(ProgressBar::new_spinner().with_style(self.style.clone()));
                b.set_prefix(label.to_string());
                b.enable_steady_tick(Duration::from_millis(200));
                lines.push((label.to_string(), b.clone()));
                b
            }
        };
        line.set_message(msg);
    }

    /// Clears every line.
    pub fn finish(&self) {
        for (_, b) in self.lines.lock().unwrap_or_else(|e| e.into_inner()).iter() {
            b.finish_and_clear();
        }
        self.total.finish_and_clear();
    }
}
