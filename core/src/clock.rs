//! Host time. Every timestamp in AVI-HT is host CLOCK_MONOTONIC in ns (`docs/timing.md`):
//! device clocks are mapped onto it at the driver edge, recordings store it, poses carry it.
//!
//! Code that *decides* on time (how long a frame waits for its partner, when a pose is
//! published) takes a [`Clock`] so that tests and replays control it; code that only *measures*
//! a stage's duration calls [`monotonic_ns`] directly.
//!
//! ```
//! use avi_ht_core::clock::{Clock, ManualClock};
//! let clock = ManualClock::new(1_000);
//! clock.advance_ns(500);
//! assert_eq!(clock.now_ns(), 1_500);
//! ```

use std::sync::atomic::{AtomicU64, Ordering};

/// Host CLOCK_MONOTONIC now, ns.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes the timespec we pass; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// A host time moved by a signed offset, clamped to the clock's range (a replay moves recorded
/// times onto its own clock this way: a recording's times are outside input, and a corrupt one
/// must not wrap).
pub fn shifted_ns(t_ns: u64, by_ns: i64) -> u64 {
    (t_ns as i128 + by_ns as i128).clamp(0, u64::MAX as i128) as u64
}

/// A source of host time in ns, on CLOCK_MONOTONIC's scale.
pub trait Clock: Send + Sync {
    fn now_ns(&self) -> u64;

    /// Returns at `t_ns` or later (at once when it has passed).
    fn sleep_until_ns(&self, t_ns: u64);
}

/// The real clock: CLOCK_MONOTONIC.
#[derive(Debug, Clone, Copy, Default)]
pub struct HostClock;

impl Clock for HostClock {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }

    fn sleep_until_ns(&self, t_ns: u64) {
        let now = monotonic_ns();
        if t_ns > now {
            std::thread::sleep(std::time::Duration::from_nanos(t_ns - now));
        }
    }
}

/// A clock that moves only when told to (tests, simulated time): sleeping moves it to the
/// wake-up time at once, so a paced replay runs flat out with exact timestamps.
#[derive(Debug, Default)]
pub struct ManualClock {
    now_ns: AtomicU64,
}

impl ManualClock {
    pub fn new(now_ns: u64) -> Self {
        ManualClock { now_ns: AtomicU64::new(now_ns) }
    }

    pub fn set_ns(&self, now_ns: u64) {
        self.now_ns.store(now_ns, Ordering::Release);
    }

    pub fn advance_ns(&self, by_ns: u64) {
        self.now_ns.fetch_add(by_ns, Ordering::AcqRel);
    }
}

impl Clock for ManualClock {
    fn now_ns(&self) -> u64 {
        self.now_ns.load(Ordering::Acquire)
    }

    fn sleep_until_ns(&self, t_ns: u64) {
        self.now_ns.fetch_max(t_ns, Ordering::AcqRel);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shifted_time_clamps_instead_of_wrapping() {
        assert_eq!(shifted_ns(1_000, 500), 1_500);
        assert_eq!(shifted_ns(1_000, -5_000), 0);
        assert_eq!(shifted_ns(u64::MAX, i64::MAX), u64::MAX);
        assert_eq!(shifted_ns(u64::MAX - 3, 2), u64::MAX - 1);
        assert_eq!(shifted_ns(0, i64::MIN), 0);
    }

    #[test]
    fn host_clock_never_goes_back() {
        let clock = HostClock;
        let a = clock.now_ns();
        let b = clock.now_ns();
        assert!(a > 0 && b >= a);
    }

    #[test]
    fn manual_clock_moves_only_when_told() {
        let clock = ManualClock::new(7);
        assert_eq!(clock.now_ns(), 7);
        clock.advance_ns(3);
        assert_eq!(clock.now_ns(), 10);
        clock.sleep_until_ns(25);
        assert_eq!(clock.now_ns(), 25);
        // Waking up in the past does not turn the clock back.
        clock.sleep_until_ns(5);
        assert_eq!(clock.now_ns(), 25);
        clock.set_ns(2);
        assert_eq!(clock.now_ns(), 2);
    }

    #[test]
    fn host_clock_sleeps_until_the_time() {
        let clock = HostClock;
        let until = clock.now_ns() + 2_000_000;
        clock.sleep_until_ns(until);
        assert!(clock.now_ns() >= until);
        // A time in the past returns at once.
        clock.sleep_until_ns(0);
    }
}
