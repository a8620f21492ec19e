//! The full velocity-IK step: reference solution, null-space motion, velocity / acceleration /
//! position limits over simulated runs, direction under saturation, and non-finite input.

mod kin_common;

use asvm_firmware::robot::limits::{self, AccelShaping};
use asvm_firmware::robot::orientation::hold_orientation_twist;
use asvm_firmware::robot::{
    forward_kinematics, ik_step, jacobian, stop_step, IkConfig, IkError, JointVector, RobotParams, Twist, DOF,
};
use kin_common::{cases, max_abs_diff, Rng};
use proptest::prelude::*;

const DT: f64 = 1e-3;

fn params() -> RobotParams<f64> {
    RobotParams::default()
}

/// Acceleration limits so large that neither they nor the braking bounds act.
fn unlimited_accel() -> RobotParams<f64> {
    let mut p = params();
    p.limits.acceleration = JointVector::repeat(1e9);
    p
}

fn check_limits(
    p: &RobotParams<f64>,
    qdot: &JointVector<f64>,
    prev: &JointVector<f64>,
    dt: f64,
) -> Result<(), TestCaseError> {
    let l = &p.limits;
    for i in 0..DOF {
        prop_assert!(qdot[i].is_finite());
        prop_assert!(qdot[i].abs() <= l.velocity[i], "joint {i}: |{}| > {}", qdot[i], l.velocity[i]);
        let step = l.acceleration[i] * dt;
        prop_assert!(
            (qdot[i] - prev[i]).abs() <= step * (1.0 + 1e-12),
            "joint {i}: accel {} > {step}",
            (qdot[i] - prev[i]).abs()
        );
    }
    prop_assert!(qdot[0].hypot(qdot[1]) <= l.base_planar_speed * (1.0 + 1e-12));
    Ok(())
}

#[test]
fn ik_step_reproduces_reference_dls_when_no_limit_is_active() {
    let mut config = IkConfig::<f64> { null_space_gain: JointVector::zeros(), ..IkConfig::default() };
    for (k, c) in cases().iter().enumerate() {
        config.dls.weights = c.weights();
        config.dls.eps = c.eps;
        config.dls.lambda_max = c.lam_max;
        // Previous command = the answer, so the acceleration limit has nothing to do.
        let out = ik_step(&params(), &config, &c.q(), &c.xdot(), &c.qdot(), DT).unwrap();
        assert_eq!(out.accel, AccelShaping::Inactive, "case {k}");
        assert_eq!(out.scale, 1.0, "case {k}");
        assert!((out.lambda2 - c.lambda2).abs() < 1e-15);
        let e = max_abs_diff(&out.qdot, &c.qdot());
        assert!(e < 1e-10, "case {k}: {e:e}");
    }
}

#[test]
fn f32_ik_step_is_close_to_f64() {
    let (p64, p32) = (params(), RobotParams::<f32>::default());
    let (c64, c32) = (IkConfig::<f64>::default(), IkConfig::<f32>::default());
    let mut worst = 0.0f64;
    for c in cases() {
        let a = ik_step(&p64, &c64, &c.q(), &c.xdot(), &c.qdot(), DT).unwrap();
        let b = ik_step(&p32, &c32, &c.q().cast(), &c.xdot().cast(), &c.qdot().cast(), DT as f32).unwrap();
        worst = worst.max(max_abs_diff(&a.qdot, &b.qdot.cast()));
    }
    println!("f32 vs f64 IK step worst |Δq̇| = {worst:e}");
    assert!(worst < 1e-4, "{worst:e}");
}

#[test]
fn null_space_motion_keeps_task_and_moves_toward_mid_range() {
    let p = unlimited_accel();
    let config = IkConfig::<f64>::default();
    let k = config.null_space_gain;
    let mut rng = Rng(11);
    let mut tested = 0;
    for _ in 0..10_000 {
        if tested == 100 {
            break;
        }
        let q = rng.configuration(&p);
        let j = jacobian(&p, &q);
        let xdot = Twist::from_fn(|_, _| rng.uniform(-0.05, 0.05));
        let out = ik_step(&p, &config, &q, &xdot, &JointVector::zeros(), DT).unwrap();
        if out.lambda2 > 0.0 || out.scale < 1.0 {
            continue;
        }
        tested += 1;
        assert!((j * out.qdot - xdot).norm() < 1e-10, "task disturbed: {:e}", (j * out.qdot - xdot).norm());

        // With no task, the motion descends H = ½ Σ k_i (q_i − mid_i)².
        let rest = ik_step(&p, &config, &q, &Twist::zeros(), &JointVector::zeros(), DT).unwrap();
        let grad = k.component_mul(&(q - p.mid_range()));
        assert!(grad.dot(&rest.qdot) < 0.0, "dH/dt = {}", grad.dot(&rest.qdot));
        assert!((j * rest.qdot).norm() < 1e-10);
    }
    assert_eq!(tested, 100, "too few unconstrained configurations");
}

/// Braking alone, joint-space: pushing one joint outward at full speed from rest, it stops before
/// the limit, gets within 1e-3 of it, and never brakes harder than its acceleration limit.
#[test]
fn braking_bound_stops_at_the_limit_without_overshoot() {
    let p = params();
    let l = &p.limits;
    for j in 3..DOF {
        for dir in [-1.0, 1.0] {
            let mut q = p.mid_range();
            let limit = if dir > 0.0 { l.upper[j] } else { l.lower[j] };
            q[j] = limit - dir * 0.6;
            let mut desired = JointVector::zeros();
            desired[j] = dir * l.velocity[j];
            let mut prev = JointVector::zeros();
            for _ in 0..3000 {
                let b = limits::velocity_box(l, &q, DT);
                let s = limits::common_scale(&desired, &b);
                let (c, _) = limits::shape_acceleration(&desired, s, &prev, &b, l, DT);
                assert!((c[j] - prev[j]).abs() <= l.acceleration[j] * DT * (1.0 + 1e-12));
                assert!(c[j].abs() <= l.velocity[j]);
                q += c * DT;
                prev = c;
                assert!(dir * (q[j] - limit) <= 1e-12, "joint {j} past its limit by {:e}", dir * (q[j] - limit));
            }
            assert!((q[j] - limit).abs() < 1e-3, "joint {j} stopped {:e} short", (q[j] - limit).abs());
            assert!(prev[j].abs() < 1e-9);
        }
    }
}

#[test]
fn stop_step_is_path_keeping_and_within_acceleration_limits() {
    let p = params();
    let mut prev = JointVector::from_fn(|i, _| 0.8 * p.limits.velocity[i] * if i % 2 == 0 { 1.0 } else { -0.6 });
    prev[0] = 0.3;
    prev[1] = -0.3;
    let start = prev;
    for _ in 0..1000 {
        let c = stop_step(&p, &prev, DT).unwrap();
        for i in 0..DOF {
            assert!((c[i] - prev[i]).abs() <= p.limits.acceleration[i] * DT * (1.0 + 1e-12));
        }
        // Same direction as the motion it stops.
        assert!((c - start * (c.dot(&start) / start.norm_squared())).norm() <= 1e-12);
        prev = c;
    }
    assert_eq!(prev, JointVector::zeros());
}

#[test]
fn errors_on_bad_time_step_and_bad_settings() {
    let (p, cfg, q) = (params(), IkConfig::<f64>::default(), JointVector::zeros());
    let t = Twist::zeros();
    assert_eq!(ik_step(&p, &cfg, &q, &t, &q, 0.0), Err(IkError::BadTimeStep));
    assert_eq!(ik_step(&p, &cfg, &q, &t, &q, -1e-3), Err(IkError::BadTimeStep));
    let mut bad = cfg;
    bad.dls.weights[4] = 0.0;
    assert_eq!(ik_step(&p, &bad, &q, &t, &q, DT), Err(IkError::BadConfig));
    let mut bad = cfg;
    bad.null_space_gain[4] = -1.0;
    assert_eq!(ik_step(&p, &bad, &q, &t, &q, DT), Err(IkError::BadConfig));
    let mut badp = p;
    badp.limits.acceleration[5] = f64::NAN;
    assert!(matches!(ik_step(&badp, &cfg, &q, &t, &q, DT), Err(IkError::Params(_))));
    let mut badp = p;
    badp.dh[2].d = f64::INFINITY;
    assert!(matches!(ik_step(&badp, &cfg, &q, &t, &q, DT), Err(IkError::Params(_))));
}

fn arm_near_limits() -> impl Strategy<Value = (JointVector<f64>, usize, bool)> {
    let p = params();
    (proptest::collection::vec(0.0f64..1.0, DOF), 3usize..DOF, any::<bool>(), 0.02f64..0.4).prop_map(
        move |(u, j, up, gap)| {
            let l = &p.limits;
            let mut q = JointVector::from_fn(|i, _| match i {
                0 | 1 => 2.0 * u[i] - 1.0,
                2 => 6.0 * u[i] - 3.0,
                _ => l.lower[i] + 0.1 + (l.upper[i] - l.lower[i] - 0.2) * u[i],
            });
            q[j] = if up { l.upper[j] - gap } else { l.lower[j] + gap };
            (q, j, up)
        },
    )
}

fn finite_twist(scale: f64) -> impl Strategy<Value = Twist<f64>> {
    proptest::collection::vec(-scale..scale, 6).prop_map(|v| Twist::from_column_slice(&v))
}

/// A previous command inside the velocity limits (and the planar base speed).
fn feasible_previous() -> impl Strategy<Value = JointVector<f64>> {
    let p = params();
    proptest::collection::vec(-1.0f64..1.0, DOF).prop_map(move |u| {
        let mut v = JointVector::from_fn(|i, _| u[i] * p.limits.velocity[i]);
        let n = v[0].hypot(v[1]);
        if n > p.limits.base_planar_speed {
            v[0] *= p.limits.base_planar_speed / n;
            v[1] *= p.limits.base_planar_speed / n;
        }
        v
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    /// One step from any state: velocity and acceleration limits hold, the output is finite.
    #[test]
    fn single_step_respects_velocity_and_acceleration_limits(
        (q, _, _) in arm_near_limits(),
        twist in finite_twist(3.0),
        prev in feasible_previous(),
        dt in 1e-4f64..2e-2,
    ) {
        let p = params();
        let out = ik_step(&p, &IkConfig::default(), &q, &twist, &prev, dt).unwrap();
        check_limits(&p, &out.qdot, &prev, dt)?;
    }

    /// A few hundred 1 ms steps toward a target that needs a joint beyond its limit: no joint
    /// passes a position limit, and velocity and acceleration limits hold at every step.
    #[test]
    fn simulated_run_never_passes_a_position_limit((q0, j, up) in arm_near_limits(), gain in 1.0f64..10.0) {
        let p = params();
        let cfg = IkConfig::default();
        let l = &p.limits;
        let mut beyond = q0;
        beyond[j] = if up { l.upper[j] + 0.5 } else { l.lower[j] - 0.5 };
        let target = forward_kinematics(&p, &beyond);

        let (mut q, mut prev) = (q0, JointVector::zeros());
        let mut closest = f64::INFINITY;
        for _ in 0..400 {
            let pose = forward_kinematics(&p, &q);
            let twist = hold_orientation_twist(&((target.position - pose.position) * gain), &target.rotation, &pose.rotation, gain);
            let out = ik_step(&p, &cfg, &q, &twist, &prev, DT).unwrap();
            check_limits(&p, &out.qdot, &prev, DT)?;
            q += out.qdot * DT;
            prev = out.qdot;
            for i in 0..DOF {
                if l.position_limited[i] {
                    prop_assert!(q[i] <= l.upper[i] + 1e-12 && q[i] >= l.lower[i] - 1e-12,
                        "joint {i} at {} outside [{}, {}]", q[i], l.lower[i], l.upper[i]);
                    closest = closest.min((l.upper[i] - q[i]).min(q[i] - l.lower[i]));
                }
            }
        }
        prop_assert!(closest.is_finite());
    }

    /// Saturated request at a non-singular pose, from rest: every step keeps the flange velocity
    /// parallel to the request (J q̇ = s·ẋ with s > 0), also while the acceleration limit ramps.
    /// The request is `overshoot` times faster than any command within the velocity limits can
    /// move the flange (‖J q̇‖ ≤ σ_max(J)·‖q̇_max‖), so it must saturate.
    #[test]
    fn saturation_keeps_the_flange_direction(seed in any::<u64>(), twist in finite_twist(1.0), overshoot in 1.2f64..3.0) {
        let p = params();
        let cfg = IkConfig::default();
        let mut rng = Rng(seed);
        let mut q = rng.configuration(&p);
        for i in 3..DOF {
            q[i] *= 0.7;
        }
        prop_assume!(twist.norm() > 1e-3);
        let j = jacobian(&p, &q);
        let reachable = j.singular_values().max() * p.limits.velocity.norm();
        let xdot = twist * (overshoot * reachable / twist.norm());
        let mut prev = JointVector::zeros();
        let mut last = None;
        for _ in 0..1500 {
            let out = ik_step(&p, &cfg, &q, &xdot, &prev, DT).unwrap();
            prop_assume!(out.lambda2 == 0.0);
            let v = j * out.qdot;
            let along = v.dot(&xdot) / xdot.norm_squared();
            prop_assert!(along > 0.0);
            prop_assert!((v - xdot * along).norm() <= 1e-9 * v.norm(), "off-direction {:e}", (v - xdot * along).norm() / v.norm());
            prop_assert!(out.direction_kept(), "{:?}", out.accel);
            prev = out.qdot;
            last = Some(out);
        }
        let last = last.unwrap();
        prop_assert!(last.scale < 1.0, "request should saturate");
        prop_assert_eq!(last.accel, AccelShaping::Inactive);
    }

    /// Any NaN or infinity in q, the twist, the previous command or dt is an error.
    #[test]
    fn non_finite_input_is_an_error(
        (q, _, _) in arm_near_limits(),
        twist in finite_twist(1.0),
        prev in feasible_previous(),
        which in 0usize..(DOF + 6 + DOF + 1),
        bad in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)],
    ) {
        let (mut q, mut twist, mut prev, mut dt) = (q, twist, prev, DT);
        match which {
            i if i < DOF => q[i] = bad,
            i if i < DOF + 6 => twist[i - DOF] = bad,
            i if i < 2 * DOF + 6 => prev[i - DOF - 6] = bad,
            _ => dt = bad,
        }
        let r = ik_step(&params(), &IkConfig::default(), &q, &twist, &prev, dt);
        prop_assert_eq!(r, Err(IkError::NonFiniteInput));
        if (DOF + 6..2 * DOF + 6).contains(&which) {
            prop_assert_eq!(stop_step(&params(), &prev, DT), Err(IkError::NonFiniteInput));
        }
    }

    /// Finite but absurd input (huge twists, positions far outside the limits, huge dt) gives a
    /// finite, limited command or an error, never a panic or a non-finite command.
    #[test]
    fn extreme_finite_input_never_gives_a_non_finite_command(
        q in proptest::collection::vec(-1e12f64..1e12, DOF),
        twist in proptest::collection::vec(-1e300f64..1e300, 6),
        prev in feasible_previous(),
        dt in prop_oneof![Just(1e-300), Just(1e300), 1e-6f64..1.0],
    ) {
        let p = params();
        let q = JointVector::from_column_slice(&q);
        let twist = Twist::from_column_slice(&twist);
        if let Ok(out) = ik_step(&p, &IkConfig::default(), &q, &twist, &prev, dt) {
            prop_assert!(out.qdot.iter().all(|v| v.is_finite()));
            for i in 0..DOF {
                prop_assert!(out.qdot[i].abs() <= p.limits.velocity[i]);
            }
        }
    }
}

/// A task that drives one arm joint into its position limit: the step holds that joint and does
/// the task with the other nine, instead of scaling every joint down to the blocked joint's
/// braking speed (0 at the limit). Without holding the common factor is below 0.05; with it it
/// is above 0.1 and the flange moves in exactly the requested direction at that fraction of the
/// requested speed.
#[test]
fn a_joint_at_its_limit_is_held_and_the_others_do_the_task() {
    let p = params();
    let ik = IkConfig::<f64>::default();
    let mut rng = Rng(21);
    let (mut tried, mut exact) = (0, 0);
    for _ in 0..200 {
        let mut q = rng.configuration(&p);
        let i = 3 + (rng.next_u64() % 7) as usize;
        q[i] = p.limits.upper[i];
        let j = jacobian(&p, &q);
        // Mostly joint i's own motion, toward the limit, at a modest speed.
        let col: Twist<f64> = j.column(i).into_owned();
        let twist = col * (0.05 / col.norm());
        let bounds = limits::velocity_box(&p.limits, &q, DT);
        let mid = p.mid_range();
        let z = JointVector::from_fn(|k, _| -ik.null_space_gain[k] * (q[k] - mid[k]) / ik.dls.weights[k]);
        let plain = asvm_firmware::robot::dls::solve_with_null_space(&j, &twist, &z, &ik.dls).unwrap();
        let plain_scale = limits::common_scale(&plain.qdot, &bounds);
        if plain_scale >= 0.05 || plain.sigma_min.is_some() {
            continue; // the plain solution is not blocked by joint i here, or J is near singular
        }
        tried += 1;
        // Repeated steps at the same pose, so the acceleration limits have caught up.
        let mut prev = JointVector::zeros();
        let mut out = ik_step(&p, &ik, &q, &twist, &prev, DT).unwrap();
        for _ in 0..2000 {
            out = ik_step(&p, &ik, &q, &twist, &prev, DT).unwrap();
            prev = out.qdot;
        }
        assert!(out.held & (1 << i) != 0, "joint {i} not held: {out:?}");
        assert!(out.scale > 0.1, "scale {} with joint {i} held (plain {plain_scale})", out.scale);
        assert!(out.qdot[i] <= bounds.upper[i] + 1e-12, "joint {i} pushed into its limit");
        // Exactly the requested twist, scaled, where the other nine joints span the task
        // without damping (without a7 the wrist may be near singular: then DLS damps).
        if out.lambda2 == 0.0 {
            let (a, b) = (j * out.qdot, twist);
            let cos = a.dot(&b) / (a.norm() * b.norm());
            assert!(cos > 1.0 - 1e-9, "flange direction off: cos {cos}: {out:?}");
            assert!((a.norm() - out.scale * b.norm()).abs() < 1e-9, "flange speed {} of {}", a.norm(), b.norm());
            exact += 1;
        }
    }
    assert!(tried >= 20 && exact >= 10, "only {tried} blocked cases, {exact} undamped");
}

/// Near singularities and joint limits the step's iterations stay within their caps (at most
/// `1 + MAX_HELD` solves, `SWEEP_BUDGET` Jacobi sweeps), and where a cap cuts the σ_min sweeps of
/// the command's own solve short the damping is at least what the true σ_min asks for (the SVD
/// of the Jacobian without the held columns), never less; the command stays within its limits.
#[test]
fn iterations_are_capped_and_a_capped_step_damps_more() {
    use asvm_firmware::robot::dls::damping;
    use asvm_firmware::robot::ik::{MAX_HELD, SWEEP_BUDGET};
    let p = params();
    let p32 = RobotParams::<f32>::default();
    let cfg = IkConfig::<f32>::default();
    let mut rng = Rng(77);
    let (mut capped, mut held_solves, mut sigma_checked) = (0, 0, 0);
    for n in 0..4000 {
        let mut q = rng.near_stretched(&p, 0.03);
        for _ in 0..(n % 4) {
            let i = 3 + (rng.next_u64() % 7) as usize;
            q[i] = if rng.next_u64().is_multiple_of(2) { p.limits.upper[i] - 0.01 } else { p.limits.lower[i] + 0.01 };
        }
        let j = jacobian(&p, &q);
        let twist = Twist::from_fn(|_, _| rng.uniform(-0.3, 0.3));
        let prev = JointVector::<f32>::zeros();
        let out = ik_step(&p32, &cfg, &q.cast(), &twist.cast(), &prev, DT as f32).unwrap();
        let w = out.work;
        assert!(usize::from(w.solves) <= 1 + MAX_HELD && w.sweeps <= SWEEP_BUDGET, "{w:?}");
        held_solves += usize::from(w.solves > 1);
        if w.capped {
            capped += 1;
            let mut jt = j;
            for k in 0..DOF {
                if out.held & (1 << k) != 0 {
                    jt.column_mut(k).fill(0.0);
                }
            }
            let true_sigma = jt.svd(false, false).singular_values.min();
            if let Some(s) = out.sigma_min {
                // f32 rounding of JJᵀ moves λ by ~1e-6 at most.
                if (s as f64) < true_sigma {
                    let need = damping(true_sigma, 0.05, 0.05);
                    assert!(out.lambda2 as f64 >= need - 1e-6, "λ² {} < {need}", out.lambda2);
                    sigma_checked += 1;
                }
            }
        }
        let qdot: JointVector<f64> = out.qdot.cast();
        for i in 0..DOF {
            assert!(qdot[i].abs() <= p.limits.velocity[i] * (1.0 + 1e-6));
        }
    }
    println!("{capped} of 4000 steps hit a cap ({sigma_checked} checked against the SVD), {held_solves} re-solved");
    assert!(held_solves > 100, "{held_solves}");
}
