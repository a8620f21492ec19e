//! Curved 2-D and 3-D demonstration sets: global convergence of the fitted base DS from 1000
//! random starts, and LPV vs linear velocity error on held-out demos.

mod base_ds_common;

use asvm_train::base_ds::{fit_linear, fit_lpv, velocity_error_percent, BaseDsFit, BaseDsOptions, KChoice, PEstimate};
use base_ds_common::{bbox, convergence, stack, Demo};

fn split(demos: &[Demo]) -> (Vec<&Demo>, Vec<&Demo>) {
    // interleaved: train on the even demos, hold out the odd ones (which lie in between)
    let train = demos.iter().step_by(2).collect();
    let test = demos.iter().skip(1).step_by(2).collect();
    (train, test)
}

fn describe(name: &str, fit: &BaseDsFit) {
    let a = fit.info.a_solve.unwrap();
    let l = fit.info.lyapunov_solve;
    println!(
        "{name}: K = {}, δ = {:.4}, A-SDP {:?} {} it {:.2} ms (wall {:.2} ms), Lyapunov-SDP {}, \
         P eig = {:?}",
        fit.components.len(),
        fit.info.delta,
        a.status,
        a.iterations,
        a.solve_time * 1e3,
        a.wall_time * 1e3,
        l.map(|l| format!("{:?} {} it {:.2} ms", l.status, l.iterations, l.solve_time * 1e3))
            .unwrap_or_else(|| "-".into()),
        nalgebra::SymmetricEigen::new(fit.p.clone()).eigenvalues.as_slice(),
    );
}

fn run(name: &str, demos: &[Demo], attractor: &[f64]) -> (BaseDsFit, f64) {
    let (train, test) = split(demos);
    let (x, v) = stack(&train);
    let (xt, vt) = stack(&test);
    println!("{name}: {} training samples, {} held-out", x.len(), xt.len());
    let t0 = std::time::Instant::now();
    let lin = fit_linear(&x, &v, attractor, &BaseDsOptions::default()).unwrap();
    let t_lin = t0.elapsed().as_secs_f64();
    let t0 = std::time::Instant::now();
    let lpv =
        fit_lpv(&x, &v, attractor, &BaseDsOptions { k: KChoice::Bic { max: 8 }, ..BaseDsOptions::default() }).unwrap();
    let t_lpv = t0.elapsed().as_secs_f64();
    describe(&format!("{name} linear"), &lin);
    describe(&format!("{name} LPV"), &lpv);
    println!("{name}: BIC {:?}", lpv.info.bic.iter().map(|b| (b.0, b.1.round())).collect::<Vec<_>>());
    println!("{name}: fit times linear {:.3} s, LPV (incl. EM/BIC) {:.3} s", t_lin, t_lpv);

    let e_lin = velocity_error_percent(&lin, &xt, &vt, attractor);
    let e_lpv = velocity_error_percent(&lpv, &xt, &vt, attractor);
    let e_lin_tr = velocity_error_percent(&lin, &x, &v, attractor);
    let e_lpv_tr = velocity_error_percent(&lpv, &x, &v, attractor);
    println!(
        "{name}: e_m held-out: linear {e_lin:.2} %, LPV {e_lpv:.2} %   (training: linear \
         {e_lin_tr:.2} %, LPV {e_lpv_tr:.2} %)"
    );
    assert!(lpv.components.len() > 1, "BIC should pick K > 1 on curved data");
    assert!(e_lpv < e_lin, "LPV ({e_lpv:.2} %) not better than linear ({e_lin:.2} %)");

    // exact zero at the attractor
    let zero = vec![0.0; attractor.len()];
    assert_eq!(lin.velocity(attractor, attractor), zero);
    assert_eq!(lpv.velocity(attractor, attractor), zero);

    // global convergence from 1000 starts in the 3× box
    let all: Vec<Vec<f64>> = x.iter().chain(&xt).cloned().collect();
    let (lo, hi) = bbox(&all);
    let extent = lo.iter().zip(&hi).map(|(l, h)| h - l).fold(0.0, f64::max);
    let tol = 1e-3 * extent;
    for (which, fit) in [("linear", &lin), ("LPV", &lpv)] {
        let t0 = std::time::Instant::now();
        let (ok, worst, steps) = convergence(fit, &all, attractor, 1000, 3.0, tol, 99);
        println!(
            "{name} {which}: {ok}/1000 converged to < {tol:.2e}, worst final distance {worst:.2e}, \
             max RK4 steps {steps}, {:.2} s",
            t0.elapsed().as_secs_f64()
        );
        assert_eq!(ok, 1000, "{which}: only {ok}/1000 starts converged (worst {worst:e})");
    }
    (lpv, e_lpv)
}

#[test]
fn curved_2d_converges_and_lpv_beats_linear() {
    let (demos, att) = base_ds_common::curved_2d();
    let (lpv, e_lpv) = run("2-D", &demos, &att);
    // these demos move away from x* in Euclidean distance for a while: the Lyapunov-fitting
    // step must find P ≠ I and fit better than P = I with the same GMM size
    assert!((&lpv.p - nalgebra::DMatrix::identity(2, 2)).amax() > 0.1, "P = {}", lpv.p);
    let (train, test) = split(&demos);
    let (x, v) = stack(&train);
    let (xt, vt) = stack(&test);
    let with_i = fit_lpv(
        &x,
        &v,
        &att,
        &BaseDsOptions {
            k: KChoice::Fixed(lpv.components.len()),
            p_estimate: PEstimate::Identity,
            ..BaseDsOptions::default()
        },
    )
    .unwrap();
    let e_i = velocity_error_percent(&with_i, &xt, &vt, &att);
    println!(
        "2-D LPV with P = I: held-out e_m {e_i:.2} % (Lyapunov P: {e_lpv:.2} %), training MSE \
         {:.4e} (Lyapunov P: {:.4e})",
        with_i.info.train_mse, lpv.info.train_mse
    );
    assert!(lpv.info.train_mse < with_i.info.train_mse);
}

#[test]
fn curved_3d_converges_and_lpv_beats_linear() {
    let (demos, att) = base_ds_common::curved_3d();
    run("3-D", &demos, &att);
}
