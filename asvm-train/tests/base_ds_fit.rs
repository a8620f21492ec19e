//! Known-answer, stability-check, posterior, BIC and error-status tests of `base_ds`.

mod base_ds_common;

use asvm_train::base_ds::{
    fit_linear, fit_lpv, BaseDsError, BaseDsFit, BaseDsKind, BaseDsOptions, Component, FitInfo, KChoice, Margin,
    PEstimate,
};
use base_ds_common::Rng;
use clarabel::solver::SolverStatus;
use nalgebra::{DMatrix, DVector};

fn linear_data(a: &DMatrix<f64>, attractor: &[f64], n: usize, seed: u64) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let dim = attractor.len();
    let mut rng = Rng::new(seed);
    let mut xs = Vec::new();
    let mut vs = Vec::new();
    for _ in 0..n {
        let e = DVector::from_fn(dim, |_, _| rng.range(-2.0, 2.0));
        let v = a * &e;
        xs.push((0..dim).map(|i| attractor[i] + e[i]).collect());
        vs.push(v.iter().copied().collect());
    }
    (xs, vs)
}

fn rel_err(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

#[test]
fn linear_known_answer_noise_free() {
    // A with symmetric part −I: P = I is feasible with a wide margin, so the constraint is
    // inactive and the SDP must return the least-squares answer A itself.
    let a = DMatrix::from_row_slice(2, 2, &[-1.0, -2.0, 2.0, -1.0]);
    let att = [0.3, -0.7];
    let (x, v) = linear_data(&a, &att, 200, 1);
    for p_est in [PEstimate::Identity, BaseDsOptions::default().p_estimate] {
        let opts = BaseDsOptions { p_estimate: p_est.clone(), ..BaseDsOptions::default() };
        let fit = fit_linear(&x, &v, &att, &opts).unwrap();
        assert_eq!(fit.kind, BaseDsKind::Linear);
        assert_eq!(fit.components.len(), 1);
        let err = rel_err(&fit.components[0].a, &a);
        let info = fit.info.a_solve.unwrap();
        println!(
            "{p_est:?}: rel err {err:.2e}, P = {:?}, status {:?}, {} it, {:.2} ms",
            fit.p.as_slice(),
            info.status,
            info.iterations,
            info.solve_time * 1e3
        );
        assert!(err < 1e-6, "A not recovered: rel err {err:e}\n{}", fit.components[0].a);
        assert!((&fit.p - DMatrix::identity(2, 2)).amax() < 1e-6, "P = {}", fit.p);
        assert!(fit.info.train_mse < 1e-10);
    }
}

#[test]
fn lpv_known_answer_on_linear_3d_data() {
    // data from one stable linear DS: every A_k = A is the zero-error solution
    let a = DMatrix::from_row_slice(3, 3, &[-1.0, -1.5, 0.2, 1.5, -1.2, 0.0, -0.2, 0.0, -0.6]);
    let att = [1.0, 2.0, 3.0];
    let (x, v) = linear_data(&a, &att, 300, 2);
    let opts = BaseDsOptions { k: KChoice::Fixed(3), ..BaseDsOptions::default() };
    let fit = fit_lpv(&x, &v, &att, &opts).unwrap();
    assert_eq!(fit.components.len(), 3);
    let info = fit.info.a_solve.unwrap();
    println!(
        "LPV K=3 on linear data: status {:?}, {} it, {:.2} ms; Lyapunov {:?}",
        info.status,
        info.iterations,
        info.solve_time * 1e3,
        fit.info.lyapunov_solve.map(|l| l.solve_time * 1e3)
    );
    for c in &fit.components {
        let err = rel_err(&c.a, &a);
        assert!(err < 1e-5, "A_k not recovered: rel err {err:e}\n{}", c.a);
    }
}

#[test]
fn unstable_data_gives_stable_fit_on_the_margin() {
    // ẋ = A_u e with an unstable A_u: the constraint must be active, and exactly at −δ
    let a_u = DMatrix::from_row_slice(2, 2, &[0.5, -1.0, 1.0, 0.2]);
    let att = [0.0, 0.0];
    let (x, v) = linear_data(&a_u, &att, 200, 3);
    let opts =
        BaseDsOptions { p_estimate: PEstimate::Identity, delta: Margin::Absolute(0.1), ..BaseDsOptions::default() };
    let fit = fit_linear(&x, &v, &att, &opts).unwrap();
    let rep = fit.check_stability().unwrap();
    println!("unstable data: {:?}, A = {}", rep, fit.components[0].a);
    assert!((fit.info.delta - 0.1).abs() < 1e-15);
    let m = rep.component_max_eig[0];
    assert!((m + 0.1).abs() < 1e-6, "λ_max(AᵀP + PA) = {m}, expected −δ = −0.1");
    // the skew (rotational) part is only coupled to the clipped symmetric part through the
    // sample's (nearly isotropic) second moment, so it stays close to A_u's
    let aa = &fit.components[0].a;
    assert!(((aa[(1, 0)] - aa[(0, 1)]) / 2.0 - 1.0).abs() < 1e-2, "{aa}");
    // optimality against a hand-made feasible candidate: A_u with its symmetric part's
    // eigenvalues clipped to ≤ −δ/2 (feasible for P = I); the SDP optimum must not be worse
    let s = (&a_u + a_u.transpose()) * 0.5;
    let w = (&a_u - a_u.transpose()) * 0.5;
    let eig = nalgebra::SymmetricEigen::new(s);
    let clipped = eig.eigenvalues.map(|l| l.min(-0.05));
    let cand = &eig.eigenvectors * DMatrix::from_diagonal(&clipped) * eig.eigenvectors.transpose() + w;
    let mse = |a: &DMatrix<f64>| {
        x.iter()
            .zip(&v)
            .map(|(p, q)| {
                let r = a * DVector::from_column_slice(p) - DVector::from_column_slice(q);
                r.norm_squared()
            })
            .sum::<f64>()
            / x.len() as f64
    };
    let (m_fit, m_cand) = (mse(aa), mse(&cand));
    println!("mse fit {m_fit:.6e}, clipped candidate {m_cand:.6e}, reported {:.6e}", fit.info.train_mse);
    assert!(m_fit <= m_cand * (1.0 + 1e-9), "fit {m_fit} worse than candidate {m_cand}");
    assert!((fit.info.train_mse - m_fit).abs() < 1e-12 * m_fit.max(1.0));
}

fn hand_fit(p: DMatrix<f64>, a: Vec<DMatrix<f64>>) -> BaseDsFit {
    let n = p.nrows();
    let k = a.len();
    BaseDsFit {
        kind: if k == 1 { BaseDsKind::Linear } else { BaseDsKind::Lpv },
        components: a
            .into_iter()
            .enumerate()
            .map(|(i, a)| Component {
                prior: 1.0 / k as f64,
                mean: DVector::from_element(n, i as f64),
                cov: DMatrix::identity(n, n),
                a,
            })
            .collect(),
        p,
        attractor: DVector::zeros(n),
        info: FitInfo::default(),
    }
}

#[test]
fn stability_check_rejects_unstable_models() {
    let i2 = DMatrix::<f64>::identity(2, 2);
    // a stable pair passes
    let good = hand_fit(i2.clone(), vec![DMatrix::from_row_slice(2, 2, &[-1.0, 3.0, -3.0, -1.0]), -i2.clone() * 0.5]);
    let rep = good.check_stability().unwrap();
    assert!((rep.component_max_eig[0] + 2.0).abs() < 1e-12);
    assert!((rep.component_max_eig[1] + 1.0).abs() < 1e-12);
    assert!((rep.decay_rate - 1.0).abs() < 1e-12);

    // second component has a positive eigenvalue
    let bad = hand_fit(i2.clone(), vec![-i2.clone(), DMatrix::from_row_slice(2, 2, &[0.1, 0.0, 0.0, -1.0])]);
    match bad.check_stability() {
        Err(BaseDsError::ComponentUnstable { component, max_eig }) => {
            assert_eq!(component, 1);
            assert!((max_eig - 0.2).abs() < 1e-12);
        }
        other => panic!("expected ComponentUnstable, got {other:?}"),
    }

    // Hurwitz (eigenvalues −1, −1) but AᵀP + PA is indefinite for P = I
    let shear = hand_fit(i2.clone(), vec![DMatrix::from_row_slice(2, 2, &[-1.0, 10.0, 0.0, -1.0])]);
    let err = shear.check_stability().unwrap_err();
    assert!(matches!(err, BaseDsError::ComponentUnstable { component: 0, .. }), "{err}");
    println!("{err}");

    // P indefinite
    let p_bad = hand_fit(DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -0.1]), vec![-i2.clone()]);
    assert!(matches!(p_bad.check_stability(), Err(BaseDsError::PNotPositiveDefinite { .. })));
    // P not symmetric
    let p_asym = hand_fit(DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]), vec![-i2]);
    assert!(matches!(p_asym.check_stability(), Err(BaseDsError::PNotSymmetric(_))));
}

#[test]
fn zero_velocity_at_attractor_exactly() {
    let a = DMatrix::from_row_slice(2, 2, &[-1.0, -2.0, 2.0, -1.0]);
    let att = [0.123_456_789, -9.87];
    let (x, v) = linear_data(&a, &att, 100, 4);
    let lin = fit_linear(&x, &v, &att, &BaseDsOptions::default()).unwrap();
    let lpv = fit_lpv(&x, &v, &att, &BaseDsOptions { k: KChoice::Fixed(3), ..BaseDsOptions::default() }).unwrap();
    for fit in [&lin, &lpv] {
        assert_eq!(fit.velocity(&att, &att), vec![0.0, 0.0]);
        // the model only sees x − x*, so a moved attractor is a zero too
        let moved = [5.0, 5.0];
        assert_eq!(fit.velocity(&moved, &moved), vec![0.0, 0.0]);
        // and it is not identically zero
        assert!(fit.velocity(&[att[0] + 1.0, att[1]], &att)[0] != 0.0);
    }
}

/// Independent posterior: direct Gaussian densities with explicit inverse and determinant.
fn direct_posteriors(fit: &BaseDsFit, x: &[f64]) -> Vec<f64> {
    let n = x.len();
    let xv = DVector::from_column_slice(x);
    let dens: Vec<f64> = fit
        .components
        .iter()
        .map(|c| {
            let inv = c.cov.clone().try_inverse().unwrap();
            let d = &xv - &c.mean;
            let m2 = (d.transpose() * inv * &d)[(0, 0)];
            c.prior * (-0.5 * m2).exp() / ((2.0 * std::f64::consts::PI).powi(n as i32) * c.cov.determinant()).sqrt()
        })
        .collect();
    let s: f64 = dens.iter().sum();
    dens.iter().map(|d| d / s).collect()
}

#[test]
fn posteriors_match_direct_densities() {
    let (demos, att) = base_ds_common::curved_2d();
    let refs: Vec<_> = demos.iter().collect();
    let (x, v) = base_ds_common::stack(&refs);
    let fit = fit_lpv(&x, &v, &att, &BaseDsOptions { k: KChoice::Fixed(4), ..BaseDsOptions::default() }).unwrap();
    assert_eq!(fit.components.len(), 4);
    let mut max_err: f64 = 0.0;
    for p in x.iter().step_by(7) {
        let g = fit.posteriors(p);
        let h = direct_posteriors(&fit, p);
        assert!((g.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        for (a, b) in g.iter().zip(&h) {
            max_err = max_err.max((a - b).abs());
        }
    }
    println!("max |γ − γ_direct| = {max_err:.2e}");
    assert!(max_err < 1e-10, "posteriors differ by {max_err:e}");
    // far away: direct densities underflow to 0/0, log-sum-exp stays finite
    let far = [1e4, -3e4];
    assert!(direct_posteriors(&fit, &far).iter().any(|g| g.is_nan()));
    let g = fit.posteriors(&far);
    assert!(g.iter().all(|v| v.is_finite() && *v >= 0.0), "{g:?}");
    assert!((g.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    let f = fit.velocity(&far, &att);
    assert!(f.iter().all(|v| v.is_finite()), "{f:?}");
}

fn blobs(centres: &[[f64; 2]], per: usize, sd: f64, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Rng::new(seed);
    let mut x = Vec::new();
    for c in centres {
        for _ in 0..per {
            x.push(vec![c[0] + sd * rng.normal(), c[1] + sd * rng.normal()]);
        }
    }
    x
}

#[test]
fn bic_picks_one_for_a_blob_and_more_for_separated_blobs() {
    let att = [0.0, 0.0];
    // velocities do not matter for the GMM; a stable linear field keeps the SDP happy
    let vel = |x: &[Vec<f64>]| -> Vec<Vec<f64>> { x.iter().map(|p| vec![-p[0], -p[1]]).collect() };
    let opts = BaseDsOptions { k: KChoice::Bic { max: 6 }, ..BaseDsOptions::default() };
    let one = blobs(&[[1.0, 1.0]], 400, 0.3, 5);
    let fit1 = fit_lpv(&one, &vel(&one), &att, &opts).unwrap();
    println!("single blob BIC: {:?}", fit1.info.bic);
    assert_eq!(fit1.components.len(), 1);

    let three = blobs(&[[1.0, 1.0], [4.0, 0.0], [2.0, -3.0]], 150, 0.3, 6);
    let fit3 = fit_lpv(&three, &vel(&three), &att, &opts).unwrap();
    println!("three blobs BIC: {:?}", fit3.info.bic);
    assert!(fit3.components.len() > 1);
    assert_eq!(fit3.components.len(), 3);
}

#[test]
fn errors_are_reported() {
    let att = [0.0, 0.0];
    let x = vec![vec![1.0, 0.0], vec![1.0, 0.0], vec![0.0, 1.0]];
    let v = vec![vec![-1.0, 0.0], vec![-1.0, 0.0], vec![0.0, -1.0]];
    // K above the number of distinct points
    let e = fit_lpv(&x, &v, &att, &BaseDsOptions { k: KChoice::Fixed(3), ..BaseDsOptions::default() }).unwrap_err();
    assert!(matches!(e, BaseDsError::TooManyComponents { k: 3, distinct: 2 }), "{e}");
    // BIC caps K_max at the distinct count instead
    let f = fit_lpv(&x, &v, &att, &BaseDsOptions::default()).unwrap();
    assert!(f.components.len() <= 2);
    // mismatched lengths, wrong dimension, NaN
    assert!(matches!(
        fit_linear(&x, &v[..2], &att, &BaseDsOptions::default()),
        Err(BaseDsError::LengthMismatch { .. })
    ));
    assert!(matches!(
        fit_linear(&x, &v, &[0.0, 0.0, 0.0], &BaseDsOptions::default()),
        Err(BaseDsError::DimensionMismatch { .. })
    ));
    let mut vn = v.clone();
    vn[1][0] = f64::NAN;
    assert!(matches!(fit_linear(&x, &vn, &att, &BaseDsOptions::default()), Err(BaseDsError::NonFinite(_))));
    // a clarabel status other than Solved is an error naming it (here: out of time)
    let e =
        fit_linear(&x, &v, &att, &BaseDsOptions { solver_time_limit: 1e-12, ..BaseDsOptions::default() }).unwrap_err();
    println!("{e}");
    assert!(matches!(e, BaseDsError::Solver { status: SolverStatus::MaxTime, .. }), "{e}");
}
