//! Robot parameters: the arm's DH table, where the arm sits on the base, and the joint limits.
//!
//! Plain data with public fields and documented defaults ([`RobotParams::lwr4_omnirob`]). Every
//! function that uses a [`RobotParams`] checks it first ([`RobotParams::validate`]), so a
//! hand-edited table gives an error, not a wrong motion.

use nalgebra::{RealField, Vector3};

use super::{real, JointVector, ARM_DOF, DOF};

/// One row of a standard Denavit–Hartenberg table: `Rz(θ) · Tz(d) · Tx(a) · Rx(α)` with
/// `θ = q + theta_offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhLink<T> {
    /// Link length `a` (m).
    pub a: T,
    /// Link twist `α` (rad).
    pub alpha: T,
    /// Link offset `d` (m).
    pub d: T,
    /// Added to the joint angle: `θ = q + theta_offset` (rad).
    pub theta_offset: T,
}

/// Position, velocity and acceleration limits of the 10 joints, in the order of `q`.
///
/// Units: m, m/s, m/s² for base x and y; rad, rad/s, rad/s² for base yaw and a1..a7.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits<T> {
    /// Lower position limit (ignored where `position_limited` is false).
    pub lower: JointVector<T>,
    /// Upper position limit (ignored where `position_limited` is false).
    pub upper: JointVector<T>,
    /// Whether the joint has position limits at all (base yaw is continuous).
    pub position_limited: [bool; DOF],
    /// Largest |q̇| per joint (> 0).
    pub velocity: JointVector<T>,
    /// Largest |q̈| per joint (> 0); used for the acceleration limit and the braking distance.
    pub acceleration: JointVector<T>,
    /// Largest planar speed of the base, `‖(ẋ, ẏ)‖` (m/s, > 0), on top of the per-axis limits.
    pub base_planar_speed: T,
}

/// Everything the kinematics and the IK need to know about the 10-DOF robot.
///
/// Chain: world → prismatic x → prismatic y → yaw (all world-frame axes) → fixed mount
/// (`mount_position`, then `Rz(mount_yaw)`) → 7 arm joints (standard DH) → flange.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotParams<T> {
    /// Standard DH table of the arm joints a1..a7.
    pub dh: [DhLink<T>; ARM_DOF],
    /// Arm base position in the base frame (m).
    pub mount_position: Vector3<T>,
    /// Arm base yaw about the base z axis (rad).
    pub mount_yaw: T,
    /// Joint limits.
    pub limits: JointLimits<T>,
}

/// What is wrong with a [`RobotParams`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ParamError {
    /// A DH entry or the mount is NaN or infinite.
    NonFiniteGeometry,
    /// Joint `.0` has `lower >= upper` or a non-finite position limit.
    BadPositionLimit(usize),
    /// Joint `.0` has a velocity limit that is not finite and > 0.
    BadVelocityLimit(usize),
    /// Joint `.0` has an acceleration limit that is not finite and > 0.
    BadAccelerationLimit(usize),
    /// The base planar speed limit is not finite and > 0.
    BadBaseSpeedLimit,
}

impl core::fmt::Display for ParamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFiniteGeometry => write!(f, "DH table or mount is not finite"),
            Self::BadPositionLimit(i) => write!(f, "joint {i}: bad position limit"),
            Self::BadVelocityLimit(i) => write!(f, "joint {i}: bad velocity limit"),
            Self::BadAccelerationLimit(i) => write!(f, "joint {i}: bad acceleration limit"),
            Self::BadBaseSpeedLimit => write!(f, "bad base planar speed limit"),
        }
    }
}

fn positive_finite<T: RealField + Copy>(v: T) -> bool {
    v.is_finite() && v > T::zero()
}

impl<T: RealField + Copy> RobotParams<T> {
    /// The KUKA LWR 4+ on the omniRob base, as in `design/system.md` and `mobile_lwr.urdf`.
    ///
    /// - DH (a_i = 0, θ_i = q_i): α = +π/2, −π/2, −π/2, +π/2, +π/2, −π/2, 0;
    ///   d = 0.3105, 0, 0.400, 0, 0.390, 0, 0.078 m.
    /// - Mount: (0.42, 0.18, 0.655) m, yaw −π/2 (an assumption taken from the Freiburg
    ///   omnirob_lbr description; change it for another robot).
    /// - Positions: base x, y ±100 m (the URDF's), yaw continuous; a1, a3, a5, a7 ±170°,
    ///   a2, a4, a6 ±120°.
    /// - Velocities (conservative): base 0.5 m/s per axis and 0.5 m/s planar speed, 0.5 rad/s
    ///   yaw; arm 1.92, 1.92, 1.96, 1.96, 3.14, 1.96, 1.96 rad/s.
    /// - Accelerations (chosen here, not from a datasheet): base 1.0 m/s² and 1.0 rad/s²;
    ///   a1..a4 5 rad/s², a5..a7 8 rad/s². The arm reaches its velocity limit in about 0.4 s
    ///   and stops from it within about 0.37 rad, a gentle profile for a reaching task.
    pub fn lwr4_omnirob() -> Self {
        let half_pi = core::f64::consts::FRAC_PI_2;
        let alpha = [half_pi, -half_pi, -half_pi, half_pi, half_pi, -half_pi, 0.0];
        let d = [0.3105, 0.0, 0.400, 0.0, 0.390, 0.0, 0.078];
        let dh = core::array::from_fn(|i| DhLink {
            a: T::zero(),
            alpha: real(alpha[i]),
            d: real(d[i]),
            theta_offset: T::zero(),
        });

        let deg = core::f64::consts::PI / 180.0;
        let limit = [
            100.0,
            100.0,
            0.0,
            170.0 * deg,
            120.0 * deg,
            170.0 * deg,
            120.0 * deg,
            170.0 * deg,
            120.0 * deg,
            170.0 * deg,
        ];
        // 3.14 rad/s is system.md's conservative a5 limit, not π.
        #[allow(clippy::approx_constant)]
        let velocity = [0.5, 0.5, 0.5, 1.92, 1.92, 1.96, 1.96, 3.14, 1.96, 1.96];
        let acceleration = [1.0, 1.0, 1.0, 5.0, 5.0, 5.0, 5.0, 8.0, 8.0, 8.0];
        let mut position_limited = [true; DOF];
        position_limited[2] = false;

        Self {
            dh,
            mount_position: Vector3::new(real(0.42), real(0.18), real(0.655)),
            mount_yaw: real(-half_pi),
            limits: JointLimits {
                lower: JointVector::from_fn(|i, _| real(-limit[i])),
                upper: JointVector::from_fn(|i, _| real(limit[i])),
                position_limited,
                velocity: JointVector::from_fn(|i, _| real(velocity[i])),
                acceleration: JointVector::from_fn(|i, _| real(acceleration[i])),
                base_planar_speed: real(0.5),
            },
        }
    }

    /// Checks that the geometry is finite and every limit is usable.
    pub fn validate(&self) -> Result<(), ParamError> {
        let geometry_finite = self
            .dh
            .iter()
            .all(|l| l.a.is_finite() && l.alpha.is_finite() && l.d.is_finite() && l.theta_offset.is_finite())
            && self.mount_position.as_slice().iter().all(|v| v.is_finite())
            && self.mount_yaw.is_finite();
        if !geometry_finite {
            return Err(ParamError::NonFiniteGeometry);
        }
        let l = &self.limits;
        for i in 0..DOF {
            if l.position_limited[i] && !(l.lower[i].is_finite() && l.upper[i].is_finite() && l.lower[i] < l.upper[i]) {
                return Err(ParamError::BadPositionLimit(i));
            }
            if !positive_finite(l.velocity[i]) {
                return Err(ParamError::BadVelocityLimit(i));
            }
            if !positive_finite(l.acceleration[i]) {
                return Err(ParamError::BadAccelerationLimit(i));
            }
        }
        if !positive_finite(l.base_planar_speed) {
            return Err(ParamError::BadBaseSpeedLimit);
        }
        Ok(())
    }

    /// The middle of each joint's position range (0 for joints without position limits).
    pub fn mid_range(&self) -> JointVector<T> {
        let l = &self.limits;
        let two = real::<T>(2.0);
        JointVector::from_fn(|i, _| if l.position_limited[i] { (l.lower[i] + l.upper[i]) / two } else { T::zero() })
    }
}

impl<T: RealField + Copy> Default for RobotParams<T> {
    /// [`RobotParams::lwr4_omnirob`].
    fn default() -> Self {
        Self::lwr4_omnirob()
    }
}
