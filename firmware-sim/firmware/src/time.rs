//! The firmware's clock: [`Instant`] and [`Duration`] in whole microseconds (`u64`), the one time
//! type of the controller, the firmware node, the flash receiver and sender, and the simulated
//! drives.
//!
//! Integer on purpose: a Cortex-M4F has no double precision (f64 is software there), and f32
//! seconds stop resolving a 1 ms cycle after about 4.6 hours. A `u64` of microseconds resolves
//! the cycle for 584,000 years. The operators and the `saturating_*` methods saturate (at the
//! epoch, at zero, at the largest value) instead of wrapping or panicking; the `checked_*`
//! methods say when a result is not representable. Only a duration becomes a float, and only
//! where a rate needs one ([`Duration::as_secs_f32`]).
//!
//! An edge (a timer interrupt, a Linux program's monotonic clock) converts its clock into an
//! [`Instant`] once, with [`Instant::from_micros`]; everything inside takes that.

use core::ops::{Add, Sub};

/// `checked_add`, `checked_sub`, `saturating_add` and `saturating_sub` of a [`Duration`] on the
/// `u64` microseconds of the type it is expanded in ([`Instant`] or [`Duration`]).
macro_rules! span_arithmetic {
    ($max:literal, $below:literal, $floor:literal) => {
        #[doc = concat!("`self + d`, or `None` beyond ", $max, ".")]
        pub const fn checked_add(self, d: Duration) -> Option<Self> {
            match self.0.checked_add(d.0) {
                Some(t) => Some(Self(t)),
                None => None,
            }
        }

        #[doc = concat!("`self − d`, or `None` ", $below, ".")]
        pub const fn checked_sub(self, d: Duration) -> Option<Self> {
            match self.0.checked_sub(d.0) {
                Some(t) => Some(Self(t)),
                None => None,
            }
        }

        #[doc = concat!("`self + d`, at most ", $max, " (what `+` does).")]
        pub const fn saturating_add(self, d: Duration) -> Self {
            Self(self.0.saturating_add(d.0))
        }

        #[doc = concat!("`self − d`, at least ", $floor, " (what `-` does).")]
        pub const fn saturating_sub(self, d: Duration) -> Self {
            Self(self.0.saturating_sub(d.0))
        }
    };
}

/// A point on the caller's monotonic clock (µs since an epoch the caller chooses).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Instant(u64);

/// A span of time (µs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Duration(u64);

impl Instant {
    /// The epoch.
    pub const ZERO: Self = Self(0);
    /// The last representable instant (`u64::MAX` µs after the epoch).
    pub const MAX: Self = Self(u64::MAX);

    /// `us` microseconds after the epoch.
    pub const fn from_micros(us: u64) -> Self {
        Self(us)
    }

    /// `ms` milliseconds after the epoch (saturating).
    pub const fn from_millis(ms: u64) -> Self {
        Self(ms.saturating_mul(1000))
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

    span_arithmetic!("[`Instant::MAX`]", "before the epoch", "the epoch");
}

impl Duration {
    /// No time.
    pub const ZERO: Self = Self(0);
    /// The longest representable span (`u64::MAX` µs).
    pub const MAX: Self = Self(u64::MAX);

    /// `us` microseconds.
    pub const fn from_micros(us: u64) -> Self {
        Self(us)
    }

    /// `ms` milliseconds (saturating).
    pub const fn from_millis(ms: u64) -> Self {
        Self(ms.saturating_mul(1000))
    }

    /// `s` seconds (saturating).
    pub const fn from_secs(s: u64) -> Self {
        Self(s.saturating_mul(1_000_000))
    }

    /// Microseconds.
    pub const fn as_micros(self) -> u64 {
        self.0
    }

    /// Whole milliseconds.
    pub const fn as_millis(self) -> u64 {
        self.0 / 1000
    }

    /// Whole seconds.
    pub const fn as_secs(self) -> u64 {
        self.0 / 1_000_000
    }

    /// True for [`Duration::ZERO`].
    pub const fn is_zero(self) -> bool {
        self.0 == 0
    }

    span_arithmetic!("[`Duration::MAX`]", "if `d` is longer", "zero");

    /// `self · n`, at most [`Duration::MAX`].
    pub const fn saturating_mul(self, n: u64) -> Self {
        Self(self.0.saturating_mul(n))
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
    /// Saturating ([`Instant::saturating_add`]).
    fn add(self, d: Duration) -> Instant {
        self.saturating_add(d)
    }
}

impl Sub<Duration> for Instant {
    type Output = Instant;
    /// Saturating at the epoch ([`Instant::saturating_sub`]).
    fn sub(self, d: Duration) -> Instant {
        self.saturating_sub(d)
    }
}

impl Add for Duration {
    type Output = Duration;
    /// Saturating ([`Duration::saturating_add`]).
    fn add(self, d: Duration) -> Duration {
        self.saturating_add(d)
    }
}

impl Sub for Duration {
    type Output = Duration;
    /// Saturating at zero ([`Duration::saturating_sub`]).
    fn sub(self, d: Duration) -> Duration {
        self.saturating_sub(d)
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

    #[test]
    fn constructors_convert_and_saturate() {
        assert_eq!(Instant::from_millis(1_234).as_micros(), 1_234_000);
        assert_eq!(Instant::from_millis(u64::MAX / 1000).as_micros(), u64::MAX / 1000 * 1000);
        assert_eq!(Instant::from_millis(u64::MAX / 1000 + 1), Instant::MAX);
        assert_eq!(Duration::from_secs(3), Duration::from_millis(3_000));
        assert_eq!(Duration::from_secs(3).as_micros(), 3_000_000);
        assert_eq!(Duration::from_secs(u64::MAX / 1_000_000).as_secs(), u64::MAX / 1_000_000);
        assert_eq!(Duration::from_secs(u64::MAX / 1_000_000 + 1), Duration::MAX);
        assert_eq!(Duration::from_micros(2_999_999).as_secs(), 2);
        assert_eq!(Duration::from_micros(2_999).as_millis(), 2);
        assert!(Duration::ZERO.is_zero());
        assert!(!Duration::from_micros(1).is_zero());
        // Usable in constants.
        const T: Duration = Duration::from_secs(1).saturating_add(Duration::from_millis(5));
        assert_eq!(T.as_micros(), 1_005_000);
    }

    #[test]
    fn checked_ops_refuse_what_does_not_fit() {
        let one = Duration::from_micros(1);
        assert_eq!(Instant::from_micros(5).checked_add(Duration::from_micros(7)), Some(Instant::from_micros(12)));
        assert_eq!(Instant::MAX.checked_add(Duration::ZERO), Some(Instant::MAX));
        assert_eq!(Instant::MAX.checked_add(one), None);
        assert_eq!(Instant::from_micros(u64::MAX - 1).checked_add(Duration::MAX), None);
        assert_eq!(Instant::from_micros(5).checked_sub(Duration::from_micros(5)), Some(Instant::ZERO));
        assert_eq!(Instant::from_micros(5).checked_sub(Duration::from_micros(6)), None);
        assert_eq!(Instant::ZERO.checked_sub(Duration::MAX), None);
        assert_eq!(Duration::from_micros(5).checked_add(Duration::from_micros(7)), Some(Duration::from_micros(12)));
        assert_eq!(Duration::MAX.checked_add(one), None);
        assert_eq!(Duration::from_micros(7).checked_sub(Duration::from_micros(7)), Some(Duration::ZERO));
        assert_eq!(Duration::from_micros(7).checked_sub(Duration::from_micros(8)), None);
    }

    #[test]
    fn saturating_ops_stop_at_the_ends() {
        let one = Duration::from_micros(1);
        assert_eq!(Instant::MAX.saturating_add(one), Instant::MAX);
        assert_eq!(Instant::from_micros(u64::MAX - 1).saturating_add(Duration::MAX), Instant::MAX);
        assert_eq!(Instant::from_micros(3).saturating_add(one), Instant::from_micros(4));
        assert_eq!(Instant::ZERO.saturating_sub(one), Instant::ZERO);
        assert_eq!(Instant::from_micros(3).saturating_sub(Duration::MAX), Instant::ZERO);
        assert_eq!(Instant::from_micros(3).saturating_sub(one), Instant::from_micros(2));
        // The operators are the saturating methods.
        assert_eq!(Instant::MAX + Duration::MAX, Instant::MAX);
        assert_eq!(Instant::ZERO - Duration::MAX, Instant::ZERO);
        assert_eq!(Duration::MAX + one, Duration::MAX);
        assert_eq!(Duration::ZERO - one, Duration::ZERO);
        assert_eq!(Duration::MAX.saturating_add(Duration::MAX), Duration::MAX);
        assert_eq!(Duration::from_micros(9).saturating_sub(Duration::from_micros(4)), Duration::from_micros(5));
        assert_eq!(Duration::from_millis(3).saturating_mul(4), Duration::from_millis(12));
        assert_eq!(Duration::from_secs(1).saturating_mul(u64::MAX), Duration::MAX);
        assert_eq!(Duration::MAX.saturating_mul(0), Duration::ZERO);
        assert_eq!(Instant::ZERO.saturating_duration_since(Instant::MAX), Duration::ZERO);
        assert_eq!(Instant::MAX.saturating_duration_since(Instant::ZERO), Duration::MAX);
    }

    #[test]
    fn instants_and_durations_order_by_time() {
        let (a, b) = (Instant::from_micros(999), Instant::from_millis(1));
        assert!(a < b);
        assert_eq!((a.max(b), a.min(b)), (b, a));
        assert!(Instant::ZERO < a && b < Instant::MAX);
        let (d, e) = (Duration::from_micros(999), Duration::from_millis(1));
        assert!(d < e);
        assert_eq!((d.max(e), d.min(e)), (e, d));
        assert!(Duration::ZERO < d && e < Duration::MAX);
        assert!(Duration::from_secs(1) > Duration::from_millis(999));
    }
}
