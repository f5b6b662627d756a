//! Pacing: the one `sleep_until` of rcmot, and the check that refuses absurd jumps of time.
//!
//! [`sleep_until`] sleeps in steps no longer than the process's next telemetry deadline (at
//! most [`crate::process::MAX_WAIT`]), publishing telemetry between the steps, so a process
//! waiting for a frame far in the future still heartbeats, and it returns early on
//! SIGINT/SIGTERM. [`sleep_until_ns`] is the plain blocking variant for library code without a
//! node (a source paced by itself outside a process).
//!
//! [`Pacer`] remembers the due time of the previous frame and refuses a frame due more than
//! `max_gap_ns` after it (a camera CSV row with `t_ns = 1e18` would otherwise make the source
//! sleep for 30 years):
//!
//! ```
//! use rcmot_ipc::runtime::{Due, Pacer};
//! let mut p = Pacer::new(10_000_000_000); // 10 s
//! assert_eq!(p.check(1_000, 500), Due::At(1_000));
//! assert_eq!(p.check(0, 2_000), Due::Now);
//! assert!(matches!(p.check(1_000_000_000_000_000_000, 3_000), Due::TooFar { .. }));
//! // A refused frame does not move the reference.
//! assert_eq!(p.check(40_000_000, 3_000), Due::At(40_000_000));
//! ```

use std::time::Duration;

use shm_types::monotonic_ns;

use crate::process::ProcessContext;

/// Default of [`Pacer`]'s largest accepted step between consecutive frames: 10 s.
pub const DEFAULT_MAX_GAP_MS: u64 = 10_000;

/// Outcome of [`sleep_until`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slept {
    /// The time was reached.
    Due,
    /// A termination request (SIGINT/SIGTERM, `--max-frames`) ended the sleep early.
    Shutdown,
}

/// Sleeps until monotonic time `t_ns` (absolute, so repeated sleeps do not drift), in steps no
/// longer than the next telemetry deadline, sending telemetry when it is due (the heartbeat
/// keeps flowing) and returning [`Slept::Shutdown`] as soon as termination is requested.
pub fn sleep_until(ctx: &mut ProcessContext, t_ns: u64) -> Slept {
    loop {
        if !ctx.running() {
            return Slept::Shutdown;
        }
        let now = monotonic_ns();
        if now >= t_ns {
            return Slept::Due;
        }
        let step = (t_ns - now).min(ctx.wait_timeout().as_nanos() as u64);
        std::thread::sleep(Duration::from_nanos(step));
    }
}

/// Sleeps until monotonic time `t_ns`, uninterruptibly (library sources paced by themselves,
/// tools without a node). Processes use [`sleep_until`].
pub fn sleep_until_ns(t_ns: u64) {
    loop {
        let now = monotonic_ns();
        if now >= t_ns {
            return;
        }
        std::thread::sleep(Duration::from_nanos((t_ns - now).min(50_000_000)));
    }
}

/// What [`Pacer::check`] decided about a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Due {
    /// Publish at once (not paced, or already due).
    Now,
    /// Publish at this monotonic time.
    At(u64),
    /// Refused: due `gap_ns` after the previous frame's due time, more than the maximum.
    TooFar {
        /// The step from the previous frame's due time.
        gap_ns: u64,
    },
}

/// Checks each frame's due time against the previous one (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pacer {
    max_gap_ns: u64,
    last_due_ns: Option<u64>,
}

impl Pacer {
    /// A pacer that refuses frames due more than `max_gap_ns` after the previous one (0 = no
    /// limit).
    pub const fn new(max_gap_ns: u64) -> Self {
        Self {
            max_gap_ns,
            last_due_ns: None,
        }
    }

    /// Decides about a frame due at `due_ns` (0 = not paced) when the clock reads `now_ns`.
    /// The first frame is never refused (there is no previous one; a far one is waited for with
    /// the heartbeat flowing). An accepted frame becomes the reference of the next one.
    pub fn check(&mut self, due_ns: u64, now_ns: u64) -> Due {
        if due_ns == 0 {
            self.last_due_ns = Some(now_ns);
            return Due::Now;
        }
        if let Some(last) = self.last_due_ns {
            let gap_ns = due_ns.saturating_sub(last.max(now_ns));
            if self.max_gap_ns > 0 && gap_ns > self.max_gap_ns {
                return Due::TooFar { gap_ns };
            }
        }
        self.last_due_ns = Some(due_ns);
        if due_ns <= now_ns {
            Due::Now
        } else {
            Due::At(due_ns)
        }
    }

    /// The largest accepted gap, ns (0 = none).
    pub fn max_gap_ns(&self) -> u64 {
        self.max_gap_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_measured_from_the_previous_due_time_or_now() {
        let mut p = Pacer::new(1_000);
        // First frame far away: accepted (nothing to compare with).
        assert_eq!(p.check(1_000_000, 0), Due::At(1_000_000));
        assert_eq!(p.check(1_000_900, 0), Due::At(1_000_900));
        assert_eq!(
            p.check(1_002_000, 0),
            Due::TooFar { gap_ns: 1_100 },
            "1 100 ns after the previous frame"
        );
        // After a long stall of the source, `now` is the reference: a frame due 500 ns from
        // now is fine even though it is far after the previous due time.
        assert_eq!(p.check(5_000_500, 5_000_000), Due::At(5_000_500));
        // Overdue frames are published at once.
        assert_eq!(p.check(5_000_600, 6_000_000), Due::Now);
        // No limit.
        let mut free = Pacer::new(0);
        free.check(1, 0);
        assert_eq!(free.check(u64::MAX, 0), Due::At(u64::MAX));
    }

    #[test]
    fn plain_sleep_returns_for_past_times() {
        sleep_until_ns(0);
        let t = monotonic_ns() + 1_000_000;
        sleep_until_ns(t);
        assert!(monotonic_ns() >= t);
    }
}
