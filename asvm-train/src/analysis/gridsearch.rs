//! σ (and C) grid search by k-fold cross-validation over demonstrations: the paper's Fig. 6b.

use std::path::Path;

use asvm_core::ScalarKind;
use rayon::prelude::*;

use super::{bar, field_from_trained, velocity_error};
use crate::data::{ClassData, Dataset};
use crate::error::{Result, TrainError};
use crate::train::{train, TrainOptions};

/// Parses `LO:HI:N` (N values evenly spaced from LO to HI) or a comma-separated list.
pub fn parse_range(s: &str, name: &str) -> Result<Vec<f64>> {
    let bad = || {
        TrainError::Parameter(format!("{name} '{s}': expected LO:HI:N or a comma-separated list of positive numbers"))
    };
    let parts: Vec<&str> = s.split(':').collect();
    let v: Vec<f64> = if parts.len() == 3 {
        let lo: f64 = parts[0].trim().parse().map_err(|_| bad())?;
        let hi: f64 = parts[1].trim().parse().map_err(|_| bad())?;
        let n: usize = parts[2].trim().parse().map_err(|_| bad())?;
        if n == 0 || hi < lo {
            return Err(bad());
        }
        (0..n).map(|i| if n == 1 { lo } else { lo + (hi - lo) * i as f64 / (n - 1) as f64 }).collect()
    } else if parts.len() == 1 {
        s.split(',').map(|p| p.trim().parse::<f64>()).collect::<std::result::Result<_, _>>().map_err(|_| bad())?
    } else {
        return Err(bad());
    };
    if v.is_empty() || v.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return Err(bad());
    }
    Ok(v)
}

/// One (σ, C, fold, class) result.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FoldResult {
    /// σ.
    pub sigma: f64,
    /// C.
    pub c: f64,
    /// Fold index.
    pub fold: usize,
    /// Class label.
    pub class: String,
    /// e_m on the fold's training demos, %.
    pub train_em: f64,
    /// e_m on the held-out demos, %.
    pub test_em: f64,
    /// Support vectors of the class (α or β).
    pub svs: usize,
    /// Training error, if the fit failed.
    pub error: Option<String>,
}

/// Mean over folds for one (σ, C, class).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    /// σ.
    pub sigma: f64,
    /// C.
    pub c: f64,
    /// Class label.
    pub class: String,
    /// Mean training e_m over folds, %.
    pub train_em: f64,
    /// Mean test e_m over folds, %.
    pub test_em: f64,
    /// Folds that produced a value.
    pub folds_ok: usize,
}

/// The whole grid search.
#[derive(Debug, Clone, serde::Serialize)]
pub struct GridSearch {
    /// Every fold result.
    pub folds: Vec<FoldResult>,
    /// Means over folds.
    pub summary: Vec<Summary>,
    /// The σ with the least mean (over classes) test e_m.
    pub best_sigma: f64,
    /// The C of that optimum.
    pub best_c: f64,
    /// That mean test e_m, %.
    pub best_test_em: f64,
    /// Labels in class order.
    pub labels: Vec<String>,
}

/// Grid-search settings.
#[derive(Debug, Clone)]
pub struct GridOptions {
    /// Kernel widths.
    pub sigmas: Vec<f64>,
    /// Upper bounds C.
    pub cs: Vec<f64>,
    /// Folds (split by demonstration, per class: demo i of a class is in fold i mod folds).
    pub folds: usize,
    /// Everything else of training (σ and C are overridden).
    pub train: TrainOptions,
    /// Show progress bars.
    pub progress: bool,
}

fn split(data: &Dataset, fold: usize, folds: usize) -> (Dataset, Dataset) {
    let part = |test: bool| Dataset {
        dim: data.dim,
        classes: data
            .classes
            .iter()
            .map(|c| ClassData {
                label: c.label.clone(),
                demos: c
                    .demos
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| (i % folds == fold) == test)
                    .map(|(_, d)| d.clone())
                    .collect(),
            })
            .collect(),
    };
    (part(false), part(true))
}

fn nanmean(v: impl Iterator<Item = f64>) -> (f64, usize) {
    let (s, n) = v.filter(|x| x.is_finite()).fold((0.0, 0), |(s, n), x| (s + x, n + 1));
    (if n > 0 { s / n as f64 } else { f64::NAN }, n)
}

/// Runs the grid search, in parallel over (σ, C, fold).
pub fn grid_search(data: &Dataset, path: &Path, o: &GridOptions) -> Result<GridSearch> {
    if o.folds < 2 {
        return Err(TrainError::Parameter("--folds must be at least 2".into()));
    }
    let most = data.classes.iter().map(|c| c.demos.len()).max().unwrap_or(0);
    if most < 2 {
        return Err(TrainError::Parameter("cross-validation needs at least 2 demonstrations in a class".into()));
    }
    let folds = o.folds.min(most);
    let labels: Vec<String> = data.classes.iter().map(|c| c.label.clone()).collect();
    let jobs: Vec<(f64, f64, usize)> =
        o.sigmas.iter().flat_map(|&s| o.cs.iter().flat_map(move |&c| (0..folds).map(move |f| (s, c, f)))).collect();
    let b = bar(jobs.len() as u64, "grid search", o.progress);
    let quiet = |_: &str, _: String| {};
    // The fixed-capacity core models are large values built on the stack: give the workers room.
    let pool = rayon::ThreadPoolBuilder::new()
        .stack_size(64 << 20)
        .build()
        .map_err(|e| TrainError::Parameter(format!("thread pool: {e}")))?;
    let results: Vec<Vec<FoldResult>> = pool.install(|| {
        jobs.par_iter()
            .map(|&(sigma, c, fold)| {
                let (tr, te) = split(data, fold, folds);
                let opts = TrainOptions { sigma, c, ..o.train.clone() };
                let out = train(&tr, path, &opts, &quiet).and_then(|(m, _)| {
                    let f = field_from_trained(&m, ScalarKind::F64)?;
                    let svs: Vec<usize> = (0..f.classes()).map(|k| f.support_vectors(k).len()).collect();
                    Ok((velocity_error(f.as_ref(), &tr), velocity_error(f.as_ref(), &te), svs))
                });
                b.inc(1);
                labels
                    .iter()
                    .enumerate()
                    .map(|(k, l)| {
                        let (train_em, test_em, svs, error) = match &out {
                            Ok((a, t, s)) => (a[k], t[k], s[k], None),
                            Err(e) => (f64::NAN, f64::NAN, 0, Some(e.to_string())),
                        };
                        FoldResult { sigma, c, fold, class: l.clone(), train_em, test_em, svs, error }
                    })
                    .collect()
            })
            .collect()
    });
    b.finish_and_clear();
    let folds_res: Vec<FoldResult> = results.into_iter().flatten().collect();
    let mut summary = vec![];
    let mut best = (f64::NAN, f64::NAN, f64::INFINITY);
    for &s in &o.sigmas {
        for &c in &o.cs {
            let mut class_means = vec![];
            for l in &labels {
                let sel = || folds_res.iter().filter(|r| r.sigma == s && r.c == c && &r.class == l);
                let (train_em, _) = nanmean(sel().map(|r| r.train_em));
                let (test_em, n) = nanmean(sel().map(|r| r.test_em));
                class_means.push(test_em);
                summary.push(Summary { sigma: s, c, class: l.clone(), train_em, test_em, folds_ok: n });
            }
            // Every class must have a value for a σ to be eligible.
            if class_means.iter().all(|v| v.is_finite()) {
                let mean = class_means.iter().sum::<f64>() / class_means.len() as f64;
                if mean < best.2 {
                    best = (s, c, mean);
                }
            }
        }
    }
    if !best.2.is_finite() {
        let err = folds_res.iter().find_map(|r| r.error.clone()).unwrap_or_else(|| "no test points".into());
        return Err(TrainError::Parameter(format!("grid search: no (σ, C) gave a test error for every class ({err})")));
    }
    Ok(GridSearch { folds: folds_res, summary, best_sigma: best.0, best_c: best.1, best_test_em: best.2, labels })
}

impl GridSearch {
    /// CSV of the means: `sigma,C,class,train_em,test_em,folds`.
    pub fn summary_csv(&self) -> String {
        let mut s = String::from("sigma,C,class,train_em,test_em,folds\n");
        for r in &self.summary {
            s += &format!("{},{},{},{:.4},{:.4},{}\n", r.sigma, r.c, r.class, r.train_em, r.test_em, r.folds_ok);
        }
        s
    }

    /// CSV of every fold: `sigma,C,fold,class,train_em,test_em,svs,error`.
    pub fn folds_csv(&self) -> String {
        let mut s = String::from("sigma,C,fold,class,train_em,test_em,svs,error\n");
        for r in &self.folds {
            s += &format!(
                "{},{},{},{},{:.4},{:.4},{},{}\n",
                r.sigma,
                r.c,
                r.fold,
                r.class,
                r.train_em,
                r.test_em,
                r.svs,
                r.error.as_deref().unwrap_or("").replace([',', '\n'], ";")
            );
        }
        s
    }

    /// The means at (σ, C) per class.
    pub fn at(&self, sigma: f64, c: f64) -> Vec<&Summary> {
        self.summary.iter().filter(|r| r.sigma == sigma && r.c == c).collect()
    }
}
