//! The A-SVM reaching controller: one [`Controller::step`] per 1 ms cycle, joint feedback and the
//! object pose in, joint-velocity commands out.
//!
//! Per cycle (state [`State::Running`]):
//! 1. check the inputs: a joint whose feedback is not fresh for [`ControllerConfig::stale_cycles`]
//!    cycles, a non-finite joint position or object pose, or an E-stop starts the coordinated stop;
//! 2. FK and Jacobian at the measured `q`; the flange position in the object frame
//!    `x_rel = R_objᵀ(x_ee − p_obj)`;
//! 3. the A-SVM model (`asvm-core`, f32) gives the winning class and the modulated velocity
//!    `ẋ_rel`, mapped back to the world `ẋ = R_obj ẋ_rel` and capped at
//!    [`ControllerConfig::max_speed`];
//! 4. plus the object's velocity at the flange (feed-forward), estimated from successive poses:
//!    `v_obj + ω_obj × (x_ee − p_obj)`; a pose that jumps faster than
//!    [`ControllerConfig::jump_speed`] is a relocation, not a motion, and adds nothing;
//! 5. the orientation is held at the flange orientation latched by [`ControlLoop::start`];
//! 6. the velocity IK ([`crate::robot::ik_step_with_jacobian`]) applies the position, velocity
//!    and acceleration limits.
//!
//! Stopping: every `q̇` is scaled to zero by one common factor that falls linearly over
//! [`ControllerConfig::stop_time`] (longer if the acceleration limits need it), so the joint-space
//! path and hence the flange path are kept. A fault-triggered stop latches [`State::Fault`];
//! only [`ControlLoop::reset`] leaves it. Nothing here reads a clock or allocates: time is the
//! `now` argument, an integer [`Instant`] (no f64 on the step's path).
//!
//! The step's work is bounded: the IK's iterations are capped ([`crate::robot::ik::SWEEP_BUDGET`],
//! [`crate::robot::ik::MAX_HELD`]) and [`StepOutput::ik`] says when a cap was hit.
//! BENCHMARKS.md gives the worst case on the Cortex-M4F and how it was searched.

use asvm_core::{modulate, Model};
use nalgebra::{Rotation3, Vector3};

use crate::robot::ik::{check_time_step, ik_step_prechecked};
use crate::robot::orientation::{hold_orientation_twist, log_map};
use crate::robot::{pose_and_jacobian, IkConfig, IkError, IkWork, JointVector, RobotParams, DOF};
pub use crate::time::{Duration, Instant};

/// The firmware scalar.
pub type Real = f32;

/// The controller's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Not moving; commands are zero. [`ControlLoop::start`] → Running.
    Idle,
    /// Following the DS.
    Running,
    /// The coordinated stop ramp; ends in Idle (requested stop) or Fault (fault stop).
    Stopping,
    /// Latched after a fault stop; commands are zero until [`ControlLoop::reset`].
    Fault,
}

/// Why the controller stopped with a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultReason {
    /// Joint `.0`'s feedback was stale for the configured number of cycles.
    StaleFeedback(usize),
    /// E-stop.
    EStop,
    /// A joint position or the object pose is NaN or infinite.
    NonFiniteInput,
    /// The time did not advance.
    BadTime,
    /// The velocity IK refused the step.
    Ik(IkError),
    /// The model could not be evaluated.
    Model,
    /// Drive `.0` reported a fault.
    DriveFault(usize),
    /// The object pose is stale or invalid.
    ObjectPoseLost,
    /// The CAN transport failed (ENOBUFS, ENETDOWN).
    Transport,
}

/// Joint feedback of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointFeedback {
    /// Measured joint positions (m for base x, y; rad otherwise).
    pub q: JointVector<Real>,
    /// Whether each joint's feedback arrived this cycle.
    pub fresh: [bool; DOF],
}

impl JointFeedback {
    /// Feedback with every joint fresh.
    pub fn fresh(q: JointVector<Real>) -> Self {
        Self { q, fresh: [true; DOF] }
    }
}

/// The object's pose in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectPose {
    /// Orientation (columns: the object's axes in world coordinates).
    pub rotation: Rotation3<Real>,
    /// Origin (m).
    pub position: Vector3<Real>,
}

/// Controller settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig {
    /// The cycle period (default 1 ms): the IK's time step, and how far the clock is taken to
    /// have moved when a `now` does not advance.
    pub period: Duration,
    /// Consecutive cycles without fresh feedback of one joint that trigger the stop (default 3).
    pub stale_cycles: u8,
    /// Duration of the coordinated stop ramp (s, default 0.2); longer if the acceleration limits
    /// need it.
    pub stop_time: Real,
    /// Largest commanded DS speed of the flange (m/s, default 0.4), before the feed-forward.
    pub max_speed: Real,
    /// Gain on the DS velocity (default 1).
    pub ds_gain: Real,
    /// Orientation-hold gain (1/s, default 2).
    pub orientation_gain: Real,
    /// Object speeds above this (m/s, default 3) are relocations: no feed-forward.
    pub jump_speed: Real,
    /// Low-pass factor of the object-velocity estimate per cycle (0..1, default 0.2; 1 = raw).
    pub velocity_filter: Real,
    /// Winner hysteresis: another class takes over only when its h exceeds the current winner's
    /// by this much (default 0: exactly the evaluator's argmax).
    pub hysteresis: Real,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            period: Duration::from_millis(1),
            stale_cycles: 3,
            stop_time: 0.2,
            max_speed: 0.4,
            ds_gain: 1.0,
            orientation_gain: 2.0,
            jump_speed: 3.0,
            velocity_filter: 0.2,
            hysteresis: 0.0,
        }
    }
}

/// What one step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    /// The joint-velocity command (always finite; zero in Idle and Fault).
    pub qdot: JointVector<Real>,
    /// State after the step.
    pub state: State,
    /// The winning class (Running only).
    pub winner: Option<usize>,
    /// Flange position in the object frame (m; Running only, else zeros).
    pub x_rel: [Real; 3],
    /// The world-frame flange velocity asked of the IK (m/s; Running only).
    pub xdot: [Real; 3],
    /// The IK's iterative work (Running only): solves, Jacobi sweeps, and whether a cap was hit
    /// ([`IkWork::capped`]: the command is then more damped than the uncapped one, never less).
    pub ik: Option<IkWork>,
    /// Joints the IK held at a position limit (bit i = joint i; Running only).
    pub held: u16,
}

/// The controller's state without its model: every step takes the model as an argument, so the
/// firmware can switch models between two cycles (a flashed model becomes active at a cycle
/// boundary) without rebuilding the controller. [`Controller`] binds it to one borrowed model.
pub struct ControlLoop {
    params: RobotParams<Real>,
    ik: IkConfig<Real>,
    config: ControllerConfig,
    /// Why the parameters, the IK settings or the period cannot be used (checked once, in
    /// [`ControlLoop::new`]): every running step then faults with it.
    setup_error: Option<IkError>,
    state: State,
    fault: Option<FaultReason>,
    /// A fault stop latches Fault at the end of the ramp; a requested stop goes to Idle.
    stop_faulted: bool,
    prev_qdot: JointVector<Real>,
    stop_from: JointVector<Real>,
    stop_start: Instant,
    stop_duration: Real,
    stale: [u8; DOF],
    last_now: Option<Instant>,
    last_object: Option<ObjectPose>,
    object_velocity: Vector3<Real>,
    object_omega: Vector3<Real>,
    hold: Rotation3<Real>,
    hold_set: bool,
    winner: Option<usize>,
}

fn finite3(v: &Vector3<Real>) -> bool {
    v.as_slice().iter().all(|x| x.is_finite())
}

impl ControlLoop {
    /// A control loop in Idle.
    pub fn new(params: RobotParams<Real>, ik: IkConfig<Real>, config: ControllerConfig) -> Self {
        let setup_error = params
            .validate()
            .map_err(IkError::from)
            .and_then(|()| ik.validate())
            .and_then(|()| check_time_step(config.period.as_secs_f32()))
            .err();
        Self {
            params,
            ik,
            config,
            setup_error,
            state: State::Idle,
            fault: None,
            stop_faulted: false,
            prev_qdot: JointVector::zeros(),
            stop_from: JointVector::zeros(),
            stop_start: Instant::ZERO,
            stop_duration: 0.0,
            stale: [0; DOF],
            last_now: None,
            last_object: None,
            object_velocity: Vector3::zeros(),
            object_omega: Vector3::zeros(),
            hold: Rotation3::identity(),
            hold_set: false,
            winner: None,
        }
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<FaultReason> {
        self.fault
    }

    /// Per joint, the consecutive cycles without fresh feedback (saturating).
    pub fn stale_counts(&self) -> [u8; DOF] {
        self.stale
    }

    /// The settings.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The current estimate of the object's linear velocity (m/s, world).
    pub fn object_velocity(&self) -> Vector3<Real> {
        self.object_velocity
    }

    /// Idle → Running; the flange orientation is latched at the first running step. Returns
    /// whether the state changed.
    pub fn start(&mut self) -> bool {
        if self.state == State::Idle {
            self.state = State::Running;
            self.hold_set = false;
            self.winner = None;
            self.stale = [0; DOF];
            true
        } else {
            false
        }
    }

    /// Running → Stopping (ramp, then Idle). Returns whether the state changed.
    pub fn request_stop(&mut self, now: Instant) -> bool {
        if self.state == State::Running {
            self.begin_stop(now, false);
            true
        } else {
            false
        }
    }

    /// E-stop: from any state but Fault, a fault stop (latched).
    pub fn estop(&mut self, now: Instant) {
        self.trigger_fault(now, FaultReason::EStop);
    }

    /// A fault found outside the controller (a drive fault, the transport, the object pose):
    /// the coordinated stop, then Fault latched. No effect if a fault is already latched.
    pub fn fault_stop(&mut self, now: Instant, reason: FaultReason) {
        self.trigger_fault(now, reason);
    }

    /// Fault → Idle (commands stay zero until [`ControlLoop::start`]). Returns whether the state
    /// changed; a stop ramp in progress is not cut short.
    pub fn reset(&mut self) -> bool {
        if self.state == State::Fault {
            self.state = State::Idle;
            self.fault = None;
            self.prev_qdot = JointVector::zeros();
            self.stale = [0; DOF];
            self.last_object = None;
            self.object_velocity = Vector3::zeros();
            self.object_omega = Vector3::zeros();
            true
        } else {
            false
        }
    }

    fn trigger_fault(&mut self, now: Instant, reason: FaultReason) {
        match self.state {
            State::Fault => {}
            State::Stopping if self.stop_faulted => {}
            State::Stopping => {
                // A requested stop already ramps; make it latch the fault.
                self.stop_faulted = true;
                self.fault = Some(reason);
            }
            State::Idle => {
                self.fault = Some(reason);
                self.state = State::Fault;
                self.prev_qdot = JointVector::zeros();
            }
            State::Running => {
                self.fault = Some(reason);
                self.begin_stop(now, true);
            }
        }
    }

    fn begin_stop(&mut self, now: Instant, faulted: bool) {
        self.state = State::Stopping;
        self.stop_faulted = faulted;
        self.stop_start = now;
        self.stop_from = self.prev_qdot;
        // Linear ramp: the deceleration of joint i is |q̇_i|/T; T covers every joint's limit.
        let mut t = self.config.stop_time;
        for i in 0..DOF {
            let need = self.stop_from[i].abs() / self.params.limits.acceleration[i];
            if need > t {
                t = need;
            }
        }
        self.stop_duration = t;
        self.winner = None;
    }

    fn stop_command(&mut self, now: Instant) -> JointVector<Real> {
        let elapsed = now.saturating_duration_since(self.stop_start).as_secs_f32();
        let f = if self.stop_duration > 0.0 { 1.0 - elapsed / self.stop_duration } else { 0.0 };
        if f.is_nan() || f <= 0.0 {
            self.state = if self.stop_faulted { State::Fault } else { State::Idle };
            JointVector::zeros()
        } else {
            self.stop_from * f.min(1.0)
        }
    }

    fn output(&mut self, qdot: JointVector<Real>) -> StepOutput {
        self.prev_qdot = qdot;
        StepOutput { qdot, state: self.state, winner: None, x_rel: [0.0; 3], xdot: [0.0; 3], ik: None, held: 0 }
    }

    /// Updates the object-velocity estimate from a new pose.
    fn track_object(&mut self, now: Instant, object: &ObjectPose) {
        if let (Some(prev), Some(t0)) = (self.last_object, self.last_now) {
            let dt = now.saturating_duration_since(t0).as_secs_f32();
            if dt > 0.0 {
                let v = (object.position - prev.position) / dt;
                let w = log_map(&(object.rotation * prev.rotation.inverse())) / dt;
                let speed = v.norm() + w.norm() * 0.2;
                if speed > self.config.jump_speed || !finite3(&v) || !finite3(&w) {
                    self.object_velocity = Vector3::zeros();
                    self.object_omega = Vector3::zeros();
                } else {
                    let a = self.config.velocity_filter;
                    self.object_velocity += (v - self.object_velocity) * a;
                    self.object_omega += (w - self.object_omega) * a;
                }
            }
        }
        self.last_object = Some(*object);
    }

    /// Evaluates the model at `x` with the winner hysteresis; returns (winner, ẋ_rel).
    fn evaluate<const M: usize, const S: usize, const K: usize>(
        &mut self,
        model: &Model<Real, 3, M, S, K>,
        x: &[Real; 3],
    ) -> Option<(usize, [Real; 3])> {
        let classes = &model.classes;
        if classes.is_empty() {
            return None;
        }
        let mut best = 0usize;
        let mut best_h = Real::NEG_INFINITY;
        let mut best_g = [0.0; 3];
        let mut cur_h = Real::NEG_INFINITY;
        let mut cur_g = [0.0; 3];
        let mut g = [0.0; 3];
        for (m, c) in classes.iter().enumerate() {
            let h = c.value_and_gradient(x, &mut g);
            if !h.is_finite() {
                return None;
            }
            if h > best_h {
                best_h = h;
                best = m;
                best_g = g;
            }
            if Some(m) == self.winner {
                cur_h = h;
                cur_g = g;
            }
        }
        let (m, grad) = match self.winner {
            Some(w) if w < classes.len() && best_h <= cur_h + self.config.hysteresis => (w, cur_g),
            _ => (best, best_g),
        };
        self.winner = Some(m);
        let class = &classes[m];
        let mut v0 = [0.0; 3];
        class.base.velocity(x, &class.attractor, &mut v0);
        let eps = model.effective_epsilon(x, &class.attractor);
        Some((m, modulate(&v0, &grad, eps)))
    }

    /// One control cycle at time `now` with `model`.
    ///
    /// A `now` that does not advance is a fault; the stop ramp then assumes that one cycle
    /// ([`ControllerConfig::period`]) has passed.
    pub fn step<const M: usize, const S: usize, const K: usize>(
        &mut self,
        model: &Model<Real, 3, M, S, K>,
        now: Instant,
        feedback: &JointFeedback,
        object: &ObjectPose,
    ) -> StepOutput {
        // Time and inputs.
        let assumed = self.last_now.map_or(Instant::ZERO, |t| t + self.config.period);
        let now = if self.last_now.is_some_and(|t0| now <= t0) {
            self.trigger_fault(assumed, FaultReason::BadTime);
            assumed
        } else {
            now
        };
        for i in 0..DOF {
            if feedback.fresh[i] {
                self.stale[i] = 0;
            } else {
                self.stale[i] = self.stale[i].saturating_add(1);
                if self.stale[i] >= self.config.stale_cycles {
                    self.trigger_fault(now, FaultReason::StaleFeedback(i));
                }
            }
        }
        let inputs_finite = feedback.q.as_slice().iter().all(|v| v.is_finite())
            && object.rotation.matrix().as_slice().iter().all(|v| v.is_finite())
            && finite3(&object.position);
        if !inputs_finite {
            self.trigger_fault(now, FaultReason::NonFiniteInput);
        } else if self.state == State::Running || self.state == State::Idle {
            self.track_object(now, object);
        }

        let out = match self.state {
            State::Idle | State::Fault => self.output(JointVector::zeros()),
            State::Stopping => {
                let q = self.stop_command(now);
                self.output(q)
            }
            State::Running => self.run(model, now, feedback, object),
        };
        self.last_now = Some(now);
        out
    }

    fn run<const M: usize, const S: usize, const K: usize>(
        &mut self,
        model: &Model<Real, 3, M, S, K>,
        now: Instant,
        feedback: &JointFeedback,
        object: &ObjectPose,
    ) -> StepOutput {
        let q = feedback.q;
        let (pose, j) = pose_and_jacobian(&self.params, &q);
        if !self.hold_set {
            self.hold = pose.rotation;
            self.hold_set = true;
        }
        let r = object.rotation;
        let d = pose.position - object.position;
        let rel = r.inverse() * d;
        let x = [rel.x, rel.y, rel.z];
        let Some((winner, v_rel)) = self.evaluate(model, &x) else {
            self.trigger_fault(now, FaultReason::Model);
            let q = self.stop_command(now);
            return self.output(q);
        };
        let mut v = r * Vector3::new(v_rel[0], v_rel[1], v_rel[2]) * self.config.ds_gain;
        let speed = v.norm();
        if speed > self.config.max_speed {
            v *= self.config.max_speed / speed;
        }
        v += self.object_velocity + self.object_omega.cross(&d);
        let twist = hold_orientation_twist(&v, &self.hold, &pose.rotation, self.config.orientation_gain);
        let dt = self.config.period.as_secs_f32();
        let ik = match self.setup_error {
            Some(e) => Err(e),
            None => ik_step_prechecked(&self.params, &self.ik, &q, &j, &twist, &self.prev_qdot, dt),
        };
        match ik {
            Ok(o) => {
                self.prev_qdot = o.qdot;
                StepOutput {
                    qdot: o.qdot,
                    state: self.state,
                    winner: Some(winner),
                    x_rel: x,
                    xdot: [v.x, v.y, v.z],
                    ik: Some(o.work),
                    held: o.held,
                }
            }
            Err(e) => {
                self.trigger_fault(now, FaultReason::Ik(e));
                let q = self.stop_command(now);
                self.output(q)
            }
        }
    }
}

/// The controller bound to one borrowed model of dimension 3 with capacities `M`, `S`, `K`; every
/// [`ControlLoop`] method is available through `Deref`.
pub struct Controller<'m, const M: usize, const S: usize, const K: usize> {
    model: &'m Model<Real, 3, M, S, K>,
    inner: ControlLoop,
}

impl<'m, const M: usize, const S: usize, const K: usize> Controller<'m, M, S, K> {
    /// A controller in Idle.
    pub fn new(
        model: &'m Model<Real, 3, M, S, K>,
        params: RobotParams<Real>,
        ik: IkConfig<Real>,
        config: ControllerConfig,
    ) -> Self {
        Self { model, inner: ControlLoop::new(params, ik, config) }
    }

    /// One control cycle at time `now`; see [`ControlLoop::step`].
    pub fn step(&mut self, now: Instant, feedback: &JointFeedback, object: &ObjectPose) -> StepOutput {
        self.inner.step(self.model, now, feedback, object)
    }
}

impl<const M: usize, const S: usize, const K: usize> core::ops::Deref for Controller<'_, M, S, K> {
    type Target = ControlLoop;
    fn deref(&self) -> &ControlLoop {
        &self.inner
    }
}

impl<const M: usize, const S: usize, const K: usize> core::ops::DerefMut for Controller<'_, M, S, K> {
    fn deref_mut(&mut self) -> &mut ControlLoop {
        &mut self.inner
    }
}

/// The controller's position limits lie this far (m or rad) inside the servos' end stops (soft
/// limits): the servos' lag lets a joint run slightly past where the IK's braking bound stopped it.
pub const SOFT_LIMIT_MARGIN: f64 = 0.03;

/// The controller's view of the robot: `params` in f32 with the position limits moved
/// [`SOFT_LIMIT_MARGIN`] inside the servos' end stops.
pub fn controller_params(params: &RobotParams<f64>) -> RobotParams<Real> {
    RobotParams {
        dh: params.dh.map(|l| crate::robot::DhLink {
            a: l.a as Real,
            alpha: l.alpha as Real,
            d: l.d as Real,
            theta_offset: l.theta_offset as Real,
        }),
        mount_position: params.mount_position.cast(),
        mount_yaw: params.mount_yaw as Real,
        limits: crate::robot::JointLimits {
            lower: params.limits.lower.map(|v| (v + SOFT_LIMIT_MARGIN) as Real),
            upper: params.limits.upper.map(|v| (v - SOFT_LIMIT_MARGIN) as Real),
            position_limited: params.limits.position_limited,
            velocity: params.limits.velocity.cast(),
            acceleration: params.limits.acceleration.cast(),
            base_planar_speed: params.limits.base_planar_speed as Real,
        },
    }
}
