//! The exact finish after SMO: a primal active-set Newton method on one class's dual.
//!
//! SMO finds the support set of a dense problem quickly but its tail is slow (first-order steps on
//! a kernel matrix of numerical rank far below n). From its point this method takes the free
//! variables F (α > 0, 0 < β < C), holds the others at their bounds, and steps to the minimiser
//! of the dual on F with Σ yα = 0 (γ eliminated as in [`crate::smo`], Z held):
//!
//! - the step solves the Jacobi-scaled Q̃_FF + εI by a dense Cholesky factorisation (faer);
//!   ε (1e-11, raised ×100 if the factorisation fails) only damps directions of zero curvature,
//!   and the step length is the exact minimiser along the step with the unregularised Q̃, so a
//!   flat direction runs to its bound;
//! - a step that would leave the box stops at the first bound, and the variables it reaches are
//!   fixed there;
//! - at the minimiser on F, the gradient over every variable is computed, and the fixed variables
//!   whose multiplier has the wrong sign (a KKT violation above the tolerance, in the units of
//!   [`crate::smo::SmoSettings::tol`]) are released into F, the worst first;
//! - with no violation left, Z takes its exact value for the α and β found, and the method
//!   repeats until Z no longer moves.
//!
//! In exact arithmetic each step lowers the objective or shrinks F, so the method ends, with the
//! KKT conditions holding on the whole problem at `tol`. On dense data with thousands of nearly
//! active constraints it can release and fix the same ones many times, so it also gives up
//! (unconverged) when `STALL_CHECKS` checks have not halved its residual, when F outgrows
//! [`NewtonSettings::max_free`], or at the step or time limit; the caller then falls back to
//! clarabel's working set.

use std::time::Instant;

use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use rayon::prelude::*;

use crate::error::Result;
use crate::fit::h_from_solution;
use crate::kkt::{certificate, KKT_CERT_TOL};
use crate::problem::ClassProblem;
use crate::qp::{svec, QpSolution};
use crate::smo::{assemble, project_psd, z_exact, Cache, Data};

/// Settings, with their defaults.
#[derive(Debug, Clone)]
pub struct NewtonSettings {
    /// KKT tolerance, relative as [`crate::smo::SmoSettings::tol`] (default 1e-9).
    pub tol: f64,
    /// A second pass from the point found, at this tolerance, kept if it converges (default
    /// 1e-11; it gives up after 50 checks without halving its residual).
    pub refine_tol: f64,
    /// The caller's first pass stops at this looser tolerance and tries the exact active-set
    /// polish on its point before this method goes on to [`Self::tol`] (default 1e-7: the active
    /// set is settled long before the multipliers, and near the tolerance the monotone method can
    /// cycle among nearly active constraints).
    pub polish_tol: f64,
    /// Most Newton steps (default 20,000).
    pub max_steps: usize,
    /// Most free variables: the dense factorisation costs |F|³/3 (default 5,000).
    pub max_free: usize,
    /// Wall-time limit in seconds (default 300).
    pub max_seconds: f64,
    /// Memory for cached columns of Q̃, in MB (default 128): the gradient's updates use the
    /// columns of the variables that moved, mostly the free ones, again and again (on the
    /// 28,000-point recorded set a column is 234 KB, and 128 MB hold 547 of them; 256 MB gave no
    /// further gain there).
    pub cache_mb: usize,
    /// The exact finish of the face the method converged on ([`crate::pdas`]), kept if the KKT
    /// certificate of its point is better (default on).
    pub face: Option<crate::pdas::PdasSettings>,
}

impl Default for NewtonSettings {
    fn default() -> Self {
        NewtonSettings {
            tol: 1e-9,
            refine_tol: 1e-11,
            polish_tol: 1e-7,
            max_steps: 20_000,
            max_free: 5000,
            max_seconds: 300.0,
            cache_mb: 128,
            face: Some(crate::pdas::PdasSettings::default()),
        }
    }
}

/// What the method reached.
#[derive(Debug, Clone)]
pub struct NewtonOutcome {
    /// The point (α, β, γ, Z, the dual objective).
    pub sol: QpSolution,
    /// Whether the KKT conditions hold at [`NewtonSettings::tol`] on every variable.
    pub converged: bool,
    /// Newton steps (factorisations).
    pub steps: usize,
    /// Gradient evaluations over the whole problem.
    pub checks: usize,
    /// The largest relative KKT violation at the end.
    pub residual: f64,
    /// Free variables at the end.
    pub free: usize,
}

/// The state of a finish on [`Data`]'s layout (shared with [`crate::pdas`]).
pub(crate) struct Work<'a> {
    pub(crate) d: Data<'a>,
    pub(crate) x: Vec<f64>,
    pub(crate) t: Vec<f64>,
    pub(crate) wt: Vec<f64>,
    /// Free variables, and Q̃ between them (row-major, |F|²).
    pub(crate) f: Vec<usize>,
    pub(crate) k: Vec<f64>,
    /// The gradient at the free variables.
    pub(crate) gf: Vec<f64>,
    /// Q̃x at every variable as of `x_ref`, and updates since it was computed in full.
    red: Vec<f64>,
    x_ref: Vec<f64>,
    updates: usize,
    /// The rounding bound of the gradient at every variable, ε(Σ_l |Q̃_kl x_l| + |(Wt)_k| +
    /// |q_k|), as of the last full product: a multiplier within it of its bound has no measurable
    /// sign.
    pub(crate) noise: Vec<f64>,
    /// Columns of Q̃ (over α and β, as `reduced_column` makes them) of variables that moved.
    cache: Cache,
}

impl<'a> Work<'a> {
    /// The state at `start` (α, β clamped to the box and Σ yα = 0; Z projected on the PSD cone),
    /// with the Z block's quadratic term and its largest eigenvalue.
    pub(crate) fn start(
        p: &'a ClassProblem,
        start: &QpSolution,
        cache_mb: usize,
    ) -> (Self, nalgebra::DMatrix<f64>, f64) {
        let d = Data::new(p);
        let (na, n, nz, dim) = (d.na, d.n, d.nz, p.dim);
        let mut x: Vec<f64> = (0..n)
            .map(|k| {
                if k < na {
                    start.alpha.get(k).copied().unwrap_or(0.0).max(0.0)
                } else {
                    start.beta.get(k - na).copied().unwrap_or(0.0).clamp(0.0, p.c_beta)
                }
            })
            .collect();
        balance(p, &mut x);
        let t = if nz > 0 && start.curvature.len() == dim * dim {
            project_psd(dim, &svec(dim, &start.curvature))
        } else {
            vec![0.0; nz]
        };
        let a_zz = nalgebra::DMatrix::from_fn(nz, nz, |m, l| d.e.zz(m, l));
        let lip = if nz > 0 { a_zz.symmetric_eigenvalues().max().max(1e-300) } else { 1.0 };
        let mut w = Work {
            d,
            x,
            t: vec![],
            wt: vec![0.0; n],
            f: vec![],
            k: vec![],
            gf: vec![],
            red: vec![],
            x_ref: vec![],
            updates: 0,
            noise: vec![],
            cache: Cache::new(cache_mb, n),
        };
        w.set_t(t);
        (w, a_zz, lip)
    }

    /// The QP's solution at the current point.
    pub(crate) fn solution(
        &self,
        p: &ClassProblem,
        a_zz: &nalgebra::DMatrix<f64>,
        steps: usize,
        seconds: f64,
    ) -> QpSolution {
        let (_, full, _) = self.products();
        let mut sv = vec![0.0; p.dim];
        for k in 0..self.d.n {
            for (c, u) in self.d.uk(k).iter().enumerate() {
                sv[c] += u * self.x[k];
            }
        }
        let steps = steps.min(u32::MAX as usize) as u32;
        assemble(p, &self.d, &self.x, &sv, &full, &self.wt, &self.t, a_zz, steps, seconds)
    }

    pub(crate) fn ub(&self, k: usize) -> f64 {
        if k < self.d.na {
            f64::INFINITY
        } else {
            self.d.p.c_beta
        }
    }

    pub(crate) fn qt(&self, l: usize, k: usize) -> f64 {
        self.d.reduced(l, k, self.d.full(l, k))
    }

    /// Q̃ x at every variable, Q x (full Q), and Σ_l |Q̃_kl x_l| bounded above (the size of the
    /// terms the product sums).
    fn products(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let d = &self.d;
        let nnz: Vec<(usize, f64)> = (0..d.n).filter(|&k| self.x[k] != 0.0).map(|k| (k, self.x[k])).collect();
        let dim = d.p.dim;
        let (mut s, mut s_abs) = (vec![0.0; dim], vec![0.0; dim]);
        for &(k, v) in &nnz {
            for (c, u) in d.uk(k).iter().enumerate() {
                s[c] += u * v;
                s_abs[c] += (u * v).abs();
            }
        }
        let (full, size): (Vec<f64>, Vec<f64>) = (0..d.n)
            .into_par_iter()
            .with_min_len(256)
            .map(|l| {
                nnz.iter().fold((0.0, 0.0), |(a, b), &(k, v)| {
                    let t = d.full(l, k) * v;
                    (a + t, b + t.abs())
                })
            })
            .unzip();
        let red =
            (0..d.n).map(|l| full[l] - d.uk(l).iter().zip(&s).map(|(a, b)| a * b).sum::<f64>() / d.two_lam).collect();
        let size = (0..d.n)
            .map(|l| size[l] + d.uk(l).iter().zip(&s_abs).map(|(a, b)| a.abs() * b).sum::<f64>() / d.two_lam)
            .collect();
        (red, full, size)
    }

    /// The gradient g = Q̃x + Wt + q at every variable: Q̃x updated by the columns of the
    /// variables that changed since the last call (a few hundred where x has thousands of
    /// nonzeros at C), and in full every 20 calls against the drift of rounding.
    pub(crate) fn gradient(&mut self) -> Vec<f64> {
        let n = self.d.n;
        if self.red.len() != n || self.updates >= 20 {
            let (red, _, size) = self.products();
            self.red = red;
            self.noise = (0..n).map(|k| f64::EPSILON * (size[k] + self.wt[k].abs() + self.d.q[k].abs())).collect();
            self.updates = 0;
        } else {
            let changed: Vec<(usize, f64)> =
                (0..n).filter(|&k| self.x[k] != self.x_ref[k]).map(|k| (k, self.x[k] - self.x_ref[k])).collect();
            if !changed.is_empty() {
                // The columns of Q̃ of the variables that moved, cached.
                let d = &self.d;
                let cols: Vec<std::sync::Arc<Vec<f64>>> =
                    changed.iter().map(|&(k, _)| self.cache.get(k, || reduced_column(d, k))).collect();
                let cols: Vec<(&[f64], f64)> =
                    cols.iter().zip(&changed).map(|(c, &(_, v))| (c.as_slice(), v)).collect();
                self.red.par_chunks_mut(1024).enumerate().for_each(|(b, chunk)| {
                    let l0 = b * 1024;
                    let mut acc = vec![0.0; chunk.len()];
                    for (col, v) in &cols {
                        acc.iter_mut().zip(&col[l0..l0 + chunk.len()]).for_each(|(a, q)| *a += q * v);
                    }
                    chunk.iter_mut().zip(&acc).for_each(|(r, a)| *r += a);
                });
            }
            self.updates += 1;
        }
        self.x_ref.clone_from(&self.x);
        (0..n).map(|k| self.red[k] + self.wt[k] + self.d.q[k]).collect()
    }

    pub(crate) fn set_t(&mut self, t: Vec<f64>) {
        let nz = self.d.nz;
        for k in 0..self.d.n {
            self.wt[k] = (0..nz).map(|m| self.d.w[k * nz + m] * t[m]).sum();
        }
        self.t = t;
    }

    /// F becomes `keep` (positions in the old F) followed by `add` (variables).
    pub(crate) fn reshape(&mut self, keep: &[usize], add: &[usize]) {
        let m0 = self.f.len();
        let newf: Vec<usize> = keep.iter().map(|&i| self.f[i]).chain(add.iter().copied()).collect();
        let m = newf.len();
        let old = std::mem::take(&mut self.k);
        let fresh: Vec<Vec<f64>> =
            add.par_iter().map(|&a| newf.iter().map(|&l| self.qt(l, a)).collect::<Vec<f64>>()).collect();
        let mut k = vec![0.0; m * m];
        for (r, &i) in keep.iter().enumerate() {
            for (c, &j) in keep.iter().enumerate() {
                k[r * m + c] = old[i * m0 + j];
            }
        }
        for (c, col) in fresh.iter().enumerate() {
            let cc = keep.len() + c;
            for (r, v) in col.iter().enumerate() {
                k[r * m + cc] = *v;
                k[cc * m + r] = *v;
            }
        }
        self.k = k;
        self.f = newf;
    }
}

/// Column k of Q̃ over every variable (Q̃_lk as [`Work::qt`] computes it).
fn reduced_column(d: &Data, k: usize) -> Vec<f64> {
    let mut c = d.column(k);
    c.iter_mut().enumerate().for_each(|(l, v)| *v = d.reduced(l, k, *v));
    c
}

/// Counters and limits shared by the phases.
struct Run<'a> {
    s: &'a NewtonSettings,
    t0: Instant,
    steps: usize,
    checks: usize,
    residual: f64,
    last_report: Instant,
    cancel: &'a dyn Fn() -> Result<()>,
    progress: &'a (dyn Fn(String) + Sync),
}

impl Run<'_> {
    /// Whether a limit is reached; reports progress every 2 s.
    fn over(&mut self, free: usize) -> Result<bool> {
        (self.cancel)()?;
        if self.last_report.elapsed().as_secs_f64() > 2.0 {
            self.last_report = Instant::now();
            (self.progress)(format!(
                "Newton step {}: {free} free, KKT violation {:.2e}, {:.1} s",
                self.steps,
                self.residual,
                self.t0.elapsed().as_secs_f64()
            ));
        }
        Ok(self.steps >= self.s.max_steps
            || self.t0.elapsed().as_secs_f64() > self.s.max_seconds
            || free > self.s.max_free)
    }
}

/// The bias (the multiplier of Σ yα = 0): from the free α, else the middle of what the α at 0
/// allow.
pub(crate) fn bias(p: &ClassProblem, g: &[f64], free_alpha: &[usize]) -> f64 {
    if !free_alpha.is_empty() {
        return free_alpha.iter().map(|&k| -g[k] * p.ay[k]).sum::<f64>() / free_alpha.len() as f64;
    }
    let na = p.n_alpha();
    let lo = (0..na).filter(|&k| p.ay[k] > 0.0).map(|k| -g[k]).fold(f64::NEG_INFINITY, f64::max);
    let hi = (0..na).filter(|&k| p.ay[k] < 0.0).map(|k| g[k]).fold(f64::INFINITY, f64::min);
    match (lo.is_finite(), hi.is_finite()) {
        (true, true) => 0.5 * (lo + hi),
        (true, false) => lo,
        (false, true) => hi,
        _ => 0.0,
    }
}

/// The Jacobi-scaled Cholesky factor of an m × m block (row-major) + εI, kept to solve for
/// several right-hand sides.
pub(crate) struct DenseFactor {
    llt: faer::linalg::solvers::Llt<f64>,
    sc: Vec<f64>,
}

impl DenseFactor {
    /// Factorises the Jacobi-scaled `k` + εI; `None` if no ε up to 1e-3 makes it positive
    /// definite.
    pub(crate) fn new(k: &[f64], m: usize) -> Option<Self> {
        let sc: Vec<f64> = (0..m).map(|i| 1.0 / k[i * m + i].max(1e-300).sqrt()).collect();
        let mut eps = 1e-11;
        let llt = loop {
            let a = Mat::<f64>::from_fn(m, m, |i, j| k[i * m + j] * sc[i] * sc[j] + if i == j { eps } else { 0.0 });
            match a.llt(Side::Lower) {
                Ok(l) => break l,
                Err(_) if eps < 1e-3 => eps *= 100.0,
                Err(_) => return None,
            }
        };
        Some(DenseFactor { llt, sc })
    }

    /// The solutions for the columns of `rhs` (m-vectors).
    pub(crate) fn solve(&self, rhs: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let (m, sc) = (self.sc.len(), &self.sc);
        let mut b = Mat::<f64>::from_fn(m, rhs.len(), |i, c| rhs[c][i] * sc[i]);
        self.llt.solve_in_place(b.as_mut());
        (0..rhs.len()).map(|c| (0..m).map(|i| b[(i, c)] * sc[i]).collect()).collect()
    }
}

/// Factorises the Jacobi-scaled `k` (m × m, row-major) + εI and solves for the columns of `rhs`
/// (m × c, column-major vectors); `None` if no ε up to 1e-3 makes it positive definite.
pub(crate) fn solve_dense(k: &[f64], m: usize, rhs: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    DenseFactor::new(k, m).map(|f| f.solve(rhs))
}

/// The monotone method gives up when this many checks have not halved its best residual (it is
/// then cycling among nearly active constraints; the caller falls back).
const STALL_CHECKS: usize = 300;

/// At a check, every violator is released into F, up to this many free variables in all (each
/// step factorises F).
const RELEASE_CAP: usize = 2000;

/// Σ yα = 0 exactly: scales the larger side down.
pub(crate) fn balance(p: &ClassProblem, x: &mut [f64]) {
    let na = p.n_alpha();
    let (pos, neg) = (0..na).fold((0.0, 0.0), |(a, b), k| if p.ay[k] > 0.0 { (a + x[k], b) } else { (a, b + x[k]) });
    if pos != neg && pos.max(neg) > 0.0 {
        let (big, ratio) = if pos > neg { (1.0, neg / pos) } else { (-1.0, pos / neg) };
        (0..na).filter(|&k| p.ay[k] == big).for_each(|k| x[k] *= ratio);
    }
}

/// The monotone active-set method with Z held, from a point in the box; true when the KKT
/// conditions hold at the tolerance.
fn monotone(p: &ClassProblem, w: &mut Work, run: &mut Run, tol: f64) -> Result<bool> {
    let (na, n) = (w.d.na, w.d.n);
    let stall = if tol < run.s.tol { STALL_CHECKS / 6 } else { STALL_CHECKS };
    let unit_b = w.d.two_lam.sqrt();
    let init: Vec<usize> = (0..n).filter(|&k| w.x[k] > 0.0 && w.x[k] < w.ub(k)).collect();
    w.f.clear();
    w.k.clear();
    w.reshape(&[], &init);
    let mut need_check = true;
    let mut refines = 0;
    // Stagnation: the best residual and the check that last halved it.
    let (mut best, mut best_at) = (f64::INFINITY, 0usize);
    loop {
        if run.over(w.f.len())? {
            return Ok(false);
        }
        if need_check {
            need_check = false;
            run.checks += 1;
            let g = w.gradient();
            let mut in_f = vec![false; n];
            w.f.iter().for_each(|&k| in_f[k] = true);
            let free_a: Vec<usize> = w.f.iter().copied().filter(|&k| k < na).collect();
            let mu = bias(p, &g, &free_a);
            let a_scale = (0..na).map(|k| (g[k] - w.d.q[k]).abs()).fold(1.0, f64::max);
            let b_scale = (na..n).map(|k| (g[k] - w.d.q[k]).abs()).fold(unit_b, f64::max);
            let viol = |k: usize| -> f64 {
                let (v, free) = (w.x[k], in_f[k]);
                if k < na {
                    let r = g[k] + mu * p.ay[k];
                    (if free { r.abs() } else { (-r).max(0.0) }) / a_scale
                } else {
                    let r = g[k];
                    (if free {
                        r.abs()
                    } else if v <= 0.0 {
                        (-r).max(0.0)
                    } else {
                        r.max(0.0)
                    }) / b_scale
                }
            };
            let free_res = w.f.iter().map(|&k| viol(k)).fold(0.0, f64::max);
            let mut fixed: Vec<(f64, usize)> =
                (0..n).filter(|&k| !in_f[k]).map(|k| (viol(k), k)).filter(|(v, _)| *v > tol).collect();
            let fixed_res = fixed.iter().map(|v| v.0).fold(0.0, f64::max);
            run.residual = free_res.max(fixed_res);
            w.gf = w.f.iter().map(|&k| g[k]).collect();
            if run.residual <= tol {
                // Blocked steps snap variables onto their bounds, which moves Σ yα by rounding.
                balance(p, &mut w.x);
                return Ok(true);
            }
            if run.residual < 0.5 * best {
                (best, best_at) = (run.residual, run.checks);
            } else if run.checks - best_at > stall {
                return Ok(false);
            }
            if free_res > tol && free_res >= 0.1 * fixed_res && refines < 3 {
                // Not yet at the minimiser on F (the damped step, rounding): step again.
                refines += 1;
            } else {
                refines = 0;
                fixed.sort_by(|a, b| b.0.total_cmp(&a.0));
                let take = fixed.len().min(RELEASE_CAP.saturating_sub(w.f.len()).max(1));
                let add: Vec<usize> = fixed[..take].iter().map(|v| v.1).collect();
                let keep: Vec<usize> = (0..w.f.len()).collect();
                w.reshape(&keep, &add);
                w.gf.extend(add.iter().map(|&k| g[k]));
            }
        }
        let m = w.f.len();
        if m == 0 {
            need_check = true;
            continue;
        }
        // The Newton step on F with Σ yα = 0.
        let a_f: Vec<f64> = w.f.iter().map(|&k| if k < na { p.ay[k] } else { 0.0 }).collect();
        let rhs1: Vec<f64> = w.gf.iter().map(|v| -v).collect();
        let Some(sol) = solve_dense(&w.k, m, &[rhs1, a_f.clone()]) else { return Ok(false) };
        let aw1: f64 = a_f.iter().zip(&sol[0]).map(|(a, b)| a * b).sum();
        let aw2: f64 = a_f.iter().zip(&sol[1]).map(|(a, b)| a * b).sum();
        let mu = if aw2.abs() > 0.0 { aw1 / aw2 } else { 0.0 };
        let dir: Vec<f64> = (0..m).map(|i| sol[0][i] - mu * sol[1][i]).collect();
        let kd: Vec<f64> =
            (0..m).into_par_iter().map(|i| (0..m).map(|j| w.k[i * m + j] * dir[j]).sum::<f64>()).collect();
        let curv: f64 = dir.iter().zip(&kd).map(|(a, b)| a * b).sum();
        let slope: f64 = dir.iter().zip(&w.gf).map(|(a, b)| a * b).sum();
        run.steps += 1;
        if !(slope < 0.0) {
            need_check = true;
            continue;
        }
        let tau_star = if curv > 0.0 { -slope / curv } else { f64::INFINITY };
        let ratio = |w: &Work, i: usize| {
            let k = w.f[i];
            if dir[i] > 0.0 {
                (w.ub(k) - w.x[k]) / dir[i]
            } else if dir[i] < 0.0 {
                w.x[k] / -dir[i]
            } else {
                f64::INFINITY
            }
        };
        let (i_block, tau_b) =
            (0..m).map(|i| (i, ratio(w, i))).min_by(|a, b| a.1.total_cmp(&b.1)).expect("F is not empty");
        let tau = tau_star.min(tau_b);
        if !tau.is_finite() {
            return Ok(false);
        }
        for i in 0..m {
            let k = w.f[i];
            w.x[k] += tau * dir[i];
            w.gf[i] += tau * kd[i];
        }
        if tau_b <= tau_star {
            // Fix what reached a bound (the one that blocked, and any within rounding of one).
            let mut keep = vec![];
            for i in 0..m {
                let k = w.f[i];
                let ub = w.ub(k);
                let slack = 1e-12 * (tau * dir[i]).abs();
                if i == i_block || (dir[i] < 0.0 && w.x[k] <= slack) || (dir[i] > 0.0 && w.x[k] >= ub - slack) {
                    w.x[k] = if dir[i] > 0.0 { ub } else { 0.0 };
                } else {
                    keep.push(i);
                }
            }
            let gf: Vec<f64> = keep.iter().map(|&i| w.gf[i]).collect();
            w.reshape(&keep, &[]);
            w.gf = gf;
        } else {
            need_check = true;
        }
    }
}

/// Runs the method from `start` (α, β, Z). `cancel` is polled between steps.
pub fn finish(
    p: &ClassProblem,
    start: &QpSolution,
    s: &NewtonSettings,
    cancel: &dyn Fn() -> Result<()>,
    progress: &(dyn Fn(String) + Sync),
) -> Result<NewtonOutcome> {
    let t0 = Instant::now();
    let (mut w, a_zz, lip) = Work::start(p, start, s.cache_mb);
    let nz = w.d.nz;
    let mut run =
        Run { s, t0, steps: 0, checks: 0, residual: f64::INFINITY, last_report: Instant::now(), cancel, progress };
    let converged = loop {
        let ok = monotone(p, &mut w, &mut run, s.tol)?;
        if ok && s.refine_tol < s.tol {
            // Then as close to exact as the problem's degeneracy allows: at large C the duality
            // gap weighs every Lyapunov value below its margin by C.
            let keep = (w.x.clone(), run.residual);
            if !monotone(p, &mut w, &mut run, s.refine_tol)? {
                w.x = keep.0;
                w.red.clear();
                run.residual = keep.1;
            }
        }
        if !ok {
            break false;
        }
        if nz == 0 {
            break true;
        }
        // Z's exact value for the α and β found; again until it no longer moves.
        let t = z_exact(&w.d, &w.x, &w.t, &a_zz, lip);
        let change = t.iter().zip(&w.t).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let size = t.iter().map(|v| v.abs()).fold(0.0, f64::max);
        w.set_t(t);
        if !(change > s.tol * size.max(1e-300)) {
            break true;
        }
    };
    let mut sol = w.solution(p, &a_zz, run.steps, t0.elapsed().as_secs_f64());
    let mut residual = run.residual;
    if let (true, Some(face)) = (converged, &s.face) {
        let k0 = certificate(p, &sol, &h_from_solution(p, &sol, 0.0));
        if k0.gap_floor_relative > KKT_CERT_TOL {
            // Rounding alone allows a larger gap than the certificate's: no face certifies, and
            // the finish would only chase rounding (docs/solver.md).
            progress(format!(
                "exact finish of the face skipped: the duality gap's rounding floor {:.1e} is above {KKT_CERT_TOL:.0e}",
                k0.gap_floor_relative
            ));
        } else {
            let rep = crate::pdas::refine(p, &mut w, face, (&a_zz, lip), s.tol, cancel)?;
            let what =
                format!("exact finish of the face: {} predictions, {} bounds changed", rep.iterations, rep.changes);
            if rep.converged {
                let exact = w.solution(p, &a_zz, run.steps + rep.iterations, 0.0);
                let k1 = certificate(p, &exact, &h_from_solution(p, &exact, 0.0));
                let better = k1.residual_relative <= FACE_RESIDUAL && k1.gap_relative < k0.gap_relative;
                progress(format!(
                    "{what}, {} free; duality gap {:.1e} → {:.1e}, KKT residual {:.1e} → {:.1e}: {}",
                    rep.free,
                    k0.gap_relative,
                    k1.gap_relative,
                    k0.residual_relative,
                    k1.residual_relative,
                    if better { "kept" } else { "not kept" }
                ));
                if better {
                    sol = exact;
                    residual = k1.residual_relative;
                }
            } else {
                progress(format!("{what}: the set did not settle, the Newton point is kept"));
            }
        }
        sol.solve_time = t0.elapsed().as_secs_f64();
    }
    Ok(NewtonOutcome { sol, converged, steps: run.steps, checks: run.checks, residual, free: w.f.len() })
}

/// The largest KKT residual ([`crate::kkt::certificate`]) of a point of [`crate::pdas`] that is
/// kept (as the polish's, `fit::polish_exact`).
const FACE_RESIDUAL: f64 = 1e-8;
