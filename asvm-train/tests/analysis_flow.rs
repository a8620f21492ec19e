//! The analysis module: grid convergence of a small trained model, a planted spurious attractor,
//! r_ROA, e_m, the grid search and the PNG figures.

use asvm_core::profile::Standard;
use asvm_core::{BaseDs, Centre, Class, ScalarKind};
use asvm_train::analysis::gridsearch::{grid_search, GridOptions};
use asvm_train::analysis::plot::{plot_flow_2d, plot_gridsearch, Overlay};
use asvm_train::analysis::report::{report, ReportOptions};
use asvm_train::analysis::{
    field_from_trained, find_spurious, grid_convergence, roa, velocity_error, CoreField, Region, RoaOptions, SimOptions,
};
use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::train::{train, TrainOptions};
use std::path::Path;

fn small_2d() -> asvm_train::data::Dataset {
    generate(ExampleKind::Curved2d, &ExampleOptions { demos: 5, samples: 30, ..ExampleOptions::default() })
}

fn assert_png(path: &Path, min_bytes: u64) {
    let meta = std::fs::metadata(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(meta.len() > min_bytes, "{} is only {} bytes", path.display(), meta.len());
    let head = std::fs::read(path).unwrap();
    assert_eq!(&head[1..4], b"PNG");
}

#[test]
fn trained_model_grid_converges_and_report_writes_figures() {
    let data = small_2d();
    let quiet = |_: &str, _: String| {};
    // A wide kernel: with σ = 1 every start of the data's bounding box reaches its own attractor.
    let opts = TrainOptions { sigma: 1.0, ..TrainOptions::default() };
    let (model, _) = train(&data, Path::new("small.csv"), &opts, &quiet).unwrap();
    let f = field_from_trained(&model, ScalarKind::F32).unwrap();
    let region = Region::around(Some(&data), f.as_ref(), 1.0);
    let starts = region.grid(21);
    let o = SimOptions { stop_rel: 1.0, ..SimOptions::default() };
    let (g, trajs) = grid_convergence(f.as_ref(), &starts, &o, false);
    assert_eq!(g.non_finite, 0);
    assert!(trajs.iter().all(|t| t.end.iter().all(|v| v.is_finite())));
    for m in 0..f.classes() {
        assert!(g.starts[m] > 0);
        assert!(g.fraction[m] >= 0.99, "class {m}: {}/{} converged", g.converged_own[m], g.starts[m]);
    }
    // e_m is finite and modest on the training data.
    let em = velocity_error(f.as_ref(), &data);
    assert!(em.iter().all(|e| e.is_finite() && *e < 100.0), "{em:?}");
    // r_ROA of every class.
    let ro = RoaOptions { levels: 8, rays: 16, ..RoaOptions::default() };
    for m in 0..f.classes() {
        let r = roa(f.as_ref(), m, &ro);
        assert!(r.h_star > 0.0 && (0.0..=1.0).contains(&r.r_roa), "{r:?}");
    }
    // The report with its figure.
    let dir = tempfile::tempdir().unwrap();
    let opts = ReportOptions {
        grid: 11,
        roa: RoaOptions { levels: 5, rays: 12, ..RoaOptions::default() },
        progress: false,
        ..ReportOptions::default()
    };
    let out = report(f.as_ref(), &data, Some(&data), Some(&model.report_json()), dir.path(), &opts).unwrap();
    let js: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap();
    assert_eq!(js["classes"].as_array().unwrap().len(), 4);
    assert!(js["classes"][0]["roa"]["r_roa"].is_number());
    assert!(js["classes"][0]["fit_checks"]["hessian_eigenvalues"].is_array());
    assert!(out.files.iter().any(|p| p.ends_with("flow.png")));
    assert_png(&dir.path().join("flow.png"), 30_000);
}

/// One class at the origin whose h has a second bump at (3, 0): the base DS ẋ = −x pushes
/// trajectories from the right into the bump, where the flow (which must climb h) is trapped.
fn planted() -> CoreField<f64, 2> {
    let mut m: Box<Standard<f64, 2>> = Standard::boxed();
    (m.epsilon, m.fade_radius) = (0.05, 0.05);
    let base = BaseDs::linear([[-1.0, 0.0], [0.0, -1.0]], [[1.0, 0.0], [0.0, 1.0]]).unwrap();
    let mut c = Class::new("a", [0.0, 0.0], 2.0, -0.5, [0.0, 0.0], base).unwrap();
    c.set_centres(&[Centre::new([0.0, 0.0], 1.0, 0.0, [1.0, 0.0]), Centre::new([3.0, 0.0], 1.0, 0.0, [1.0, 0.0])])
        .unwrap();
    m.push_class(c).unwrap();
    m.validate().unwrap();
    CoreField(m)
}

#[test]
fn planted_spurious_attractor_is_found() {
    let f = planted();
    let region = Region { lo: vec![-1.0, -1.5], hi: vec![4.5, 1.5] };
    let starts = region.grid(15);
    let o = SimOptions { stop_rel: 1.0, ..SimOptions::default() };
    let (g, trajs) = grid_convergence(&f, &starts, &o, false);
    assert_eq!(g.non_finite, 0);
    let sp = find_spurious(&f, &trajs);
    assert!(!sp.is_empty(), "no spurious attractor found");
    let near: Vec<_> = sp.iter().filter(|s| (s.position[0] - 3.0).abs() < 0.05 && s.position[1].abs() < 0.05).collect();
    assert_eq!(near.len(), 1, "{sp:?}");
    assert!(near[0].starts > 5);
    assert!(near[0].grad_norm < 1e-6);
    // No spurious point at the real attractor.
    assert!(sp.iter().all(|s| s.position[0].abs() > 0.5));
    // Level sets around x* (first crossings along rays) all lead to x*.
    let r = roa(&f, 0, &RoaOptions { levels: 10, rays: 16, reach: 1.5, ..RoaOptions::default() });
    assert!(r.r_roa > 0.9 && r.r_roa <= 1.0, "{r:?}");
    // And it is drawn.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("planted.png");
    let ov = Overlay { spurious: sp.iter().map(|s| s.position.clone()).collect(), ..Overlay::default() };
    plot_flow_2d(&f, &region.lo, &region.hi, &ov, &p, "planted spurious attractor").unwrap();
    assert_png(&p, 30_000);
}

#[test]
fn gridsearch_splits_by_demo_and_plots() {
    let data = generate(ExampleKind::Curved2d, &ExampleOptions { demos: 3, samples: 20, ..ExampleOptions::default() });
    let go = GridOptions {
        sigmas: vec![0.25, 0.4],
        cs: vec![10.0],
        folds: 3,
        train: TrainOptions::default(),
        progress: false,
        flow: None,
    };
    let gs = grid_search(&data, Path::new("g.csv"), &go).unwrap();
    assert_eq!(gs.folds.len(), 2 * 3 * 4);
    assert!(gs.folds.iter().all(|r| r.error.is_none() && r.test_em.is_finite() && r.train_em.is_finite()));
    assert!(gs.sigmas_ok());
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("gs.png");
    plot_gridsearch(&gs, &p, "e_m vs σ").unwrap();
    assert_png(&p, 10_000);
    assert!(gs.summary_csv().lines().count() == 1 + 2 * 4);
}

trait Ok2 {
    fn sigmas_ok(&self) -> bool;
}
impl Ok2 for asvm_train::analysis::gridsearch::GridSearch {
    fn sigmas_ok(&self) -> bool {
        [0.25, 0.4].contains(&self.best_sigma) && self.best_test_em.is_finite()
    }
}

fn flow_score(sigma: f64, fraction: f64, r_roa: f64, passed: bool) -> asvm_train::analysis::gridsearch::FlowScore {
    asvm_train::analysis::gridsearch::FlowScore {
        sigma,
        c: 10.0,
        grid_fraction: vec![1.0, fraction],
        r_roa: vec![1.0, r_roa],
        non_finite: 0,
        sv_fraction: 0.05,
        passed,
        error: None,
        certified: None,
    }
}

fn summary_rows(rows: &[(f64, f64, f64)]) -> Vec<asvm_train::analysis::gridsearch::Summary> {
    rows.iter()
        .flat_map(|&(sigma, a, b)| {
            [("a", a), ("b", b)].map(|(class, test_em)| asvm_train::analysis::gridsearch::Summary {
                sigma,
                c: 10.0,
                class: class.into(),
                train_em: 1.0,
                test_em,
                folds_ok: 5,
            })
        })
        .collect()
}

#[test]
fn selection_by_flow_skips_the_least_error_sigma_when_its_flow_fails() {
    use asvm_train::analysis::gridsearch::select;
    // σ = 0.3 has the least e_m but its flow fails; of the passing ones 1.0 has the lesser e_m.
    let summary = summary_rows(&[(0.3, 8.0, 10.0), (0.8, 9.0, 12.0), (1.0, 9.0, 11.0)]);
    let flow = vec![flow_score(0.3, 0.7, 0.0, false), flow_score(0.8, 1.0, 1.0, true), flow_score(1.0, 1.0, 0.9, true)];
    assert_eq!(select(&summary, None).0 .0, 0.3, "by e_m alone");
    let ((s, c, e), how) = select(&summary, Some(&flow));
    assert_eq!((s, c, e), (1.0, 10.0, 10.0), "{how}");
    // Nothing passes: the largest worst-class grid fraction wins, then r_ROA, then e_m.
    let flow =
        vec![flow_score(0.3, 0.7, 0.9, false), flow_score(0.8, 0.97, 0.2, false), flow_score(1.0, 0.97, 0.6, false)];
    let ((s, _, e), how) = select(&summary, Some(&flow));
    assert_eq!((s, e), (1.0, 10.0), "{how}");
    assert!(how.contains("closest"));
    // A σ with a class lacking a test error is never chosen.
    let summary = summary_rows(&[(0.8, f64::NAN, 1.0), (1.0, 9.0, 11.0)]);
    let flow = vec![flow_score(0.8, 1.0, 1.0, true), flow_score(1.0, 1.0, 1.0, true)];
    assert_eq!(select(&summary, Some(&flow)).0 .0, 1.0);
}

#[test]
fn gridsearch_scores_the_flow_of_every_sigma() {
    use asvm_train::analysis::gridsearch::FlowOptions;
    let data = generate(ExampleKind::Curved2d, &ExampleOptions { demos: 3, samples: 20, ..ExampleOptions::default() });
    let go = GridOptions {
        sigmas: vec![0.25, 1.0],
        cs: vec![10.0],
        folds: 3,
        train: TrainOptions::default(),
        progress: false,
        flow: Some(FlowOptions {
            grid: 9,
            roa: RoaOptions { levels: 4, rays: 8, ..RoaOptions::default() },
            ..FlowOptions::default()
        }),
    };
    let gs = grid_search(&data, Path::new("g.csv"), &go).unwrap();
    assert_eq!(gs.flow.len(), 2);
    for f in &gs.flow {
        assert!(f.error.is_none(), "{f:?}");
        assert_eq!(f.grid_fraction.len(), 4);
        assert!(f.r_roa.iter().all(|r| (0.0..=1.0).contains(r)), "{f:?}");
        assert!(f.sv_fraction > 0.0 && f.sv_fraction < 1.0);
    }
    let chosen = gs.flow.iter().find(|f| f.sigma == gs.best_sigma).unwrap();
    assert_eq!(chosen.passed, gs.flow.iter().any(|f| f.passed), "{}", gs.selection);
    assert_eq!(gs.flow_csv().lines().count(), 1 + 2 * 4);
}
