//! `asvm demo`: built-in data → σ grid search (test e_m by cross-validation, plus the flow score
//! of a fit on all the data: grid convergence and r_ROA, see [`super::gridsearch`]) → fit at the
//! selected σ → report, for every scenario. The search takes the scenario's σ values and the σ
//! the data suggest ([`crate::scale::default_sigma`], what `asvm fit` takes without `--sigma`).
//!
//! Hook for more scenarios (e.g. the robot ones): add an entry to [`scenarios`]; each scenario
//! only needs to produce a [`Dataset`] and a σ range.

use std::path::{Path, PathBuf};
use std::time::Instant;

use asvm_core::ScalarKind;

use super::field_from_bytes;
use super::gridsearch::{grid_search_with, FlowOptions, GridOptions};
use super::plot::{plot_gridsearch, Format};
use super::report::{report, summary, ReportOptions};
use crate::data::{ClassData, Dataset, Demo};
use crate::error::Result;
use crate::examples::{generate, ExampleKind, ExampleOptions};
use crate::model_io::write_atomic;
use crate::train::{train, TrainOptions};

/// One demo scenario.
pub struct Scenario {
    /// Name (also the output sub-folder).
    pub name: String,
    /// The data set.
    pub data: Dataset,
    /// The σ values searched, besides the σ of the data ([`crate::scale::default_sigma`]).
    pub sigmas: Vec<f64>,
    /// Folds of the search.
    pub folds: usize,
    /// Keep every `thin`-th sample (and the last) of each demo in the search, to keep it fast;
    /// the final fit uses all samples.
    pub thin: usize,
}

/// The scenarios of `asvm demo`: the built-in curved 2-D (4 attractors) and 3-D (3 attractors)
/// sets at default generator settings. (Add robot scenarios here.)
pub fn scenarios() -> Vec<Scenario> {
    vec![
        Scenario {
            name: "curved-2d".into(),
            data: generate(ExampleKind::Curved2d, &ExampleOptions::default()),
            sigmas: vec![0.3, 0.45, 0.6, 0.8, 1.0, 1.2],
            folds: 5,
            thin: 4,
        },
        Scenario {
            name: "curved-3d".into(),
            data: generate(ExampleKind::Curved3d, &ExampleOptions::default()),
            sigmas: vec![0.25, 0.4, 0.6, 0.8, 1.0],
            folds: 5,
            thin: 4,
        },
    ]
}

/// Keeps every `k`-th sample of each demo and its last one.
pub fn thin(d: &Dataset, k: usize) -> Dataset {
    let k = k.max(1);
    Dataset {
        dim: d.dim,
        classes: d
            .classes
            .iter()
            .map(|c| ClassData {
                label: c.label.clone(),
                demos: c
                    .demos
                    .iter()
                    .map(|dm| {
                        let n = dm.positions.len();
                        let keep: Vec<usize> = (0..n).filter(|i| i % k == 0 || *i + 1 == n).collect();
                        Demo {
                            name: dm.name.clone(),
                            positions: keep.iter().map(|&i| dm.positions[i].clone()).collect(),
                            velocities: keep.iter().map(|&i| dm.velocities[i].clone()).collect(),
                            lines: vec![],
                        }
                    })
                    .collect(),
            })
            .collect(),
    }
}

/// Runs one scenario into `dir/NAME`, figures in `format`; returns the files written, a summary,
/// and whether a σ of the search passed the flow criteria.
pub fn run_scenario(s: &Scenario, dir: &Path, progress: bool, format: Format) -> Result<(Vec<PathBuf>, String, bool)> {
    let out = dir.join(&s.name);
    std::fs::create_dir_all(&out).map_err(|e| crate::error::TrainError::io(&out, e))?;
    let t0 = Instant::now();
    let mut files = vec![];
    let data_path = out.join("data.csv");
    write_atomic(&data_path, s.data.to_csv().as_bytes())?;
    files.push(data_path.clone());
    let search_data = thin(&s.data, s.thin);
    let mut certified = TrainOptions::default();
    certified.certify.enabled = true;
    let from_data = crate::scale::default_sigma(&s.data, &[], &data_path)?;
    let mut sigmas = s.sigmas.clone();
    sigmas.push(from_data.sigma);
    sigmas.sort_by(f64::total_cmp);
    sigmas.dedup();
    if progress {
        crate::progress::info(&format!("asvm: {}: sigma = {}", s.name, from_data.explain()));
    }
    let go = GridOptions {
        sigmas: sigmas.clone(),
        cs: vec![10.0],
        folds: s.folds,
        train: certified.clone(),
        progress,
        flow: Some(FlowOptions::default()),
    };
    // e_m is cross-validated on thinned demonstrations (fast); the flow is scored on fits to all
    // of them, as the final model is fitted.
    let gs = grid_search_with(&search_data, Some(&s.data), &data_path, &go)?;
    let gcsv = out.join("gridsearch.csv");
    write_atomic(&gcsv, gs.summary_csv().as_bytes())?;
    files.push(gcsv);
    let gflow = out.join("gridsearch_flow.csv");
    write_atomic(&gflow, gs.flow_csv().as_bytes())?;
    files.push(gflow);
    let gfolds = out.join("gridsearch_folds.csv");
    write_atomic(&gfolds, gs.folds_csv().as_bytes())?;
    files.push(gfolds);
    let gpng = out.join(format.file_name("gridsearch.png"));
    plot_gridsearch(&gs, &gpng, &format!("{}: e_m vs σ ({}-fold CV over demos)", s.name, s.folds))?;
    files.push(gpng);
    let t_search = t0.elapsed().as_secs_f64();
    let opts = TrainOptions { sigma: gs.best_sigma, c: gs.best_c, ..certified };
    let fit_progress = progress.then(|| crate::progress::FitProgress::new(s.data.classes.len()));
    let trained = train(&s.data, &data_path, &opts, &|l: &str, m: String| {
        if let Some(p) = &fit_progress {
            p.report(l, m)
        }
    });
    if let Some(p) = &fit_progress {
        p.finish();
    }
    let (model, warnings) = trained?;
    let bytes = model.to_bytes(ScalarKind::F32)?;
    let mpath = out.join("model.asvm");
    write_atomic(&mpath, &bytes)?;
    files.push(mpath.clone());
    let fit_report = model.fit_report(&warnings, &bytes);
    let rpath = out.join("model.asvm.report.json");
    write_atomic(&rpath, serde_json::to_string_pretty(&fit_report).expect("serialises").as_bytes())?;
    files.push(rpath);
    let t_fit = t0.elapsed().as_secs_f64() - t_search;
    let field = field_from_bytes(&bytes, &mpath)?;
    let ro = ReportOptions { progress, title: s.name.clone(), format, ..ReportOptions::default() };
    let rep = report(field.as_ref(), &s.data, None, Some(&fit_report), &out, &ro)?;
    files.extend(rep.files);
    let mut text = format!(
        "== {}: {} points, {} classes, N = {}\ndefault σ: {}\ngrid search σ ∈ {:?}: best σ = {} (mean test e_m {:.2}%) [{:.0} s]; fit [{:.0} s]; report [{:.0} s]\n",
        s.name,
        s.data.len(),
        s.data.classes.len(),
        s.data.dim,
        from_data.explain(),
        sigmas,
        gs.best_sigma,
        gs.best_test_em,
        t_search,
        t_fit,
        t0.elapsed().as_secs_f64() - t_search - t_fit
    );
    text += &format!("σ selection: {}\n", gs.selection);
    for f in &gs.flow {
        text += &format!(
            "  σ = {:<5} flow {}: grid convergence {} r_ROA {} SVs {:.1}%\n",
            f.sigma,
            if f.passed { "passes" } else { "fails " },
            f.grid_fraction.iter().map(|v| format!("{:.1}%", 100.0 * v)).collect::<Vec<_>>().join(" "),
            f.r_roa.iter().map(|v| format!("{v:.2}")).collect::<Vec<_>>().join(" "),
            100.0 * f.sv_fraction
        );
    }
    text += "test e_m at best σ: ";
    for r in gs.at(gs.best_sigma, gs.best_c) {
        text += &format!("{} {:.2}%  ", r.class, r.test_em);
    }
    text.push('\n');
    text += &summary(&rep.json);
    for w in warnings {
        text += &format!("warning: class '{}': {}\n", w.class, w.msg);
    }
    Ok((files, text, gs.passed()))
}

/// Runs every scenario of [`scenarios`] into `dir`; returns the files, a summary and the
/// scenarios where no σ passed the flow criteria.
pub fn run_demo(dir: &Path, progress: bool, format: Format) -> Result<(Vec<PathBuf>, String, Vec<String>)> {
    let mut files = vec![];
    let mut text = String::new();
    let mut failed = vec![];
    for s in scenarios() {
        let (f, t, passed) = run_scenario(&s, dir, progress, format)?;
        if !passed {
            failed.push(s.name.clone());
        }
        if progress {
            crate::progress::info(&format!("asvm: finished scenario {}", s.name));
        }
        files.extend(f);
        text += &t;
    }
    // The 10-DOF robot reaching for the pitcher's grasp points, one seeded run per scenario.
    let pitcher = crate::robot::pitcher_model(&crate::robot::PitcherParams::default())?;
    let model = crate::robot::load_model(&pitcher.0, &pitcher.1)?;
    let b = crate::progress::bar(firmware_sim::plant::Scenario::ALL.len() as u64, "robot runs", progress);
    for (name, sc) in firmware_sim::plant::Scenario::ALL {
        let out = dir.join("robot").join(name);
        let run = crate::robot::run_scenario(
            &model,
            sc,
            1,
            &crate::robot::Start::Random,
            &crate::robot::RunConfig::default(),
            true,
        )?;
        crate::robot::write_outputs(&run, &out, format)?;
        let o = &run.outcome;
        text += &format!(
            "robot {name:<8} reached {:<8} error {:.4} m after {:.2} s, winner changes {}, max |q̇|/limit {:.3}\n",
            o.reached.map(|g| crate::robot::pitcher_grasps()[g].0).unwrap_or("none"),
            o.final_error_m,
            o.time_s,
            o.winner_changes,
            o.max_velocity_ratio
        );
        files.push(out.join("summary.json"));
        files.push(out.join(format.file_name("path.png")));
        b.inc(1);
    }
    b.finish_and_clear();
    Ok((files, text, failed))
}
