//! The controller-step benchmark's setup, shared by the host bench (`firmware-sim/benches`) and
//! the bare-metal one (`firmware-sim/m4-bench`, through `#[path]`): the default robot and IK, a
//! synthetic 3-class model of 100 support vectors in all (33 + 33 + 34, N = 3) placed around the
//! flange's position in the object frame (so no kernel term underflows to a skipped zero), and
//! a static object.
#![allow(dead_code)]

use asvm_core::Model;
use asvm_firmware::controller::{Controller, ControllerConfig, Instant, JointFeedback, ObjectPose, StepOutput};
use asvm_firmware::robot::{forward_kinematics, IkConfig, JointVector, RobotParams};
use nalgebra::{Rotation3, Vector3};

use super::synth;

/// Capacities of the step's model: M = 3, S = 34, K = 1.
pub type CtlModel = Model<f32, 3, 3, 34, 1>;

/// Support vectors per class (100 in all).
pub const COUNTS: [usize; 3] = [33, 33, 34];

/// The start configuration (as in the controller's allocation test).
pub const Q0: [f32; 10] = [0.0, 0.0, 0.0, 0.3, 0.6, -0.2, -1.2, 0.1, 0.8, 0.0];

/// A static object in front of the robot.
pub fn object() -> ObjectPose {
    ObjectPose { rotation: Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3), position: Vector3::new(1.0, 0.2, 0.87) }
}

/// The model: its support vectors fill a box from the object's origin to past the flange.
pub fn model() -> CtlModel {
    let params = RobotParams::<f32>::lwr4_omnirob();
    let q = JointVector::from_column_slice(&Q0);
    let pose = forward_kinematics(&params, &q);
    let obj = object();
    let rel = obj.rotation.inverse() * (pose.position - obj.position);
    let x = [rel.x as f64, rel.y as f64, rel.z as f64];
    let r = libm::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    let half = 0.5 * r + 0.05;
    let scene = synth::Scene { centre: x.map(|v| 0.5 * v), half, sigma: half / 3.0 };
    synth::model(11, &COUNTS, &scene)
}

/// A started controller on `model`.
pub fn controller(model: &CtlModel) -> Controller<'_, 3, 34, 1> {
    let mut c =
        Controller::new(model, RobotParams::lwr4_omnirob(), IkConfig::lwr4_omnirob(), ControllerConfig::default());
    c.start();
    c
}

/// The closed loop around the step: q integrates the command (an ideal servo), time advances
/// 1 ms per step.
pub struct Loop {
    pub q: JointVector<f32>,
    pub k: u32,
    pub object: ObjectPose,
}

impl Loop {
    pub fn new() -> Self {
        Loop { q: JointVector::from_column_slice(&Q0), k: 0, object: object() }
    }

    /// The inputs of the next step.
    pub fn inputs(&self) -> (Instant, JointFeedback) {
        (Instant::from_micros(u64::from(self.k) * 1000), JointFeedback::fresh(self.q))
    }

    /// Applies a step's output.
    pub fn advance(&mut self, out: &StepOutput) {
        self.q += out.qdot * 0.001;
        self.k += 1;
    }
}
