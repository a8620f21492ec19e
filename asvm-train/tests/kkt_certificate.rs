//! The KKT certificate of every fit (issue #20, "KKT certificates on every fit": KKT residual and
//! duality gap ≤ 1e-6 relative; `asvm_train::kkt`, `FitChecks::kkt`).
//!
//! 1. Known answers: the two-point SVM (P = −D = 1/(1 − k₁₂)) and small problems solved by
//!    clarabel's full solve have gap and residual ≤ 1e-8; the same solutions perturbed (α × 1.01,
//!    one β set to C/2) are not certified, so the certificate can fail.
//! 2. The default solver and clarabel's working set reach the same optimum (objective within
//!    1e-6 relative per class) on the built-in sets (subsampled) and the test sets of the other
//!    tests, and both are certified.
//! 3. The recorded-like set (1,372 points) trains and is certified over σ from 0.005 to 0.05 of
//!    the attractor spacing (0.12 m) at C = 10 and 1000, with the checks of `tests/recorded_fit.rs`;
//!    where the Newton finish leaves a gap the polish cannot close (an active set too large for
//!    it), the exact finish of the face does.

use std::path::Path;
use std::time::Instant;

use asvm_train::data::Dataset;
use asvm_train::examples::{generate, generate_recorded, ExampleKind, ExampleOptions, RecordedOptions};
use asvm_train::fit::{fit_class, h_from_solution, solve_class, ClassFitOptions, SolverKind};
use asvm_train::kkt::{certificate, KktCertificate, KKT_CERT_TOL};
use asvm_train::model_io::TrainedModel;
use asvm_train::problem::{ClassProblem, Preprocess, TrainingSet};
use asvm_train::qp::{solve_subset, QpSettings, QpSolution};
use asvm_train::train::{train, BaseDsChoice, TrainOptions};

fn show(what: &str, k: &KktCertificate) {
    println!(
        "{what}: D {:.12e}, P {:.12e}, gap {:.2e}, residual {:.2e} (α {:.1e}, β {:.1e}, Σyα {:.1e}, ∇h(x*) {:.1e}, H {:.1e}), certified {}",
        k.dual_objective,
        k.primal_objective,
        k.gap_relative,
        k.residual_relative,
        k.alpha_residual,
        k.beta_residual,
        k.equality_residual,
        k.stationarity_residual,
        k.hessian_residual,
        k.certified
    );
}

fn example_problem(kind: ExampleKind, demos: usize, samples: usize, class: usize, sigma: f64, hm: f64) -> ClassProblem {
    let data = generate(kind, &ExampleOptions { demos, samples, ..ExampleOptions::default() });
    let set = TrainingSet::build(&data, &[], Path::new("example")).unwrap();
    set.class_problem(class, sigma, 10.0, Some(hm / (sigma * sigma)))
}

/// clarabel's full solve of `p` (unpolished) and the model made from it as the fit makes it.
fn full_solve(p: &ClassProblem) -> (QpSolution, KktCertificate) {
    let o = ClassFitOptions { solver: SolverKind::Full, ..ClassFitOptions::default() };
    let (sol, _, _, _) = solve_class(p, "full", &o, &|_| {}).unwrap();
    let h = h_from_solution(p, &sol, o.sv_threshold);
    let k = certificate(p, &sol, &h);
    (sol, k)
}

fn certificate_of(p: &ClassProblem, sol: &QpSolution) -> KktCertificate {
    certificate(p, sol, &h_from_solution(p, sol, 1e-8))
}

/// Two points of opposite classes, the attractor far away: α₁ = α₂ = A = 1/(1 − k₁₂), D = −A and
/// P = ½‖w‖² = A (qp_math.rs' known answer).
#[test]
fn two_point_svm_gap_is_zero_and_the_objectives_are_known() {
    let lam = 2.0;
    let (x1, x2) = ([0.5, 0.0], [-0.5, 0.0]);
    let p = ClassProblem {
        class: 0,
        dim: 2,
        precision: lam,
        c_beta: 10.0,
        attractor: vec![0.0, 50.0],
        ax: [x1, x2].concat(),
        ay: vec![1.0, -1.0],
        bx: vec![],
        bv: vec![],
        bmargin: vec![],
        amargin: 1.0,
        hessian_margin: None,
    };
    let s = solve_subset(&p, &[0, 1], &[], "t", &QpSettings::default()).unwrap();
    let k12 = (-lam * 1.0f64).exp();
    let want = 1.0 / (1.0 - k12);
    let k = certificate_of(&p, &s);
    show("two points", &k);
    assert!((k.dual_objective + want).abs() <= 1e-8 * want, "D {} vs {}", k.dual_objective, -want);
    assert!((k.primal_objective - want).abs() <= 1e-8 * want, "P {} vs {want}", k.primal_objective);
    assert!((k.dual_objective - s.objective).abs() <= 1e-10 * want, "D vs the solver's objective {}", s.objective);
    assert!(k.gap_relative <= 1e-8 && k.residual_relative <= 1e-8 && k.certified, "{k:?}");
    // Exactly the optimum, then α × 1.01: margins 1.01, ‖w‖² = 1.0201·2A, P + D = ‖w‖² − Σα = 0.0202·A
    // against P = 1.0201·A.
    let exact = QpSolution { alpha: vec![want, want], ..s.clone() };
    let k = certificate_of(&p, &exact);
    assert!(k.gap_relative <= 1e-14 && k.residual_relative <= 1e-14, "{k:?}");
    let off = QpSolution { alpha: vec![1.01 * want, 1.01 * want], ..s };
    let k = certificate_of(&p, &off);
    show("two points, α × 1.01", &k);
    assert!(
        !k.certified && (k.gap_relative - 0.0202 / 1.0201).abs() < 1e-9 && (k.alpha_residual - 0.01).abs() < 1e-9,
        "{k:?}"
    );
}

/// Small problems (α, β, γ and Z; the Hessian constraint inactive and active) solved by
/// clarabel's full solve: certified to 1e-8, before and after the fit's polish; perturbed
/// solutions are not.
#[test]
fn clarabel_full_solve_is_certified_and_perturbed_solutions_are_not() {
    let cases = [
        ("curved-2d/0", example_problem(ExampleKind::Curved2d, 2, 15, 0, 0.5, 0.01)),
        ("curved-3d/1", example_problem(ExampleKind::Curved3d, 2, 15, 1, 0.8, 0.01)),
        // A Hessian margin that makes Z active (tests/smo.rs' case).
        ("active Z", example_problem(ExampleKind::Curved2d, 3, 30, 1, 0.5, 0.5)),
    ];
    for (name, p) in &cases {
        let (sol, k) = full_solve(p);
        show(&format!("{name} clarabel"), &k);
        let active_z = sol.curvature.iter().any(|z| z.abs() > 1e-6);
        assert_eq!(active_z, *name == "active Z", "{name}: Z {:?}", sol.curvature);
        assert!(k.gap_relative <= 1e-8 && k.residual_relative <= 1e-8 && k.certified, "{name}: {k:?}");
        let rel = (k.dual_objective - sol.objective).abs() / sol.objective.abs();
        assert!(rel <= 1e-9, "{name}: D {} vs clarabel's objective {}", k.dual_objective, sol.objective);
        // The fit (clarabel, then the active-set polish) reports its certificate in the checks.
        let o = ClassFitOptions { solver: SolverKind::Full, ..ClassFitOptions::default() };
        let fit = fit_class(p, name, &o, &|_| {}).unwrap();
        let kf = &fit.checks.kkt;
        show(&format!("{name} fit"), kf);
        assert!(kf.gap_relative <= 1e-8 && kf.residual_relative <= 1e-8 && kf.certified, "{name}: {kf:?}");
        assert!((kf.dual_objective - fit.stats.objective).abs() <= 1e-9 * fit.stats.objective.abs());

        // α × 1.01.
        let mut scaled = sol.clone();
        scaled.alpha.iter_mut().for_each(|a| *a *= 1.01);
        let ks = certificate_of(p, &scaled);
        show(&format!("{name} α × 1.01"), &ks);
        assert!(!ks.certified && ks.gap_relative.max(ks.residual_relative) > 1e-4, "{name}: {ks:?}");
        // One β set to C/2: the one with the largest Lyapunov slack (β = 0 at the optimum).
        let h = h_from_solution(p, &sol, 1e-8);
        let j = (0..p.n_beta())
            .max_by(|&a, &b| {
                let s = |j: usize| {
                    let (_, g) = h.value_grad(p.b_pos(j));
                    p.b_dir(j).iter().zip(&g).map(|(v, g)| v * g).sum::<f64>()
                };
                s(a).total_cmp(&s(b))
            })
            .unwrap();
        let mut moved = sol.clone();
        moved.beta[j] = p.c_beta / 2.0;
        let km = certificate_of(p, &moved);
        show(&format!("{name} β_{j} = C/2"), &km);
        assert!(!km.certified && km.gap_relative.max(km.residual_relative) > 1e-4, "{name}: {km:?}");
        // The same with the model of the optimum as the primal point: only the dual moved, and the
        // gap sees it.
        let kd = certificate(p, &moved, &h);
        show(&format!("{name} β_{j} = C/2, optimum's h"), &kd);
        assert!(!kd.certified && kd.gap_relative > 1e-4, "{name}: {kd:?}");
    }
}

/// The exact finish of the face (`asvm_train::pdas`, run by the Newton finish): on the recorded-like
/// set at σ = 0.0006, C = 1000 (the `Angle` class: 1,045 free variables, more than the polish
/// solves) the Newton finish alone stops with a duality gap of 6.9e-8 and a KKT residual of
/// 8.5e-12; its exact finish reaches 1.1e-10 and 8.4e-15 (measured), at the same objective.
#[test]
fn exact_finish_of_the_face_closes_the_gap_the_newton_finish_leaves() {
    let sigma = 0.0006;
    let data = generate_recorded(&RecordedOptions { points: Some(1372), ..RecordedOptions::default() });
    let path = Path::new("recorded-1372");
    let set = TrainingSet::build_with(&data, &[], path, &Preprocess::for_sigma(sigma)).unwrap();
    let class = set.labels.iter().position(|l| l == "Angle").expect("the Angle class");
    let p = set.class_problem(class, sigma, 1000.0, Some(0.01 / (sigma * sigma)));
    let solve = |face: bool| {
        let mut o = ClassFitOptions::default();
        if !face {
            o.newton.face = None;
        }
        let (sol, _, _, _) = solve_class(&p, "Angle", &o, &|_| {}).unwrap();
        let k = certificate(&p, &sol, &h_from_solution(&p, &sol, 0.0));
        show(if face { "with the exact finish" } else { "Newton finish alone" }, &k);
        (sol, k)
    };
    let (_, newton) = solve(false);
    let (sol, exact) = solve(true);
    assert!(exact.gap_relative <= 1e-9 && exact.residual_relative <= 1e-12, "{exact:?}");
    let rel = (exact.dual_objective - newton.dual_objective).abs() / newton.dual_objective.abs();
    assert!(rel <= 1e-9, "objectives {} and {}", exact.dual_objective, newton.dual_objective);
    assert!(sol.exact_zeros && sol.beta.iter().all(|b| (0.0..=p.c_beta).contains(b)), "a point of the box");
}

/// `train` with `solver`; `hm` the relative Hessian margin.
fn fit_set(data: &Dataset, sigma: f64, c: f64, hm: f64, solver: SolverKind) -> TrainedModel {
    let mut o = TrainOptions { sigma, c, base_ds: BaseDsChoice::Linear, ..TrainOptions::default() };
    o.fit.solver = solver;
    o.fit.hessian_margin = Some(hm);
    train(data, Path::new("set"), &o, &|_, _| {}).expect("the set trains").0
}

/// What is wrong with the certificates of `m` (none certified, the stored checks not carrying the
/// trainer's, D not the reported objective), one line per class.
fn uncertified(m: &TrainedModel, what: &str) -> Vec<String> {
    let mut bad = vec![];
    for c in &m.classes {
        let k = &c.checks.kkt;
        show(&format!("{what} {}", c.label), k);
        if !k.certified {
            bad.push(format!("{what} {}: not certified: {k:?}", c.label));
        }
        let t = c.checks.trainer_f64.as_deref().expect("the trainer's f64 checks");
        assert_eq!(&t.kkt, k, "{what} {}: the stored checks carry the trainer's certificate", c.label);
        let rel = (k.dual_objective - c.stats.objective).abs() / c.stats.objective.abs();
        if rel > 1e-9 {
            bad.push(format!("{what} {}: D {} vs objective {}", c.label, k.dual_objective, c.stats.objective));
        }
    }
    bad
}

/// The default solver (SMO, polish) and clarabel's working set on every built-in set
/// (subsampled: 3 demonstrations × 40 samples per class) at two σ, the dense 240-point set of
/// `tests/stored_checks.rs` (σ = 0.05, C = 1000) and an active Hessian constraint: the same
/// objective per class to 1e-6 relative, both certified. (Every set is fitted before the test
/// fails, so that its message lists every failure.)
#[test]
fn default_solver_and_clarabel_reach_the_same_certified_optimum() {
    let t0 = Instant::now();
    let small = ExampleOptions { demos: 3, samples: 40, ..ExampleOptions::default() };
    let mut sets: Vec<(String, Dataset, f64, f64, f64)> = Vec::new();
    for (name, kind) in ExampleKind::ALL {
        for sigma in [0.3, 0.8] {
            sets.push((format!("{name} σ={sigma}"), generate(kind, &small), sigma, 10.0, 0.01));
        }
    }
    let dense = generate(ExampleKind::Curved2d, &ExampleOptions { demos: 1, samples: 60, ..ExampleOptions::default() });
    sets.push(("dense curved-2d σ=0.05 C=1000".into(), dense, 0.05, 1000.0, 0.01));
    let z = generate(ExampleKind::Curved2d, &ExampleOptions { demos: 3, samples: 30, ..ExampleOptions::default() });
    sets.push(("curved-2d σ=0.5, Hessian margin 0.5".into(), z, 0.5, 10.0, 0.5));
    let mut bad = vec![];
    for (name, data, sigma, c, hm) in &sets {
        let t = Instant::now();
        let a = fit_set(data, *sigma, *c, *hm, SolverKind::Auto);
        let b = fit_set(data, *sigma, *c, *hm, SolverKind::WorkingSet);
        println!("{name}: {:.2} s", t.elapsed().as_secs_f64());
        bad.extend(uncertified(&a, &format!("{name} default")));
        bad.extend(uncertified(&b, &format!("{name} working set")));
        for (x, y) in a.classes.iter().zip(&b.classes) {
            let rel = (x.stats.objective - y.stats.objective).abs() / y.stats.objective.abs();
            println!(
                "{name} {}: default {:.12e}, working set {:.12e}: {rel:.1e}",
                x.label, x.stats.objective, y.stats.objective
            );
            if rel > 1e-6 {
                bad.push(format!("{name} {}: objectives differ by {rel:e}", x.label));
            }
        }
    }
    println!("all sets: {:.1} s", t0.elapsed().as_secs_f64());
    assert!(bad.is_empty(), "{} failures:\n{}", bad.len(), bad.join("\n"));
}

/// What fails of `tests/recorded_fit.rs`' checks of the stored model, and of the certificate, one
/// line per failure (every class is checked before the test fails).
fn recorded_failures(m: &TrainedModel, what: &str) -> Vec<String> {
    let mut bad = vec![];
    for c in &m.classes {
        let k = &c.checks;
        println!(
            "{what} {}: {} α-SVs {} β-SVs ({} at C), objective {:.10e}, {:.2} s; {}: margin {:.2e}, Lyapunov violations {} (below C {}), H eig {:?}{}",
            c.label,
            c.stats.alpha_svs,
            c.stats.beta_svs,
            c.stats.beta_at_c,
            c.stats.objective,
            c.stats.seconds,
            k.evaluator,
            k.worst_margin,
            k.lyapunov_violations,
            k.lyapunov_violations_below_c,
            k.hessian_eigenvalues,
            k.stored_unavailable.as_ref().map(|s| format!(" (stored model unavailable: {s})")).unwrap_or_default()
        );
        show(&format!("{what} {}", c.label), &k.kkt);
        let f = k.trainer_f64.as_deref().expect("the trainer's f64 checks");
        let mut fail = |ok: bool, msg: String| {
            if !ok {
                bad.push(format!("{what} {}: {msg}", c.label));
            }
        };
        fail(k.worst_margin >= 0.0, format!("margin {:e}", k.worst_margin));
        fail(
            k.lyapunov_violations_below_c == 0,
            format!("{} Lyapunov violations below C (worst {:e})", k.lyapunov_violations_below_c, k.worst_lyapunov),
        );
        fail(k.strict_maximum, format!("not a strict maximum: {:?}", k.hessian_eigenvalues));
        fail(
            f.grad_at_attractor <= 1e-6 * f.max_grad,
            format!("|∇h(x*)| {:e} of max {:e}", f.grad_at_attractor, f.max_grad),
        );
        fail(k.kkt.certified, format!("not certified: {:?}", k.kkt));
        // What f64 resolves of the gap here: a certified gap must be above it to mean anything.
        fail(
            k.kkt.gap_floor_relative > 0.0 && k.kkt.gap_floor_relative <= KKT_CERT_TOL,
            format!("the gap's rounding floor {:e} ({} nearly active)", k.kkt.gap_floor_relative, k.kkt.near_active),
        );
    }
    bad
}

/// One case of the σ sweep: the 1,372-point recorded-like set at σ (m) and C, default solver.
fn recorded(sigma: f64, c: f64) {
    let data = generate_recorded(&RecordedOptions { points: Some(1372), ..RecordedOptions::default() });
    let t = Instant::now();
    let mut o = TrainOptions { sigma, c, base_ds: BaseDsChoice::Linear, ..TrainOptions::default() };
    o.fit.solver = SolverKind::Auto;
    let r = train(&data, Path::new("recorded-1372"), &o, &|_, _| {});
    let secs = t.elapsed().as_secs_f64();
    let what = format!("σ={sigma} C={c}");
    let (m, _) = r.unwrap_or_else(|e| panic!("{what}: failed after {secs:.1} s: {e}"));
    println!("{what}: {secs:.1} s");
    let bad = recorded_failures(&m, &what);
    let worst = |f: fn(&KktCertificate) -> f64| m.classes.iter().map(|c| f(&c.checks.kkt)).fold(0.0, f64::max);
    println!(
        "SWEEP σ={sigma} C={c}: {secs:.1} s, worst gap {:.1e}, worst residual {:.1e} (limit {KKT_CERT_TOL:.0e}), {} failures",
        worst(|k| k.gap_relative),
        worst(|k| k.residual_relative),
        bad.len()
    );
    assert!(bad.is_empty(), "{} failures:\n{}", bad.len(), bad.join("\n"));
}

/// One test of the σ sweep.
macro_rules! sweep_case {
    ($name:ident, $sigma:expr, $c:expr) => {
        #[test]
        fn $name() {
            recorded($sigma, $c);
        }
    };
}

sweep_case!(recorded_sigma_0_0006_c_10, 0.0006, 10.0);
sweep_case!(recorded_sigma_0_0006_c_1000, 0.0006, 1000.0);
sweep_case!(recorded_sigma_0_0012_c_10, 0.0012, 10.0);
sweep_case!(recorded_sigma_0_0012_c_1000, 0.0012, 1000.0);
sweep_case!(recorded_sigma_0_003_c_10, 0.003, 10.0);
sweep_case!(recorded_sigma_0_003_c_1000, 0.003, 1000.0);
sweep_case!(recorded_sigma_0_006_c_10, 0.006, 10.0);
sweep_case!(recorded_sigma_0_006_c_1000, 0.006, 1000.0);
