//! The firmware's clock: [`Instant`] and [`Duration`] in whole microseconds (`u64`).
//!
//! Integer on purpose: a Cortex-M4F has no double precision (f64 is software there), and f32
//! seconds stop resolving a 1 ms cycle after about 4.6 hours. A `u64` of microseconds resolves
//! the cycle for 584,000 years. Arithmetic saturates instead of wrapping or panicking. Only a
//! duration becomes a float, and only where a rate needs one ([`Duration::as_secs_f32`]).

use core::ops::{Add, Sub};

/// A point on the caller's monotonic clock (µs since an epoch the caller chooses).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Instant(u64);

/// A span of time (µs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Duration(u64);

impl Instant {
    /// The epoch.
    pub const ZERO: Self = Self(0);

    /// `us` microseconds after the epoch.
    pub const fn from_micros(us: u64) -> Self {
        Self(us)
    }

    /// Microseconds since the epoch.
    pub const fn as_micros(self) -> u64 {
        self.0
    }

    /// Whole milliseconds since the epoch.
    pub const fn as_millis(self) -> u64 {
        self.0 / 1000
    }

    /// `self − earlier`, or zero if `earlier` is later.
    pub const fn saturating_duration_since(self, earlier: Self) -> Duration {
        Duration(self.0.saturating_sub(earlier.0))
    }

    /// `self − earlier`, or `None` if `earlier` is later.
    pub const fn checked_duration_since(self, earlier: Self) -> Option<Duration> {
        match self.0.checked_sub(earlier.0) {
            Some(d) => Some(Duration(d)),
            None => None,
        }
    }
}

impl Duration {
    /// No time.
    pub const ZERO: Self = Self(0);

    /// `us` microseconds.
    pub const fn from_micros(us: u64) -> Self {
        Self(us)
    }

    /// `ms` milliseconds (saturating).
    pub const fn from_millis(ms: u64) -> Self {
        Self(ms.saturating_mul(1000))
    }

    /// Microseconds.
    pub const fn as_micros(self) -> u64 {
        self.0
    }

    /// Whole milliseconds.
    pub const fn as_millis(self) -> u64 {
        self.0 / 1000
    }

    /// Seconds in f32 (exact up to 2²⁴ µs, about 16.8 s; relative error below 6e−8 beyond).
    pub fn as_secs_f32(self) -> f32 {
        // u32 → f32 is one instruction on the target; u64 → f32 a library call.
        match u32::try_from(self.0) {
            Ok(us) => us as f32 * 1e-6,
            Err(_) => self.0 as f32 * 1e-6,
        }
    }
}

impl Add<Duration> for Instant {
    type Output = Instant;
    /// Saturating.
    fn add(self, d: Duration) -> Instant {
        Instant(self.0.saturating_add(d.0))
    }
}

impl Sub<Duration> for Instant {
    type Output = Instant;
    /// Saturating at the epoch.
    fn sub(self, d: Duration) -> Instant {
        Instant(self.0.saturating_sub(d.0))
    }
}

impl Add for Duration {
    type Output = Duration;
    /// Saturating.
    fn add(self, d: Duration) -> Duration {
        Duration(self.0.saturating_add(d.0))
    }
}

impl Sub for Duration {
    type Output = Duration;
    /// Saturating at zero.
    fn sub(self, d: Duration) -> Duration {
        Duration(self.0.saturating_sub(d.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arithmetic_saturates_and_converts() {
        let t = Instant::from_micros(1_500);
        assert_eq!((t + Duration::from_millis(2)).as_micros(), 3_500);
        assert_eq!(t.as_millis(), 1);
        assert_eq!(Instant::from_micros(u64::MAX) + Duration::from_micros(1), Instant::from_micros(u64::MAX));
        assert_eq!(t - Duration::from_millis(5), Instant::ZERO);
        assert_eq!(t.saturating_duration_since(Instant::from_micros(2_000)), Duration::ZERO);
        assert_eq!(t.checked_duration_since(Instant::from_micros(2_000)), None);
        assert_eq!(t.checked_duration_since(Instant::from_micros(500)), Some(Duration::from_millis(1)));
        assert_eq!(Duration::from_micros(1_000).as_secs_f32(), 1e-3);
        // A year of microseconds is beyond u32: the library conversion, still within 1e-7.
        let year = Duration::from_micros(31_557_600_000_000).as_secs_f32();
        assert!((year - 31_557_600.0).abs() / 31_557_600.0 < 1e-7);
        assert_eq!(Duration::from_millis(u64::MAX).as_micros(), u64::MAX);
        assert_eq!(Duration::from_millis(3) - Duration::from_millis(5), Duration::ZERO);
    }
}
