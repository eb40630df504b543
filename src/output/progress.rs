//! A run's progress: an indicatif bar on a terminal, a plain line a minute without one (batch
//! jobs, logs), and messages above either.

use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::summary::Phases;

/// The progress of a run's steps.
pub struct Progress {
    bar: ProgressBar,
    /// Print plain lines (the bar hides itself because stderr is not a terminal).
    lines: bool,
    /// This process says warnings (rank 0), also with the bar hidden (`--quiet`).
    speaks: bool,
    last_line: Instant,
}

impl Progress {
    /// A bar for about `estimate` steps, drawn when `shown`; warnings said when `speaks`.
    pub fn new(shown: bool, speaks: bool, estimate: u64) -> Self {
        let bar = if shown {
            let pb = ProgressBar::with_draw_target(Some(estimate), ProgressDrawTarget::stderr());
            pb.set_style(
                ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] {pos}/{len} steps (estimated), ETA {eta} | {msg}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            pb
        } else {
            ProgressBar::hidden()
        };
        Self {
            bar,
            lines: shown && !std::io::IsTerminal::is_terminal(&std::io::stderr()),
            speaks,
            last_line: Instant::now(),
        }
    }

    /// A message above the bar, or on its own line when the bar is hidden.
    pub fn say(&self, message: String) {
        if self.lines {
            eprintln!("{message}");
        } else {
            self.bar.println(message);
        }
    }

    /// A warning: above the bar, or on stderr when the bar is hidden (also with `--quiet`).
    pub fn warn(&self, message: String) {
        if self.bar.is_hidden() && self.speaks {
            eprintln!("{message}");
        } else {
            self.say(message);
        }
    }

    /// Puts the bar at `step` (a resumed run starts there).
    pub fn set_position(&self, step: usize) {
        self.bar.set_position(step as u64);
    }

    /// After step `step`: the pace, the relaxation's share of the time, strain and stress.
    pub fn tick(&mut self, step: usize, phases: &Phases, strain: f64, stress_mpa: f64) {
        let elapsed = phases.relaxation + phases.finite_elements + phases.output;
        let share = if elapsed > 0.0 {
            100.0 * phases.relaxation / elapsed
        } else {
            0.0
        };
        self.bar.set_position(step as u64);
        if step >= self.bar.length().unwrap_or(0) as usize {
            self.bar.set_length(step as u64 + 1);
        }
        let message = format!(
            "{:.2} steps/s, relaxation {share:.0}% | strain {strain:.4}, stress {stress_mpa:.1} MPa",
            step as f64 / elapsed.max(1e-9),
        );
        if self.lines && self.last_line.elapsed().as_secs_f64() >= 60.0 {
            self.last_line = Instant::now();
            eprintln!(
                "step {step} of ~{}: {message}",
                self.bar.length().unwrap_or(0)
            );
        }
        self.bar.set_message(message);
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
