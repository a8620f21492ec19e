//! The fit checks hold for the model as written (issue 20, item 4): the f32 file, parsed and
//! evaluated by asvm-core at every training point, has no margin below 1 and no Lyapunov
//! violation at a β below C, and the fit report's figures are exactly that recomputation. Without
//! the safety margins the same fit's f32 file does violate (so the test can fail).

use std::path::Path;

use asvm_core::profile::Standard;
use asvm_core::ScalarKind;
use asvm_train::data::Dataset;
use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::model_io::TrainedModel;
use asvm_train::problem::TrainingSet;
use asvm_train::train::{train, BaseDsChoice, TrainOptions};

/// A dense 2-D set: curved-2d with 1 demonstration × 60 samples per class (240 points in a
/// scene about 3 units wide), σ = 0.05, C = 1000 (σ a sixtieth of the scene, as σ = 0.01 m in a
/// 0.3 m scene of the recorded data of issue 20 is a thirtieth), shifted by `offset` (coordinates
/// far from 0 round coarser against σ).
fn dense(offset: f64) -> Dataset {
    let mut d = generate(ExampleKind::Curved2d, &ExampleOptions { demos: 1, samples: 60, ..ExampleOptions::default() });
    for c in &mut d.classes {
        for demo in &mut c.demos {
            for x in &mut demo.positions {
                for v in x.iter_mut() {
                    *v += offset;
                }
            }
        }
    }
    d
}

fn options(stored_checks: bool) -> TrainOptions {
    TrainOptions { sigma: 0.05, c: 1000.0, base_ds: BaseDsChoice::Linear, stored_checks, ..TrainOptions::default() }
}

/// The independent recomputation from the file: per class (worst y·h − 1, Lyapunov violations
/// at β below C, worst v̂ᵀ∇h, ‖∇h(x*)‖), and the largest |h_f32 − h_f64| and relative
/// ‖∇h_f32 − ∇h_f64‖ over the training points.
struct FromFile {
    worst_margin: f64,
    violations_below_c: usize,
    violations: usize,
    worst_lyapunov: f64,
    grad_at_attractor: f64,
    dh: f64,
    dg_rel: f64,
}

fn recompute(data: &Dataset, model: &TrainedModel) -> Vec<FromFile> {
    let bytes = model.to_bytes(ScalarKind::F32).unwrap();
    let core = Standard::<f32, 2>::from_bytes(&bytes).unwrap();
    let set = TrainingSet::build(data, &[], Path::new("dense")).unwrap();
    let f32x = |x: &[f64]| [x[0] as f32, x[1] as f32];
    let eval = |m: usize, x: &[f64]| {
        let mut g = [0f32; 2];
        let h = core.classes[m].value_and_gradient(&f32x(x), &mut g);
        (h as f64, [g[0] as f64, g[1] as f64])
    };
    (0..model.classes.len())
        .map(|m| {
            let tc = &model.classes[m];
            let c_beta = model.c;
            let at_c = |x: &[f64]| tc.h.centres.iter().any(|c| c.2 >= c_beta * (1.0 - 1e-6) && c.0.as_slice() == x);
            let mut r = FromFile {
                worst_margin: f64::INFINITY,
                violations_below_c: 0,
                violations: 0,
                worst_lyapunov: 0.0,
                grad_at_attractor: 0.0,
                dh: 0.0,
                dg_rel: 0.0,
            };
            for s in &set.samples {
                let y = if s.class == m { 1.0 } else { -1.0 };
                let (h, g) = eval(m, &s.x);
                r.worst_margin = r.worst_margin.min(y * h - 1.0);
                let (h64, g64) = tc.h.value_grad(&s.x);
                r.dh = r.dh.max((h - h64).abs());
                let gn = (g64[0] * g64[0] + g64[1] * g64[1]).sqrt();
                let dg = ((g[0] - g64[0]).powi(2) + (g[1] - g64[1]).powi(2)).sqrt();
                if gn > 0.0 {
                    r.dg_rel = r.dg_rel.max(dg / gn);
                }
                if let (true, Some(v)) = (s.class == m, &s.dir) {
                    let l = v[0] * g[0] + v[1] * g[1];
                    if l < 0.0 {
                        r.violations += 1;
                        if !at_c(&s.x) {
                            r.violations_below_c += 1;
                        }
                    }
                    r.worst_lyapunov = r.worst_lyapunov.min(l);
                }
            }
            let mut g = [0f32; 2];
            core.classes[m].value_and_gradient(&core.classes[m].attractor, &mut g);
            r.grad_at_attractor = ((g[0] as f64).powi(2) + (g[1] as f64).powi(2)).sqrt();
            r
        })
        .collect()
}

fn show(tag: &str, model: &TrainedModel, file: &[FromFile]) {
    for (c, f) in model.classes.iter().zip(file) {
        println!(
            "{tag} class {}: {} α-SVs {} β-SVs ({} at C), {:.2} s | file f32: margin {:.3e}, Lyapunov violations {} (below C {}), worst {:.3e}, |∇h(x*)| {:.2e}, max |Δh| {:.2e}, max rel |Δ∇h| {:.2e} | report: {} margin {:.3e} viol {} (below C {}) | safety {:?}",
            c.label, c.stats.alpha_svs, c.stats.beta_svs, c.stats.beta_at_c, c.stats.seconds,
            f.worst_margin, f.violations, f.violations_below_c, f.worst_lyapunov, f.grad_at_attractor, f.dh, f.dg_rel,
            c.checks.evaluator, c.checks.worst_margin, c.checks.lyapunov_violations, c.checks.lyapunov_violations_below_c,
            c.checks.safety
        );
    }
}

#[test]
fn the_f32_file_meets_the_constraints_the_report_states() {
    for offset in [20.0] {
        let data = dense(offset);
        let (model, warnings) = train(&data, Path::new("dense"), &options(true), &|_, _| {}).unwrap();
        let file = recompute(&data, &model);
        show(&format!("offset {offset}, with margins:"), &model, &file);
        assert!(!warnings.iter().any(|w| w.msg.contains("as stored")), "{warnings:?}");
        for (c, f) in model.classes.iter().zip(&file) {
            let k = &c.checks;
            assert_eq!(k.evaluator, "f32");
            // The file meets the targets...
            assert!(f.worst_margin >= 0.0, "{}: margin {:e} in the f32 file", c.label, f.worst_margin);
            assert_eq!(f.violations_below_c, 0, "{}: Lyapunov violations below C in the f32 file", c.label);
            // ... and the report states exactly what the file gives.
            assert_eq!(k.worst_margin, f.worst_margin, "{}", c.label);
            assert_eq!(k.lyapunov_violations, f.violations, "{}", c.label);
            assert_eq!(k.lyapunov_violations_below_c, f.violations_below_c, "{}", c.label);
            assert_eq!(k.worst_lyapunov, f.worst_lyapunov, "{}", c.label);
            assert_eq!(k.grad_at_attractor, f.grad_at_attractor, "{}", c.label);
            assert!(k.strict_maximum, "{}: {:?}", c.label, k.hessian_eigenvalues);
            let delta = k.hessian_margin.unwrap();
            assert!(*k.hessian_eigenvalues.last().unwrap() <= -delta, "{}: {:?}", c.label, k.hessian_eigenvalues);
            let s = k.safety.as_ref().expect("safety margins");
            assert!(s.alpha_margin > 1.0 && !s.violated, "{s:?}");
            // The trainer's f64 optimum is still there, exact, against the margins it solved.
            let t = k.trainer_f64.as_ref().expect("trainer checks");
            assert_eq!(t.evaluator, "trainer-f64");
            assert!(t.worst_margin >= -1e-9, "{}: {:e}", c.label, t.worst_margin);
            assert_eq!(t.lyapunov_violations_below_c, 0);
        }
    }
}

#[test]
fn without_the_safety_margins_the_f32_file_violates() {
    let data = dense(20.0);
    let (model, _) = train(&data, Path::new("dense"), &options(false), &|_, _| {}).unwrap();
    let file = recompute(&data, &model);
    show("offset 20, no margins:", &model, &file);
    // The trainer's f64 checks say all is well...
    for c in &model.classes {
        assert_eq!(c.checks.evaluator, "trainer-f64");
        assert!(c.checks.worst_margin >= -1e-9 && c.checks.lyapunov_violations_below_c == 0, "{}", c.label);
    }
    // ... but the f32 file breaks a constraint.
    let broken = file.iter().filter(|f| f.worst_margin < 0.0 || f.violations_below_c > 0).count();
    assert!(broken > 0, "the f32 file of the fit without margins meets every constraint: the test shows nothing");
}

/// asvm-core's `Class::hessian` (what the stored checks use at x*) is the trainer's analytic
/// Hessian, curvature term included, in f64; the f32 one agrees to f32 rounding.
#[test]
fn the_core_hessian_is_the_trainers() {
    use asvm_train::hfun::HFunction;
    use asvm_train::model_io::stored_eval;
    let centres = vec![
        (vec![0.3, -0.2], 1.5, 0.0, vec![0.0, 0.0]),
        (vec![-0.1, 0.4], -0.7, 2.0, vec![0.6, 0.8]),
        (vec![0.2, 0.25], 0.0, 1.2, vec![-1.0, 0.0]),
    ];
    let h =
        HFunction::new(4.0, 0.3, centres, vec![0.05, 0.1], vec![0.4, -0.3]).with_curvature(&[0.02, 0.005, 0.005, 0.01]);
    let want = h.hessian(&h.attractor);
    let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (s, tol) in [(ScalarKind::F64, 1e-12), (ScalarKind::F32, 1e-5)] {
        let got = stored_eval("a", &h, s, &[]).unwrap().hessian_at_attractor;
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() <= tol * scale, "{s:?}: {got:?} vs {want:?}");
        }
    }
}
