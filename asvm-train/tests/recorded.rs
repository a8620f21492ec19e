//! The recorded-like demonstration set (`asvm example recorded`) and the pre-processing it needs
//! (issue 20): the generator has the properties of tablet handwriting (1000 samples per
//! demonstration, positions quantised to 0.01 mm, at rest exactly on the attractor at the end,
//! speeds down to about 1e-5 m/s, exact duplicates), pre-processing counts what it does, and a
//! data set with every point repeated ×3 trains to the same model as the plain one.

use std::path::Path;
use std::process::Command;

use asvm_train::data::{ClassData, Dataset, Demo};
use asvm_train::examples::{
    generate, generate_recorded, recorded_labels, subsample, ExampleKind, ExampleOptions, RecordedOptions,
    RECORDED_QUANTUM_MM, RECORDED_SPACING_M,
};
use asvm_train::problem::{Preprocess, TrainingSet};
use asvm_train::train::{train, BaseDsChoice, TrainOptions};

static ASVM: std::sync::LazyLock<String> =
    std::sync::LazyLock::new(|| std::env::var("ASVM_UNDER_TEST").unwrap_or_else(|_| env!("CARGO_BIN_EXE_asvm").into()));

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt()
}

#[test]
fn the_recorded_set_has_the_properties_of_tablet_handwriting() {
    let ds = generate_recorded(&RecordedOptions::default());
    assert_eq!(ds.dim, 2);
    assert_eq!(ds.len(), 28_000);
    let labels: Vec<&str> = ds.classes.iter().map(|c| c.label.as_str()).collect();
    assert_eq!(labels, recorded_labels());
    let ends: Vec<Vec<f64>> = ds.classes.iter().map(|c| c.demos[0].positions[999].clone()).collect();
    // Attractors on a square of side 0.12 m: each has two neighbours exactly 0.12 m away.
    for a in &ends {
        let near = ends.iter().filter(|b| (dist(a, b) - RECORDED_SPACING_M).abs() < 1e-12).count();
        assert_eq!(near, 2, "{a:?}");
    }
    let (mut zero, mut exact_dups, mut near_dups) = (0, 0, 0);
    let mut min_speed = f64::INFINITY;
    for (c, end) in ds.classes.iter().zip(&ends) {
        assert_eq!(c.demos.len(), 7);
        for d in &c.demos {
            assert_eq!(d.positions.len(), 1000);
            assert_eq!(d.velocities.len(), 1000);
            // At rest exactly on the attractor: at least the last 20 samples.
            for k in 980..1000 {
                assert_eq!(&d.positions[k], end, "{} sample {k}", d.name);
                assert_eq!(d.velocities[k], vec![0.0, 0.0], "{} sample {k}", d.name);
            }
            for k in 0..1000 {
                // Quantised to 0.01 mm before scaling to m.
                for x in &d.positions[k] {
                    let steps = x * 1000.0 / RECORDED_QUANTUM_MM;
                    assert!((steps - steps.round()).abs() < 1e-6, "{} sample {k}: {x}", d.name);
                }
                let s = norm(&d.velocities[k]);
                if s == 0.0 {
                    zero += 1;
                } else {
                    min_speed = min_speed.min(s);
                }
                if k > 0 {
                    let step = dist(&d.positions[k], &d.positions[k - 1]);
                    exact_dups += usize::from(step == 0.0);
                    near_dups += usize::from(step > 0.0 && step <= 2e-5);
                }
            }
            // It moves: tens of mm in all, at up to several cm/s.
            let top = d.velocities.iter().map(|v| norm(v)).fold(0.0, f64::max);
            assert!(top > 0.02 && top < 0.2, "{}: top speed {top}", d.name);
        }
    }
    println!(
        "zero velocities {zero}, exact duplicates {exact_dups}, near duplicates {near_dups}, min speed {min_speed:e}"
    );
    assert!(zero > 28 * 20, "{zero}");
    assert!(exact_dups > 28 * 20, "{exact_dups}");
    assert!(near_dups > 100, "{near_dups}");
    assert!((1e-6..5e-5).contains(&min_speed), "min speed {min_speed:e}");
}

#[test]
fn the_recorded_set_is_deterministic_and_varies_by_demo_and_seed() {
    let o = RecordedOptions { samples: 200, demos: 3, ..RecordedOptions::default() };
    let a = generate_recorded(&o);
    assert_eq!(a, generate_recorded(&o));
    assert_ne!(a, generate_recorded(&RecordedOptions { seed: 2, ..o.clone() }));
    for c in &a.classes {
        assert_ne!(c.demos[0].positions[0], c.demos[1].positions[0], "{}: random starts", c.label);
    }
    assert!(RecordedOptions { samples: 10, ..o.clone() }.validate().is_err());
    assert!(RecordedOptions { variation: f64::NAN, ..o.clone() }.validate().is_err());
    assert!(RecordedOptions { points: Some(3 * 4 * 2 - 1), ..o.clone() }.validate().is_err());
    assert!(RecordedOptions { points: Some(3 * 4 * 200 + 1), ..o.clone() }.validate().is_err());
    assert!(RecordedOptions { points: Some(100), ..o }.validate().is_ok());
}

#[test]
fn subsampling_to_1372_points_keeps_49_per_demo_with_the_ends() {
    let full = generate_recorded(&RecordedOptions::default());
    let sub = generate_recorded(&RecordedOptions { points: Some(1372), ..RecordedOptions::default() });
    assert_eq!(sub.len(), 1372);
    for (cf, cs) in full.classes.iter().zip(&sub.classes) {
        for (df, ds) in cf.demos.iter().zip(&cs.demos) {
            assert_eq!(ds.positions.len(), 49);
            assert_eq!(ds.positions.first(), df.positions.first());
            assert_eq!(ds.positions.last(), df.positions.last());
            assert_eq!(ds.velocities.last(), df.velocities.last());
            // Every kept sample is a sample of the full demo, in order.
            let mut j = 0;
            for p in &ds.positions {
                while df.positions[j] != *p {
                    j += 1;
                }
            }
        }
    }
    // An uneven total: the first demonstrations take the remainder.
    let mut c = full.classes.clone();
    subsample(&mut c, 28 * 10 + 3);
    let counts: Vec<usize> = c.iter().flat_map(|c| c.demos.iter().map(|d| d.positions.len())).collect();
    assert_eq!(counts.iter().sum::<usize>(), 283);
    assert_eq!(&counts[..4], &[11, 11, 11, 10]);
}

#[test]
fn the_cli_writes_the_recorded_set_and_refuses_bad_options() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(&*ASVM)
        .current_dir(dir.path())
        .args(["example", "recorded", "--points", "1372", "-o", "r.csv"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let text = std::fs::read_to_string(dir.path().join("r.csv")).unwrap();
    assert_eq!(text.lines().count(), 1373);
    let back = Dataset::load(&dir.path().join("r.csv")).unwrap();
    let lib = generate_recorded(&RecordedOptions { points: Some(1372), ..RecordedOptions::default() });
    assert_eq!(back.len(), lib.len());
    assert_eq!(back.classes[2].demos[3].positions, lib.classes[2].demos[3].positions);
    for (args, says) in [
        (&["example", "recorded", "--points", "5"][..], "--points 5"),
        (&["example", "curved-2d", "--points", "100"], "only the recorded example"),
        (&["example", "recorded", "--samples", "3"], "--samples ≥ 20"),
        (&["example", "nosuch"], "recorded"),
    ] {
        let o = Command::new(&*ASVM).current_dir(dir.path()).args(args).output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains(says) && !e.contains("panicked"), "{args:?}: {e}");
    }
}

#[test]
fn preprocessing_counts_what_it_does_on_the_recorded_set() {
    let path = Path::new("recorded");
    for (o, input) in [
        (RecordedOptions { points: Some(1372), ..RecordedOptions::default() }, 1372),
        (RecordedOptions::default(), 28_000),
    ] {
        let ds = generate_recorded(&o);
        let exact = TrainingSet::build(&ds, &[], path).unwrap();
        // One tablet quantum (1e-3 σ at σ = 0.01): an explicit choice, beyond the default 1e-5 σ.
        let merged = TrainingSet::build_with(&ds, &[], path, &Preprocess { merge_distance: 1e-5 }).unwrap();
        let default = TrainingSet::build_with(&ds, &[], path, &Preprocess::for_sigma(0.01)).unwrap();
        assert_eq!(default.samples.len(), exact.samples.len(), "1e-7 is below the 1e-5 quantum");
        for set in [&exact, &merged] {
            let p = &set.preprocessing;
            println!("{}", p.summary());
            assert_eq!(p.input, input);
            assert_eq!(p.endpoints, 28);
            assert_eq!(p.input, p.endpoints + p.at_rest_end + p.duplicates + p.merged + p.kept);
            assert_eq!(p.kept, set.samples.len());
            assert_eq!(p.kept, p.at_rest + p.moving);
            assert_eq!(p.moving, set.samples.iter().filter(|s| s.dir.is_some()).count());
            // Every demo rests ≥ 2 subsampled samples on its attractor before its end.
            assert!(p.at_rest_end >= 28, "{}", p.summary());
            // The attractor is the demos' common end point, exactly.
            for (c, a) in ds.classes.iter().zip(&set.attractors) {
                assert!(c.demos.iter().all(|d| d.positions.last() == Some(a)));
            }
            // The attractor itself is no α candidate.
            for (ci, a) in set.attractors.iter().enumerate() {
                assert!(!set.samples.iter().any(|s| s.class == ci && s.x == *a));
            }
        }
        assert_eq!(exact.preprocessing.merged, 0);
        assert_eq!(merged.preprocessing.merge_distance, 1e-5);
        assert!(merged.preprocessing.merged > 0);
        if input == 28_000 {
            // 0.01 mm steps of slow parts: exact duplicates and near-duplicates in the hundreds.
            assert!(exact.preprocessing.duplicates > 1000, "{}", exact.preprocessing.summary());
            assert!(merged.preprocessing.merged > 100, "{}", merged.preprocessing.summary());
        }
    }
}

#[test]
fn clean_builtin_data_is_unchanged_by_preprocessing() {
    for (name, kind) in ExampleKind::ALL {
        let ds = generate(kind, &ExampleOptions::default());
        let exact = TrainingSet::build(&ds, &[], Path::new(name)).unwrap();
        let merged = TrainingSet::build_with(&ds, &[], Path::new(name), &Preprocess::for_sigma(0.3)).unwrap();
        let p = &merged.preprocessing;
        assert_eq!((p.at_rest_end, p.duplicates, p.merged), (0, 0, 0), "{name}: {}", p.summary());
        assert_eq!(p.kept + p.endpoints, ds.len(), "{name}");
        assert_eq!(exact.samples.len(), merged.samples.len(), "{name}");
        for (a, b) in exact.samples.iter().zip(&merged.samples) {
            assert_eq!((&a.x, a.class, &a.dir), (&b.x, b.class, &b.dir), "{name}");
        }
    }
}

/// Every sample repeated `times` times in place (the same time step recorded thrice), or every
/// demonstration repeated `times` times (the same demonstration recorded thrice).
fn repeat(ds: &Dataset, times: usize, whole_demos: bool) -> Dataset {
    let classes = ds
        .classes
        .iter()
        .map(|c| {
            let demos = if whole_demos {
                c.demos.iter().flat_map(|d| (0..times).map(move |_| d.clone())).collect()
            } else {
                c.demos
                    .iter()
                    .map(|d| Demo {
                        name: d.name.clone(),
                        positions: d.positions.iter().flat_map(|p| vec![p.clone(); times]).collect(),
                        velocities: d.velocities.iter().flat_map(|v| vec![v.clone(); times]).collect(),
                        lines: vec![],
                    })
                    .collect()
            };
            ClassData { label: c.label.clone(), demos }
        })
        .collect();
    Dataset { dim: ds.dim, classes }
}

/// A set with every point tripled trains to the plain set's model: the pre-processed samples are
/// the same, and h of every class agrees at 400 probe points to 1e-9 (relative to 1 + |h|) — in
/// fact exactly, the QP being the same.
#[test]
fn a_set_with_every_point_tripled_gives_the_same_model() {
    let ds = generate(ExampleKind::Curved2d, &ExampleOptions { demos: 2, samples: 25, noise: 0.01, seed: 3 });
    let o = TrainOptions { sigma: 0.5, base_ds: BaseDsChoice::Linear, ..TrainOptions::default() };
    let quiet = |_: &str, _: String| {};
    let (plain, _) = train(&ds, Path::new("plain"), &o, &quiet).unwrap();
    let plain_set = TrainingSet::build(&ds, &[], Path::new("plain")).unwrap();
    let mut rng = asvm_train::examples::SplitMix(9);
    let probes: Vec<[f64; 2]> = (0..400).map(|_| [3.0 * rng.uniform() - 1.5, 3.0 * rng.uniform() - 1.5]).collect();
    for whole in [false, true] {
        let tripled = repeat(&ds, 3, whole);
        assert_eq!(tripled.len(), 3 * ds.len());
        let set = TrainingSet::build(&tripled, &[], Path::new("tripled")).unwrap();
        let p = &set.preprocessing;
        println!("whole demos {whole}: {}", p.summary());
        assert_eq!(p.input, 3 * ds.len());
        assert_eq!(p.kept, plain_set.samples.len());
        if whole {
            assert_eq!(p.endpoints, 3 * plain_set.preprocessing.endpoints);
            assert_eq!(p.duplicates, 2 * plain_set.samples.len());
        } else {
            // Each demo's last sample, tripled, is at rest on its end: two collapse into it.
            assert_eq!(p.endpoints, plain_set.preprocessing.endpoints);
            assert_eq!(p.at_rest_end, 2 * p.endpoints);
            assert_eq!(p.duplicates, 2 * plain_set.samples.len());
        }
        for (a, b) in set.samples.iter().zip(&plain_set.samples) {
            assert_eq!((&a.x, a.class, &a.dir), (&b.x, b.class, &b.dir));
        }
        let (model, _) = train(&tripled, Path::new("tripled"), &o, &quiet).unwrap();
        let mut worst = 0f64;
        for (c, pc) in model.classes.iter().zip(&plain.classes) {
            for x in &probes {
                let (h, _) = c.h.value_grad(x);
                let (hp, _) = pc.h.value_grad(x);
                worst = worst.max((h - hp).abs() / (1.0 + hp.abs()));
            }
        }
        println!("whole demos {whole}: worst |Δh|/(1+|h|) = {worst:e}");
        assert!(worst <= 1e-9, "{worst}");
    }
}

/// `asvm fit` pre-processes as `TrainingSet::build_with(…, Preprocess::for_sigma(σ))` does, prints
/// the counts' summary line before the class table and writes the counts to the fit report.
#[test]
fn asvm_fit_reports_the_preprocessing_counts() {
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        let out = Command::new(&*ASVM).current_dir(dir.path()).args(args).output().unwrap();
        assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8(out.stdout).unwrap()
    };
    run(&["example", "recorded", "--points", "280", "-o", "r.csv"]);
    let stdout = run(&["fit", "r.csv", "-o", "m.asvm", "--sigma", "0.02", "--no-certify", "--base-ds", "linear"]);
    let ds = Dataset::load(&dir.path().join("r.csv")).unwrap();
    let set = TrainingSet::build_with(&ds, &[], Path::new("r.csv"), &Preprocess::for_sigma(0.02)).unwrap();
    let p = &set.preprocessing;
    assert_eq!(p.input, 280);
    assert_eq!(p.endpoints, 28);
    assert!(p.at_rest_end >= 1, "{}", p.summary());
    // The summary line, once, before the class table.
    let lines: Vec<&str> = stdout.lines().collect();
    let at = lines.iter().position(|l| *l == format!("pre-processing: {}", p.summary()));
    let table = lines.iter().position(|l| l.trim_start().starts_with("class"));
    assert!(matches!((at, table), (Some(a), Some(t)) if a < t), "{stdout}");
    assert_eq!(stdout.matches("pre-processing:").count(), 1, "{stdout}");
    // The report's counts.
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("m.asvm.report.json")).unwrap()).unwrap();
    let r = &report["preprocessing"];
    assert!(r.is_object(), "{report:#}");
    for (key, want) in [
        ("input", p.input),
        ("endpoints", p.endpoints),
        ("at_rest_end", p.at_rest_end),
        ("duplicates", p.duplicates),
        ("merged", p.merged),
        ("kept", p.kept),
        ("at_rest", p.at_rest),
        ("moving", p.moving),
    ] {
        assert_eq!(r[key].as_u64(), Some(want as u64), "{key}: {r}");
    }
    let d = r["merge_distance"].as_f64().unwrap();
    assert!((d - 0.02 * asvm_train::problem::MERGE_FRACTION).abs() <= 1e-12 * d, "{d}");
    assert_eq!(
        r["input"].as_u64().unwrap(),
        ["endpoints", "at_rest_end", "duplicates", "merged", "kept"]
            .iter()
            .map(|k| r[*k].as_u64().unwrap())
            .sum::<u64>()
    );
    // The classes' points are the samples read.
    let points: u64 = report["classes"].as_array().unwrap().iter().map(|c| c["points"].as_u64().unwrap()).sum();
    assert_eq!(points, 280);
}
