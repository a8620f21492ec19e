//! σ follows the units of the data (`asvm_train::scale`): the same demonstrations in m and in mm
//! (positions and velocities × 1000) get a default σ 1000 times larger, and the same model up to
//! that scale: the same support vectors, h equal and ∇h divided by 1000 at the scaled points, the
//! modulated velocity multiplied by 1000.
//!
//! C bounds the Lyapunov multipliers β, which carry the units of 1/∇h (they scale with the
//! positions): a β at C in one unit system is not at C in the other, so these data are fitted
//! where no β reaches C.

use std::path::Path;

use asvm_core::ScalarKind;
use asvm_train::analysis::field_from_trained;
use asvm_train::data::Dataset;
use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::scale::default_sigma;
use asvm_train::train::{train, TrainOptions, SIGMA_FROM_DATA};

const K: f64 = 1000.0;

fn scaled(d: &Dataset, k: f64) -> Dataset {
    let mut s = d.clone();
    for c in &mut s.classes {
        for dm in &mut c.demos {
            for v in dm.positions.iter_mut().chain(dm.velocities.iter_mut()).flatten() {
                *v *= k;
            }
        }
    }
    s
}

fn close(a: f64, b: f64, rel: f64, scale: f64) -> bool {
    (a - b).abs() <= rel * scale.max(a.abs()).max(b.abs())
}

#[test]
fn the_same_demonstrations_in_mm_give_the_model_in_m_scaled() {
    let m = generate(ExampleKind::Curved2d, &ExampleOptions { demos: 3, samples: 40, ..ExampleOptions::default() });
    let mm = scaled(&m, K);
    let (cm, cmm) =
        (default_sigma(&m, &[], Path::new("m.csv")).unwrap(), default_sigma(&mm, &[], Path::new("mm.csv")).unwrap());
    assert!(close(cmm.sigma, K * cm.sigma, 1e-12, 0.0), "σ {} m, {} mm", cm.sigma, cmm.sigma);
    for (a, b) in [
        (cm.attractor_spacing, cmm.attractor_spacing),
        (cm.reach, cmm.reach),
        (cm.demo_gap, cmm.demo_gap),
        (cm.sample_step, cmm.sample_step),
    ] {
        assert!(close(b, K * a, 1e-9, 0.0), "{cm:?} vs {cmm:?}");
    }
    assert_eq!(cm.bound, cmm.bound);

    // The library's default σ is the data's.
    let o = TrainOptions::default();
    assert_eq!(o.sigma, SIGMA_FROM_DATA);
    let (a, _) = train(&m, Path::new("m.csv"), &o, &|_, _| {}).unwrap();
    let (b, _) = train(&mm, Path::new("mm.csv"), &o, &|_, _| {}).unwrap();
    assert_eq!(a.sigma, cm.sigma);
    assert_eq!(b.sigma, cmm.sigma);
    assert!(close(b.epsilon, K * a.epsilon, 1e-9, 0.0) && close(b.fade_radius, K * a.fade_radius, 1e-9, 0.0));

    for (ca, cb) in a.classes.iter().zip(&b.classes) {
        assert!(ca.stats.beta_at_c == 0 && cb.stats.beta_at_c == 0, "class {}: a β at C", ca.label);
        // The same support vectors: the same candidates, in the same order, and the same centres.
        assert_eq!(ca.support, cb.support, "class {}", ca.label);
        assert_eq!(ca.h.centres.len(), cb.h.centres.len());
        assert!(!ca.h.centres.is_empty());
        let big_ay = ca.h.centres.iter().map(|c| c.1.abs()).fold(0.0, f64::max);
        let big_b = ca.h.centres.iter().map(|c| c.2.abs()).fold(0.0, f64::max);
        for ((xa, aya, ba, va), (xb, ayb, bb, vb)) in ca.h.centres.iter().zip(&cb.h.centres) {
            for (p, q) in xa.iter().zip(xb) {
                assert!(close(*q, K * p, 1e-12, 0.0), "class {}: centre {xa:?} vs {xb:?}", ca.label);
            }
            assert!(close(*ayb, *aya, 1e-6, big_ay), "class {}: α·y {aya} vs {ayb}", ca.label);
            // β multiplies a unit direction against ∇k, which scales as 1/length.
            assert!(close(*bb, K * ba, 1e-6, K * big_b), "class {}: β {ba} vs {bb}", ca.label);
            for (p, q) in va.iter().zip(vb) {
                assert!(close(*q, *p, 1e-9, 1.0), "class {}: direction {va:?} vs {vb:?}", ca.label);
            }
        }
    }

    // h and ∇h at scaled points, and the modulated velocity as the f64 evaluator runs it.
    let (fa, fb) = (field_from_trained(&a, ScalarKind::F64).unwrap(), field_from_trained(&b, ScalarKind::F64).unwrap());
    let queries: Vec<[f64; 2]> = (0..25).map(|i| [-1.8 + 0.15 * i as f64, 1.7 - 0.13 * i as f64]).collect();
    for q in &queries {
        let qk = [K * q[0], K * q[1]];
        for (ci, (ca, cb)) in a.classes.iter().zip(&b.classes).enumerate() {
            let ((ha, ga), (hb, gb)) = (ca.h.value_grad(q), cb.h.value_grad(&qk));
            assert!(close(hb, ha, 1e-6, 1.0), "class {ci} at {q:?}: h {ha} vs {hb}");
            let gscale = ga.iter().map(|v| v.abs()).fold(0.0, f64::max);
            for (p, r) in ga.iter().zip(&gb) {
                assert!(close(K * r, *p, 1e-6, gscale.max(1e-3)), "class {ci} at {q:?}: ∇h {ga:?} vs {gb:?}");
            }
        }
        let (ea, eb) = (fa.eval(q).unwrap(), fb.eval(&qk).unwrap());
        assert_eq!(ea.winner, eb.winner, "winner at {q:?}");
        let vscale = ea.velocity.iter().map(|v| v.abs()).fold(0.0, f64::max);
        for (p, r) in ea.velocity.iter().zip(&eb.velocity) {
            assert!(
                close(*r, K * p, 1e-6, K * vscale.max(1e-6)),
                "velocity at {q:?}: {:?} vs {:?}",
                ea.velocity,
                eb.velocity
            );
        }
    }
}

#[test]
fn a_given_sigma_is_taken_as_it_is() {
    let m = generate(ExampleKind::Curved2d, &ExampleOptions { demos: 2, samples: 20, ..ExampleOptions::default() });
    let o = TrainOptions { sigma: 0.5, ..TrainOptions::default() };
    let (a, _) = train(&m, Path::new("m.csv"), &o, &|_, _| {}).unwrap();
    assert_eq!(a.sigma, 0.5);
}

/// Two straight demonstrations of `n` samples each, toward (−1, 0) and (1, 0).
fn dense(n: usize) -> Dataset {
    use asvm_train::data::{ClassData, Demo};
    let class = |label: &str, from: f64, to: f64| {
        let positions: Vec<Vec<f64>> =
            (0..n).map(|i| vec![from + (to - from) * i as f64 / (n - 1) as f64, 0.0]).collect();
        let velocities = vec![vec![to - from, 0.0]; n];
        ClassData {
            label: label.into(),
            demos: vec![Demo { name: format!("{label}0"), positions, velocities, lines: vec![] }],
        }
    };
    Dataset { dim: 2, classes: vec![class("a", -2.0, -1.0), class("b", 2.0, 1.0)] }
}

#[test]
fn a_kernel_too_narrow_for_the_capacity_is_an_error_that_names_the_fix() {
    // σ = 1e-4 against samples 9.1e-4 apart: every sample but the demonstrations' last ones (no
    // candidates) is a support vector of both classes' h, 2198 centres each, where the evaluator
    // holds 2048.
    let data = dense(1100);
    let o = TrainOptions { sigma: 1e-4, ..TrainOptions::default() };
    let e = train(&data, Path::new("dense.csv"), &o, &|_, _| {}).unwrap_err();
    let asvm_train::error::TrainError::Capacity { class: Some(class), source, hint: Some(hint) } = &e else {
        panic!("{e:?}")
    };
    assert_eq!((class.as_str(), source.needed, source.capacity), ("a", 2198, asvm_core::profile::MAX_CENTRES));
    assert_eq!((hint.sigma, hint.sigma_source), (1e-4, asvm_train::scale::SigmaSource::Option));
    assert_eq!(hint.data_sigma.as_ref().map(|c| c.sigma), Some(1.0));
    let e = e.to_string();
    assert!(
        e.starts_with("model: class 'a' needs 2198 kernel centres (support vectors); the evaluator holds 2048"),
        "{e}"
    );
    assert!(e.contains("σ = 0.0001 is 10000 times smaller than the σ they suggest, 1 (are σ and the positions"), "{e}");
    assert!(e.contains("Give a larger --sigma") && e.contains("fewer points"), "{e}");
    // The data's own σ trains.
    let (m, _) = train(&data, Path::new("dense.csv"), &TrainOptions::default(), &|_, _| {}).unwrap();
    assert_eq!(m.sigma, 1.0);
    assert!(m.classes.iter().all(|c| c.h.centres.len() <= asvm_core::profile::MAX_CENTRES));
}

#[test]
fn the_command_line_prints_the_sigma_it_takes() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    let m = generate(ExampleKind::Curved2d, &ExampleOptions { demos: 2, samples: 20, ..ExampleOptions::default() });
    std::fs::write(d.join("m.csv"), m.to_csv()).unwrap();
    std::fs::write(d.join("mm.csv"), scaled(&m, K).to_csv()).unwrap();
    let run = |args: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_asvm")).args(args).current_dir(d).output().unwrap();
        assert!(o.status.success(), "asvm {args:?}: {}", String::from_utf8_lossy(&o.stderr));
        (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let report = |f: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(d.join(format!("{f}.report.json"))).unwrap()).unwrap()
    };
    let c = default_sigma(&m, &[], Path::new("m.csv")).unwrap();
    let (out, err) = run(&["fit", "m.csv", "-o", "m.asvm", "--no-certify"]);
    assert!(err.starts_with(&format!("asvm: sigma = {} (from the data: ", c.sigma)), "{err}");
    assert!(out.contains(&format!("σ = {},", c.sigma)), "{out}");
    assert_eq!(report("m.asvm")["sigma"].as_f64(), Some(c.sigma));
    assert_eq!(report("m.asvm")["sigma_source"], "data");
    let rule = &report("m.asvm")["sigma_rule"];
    assert_eq!(rule["D"].as_f64(), Some(c.attractor_spacing), "{rule}");
    assert_eq!(rule["L"].as_f64(), Some(c.demo_gap.max(2.0 * c.sample_step)), "{rule}");
    assert_eq!(rule["bound"], serde_json::to_value(c.bound).unwrap(), "{rule}");
    // In mm: 1000 times the σ; and σ for metres on mm data is a warning about the units.
    let (_, err) = run(&["fit", "mm.csv", "-o", "mm.asvm", "--no-certify"]);
    assert!(err.starts_with(&format!("asvm: sigma = {} (from the data: ", K * c.sigma)), "{err}");
    assert_eq!(report("mm.asvm")["sigma"].as_f64(), Some(K * c.sigma));
    let (_, err) = run(&["fit", "mm.csv", "-o", "w.asvm", "--no-certify", "--sigma", &c.sigma.to_string()]);
    assert_eq!(report("w.asvm")["sigma_source"], "option");
    assert!(report("w.asvm")["sigma_rule"].is_null());
    assert!(
        err.starts_with(&format!("asvm: warning: --sigma {} is 1000 times smaller than the σ the data", c.sigma)),
        "{err}"
    );
    assert!(err.contains("are σ and the positions in the same units?"), "{err}");
    // --quiet: no informational line (nor progress: stderr is not a terminal here anyway).
    let (_, err) = run(&["--quiet", "fit", "m.csv", "-o", "q.asvm", "--no-certify"]);
    assert!(!err.contains("sigma ="), "{err}");
    assert_eq!(std::fs::read(d.join("q.asvm")).unwrap(), std::fs::read(d.join("m.asvm")).unwrap());
}
