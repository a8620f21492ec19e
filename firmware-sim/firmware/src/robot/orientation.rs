//! Rotation error and the orientation-hold part of the task twist.
//!
//! The DS commands the flange position; the orientation is held by a proportional law on the
//! rotation error, `ω = k·log(R_d R_cᵀ)` (world frame, the frame of the Jacobian's angular
//! rows). To first order this turns the rotation toward `R_d` along the shortest path with rate
//! `k`.

use nalgebra::{RealField, Rotation3, UnitQuaternion, Vector3};

use super::{real, Twist};

/// The rotation vector `θ·axis` of `r`, with `θ ∈ [0, π]` (the logarithm map of SO(3)).
///
/// Computed through the unit quaternion, so it is accurate for every angle, including near 0
/// and near π (where the axis-from-skew-part formula loses precision).
pub fn log_map<T: RealField + Copy>(r: &Rotation3<T>) -> Vector3<T> {
    let quat = UnitQuaternion::from_rotation_matrix(r);
    let (mut w, mut v) = (quat.scalar(), quat.vector().into_owned());
    if w < T::zero() {
        w = -w;
        v = -v;
    }
    let n = v.norm();
    if n > T::zero() {
        v * (real::<T>(2.0) * n.atan2(w) / n)
    } else {
        Vector3::zeros()
    }
}

/// The rotation error `log(R_d R_cᵀ)` in the world frame: the rotation vector that turns
/// `current` into `desired`.
pub fn rotation_error<T: RealField + Copy>(desired: &Rotation3<T>, current: &Rotation3<T>) -> Vector3<T> {
    log_map(&(desired * current.inverse()))
}

/// Angular velocity `ω = gain · log(R_d R_cᵀ)` (rad/s, world frame) that holds `desired`.
pub fn orientation_hold<T: RealField + Copy>(desired: &Rotation3<T>, current: &Rotation3<T>, gain: T) -> Vector3<T> {
    rotation_error(desired, current) * gain
}

/// The task twist `[v; ω]` from a linear velocity and an angular velocity.
pub fn twist<T: RealField + Copy>(linear: &Vector3<T>, angular: &Vector3<T>) -> Twist<T> {
    Twist::new(linear.x, linear.y, linear.z, angular.x, angular.y, angular.z)
}

/// The task twist for "position follows the DS, orientation is held": `[v; gain·log(R_d R_cᵀ)]`.
pub fn hold_orientation_twist<T: RealField + Copy>(
    linear: &Vector3<T>,
    desired: &Rotation3<T>,
    current: &Rotation3<T>,
    gain: T,
) -> Twist<T> {
    twist(linear, &orientation_hold(desired, current, gain))
}
