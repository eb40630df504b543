//! The run's stop signal: Ctrl-C, SIGTERM or SIGHUP asks a run to write a checkpoint at the
//! end of its step and stop. A step that has not ended [`grace`] after the request is
//! abandoned: every relaxation still to start refuses with
//! [`crate::stress::StressError::Interrupted`], so the run ends within seconds with its last
//! checkpoint and a summary, however long its steps are.
//!
//! Below every other module: the stress service asks it, the run loop and the CLI set it.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// How long a step may go on after a stop was asked for before it is abandoned, unless
/// [`set_grace`] says otherwise (batch schedulers send SIGKILL some 30 s after SIGTERM; a
/// checkpoint must still fit after it).
pub const GRACE: Duration = Duration::from_secs(5);

/// The grace in force, in milliseconds.
static GRACE_MS: AtomicU64 = AtomicU64::new(GRACE.as_millis() as u64);

/// Sets the grace (a run's `MSTZ_STOP_GRACE_S`).
pub fn set_grace(grace: Duration) {
    GRACE_MS.store(grace.as_millis() as u64, Ordering::Relaxed);
}

/// The grace in force.
pub fn grace() -> Duration {
    Duration::from_millis(GRACE_MS.load(Ordering::Relaxed))
}

/// Milliseconds after [`epoch`] at which the stop was asked for, plus one (0: not asked).
static REQUESTED_AT: AtomicU64 = AtomicU64::new(0);

fn epoch() -> Instant {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    *EPOCH.get_or_init(Instant::now)
}

/// Asks a running scene to checkpoint and stop (safe to call from a signal handler thread).
/// A second request keeps the time of the first.
pub fn request_stop() {
    let at = epoch().elapsed().as_millis() as u64 + 1;
    let _ = REQUESTED_AT.compare_exchange(0, at, Ordering::SeqCst, Ordering::SeqCst);
}

/// Forgets a stop asked for: a process that runs several scenes one after another (the
/// Python module) clears it before each.
pub fn clear_stop() {
    REQUESTED_AT.store(0, Ordering::SeqCst);
}

/// Whether a stop was asked for.
pub fn stop_requested() -> bool {
    REQUESTED_AT.load(Ordering::SeqCst) != 0
}

/// Whether the step in progress should be abandoned: a stop was asked for more than
/// [`grace`] ago.
pub fn abandon_step() -> bool {
    // (asked once a relaxation: no clock read while no stop was asked for)
    match REQUESTED_AT.load(Ordering::Relaxed) {
        0 => false,
        requested => past_grace(requested, epoch().elapsed(), grace()),
    }
}

/// Whether a request recorded as `requested` (see [`REQUESTED_AT`]) is `grace` old at `now`.
fn past_grace(requested: u64, now: Duration, grace: Duration) -> bool {
    requested != 0 && now >= Duration::from_millis(requested - 1) + grace
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_is_abandoned_only_after_the_grace() {
        let s = Duration::from_secs;
        let g = GRACE;
        assert!(!past_grace(0, s(1000), g), "no request, no abandon");
        assert!(!past_grace(1, s(0), g));
        assert!(!past_grace(1001, s(1) + g - Duration::from_millis(1), g));
        assert!(past_grace(1001, s(1) + g, g));
        assert!(past_grace(1001, s(60), g));
        assert!(past_grace(1001, s(1), Duration::ZERO), "no grace: at once");
    }
}
