//! The controller's states and its coordinated stop: E-stop, stale feedback, non-finite inputs,
//! time that does not advance, requested stop, reset.

mod ctl_common;

use asvm_firmware::controller::{Controller, ControllerConfig, FaultReason, Instant, JointFeedback, ObjectPose, State};
use asvm_firmware::robot::{forward_kinematics, IkConfig, JointVector, RobotParams};
use nalgebra::{Rotation3, Vector3};

fn q0() -> JointVector<f32> {
    JointVector::from_column_slice(&[0.0, 0.0, 0.0, 0.3, 0.6, -0.2, -1.2, 0.1, 0.8, 0.0])
}

/// `t` seconds as the controller's clock.
fn at(t: f64) -> Instant {
    Instant::from_micros((t * 1e6).round() as u64)
}

fn object() -> ObjectPose {
    ObjectPose { rotation: Rotation3::identity(), position: Vector3::new(1.0, 0.2, 0.87) }
}

/// Runs `n` cycles from `t`, integrating q by the command; returns the last output.
fn run(
    c: &mut Controller<'_, 4, 4, 1>,
    q: &mut JointVector<f32>,
    t: &mut f64,
    n: usize,
) -> asvm_firmware::controller::StepOutput {
    let mut last = None;
    for _ in 0..n {
        *t += 0.001;
        let o = c.step(at(*t), &JointFeedback::fresh(*q), &object());
        *q += o.qdot * 0.001;
        last = Some(o);
    }
    last.unwrap()
}

#[test]
fn idle_until_started_then_moves() {
    let m = ctl_common::model();
    let mut c = Controller::new(&m, RobotParams::lwr4_omnirob(), IkConfig::lwr4_omnirob(), ControllerConfig::default());
    let (mut q, mut t) = (q0(), 0.0);
    let o = run(&mut c, &mut q, &mut t, 10);
    assert_eq!(o.state, State::Idle);
    assert_eq!(o.qdot, JointVector::zeros());
    assert!(c.start());
    let o = run(&mut c, &mut q, &mut t, 300);
    assert_eq!(o.state, State::Running);
    assert!(o.winner.is_some());
    assert!(o.qdot.norm() > 1e-3);
}

fn running() -> (ctl_common::TestModel, JointVector<f32>, f64) {
    (ctl_common::model(), q0(), 0.0)
}

#[test]
fn estop_is_a_coordinated_path_keeping_stop_then_latched_fault() {
    let (m, mut q, mut t) = running();
    let mut c = Controller::new(&m, RobotParams::lwr4_omnirob(), IkConfig::lwr4_omnirob(), ControllerConfig::default());
    c.start();
    let before = run(&mut c, &mut q, &mut t, 400).qdot;
    assert!(before.norm() > 1e-2);
    c.estop(at(t));
    assert_eq!(c.state(), State::Stopping);
    assert_eq!(c.fault(), Some(FaultReason::EStop));
    let mut stopped_at = None;
    for k in 0..400 {
        let o = run(&mut c, &mut q, &mut t, 1);
        // Every joint is the same fraction of its pre-stop command.
        let f = o.qdot.dot(&before) / before.norm_squared();
        assert!((o.qdot - before * f).norm() <= 1e-5 * before.norm() + 1e-7, "cycle {k}: not a common scale");
        assert!((0.0..=1.0 + 1e-6).contains(&f));
        if o.qdot == JointVector::zeros() && stopped_at.is_none() {
            stopped_at = Some(k);
        }
    }
    let k = stopped_at.expect("stopped");
    assert!((95..=310).contains(&k), "stopped after {k} cycles");
    assert_eq!(c.state(), State::Fault);
    // Latched: start does nothing until reset.
    assert!(!c.start());
    assert_eq!(run(&mut c, &mut q, &mut t, 50).qdot, JointVector::zeros());
    assert!(c.reset());
    assert_eq!(c.state(), State::Idle);
    assert!(c.start());
    assert_eq!(run(&mut c, &mut q, &mut t, 5).state, State::Running);
}

#[test]
fn stale_feedback_three_cycles_stops() {
    let (m, mut q, mut t) = running();
    let mut c = Controller::new(&m, RobotParams::lwr4_omnirob(), IkConfig::lwr4_omnirob(), ControllerConfig::default());
    c.start();
    run(&mut c, &mut q, &mut t, 200);
    let mut fb = JointFeedback::fresh(q);
    fb.fresh[5] = false;
    // Two stale cycles are tolerated.
    for _ in 0..2 {
        t += 0.001;
        assert_eq!(c.step(at(t), &fb, &object()).state, State::Running);
    }
    t += 0.001;
    let o = c.step(at(t), &JointFeedback::fresh(q), &object());
    assert_eq!(o.state, State::Running, "a fresh cycle resets the count");
    for k in 0..3 {
        t += 0.001;
        let o = c.step(at(t), &fb, &object());
        assert_eq!(o.state, if k < 2 { State::Running } else { State::Stopping });
    }
    assert_eq!(c.fault(), Some(FaultReason::StaleFeedback(5)));
    run(&mut c, &mut q, &mut t, 400);
    assert_eq!(c.state(), State::Fault);
}

#[test]
fn non_finite_inputs_and_bad_time_fault() {
    for case in 0..4 {
        let (m, mut q, mut t) = running();
        let mut c =
            Controller::new(&m, RobotParams::lwr4_omnirob(), IkConfig::lwr4_omnirob(), ControllerConfig::default());
        c.start();
        run(&mut c, &mut q, &mut t, 100);
        let mut fb = JointFeedback::fresh(q);
        let mut obj = object();
        let mut now = t + 0.001;
        match case {
            0 => fb.q[4] = f32::NAN,
            1 => obj.position.x = f32::INFINITY,
            2 => now = t - 0.001,
            _ => now = t,
        }
        let o = c.step(at(now), &fb, &obj);
        assert_eq!(o.state, State::Stopping, "case {case}");
        assert!(o.qdot.iter().all(|v| v.is_finite()));
        let expect = if case >= 2 { FaultReason::BadTime } else { FaultReason::NonFiniteInput };
        assert_eq!(c.fault(), Some(expect), "case {case}");
        t += 0.001;
        run(&mut c, &mut q, &mut t, 400);
        assert_eq!(c.state(), State::Fault);
    }
}

#[test]
fn requested_stop_ends_idle_without_fault() {
    let (m, mut q, mut t) = running();
    let mut c = Controller::new(&m, RobotParams::lwr4_omnirob(), IkConfig::lwr4_omnirob(), ControllerConfig::default());
    c.start();
    run(&mut c, &mut q, &mut t, 300);
    assert!(c.request_stop(at(t)));
    let o = run(&mut c, &mut q, &mut t, 400);
    assert_eq!(o.state, State::Idle);
    assert_eq!(c.fault(), None);
    assert_eq!(o.qdot, JointVector::zeros());
}

#[test]
fn orientation_is_held_while_reaching() {
    let (m, mut q, mut t) = running();
    let params = RobotParams::<f32>::lwr4_omnirob();
    let r0 = forward_kinematics(&params, &q).rotation;
    let mut c = Controller::new(&m, params, IkConfig::lwr4_omnirob(), ControllerConfig::default());
    c.start();
    run(&mut c, &mut q, &mut t, 3000);
    let r1 = forward_kinematics(&params, &q).rotation;
    assert!(r0.angle_to(&r1) < 0.05, "orientation drifted {} rad", r0.angle_to(&r1));
}

/// After a day of operation 1 ms steps are still distinct and advancing (the controller's time is
/// integer µs: in f32 seconds they stop being distinct after about 4.6 h, a false `BadTime`
/// fault), and the stop ramp still takes its time.
#[test]
fn a_day_of_operation_keeps_time_advancing() {
    let m = ctl_common::model();
    let mut c = Controller::new(&m, RobotParams::lwr4_omnirob(), IkConfig::lwr4_omnirob(), ControllerConfig::default());
    let q = q0();
    let day = Instant::from_micros(24 * 3600 * 1_000_000);
    let ms = |k: u64| day + asvm_firmware::time::Duration::from_millis(k);
    for k in 0..2000 {
        let o = c.step(ms(k), &JointFeedback::fresh(q), &object());
        assert_ne!(o.state, State::Fault, "cycle {k}: {:?}", c.fault());
    }
    assert!(c.fault().is_none());
    c.start();
    let mut q = q;
    for k in 2000..2400 {
        q += c.step(ms(k), &JointFeedback::fresh(q), &object()).qdot * 0.001;
    }
    c.estop(ms(2400));
    let mut stopped_at = None;
    for k in 2401..3000 {
        if c.step(ms(k), &JointFeedback::fresh(q), &object()).state == State::Fault {
            stopped_at = Some(k - 2400);
            break;
        }
    }
    let ramp = stopped_at.expect("the E-stop ramp never ended");
    // 0.2 s, or longer where a joint's acceleration limit needs it (at most |q̇|/a ≤ 0.4 s here).
    assert!((200..=400).contains(&ramp), "ramp of {ramp} ms");
}
