//! Where a deadline's time comes from: a [`Clock`], injectable so that a test can drive a
//! search's deadline with a clock of its own instead of the machine's.

use std::fmt;
use std::time::{Duration, Instant};

/// A monotone source of time for [`PomcpowOptions::deadline`](super::PomcpowOptions::deadline):
/// the time since an origin of the clock's choosing. The search reads it once when it starts
/// and once before every iteration after the first `|U|`.
///
/// ```
/// use std::time::Duration;
/// use nmpc_tree::pomcpow::{Clock, WallClock};
/// let clock = WallClock::new();
/// let (a, b) = (clock.now(), clock.now());
/// assert!(b >= a && b - a < Duration::from_secs(60));
/// ```
pub trait Clock: Send + Sync {
    /// The time elapsed since the clock's origin.
    fn now(&self) -> Duration;
}

/// The machine's monotone wall clock ([`Instant`]), the default of
/// [`PomcpowPlanner`](super::PomcpowPlanner).
#[derive(Clone, Copy)]
pub struct WallClock {
    origin: Instant,
}

impl WallClock {
    /// A wall clock whose origin is now.
    pub fn new() -> Self {
        WallClock { origin: Instant::now() }
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl fmt::Debug for WallClock {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("WallClock")
    }
}

impl Clock for WallClock {
    fn now(&self) -> Duration {
        self.origin.elapsed()
    }
}
