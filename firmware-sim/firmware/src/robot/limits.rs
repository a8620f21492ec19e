//! Bounds on a joint-velocity command: velocity limits, braking distance to the position limits,
//! and acceleration limits relative to the previous command.
//!
//! The order of priority, highest first: velocity limits, acceleration limits, braking bounds,
//! the task. From a feasible start (every earlier command came from here and the joints moved
//! as commanded) all three hold together; see [`braking_speed`].

use nalgebra::RealField;

use super::fsqrt::sqrt;
use super::{real, JointLimits, JointVector, DOF};

/// Per-joint velocity interval `[lower, upper]` (always containing 0) plus the base's planar
/// speed limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityBox<T> {
    /// Most negative allowed velocity per joint (≤ 0).
    pub lower: JointVector<T>,
    /// Most positive allowed velocity per joint (≥ 0).
    pub upper: JointVector<T>,
    /// Largest `‖(ẋ, ẏ)‖` of the base.
    pub planar_speed: T,
}

/// How the acceleration limits shaped the command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AccelShaping {
    /// Not active: the command is `scale · q̇_desired`.
    Inactive,
    /// Reduced the common scale further: still `scale · q̇_desired`, direction kept.
    Scaled,
    /// The command moved from the previous one toward the target by one common fraction, so the
    /// direction is not kept this cycle (it changed faster than the joints can follow).
    Blended,
    /// Joints had to be clamped one by one: a braking bound near a position limit fell faster
    /// than the blend toward the target, or the previous command was no longer feasible (e.g. the
    /// measured position jumped toward a limit). Direction not kept.
    Clamped,
}

fn min<T: PartialOrd>(a: T, b: T) -> T {
    if b < a {
        b
    } else {
        a
    }
}

fn max<T: PartialOrd>(a: T, b: T) -> T {
    if b > a {
        b
    } else {
        a
    }
}

fn clamp<T: PartialOrd>(v: T, lo: T, hi: T) -> T {
    max(lo, min(v, hi))
}

/// The fastest a joint may move toward a limit `distance` away and still stop before it with
/// deceleration `accel`, when the command changes every `dt` and the joint moves `q̇·dt` per cycle:
/// `max(√(2·a·d) − a·dt/2, min(d/dt, a·dt))`, and never below 0.
///
/// - `√(2·a·d) − a·dt/2` is the continuous `√(2·a·d)` made exact for discrete time: braking by
///   `a·dt` per cycle from this speed covers at most `d`, and after moving `v·dt` the next
///   cycle's bound is never below `v − a·dt`, so the bound never asks for more deceleration
///   than the acceleration limit allows.
/// - `min(d/dt, a·dt)`: a speed the joint can drop to zero from in one cycle only has to not
///   cross the limit in this one. This matters when `a·dt²` is not small against `d` (the last
///   few cycles before the limit, or very large `a`).
pub fn braking_speed<T: RealField + Copy>(distance: T, accel: T, dt: T) -> T {
    let d = max(distance, T::zero());
    let continuous = sqrt(real::<T>(2.0) * accel * d) - accel * dt / real(2.0);
    let one_cycle = min(d / dt, accel * dt);
    max(T::zero(), max(continuous, one_cycle))
}

/// The velocity box at joint position `q`: velocity limits tightened by the braking bounds.
pub fn velocity_box<T: RealField + Copy>(limits: &JointLimits<T>, q: &JointVector<T>, dt: T) -> VelocityBox<T> {
    let mut lower = -limits.velocity;
    let mut upper = limits.velocity;
    for i in 0..DOF {
        if limits.position_limited[i] {
            let a = limits.acceleration[i];
            upper[i] = min(upper[i], braking_speed(limits.upper[i] - q[i], a, dt));
            lower[i] = max(lower[i], -braking_speed(q[i] - limits.lower[i], a, dt));
        }
    }
    VelocityBox { lower, upper, planar_speed: limits.base_planar_speed }
}

fn planar_norm<T: RealField + Copy>(v: &JointVector<T>) -> T {
    sqrt(v[0] * v[0] + v[1] * v[1])
}

/// What limits the common factor of a command (see [`limiting`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limiter {
    /// This joint's bound (the first such joint on a tie).
    Joint(usize),
    /// The base's planar speed.
    Planar,
}

/// The largest common factor `s ∈ [0, 1]` with `s·v` inside the box, and what sets it (`None`
/// when `s = 1`).
pub fn limiting<T: RealField + Copy>(v: &JointVector<T>, b: &VelocityBox<T>) -> (T, Option<Limiter>) {
    let mut s = T::one();
    let mut by = None;
    for i in 0..DOF {
        let r = if v[i] > b.upper[i] {
            b.upper[i] / v[i]
        } else if v[i] < b.lower[i] {
            b.lower[i] / v[i]
        } else {
            continue;
        };
        if r < s {
            (s, by) = (r, Some(Limiter::Joint(i)));
        }
    }
    let n = planar_norm(v);
    if n > b.planar_speed && b.planar_speed / n < s {
        (s, by) = (b.planar_speed / n, Some(Limiter::Planar));
    }
    (max(s, T::zero()), by)
}

/// The largest common factor `s ∈ [0, 1]` with `s·v` inside the box.
pub fn common_scale<T: RealField + Copy>(v: &JointVector<T>, b: &VelocityBox<T>) -> T {
    limiting(v, b).0
}

/// Applies the acceleration limits `|c − previous| ≤ a·dt` to the target `scale · desired`
/// (which must lie in `b`), keeping the direction of `desired` when that is possible.
///
/// Returns the command and how it was shaped. The command always satisfies the velocity limits,
/// and the acceleration limits and `b` whenever both can hold together.
pub fn shape_acceleration<T: RealField + Copy>(
    desired: &JointVector<T>,
    scale: T,
    previous: &JointVector<T>,
    b: &VelocityBox<T>,
    limits: &JointLimits<T>,
    dt: T,
) -> (JointVector<T>, AccelShaping) {
    let step = limits.acceleration * dt;
    let target = desired * scale;

    let (command, shaping) = if (0..DOF).all(|i| (target[i] - previous[i]).abs() <= step[i]) {
        (target, AccelShaping::Inactive)
    } else if let Some(sigma) = largest_feasible_scale(desired, scale, previous, &step) {
        (desired * sigma, AccelShaping::Scaled)
    } else {
        let mut tau = T::one();
        for i in 0..DOF {
            let change = (target[i] - previous[i]).abs();
            if change > step[i] {
                tau = min(tau, step[i] / change);
            }
        }
        (previous + (target - previous) * tau, AccelShaping::Blended)
    };

    let (command, clamped) = clamp_to_bounds(&command, previous, b, limits, &step);
    (command, if clamped { AccelShaping::Clamped } else { shaping })
}

/// The largest `σ ∈ [0, scale]` with `|σ·desired − previous| ≤ step` for every joint, if any.
fn largest_feasible_scale<T: RealField + Copy>(
    desired: &JointVector<T>,
    scale: T,
    previous: &JointVector<T>,
    step: &JointVector<T>,
) -> Option<T> {
    let (mut lo, mut hi) = (T::zero(), scale);
    for i in 0..DOF {
        let (a, b) = (previous[i] - step[i], previous[i] + step[i]);
        let d = desired[i];
        if d > T::zero() {
            lo = max(lo, a / d);
            hi = min(hi, b / d);
        } else if d < T::zero() {
            lo = max(lo, b / d);
            hi = min(hi, a / d);
        } else if a > T::zero() || b < T::zero() {
            return None;
        }
    }
    if lo <= hi {
        Some(hi)
    } else {
        None
    }
}

/// Clamps each joint into `b ∩ [previous − step, previous + step]`; where that is empty, takes the
/// end of the acceleration interval nearest `b` (brake as hard as allowed), kept within the
/// velocity limit. Also enforces the planar base speed. Returns whether anything moved by more
/// than rounding.
fn clamp_to_bounds<T: RealField + Copy>(
    command: &JointVector<T>,
    previous: &JointVector<T>,
    b: &VelocityBox<T>,
    limits: &JointLimits<T>,
    step: &JointVector<T>,
) -> (JointVector<T>, bool) {
    let rounding = real::<T>(1e-3);
    let mut out = *command;
    let mut moved = false;
    for i in 0..DOF {
        let (a_lo, a_hi) = (previous[i] - step[i], previous[i] + step[i]);
        let (lo, hi) = (max(b.lower[i], a_lo), min(b.upper[i], a_hi));
        let c = if lo <= hi {
            clamp(out[i], lo, hi)
        } else {
            let nearest = if a_hi < b.lower[i] { a_hi } else { a_lo };
            clamp(nearest, -limits.velocity[i], limits.velocity[i])
        };
        moved |= (c - out[i]).abs() > rounding * step[i];
        out[i] = c;
    }
    let n = planar_norm(&out);
    if n > b.planar_speed {
        let f = b.planar_speed / n;
        for i in 0..2 {
            let c = out[i] * f;
            moved |= (c - out[i]).abs() > rounding * step[i];
            out[i] = c;
        }
    }
    (out, moved)
}
