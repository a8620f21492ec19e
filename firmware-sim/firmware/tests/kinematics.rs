//! Forward kinematics, Jacobian and the DLS step against the independent reference vectors, in
//! f64 and f32, plus the Jacobian against finite differences of the forward kinematics.

mod kin_common;

use asvm_firmware::robot::dls::{self, DlsParams};
use asvm_firmware::robot::{forward_kinematics, jacobian, pose_and_jacobian, JointVector, RobotParams, DOF};
use kin_common::{cases, max_abs_diff, Rng};
use nalgebra::{Matrix4, SMatrix, UnitQuaternion};

const F64_TOL: f64 = 1e-9;
/// f32 bound on pose entries (m, and rotation-matrix entries ≈ rad) and Jacobian entries.
/// Measured worst case over the six cases: 2.7e-7 (pose) and 2.8e-7 (Jacobian), printed by
/// `f32_matches_reference_within_bound`: a few f32 roundings (6e-8 relative) of values up to ~2 m
/// through ten chained transforms. It is absolute, so it grows with the base position: f32
/// spacing alone is 1.2e-7·|x| (7.6e-6 m at 100 m); these cases have |x|, |y| < 1 m.
const F32_TOL: f64 = 1e-6;

#[test]
fn f64_pose_and_jacobian_match_every_reference_case() {
    let p = RobotParams::<f64>::default();
    for (k, c) in cases().iter().enumerate() {
        let q = c.q();
        let pose = forward_kinematics(&p, &q).to_homogeneous();
        let j = jacobian(&p, &q);
        let (pose2, j2) = pose_and_jacobian(&p, &q);
        let e_t = max_abs_diff(&pose, &c.pose());
        let e_j = max_abs_diff(&j, &c.jacobian());
        assert!(e_t < F64_TOL, "case {k}: pose error {e_t:e}");
        assert!(e_j < F64_TOL, "case {k}: Jacobian error {e_j:e}");
        assert_eq!(pose2.to_homogeneous(), pose);
        assert_eq!(j2, j);
    }
}

#[test]
fn zero_pose_flange_is_arm_height_above_mount() {
    let p = RobotParams::<f64>::default();
    let pose = forward_kinematics(&p, &JointVector::zeros());
    // Mount at (0.42, 0.18, 0.655) on the base; the stretched arm adds 1.1785 m straight up.
    assert!((pose.position - nalgebra::Vector3::new(0.42, 0.18, 0.655 + 1.1785)).norm() < 1e-12);
}

#[test]
fn f32_matches_reference_within_bound() {
    let p = RobotParams::<f32>::default();
    let (mut worst_t, mut worst_j) = (0.0f64, 0.0f64);
    for c in cases() {
        let q: JointVector<f32> = c.q().cast();
        let (pose, j) = pose_and_jacobian(&p, &q);
        let pose: Matrix4<f64> = pose.to_homogeneous().cast();
        let j: SMatrix<f64, 6, DOF> = j.cast();
        worst_t = worst_t.max(max_abs_diff(&pose, &c.pose()));
        worst_j = worst_j.max(max_abs_diff(&j, &c.jacobian()));
    }
    println!("f32 worst error: pose {worst_t:e}, Jacobian {worst_j:e}");
    assert!(worst_t < F32_TOL, "f32 pose error {worst_t:e}");
    assert!(worst_j < F32_TOL, "f32 Jacobian error {worst_j:e}");
}

#[test]
fn sigma_min_is_that_of_the_unweighted_jacobian() {
    for c in cases() {
        let s = dls::sigma_min(&c.jacobian()).unwrap();
        // The zero pose is exactly singular: the reference reports 5.9e-33.
        assert!((s - c.sigma_min).abs() < 1e-9, "{s} vs {}", c.sigma_min);
    }
}

#[test]
fn dls_step_matches_reference_qdot_and_damping() {
    let p = RobotParams::<f64>::default();
    for (k, c) in cases().iter().enumerate() {
        let params = DlsParams { weights: c.weights(), eps: c.eps, lambda_max: c.lam_max };
        // From our own Jacobian, so this checks kinematics and solve together.
        let sol = dls::solve(&jacobian(&p, &c.q()), &c.xdot(), &params).unwrap();
        assert!((sol.lambda2 - c.lambda2).abs() < 1e-15, "case {k}: lambda2 {}", sol.lambda2);
        let e = max_abs_diff(&sol.qdot, &c.qdot());
        assert!(e < 1e-10, "case {k}: qdot error {e:e}");
    }
}

#[test]
fn singular_zero_pose_is_damped_and_finite() {
    let c = cases().into_iter().find(|c| c.q.iter().all(|v| *v == 0.0)).unwrap();
    let params = DlsParams { weights: c.weights(), eps: c.eps, lambda_max: c.lam_max };
    let sol = dls::solve(&c.jacobian(), &c.xdot(), &params).unwrap();
    assert!(sol.lambda2 > 0.0 && (sol.lambda2 - c.lam_max * c.lam_max).abs() < 1e-15);
    assert!(sol.qdot.iter().all(|v| v.is_finite()));

    let p32 = RobotParams::<f32>::default();
    let params32 = DlsParams { weights: c.weights().cast(), eps: 0.05f32, lambda_max: 0.05 };
    let sol32 = dls::solve(&jacobian(&p32, &JointVector::zeros()), &c.xdot().cast(), &params32).unwrap();
    assert!(sol32.qdot.iter().all(|v| v.is_finite()));
    let e = max_abs_diff(&sol32.qdot.cast(), &c.qdot());
    assert!(e < 1e-4, "f32 singular qdot error {e:e}");
}

#[test]
fn jacobian_matches_central_differences_of_fk() {
    let p = RobotParams::<f64>::default();
    let mut rng = Rng(7);
    let h = 1e-6;
    for _ in 0..200 {
        let q = rng.configuration(&p);
        let j = jacobian(&p, &q);
        let mut fd = SMatrix::<f64, 6, DOF>::zeros();
        for k in 0..DOF {
            let mut qp = q;
            let mut qm = q;
            qp[k] += h;
            qm[k] -= h;
            let (a, b) = (forward_kinematics(&p, &qp), forward_kinematics(&p, &qm));
            let dv = (a.position - b.position) / (2.0 * h);
            // Independent of the crate's own log map: nalgebra's quaternion scaled axis.
            let dw =
                UnitQuaternion::from_rotation_matrix(&(a.rotation * b.rotation.inverse())).scaled_axis() / (2.0 * h);
            fd.fixed_view_mut::<3, 1>(0, k).copy_from(&dv);
            fd.fixed_view_mut::<3, 1>(3, k).copy_from(&dw);
        }
        let e = max_abs_diff(&j, &fd);
        assert!(e < 1e-8, "q = {q:?}: FD error {e:e}");
    }
}

#[test]
fn sigma_min_matches_svd_including_near_singular_poses() {
    let p = RobotParams::<f64>::default();
    let mut rng = Rng(3);
    for n in 0..300 {
        // Every third pose near the stretched-arm singularity (a2, a4, a6 ≈ 0).
        let q = if n % 3 == 0 { rng.near_stretched(&p, 0.05) } else { rng.configuration(&p) };
        let j = jacobian(&p, &q);
        let svd = j.svd(false, false).singular_values.min();
        let ours = dls::sigma_min(&j).unwrap();
        assert!((ours - svd).abs() < 1e-9, "q = {q:?}: {ours} vs SVD {svd}");
    }
}

/// The solve's shortcut (a Cholesky factor of JJᵀ − ε²I) says "σ_min > ε" exactly where the SVD
/// does, away from a band of relative width 1e-6 around ε where either answer is right.
#[test]
fn threshold_test_agrees_with_the_svd() {
    let p = RobotParams::<f64>::default();
    let mut rng = Rng(11);
    let (mut above, mut below) = (0, 0);
    for n in 0..3000 {
        // Every second pose near the stretched-arm singularity (a2, a4, a6 ≈ 0).
        let q = if n % 2 == 0 { rng.near_stretched(&p, 0.1) } else { rng.configuration(&p) };
        let j = jacobian(&p, &q);
        let svd = j.svd(false, false).singular_values.min();
        let eps = rng.uniform(0.0, 2.0) * svd;
        if (svd - eps).abs() < 1e-6 * eps {
            continue;
        }
        let g = j * j.transpose();
        assert_eq!(dls::exceeds_threshold(&g, eps), svd > eps, "q = {q:?}: σ_min {svd}, ε {eps}");
        if svd > eps {
            above += 1;
        } else {
            below += 1;
        }
    }
    assert!(above > 1000 && below > 1000, "{above} above, {below} below");
}

/// In f32 too: where the shortcut reports σ_min > ε, the f64 SVD agrees (the controller's
/// scalar).
#[test]
fn threshold_test_in_f32_never_skips_a_small_sigma() {
    let p = RobotParams::<f64>::default();
    let p32 = RobotParams::<f32>::default();
    let mut rng = Rng(12);
    let eps = 0.05f32;
    let mut checked = 0;
    for n in 0..3000 {
        // Every second pose near the stretched-arm singularity (a2, a4, a6 ≈ 0).
        let q = if n % 2 == 0 { rng.near_stretched(&p, 0.02) } else { rng.configuration(&p) };
        let svd = jacobian(&p, &q).svd(false, false).singular_values.min();
        let q32 = q.map(|v| v as f32);
        let j32 = jacobian(&p32, &q32);
        if dls::exceeds_threshold(&(j32 * j32.transpose()), eps) {
            // f32 rounding of JJᵀ (entries ≲ 4, unit roundoff 6e-8) moves λ by ~1e-6 at most.
            assert!(svd * svd > (eps as f64).powi(2) - 1e-5, "q = {q:?}: σ_min {svd}");
            checked += 1;
        }
    }
    assert!(checked > 100);
}
