//! Progress on standard error, in one place so the commands do not each know how it is drawn.
//!
//! When standard error is a terminal, stages are `indicatif` spinners that show their elapsed
//! time (a finished stage stays as a line), and counts of frames are bars with an ETA. Otherwise
//! (CI, logs, tests) every stage is one plain line, `[command] text`, and a count prints a line
//! at every tenth of its total, `LABEL: done/total frames processed, T s, ETA E s`.
//! `PENUMBRA_PLAIN_PROGRESS=1` (or `TERM=dumb`) asks for the plain lines on a terminal too.

use std::io::IsTerminal;
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

/// True when progress is drawn as bars: standard error is a terminal and plain lines were not
/// asked for.
pub fn interactive() -> bool {
    static MODE: OnceLock<bool> = OnceLock::new();
    *MODE.get_or_init(|| {
        let plain = std::env::var_os("PENUMBRA_PLAIN_PROGRESS").is_some_and(|v| !v.is_empty() && v != "0");
        let dumb = std::env::var_os("TERM").is_some_and(|t| t == "dumb");
        std::io::stderr().is_terminal() && !plain && !dumb
    })
}

/// The bars on the terminal: the running stage's spinner and any counts under it.
struct Screen {
    multi: MultiProgress,
    stage: Option<ProgressBar>,
}

static SCREEN: Mutex<Option<Screen>> = Mutex::new(None);

fn with_screen<R>(f: impl FnOnce(&mut Screen) -> R) -> R {
    let mut guard = SCREEN.lock().unwrap_or_else(|e| e.into_inner());
    let screen = guard.get_or_insert_with(|| Screen { multi: MultiProgress::with_draw_target(ProgressDrawTarget::stderr()), stage: None });
    f(screen)
}

fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar())
}

/// Leaves the running stage's spinner as a finished line with its elapsed time.
fn finish_stage(screen: &mut Screen) {
    if let Some(bar) = screen.stage.take() {
        bar.set_style(style("  [{prefix}] {msg} ({elapsed})"));
        bar.finish();
    }
}

/// The stage lines of one command. On a terminal each line replaces the running stage (a
/// spinner with its elapsed time); warnings are printed above the bars and stay.
pub struct Stages {
    command: String,
}

impl Stages {
    /// Stages of `command` (shown as the `[command]` prefix).
    pub fn new(command: &str) -> Self {
        Stages { command: command.to_string() }
    }

    /// Reports one stage (or a warning, when `text` starts with `warning`).
    pub fn line(&self, text: &str) {
        if !interactive() {
            eprintln!("[{}] {text}", self.command);
            return;
        }
        with_screen(|s| {
            if text.starts_with("warning") {
                let _ = s.multi.println(format!("[{}] {text}", self.command));
                return;
            }
            finish_stage(s);
            let bar = s.multi.add(ProgressBar::new_spinner());
            bar.set_style(style("{spinner} [{prefix}] {msg} ({elapsed})"));
            bar.set_prefix(self.command.clone());
            bar.set_message(text.to_string());
            bar.enable_steady_tick(Duration::from_millis(120));
            s.stage = Some(bar);
        });
    }
}

impl Drop for Stages {
    fn drop(&mut self) {
        if interactive() {
            with_screen(finish_stage);
        }
    }
}

/// A count towards a known total (frames of a session): a bar with ETA on a terminal, else a
/// plain line through `line` at every tenth of the total and at the end.
pub struct Counter<'a> {
    label: String,
    total: usize,
    step: usize,
    t0: Instant,
    line: &'a dyn Fn(&str),
    bar: Option<ProgressBar>,
}

impl<'a> Counter<'a> {
    /// A count of `total` items named `label`; plain lines go to `line`.
    pub fn new(label: &str, total: usize, line: &'a dyn Fn(&str)) -> Self {
        let bar = interactive().then(|| {
            with_screen(|s| {
                let bar = s.multi.add(ProgressBar::new(total as u64));
                bar.set_style(style("  {msg} [{wide_bar}] {pos}/{len} frames, {elapsed}, ETA {eta}"));
                bar.set_message(label.to_string());
                bar
            })
        });
        Counter { label: label.to_string(), total, step: total.div_ceil(10).max(1), t0: Instant::now(), line, bar }
    }

    /// Sets the count to `done` items.
    pub fn set(&mut self, done: usize) {
        if let Some(bar) = &self.bar {
            bar.set_position(done as u64);
        } else if done % self.step == 0 || done == self.total {
            (self.line)(&plain_count(&self.label, done, self.total, self.t0.elapsed().as_secs_f64()));
        }
    }
}

impl Drop for Counter<'_> {
    fn drop(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish();
        }
    }
}

/// The plain line of a count: `LABEL: done/total frames processed, T s, ETA E s`, the ETA from
/// the mean time per item so far.
fn plain_count(label: &str, done: usize, total: usize, seconds: f64) -> String {
    let eta = if done == 0 { 0.0 } else { seconds / done as f64 * (total - done.min(total)) as f64 };
    format!("{label}: {done}/{total} frames processed, {seconds:.1} s, ETA {eta:.1} s")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;

    #[test]
    fn without_a_terminal_counts_are_a_line_per_tenth() {
        // Tests run with standard error captured, not a terminal.
        assert!(!interactive());
        let lines = RefCell::new(Vec::new());
        let sink = |l: &str| lines.borrow_mut().push(l.to_string());
        let mut c = Counter::new("impulse frames", 20, &sink);
        for done in 1..=20 {
            c.set(done);
        }
        drop(c);
        let lines = lines.into_inner();
        assert_eq!(lines.len(), 10, "{lines:?}");
        assert!(lines[0].starts_with("impulse frames: 2/20 frames processed, "), "{}", lines[0]);
        assert!(lines[9].starts_with("impulse frames: 20/20 frames processed, ") && lines[9].ends_with("ETA 0.0 s"), "{}", lines[9]);
        assert_eq!(plain_count("x", 5, 20, 10.0), "x: 5/20 frames processed, 10.0 s, ETA 30.0 s");
        assert_eq!(plain_count("x", 0, 3, 0.0), "x: 0/3 frames processed, 0.0 s, ETA 0.0 s");
    }
}
