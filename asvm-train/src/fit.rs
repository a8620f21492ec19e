//! Training one class: solve its dual QP (directly, or by the working-set method for large sets),
//! turn the optimum into support vectors, γ and b, and check the result.
//!
//! The working-set method solves the QP over a subset W of the variables (the rest fixed at 0),
//! then checks the KKT conditions of every variable outside W on the whole data set: α_i = 0 needs
//! y_i h(x_i) ≥ 1 and β_j = 0 needs v̂_jᵀ∇h(x_j) ≥ 0. It adds the worst violators to W and repeats.
//! Variables are never removed, so the objective decreases monotonically and the loop ends; when
//! no variable violates its conditions, the subset optimum satisfies the KKT conditions of the
//! full convex problem, so it is the full problem's optimum.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;

use asvm_core::ScalarKind;

use crate::error::{Result, TrainError};
use crate::hfun::HFunction;
use crate::kkt::KktCertificate;
use crate::problem::ClassProblem;
use crate::qp::{entry, solve_subset, svec, Entries, QpSettings, QpSolution, Var};

/// How the dual QP is solved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SolverKind {
    /// The whole QP in one clarabel solve.
    Full,
    /// The working-set method (clarabel on growing subsets).
    WorkingSet,
    /// The decomposition solver of [`crate::smo`]; if it stops unconverged (its iteration or
    /// time limit) or the KKT check of its point on the whole data set fails, the working-set
    /// method continues from its support vectors.
    Smo,
    /// [`SolverKind::Smo`] (the default).
    Auto,
}

impl SolverKind {
    /// Parses `smo`, `full`, `working-set` or `auto` (the `--solver` values).
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "full" => Ok(SolverKind::Full),
            "working-set" => Ok(SolverKind::WorkingSet),
            "smo" => Ok(SolverKind::Smo),
            "auto" => Ok(SolverKind::Auto),
            _ => Err(TrainError::Parameter(format!("--solver '{s}': expected smo, full, working-set or auto"))),
        }
    }
}

/// The default relative Hessian margin (see [`ClassFitOptions::hessian_margin`]).
pub const DEFAULT_HESSIAN_MARGIN: f64 = 0.01;

/// Above this many variables [`SolverKind::Auto`] uses the working set.
pub const FULL_LIMIT: usize = 800;

/// Settings of a class fit, with defaults.
#[derive(Debug, Clone)]
pub struct ClassFitOptions {
    /// The solver.
    pub solver: SolverKind,
    /// Clarabel settings.
    pub qp: QpSettings,
    /// Decomposition solver settings.
    pub smo: crate::smo::SmoSettings,
    /// The exact finish after SMO.
    pub newton: crate::newton::NewtonSettings,
    /// Working set: initial size (default 600 variables).
    pub initial: usize,
    /// Working set: most variables added per round (default 600).
    pub chunk: usize,
    /// Working set: KKT tolerance, in margin units for α and relative to max‖∇h‖ for β
    /// (default 1e-8).
    pub kkt_tol: f64,
    /// Working set: most rounds (default 60).
    pub max_rounds: usize,
    /// α and β below this fraction of their largest value are dropped as non-support vectors
    /// (default 1e-8: an interior-point solver leaves inactive multipliers near, not at, 0).
    pub sv_threshold: f64,
    /// The Hessian constraint H(x*) ≼ −δI with δ = `hessian_margin`/σ² (default `Some(0.01)`):
    /// h has unit margins, so its curvature on the kernel's length scale is of order 1/σ², and
    /// 1 % of that makes x* a strict maximum that f32 rounding cannot flatten. The unit follows
    /// the data's (σ is in data units). `None`: the paper's QP, without the constraint.
    pub hessian_margin: Option<f64>,
    /// Working set: start from these α and β candidates (indices) instead of a spread, e.g. the
    /// support vectors of a previous solve of a problem with more constraints added
    /// (certification's re-solves; default none).
    pub warm_start: Option<(Vec<usize>, Vec<usize>)>,
    /// [`SolverKind::Smo`]: start from this point (α, β, Z; e.g. the optimum of the same data with
    /// other margins). β beyond its length start at 0 (default none: from 0).
    pub warm_values: Option<Box<QpSolution>>,
    /// Set to true (from another thread) to stop training with [`TrainError::Cancelled`] at the
    /// next check: before each QP solve and between the steps of a class (default: none).
    pub cancel: Option<Arc<AtomicBool>>,
}

impl ClassFitOptions {
    /// [`TrainError::Cancelled`] once [`ClassFitOptions::cancel`] is set.
    pub fn check_cancel(&self) -> Result<()> {
        match &self.cancel {
            Some(c) if c.load(Ordering::Relaxed) => Err(TrainError::Cancelled),
            _ => Ok(()),
        }
    }
}

impl Default for ClassFitOptions {
    fn default() -> Self {
        ClassFitOptions {
            solver: SolverKind::Auto,
            qp: QpSettings::default(),
            smo: crate::smo::SmoSettings::default(),
            newton: crate::newton::NewtonSettings::default(),
            initial: 600,
            chunk: 600,
            kkt_tol: 1e-8,
            max_rounds: 60,
            sv_threshold: 1e-8,
            hessian_margin: Some(DEFAULT_HESSIAN_MARGIN),
            warm_start: None,
            warm_values: None,
            cancel: None,
        }
    }
}

/// What the checks after a fit found.
#[derive(Debug, Clone, serde::Serialize, schemars::JsonSchema)]
pub struct FitChecks {
    /// min over α candidates of y·h − 1 (≥ 0 for a hard margin).
    pub worst_margin: f64,
    /// β candidates with v̂ᵀ∇h below their margin (0 for demonstrations).
    pub lyapunov_violations: usize,
    /// Of those, how many have β below C (the KKT conditions allow violations only at β = C).
    pub lyapunov_violations_below_c: usize,
    /// The most negative v̂ᵀ∇h (0 if none).
    pub worst_lyapunov: f64,
    /// ‖∇h(x*)‖.
    pub grad_at_attractor: f64,
    /// max over training points of ‖∇h‖.
    pub max_grad: f64,
    /// Eigenvalues of the Hessian of h at x*, ascending.
    pub hessian_eigenvalues: Vec<f64>,
    /// All eigenvalues negative: x* is a strict local maximum of h.
    pub strict_maximum: bool,
    /// δ of the Hessian constraint H(x*) ≼ −δI (absolute), if it was imposed.
    pub hessian_margin: Option<f64>,
    /// The Hessian constraint is active (Z ≠ 0): it changed the optimum.
    pub curvature_active: bool,
    /// Virtual stability constraints (certification) in this class's QP.
    pub virtual_constraints: usize,
    /// Of them, those with v̂ᵀ∇h below their margin.
    pub virtual_violations: usize,
    /// Σ α y.
    pub sum_alpha_y: f64,
    /// Σ α.
    pub sum_alpha: f64,
    /// ‖w‖² = zᵀQz over the support vectors.
    pub w_norm2: f64,
    /// What ‖w‖² must equal at the optimum: Σα + C Σ_{β=C} v̂ᵀ∇h.
    pub w_norm2_expected: f64,
    /// The KKT certificate of the QP solution (f64) against the QP it solved (with the safety
    /// margins, like Σαy and ‖w‖²): its dual objective D, the primal objective P of the model's
    /// h, the relative duality gap |P + D| / max(1, |P|, |D|), the largest relative KKT
    /// violation, and `certified` when both are at most [`crate::kkt::KKT_CERT_TOL`] (1e-6). See
    /// [`crate::kkt`].
    pub kkt: KktCertificate,
    /// What computed the figures above from `worst_margin` to `strict_maximum`: `"f32"` or
    /// `"f64"`, the model as stored in that type evaluated by the asvm-core evaluator (the fit
    /// report's checks, [`fit_class_stored`]), or `"trainer-f64"`, the trainer's own f64 h (the
    /// QP solution before it is stored; [`check_fit`]). The rest (Σαy, Σα, ‖w‖², curvature_active)
    /// are always the QP solution's.
    pub evaluator: String,
    /// Why the stored model could not be checked (e.g. the class exceeds the evaluator's
    /// capacity, so no model file can hold it), if so; the figures are then the trainer's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stored_unavailable: Option<String>,
    /// The safety margins the QP was solved with so that rounding to the stored type cannot break
    /// a constraint ([`SafetyMargins`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub safety: Option<SafetyMargins>,
    /// The same checks of the trainer's f64 h (the exact QP solution, against the margins of the
    /// QP it solved, including the safety margins).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trainer_f64: Option<Box<FitChecks>>,
}

/// Statistics of the solve.
#[derive(Debug, Clone, serde::Serialize, schemars::JsonSchema)]
pub struct SolveStats {
    /// α candidates.
    pub alpha_candidates: usize,
    /// β candidates.
    pub beta_candidates: usize,
    /// α support vectors.
    pub alpha_svs: usize,
    /// β support vectors.
    pub beta_svs: usize,
    /// Of them at the upper bound C.
    pub beta_at_c: usize,
    /// Dual objective ½zᵀQz − Σα.
    pub objective: f64,
    /// Wall time of the whole class fit (QP and checks), seconds.
    pub seconds: f64,
    /// Seconds in the solvers (SMO and clarabel).
    pub solver_seconds: f64,
    /// Working-set rounds (1 for a full solve).
    pub rounds: usize,
    /// Variables of the last QP solved.
    pub variables: usize,
    /// Whether the active-set polish was accepted.
    pub polished: bool,
    /// Solver iterations: SMO iterations plus clarabel's interior-point iterations, summed over rounds.
    pub iterations: u32,
}

/// The learned h of one class.
#[derive(Debug, Clone)]
pub struct ClassFit {
    /// h.
    pub h: HFunction,
    /// The solve.
    pub stats: SolveStats,
    /// The checks.
    pub checks: FitChecks,
    /// Indices of the α and β candidates that are support vectors.
    pub support: (Vec<usize>, Vec<usize>),
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p * q).sum()
}

/// α above this fraction of the largest α define the bias.
pub const BIAS_SV_FRACTION: f64 = 1e-6;

/// h from a (sub)problem optimum: support vectors above threshold, Σαy restored to 0 exactly,
/// γ from the stationarity condition (so ∇h(x*) = 0 to rounding) and b averaged over the free α
/// support vectors.
pub fn h_from_solution(p: &ClassProblem, sol: &QpSolution, sv_threshold: f64) -> HFunction {
    let amax = sol.alpha.iter().cloned().fold(0.0, f64::max);
    let mut alpha: Vec<f64> =
        sol.alpha.iter().map(|&a| if a > sv_threshold * amax.max(1e-300) { a } else { 0.0 }).collect();
    let beta: Vec<f64> = sol.beta.iter().map(|&b| if b > sv_threshold * p.c_beta { b } else { 0.0 }).collect();
    let (sum_ay, sum_a): (f64, f64) = alpha.iter().zip(&p.ay).fold((0.0, 0.0), |(s, t), (a, y)| (s + a * y, t + a));
    if sum_a > 0.0 {
        for (a, y) in alpha.iter_mut().zip(&p.ay) {
            *a -= sum_ay * y * *a / sum_a;
        }
    }
    let lam = p.precision;
    let n = p.dim;
    let att = &p.attractor;
    // γ_c = Σ α_i y_i k(x_i,x*)(x_i − x*)_c + Σ β_j k(x_j,x*)[v̂_jc − 2λ ((x_j − x*)ᵀv̂_j)(x_j − x*)_c]
    let mut gamma = vec![0.0; n];
    let mut centres = Vec::new();
    for (i, &a) in alpha.iter().enumerate() {
        if a > 0.0 {
            let x = p.a_pos(i);
            let k = (-lam * x.iter().zip(att).map(|(u, v)| (u - v) * (u - v)).sum::<f64>()).exp();
            for c in 0..n {
                gamma[c] += a * p.ay[i] * k * (x[c] - att[c]);
            }
            centres.push((x.to_vec(), a * p.ay[i], 0.0, vec![0.0; n]));
        }
    }
    for (j, &b) in beta.iter().enumerate() {
        if b > 0.0 {
            let (x, v) = (p.b_pos(j), p.b_dir(j));
            let d: Vec<f64> = x.iter().zip(att).map(|(u, w)| u - w).collect();
            let k = (-lam * dot(&d, &d)).exp();
            let dv = dot(&d, v);
            for c in 0..n {
                gamma[c] += b * k * (v[c] - 2.0 * lam * dv * d[c]);
            }
            // A β support vector at the position of an α one shares its centre.
            if let Some(c) = centres.iter_mut().find(|c| c.0 == x && c.2 == 0.0) {
                c.2 = b;
                c.3 = v.to_vec();
            } else {
                centres.push((x.to_vec(), 0.0, b, v.to_vec()));
            }
        }
    }
    let mut h = HFunction::new(lam, 0.0, centres, att.clone(), gamma).with_curvature(&sol.curvature);
    // b from the clearly active α only: an interior-point optimum leaves inactive multipliers
    // slightly above 0, and their margins are not 1.
    let amax_kept = alpha.iter().cloned().fold(0.0, f64::max);
    let free: Vec<f64> = alpha
        .iter()
        .enumerate()
        .filter(|(_, a)| **a > BIAS_SV_FRACTION * amax_kept)
        .map(|(i, _)| {
            let mut g = vec![0.0; n];
            p.ay[i] * p.amargin - h.value_grad_no_bias(p.a_pos(i), &mut g)
        })
        .collect();
    h.bias = if free.is_empty() { 0.0 } else { free.iter().sum::<f64>() / free.len() as f64 };
    h
}

/// Margins y_i h(x_i) − 1 of every α candidate and Lyapunov slacks v̂_jᵀ∇h(x_j) − μ_j of every β
/// candidate, plus max ‖∇h‖ over both.
pub(crate) fn kkt_values(p: &ClassProblem, h: &HFunction) -> (Vec<f64>, Vec<f64>, f64) {
    let margins: Vec<(f64, f64)> = (0..p.n_alpha())
        .into_par_iter()
        .map(|i| {
            let (v, g) = h.value_grad(p.a_pos(i));
            (p.ay[i] * v - p.amargin, dot(&g, &g).sqrt())
        })
        .collect();
    let lyap: Vec<(f64, f64)> = (0..p.n_beta())
        .into_par_iter()
        .map(|j| {
            let (_, g) = h.value_grad(p.b_pos(j));
            (dot(p.b_dir(j), &g) - p.bmargin[j], dot(&g, &g).sqrt())
        })
        .collect();
    let gmax = margins.iter().chain(&lyap).map(|m| m.1).fold(0.0, f64::max);
    (margins.into_iter().map(|m| m.0).collect(), lyap.into_iter().map(|m| m.0).collect(), gmax)
}

/// A deterministic spread of `k` indices out of `n` (every n/k-th, offset by a seed).
fn spread(n: usize, k: usize, seed: usize) -> Vec<usize> {
    if k >= n {
        return (0..n).collect();
    }
    let step = n as f64 / k as f64;
    (0..k).map(|i| ((i as f64 * step) as usize + seed % step.max(1.0) as usize).min(n - 1)).collect()
}

/// Solves the class's QP and returns the optimum and how it was reached.
pub fn solve_class(
    p: &ClassProblem,
    label: &str,
    o: &ClassFitOptions,
    progress: &(dyn Fn(String) + Sync),
) -> Result<(QpSolution, usize, u32, f64)> {
    let total = p.n_alpha() + p.n_beta() + p.dim;
    let full = match o.solver {
        SolverKind::Full => true,
        SolverKind::WorkingSet => false,
        SolverKind::Smo | SolverKind::Auto => return solve_smo(p, label, o, progress),
    };
    if full {
        let ia: Vec<usize> = (0..p.n_alpha()).collect();
        let ib: Vec<usize> = (0..p.n_beta()).collect();
        progress(format!("full QP, {total} variables"));
        o.check_cancel()?;
        let s = solve_subset(p, &ia, &ib, label, &o.qp)?;
        let t = s.solve_time;
        let it = s.iterations;
        return Ok((s, 1, it, t));
    }
    let mut in_a = vec![false; p.n_alpha()];
    let mut in_b = vec![false; p.n_beta()];
    match &o.warm_start {
        Some((wa, wb)) if !wa.is_empty() => {
            wa.iter().filter(|&&i| i < p.n_alpha()).for_each(|&i| in_a[i] = true);
            wb.iter().filter(|&&j| j < p.n_beta()).for_each(|&j| in_b[j] = true);
        }
        _ => {
            // A spread of the candidates, two thirds of the budget α.
            let na0 = (o.initial * 2 / 3).min(p.n_alpha());
            for i in spread(p.n_alpha(), na0, p.class) {
                in_a[i] = true;
            }
            for j in spread(p.n_beta(), (o.initial - na0).min(p.n_beta()), p.class) {
                in_b[j] = true;
            }
        }
    }
    let (mut iters, mut secs) = (0u32, 0.0);
    for round in 1..=o.max_rounds {
        let ia: Vec<usize> = (0..p.n_alpha()).filter(|&i| in_a[i]).collect();
        let ib: Vec<usize> = (0..p.n_beta()).filter(|&j| in_b[j]).collect();
        o.check_cancel()?;
        let sol = solve_subset(p, &ia, &ib, label, &o.qp)?;
        iters += sol.iterations;
        secs += sol.solve_time;
        // KKT check against h with every multiplier of the sub-solution (no thresholding), so
        // the check sees exactly the subset optimum.
        let h = h_from_solution(p, &sol, 0.0);
        let (margins, lyap, gmax) = kkt_values(p, &h);
        let mut viol: Vec<(f64, bool, usize)> = Vec::new();
        for (i, m) in margins.iter().enumerate() {
            if !in_a[i] && *m < -o.kkt_tol {
                viol.push((*m, true, i));
            }
        }
        for (j, l) in lyap.iter().enumerate() {
            if !in_b[j] && *l < -o.kkt_tol * gmax.max(1e-300) {
                viol.push((*l / gmax.max(1e-300), false, j));
            }
        }
        progress(format!(
            "working set round {round}: {} variables, objective {:.10e}, {} KKT violators",
            sol.n,
            sol.objective,
            viol.len()
        ));
        if viol.is_empty() {
            return Ok((sol, round, iters, secs));
        }
        viol.sort_by(|a, b| a.0.total_cmp(&b.0));
        for &(_, is_a, k) in viol.iter().take(o.chunk) {
            if is_a {
                in_a[k] = true;
            } else {
                in_b[k] = true;
            }
        }
    }
    Err(TrainError::Solver {
        class: label.into(),
        status: "WorkingSetNotConverged".into(),
        iterations: iters,
        detail: format!("KKT violators remain after {} rounds", o.max_rounds),
    })
}

/// [`SolverKind::Smo`]: the decomposition solver, its point checked on the whole data set like a
/// working-set round; the working-set method continues from its support vectors if it stopped
/// unconverged or the check finds violators.
fn solve_smo(
    p: &ClassProblem,
    label: &str,
    o: &ClassFitOptions,
    progress: &(dyn Fn(String) + Sync),
) -> Result<(QpSolution, usize, u32, f64)> {
    solve_smo_for(p, label, o, progress, false)
}

/// The Newton finish of [`crate::newton`] from `start`, with its progress. With `coarse_first`
/// (problems past the thinning size, and thinned copies) a first pass to
/// [`crate::newton::NewtonSettings::polish_tol`] comes first: its point is the answer if its
/// polish is exact or its KKT certificate holds (on those problems the monotone method's last
/// decades can cost minutes of cycling among nearly active constraints), else the start of the
/// fine pass. Smaller problems go straight to the fine tolerance, which is cheap there (and a
/// degenerate optimum reached from another start is another model).
fn newton_finish(
    p: &ClassProblem,
    start: &QpSolution,
    o: &ClassFitOptions,
    what: &str,
    coarse_first: bool,
    progress: &(dyn Fn(String) + Sync),
) -> Result<crate::newton::NewtonOutcome> {
    let report = |nw: &crate::newton::NewtonOutcome, tol: f64| {
        progress(format!(
            "Newton finish{what} to {tol:.0e}: {} after {} steps, {} checks, {:.2} s; KKT violation {:.2e}, {} free",
            if nw.converged { "reached" } else { "stopped" },
            nw.steps,
            nw.checks,
            nw.sol.solve_time,
            nw.residual,
            nw.free
        ))
    };
    let s = &o.newton;
    let mut first = None;
    if coarse_first && s.polish_tol > s.tol {
        let coarse = crate::newton::NewtonSettings { tol: s.polish_tol, refine_tol: s.polish_tol, ..s.clone() };
        let nw = crate::newton::finish(p, start, &coarse, &|| o.check_cancel(), progress)?;
        report(&nw, coarse.tol);
        if nw.converged {
            let (polished, exact) = polish(p, &nw.sol, o);
            if exact {
                progress("the active-set polish of that point is exact".into());
                // polish_exact bounds the polished point's KKT residual.
                return Ok(crate::newton::NewtonOutcome { sol: polished, residual: POLISH_RESIDUAL, ..nw });
            }
            {
                let k = crate::kkt::certificate(p, &nw.sol, &h_from_solution(p, &nw.sol, 0.0));
                progress(format!(
                    "that point's duality gap {:.1e} (rounding floor {:.1e}, {} Lyapunov constraints near their \
                     margin at C = {}), KKT residual {:.1e}: {}",
                    k.gap_relative,
                    k.gap_floor_relative,
                    k.near_active,
                    p.c_beta,
                    k.residual_relative,
                    if k.certified {
                        "certified"
                    } else if k.gap_floor_relative > crate::kkt::KKT_CERT_TOL {
                        "not certified, and f64 cannot certify a gap of 1e-6 here: the point is kept"
                    } else {
                        "not certified, on to the fine tolerance"
                    }
                ));
                // Past its rounding floor no tolerance certifies the gap: the fine pass would only
                // cycle among the nearly active constraints (docs/solver.md).
                if k.certified || k.gap_floor_relative > crate::kkt::KKT_CERT_TOL {
                    return Ok(nw);
                }
            }
        }
        first = Some(nw);
    }
    let from = first.as_ref().map_or(start, |nw| &nw.sol);
    let mut nw = crate::newton::finish(p, from, s, &|| o.check_cancel(), progress)?;
    report(&nw, s.tol);
    if let Some(f) = first {
        let (steps, checks, secs) = (nw.steps + f.steps, nw.checks + f.checks, nw.sol.solve_time + f.sol.solve_time);
        // A fine pass that stopped short may end further from the KKT point than the coarse one.
        if !nw.converged && f.converged {
            nw = crate::newton::NewtonOutcome { converged: false, ..f };
        }
        nw.steps = steps;
        nw.checks = checks;
        nw.sol.solve_time = secs;
    }
    Ok(nw)
}

/// [`solve_smo`]; with `start_only` the point is a start for the whole problem (a thinned
/// copy's): the Newton finish's point is returned even where it stopped short of the tolerance,
/// and the working set is not run.
fn solve_smo_for(
    p: &ClassProblem,
    label: &str,
    o: &ClassFitOptions,
    progress: &(dyn Fn(String) + Sync),
    start_only: bool,
) -> Result<(QpSolution, usize, u32, f64)> {
    let total = p.n_alpha() + p.n_beta() + p.dim;
    let mut o = std::borrow::Cow::Borrowed(o);
    // Iterations and seconds spent before the stages below (the thinned copy, a first finish).
    let (mut pre_it, mut pre_secs) = (0u32, 0.0);
    if total > crate::smo::THIN_MIN_VARIABLES {
        // A dense problem: from the given point, else from the optimum of a thinned copy, the
        // exact finish on the whole problem; SMO from that point only if it gives up.
        let start = match o.warm_values.as_deref().filter(|w| w.alpha.len() == p.n_alpha()) {
            Some(w) => Some(w.clone()),
            None => {
                let (thin, map_a, map_b) =
                    crate::smo::thin(p, crate::smo::THIN_CELL_FRACTION / (2.0 * p.precision).sqrt());
                let thin_total = thin.n_alpha() + thin.n_beta() + p.dim;
                if thin_total < total * 3 / 4 {
                    progress(format!("SMO on a thinned copy: {thin_total} of {total} variables"));
                    let (ts, _, it, secs) = solve_smo_for(&thin, label, &o, progress, true)?;
                    (pre_it, pre_secs) = (it, secs);
                    let mut lifted =
                        QpSolution { alpha: vec![0.0; p.n_alpha()], beta: vec![0.0; p.n_beta()], ..ts.clone() };
                    map_a.iter().enumerate().for_each(|(i, &k)| lifted.alpha[k] = ts.alpha[i]);
                    map_b.iter().enumerate().for_each(|(j, &k)| lifted.beta[k] = ts.beta[j]);
                    Some(lifted)
                } else {
                    None
                }
            }
        };
        if let Some(start) = start {
            let nw = newton_finish(p, &start, &o, " on the whole problem", true, progress)?;
            pre_it = pre_it.saturating_add(nw.steps.min(u32::MAX as usize) as u32);
            pre_secs += nw.sol.solve_time;
            if nw.converged {
                return Ok((nw.sol, 1, pre_it, pre_secs));
            }
            o.to_mut().warm_values = Some(Box::new(start));
        }
    }
    let o: &ClassFitOptions = &o;
    progress(format!("SMO, {total} variables"));
    // From `warm_values` if given, else from 0 (a warm start by indices has no values). It runs in stages of falling
    // tolerance (from `polish_tol` by decades down to `tol`), each from the last one's point; after
    // each the active-set polish is tried, and the first exact polish is the optimum (the active
    // set settles long before the multipliers converge: SMO's tail is slow on dense data).
    let mut stages = vec![];
    let mut t = o.smo.polish_tol.max(o.smo.tol);
    while t > o.smo.tol * 1.0001 {
        stages.push(t);
        t /= 10.0;
    }
    stages.push(o.smo.tol);
    let (mut total_it, mut total_cols, mut total_secs) = (0u64, 0u64, 0.0);
    let mut point: Option<QpSolution> = o.warm_values.as_deref().filter(|w| w.alpha.len() == p.n_alpha()).cloned();
    let mut last = None;
    for (k, &tol) in stages.iter().enumerate() {
        let st = crate::smo::SmoSettings { tol, ..o.smo.clone() };
        let out = crate::smo::solve(p, label, &st, point.as_ref(), &|| o.check_cancel(), progress)?;
        total_it += out.iterations;
        total_cols += out.columns;
        total_secs += out.seconds;
        if !out.converged {
            last = Some(out);
            break;
        }
        // A failed polish costs a few evaluations of h over the data: on large problems only the
        // last stage's point is tried.
        if k + 1 == stages.len() || total <= 5000 {
            let (polished, ok) = polish(p, &out.sol, o);
            if ok {
                progress(format!(
                    "SMO: {total_it} iterations to {tol:.0e}, {total_secs:.2} s, {total_cols} columns; the active-set polish of that point is exact"
                ));
                let it = pre_it.saturating_add(total_it.min(u32::MAX as u64) as u32);
                return Ok((polished, 1, it, pre_secs + total_secs));
            }
        }
        point = Some(out.sol.clone());
        last = Some(out);
    }
    let mut out = last.expect("at least one stage");
    out.iterations = total_it;
    out.columns = total_cols;
    out.seconds = total_secs;
    let sol = out.sol;
    let iterations = pre_it.saturating_add(out.iterations.min(u32::MAX as u64) as u32);
    let seconds = pre_secs + out.seconds;
    let h = h_from_solution(p, &sol, 0.0);
    let (margins, lyap, gmax) = kkt_values(p, &h);
    let at_c = |j: usize| sol.beta[j] >= p.c_beta * (1.0 - 1e-12);
    let bad_a = (0..p.n_alpha()).filter(|&i| sol.alpha[i] == 0.0 && margins[i] < -o.kkt_tol).count();
    let bad_b =
        (0..p.n_beta()).filter(|&j| !at_c(j) && sol.beta[j] == 0.0 && lyap[j] < -o.kkt_tol * gmax.max(1e-300)).count();
    progress(format!(
        "SMO: {} after {} iterations, {:.2} s, {} columns; α violation {:.2e}, β violation {:.2e}; {} KKT violators on the data set",
        if out.converged { "converged" } else { "stopped" },
        out.iterations,
        out.seconds,
        out.columns,
        out.alpha_violation,
        out.beta_violation,
        bad_a + bad_b
    ));
    // An unpolished SMO point is the answer only when SMO ran to the working set's own tolerance.
    if out.converged && bad_a + bad_b == 0 && o.smo.tol <= o.kkt_tol {
        return Ok((sol, 1, iterations, seconds));
    }
    let nw = newton_finish(p, &sol, o, "", start_only || total > crate::smo::THIN_MIN_VARIABLES, progress)?;
    let iterations = iterations.saturating_add(nw.steps.min(u32::MAX as usize) as u32);
    let seconds = seconds + nw.sol.solve_time;
    if nw.converged || start_only {
        return Ok((nw.sol, 1, iterations, seconds));
    }
    let mut o2 = o.clone();
    o2.solver = SolverKind::WorkingSet;
    let amax = sol.alpha.iter().cloned().fold(0.0, f64::max);
    let mut wa: Vec<usize> = (0..p.n_alpha()).filter(|&i| sol.alpha[i] > o.sv_threshold * amax.max(1e-300)).collect();
    let mut wb: Vec<usize> = (0..p.n_beta()).filter(|&j| sol.beta[j] > 0.0).collect();
    wa.extend((0..p.n_alpha()).filter(|&i| sol.alpha[i] == 0.0 && margins[i] < o.kkt_tol.max(1e-6)));
    wb.extend((0..p.n_beta()).filter(|&j| sol.beta[j] == 0.0 && lyap[j] < 1e-6 * gmax.max(1e-300)));
    wa.sort_unstable();
    wa.dedup();
    wb.sort_unstable();
    wb.dedup();
    o2.warm_start = Some((wa, wb));
    let (s2, rounds, it2, secs) = solve_class(p, label, &o2, progress)?;
    Ok((s2, rounds + 1, iterations.saturating_add(it2), seconds + secs))
}

/// Polishes an interior-point optimum: with the active set it identifies (α support vectors,
/// free β, β at C) fixed, the KKT conditions are a linear system — margins exactly 1, Lyapunov
/// quantities exactly 0 at free β, ∇h(x*) = 0, Σαy = 0 — solved here by SVD (minimum norm, as Q
/// is often singular). The polished point is kept only if it stays feasible (α > 0, 0 < β < C)
/// and satisfies the KKT conditions of every other variable on the whole data set; otherwise
/// the solver's own point is returned unchanged. A solver point that is already exact (an
/// active-set point, [`crate::pdas`]'s, with a KKT residual below 1e-8) and has a duality gap no
/// larger than its polish's is returned as the polished point: the SVD solve is not always the
/// more accurate one.
pub fn polish(p: &ClassProblem, sol: &QpSolution, o: &ClassFitOptions) -> (QpSolution, bool) {
    let n = p.dim;
    let lam = p.precision;
    let zmax = if sol.curvature.iter().any(|z| *z != 0.0) {
        nalgebra::DMatrix::from_row_slice(n, n, &sol.curvature).symmetric_eigenvalues().max()
    } else {
        0.0
    };
    // Z is held at the solver's value (the complementarity of an active LMI is not a linear
    // system); an inactive constraint leaves Z at rounding level, and then Z = 0 is tried first.
    let mut tries = vec![];
    if let Some(delta) = p.hessian_margin {
        if 4.0 * lam * lam * (n as f64 + 2.0) * zmax <= 1e-6 * delta {
            tries.push(vec![0.0; n * n]);
        }
    }
    tries.push(sol.curvature.clone());
    for z in tries {
        let (out, ok) = polish_with(p, sol, o, &z);
        let Some(k) = (ok && hessian_holds(p, &out)).then(|| polish_exact(p, &out)).flatten() else { continue };
        if sol.exact_zeros
            && hessian_holds(p, sol)
            && polish_exact(p, sol).is_some_and(|k0| k0.gap_relative <= k.gap_relative)
        {
            return (sol.clone(), true);
        }
        return (out, true);
    }
    (sol.clone(), false)
}

/// Whether a polished point is the KKT point it claims: its own linear system solved (the SVD's
/// cutoff on a nearly singular active set can leave margins off by 1e-5) and Z complementary to
/// the Hessian constraint (Z is held at the point it came from, whose δ may differ). Judged by
/// the KKT certificate's residual, at 1e-8: the certificate if it is.
fn polish_exact(p: &ClassProblem, sol: &QpSolution) -> Option<crate::kkt::KktCertificate> {
    let h = h_from_solution(p, sol, 0.0);
    Some(crate::kkt::certificate(p, sol, &h)).filter(|k| k.residual_relative <= POLISH_RESIDUAL)
}

/// The largest KKT residual a polished point may have ([`polish_exact`]).
const POLISH_RESIDUAL: f64 = 1e-8;

/// Whether a solution meets the Hessian constraint (to 1e-6 relative).
fn hessian_holds(p: &ClassProblem, sol: &QpSolution) -> bool {
    let Some(delta) = p.hessian_margin else { return true };
    let h = h_from_solution(p, sol, 0.0);
    let n = p.dim;
    let hs = nalgebra::DMatrix::from_row_slice(n, n, &h.hessian(&p.attractor));
    let top = ((&hs + hs.transpose()) * 0.5).symmetric_eigenvalues().max();
    top <= -delta * (1.0 - 1e-6)
}

fn polish_with(p: &ClassProblem, sol: &QpSolution, o: &ClassFitOptions, z: &[f64]) -> (QpSolution, bool) {
    let amax = sol.alpha.iter().cloned().fold(0.0, f64::max);
    let at_c = |b: f64| b >= p.c_beta * (1.0 - 1e-7);
    let mut s: Vec<usize> = (0..p.n_alpha()).filter(|&i| sol.alpha[i] > o.sv_threshold * amax.max(1e-300)).collect();
    let mut f: Vec<usize> =
        (0..p.n_beta()).filter(|&j| sol.beta[j] > o.sv_threshold * p.c_beta && !at_c(sol.beta[j])).collect();
    let mut u: Vec<usize> = (0..p.n_beta()).filter(|&j| at_c(sol.beta[j])).collect();
    // A degenerate optimum has constraints that are active with a zero multiplier; the
    // minimum-norm solution may give those a small wrong-signed value. Drop them (or move a β
    // past C to the bound) and solve again.
    for _ in 0..40 {
        if s.is_empty() || s.len() + f.len() > POLISH_MAX_VARIABLES {
            return (sol.clone(), false);
        }
        let Some(out) = solve_active_set(p, sol, &s, &f, &u, z) else {
            return (sol.clone(), false);
        };
        let bad_a: Vec<usize> = s.iter().copied().filter(|&i| !(out.alpha[i] > 0.0)).collect();
        let low_b: Vec<usize> = f.iter().copied().filter(|&j| !(out.beta[j] > 0.0)).collect();
        let high_b: Vec<usize> = f.iter().copied().filter(|&j| !(out.beta[j] < p.c_beta)).collect();
        if bad_a.is_empty() && low_b.is_empty() && high_b.is_empty() {
            match kkt_violators(p, &out, &s, &f, &u) {
                None => return (out, true),
                Some((va, vb)) => {
                    // A constraint the threshold dropped but the optimum needs: add the worst.
                    if let Some(i) = va.first() {
                        s.push(*i);
                    } else if let Some(j) = vb.first() {
                        u.retain(|k| k != j);
                        f.push(*j);
                    }
                    continue;
                }
            }
        }
        // Release one wrong-signed variable at a time (the most negative α first).
        if let Some(&i) = bad_a.iter().min_by(|a, b| out.alpha[**a].total_cmp(&out.alpha[**b])) {
            s.retain(|k| *k != i);
        } else if let Some(&j) = low_b.first() {
            f.retain(|k| *k != j);
        } else if let Some(&j) = high_b.first() {
            f.retain(|k| *k != j);
            u.push(j);
        }
    }
    (sol.clone(), false)
}

/// Active sets larger than this are not polished (the dense SVD would cost more than it gains).
pub const POLISH_MAX_VARIABLES: usize = 400;

/// The KKT point with α on `s`, β free on `f` and at C on `u`, everything else 0.
fn solve_active_set(
    p: &ClassProblem,
    sol: &QpSolution,
    s: &[usize],
    f: &[usize],
    u: &[usize],
    z: &[f64],
) -> Option<QpSolution> {
    let vars: Vec<Var> =
        s.iter().map(|&i| Var::A(i)).chain(f.iter().map(|&j| Var::B(j))).chain((0..p.dim).map(Var::G)).collect();
    let n = vars.len() + 1;
    let e = Entries::new(p);
    let t: Vec<f64> = if p.hessian_margin.is_some() { svec(p.dim, z) } else { vec![] };
    let mut m = nalgebra::DMatrix::<f64>::zeros(n, n);
    let mut rhs = nalgebra::DVector::<f64>::zeros(n);
    for (r, &rv) in vars.iter().enumerate() {
        for (c, &cv) in vars.iter().enumerate().skip(r) {
            let v = entry(&e, rv, cv);
            m[(r, c)] = v;
            m[(c, r)] = v;
        }
        let fixed: f64 = u.iter().map(|&j| entry(&e, rv, Var::B(j)) * p.c_beta).sum::<f64>()
            + t.iter().enumerate().map(|(k, tk)| entry(&e, rv, Var::Z(k)) * tk).sum::<f64>();
        rhs[r] = -fixed;
        match rv {
            Var::A(i) => {
                rhs[r] += p.amargin;
                m[(r, n - 1)] = p.ay[i];
                m[(n - 1, r)] = p.ay[i];
            }
            Var::B(j) => rhs[r] += p.bmargin[j],
            _ => {}
        }
    }
    let sv = m.svd(true, true).solve(&rhs, 1e-13).ok()?;
    let mut out = sol.clone();
    out.exact_zeros = true;
    out.curvature = z.to_vec();
    out.alpha.iter_mut().for_each(|a| *a = 0.0);
    out.beta.iter_mut().for_each(|b| *b = 0.0);
    for &j in u {
        out.beta[j] = p.c_beta;
    }
    for (k, &v) in vars.iter().enumerate() {
        match v {
            Var::A(i) => out.alpha[i] = sv[k],
            Var::B(j) => out.beta[j] = sv[k],
            Var::G(c) => out.gamma[c] = sv[k],
            Var::Z(_) => {}
        }
    }
    Some(out)
}

/// The variables outside the active set that violate their KKT condition on the whole data
/// set (margins below 1 − 1e-9; Lyapunov below −1e-9·max‖∇h‖ where β = 0, above +1e-9·max‖∇h‖
/// where β = C), or `None` if there are none; then `out.objective` is set.
fn kkt_violators(
    p: &ClassProblem,
    out: &QpSolution,
    s: &[usize],
    f: &[usize],
    u: &[usize],
) -> Option<(Vec<usize>, Vec<usize>)> {
    let h = h_from_solution(p, out, 0.0);
    let (margins, lyap, gmax) = kkt_values(p, &h);
    let in_s: std::collections::HashSet<usize> = s.iter().copied().collect();
    let in_f: std::collections::HashSet<usize> = f.iter().copied().collect();
    let in_u: std::collections::HashSet<usize> = u.iter().copied().collect();
    let mut va: Vec<usize> = (0..margins.len()).filter(|i| !in_s.contains(i) && margins[*i] < -1e-9).collect();
    va.sort_by(|a, b| margins[*a].total_cmp(&margins[*b]));
    let vb: Vec<usize> = (0..lyap.len())
        .filter(|j| {
            !in_f.contains(j) && if in_u.contains(j) { lyap[*j] > 1e-9 * gmax } else { lyap[*j] < -1e-9 * gmax }
        })
        .collect();
    if va.is_empty() && vb.is_empty() {
        None
    } else {
        Some((va, vb))
    }
}

/// The dual objective ½zᵀQz − Σα − Σμβ − δ tr Z of a solution, with zᵀQz = ‖w‖² computed from
/// h (see [`check_fit`]).
fn objective(p: &ClassProblem, sol: &QpSolution) -> f64 {
    let h = h_from_solution(p, sol, 0.0);
    let w2 = w_norm2(&h);
    let margins: f64 = sol.beta.iter().zip(&p.bmargin).map(|(b, m)| b * m).sum();
    let tr: f64 = (0..p.dim).map(|i| sol.curvature[i * p.dim + i]).sum();
    0.5 * w2 - p.amargin * sol.alpha.iter().sum::<f64>() - margins - p.hessian_margin.unwrap_or(0.0) * tr
}

/// ‖w‖² = Σα y (h(x_i) − b) + Σ β v̂ᵀ∇h − tr(Z H(x*)) from h (the γ terms vanish as ∇h(x*) = 0).
fn w_norm2(h: &HFunction) -> f64 {
    let mut w2 = 0.0;
    for (x, ay, b, v) in &h.centres {
        let (val, g) = h.value_grad(x);
        w2 += ay * (val - h.bias) + b * dot(v, &g);
    }
    if h.has_curvature() {
        let hs = h.hessian(&h.attractor);
        w2 -= h.curvature.iter().zip(&hs).map(|(z, e)| z * e).sum::<f64>();
    }
    w2
}

/// A solve with the Hessian constraint failed: solves once more without it, and if that
/// succeeds, names the constraint as the cause (and what to change) instead of the solver status.
/// (In exact arithmetic the constraint is always feasible: the kernel at x* alone has a strict
/// maximum there with ∇h(x*) = 0, and every other constraint has a slack. A failure is numerical,
/// e.g. from a margin so large that Z dwarfs the other multipliers.)
fn diagnose_lmi(p: &ClassProblem, label: &str, o: &ClassFitOptions, e: TrainError) -> TrainError {
    let (Some(delta), TrainError::Solver { status, iterations, .. }) = (p.hessian_margin, &e) else { return e };
    let mut q = p.clone();
    q.hessian_margin = None;
    if o.check_cancel().is_err() || solve_class(&q, label, o, &|_| {}).is_err() {
        return e;
    }
    let relative = delta / (2.0 * p.precision);
    TrainError::Solver {
        class: label.into(),
        status: status.clone(),
        iterations: *iterations,
        detail: format!(
            "the solve with the Hessian constraint H(x*) <= -delta*I (delta = {delta:.3e}, --hessian-margin {relative}) \
             failed, while without it the QP solves (and x* need not be a strict maximum of h); lower \
             --hessian-margin or try another --sigma"
        ),
    }
}

/// Fits h of one class and checks it with the trainer's f64 h ([`check_fit`]), without safety
/// margins: [`fit_class_stored`] with no stored type.
pub fn fit_class(
    p: &ClassProblem,
    label: &str,
    o: &ClassFitOptions,
    progress: &(dyn Fn(String) + Sync),
) -> Result<ClassFit> {
    fit_class_stored(p, label, o, None, progress)
}

/// One solve of a class's QP and its polish.
struct Solved {
    sol: QpSolution,
    polished: bool,
    rounds: usize,
    iterations: u32,
    solver_seconds: f64,
}

impl Solved {
    fn threshold(&self, o: &ClassFitOptions) -> f64 {
        if self.polished || self.sol.exact_zeros {
            0.0
        } else {
            o.sv_threshold
        }
    }

    fn support(&self, p: &ClassProblem, o: &ClassFitOptions) -> (Vec<usize>, Vec<usize>) {
        let t = self.threshold(o);
        let amax = self.sol.alpha.iter().cloned().fold(0.0, f64::max);
        (
            (0..p.n_alpha()).filter(|&i| self.sol.alpha[i] > t * amax.max(1e-300)).collect(),
            (0..p.n_beta()).filter(|&j| self.sol.beta[j] > t * p.c_beta).collect(),
        )
    }
}

fn solve_and_polish(
    p: &ClassProblem,
    label: &str,
    o: &ClassFitOptions,
    progress: &(dyn Fn(String) + Sync),
) -> Result<Solved> {
    let (sol, rounds, iterations, solver_seconds) = match solve_class(p, label, o, progress) {
        Err(e @ TrainError::Solver { .. }) if p.hessian_margin.is_some() => return Err(diagnose_lmi(p, label, o, e)),
        r => r?,
    };
    o.check_cancel()?;
    let (mut sol, polished) = polish(p, &sol, o);
    if polished {
        sol.objective = objective(p, &sol);
    }
    progress(format!("polish {}", if polished { "accepted" } else { "rejected: kept the solver's point" }));
    Ok(Solved { sol, polished, rounds, iterations, solver_seconds })
}

/// The optimum of `q` (the same data as the problem `prev` solved, other margins): first the
/// polish of `prev`'s point with `q`'s margins (the active-set linear system; exact if the
/// active set is unchanged, and accepted only if it satisfies every KKT condition on the whole
/// data set), else a new solve warm-started from `prev`'s support vectors.
fn resolve(
    q: &ClassProblem,
    prev: &Solved,
    label: &str,
    o: &ClassFitOptions,
    progress: &(dyn Fn(String) + Sync),
) -> Result<Solved> {
    o.check_cancel()?;
    let (mut sol, ok) = polish(q, &prev.sol, o);
    if ok {
        sol.objective = objective(q, &sol);
        progress("safety margins: the active set's system solved again".into());
        return Ok(Solved { sol, polished: true, rounds: 0, iterations: 0, solver_seconds: 0.0 });
    }
    let mut fo = o.clone();
    fo.warm_start = Some(prev.support(q, o));
    fo.warm_values = Some(Box::new(prev.sol.clone()));
    progress("safety margins: re-solving".into());
    solve_and_polish(q, label, &fo, progress)
}

/// The safety factor κ of [`SafetyMargins`]: the margins are κ times the rounding estimate
/// ([`rounding_estimate`]). The estimate bounds each term's error by the first-order effects
/// of rounding every stored number and every operation, so it is already a worst case for any
/// one term; κ = 2 covers the sums' own rounding and the change of the optimum the margins
/// themselves cause. (On the dense test set of `tests/stored_checks.rs`, 240 points at offset
/// 20 with σ = 0.05, the largest error of h seen in the f32 file was 1/40 of the α margin.)
pub const ROUNDING_KAPPA: f64 = 2.0;

/// Safety margins above this fraction of their constraint's scale (the α margin 1; max |v̂ᵀ∇h|)
/// mean the model cannot be stored in that scalar type: the QP with them would be a different
/// problem, and [`TrainError::Unstorable`] says so (1.0: the recorded 1,372-point set at C = 1000
/// trains and passes its stored checks with an α margin raised by 0.25; the 28,000-point set's
/// `Loop` class would need a Lyapunov margin of 3·10⁴ against a scale of 83).
pub const UNSTORABLE_FRACTION: f64 = 1.0;

/// Safety margins below this fraction of their constraint's scale are not re-solved for
/// (1e-6, the KKT certificate's tolerance).
pub const NEGLIGIBLE_MARGIN: f64 = 1e-6;

/// The safety margins a class's QP was solved with so that the model as stored, in its own
/// scalar type, meets the constraints the QP imposes (see docs/certification.md, "The model as
/// stored"). With ε the scalar's machine epsilon and, at a point x, E_h(x) and E_∇(x) the
/// estimates of how far rounding can move h and v̂ᵀ∇h ([`rounding_estimate`], in units of ε):
/// α: y h ≥ 1 + κε·max_i E_h(x_i); β: v̂ᵀ∇h ≥ μ_j + κε·E_∇(x_j); Hessian:
/// H(x*) ≼ −(δ + κε·E_H(x*))I.
#[derive(Debug, Clone, serde::Serialize, schemars::JsonSchema)]
pub struct SafetyMargins {
    /// The stored scalar type (`f32` or `f64`).
    pub scalar: String,
    /// Its machine epsilon ε.
    pub epsilon: f64,
    /// The factor κ of the last solve ([`ROUNDING_KAPPA`], raised ×4 for a retry).
    pub kappa: f64,
    /// The α margin of the QP solved (the target is 1).
    pub alpha_margin: f64,
    /// The largest amount added to a β candidate's margin (h units per data unit).
    pub beta_margin_max: f64,
    /// The Hessian margin δ of the QP solved (the target is the checks' `hessian_margin`).
    pub hessian_margin: Option<f64>,
    /// Solves with margins (1; 2 when the first still left a violation in the stored model).
    pub solves: usize,
    /// The stored model still violates a constraint after the last solve (it is then reported
    /// in the checks, and by a warning).
    pub violated: bool,
}

/// Machine epsilon of a scalar type.
pub fn scalar_epsilon(s: ScalarKind) -> f64 {
    match s {
        ScalarKind::F32 => f32::EPSILON as f64,
        ScalarKind::F64 => f64::EPSILON,
    }
}

fn scalar_name(s: ScalarKind) -> &'static str {
    match s {
        ScalarKind::F32 => "f32",
        ScalarKind::F64 => "f64",
    }
}

/// Rounding estimates at x, in units of the stored type's ε: how far h, v̂ᵀ∇h (any unit v̂:
/// Σ_i of the components' bounds) and an entry of the Hessian can move when every number of h
/// is rounded to the stored type and h is evaluated in it (kernel polynomial and all).
///
/// Each term k·f (k = exp(−λ‖d‖²), d = x − c, f = ay + 2λdᵀw for a centre with w = βv̂, the γ
/// and Z terms for the attractor) is bounded to first order: rounding x and c moves each d_i by
/// up to ε(|x_i| + |c_i| + |d_i|), which moves λ‖d‖² by 2λΣ|d_i|(|x_i| + |c_i| + |d_i|)·ε
/// (the dominant effect where the coordinates are large against σ: the kernel's slope is 2λ‖d‖,
/// and a coordinate rounds relative to its own magnitude, not to ‖d‖); the products and sums of
/// the kernel's argument add (N + 2)·λ‖d‖²·ε, the f32 kernel's polynomial and the term's own
/// products a few ε (taken as 8ε). So k·f moves by k·(|f|·ρ + 2λΣ|w_i|s_i)·ε with
/// ρ = 8 + (N + 2)λ‖d‖² + 2λΣ|d_i|s_i, s_i = |x_i| + |c_i| + |d_i|, and |f| bounded by
/// |ay| + 2λΣ|d_i w_i|; the gradient terms 2λk(w − f·d) likewise. The bias adds |b|.
pub fn rounding_estimate(h: &HFunction, x: &[f64]) -> (f64, f64, f64) {
    let n = h.dim;
    let lam = h.precision;
    let (mut eh, mut eg, mut ehs) = (h.bias.abs(), 0.0, 0.0);
    let mut d = vec![0.0; n];
    let mut s = vec![0.0; n];
    let mut add = |c: &[f64], a: f64, w: &[f64], zpart: Option<&[f64]>| {
        let mut r2 = 0.0;
        let mut sd = 0.0;
        for i in 0..n {
            d[i] = x[i] - c[i];
            s[i] = x[i].abs() + c[i].abs() + d[i].abs();
            r2 += d[i] * d[i];
            sd += d[i].abs() * s[i];
        }
        let t = lam * r2;
        let k = (-t).exp();
        if k == 0.0 {
            return;
        }
        let rho = 8.0 + (n as f64 + 2.0) * t + 2.0 * lam * sd;
        let mut fabs = a.abs() + 2.0 * lam * (0..n).map(|i| (d[i] * w[i]).abs()).sum::<f64>();
        let mut qs = 2.0 * lam * (0..n).map(|i| w[i].abs() * s[i]).sum::<f64>();
        let mut wabs: Vec<f64> = w.iter().map(|v| 2.0 * lam * v.abs()).collect();
        let mut zmax = 0.0;
        if let Some(z) = zpart {
            // f gains 2λ tr Z − 4λ² dᵀZd, ∇f gains −8λ² Zd.
            let zd: Vec<f64> = (0..n).map(|i| (0..n).map(|j| (z[i * n + j] * d[j]).abs()).sum()).collect();
            let zs: Vec<f64> = (0..n).map(|i| (0..n).map(|j| (z[i * n + j] * s[j]).abs()).sum()).collect();
            fabs += 2.0 * lam * (0..n).map(|i| z[i * n + i].abs()).sum::<f64>()
                + 4.0 * lam * lam * (0..n).map(|i| d[i].abs() * zd[i]).sum::<f64>();
            qs += 8.0 * lam * lam * (0..n).map(|i| d[i].abs() * zs[i]).sum::<f64>();
            for i in 0..n {
                wabs[i] += 8.0 * lam * lam * zd[i];
            }
            zmax = 8.0 * lam * lam * z.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
        }
        eh += k * (fabs * rho + qs);
        let wsum: f64 = wabs.iter().sum();
        for i in 0..n {
            // ∇ of k·f: k(∇f − 2λ f d).
            let mag = k * (wabs[i] + 2.0 * lam * d[i].abs() * fabs);
            eg += mag * rho + k * 2.0 * lam * (fabs * s[i] + d[i].abs() * qs);
        }
        // ∇²(kf) = k[∇²f − 2λ(d∇fᵀ + ∇f dᵀ) + f(4λ²ddᵀ − 2λI)], entry-wise.
        let dmax = d.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
        let hmag = k * (zmax + 4.0 * lam * dmax * wsum + fabs * (4.0 * lam * lam * dmax * dmax + 2.0 * lam));
        ehs += hmag * rho + k * qs * (4.0 * lam * lam * dmax * dmax + 2.0 * lam);
    };
    for (c, ay, b, v) in &h.centres {
        let w: Vec<f64> = v.iter().map(|vi| b * vi).collect();
        add(c, *ay, &w, None);
    }
    let wg: Vec<f64> = h.gamma.iter().map(|g| -g).collect();
    let z = h.has_curvature().then_some(h.curvature.as_slice());
    add(&h.attractor, 0.0, &wg, z);
    (eh, eg, ehs)
}

/// `p` with its margins raised by `kappa`·ε times the rounding estimates of `h`, or by `floor`
/// (per α, per β: a measured error to cover), whichever is larger.
fn with_margins(
    p: &ClassProblem,
    h: &HFunction,
    eps: f64,
    kappa: f64,
    floor: Option<(&[f64], &[f64])>,
) -> ClassProblem {
    let ea: Vec<f64> = (0..p.n_alpha()).into_par_iter().map(|i| rounding_estimate(h, p.a_pos(i)).0).collect();
    let eb: Vec<f64> = (0..p.n_beta()).into_par_iter().map(|j| rounding_estimate(h, p.b_pos(j)).1).collect();
    let mut q = p.clone();
    let mut add_a = kappa * eps * ea.iter().cloned().fold(0.0, f64::max);
    if let Some((fa, _)) = floor {
        add_a = add_a.max(fa.iter().cloned().fold(0.0, f64::max));
    }
    q.amargin = p.amargin + add_a;
    for j in 0..p.n_beta() {
        let f = floor.map_or(0.0, |(_, fb)| fb[j]);
        q.bmargin[j] = p.bmargin[j] + (kappa * eps * eb[j]).max(f);
    }
    if let Some(delta) = p.hessian_margin {
        q.hessian_margin = Some(delta + kappa * eps * rounding_estimate(h, &p.attractor).2);
    }
    q
}

/// What the stored model gives at the training points: per α candidate y·h − target, per β
/// candidate v̂ᵀ∇h − target, and the checks of the stored model.
struct StoredCheck {
    checks: FitChecks,
    /// Per α: |y·h_stored − y·h_f64|.
    err_a: Vec<f64>,
    /// Per β: |v̂ᵀ(∇h_stored − ∇h_f64)|.
    err_b: Vec<f64>,
    /// Some constraint is broken: a margin below 1, a Lyapunov value below its target at a β
    /// below C, or x* not a maximum by δ.
    violated: bool,
}

/// The checks of `h` as stored in `scalar` against the targets of `target` (the problem before
/// safety margins), with the QP certificates (Σαy, ‖w‖²…) of `trainer` (the f64 checks of the
/// problem solved).
fn stored_checks(
    target: &ClassProblem,
    label: &str,
    h: &HFunction,
    trainer: &FitChecks,
    scalar: ScalarKind,
) -> Result<StoredCheck> {
    let pts: Vec<&[f64]> =
        (0..target.n_alpha()).map(|i| target.a_pos(i)).chain((0..target.n_beta()).map(|j| target.b_pos(j))).collect();
    let se = crate::model_io::stored_eval(label, h, scalar, &pts)?;
    let na = target.n_alpha();
    let f64v: Vec<(f64, Vec<f64>)> = pts.par_iter().map(|x| h.value_grad(x)).collect();
    let margins: Vec<f64> = (0..na).map(|i| target.ay[i] * se.values[i].0 - target.amargin).collect();
    let err_a: Vec<f64> = (0..na).map(|i| (se.values[i].0 - f64v[i].0).abs()).collect();
    let lyap: Vec<f64> =
        (0..target.n_beta()).map(|j| dot(target.b_dir(j), &se.values[na + j].1) - target.bmargin[j]).collect();
    let err_b: Vec<f64> = (0..target.n_beta())
        .map(|j| {
            let (gs, gf) = (&se.values[na + j].1, &f64v[na + j].1);
            target.b_dir(j).iter().enumerate().map(|(i, v)| v * (gs[i] - gf[i])).sum::<f64>().abs()
        })
        .collect();
    let max_grad = se.values.iter().map(|(_, g)| dot(g, g).sqrt()).fold(0.0, f64::max);
    let key = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<u64>>();
    let at_c: std::collections::HashSet<Vec<u64>> =
        h.centres.iter().filter(|c| c.2 >= target.c_beta * (1.0 - 1e-6)).map(|c| key(&c.0)).collect();
    // No tolerance: the safety margins are there so that the stored values meet the targets.
    let viol: Vec<usize> = (0..lyap.len()).filter(|&j| lyap[j] < 0.0).collect();
    let below_c = viol.iter().filter(|&&j| !at_c.contains(&key(target.b_pos(j)))).count();
    let n = target.dim;
    let hs = nalgebra::DMatrix::from_row_slice(n, n, &se.hessian_at_attractor);
    let mut eig: Vec<f64> = ((&hs + hs.transpose()) * 0.5).symmetric_eigenvalues().iter().cloned().collect();
    eig.sort_by(f64::total_cmp);
    let worst_margin = margins.iter().cloned().fold(f64::INFINITY, f64::min);
    let top = eig.last().copied().unwrap_or(f64::NAN);
    let hessian_ok = match target.hessian_margin {
        Some(delta) => top <= -delta,
        None => top < 0.0,
    };
    let checks = FitChecks {
        worst_margin,
        lyapunov_violations: viol.len(),
        lyapunov_violations_below_c: below_c,
        worst_lyapunov: lyap.iter().cloned().fold(0.0, f64::min),
        grad_at_attractor: dot(&se.grad_at_attractor, &se.grad_at_attractor).sqrt(),
        max_grad,
        strict_maximum: eig.iter().all(|e| *e < 0.0),
        hessian_eigenvalues: eig,
        hessian_margin: target.hessian_margin,
        curvature_active: trainer.curvature_active,
        virtual_constraints: trainer.virtual_constraints,
        virtual_violations: viol.iter().filter(|&&j| target.bmargin[j] > 0.0).count(),
        sum_alpha_y: trainer.sum_alpha_y,
        sum_alpha: trainer.sum_alpha,
        w_norm2: trainer.w_norm2,
        w_norm2_expected: trainer.w_norm2_expected,
        kkt: trainer.kkt.clone(),
        evaluator: scalar_name(scalar).into(),
        stored_unavailable: None,
        safety: None,
        trainer_f64: None,
    };
    let violated = !(worst_margin >= 0.0) || below_c > 0 || !hessian_ok;
    Ok(StoredCheck { checks, err_a, err_b, violated })
}

/// Fits h of one class and checks it. With `stored = Some(type)` (what [`crate::train`] does,
/// with the type the model is written in), the model is made to meet its constraints as
/// stored in that type, and checked so:
///
/// 1. the QP with the problem's own margins is solved (and polished);
/// 2. the margins are raised by the rounding estimates of that solution ([`SafetyMargins`],
///    `with_margins`) and the QP solved again (`resolve`: usually just the polish's linear
///    system with the new right-hand side);
/// 3. h is rounded to the stored type and evaluated by the asvm-core evaluator at every training
///    point and at x* ([`crate::model_io::stored_eval`]); these are the checks. If a margin is
///    below 1, a Lyapunov value below its target at a β below C, or the Hessian above −δ, the
///    QP is solved once more with κ ×4 and at least twice each measured rounding error as margin.
///
/// The trainer's f64 checks of the last solve are kept in [`FitChecks::trainer_f64`]. A class
/// too large for the evaluator's capacity (no file can hold it) keeps the margins of step 2 and
/// the trainer's checks, with the reason in [`FitChecks::stored_unavailable`].
pub fn fit_class_stored(
    p: &ClassProblem,
    label: &str,
    o: &ClassFitOptions,
    stored: Option<ScalarKind>,
    progress: &(dyn Fn(String) + Sync),
) -> Result<ClassFit> {
    let t0 = Instant::now();
    let mut cur = solve_and_polish(p, label, o, progress)?;
    let mut q = p.clone();
    let mut total = (cur.rounds, cur.iterations, cur.solver_seconds);
    let mut h = h_from_solution(&q, &cur.sol, cur.threshold(o));
    let mut checks = check_fit(&q, &cur.sol, &h);
    if let Some(scalar) = stored {
        let eps = scalar_epsilon(scalar);
        let mut kappa = ROUNDING_KAPPA;
        let mut floor: Option<(Vec<f64>, Vec<f64>)> = None;
        let mut solves = 0;
        loop {
            o.check_cancel()?;
            q = with_margins(p, &h, eps, kappa, floor.as_ref().map(|(a, b)| (a.as_slice(), b.as_slice())));
            let (add_a, add_b) =
                (q.amargin - p.amargin, q.bmargin.iter().zip(&p.bmargin).map(|(a, b)| a - b).fold(0.0, f64::max));
            let lyap_scale = {
                let (_, lyap, _) = kkt_values(p, &h);
                (0..p.n_beta()).map(|j| (lyap[j] + p.bmargin[j]).abs()).fold((2.0 * p.precision).sqrt(), f64::max)
            };
            for (what, error, scale) in [("h", add_a, 1.0), ("v̂ᵀ∇h", add_b, lyap_scale)] {
                if error > UNSTORABLE_FRACTION * scale {
                    return Err(TrainError::Unstorable {
                        class: label.into(),
                        scalar: scalar_name(scalar).into(),
                        what: what.into(),
                        error,
                        scale,
                        fraction: 100.0 * error / scale,
                    });
                }
            }
            if floor.is_none() && add_a <= NEGLIGIBLE_MARGIN && add_b <= NEGLIGIBLE_MARGIN * lyap_scale {
                // Margins below the KKT certificate's tolerance (f64): the re-solve is skipped and
                // the stored checks below judge the model as it is.
                progress(format!("safety margins {add_a:.1e} (α), {add_b:.1e} (β): below the solver's tolerance"));
                q = p.clone();
            } else {
                cur = resolve(&q, &cur, label, o, progress)?;
                solves += 1;
            }
            total = (total.0 + cur.rounds, total.1 + cur.iterations, total.2 + cur.solver_seconds);
            h = h_from_solution(&q, &cur.sol, cur.threshold(o));
            let trainer = check_fit(&q, &cur.sol, &h);
            let safety = |violated: bool| SafetyMargins {
                scalar: scalar_name(scalar).into(),
                epsilon: eps,
                kappa,
                alpha_margin: q.amargin,
                beta_margin_max: q.bmargin.iter().zip(&p.bmargin).map(|(a, b)| a - b).fold(0.0, f64::max),
                hessian_margin: q.hessian_margin,
                solves,
                violated,
            };
            match stored_checks(p, label, &h, &trainer, scalar) {
                Ok(sc) if sc.violated && solves < 2 => {
                    progress("the stored model still violates a constraint: larger safety margins".into());
                    kappa *= 4.0;
                    floor =
                        Some((sc.err_a.iter().map(|e| 2.0 * e).collect(), sc.err_b.iter().map(|e| 2.0 * e).collect()));
                }
                Ok(sc) => {
                    checks = sc.checks;
                    checks.safety = Some(safety(sc.violated));
                    checks.trainer_f64 = Some(Box::new(trainer));
                    break;
                }
                Err(e) => {
                    checks = trainer.clone();
                    checks.stored_unavailable = Some(e.to_string());
                    checks.safety = Some(safety(false));
                    checks.trainer_f64 = Some(Box::new(trainer));
                    break;
                }
            }
        }
    }
    let support = cur.support(&q, o);
    let alpha_svs = h.centres.iter().filter(|c| c.1 != 0.0).count();
    let beta_svs = h.centres.iter().filter(|c| c.2 > 0.0).count();
    let beta_at_c = h.centres.iter().filter(|c| c.2 >= p.c_beta * (1.0 - 1e-6)).count();
    let stats = SolveStats {
        alpha_candidates: p.n_alpha(),
        beta_candidates: p.n_beta(),
        alpha_svs,
        beta_svs,
        beta_at_c,
        objective: cur.sol.objective,
        seconds: t0.elapsed().as_secs_f64(),
        solver_seconds: total.2,
        rounds: total.0,
        variables: cur.sol.n,
        polished: cur.polished,
        iterations: total.1,
    };
    Ok(ClassFit { h, stats, checks, support })
}

/// The checks of a fit (see [`FitChecks`]): of `h`, the model made from the solution `sol` of
/// `p`'s QP (the KKT certificate needs both).
pub fn check_fit(p: &ClassProblem, sol: &QpSolution, h: &HFunction) -> FitChecks {
    let (margins, lyap, max_grad) = kkt_values(p, h);
    let kkt = crate::kkt::certificate_from(p, sol, h, &margins, &lyap, max_grad);
    let worst_margin = margins.iter().cloned().fold(f64::INFINITY, f64::min);
    let scale = max_grad.max(1e-300);
    let at_c = |j: usize| h.centres.iter().any(|c| c.2 >= p.c_beta * (1.0 - 1e-6) && c.0.as_slice() == p.b_pos(j));
    // A violation is a value below −1e-9 relative to max‖∇h‖: rounding, not the optimum, is below.
    let viol: Vec<usize> = (0..lyap.len()).filter(|&j| lyap[j] < -1e-9 * scale).collect();
    let below_c = viol.iter().filter(|&&j| !at_c(j)).count();
    let virtual_constraints = p.bmargin.iter().filter(|m| **m > 0.0).count();
    let virtual_violations = viol.iter().filter(|&&j| p.bmargin[j] > 0.0).count();
    let worst_lyapunov = lyap.iter().cloned().fold(0.0, f64::min);
    let (_, g_star) = h.value_grad(&p.attractor);
    let grad_at_attractor = dot(&g_star, &g_star).sqrt();
    let n = p.dim;
    let hs = nalgebra::DMatrix::from_row_slice(n, n, &h.hessian(&p.attractor));
    let sym = (&hs + hs.transpose()) * 0.5;
    let mut eig: Vec<f64> = sym.symmetric_eigenvalues().iter().cloned().collect();
    eig.sort_by(f64::total_cmp);
    let sum_alpha_y: f64 = h.centres.iter().map(|c| c.1).sum();
    let sum_alpha: f64 = h.centres.iter().map(|c| c.1.abs()).sum();
    // At the optimum, by complementarity: ‖w‖² = a·Σα + Σ_{0<β<C} βμ + C Σ_{β=C} v̂ᵀ∇h + δ tr Z
    // (a the α margin, 1 but for the safety margin).
    let w2 = w_norm2(h);
    let mut expected = p.amargin * sum_alpha;
    for (x, _, b, v) in &h.centres {
        if *b > 0.0 {
            let (_, g) = h.value_grad(x);
            if *b >= p.c_beta * (1.0 - 1e-6) {
                expected += p.c_beta * dot(v, &g);
            } else {
                let mu = (0..p.n_beta())
                    .find(|&j| p.b_pos(j) == x.as_slice() && p.b_dir(j) == v.as_slice())
                    .map_or(0.0, |j| p.bmargin[j]);
                expected += b * mu;
            }
        }
    }
    let tr: f64 = (0..n).map(|i| h.curvature[i * n + i]).sum();
    expected += p.hessian_margin.unwrap_or(0.0) * tr;
    FitChecks {
        worst_margin,
        lyapunov_violations: viol.len(),
        lyapunov_violations_below_c: below_c,
        worst_lyapunov,
        grad_at_attractor,
        max_grad,
        strict_maximum: eig.iter().all(|e| *e < 0.0),
        hessian_eigenvalues: eig,
        hessian_margin: p.hessian_margin,
        curvature_active: h.has_curvature(),
        virtual_constraints,
        virtual_violations,
        sum_alpha_y,
        sum_alpha,
        w_norm2: w2,
        w_norm2_expected: expected,
        kkt,
        evaluator: "trainer-f64".into(),
        stored_unavailable: None,
        safety: None,
        trainer_f64: None,
    }
}
