//! The trainer on the built-in 4-class 2-D example (about 2000 points): the optimum satisfies the
//! acceptance checks, the working-set method reaches the same optimum as the full solve, and the
//! core evaluator reproduces the trainer's h.

use std::path::Path;

use asvm_core::profile::Standard;
use asvm_core::ScalarKind;
use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::fit::{fit_class, ClassFitOptions, SolverKind};
use asvm_train::problem::TrainingSet;
use asvm_train::train::{train, BaseDsChoice, TrainOptions};

fn quiet(_: &str, _: String) {}

#[test]
fn four_class_example_meets_the_optimality_checks() {
    let data = generate(ExampleKind::Curved2d, &ExampleOptions::default());
    assert_eq!(data.len(), 2000);
    let o = TrainOptions { base_ds: BaseDsChoice::Linear, ..TrainOptions::default() };
    let t0 = std::time::Instant::now();
    let (model, warnings) = train(&data, Path::new("curved-2d"), &o, &quiet).unwrap();
    println!("trained 4 classes in {:.2} s", t0.elapsed().as_secs_f64());
    assert!(warnings.is_empty(), "{warnings:?}");
    for c in &model.classes {
        let k = &c.checks;
        println!(
            "class {}: {} α-SVs {} β-SVs ({} at C) of {} points, {:.2} s (solver {:.2} s), margin {:.2e}, |∇h(x*)| {:.2e} / max {:.2e}, Σαy {:.2e} / Σα {:.3e}, Lyapunov violations {} (below C {}), H eig {:?}, ‖w‖² {:.9e} vs {:.9e}",
            c.label, c.stats.alpha_svs, c.stats.beta_svs, c.stats.beta_at_c, c.points, c.stats.seconds, c.stats.solver_seconds,
            k.worst_margin, k.grad_at_attractor, k.max_grad, k.sum_alpha_y, k.sum_alpha, k.lyapunov_violations,
            k.lyapunov_violations_below_c, k.hessian_eigenvalues, k.w_norm2, k.w_norm2_expected
        );
        assert!(k.worst_margin >= -1e-6, "class {} margin {}", c.label, k.worst_margin);
        // The headline checks are the f32 file's: ∇h(x*) = 0 to f32 rounding there, exactly in
        // the trainer's f64 solution.
        let f64c = k.trainer_f64.as_deref().expect("the trainer's own checks");
        assert!(f64c.grad_at_attractor <= 1e-6 * f64c.max_grad, "class {}: {:e}", c.label, f64c.grad_at_attractor);
        assert!(
            k.grad_at_attractor <= 1e-4 * k.max_grad,
            "class {}: f32 {:e} of {:e}",
            c.label,
            k.grad_at_attractor,
            k.max_grad
        );
        assert!(k.sum_alpha_y.abs() <= 1e-9 * k.sum_alpha, "class {}: Σαy {}", c.label, k.sum_alpha_y);
        assert_eq!(k.lyapunov_violations_below_c, 0, "class {}", c.label);
        assert!(k.strict_maximum, "class {}: {:?}", c.label, k.hessian_eigenvalues);
        assert!((k.w_norm2 - k.w_norm2_expected).abs() <= 1e-5 * k.w_norm2, "class {}", c.label);
    }
    // The f64 core evaluator reproduces the trainer's h and ∇h.
    let bytes = model.to_bytes(ScalarKind::F64).unwrap();
    let mut core = Standard::<f64, 2>::boxed();
    core.read_into(&bytes).unwrap();
    for (c, cc) in model.classes.iter().zip(&core.classes) {
        for x in [[0.3, -0.2], [1.2, 0.1], [-0.8, 0.9], [0.0, 0.0]] {
            let (h, g) = c.h.value_grad(&x);
            let mut g2 = [0.0; 2];
            let h2 = cc.value_and_gradient(&x, &mut g2);
            assert!((h - h2).abs() < 1e-12 * (1.0 + h.abs()));
            assert!((g[0] - g2[0]).abs() + (g[1] - g2[1]).abs() < 1e-11 * (1.0 + g[0].abs() + g[1].abs()));
        }
    }
}

/// On 1600 points the working-set method (which never sees the whole QP at once) ends at the
/// full solve's optimum: objective within 1e-6 relative, h within 1e-6 at 1000 random points.
#[test]
fn working_set_matches_the_full_solve() {
    let data = generate(ExampleKind::Curved2d, &ExampleOptions { demos: 4, ..ExampleOptions::default() });
    assert!(data.len() >= 1500);
    let set = TrainingSet::build(&data, &[], Path::new("curved-2d")).unwrap();
    let p = set.class_problem(1, 0.3, 10.0, None);
    let full =
        fit_class(&p, "b", &ClassFitOptions { solver: SolverKind::Full, ..Default::default() }, &|_| {}).unwrap();
    let ws = fit_class(
        &p,
        "b",
        &ClassFitOptions { solver: SolverKind::WorkingSet, initial: 300, chunk: 200, ..Default::default() },
        &|m| println!("{m}"),
    )
    .unwrap();
    let rel = (full.stats.objective - ws.stats.objective).abs() / full.stats.objective.abs();
    println!(
        "full: objective {:.12e} ({} variables, {:.2} s); working set: {:.12e} ({} variables, {} rounds, {:.2} s); relative difference {rel:.2e}",
        full.stats.objective, full.stats.variables, full.stats.seconds, ws.stats.objective, ws.stats.variables, ws.stats.rounds, ws.stats.seconds
    );
    assert!(ws.stats.rounds > 1, "the working set never grew");
    assert!(ws.stats.variables < full.stats.variables);
    assert!(rel < 1e-6, "objectives differ by {rel}");
    let mut s = 7u64;
    let mut worst = 0.0f64;
    for _ in 0..1000 {
        let mut r = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        let x = [r(), r()];
        let (a, _) = full.h.value_grad(&x);
        let (b, _) = ws.h.value_grad(&x);
        worst = worst.max((a - b).abs());
    }
    println!("max |h_full − h_ws| over 1000 random points: {worst:.2e}");
    assert!(worst < 1e-6);
}
