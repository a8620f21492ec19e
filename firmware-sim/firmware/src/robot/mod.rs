//! The 10-DOF mobile manipulator: forward kinematics, Jacobian and velocity IK.
//!
//! - [`params`]: the robot description (DH table, mount, joint limits) with documented defaults.
//! - [`kinematics`]: flange pose and 6×10 geometric Jacobian in the world frame.
//! - [`error`]: the IK's error type.
//! - [`dls`]: weighted damped-least-squares solve with damping only near singularities.
//! - [`limits`]: velocity, braking-distance and acceleration bounds on a joint-velocity command.
//! - [`ik`]: the controller's velocity-IK step that puts these together.
//! - [`orientation`]: rotation error and the orientation-hold part of the task twist.
//! - [`trig`]: sin and cos of joint angles in single precision (no f64 on the target).
//! - [`fsqrt`]: square roots on the FPU (`vsqrt.f32`) on the target.
//!
//! Everything is generic over the scalar (`f32` on the target, `f64` in tests), uses fixed-size
//! nalgebra types only and takes time as an argument.

pub mod dls;
mod eigen;
pub mod error;
pub mod fsqrt;
pub mod ik;
pub mod kinematics;
pub mod limits;
pub mod orientation;
pub mod params;
pub mod trig;

use nalgebra::{RealField, SMatrix, SVector};

pub use dls::{DlsParams, DlsSolution};
pub use error::IkError;
pub use ik::{ik_step, ik_step_with_jacobian, stop_step, IkConfig, IkOutput, IkWork};
pub use kinematics::{forward_kinematics, jacobian, pose_and_jacobian, Pose};
pub use limits::AccelShaping;
pub use params::{DhLink, JointLimits, ParamError, RobotParams};

/// Number of joints: base x, base y, base yaw, a1..a7.
pub const DOF: usize = 10;
/// Number of arm joints (a1..a7).
pub const ARM_DOF: usize = 7;

/// A joint-space vector in the order of `q`.
pub type JointVector<T> = SVector<T, DOF>;
/// A twist `[vx, vy, vz, ωx, ωy, ωz]` in the world frame.
pub type Twist<T> = SVector<T, 6>;
/// The flange's geometric Jacobian (6 × 10).
pub type Jacobian<T> = SMatrix<T, 6, DOF>;

/// `v` converted to the scalar type.
pub(crate) fn real<T: RealField + Copy>(v: f64) -> T {
    nalgebra::convert(v)
}
