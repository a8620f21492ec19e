//! The controller's velocity-IK step: task twist in, bounded joint-velocity command out.
//!
//! One step ([`ik_step`]):
//! 1. check every input (non-finite values and `dt ≤ 0` are errors, never a command);
//! 2. null-space motion toward mid-range, `z = −W⁻¹K(q − q_mid)` (gradient descent on
//!    `½Σ k_i (q_i − mid_i)²` in the W metric), projected so that it does not disturb the task:
//!    `q̇_d = z + W⁻¹Jᵀ(JW⁻¹Jᵀ + λ²I)⁻¹(ẋ − J z)` ([`crate::robot::dls`]);
//! 3. one common factor `s ∈ [0, 1]` so that `s·q̇_d` meets the velocity limits, the base's
//!    planar speed and the braking bounds near position limits (the flange keeps its direction);
//!    where the joint that limits `s` is one the task drives into a position limit, that joint is
//!    held (at its mid-range pull) and the task re-solved without it, up to [`MAX_HELD`] joints,
//!    while that raises `s` (the saturation-in-the-null-space idea of Flacco et al., 2012);
//! 4. acceleration limits relative to the previous command ([`crate::robot::limits`]).
//!
//! Time comes in as `dt`; nothing here reads a clock.

use nalgebra::RealField;

use super::dls::{self, DlsParams};
use super::limits::{self, AccelShaping, Limiter};
use super::{pose_and_jacobian, real, Jacobian, JointVector, RobotParams, Twist, DOF};

use super::IkError;

/// Settings of the velocity IK.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkConfig<T> {
    /// Joint weights, ε and λ_max of the DLS solve.
    pub dls: DlsParams<T>,
    /// Gains `k_i ≥ 0` (1/s) of the pull toward mid-range; 0 turns it off for that joint.
    pub null_space_gain: JointVector<T>,
}

impl<T: RealField + Copy> IkConfig<T> {
    /// Defaults: weights 4 for the base joints and 1 for the arm (the base moves less),
    /// ε = 0.05, λ_max = 0.05 (as in the reference vectors), mid-range gain 0.2 1/s on a1..a7 and
    /// 0 on the base (its x, y have no meaningful middle and its yaw is continuous).
    pub fn lwr4_omnirob() -> Self {
        let base = |i: usize| i < 3;
        Self {
            dls: DlsParams {
                weights: JointVector::from_fn(|i, _| real(if base(i) { 4.0 } else { 1.0 })),
                eps: real(0.05),
                lambda_max: real(0.05),
            },
            null_space_gain: JointVector::from_fn(|i, _| real(if base(i) { 0.0 } else { 0.2 })),
        }
    }

    /// Checks the DLS settings and that the null-space gains are finite and ≥ 0.
    pub fn validate(&self) -> Result<(), IkError> {
        self.dls.validate()?;
        if self.null_space_gain.as_slice().iter().all(|k| k.is_finite() && *k >= T::zero()) {
            Ok(())
        } else {
            Err(IkError::BadConfig)
        }
    }
}

impl<T: RealField + Copy> Default for IkConfig<T> {
    /// [`IkConfig::lwr4_omnirob`].
    fn default() -> Self {
        Self::lwr4_omnirob()
    }
}

/// The iterative work of one IK step, and whether a cap cut it short.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct IkWork {
    /// DLS solves: 1, plus one per joint the step tried to hold (at most `1 +` [`MAX_HELD`]).
    pub solves: u8,
    /// Jacobi sweeps for σ_min, over all the solves (at most [`SWEEP_BUDGET`]).
    pub sweeps: u8,
    /// A σ_min iteration stopped at its cap ([`crate::robot::dls::MAX_SWEEPS`] or what was left
    /// of [`SWEEP_BUDGET`]) before converging. Its solve then used a lower bound of σ_min, so
    /// more damping than the true σ_min asks for, never less: for the command itself when
    /// [`IkOutput::sigma_min`] came from it, else for a re-solve that holding a joint tried.
    pub capped: bool,
}

/// A joint-velocity command and how it was made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOutput<T> {
    /// The command (finite, within the velocity limits).
    pub qdot: JointVector<T>,
    /// σ_min(J) where it may be below ε (see [`crate::robot::DlsSolution::sigma_min`]); `None` where
    /// σ_min > ε is certain.
    pub sigma_min: Option<T>,
    /// The DLS damping `λ²` used.
    pub lambda2: T,
    /// The common factor from the velocity and braking bounds (1 = none active); the
    /// acceleration limit may reduce the command further (see `accel`).
    pub scale: T,
    /// What the acceleration limits did.
    pub accel: AccelShaping,
    /// Joints held near a position limit (bit i = joint i): the task would have driven them into
    /// it, so it was solved without them and they move at their mid-range pull only.
    pub held: u16,
    /// The solves and sweeps it took, and whether a cap was hit.
    pub work: IkWork,
}

impl<T> IkOutput<T> {
    /// The command is a non-negative multiple of the unconstrained solution, so the flange moves
    /// in the requested direction (exactly so when `lambda2 == 0`).
    pub fn direction_kept(&self) -> bool {
        matches!(self.accel, AccelShaping::Inactive | AccelShaping::Scaled)
    }
}

fn all_finite<T: RealField + Copy>(v: &[T]) -> bool {
    v.iter().all(|x| x.is_finite())
}

pub(crate) fn check_time_step<T: RealField + Copy>(dt: T) -> Result<(), IkError> {
    if !dt.is_finite() {
        Err(IkError::NonFiniteInput)
    } else if dt <= T::zero() {
        Err(IkError::BadTimeStep)
    } else {
        Ok(())
    }
}

/// One velocity-IK step at joint position `q` for the task twist `twist` (world frame), given the
/// previous command and the time until the next one.
///
/// The command never exceeds the velocity limits and, when `previous_qdot` was this function's
/// last output (or any command inside the limits), never changes faster than the acceleration
/// limits. It never drives a joint past a position limit as long as the joints move by the
/// commanded `q̇·dt` between calls; a joint already outside its range may only move back.
/// Near a limit the flange direction is kept as far as the other joints' acceleration limits
/// allow; [`IkOutput::accel`] tells when it was not.
pub fn ik_step<T: RealField + Copy>(
    params: &RobotParams<T>,
    config: &IkConfig<T>,
    q: &JointVector<T>,
    twist: &Twist<T>,
    previous_qdot: &JointVector<T>,
    dt: T,
) -> Result<IkOutput<T>, IkError> {
    params.validate()?;
    if !all_finite(q.as_slice()) {
        return Err(IkError::NonFiniteInput);
    }
    let (_, j) = pose_and_jacobian(params, q);
    ik_step_with_jacobian(params, config, q, &j, twist, previous_qdot, dt)
}

/// [`ik_step`] with the Jacobian at `q` already computed (the controller needs the pose and the
/// Jacobian anyway: [`crate::robot::pose_and_jacobian`]).
pub fn ik_step_with_jacobian<T: RealField + Copy>(
    params: &RobotParams<T>,
    config: &IkConfig<T>,
    q: &JointVector<T>,
    j: &Jacobian<T>,
    twist: &Twist<T>,
    previous_qdot: &JointVector<T>,
    dt: T,
) -> Result<IkOutput<T>, IkError> {
    params.validate()?;
    config.validate()?;
    check_time_step(dt)?;
    ik_step_prechecked(params, config, q, j, twist, previous_qdot, dt)
}

/// [`ik_step_with_jacobian`] for `params`, `config` and `dt` already checked (the controller
/// checks them once, when it is made): about 1,300 instructions less per step on the target.
pub(crate) fn ik_step_prechecked<T: RealField + Copy>(
    params: &RobotParams<T>,
    config: &IkConfig<T>,
    q: &JointVector<T>,
    j: &Jacobian<T>,
    twist: &Twist<T>,
    previous_qdot: &JointVector<T>,
    dt: T,
) -> Result<IkOutput<T>, IkError> {
    let finite = all_finite(q.as_slice())
        && all_finite(j.as_slice())
        && all_finite(twist.as_slice())
        && all_finite(previous_qdot.as_slice());
    if !finite {
        return Err(IkError::NonFiniteInput);
    }

    let mid = params.mid_range();
    let mut z = JointVector::from_fn(|i, _| -config.null_space_gain[i] * (q[i] - mid[i]) / config.dls.weights[i]);
    let bounds = limits::velocity_box(&params.limits, q, dt);
    let mut grams = dls::Grams::new(j, &config.dls, 0)?;
    let mut sol = dls::solve_grams(&grams, j, twist, &z, &config.dls, dls::MAX_SWEEPS)?;
    let mut work = IkWork { solves: 1, sweeps: sol.sweeps, capped: sol.sigma_capped };
    let (mut scale, mut by) = limits::limiting(&sol.qdot, &bounds);

    // A joint that the task drives into a position limit would scale every joint down to its
    // braking speed, and to 0 at the limit: the arm stalls while the other nine joints could
    // still do the task. Such a joint (the one that sets the factor, with a braking bound below
    // its velocity limit) is held instead, at its mid-range pull within its box, and the task
    // re-solved without it, for as long as that raises the common factor.
    let mut held = 0u16;
    for _ in 0..MAX_HELD {
        let Some(Limiter::Joint(i)) = by else { break };
        let toward_limit = if sol.qdot[i] > T::zero() { bounds.upper[i] } else { -bounds.lower[i] };
        if held & (1 << i) != 0 || toward_limit >= params.limits.velocity[i] {
            break;
        }
        let mut z_try = z;
        z_try[i] = z[i].max(bounds.lower[i]).min(bounds.upper[i]);
        let try_held = held | (1 << i);
        let sweeps_left = SWEEP_BUDGET.saturating_sub(work.sweeps).min(dls::MAX_SWEEPS);
        let grams_try = grams.without(j, &config.dls, i);
        let attempt = dls::solve_grams(&grams_try, j, twist, &z_try, &config.dls, sweeps_left);
        work.solves += 1;
        let Ok(s_try) = attempt else { break };
        work.sweeps += s_try.sweeps;
        work.capped |= s_try.sigma_capped;
        let (scale_try, by_try) = limits::limiting(&s_try.qdot, &bounds);
        if scale_try <= scale {
            break;
        }
        (sol, scale, by, held, z, grams) = (s_try, scale_try, by_try, try_held, z_try, grams_try);
    }
    let (qdot, accel) = limits::shape_acceleration(&sol.qdot, scale, previous_qdot, &bounds, &params.limits, dt);

    if !all_finite(qdot.as_slice()) {
        return Err(IkError::NonFiniteResult);
    }
    Ok(IkOutput { qdot, sigma_min: sol.sigma_min, lambda2: sol.lambda2, scale, accel, held, work })
}

/// At most this many joints are held at a position limit in one step: 10 joints less the 6 of
/// the task.
pub const MAX_HELD: usize = DOF - 6;

/// Jacobi sweeps one step may run for σ_min in all its solves together. The first solve may
/// take [`dls::MAX_SWEEPS`]; a re-solve that holds a joint gets what is left, at most that
/// many. With [`MAX_HELD`] this bounds the step's work: at most `1 + MAX_HELD` solves and this
/// many sweeps (BENCHMARKS.md gives the instructions on the Cortex-M4F).
pub const SWEEP_BUDGET: u8 = 8;

/// A path-keeping stop step: the previous command scaled toward zero by one common factor, as
/// fast as the acceleration limits allow, so every joint reaches zero in the same cycle.
pub fn stop_step<T: RealField + Copy>(
    params: &RobotParams<T>,
    previous_qdot: &JointVector<T>,
    dt: T,
) -> Result<JointVector<T>, IkError> {
    params.validate()?;
    check_time_step(dt)?;
    if !all_finite(previous_qdot.as_slice()) {
        return Err(IkError::NonFiniteInput);
    }
    // (1 − keep)·|q̇_i| ≤ a_i·dt for every joint: the joint with the least margin decelerates at
    // its limit, the others proportionally.
    let mut fraction = T::one();
    for i in 0..previous_qdot.len() {
        let speed = previous_qdot[i].abs();
        let step = params.limits.acceleration[i] * dt;
        if speed > step {
            fraction = fraction.min(step / speed);
        }
    }
    let keep = T::one() - fraction;
    let out = previous_qdot * keep;
    if all_finite(out.as_slice()) {
        Ok(out)
    } else {
        Err(IkError::NonFiniteResult)
    }
}
