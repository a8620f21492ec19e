//! Training a whole model: preprocessing, one A-SVM QP per class (in parallel), the base DS of
//! each class, defaults for σ ([`crate::scale::default_sigma`]), ε and the fade radius, and the
//! checks.

use std::path::Path;

use rayon::prelude::*;

use crate::base_ds::{fit_linear, fit_lpv, BaseDsOptions, KChoice};
use crate::data::Dataset;
use crate::error::{Result, TrainError};
use crate::fit::{fit_class_stored, ClassFitOptions};
use crate::model_io::{TrainedClass, TrainedModel};
use crate::problem::{Preprocess, TrainingSet};
use crate::scale::{CapacityHint, SigmaSource};

/// Which base DS each class gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaseDsChoice {
    /// The stable linear DS.
    Linear,
    /// The stable LPV DS with K components, or K chosen by BIC (up to 8).
    Lpv(Option<usize>),
}

impl BaseDsChoice {
    /// Parses `linear`, `lpv` or `lpv:K`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "linear" => Ok(BaseDsChoice::Linear),
            "lpv" => Ok(BaseDsChoice::Lpv(None)),
            _ => match s.strip_prefix("lpv:").and_then(|k| k.parse::<usize>().ok()) {
                Some(k) if (1..=asvm_core::profile::MAX_COMPONENTS).contains(&k) => Ok(BaseDsChoice::Lpv(Some(k))),
                _ => Err(TrainError::Parameter(format!(
                    "--base-ds '{s}': expected linear, lpv or lpv:K with 1 ≤ K ≤ {}",
                    asvm_core::profile::MAX_COMPONENTS
                ))),
            },
        }
    }
}

/// Training settings, with defaults.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// Kernel width σ in the data's units; [`SIGMA_FROM_DATA`] (the default): the σ of
    /// [`crate::scale::default_sigma`], derived from the data being trained.
    pub sigma: f64,
    /// Upper bound C of β (default 10).
    pub c: f64,
    /// Deflection floor ε; default 5% of the median demonstrated speed.
    pub epsilon: Option<f64>,
    /// Fade radius; default 10% of the median distance of the samples to their attractor.
    pub fade_radius: Option<f64>,
    /// Attractors given by label (the rest: the mean of the demos' end points).
    pub attractors: Vec<(String, Vec<f64>)>,
    /// Base DS (default LPV with K by BIC).
    pub base_ds: BaseDsChoice,
    /// QP settings.
    pub fit: ClassFitOptions,
    /// Fail when x* is not a strict maximum of h or does not win at its own attractor.
    pub strict: bool,
    /// The certification search after the fit.
    pub certify: crate::certify::CertifyOptions,
    /// Make and check the model as stored (default true): every class's QP gets safety margins
    /// sized from the precision of the type the model is written in (`certify.scalar`, f32 by
    /// default; `asvm fit --scalar` sets it), so that rounding to it cannot break a constraint,
    /// and the fit checks are those of the stored model, evaluated by the asvm-core evaluator in
    /// that type ([`crate::fit::fit_class_stored`]). False: the paper's margins and the
    /// trainer's f64 checks.
    pub stored_checks: bool,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            sigma: SIGMA_FROM_DATA,
            c: 10.0,
            epsilon: None,
            fade_radius: None,
            attractors: vec![],
            base_ds: BaseDsChoice::Lpv(None),
            fit: ClassFitOptions::default(),
            strict: false,
            certify: crate::certify::CertifyOptions::default(),
            stored_checks: true,
        }
    }
}

/// The value of [`TrainOptions::sigma`] that asks for the σ of the data being trained
/// ([`crate::scale::default_sigma`]); the default.
pub const SIGMA_FROM_DATA: f64 = 0.0;

/// The σ training accepts: the kernel precision 1/(2σ²) must stay within the model format's
/// magnitude limit (1e10), and beyond 1e8 the kernel is flat to f32 precision at any data scale
/// the format takes.
pub const SIGMA_RANGE: (f64, f64) = (1e-5, 1e8);
/// The largest C, ε and fade radius: the model format's magnitude limit.
pub const PARAM_MAX: f64 = asvm_core::MAGNITUDE_LIMIT;

impl TrainOptions {
    /// Checks the ranges of the numeric options (the CLI checks the same ranges while parsing);
    /// σ may be [`SIGMA_FROM_DATA`].
    pub fn validate(&self) -> Result<()> {
        let within = |name: &str, v: f64, lo: f64, hi: f64| {
            if !(v.is_finite() && v > 0.0) {
                Err(TrainError::Parameter(format!("{name} must be a positive number (got {v})")))
            } else if v < lo || v > hi {
                Err(TrainError::Parameter(format!("{name} must be within {lo:e} ..= {hi:e} (got {v:e})")))
            } else {
                Ok(())
            }
        };
        if self.sigma != SIGMA_FROM_DATA {
            within("--sigma", self.sigma, SIGMA_RANGE.0, SIGMA_RANGE.1)?;
        }
        within("--C", self.c, 0.0, PARAM_MAX)?;
        if let Some(e) = self.epsilon {
            if !(e.is_finite() && e >= 0.0) {
                return Err(TrainError::Parameter(format!("--epsilon must be ≥ 0 (got {e})")));
            }
            if e > PARAM_MAX {
                return Err(TrainError::Parameter(format!("--epsilon must be at most {PARAM_MAX:e} (got {e:e})")));
            }
        }
        if let Some(r) = self.fade_radius {
            within("--fade-radius", r, 0.0, PARAM_MAX)?;
        }
        if let Some(d) = self.fit.hessian_margin {
            if !(d.is_finite() && (0.0..=1e3).contains(&d)) {
                return Err(TrainError::Parameter(format!("--hessian-margin must be within 0 ..= 1e3 (got {d})")));
            }
        }
        Ok(())
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// A warning about the fit (printed by the CLI, an error with `--strict`).
#[derive(Debug, Clone, serde::Serialize, schemars::JsonSchema)]
pub struct Warning {
    /// Class label.
    pub class: String,
    /// Message.
    pub msg: String,
}

/// Trains every class of `data` and, with [`TrainOptions::certify`] enabled (`asvm fit`'s
/// default; off in [`TrainOptions::default`]), certifies the model ([`crate::certify`]).
/// `progress(class, message)` is called as work proceeds.
pub fn train(
    data: &Dataset,
    path: &Path,
    o: &TrainOptions,
    progress: &(dyn Fn(&str, String) + Sync),
) -> Result<(TrainedModel, Vec<Warning>)> {
    o.validate()?;
    o.fit.check_cancel()?;
    data.validate_for_training(path)?;
    let resolved;
    let (o, from_data) = if o.sigma == SIGMA_FROM_DATA {
        let choice = crate::scale::default_sigma(data, &o.attractors, path)?;
        resolved = TrainOptions { sigma: choice.sigma, ..o.clone() };
        (&resolved, Some(choice))
    } else {
        (o, None)
    };
    let hint = || CapacityHint {
        sigma: o.sigma,
        sigma_source: if from_data.is_some() { SigmaSource::Data } else { SigmaSource::Option },
        data_sigma: from_data.clone().or_else(|| crate::scale::default_sigma(data, &o.attractors, path).ok()),
    };
    // Samples of one class within 1e-5 σ are one sample (docs/preprocessing.md).
    let set = TrainingSet::build_with(data, &o.attractors, path, &Preprocess::for_sigma(o.sigma))?;
    let advise = |e| advise_capacity(e, &hint);
    let mut model = fit_classes(data, &set, o, None, progress).map_err(advise)?;
    check_capacity(&model, &hint)?;
    if o.certify.enabled {
        let (m, cert) = crate::certify::certify(data, set, model, o, progress).map_err(advise)?;
        model = m;
        model.certificate = Some(cert);
        check_capacity(&model, &hint)?;
    }
    model.sigma_choice = from_data;
    let mut warnings = data_warnings(data);
    warnings.extend(model_warnings(&model, o.stored_checks.then_some(o.certify.scalar)));
    if o.strict {
        if let Some(c) = model.certificate.as_ref().filter(|c| !c.certified) {
            return Err(TrainError::NotCertified(c.summary()));
        }
        if let Some(w) = warnings.first() {
            return Err(TrainError::Check { class: w.class.clone(), msg: w.msg.clone() });
        }
    }
    if let Some(c) = model.certificate.as_ref().filter(|c| !c.certified) {
        warnings.push(Warning { class: "*".into(), msg: c.summary() });
    }
    Ok((model, warnings))
}

impl TrainOptions {
    /// A copy with σ = the σ of `data` ([`crate::scale::default_sigma`], with these options'
    /// attractors; `path` names the data in its errors).
    pub fn with_data_sigma(&self, data: &Dataset, path: &Path) -> Result<TrainOptions> {
        let sigma = crate::scale::default_sigma(data, &self.attractors, path)?.sigma;
        Ok(TrainOptions { sigma, ..self.clone() })
    }
}

/// A class with more kernel centres than the evaluator holds is a [`TrainError::Capacity`] with
/// the `hint` of what to change ([`CapacityHint`]), found before the certification works on it or
/// the model is written.
fn check_capacity(model: &TrainedModel, hint: &dyn Fn() -> CapacityHint) -> Result<()> {
    let capacity = asvm_core::profile::MAX_CENTRES;
    match model.classes.iter().find(|c| c.h.centres.len() > capacity) {
        Some(c) => Err(TrainError::Capacity {
            class: Some(c.label.clone()),
            source: asvm_core::CapacityError {
                what: asvm_core::Capacity::Centres,
                needed: c.h.centres.len(),
                capacity,
            },
            hint: Some(Box::new(hint())),
        }),
        None => Ok(()),
    }
}

/// A class that exceeds the evaluator's capacity for kernel centres on the way (in the
/// certification's field) with the `hint` [`check_capacity`] gives; any other error as it is.
fn advise_capacity(e: TrainError, hint: &dyn Fn() -> CapacityHint) -> TrainError {
    match e {
        TrainError::Capacity { class, source, hint: None } if matches!(source.what, asvm_core::Capacity::Centres) => {
            TrainError::Capacity { class, source, hint: Some(Box::new(hint())) }
        }
        e => e,
    }
}

/// Fits h (and the base DS) of every class of `set`. With `reuse = Some((model, refit))`, a class
/// with `refit[m] == false` keeps its h from `model`, and every class keeps its base DS (the base
/// DS depends only on the demonstrations). σ = [`SIGMA_FROM_DATA`] takes the σ of `data`.
pub fn fit_classes(
    data: &Dataset,
    set: &TrainingSet,
    o: &TrainOptions,
    reuse: Option<(&TrainedModel, &[bool])>,
    progress: &(dyn Fn(&str, String) + Sync),
) -> Result<TrainedModel> {
    let resolved;
    let (o, sigma_choice) = if o.sigma == SIGMA_FROM_DATA {
        let choice = crate::scale::default_sigma(data, &o.attractors, Path::new("<data>"))?;
        resolved = TrainOptions { sigma: choice.sigma, ..o.clone() };
        (&resolved, Some(choice))
    } else {
        (o, None)
    };
    let dim = data.dim;
    let speeds: Vec<f64> = data
        .classes
        .iter()
        .flat_map(|c| c.demos.iter().flat_map(|d| &d.velocities))
        .map(|v| v.iter().map(|a| a * a).sum::<f64>().sqrt())
        .filter(|s| *s > 0.0)
        .collect();
    let dists: Vec<f64> = set
        .samples
        .iter()
        .map(|s| s.x.iter().zip(&set.attractors[s.class]).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt())
        .collect();
    let epsilon = o.epsilon.unwrap_or(0.05 * median(speeds));
    let fade_radius = o.fade_radius.unwrap_or_else(|| (0.1 * median(dists)).max(1e-9));

    // The type the model is written in: the QPs get safety margins for it, and the checks
    // evaluate the stored model in it.
    let stored = o.stored_checks.then_some(o.certify.scalar);
    let classes: Vec<TrainedClass> = (0..set.labels.len())
        .into_par_iter()
        .map(|ci| {
            let label = &set.labels[ci];
            let report = |m: String| progress(label, m);
            let old = reuse.map(|(m, _)| &m.classes[ci]);
            if let Some((_, refit)) = reuse {
                if !refit[ci] {
                    return Ok(old.expect("reuse has a model").clone());
                }
            }
            let p = set.class_problem(ci, o.sigma, o.c, o.fit.hessian_margin.map(|r| r / (o.sigma * o.sigma)));
            let fit = match old {
                Some(c) => {
                    let mut fo = o.fit.clone();
                    // The previous support vectors plus every virtual constraint: the new optimum's
                    // support is near the old one, so the working set starts small.
                    let first_virtual = p.bmargin.iter().position(|m| *m > 0.0).unwrap_or(p.n_beta());
                    let mut wb = c.support.1.clone();
                    wb.extend(first_virtual..p.n_beta());
                    wb.sort_unstable();
                    wb.dedup();
                    fo.warm_start = Some((c.support.0.clone(), wb));
                    fit_class_stored(&p, label, &fo, stored, &report)?
                }
                None => fit_class_stored(&p, label, &o.fit, stored, &report)?,
            };
            o.fit.check_cancel()?;
            let base = match old {
                Some(c) => c.base.clone(),
                None => {
                    let (x, v) = TrainingSet::class_points(data, ci);
                    report("base DS".into());
                    let bopts = BaseDsOptions {
                        k: match o.base_ds {
                            BaseDsChoice::Lpv(Some(k)) => KChoice::Fixed(k),
                            _ => KChoice::Bic { max: asvm_core::profile::MAX_COMPONENTS },
                        },
                        ..BaseDsOptions::default()
                    };
                    let att = &set.attractors[ci];
                    match o.base_ds {
                        BaseDsChoice::Linear => fit_linear(&x, &v, att, &bopts),
                        BaseDsChoice::Lpv(_) => fit_lpv(&x, &v, att, &bopts),
                    }
                    .map_err(|e| TrainError::BaseDs { class: label.clone(), source: e })?
                }
            };
            report(format!(
                "done: {} α-SVs, {} β-SVs, {:.2} s",
                fit.stats.alpha_svs, fit.stats.beta_svs, fit.stats.seconds
            ));
            Ok(TrainedClass {
                label: label.clone(),
                h: fit.h,
                base,
                stats: fit.stats,
                checks: fit.checks,
                points: data.classes[ci].len(),
                support: fit.support,
            })
        })
        .collect::<Result<_>>()?;
    Ok(TrainedModel {
        dim,
        sigma: o.sigma,
        sigma_choice,
        c: o.c,
        epsilon,
        fade_radius,
        classes,
        certificate: None,
        preprocessing: Some(set.preprocessing.clone()),
    })
}

/// The fraction of a class's samples above which velocities pointing against the demonstrated
/// motion are reported.
pub const OPPOSING_FRACTION: f64 = 0.25;

/// The samples whose velocity points against the demonstrated motion (v · Δx < 0, Δx the step to
/// the next sample of the demonstration, or from the previous one at its end), and the samples
/// for which both are non-zero.
pub fn opposing_velocities(c: &crate::data::ClassData) -> (usize, usize) {
    let (mut against, mut counted) = (0, 0);
    for d in &c.demos {
        let n = d.positions.len();
        for i in 0..n {
            let (a, b) = if i + 1 < n {
                (i, i + 1)
            } else if i > 0 {
                (i - 1, i)
            } else {
                continue;
            };
            let dot: f64 =
                (0..d.positions[i].len()).map(|k| d.velocities[i][k] * (d.positions[b][k] - d.positions[a][k])).sum();
            let moving = d.velocities[i].iter().any(|v| *v != 0.0) && d.positions[a] != d.positions[b];
            if moving {
                counted += 1;
                against += usize::from(dot < 0.0);
            }
        }
    }
    (against, counted)
}

/// What is suspicious in the data themselves: velocities that point against the motion.
pub fn data_warnings(data: &Dataset) -> Vec<Warning> {
    let mut w = Vec::new();
    for c in &data.classes {
        let (against, counted) = opposing_velocities(c);
        if counted > 0 && against as f64 > OPPOSING_FRACTION * counted as f64 {
            w.push(Warning {
                class: c.label.clone(),
                msg: format!(
                    "{against} of {counted} velocities ({:.0}%) point against the demonstrated motion (v · Δx < 0): \
                     are the velocity columns' signs and order, or the rows' time order, right?",
                    100.0 * against as f64 / counted as f64
                ),
            });
        }
    }
    w
}

/// What the checks say is wrong with a model: x* not a strict maximum, x* not won by its class,
/// and (for the model as stored) a constraint the safety margins did not keep. With
/// `stored = Some(type)`, "won by its class" is decided by the stored model in that type (as
/// the firmware decides it); `None`, or a model too large to store, by the trainer's h.
pub fn model_warnings(m: &TrainedModel, stored: Option<asvm_core::ScalarKind>) -> Vec<Warning> {
    let mut w = Vec::new();
    let field = stored.and_then(|s| crate::analysis::field_from_trained(m, s).ok());
    let h_at = |j: usize, x: &[f64]| match &field {
        Some(f) => f.class_value_grad(j, x).0,
        None => m.classes[j].h.value_grad(x).0,
    };
    for (i, c) in m.classes.iter().enumerate() {
        if !c.checks.strict_maximum {
            w.push(Warning {
                class: c.label.clone(),
                msg: format!(
                    "the attractor is NOT a strict maximum of h (Hessian eigenvalues {:?}); trajectories may stall near it — try a larger sigma",
                    c.checks.hessian_eigenvalues
                ),
            });
        }
        if c.checks.safety.as_ref().is_some_and(|s| s.violated) {
            w.push(Warning {
                class: c.label.clone(),
                msg: format!(
                    "the model as stored in {} breaks a constraint the QP imposes despite the safety margins (worst margin {:.3e}, {} Lyapunov violation(s) below C, Hessian eigenvalues {:?})",
                    c.checks.evaluator,
                    c.checks.worst_margin,
                    c.checks.lyapunov_violations_below_c,
                    c.checks.hessian_eigenvalues
                ),
            });
        }
        let own = h_at(i, &c.h.attractor);
        for (j, o) in m.classes.iter().enumerate() {
            if j != i && h_at(j, &c.h.attractor) >= own {
                w.push(Warning {
                    class: c.label.clone(),
                    msg: format!("class '{}' has a higher h at this class's attractor: the attractor lies outside its own region", o.label),
                });
            }
        }
    }
    w
}
