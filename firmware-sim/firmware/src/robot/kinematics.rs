//! Forward kinematics and the geometric Jacobian of the flange.
//!
//! Both are in the world frame. The Jacobian maps `q̇` (columns in the order of `q`: base x,
//! base y, base yaw, a1..a7) to the flange twist `[v; ω]` (linear velocity of the flange origin,
//! then angular velocity). Fixed-size types only: no allocation, no panics. The results are
//! finite whenever `q` and the parameters are finite and of ordinary size; callers that take
//! outside input check (see [`crate::robot::ik`]).

use nalgebra::{Matrix3, Matrix4, RealField, Rotation3, Vector3};

use super::trig::sin_cos;
use super::Jacobian;
use super::{JointVector, RobotParams, ARM_DOF};

/// A rigid pose: rotation and position of a frame in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose<T: RealField + Copy> {
    /// Orientation (columns are the frame's axes in world coordinates).
    pub rotation: Rotation3<T>,
    /// Origin in world coordinates (m).
    pub position: Vector3<T>,
}

impl<T: RealField + Copy> Pose<T> {
    /// The 4×4 homogeneous matrix `[R p; 0 1]`.
    pub fn to_homogeneous(&self) -> Matrix4<T> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(self.rotation.matrix());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.position);
        m
    }
}

/// World-frame joint axes and the points they pass through, plus the flange pose.
struct Frames<T: RealField + Copy> {
    /// Axis and a point on it for each arm joint a1..a7.
    arm_axes: [(Vector3<T>, Vector3<T>); ARM_DOF],
    /// Base position (x, y, 0): the point the yaw axis passes through.
    base_origin: Vector3<T>,
    flange: Pose<T>,
}

fn rot_z<T: RealField + Copy>(angle: T) -> Matrix3<T> {
    let (s, c) = sin_cos(angle);
    let (o, l) = (T::zero(), T::one());
    Matrix3::new(c, -s, o, s, c, o, o, o, l)
}

fn frames<T: RealField + Copy>(params: &RobotParams<T>, q: &JointVector<T>) -> Frames<T> {
    let base_origin = Vector3::new(q[0], q[1], T::zero());
    let base_rot = rot_z(q[2]);

    let mut p = base_origin + base_rot * params.mount_position;
    let mut r = base_rot * rot_z(params.mount_yaw);
    let mut arm_axes = [(Vector3::zeros(), Vector3::zeros()); ARM_DOF];

    for (i, link) in params.dh.iter().enumerate() {
        arm_axes[i] = (r.column(2).into_owned(), p);
        let (st, ct) = sin_cos(q[3 + i] + link.theta_offset);
        let (sa, ca) = sin_cos(link.alpha);
        // Rz(θ)·Tz(d)·Tx(a)·Rx(α): translation (a cθ, a sθ, d), rotation Rz(θ)Rx(α).
        p += r * Vector3::new(link.a * ct, link.a * st, link.d);
        let step = Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, T::zero(), sa, ca);
        r *= step;
    }

    Frames { arm_axes, base_origin, flange: Pose { rotation: Rotation3::from_matrix_unchecked(r), position: p } }
}

fn jacobian_of<T: RealField + Copy>(f: &Frames<T>) -> Jacobian<T> {
    let p = f.flange.position;
    let mut j = Jacobian::zeros();
    j[(0, 0)] = T::one();
    j[(1, 1)] = T::one();
    // Yaw about world z through the base origin: v = z × (p − o).
    j[(0, 2)] = -(p.y - f.base_origin.y);
    j[(1, 2)] = p.x - f.base_origin.x;
    j[(5, 2)] = T::one();
    for (i, (z, o)) in f.arm_axes.iter().enumerate() {
        let v = z.cross(&(p - o));
        j.fixed_view_mut::<3, 1>(0, 3 + i).copy_from(&v);
        j.fixed_view_mut::<3, 1>(3, 3 + i).copy_from(z);
    }
    j
}

/// World pose of the flange (the a7 frame).
pub fn forward_kinematics<T: RealField + Copy>(params: &RobotParams<T>, q: &JointVector<T>) -> Pose<T> {
    frames(params, q).flange
}

/// 6×10 geometric Jacobian of the flange in the world frame (rows vx vy vz ωx ωy ωz).
pub fn jacobian<T: RealField + Copy>(params: &RobotParams<T>, q: &JointVector<T>) -> Jacobian<T> {
    jacobian_of(&frames(params, q))
}

/// Flange pose and Jacobian from one pass over the chain.
pub fn pose_and_jacobian<T: RealField + Copy>(params: &RobotParams<T>, q: &JointVector<T>) -> (Pose<T>, Jacobian<T>) {
    let f = frames(params, q);
    (f.flange, jacobian_of(&f))
}
