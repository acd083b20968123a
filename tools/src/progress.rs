//! The progress bar of a long `avi-ht` job (`dataset`, `detector-dataset`, `eval`, `bench`):
//! k of N, elapsed time and an ETA, drawn on stderr and only when stderr is a terminal. Off a
//! terminal (a log file, CI) nothing is drawn and the lines the commands print anyway are the
//! record; on one, those lines print above the bar.

use std::io::IsTerminal;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

pub struct Progress {
    bar: ProgressBar,
}

impl Progress {
    /// A bar over `total` steps of `unit` (sessions, seconds), labelled `what`.
    pub fn new(what: &str, total: u64, unit: &str) -> Progress {
        let target =
            if std::io::stderr().is_terminal() { ProgressDrawTarget::stderr() } else { ProgressDrawTarget::hidden() };
        let bar = ProgressBar::with_draw_target(Some(total), target);
        // The template is a constant: it parses (a test below holds it to that).
        if let Ok(style) = ProgressStyle::with_template(&template(what, unit)) {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.enable_steady_tick(Duration::from_millis(500));
        Progress { bar }
    }

    /// Whether the bar is drawn (stderr is a terminal).
    pub fn is_drawn(&self) -> bool {
        !self.bar.is_hidden()
    }

    /// One step done; `message` says what it was.
    pub fn step(&self, message: impl Into<String>) {
        self.bar.set_message(message.into());
        self.bar.inc(1);
    }

    /// Where a time-based job (`bench`) has got to.
    pub fn set_position(&self, done: u64) {
        self.bar.set_position(done);
    }

    /// A line of the job's own output, printed above the bar (the bar hidden while it prints)
    /// to stdout or stderr.
    pub fn println(&self, line: &str, to_stderr: bool) {
        self.bar.suspend(|| if to_stderr { eprintln!("{line}") } else { println!("{line}") });
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        // An error that ends the job early leaves no half-drawn bar over its message.
        self.bar.finish_and_clear();
    }
}

fn template(what: &str, unit: &str) -> String {
    // `{{`: braces the template should show literally do not occur in our labels.
    let what = what.replace(['{', '}'], "");
    let unit = unit.replace(['{', '}'], "");
    format!("{what} [{{bar:30}}] {{pos}}/{{len}} {unit}  {{elapsed_precise}} elapsed, about {{eta}} left  {{wide_msg}}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_template_parses_and_the_bar_counts() {
        assert!(ProgressStyle::with_template(&template("eval {x}", "sessions")).is_ok());
        let p = Progress::new("eval", 3, "sessions");
        p.step("one");
        p.step("two");
        assert_eq!(p.bar.position(), 2);
        assert_eq!(p.bar.length(), Some(3));
        // Under `cargo test` stderr is captured, not a terminal: nothing is drawn.
        assert!(!p.is_drawn() || std::io::stderr().is_terminal());
    }
}
