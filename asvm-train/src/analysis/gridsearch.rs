//! σ (and C) grid search by k-fold cross-validation over demonstrations (the paper's Fig. 6b),
//! optionally scored by the learned flow as well.
//!
//! The paper (§4, Conclusions) notes that spurious attractors "can be avoided by a careful choice of
//! model parameters through grid search", and reports r_ROA against σ (Fig. 9). The velocity error
//! e_m alone does not see them: on the built-in examples it is flat in σ (the modulation rarely
//! acts at the data points), while the flow from starts between and beyond the demonstrations
//! ends in spurious maxima of h at small σ. With [`FlowOptions`] every (σ, C) is also fitted on
//! the whole data set, simulated from a grid of starts over 1.5× the data's bounding box, and
//! its r_ROA computed; the selected (σ, C) is then the one with the least mean test e_m among
//! those whose flow passes ([`FlowScore::passed`]), or, if none passes, the one whose flow comes
//! closest (largest worst-class grid convergence, then largest worst-class r_ROA, then least e_m).
//!
//! The folds × σ × C fits run in parallel on a pool of `--jobs` threads ([`grid_search_jobs`]; all
//! cores by default); every fit is deterministic whatever the number of threads, so the results
//! do not depend on it. The number of folds is what was asked: more folds than a class has
//! demonstrations is an error ([`check_folds`]), as scikit-learn's group k-fold refuses more
//! splits than groups, and a class with fewer demonstrations than folds is a warning
//! ([`fold_warnings`]): its test e_m is the mean over the folds that hold one of its
//! demonstrations out.

use std::path::Path;

use asvm_core::ScalarKind;
use rayon::prelude::*;

use super::{field_from_trained, grid_convergence, roa, velocity_error, Region, RoaOptions, SimOptions};
use crate::data::{ClassData, Dataset};
use crate::error::{Result, TrainError};
use crate::train::{train, TrainOptions};

/// The most values one `LO:HI:N` range or list gives.
pub const MAX_RANGE: usize = 1000;

/// Parses `LO:HI:N` (N values evenly spaced from LO to HI: LO + i·step, each rounded to the
/// decimals of LO and of the step, or to 13 significant digits when the step has no short
/// decimal form) or a comma-separated list.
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
        if n > MAX_RANGE {
            return Err(TrainError::Parameter(format!("{name} '{s}': {n} values; at most {MAX_RANGE}")));
        }
        let step = if n > 1 { (hi - lo) / (n - 1) as f64 } else { 0.0 };
        // Rounded, so that 0.3:1.2:4 gives 0.9, not 0.8999999999999999.
        let places = decimals(parts[0].trim()).zip(decimals_of(step)).map(|(a, b)| a.max(b));
        let tidy = |x: f64| match places {
            Some(d) => format!("{x:.d$}").parse::<f64>().unwrap_or(x),
            None => format!("{x:.12e}").parse::<f64>().unwrap_or(x),
        };
        (0..n).map(|i| if n == 1 { lo } else { tidy(lo + step * i as f64) }).collect()
    } else if parts.len() == 1 {
        s.split(',').map(|p| p.trim().parse::<f64>()).collect::<std::result::Result<_, _>>().map_err(|_| bad())?
    } else {
        return Err(bad());
    };
    if v.is_empty() || v.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return Err(bad());
    }
    if v.len() > MAX_RANGE {
        return Err(TrainError::Parameter(format!("{name}: {} values; at most {MAX_RANGE}", v.len())));
    }
    Ok(v)
}

/// The decimals of a number written without an exponent (`0.25` → 2, `3` → 0); None with one.
fn decimals(s: &str) -> Option<usize> {
    if s.contains(['e', 'E']) {
        return None;
    }
    Some(s.split_once('.').map_or(0, |(_, f)| f.len()))
}

/// The fewest decimals (at most 12) that write `step` to within 1e-6 of its last decimal; None if
/// it has no such form (a third).
fn decimals_of(step: f64) -> Option<usize> {
    (0..=12).find(|&d| {
        let x = step * 10f64.powi(d as i32);
        (x - x.round()).abs() <= 1e-6
    })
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
    /// The flow score of every (σ, C) (empty without [`GridOptions::flow`]).
    pub flow: Vec<FlowScore>,
    /// How the best (σ, C) was chosen, in words.
    pub selection: String,
}

/// Scoring each (σ, C) by its flow: a fit on the whole data set, a grid of simulated starts and
/// r_ROA (the quantities of `asvm report`, on a coarser grid). A certified fit
/// ([`crate::certify`], on unless the training options turn it off) is scored by its
/// certificate's full search instead.
#[derive(Debug, Clone)]
pub struct FlowOptions {
    /// Starts per axis over 1.5× the data's bounding box (0: 21 in 2-D, 7 in 3-D, 4 above).
    pub grid: usize,
    /// r_ROA settings (default 10 levels, 24 rays in 2-D, 48 in 3-D and above).
    pub roa: RoaOptions,
    /// Simulation of each start.
    pub sim: SimOptions,
    /// A (σ, C) passes when, for every class, at least this fraction of the grid starts it wins
    /// end converged at its attractor (default 0.99)...
    pub min_fraction: f64,
    /// ...its r_ROA exceeds this (default 0.5)...
    pub min_r_roa: f64,
    /// ...and the support vectors are fewer than this fraction of the training points (default
    /// 0.1, the paper's figure), with no non-finite value anywhere.
    pub max_sv_fraction: f64,
}

impl Default for FlowOptions {
    fn default() -> Self {
        FlowOptions {
            grid: 0,
            roa: RoaOptions { levels: 10, ..RoaOptions::default() },
            sim: SimOptions { stop_rel: 1.0, ..SimOptions::default() },
            min_fraction: 0.99,
            min_r_roa: 0.5,
            max_sv_fraction: 0.1,
        }
    }
}

/// The flow of a model fitted at one (σ, C) on the whole data set.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FlowScore {
    /// σ.
    pub sigma: f64,
    /// C.
    pub c: f64,
    /// Per class: the fraction of the grid starts it wins that end converged at its attractor.
    pub grid_fraction: Vec<f64>,
    /// Per class: r_ROA.
    pub r_roa: Vec<f64>,
    /// Grid starts with a non-finite value on the way.
    pub non_finite: usize,
    /// Support vectors over all training points.
    pub sv_fraction: f64,
    /// Every criterion of [`FlowOptions`] holds.
    pub passed: bool,
    /// Training error, if the fit failed.
    pub error: Option<String>,
    /// The fit's certificate says certified (None: fitted without certification).
    pub certified: Option<bool>,
}

impl FlowScore {
    /// Worst class's grid fraction (NaN-safe: a class that wins no start counts as 1).
    pub fn worst_fraction(&self) -> f64 {
        self.grid_fraction.iter().map(|f| if f.is_nan() { 1.0 } else { *f }).fold(f64::INFINITY, f64::min)
    }
    /// Worst class's r_ROA.
    pub fn worst_r_roa(&self) -> f64 {
        self.r_roa.iter().copied().fold(f64::INFINITY, f64::min)
    }
}

/// Fits `data` at (σ, C) and scores its flow.
pub fn flow_score(data: &Dataset, path: &Path, train_opts: &TrainOptions, o: &FlowOptions) -> FlowScore {
    let quiet = |_: &str, _: String| {};
    let mc = data.classes.len();
    let fail = |e: String| FlowScore {
        sigma: train_opts.sigma,
        c: train_opts.c,
        grid_fraction: vec![0.0; mc],
        r_roa: vec![0.0; mc],
        non_finite: 0,
        sv_fraction: f64::NAN,
        passed: false,
        error: Some(e),
        certified: None,
    };
    let mut opts = train_opts.clone();
    opts.strict = false;
    let (model, field) =
        match train(data, path, &opts, &quiet).and_then(|(m, _)| Ok((field_from_trained(&m, ScalarKind::F32)?, m))) {
            Ok((f, m)) => (m, f),
            Err(e) => return fail(e.to_string()),
        };
    let f = field.as_ref();
    let n = f.dim();
    let k = if o.grid > 0 {
        o.grid
    } else if n == 2 {
        21
    } else if n == 3 {
        7
    } else {
        4
    };
    let svs: usize = (0..f.classes()).map(|m| f.support_vectors(m).len()).sum();
    let sv_fraction = svs as f64 / data.len().max(1) as f64;
    // A certified fit is scored by its certificate (the full search of the model as written).
    if let Some(cert) = &model.certificate {
        let mut s = FlowScore {
            sigma: train_opts.sigma,
            c: train_opts.c,
            grid_fraction: cert.classes.iter().map(|c| c.fraction).collect(),
            r_roa: cert.classes.iter().map(|c| c.r_roa).collect(),
            non_finite: 0,
            sv_fraction,
            passed: false,
            error: None,
            certified: Some(cert.certified),
        };
        s.passed =
            s.worst_fraction() >= o.min_fraction && s.worst_r_roa() > o.min_r_roa && s.sv_fraction < o.max_sv_fraction;
        return s;
    }
    let starts = Region::around(Some(data), f, 1.5).grid(k);
    let (g, _) = grid_convergence(f, &starts, &o.sim, false);
    let ro = RoaOptions {
        rays: if o.roa.rays > 0 {
            o.roa.rays
        } else if n == 2 {
            24
        } else {
            48
        },
        ..o.roa.clone()
    };
    let r_roa: Vec<f64> = (0..f.classes()).into_par_iter().map(|m| roa(f, m, &ro).r_roa).collect();
    let mut s = FlowScore {
        sigma: train_opts.sigma,
        c: train_opts.c,
        grid_fraction: g.fraction.clone(),
        r_roa,
        non_finite: g.non_finite,
        sv_fraction,
        passed: false,
        error: None,
        certified: None,
    };
    s.passed = s.non_finite == 0
        && s.worst_fraction() >= o.min_fraction
        && s.worst_r_roa() > o.min_r_roa
        && s.sv_fraction < o.max_sv_fraction;
    s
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
    /// Also score each (σ, C) by its flow, fitted on `flow_data` (or the searched data when
    /// `None`), and select by it (see the module documentation).
    pub flow: Option<FlowOptions>,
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

/// Refuses `folds` when no class has that many demonstrations (each fold holds out at least one
/// demonstration of a class) or fewer than 2 are asked for.
pub fn check_folds(data: &Dataset, folds: usize) -> Result<()> {
    if folds < 2 {
        return Err(TrainError::Parameter("--folds must be at least 2".into()));
    }
    let most = data.classes.iter().map(|c| c.demos.len()).max().unwrap_or(0);
    if most < 2 {
        return Err(TrainError::Parameter("cross-validation needs at least 2 demonstrations in a class".into()));
    }
    if folds > most {
        let label = data.classes.iter().find(|c| c.demos.len() == most).map_or("", |c| c.label.as_str());
        return Err(TrainError::Parameter(format!(
            "--folds {folds}: the most demonstrations of a class is {most} (class '{label}'), and each fold holds \
             out at least one; give --folds {most} or fewer"
        )));
    }
    Ok(())
}

/// The warnings of a search with `folds` folds: one per class with fewer demonstrations than
/// folds (its test e_m is the mean over the folds that hold one out; with one demonstration, the
/// folds without it train the class on nothing and fail).
pub fn fold_warnings(data: &Dataset, folds: usize) -> Vec<String> {
    data.classes
        .iter()
        .filter(|c| c.demos.len() < folds)
        .map(|c| {
            format!(
                "class '{}' has {} demonstration(s), fewer than --folds {folds}: its test e_m is the mean over the {} \
                 fold(s) that hold one of them out",
                c.label,
                c.demos.len(),
                c.demos.len()
            )
        })
        .collect()
}

/// Runs the grid search, in parallel over (σ, C, fold) on all cores.
///
/// `flow_data` is the data set the flow score fits (default `data`): the demo searches e_m on
/// thinned demonstrations but scores the flow of fits on all of them, as it finally fits.
pub fn grid_search(data: &Dataset, path: &Path, o: &GridOptions) -> Result<GridSearch> {
    grid_search_with(data, None, path, o)
}

/// [`grid_search`] with the flow scored on `flow_data` (all cores).
pub fn grid_search_with(
    data: &Dataset,
    flow_data: Option<&Dataset>,
    path: &Path,
    o: &GridOptions,
) -> Result<GridSearch> {
    grid_search_jobs(data, flow_data, path, o, 0)
}

/// [`grid_search_with`] on a pool of `threads` threads (`asvm gridsearch --jobs`; 0: one per
/// core). The results are the same for every number of threads.
pub fn grid_search_jobs(
    data: &Dataset,
    flow_data: Option<&Dataset>,
    path: &Path,
    o: &GridOptions,
    threads: usize,
) -> Result<GridSearch> {
    check_folds(data, o.folds)?;
    let folds = o.folds;
    let labels: Vec<String> = data.classes.iter().map(|c| c.label.clone()).collect();
    let jobs: Vec<(f64, f64, usize)> =
        o.sigmas.iter().flat_map(|&s| o.cs.iter().flat_map(move |&c| (0..folds).map(move |f| (s, c, f)))).collect();
    let b = crate::progress::bar(jobs.len() as u64, "folds × σ", o.progress);
    let quiet = |_: &str, _: String| {};
    // The fixed-capacity core models are large values built on the stack: give the workers room.
    let pool = rayon::ThreadPoolBuilder::new()
        .stack_size(64 << 20)
        .num_threads(threads)
        .build()
        .map_err(|e| TrainError::Thread { what: "thread pool".into(), source: Box::new(e) })?;
    let results: Vec<Vec<FoldResult>> = pool.install(|| {
        jobs.par_iter()
            .map(|&(sigma, c, fold)| {
                let (tr, te) = split(data, fold, folds);
                // Cross-validation scores the demonstrations' velocities: no certification here
                // (the flow score below certifies the fit on all the data).
                let mut opts = TrainOptions { sigma, c, ..o.train.clone() };
                opts.certify.enabled = false;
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
    let flow: Vec<FlowScore> = match &o.flow {
        None => vec![],
        Some(fo) => {
            let fd = flow_data.unwrap_or(data);
            let pairs: Vec<(f64, f64)> = o.sigmas.iter().flat_map(|&s| o.cs.iter().map(move |&c| (s, c))).collect();
            let b = crate::progress::bar(pairs.len() as u64, "flow per σ", o.progress);
            let out = pool.install(|| {
                pairs
                    .par_iter()
                    .map(|&(sigma, c)| {
                        let r = flow_score(fd, path, &TrainOptions { sigma, c, ..o.train.clone() }, fo);
                        b.inc(1);
                        r
                    })
                    .collect()
            });
            b.finish_and_clear();
            out
        }
    };
    let mut summary = vec![];
    for &s in &o.sigmas {
        for &c in &o.cs {
            for l in &labels {
                let sel = || folds_res.iter().filter(|r| r.sigma == s && r.c == c && &r.class == l);
                let (train_em, _) = nanmean(sel().map(|r| r.train_em));
                let (test_em, n) = nanmean(sel().map(|r| r.test_em));
                summary.push(Summary { sigma: s, c, class: l.clone(), train_em, test_em, folds_ok: n });
            }
        }
    }
    let (best, selection) = select(&summary, o.flow.as_ref().map(|_| flow.as_slice()));
    if !best.2.is_finite() {
        let err = folds_res.iter().find_map(|r| r.error.clone()).unwrap_or_else(|| "no test points".into());
        return Err(TrainError::Parameter(format!("grid search: no (σ, C) gave a test error for every class ({err})")));
    }
    Ok(GridSearch {
        folds: folds_res,
        summary,
        best_sigma: best.0,
        best_c: best.1,
        best_test_em: best.2,
        labels,
        flow,
        selection,
    })
}

/// Chooses (σ, C) from the per-class means and, with `flow`, the flow scores: returns
/// ((σ, C, mean test e_m), how). Eligible are the (σ, C) with a finite test e_m for every class.
/// Without `flow`: the least mean test e_m. With it: the least mean test e_m among those whose
/// flow passes; if none passes, the one whose flow comes closest (largest worst-class grid
/// fraction, then largest worst-class r_ROA, then least e_m). The mean is NaN when nothing is
/// eligible.
pub fn select(summary: &[Summary], flow: Option<&[FlowScore]>) -> ((f64, f64, f64), String) {
    let mut pairs: Vec<(f64, f64)> = vec![];
    for r in summary {
        if !pairs.contains(&(r.sigma, r.c)) {
            pairs.push((r.sigma, r.c));
        }
    }
    let mut best = (f64::NAN, f64::NAN, f64::INFINITY);
    // (worst grid fraction, worst r_ROA, −mean e_m) and its (σ, C).
    type Closest = ((f64, f64, f64), (f64, f64));
    let mut closest: Option<Closest> = None;
    for (s, c) in pairs {
        let means: Vec<f64> = summary.iter().filter(|r| r.sigma == s && r.c == c).map(|r| r.test_em).collect();
        // Every class must have a value for a (σ, C) to be eligible.
        if means.is_empty() || !means.iter().all(|v| v.is_finite()) {
            continue;
        }
        let mean = means.iter().sum::<f64>() / means.len() as f64;
        let fs = flow.and_then(|f| f.iter().find(|f| f.sigma == s && f.c == c));
        if flow.is_none() || fs.is_some_and(|f| f.passed) {
            if mean < best.2 {
                best = (s, c, mean);
            }
        } else if let Some(f) = fs {
            let key = (f.worst_fraction(), f.worst_r_roa(), -mean);
            if closest.as_ref().is_none_or(|(k, _)| key.partial_cmp(k) == Some(std::cmp::Ordering::Greater)) {
                closest = Some((key, (s, c)));
            }
        }
    }
    if flow.is_none() {
        (best, "least mean test e_m".into())
    } else if best.2.is_finite() {
        (best, "least mean test e_m among the (σ, C) whose flow passes".into())
    } else if let Some((k, (s, c))) = closest {
        ((s, c, -k.2), "no (σ, C) passes the flow criteria: the one whose flow comes closest".into())
    } else {
        ((f64::NAN, f64::NAN, f64::NAN), String::new())
    }
}

impl GridSearch {
    /// Whether some (σ, C) passes the flow criteria (true without flow scoring).
    pub fn passed(&self) -> bool {
        self.flow.is_empty() || self.flow.iter().any(|f| f.passed)
    }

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

    /// CSV of the flow scores: `sigma,C,class,grid_fraction,r_roa,sv_fraction,non_finite,passed`.
    pub fn flow_csv(&self) -> String {
        let mut s = String::from("sigma,C,class,grid_fraction,r_roa,sv_fraction,non_finite,passed,certified\n");
        for f in &self.flow {
            for (k, l) in self.labels.iter().enumerate() {
                s += &format!(
                    "{},{},{},{:.4},{:.3},{:.4},{},{},{}\n",
                    f.sigma,
                    f.c,
                    l,
                    f.grid_fraction.get(k).copied().unwrap_or(f64::NAN),
                    f.r_roa.get(k).copied().unwrap_or(f64::NAN),
                    f.sv_fraction,
                    f.non_finite,
                    f.passed,
                    f.certified.map_or("-".to_string(), |c| c.to_string())
                );
            }
        }
        s
    }

    /// The means at (σ, C) per class.
    pub fn at(&self, sigma: f64, c: f64) -> Vec<&Summary> {
        self.summary.iter().filter(|r| r.sigma == sigma && r.c == c).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::parse_range;

    #[test]
    fn ranges_are_the_decimal_values_they_name() {
        assert_eq!(parse_range("0.3:1.2:4", "--sigma").unwrap(), [0.3, 0.6, 0.9, 1.2]);
        assert_eq!(parse_range("0.1:1:10", "--sigma").unwrap(), [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]);
        assert_eq!(parse_range("0.5:0.5:1", "--sigma").unwrap(), [0.5]);
        assert_eq!(parse_range("0.25,0.4", "--sigma").unwrap(), [0.25, 0.4]);
        assert!(parse_range("1:0.1:2", "--sigma").is_err());
    }
}
