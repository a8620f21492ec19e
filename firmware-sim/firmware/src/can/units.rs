//! Fixed-point physical quantities as they travel on the wire.
//!
//! Each type wraps the raw little-endian integer of one signal and knows its scale: physical =
//! raw / `RAW_PER_UNIT` (the DBC factor is `1 / RAW_PER_UNIT`, offset 0). The most negative raw
//! value (`i16::MIN`, `i32::MIN`) is reserved as "not a value" and rejected by `from_raw` and the
//! parsers, so every range is symmetric and matches the DBC `[min|max]`.
//!
//! | type | raw | resolution | range | unit (revolute / prismatic) |
//! |---|---|---|---|---|
//! | [`CmdVelocity`] | i16 | 1e-4 | ±3.2767 | rad/s / m/s |
//! | [`Position`] | i32 | 1e-6 | ±2147.483647 | rad / m |
//! | [`FbVelocity`] | i16 | 2e-4 | ±6.5534 | rad/s / m/s |
//! | [`Effort`] | i16 | 0.02 | ±655.34 | N·m / N |
//! | [`PoseCoord`] | i32 | 1e-6 | ±2147.483647 | m |
//! | [`QuatComponent`] | i16 | 1/32767 ≈ 3.05e-5 | ±1 | – |
//!
//! Conversions from SI values round to the nearest step; `from_si` refuses values out of range
//! and NaN, `saturating_from_si` clamps (NaN becomes zero).

macro_rules! fixed_point {
    ($(#[$meta:meta])* $name:ident, $raw:ty, $per_unit:expr) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub struct $name($raw);

        impl $name {
            /// Raw steps per physical unit (the DBC factor is its inverse).
            pub const RAW_PER_UNIT: f64 = $per_unit;
            /// One raw step in physical units (the resolution).
            pub const RESOLUTION: f64 = 1.0 / $per_unit;
            /// Largest raw value.
            pub const MAX_RAW: $raw = <$raw>::MAX;
            /// Smallest raw value (the type's minimum is reserved).
            pub const MIN_RAW: $raw = -<$raw>::MAX;
            /// Largest physical value.
            pub const MAX: f64 = <$raw>::MAX as f64 / $per_unit;
            /// Zero.
            pub const ZERO: Self = Self(0);

            /// The value with this raw integer, `None` for the reserved minimum.
            #[must_use]
            pub const fn from_raw(raw: $raw) -> Option<Self> {
                if raw == <$raw>::MIN {
                    None
                } else {
                    Some(Self(raw))
                }
            }

            /// The raw integer on the wire.
            #[must_use]
            pub const fn raw(self) -> $raw {
                self.0
            }

            /// Nearest step to `v` (SI units); `None` if `v` is NaN or outside ±[`Self::MAX`].
            #[must_use]
            pub fn from_si(v: f64) -> Option<Self> {
                let r = libm::round(v * $per_unit);
                if r >= Self::MIN_RAW as f64 && r <= Self::MAX_RAW as f64 {
                    Some(Self(r as $raw))
                } else {
                    None
                }
            }

            /// Nearest step to `v`, clamped to the range; NaN gives zero.
            #[must_use]
            pub fn saturating_from_si(v: f64) -> Self {
                if v.is_nan() {
                    return Self::ZERO;
                }
                let r = libm::round(v * $per_unit);
                let r = if r > Self::MAX_RAW as f64 {
                    Self::MAX_RAW as f64
                } else if r < Self::MIN_RAW as f64 {
                    Self::MIN_RAW as f64
                } else {
                    r
                };
                Self(r as $raw)
            }

            /// The physical value (SI units).
            #[must_use]
            pub fn to_si(self) -> f64 {
                self.0 as f64 / $per_unit
            }

            /// The physical value as `f32`, in single precision (f64 is soft float on an M4F):
            /// within one f32 rounding of `to_si() as f32`.
            #[must_use]
            pub fn to_f32(self) -> f32 {
                self.0 as f32 / ($per_unit as f32)
            }

            /// Nearest step to `v` (SI units, f32), clamped to the range; NaN gives zero. In
            /// single precision (what the firmware's cycle uses: no f64 there): the step of
            /// [`Self::saturating_from_si`] except where `v × steps per unit` lies within one
            /// f32 rounding of a half step.
            #[must_use]
            pub fn saturating_from_f32(v: f32) -> Self {
                if v.is_nan() {
                    return Self::ZERO;
                }
                let r = libm::roundf(v * ($per_unit as f32));
                let max = Self::MAX_RAW as f32;
                let r = if r > max {
                    max
                } else if r < -max {
                    -max
                } else {
                    r
                };
                // `as` saturates; the reserved minimum is mapped onto the smallest valid value.
                Self((r as $raw).max(Self::MIN_RAW))
            }
        }
    };
}

fixed_point!(
    /// Commanded joint velocity: rad/s (revolute) or m/s (prismatic), 1e-4 per step, ±3.2767.
    /// Covers every joint limit of the robot (≤ 3.14 rad/s, ≤ 0.5 m/s).
    CmdVelocity, i16, 10_000.0
);
fixed_point!(
    /// Measured joint position: rad or m, 1e-6 per step, ±2147.48.
    Position, i32, 1_000_000.0
);
fixed_point!(
    /// Measured joint velocity: rad/s or m/s, 2e-4 per step, ±6.5534 (twice the command range,
    /// so an overspeed is still measurable).
    FbVelocity, i16, 5_000.0
);
fixed_point!(
    /// Measured joint effort: N·m (revolute) or N (prismatic), 0.02 per step, ±655.34 (the LWR 4+
    /// peaks at 176 N·m).
    Effort, i16, 50.0
);
fixed_point!(
    /// Object position coordinate in the world frame: m, 1e-6 per step, ±2147.48.
    PoseCoord, i32, 1_000_000.0
);
fixed_point!(
    /// Unit-quaternion component: 1/32767 per step, ±1 (1.0 is exactly representable).
    QuatComponent, i16, 32_767.0
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_and_ranges() {
        assert_eq!(CmdVelocity::from_si(1.5).unwrap().raw(), 15_000);
        assert_eq!(CmdVelocity::from_si(-0.00005).unwrap().raw(), -1); // round half away from zero
        assert_eq!(CmdVelocity::from_si(3.2767).unwrap().raw(), 32_767);
        assert!(CmdVelocity::from_si(3.27675).is_none());
        assert!(CmdVelocity::from_si(f64::NAN).is_none());
        assert_eq!(CmdVelocity::saturating_from_si(-100.0).raw(), -32_767);
        assert_eq!(CmdVelocity::saturating_from_si(f64::NAN).raw(), 0);
        assert!(CmdVelocity::from_raw(i16::MIN).is_none());
        assert_eq!(QuatComponent::from_si(1.0).unwrap().raw(), 32_767);
        assert_eq!(Position::from_si(-2.967_06).unwrap().raw(), -2_967_060);
        assert_eq!(Effort::from_si(176.0).unwrap().raw(), 8_800);
        assert!((FbVelocity::from_raw(5_000).unwrap().to_si() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn single_precision_conversions_agree_with_the_f64_ones() {
        assert_eq!(CmdVelocity::saturating_from_f32(1.5).raw(), 15_000);
        assert_eq!(CmdVelocity::saturating_from_f32(-100.0).raw(), -32_767);
        assert_eq!(CmdVelocity::saturating_from_f32(f32::INFINITY).raw(), 32_767);
        assert_eq!(CmdVelocity::saturating_from_f32(f32::NAN).raw(), 0);
        assert_eq!(Position::saturating_from_f32(-1e12).raw(), -i32::MAX);
        assert_eq!(Position::saturating_from_f32(1e12).raw(), i32::MAX);
        // Every f32 in a fine sweep over the command range: the same step as the f64 path, or
        // the neighbouring one where the product is within an f32 rounding of a half step.
        let mut differ = 0;
        for i in -400_000..=400_000 {
            let v = i as f32 * 8.3e-6;
            let (a, b) =
                (CmdVelocity::saturating_from_f32(v).raw(), CmdVelocity::saturating_from_si(f64::from(v)).raw());
            if a != b {
                assert_eq!((a - b).abs(), 1, "{v}");
                let frac = (f64::from(v) * CmdVelocity::RAW_PER_UNIT).abs().fract();
                assert!((frac - 0.5).abs() < 1e-3, "{v}: {a} vs {b}");
                differ += 1;
            }
        }
        assert!(differ < 800_001 / 100, "{differ} of 800,001 differ");
        // `to_f32` within one rounding of the correctly rounded value, over the position range.
        for raw in (-3_200_000..=3_200_000).step_by(997) {
            let p = Position::from_raw(raw).unwrap();
            let (a, b) = (p.to_f32(), p.to_si() as f32);
            assert!((a - b).abs() <= b.abs() * f32::EPSILON, "{raw}: {a} vs {b}");
        }
    }
}
