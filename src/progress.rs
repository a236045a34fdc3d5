//! Progress bars for long work (indicatif), silent when disabled or not on a terminal.

use indicatif::{HumanCount, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::time::Duration;

/// A progress reporter shared by the threads of one command.
#[derive(Clone)]
pub struct Progress {
    bar: ProgressBar,
}

impl Progress {
    /// `enabled = false` draws nothing (tests, `--json`, `--quiet`).
    pub fn new(enabled: bool) -> Progress {
        let target = if enabled { ProgressDrawTarget::stderr() } else { ProgressDrawTarget::hidden() };
        let bar = ProgressBar::with_draw_target(None, target);
        bar.enable_steady_tick(Duration::from_millis(200));
        Progress { bar }
    }

    pub fn hidden() -> Progress {
        Progress::new(false)
    }

    /// Starts a phase of `total` units (points); shows name, rate and ETA.
    pub fn phase(&self, name: &str, total: u64) {
        let style = ProgressStyle::with_template(
            "{prefix:>11.bold} [{elapsed_precise}] {wide_bar:.cyan/blue} {human_pos}/{human_len} pts  {per_sec}  ETA {eta}",
        )
        .expect("valid template")
        .progress_chars("=> ");
        self.bar.set_style(style);
        self.bar.set_prefix(name.to_string());
        self.bar.set_length(total);
        self.bar.set_position(0);
        self.bar.reset_eta();
        self.bar.reset_elapsed();
    }

    pub fn inc(&self, n: u64) {
        self.bar.inc(n);
    }

    /// Sets the units done so far (for work that reports running totals).
    pub fn set(&self, done: u64) {
        self.bar.set_position(done);
    }

    /// Clears the bar and prints a line above where it was.
    pub fn println(&self, line: &str) {
        self.bar.println(line);
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// A measured value as a user would write it: plain for everyday
/// magnitudes (`0.001`, `637012.25`), scientific beyond them (`1e-300`,
/// `6.4e307`), never a 300-digit string.
pub fn number(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() || (1e-6..1e15).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// `1234567` → `1,234,567`.
pub fn count(n: u64) -> String {
    HumanCount(n).to_string()
}

#[cfg(test)]
mod tests {
    #[test]
    fn numbers_stay_short() {
        assert_eq!(super::number(0.001), "0.001");
        assert_eq!(super::number(637012.25), "637012.25");
        assert_eq!(super::number(1e-300), "1e-300");
        assert_eq!(super::number(1e300), "1e300");
        assert_eq!(super::number(f64::NAN), "NaN");
    }
}
