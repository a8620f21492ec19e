//! The trainer on the recorded-like set (issue 20): the 1,372-point subsample of
//! `asvm example recorded` at σ = 0.01 m, where clarabel alone used to stall (InsufficientProgress
//! / AlmostSolved: the QP's blocks spanned 10⁸ in scale), trains at C = 10 and C = 1000 with the
//! default solver, and the checks of the model as stored (f32) hold: margins reached, no
//! Lyapunov violation where β < C, ∇h(x*) at rounding level against the data's gradients, x* a
//! strict maximum. The fit also reaches the optimum of clarabel's working set (now scaled) on
//! each class: the dual objectives agree to 1e-6 relative.

use std::path::Path;

use asvm_train::examples::{generate_recorded, RecordedOptions};
use asvm_train::fit::SolverKind;
use asvm_train::train::{train, BaseDsChoice, TrainOptions};

fn fit(c: f64, solver: SolverKind) -> asvm_train::model_io::TrainedModel {
    let data = generate_recorded(&RecordedOptions { points: Some(1372), ..RecordedOptions::default() });
    assert_eq!(data.len(), 1372);
    let mut o = TrainOptions { sigma: 0.01, c, base_ds: BaseDsChoice::Linear, ..TrainOptions::default() };
    o.fit.solver = solver;
    let (m, _) = train(&data, Path::new("recorded-1372"), &o, &|_, _| {}).expect("the recorded set trains");
    m
}

fn assert_checks(m: &asvm_train::model_io::TrainedModel, what: &str) {
    for c in &m.classes {
        let k = &c.checks;
        println!(
            "{what} {}: {} α-SVs {} β-SVs ({} at C), objective {:.10e}, {:.2} s; f32: margin {:.2e}, Lyapunov violations {} (below C {}), |∇h(x*)| {:.2e} / max {:.2e}, H eig {:?}",
            c.label, c.stats.alpha_svs, c.stats.beta_svs, c.stats.beta_at_c, c.stats.objective, c.stats.seconds,
            k.worst_margin, k.lyapunov_violations, k.lyapunov_violations_below_c, k.grad_at_attractor, k.max_grad,
            k.hessian_eigenvalues
        );
        assert!(k.worst_margin >= 0.0, "{what} {}: margin {:e}", c.label, k.worst_margin);
        assert_eq!(k.lyapunov_violations_below_c, 0, "{what} {}", c.label);
        assert!(k.strict_maximum, "{what} {}: {:?}", c.label, k.hessian_eigenvalues);
        let f = k.trainer_f64.as_deref().expect("the trainer's f64 checks");
        assert!(f.grad_at_attractor <= 1e-6 * f.max_grad, "{what} {}: {:e}", c.label, f.grad_at_attractor);
    }
}

#[test]
fn recorded_1372_trains_at_c_1000_with_the_optimum_of_the_working_set() {
    let m = fit(1000.0, SolverKind::Auto);
    assert_checks(&m, "C=1000");
    let ws = fit(1000.0, SolverKind::WorkingSet);
    for (a, b) in m.classes.iter().zip(&ws.classes) {
        let rel = (a.stats.objective - b.stats.objective).abs() / b.stats.objective.abs();
        println!("{}: default {:.12e}, working set {:.12e}: {rel:.1e}", a.label, a.stats.objective, b.stats.objective);
        assert!(rel <= 1e-6, "{}: objectives differ by {rel:e}", a.label);
    }
}

#[test]
fn recorded_1372_trains_at_c_10() {
    assert_checks(&fit(10.0, SolverKind::Auto), "C=10");
}
