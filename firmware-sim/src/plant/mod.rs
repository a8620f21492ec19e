//! The simulated plant: 10 joint servos, the object and its scenarios, and a lock-step
//! simulation of the controller against them.
//!
//! - [`Servos`]: first-order velocity tracking `τ·q̈ = q̇_cmd − q̇`, clipped to the acceleration and
//!   velocity limits, joint end stops, encoder quantization of the measured position.
//! - [`Scenario`] / [`ObjectSim`]: the object is static, moved (translated mid-reach), rotated
//!   (turned 90° about the vertical mid-reach), falling (released from a height onto its table
//!   height), or static while the arm is pushed (a sudden joint-position offset).
//! - [`simulate`]: the 1 kHz lock-step loop; each cycle's [`Sample`] goes to a callback, the
//!   summary is an [`Outcome`].
//!
//! Plain f64 math, `no_std`, no allocation; the controller runs in f32.

use asvm_core::Model;
use nalgebra::{Rotation3, Vector3};

use asvm_firmware::controller::{Controller, ControllerConfig, Instant, JointFeedback, ObjectPose, Real, State};
use asvm_firmware::robot::{forward_kinematics, IkConfig, JointVector, RobotParams, DOF};

/// Servo model settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoConfig {
    /// Velocity-tracking time constant (s), default 0.005.
    pub tau: f64,
    /// Encoder resolution of each joint (m or rad), default 1e-5 m for base x, y and 2π/2¹⁹ rad.
    pub resolution: JointVector<f64>,
    /// Hardware acceleration limit as a multiple of the controller's (default 2).
    pub accel_factor: f64,
}

impl Default for ServoConfig {
    fn default() -> Self {
        let rad = 2.0 * core::f64::consts::PI / (1u64 << 19) as f64;
        Self { tau: 0.005, resolution: JointVector::from_fn(|i, _| if i < 2 { 1e-5 } else { rad }), accel_factor: 2.0 }
    }
}

/// The 10 joint servos.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Servos {
    /// Settings.
    pub config: ServoConfig,
    /// Robot limits (velocity, acceleration, end stops).
    pub params: RobotParams<f64>,
    /// True joint positions.
    pub q: JointVector<f64>,
    /// True joint velocities.
    pub qdot: JointVector<f64>,
}

impl Servos {
    /// Servos at rest at `q`.
    pub fn new(config: ServoConfig, params: RobotParams<f64>, q: JointVector<f64>) -> Self {
        Self { config, params, q, qdot: JointVector::zeros() }
    }

    /// Advances by `dt` tracking the velocity command `cmd` (non-finite entries count as 0).
    pub fn step(&mut self, cmd: &JointVector<f64>, dt: f64) {
        let l = &self.params.limits;
        for i in 0..DOF {
            let c = if cmd[i].is_finite() { cmd[i] } else { 0.0 };
            let a_max = l.acceleration[i] * self.config.accel_factor;
            let alpha = (dt / self.config.tau).min(1.0);
            let dv = ((c - self.qdot[i]) * alpha).clamp(-a_max * dt, a_max * dt);
            let v = (self.qdot[i] + dv).clamp(-l.velocity[i], l.velocity[i]);
            let mut q = self.q[i] + 0.5 * (self.qdot[i] + v) * dt;
            let mut v_out = v;
            if l.position_limited[i] {
                if q > l.upper[i] {
                    q = l.upper[i];
                    v_out = 0.0;
                } else if q < l.lower[i] {
                    q = l.lower[i];
                    v_out = 0.0;
                }
            }
            self.q[i] = q;
            self.qdot[i] = v_out;
        }
    }

    /// The encoder reading: `q` rounded to the resolution.
    pub fn measured(&self) -> JointVector<f64> {
        JointVector::from_fn(|i, _| {
            let r = self.config.resolution[i];
            if r > 0.0 {
                libm::round(self.q[i] / r) * r
            } else {
                self.q[i]
            }
        })
    }
}

/// The object scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scenario {
    /// The object stays put.
    Static,
    /// Translated mid-reach (smoothly, [`SceneConfig::move_offset`] over `move_duration`).
    Moved,
    /// Turned 90° about the vertical mid-reach.
    Rotated,
    /// Held [`SceneConfig::drop_height`] above its table height, released at the event time,
    /// falls under gravity and stops on the table.
    Falling,
    /// The object stays put; the arm gets a sudden joint-position offset at the event time.
    Pushed,
}

impl Scenario {
    /// All scenarios with their names.
    pub const ALL: [(&'static str, Scenario); 5] = [
        ("static", Scenario::Static),
        ("moved", Scenario::Moved),
        ("rotated", Scenario::Rotated),
        ("falling", Scenario::Falling),
        ("pushed", Scenario::Pushed),
    ];

    /// The scenario called `s`.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.iter().find(|(n, _)| *n == s).map(|(_, k)| *k)
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        Self::ALL.iter().find(|(_, k)| *k == self).map(|(n, _)| *n).unwrap_or("")
    }
}

/// Scene settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneConfig {
    /// The object's resting pose origin (m): on the table.
    pub object_home: Vector3<f64>,
    /// The object's yaw at rest (rad).
    pub object_yaw: f64,
    /// Table top height (m): start configurations keep the flange above it.
    pub table_z: f64,
    /// When the scenario's event starts (s).
    pub event_time: f64,
    /// Translation of `moved` (m).
    pub move_offset: Vector3<f64>,
    /// Duration of the move or the turn (s).
    pub move_duration: f64,
    /// Turn of `rotated` about the vertical (rad).
    pub turn_angle: f64,
    /// Release height above `object_home` for `falling` (m).
    pub drop_height: f64,
    /// Gravity (m/s²).
    pub gravity: f64,
    /// Joint offset of `pushed` (rad / m).
    pub push: JointVector<f64>,
    /// Reach tolerance (m).
    pub tolerance: f64,
    /// The simulation gives up after this long (s).
    pub max_time: f64,
    /// Time step (s).
    pub dt: f64,
}

impl Default for SceneConfig {
    fn default() -> Self {
        let mut push = JointVector::zeros();
        push[4] = 0.12;
        push[6] = -0.10;
        push[8] = 0.10;
        Self {
            object_home: Vector3::new(1.0, 0.2, 0.87),
            object_yaw: 0.0,
            table_z: 0.75,
            event_time: 0.5,
            move_offset: Vector3::new(-0.05, 0.2, 0.0),
            move_duration: 0.4,
            turn_angle: core::f64::consts::FRAC_PI_2,
            drop_height: 0.3,
            gravity: 9.81,
            push,
            tolerance: 0.005,
            max_time: 12.0,
            dt: 0.001,
        }
    }
}

/// The object's motion in a scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectSim {
    /// Scenario.
    pub scenario: Scenario,
    /// Scene.
    pub scene: SceneConfig,
    /// Current pose: rotation.
    pub rotation: Rotation3<f64>,
    /// Current pose: origin (m).
    pub position: Vector3<f64>,
    vz: f64,
}

fn smooth(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

impl ObjectSim {
    /// The object at the scenario's initial pose.
    pub fn new(scenario: Scenario, scene: SceneConfig) -> Self {
        let mut o = Self {
            scenario,
            scene,
            rotation: Rotation3::from_axis_angle(&Vector3::z_axis(), scene.object_yaw),
            position: scene.object_home,
            vz: 0.0,
        };
        if scenario == Scenario::Falling {
            o.position.z += scene.drop_height;
        }
        o
    }

    /// The pose at time `t` (call with increasing `t`, every `dt`).
    pub fn advance(&mut self, t: f64, dt: f64) {
        let s = &self.scene;
        let phase = (t - s.event_time) / s.move_duration;
        match self.scenario {
            Scenario::Static | Scenario::Pushed => {}
            Scenario::Moved => self.position = s.object_home + s.move_offset * smooth(phase),
            Scenario::Rotated => {
                self.rotation =
                    Rotation3::from_axis_angle(&Vector3::z_axis(), s.object_yaw + s.turn_angle * smooth(phase))
            }
            Scenario::Falling => {
                if t >= s.event_time && self.position.z > s.object_home.z {
                    self.vz -= s.gravity * dt;
                    self.position.z += self.vz * dt;
                    if self.position.z <= s.object_home.z {
                        self.position.z = s.object_home.z;
                        self.vz = 0.0;
                    }
                }
            }
        }
    }

    /// Whether the scenario's object event (if any) is over at `t`.
    pub fn settled(&self, t: f64) -> bool {
        let s = &self.scene;
        match self.scenario {
            Scenario::Static => true,
            Scenario::Pushed => t > s.event_time,
            Scenario::Moved | Scenario::Rotated => t >= s.event_time + s.move_duration,
            Scenario::Falling => t >= s.event_time && self.position.z <= s.object_home.z,
        }
    }

    /// Whether the object is moving at `t` (counts `object_moves`).
    pub fn moving(&self, t: f64) -> bool {
        match self.scenario {
            Scenario::Static | Scenario::Pushed => false,
            _ => !self.settled(t) && t >= self.scene.event_time,
        }
    }

    /// The pose in the controller's scalar.
    pub fn pose(&self) -> ObjectPose {
        ObjectPose { rotation: nalgebra::convert(self.rotation), position: self.position.cast::<Real>() }
    }

    /// A point given in the object frame, in the world.
    pub fn to_world(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.position + self.rotation * p
    }
}

/// splitmix64 ([`asvm_core::rng::SplitMix`]): the deterministic generator of start
/// configurations.
pub use asvm_core::rng::SplitMix;

/// A random start: arm joints uniform within `fraction` of their ranges (base at the origin),
/// drawn until the flange is `min_dist..max_dist` from `target` and at least 5 cm above the
/// table. `None` after 100 000 draws.
pub fn random_start(
    params: &RobotParams<f64>,
    rng: &mut SplitMix,
    target: &Vector3<f64>,
    table_z: f64,
    (min_dist, max_dist): (f64, f64),
    fraction: f64,
) -> Option<JointVector<f64>> {
    let l = &params.limits;
    for _ in 0..100_000 {
        let mut q = JointVector::zeros();
        for i in 3..DOF {
            let mid = 0.5 * (l.lower[i] + l.upper[i]);
            let half = 0.5 * (l.upper[i] - l.lower[i]) * fraction;
            q[i] = mid + half * (2.0 * rng.uniform() - 1.0);
        }
        let p = forward_kinematics(params, &q).position;
        let d = (p - target).norm();
        if d >= min_dist && d <= max_dist && p.z > table_z + 0.05 {
            return Some(q);
        }
    }
    None
}

/// One simulated cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time (s).
    pub t: f64,
    /// True joint positions.
    pub q: JointVector<f64>,
    /// The command of this cycle.
    pub qdot_cmd: JointVector<f64>,
    /// Flange position (world, m).
    pub ee: Vector3<f64>,
    /// Object origin (world, m).
    pub object: Vector3<f64>,
    /// Object yaw (rad).
    pub object_yaw: f64,
    /// The winning class.
    pub winner: Option<usize>,
    /// Controller state.
    pub state: State,
    /// Distance to the nearest grasp point (m) and its class.
    pub nearest: (f64, usize),
}

/// The summary of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The class reached within the tolerance (after the object settled), if any.
    pub reached: Option<usize>,
    /// Distance to the nearest grasp point at the end (m).
    pub final_error_m: f64,
    /// Time of the reach, or of the end of the run (s).
    pub time_s: f64,
    /// How often the winning class changed.
    pub winner_changes: u32,
    /// Object move events (1 for moved, rotated, falling).
    pub object_moves: u32,
    /// Smallest distance of a position-limited joint to its limit over the run (rad or m).
    pub min_joint_limit_margin_rad: f64,
    /// Largest `|q̇_cmd_i| / limit_i`, and of the servos' `|q̇_i| / limit_i`.
    pub max_velocity_ratio: f64,
    /// Commands with a non-finite entry.
    pub nonfinite_commands: u32,
    /// Steps in which the IK hit an iteration cap ([`asvm_firmware::robot::IkWork::capped`]).
    pub ik_capped_steps: u32,
    /// The most Jacobi sweeps ([`asvm_firmware::robot::IkWork::sweeps`]) and solves of any one step.
    pub ik_max_work: (u8, u8),
    /// The controller's winner at the first cycle after the object settled (for
    /// moved/rotated/falling); it keeps its last winner within the hysteresis band.
    pub winner_after_event: Option<usize>,
    /// The region the flange is in after the event: argmax_m h_m of its object-frame position
    /// (the model's partition, without hysteresis) at the first cycle after the object settled
    /// at which the flange moves relative to the object no faster than the DS speed cap
    /// ([`ControllerConfig::max_speed`]), i.e. once the motion the object's move forced on it
    /// is over.
    pub region_after_event: Option<usize>,
    /// The winner at the first cycle.
    pub first_winner: Option<usize>,
    /// The controller's final state.
    pub final_state: State,
    /// Cycles simulated.
    pub cycles: u64,
}

pub use asvm_firmware::controller::{controller_params, SOFT_LIMIT_MARGIN};

/// The lock-step simulation: `model` (f32, object frame), the robot at rest at `q0`, the
/// object in `scenario`. Runs until a grasp point is reached (after the object settled) or
/// `scene.max_time`; calls `on_sample` every cycle. The controller gets `params` with the
/// position limits moved [`SOFT_LIMIT_MARGIN`] inside.
#[allow(clippy::too_many_arguments)]
pub fn simulate<const M: usize, const S: usize, const K: usize>(
    model: &Model<Real, 3, M, S, K>,
    params: &RobotParams<f64>,
    servo: ServoConfig,
    scene: SceneConfig,
    scenario: Scenario,
    q0: JointVector<f64>,
    config: ControllerConfig,
    ik: IkConfig<Real>,
    mut on_sample: impl FnMut(&Sample),
) -> Outcome {
    let params32 = controller_params(params);
    let mut ctl = Controller::new(model, params32, ik, config);
    let mut servos = Servos::new(servo, *params, q0);
    let mut object = ObjectSim::new(scenario, scene);
    let grasp: [Vector3<f64>; M] = core::array::from_fn(|m| {
        model
            .classes
            .get(m)
            .map(|c| Vector3::new(c.attractor[0] as f64, c.attractor[1] as f64, c.attractor[2] as f64))
            .unwrap_or_else(Vector3::zeros)
    });
    let n_classes = model.classes.len();
    let mut out = Outcome {
        reached: None,
        final_error_m: f64::INFINITY,
        time_s: 0.0,
        winner_changes: 0,
        object_moves: 0,
        min_joint_limit_margin_rad: f64::INFINITY,
        max_velocity_ratio: 0.0,
        nonfinite_commands: 0,
        ik_capped_steps: 0,
        ik_max_work: (0, 0),
        winner_after_event: None,
        region_after_event: None,
        first_winner: None,
        final_state: State::Idle,
        cycles: 0,
    };
    ctl.start();
    let mut last_winner: Option<usize> = None;
    let mut was_moving = false;
    let mut last_rel: Option<Vector3<f64>> = None;
    let mut pushed = false;
    let steps = libm::ceil(scene.max_time / scene.dt) as u64;
    for k in 0..=steps {
        let t = k as f64 * scene.dt;
        object.advance(t, scene.dt);
        let moving = object.moving(t);
        if moving && !was_moving {
            out.object_moves += 1;
        }
        was_moving = moving;
        if scenario == Scenario::Pushed && !pushed && t >= scene.event_time {
            pushed = true;
            let l = &params.limits;
            for i in 0..DOF {
                let mut q = servos.q[i] + scene.push[i];
                if l.position_limited[i] {
                    q = q.clamp(l.lower[i] + 0.02, l.upper[i] - 0.02);
                }
                servos.q[i] = q;
            }
        }
        let fb = JointFeedback::fresh(servos.measured().cast::<Real>());
        let step = ctl.step(Instant::from_micros(libm::round(t * 1e6) as u64), &fb, &object.pose());
        if let Some(w) = step.ik {
            out.ik_capped_steps += u32::from(w.capped);
            out.ik_max_work = (out.ik_max_work.0.max(w.sweeps), out.ik_max_work.1.max(w.solves));
        }
        let cmd: JointVector<f64> = step.qdot.cast();
        if cmd.iter().any(|v| !v.is_finite()) {
            out.nonfinite_commands += 1;
        }
        if let Some(w) = step.winner {
            if out.first_winner.is_none() {
                out.first_winner = Some(w);
            }
            if last_winner.is_some_and(|l| l != w) {
                out.winner_changes += 1;
            }
            last_winner = Some(w);
        }
        let l = &params.limits;
        for i in 0..DOF {
            let r = (cmd[i].abs() / l.velocity[i]).max(servos.qdot[i].abs() / l.velocity[i]);
            if r > out.max_velocity_ratio || r.is_nan() {
                out.max_velocity_ratio = r;
            }
            if l.position_limited[i] && i >= 3 {
                let m = (servos.q[i] - l.lower[i]).min(l.upper[i] - servos.q[i]);
                if m < out.min_joint_limit_margin_rad {
                    out.min_joint_limit_margin_rad = m;
                }
            }
        }
        let ee = forward_kinematics(params, &servos.q).position;
        let mut nearest = (f64::INFINITY, 0usize);
        for (m, g) in grasp.iter().enumerate().take(n_classes) {
            let d = (ee - object.to_world(g)).norm();
            if d < nearest.0 {
                nearest = (d, m);
            }
        }
        let settled = object.settled(t);
        if settled && out.winner_after_event.is_none() && scenario != Scenario::Static {
            out.winner_after_event = step.winner;
        }
        // The region after the event: where the flange is once the object has settled and the
        // flange, carried along by the object's motion, moves relative to it no faster than the
        // DS's speed cap again.
        let rel = object.rotation.inverse() * (ee - object.position);
        let rel_speed = last_rel.map_or(f64::INFINITY, |p: Vector3<f64>| (rel - p).norm() / scene.dt);
        last_rel = Some(rel);
        if settled
            && out.region_after_event.is_none()
            && scenario != Scenario::Static
            && rel_speed <= config.max_speed as f64
        {
            out.region_after_event =
                model.evaluate(&[rel.x as Real, rel.y as Real, rel.z as Real]).ok().map(|e| e.winner);
        }
        on_sample(&Sample {
            t,
            q: servos.q,
            qdot_cmd: cmd,
            ee,
            object: object.position,
            object_yaw: object.rotation.euler_angles().2,
            winner: step.winner,
            state: step.state,
            nearest,
        });
        out.final_error_m = nearest.0;
        out.time_s = t;
        out.cycles = k + 1;
        out.final_state = step.state;
        if settled && nearest.0 < scene.tolerance {
            out.reached = Some(nearest.1);
            break;
        }
        if matches!(step.state, State::Fault | State::Idle) {
            break;
        }
        servos.step(&cmd, scene.dt);
    }
    out
}
