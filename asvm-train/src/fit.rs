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

use crate::error::{Result, TrainError};
use crate::hfun::HFunction;
use crate::problem::ClassProblem;
use crate::qp::{entry, solve_subset, svec, Entries, QpSettings, QpSolution, Var};

/// How the dual QP is solved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SolverKind {
    /// The whole QP in one clarabel solve.
    Full,
    /// The working-set method.
    WorkingSet,
    /// Full up to [`FULL_LIMIT`] variables, working set beyond (the dense full solve costs O(n³) per interior-point iteration; the working set stays near the support-vector count).
    Auto,
}

impl SolverKind {
    /// Parses `full`, `working-set` or `auto` (the `--solver` values).
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "full" => Ok(SolverKind::Full),
            "working-set" => Ok(SolverKind::WorkingSet),
            "auto" => Ok(SolverKind::Auto),
            _ => Err(TrainError::Parameter(format!("--solver '{s}': expected full, working-set or auto"))),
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
            initial: 600,
            chunk: 600,
            kkt_tol: 1e-8,
            max_rounds: 60,
            sv_threshold: 1e-8,
            hessian_margin: Some(DEFAULT_HESSIAN_MARGIN),
            warm_start: None,
            cancel: None,
        }
    }
}

/// What the checks after a fit found.
#[derive(Debug, Clone, serde::Serialize)]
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
}

/// Statistics of the solve.
#[derive(Debug, Clone, serde::Serialize)]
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
    /// Seconds in clarabel.
    pub solver_seconds: f64,
    /// Working-set rounds (1 for a full solve).
    pub rounds: usize,
    /// Variables of the last QP solved.
    pub variables: usize,
    /// Whether the active-set polish was accepted.
    pub polished: bool,
    /// Interior-point iterations, summed over rounds.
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
            p.ay[i] - h.value_grad_no_bias(p.a_pos(i), &mut g)
        })
        .collect();
    h.bias = if free.is_empty() { 0.0 } else { free.iter().sum::<f64>() / free.len() as f64 };
    h
}

/// Margins y_i h(x_i) − 1 of every α candidate and Lyapunov slacks v̂_jᵀ∇h(x_j) − μ_j of every β
/// candidate, plus max ‖∇h‖ over both.
fn kkt_values(p: &ClassProblem, h: &HFunction) -> (Vec<f64>, Vec<f64>, f64) {
    let margins: Vec<(f64, f64)> = (0..p.n_alpha())
        .into_par_iter()
        .map(|i| {
            let (v, g) = h.value_grad(p.a_pos(i));
            (p.ay[i] * v - 1.0, dot(&g, &g).sqrt())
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
        SolverKind::Auto => total <= FULL_LIMIT,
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

/// Polishes an interior-point optimum: with the active set it identifies (α support vectors,
/// free β, β at C) fixed, the KKT conditions are a linear system — margins exactly 1, Lyapunov
/// quantities exactly 0 at free β, ∇h(x*) = 0, Σαy = 0 — solved here by SVD (minimum norm, as Q
/// is often singular). The polished point is kept only if it stays feasible (α > 0, 0 < β < C)
/// and satisfies the KKT conditions of every other variable on the whole data set; otherwise
/// the solver's own point is returned unchanged.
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
        if ok && hessian_holds(p, &out) {
            return (out, true);
        }
    }
    (sol.clone(), false)
}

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
                rhs[r] += 1.0;
                m[(r, n - 1)] = p.ay[i];
                m[(n - 1, r)] = p.ay[i];
            }
            Var::B(j) => rhs[r] += p.bmargin[j],
            _ => {}
        }
    }
    let sv = m.svd(true, true).solve(&rhs, 1e-13).ok()?;
    let mut out = sol.clone();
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
    0.5 * w2 - sol.alpha.iter().sum::<f64>() - margins - p.hessian_margin.unwrap_or(0.0) * tr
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

/// Fits h of one class and checks it.
pub fn fit_class(
    p: &ClassProblem,
    label: &str,
    o: &ClassFitOptions,
    progress: &(dyn Fn(String) + Sync),
) -> Result<ClassFit> {
    let t0 = Instant::now();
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
    let threshold = if polished { 0.0 } else { o.sv_threshold };
    let h = h_from_solution(p, &sol, threshold);
    let checks = check_fit(p, &h);
    let amax = sol.alpha.iter().cloned().fold(0.0, f64::max);
    let support = (
        (0..p.n_alpha()).filter(|&i| sol.alpha[i] > threshold * amax.max(1e-300)).collect(),
        (0..p.n_beta()).filter(|&j| sol.beta[j] > threshold * p.c_beta).collect(),
    );
    let alpha_svs = h.centres.iter().filter(|c| c.1 != 0.0).count();
    let beta_svs = h.centres.iter().filter(|c| c.2 > 0.0).count();
    let beta_at_c = h.centres.iter().filter(|c| c.2 >= p.c_beta * (1.0 - 1e-6)).count();
    let stats = SolveStats {
        alpha_candidates: p.n_alpha(),
        beta_candidates: p.n_beta(),
        alpha_svs,
        beta_svs,
        beta_at_c,
        objective: sol.objective,
        seconds: t0.elapsed().as_secs_f64(),
        solver_seconds,
        rounds,
        variables: sol.n,
        polished,
        iterations,
    };
    Ok(ClassFit { h, stats, checks, support })
}

/// The checks of a fit (see [`FitChecks`]).
pub fn check_fit(p: &ClassProblem, h: &HFunction) -> FitChecks {
    let (margins, lyap, max_grad) = kkt_values(p, h);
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
    // At the optimum, by complementarity: ‖w‖² = Σα + Σ_{0<β<C} βμ + C Σ_{β=C} v̂ᵀ∇h + δ tr Z.
    let w2 = w_norm2(h);
    let mut expected = sum_alpha;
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
    }
}
