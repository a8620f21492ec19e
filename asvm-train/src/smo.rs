//! A decomposition (SMO-type) solver for the A-SVM dual of one class, made for its shape: α ≥ 0
//! in one equality Σ yα = 0, 0 ≤ β ≤ C outside it, N free γ and, with the Hessian constraint,
//! one small Z ≽ 0 (the QP of [`crate::qp`]).
//!
//! - **γ is eliminated exactly.** Q_γγ = 2λI and Q_γZ = 0, so for any α, β, Z the optimal γ is
//!   −Σ_k u_k z_k / 2λ (u_k = Q_kγ) and the remaining problem has the kernel
//!   Q̃_kl = Q_kl − u_k·u_l / 2λ: a rank-N correction, applied through the running sum
//!   s = Σ u_k z_k and never stored.
//! - **α pairs and single β.** Each iteration takes the better of the best α pair (the
//!   second-order working-set selection of Fan, Chen & Lin 2005, which keeps Σ yα = 0) and the
//!   best single β (a box-clipped Newton step; β is in no equality), by the decrease of the
//!   objective each would give.
//! - **Z is a block.** Every [`SmoSettings::z_every`] iterations, and whenever α and β have
//!   converged, Z is set to the exact minimiser over the PSD cone with α and β fixed (a projected
//!   gradient on N(N+1)/2 variables whose Hessian has condition number ≤ (N+2)/2).
//! - **Columns** of Q are computed on demand and kept in a least-recently-used cache of
//!   [`SmoSettings::cache_mb`].
//!
//! Convergence: the largest KKT violation of the α pairs, m(α) − M(α), and of the β (the
//! projected gradient, v̂ᵀ∇h − μ where it has the wrong sign), each relative to the size of h
//! at the data (see [`SmoSettings::tol`]), below the tolerance, and a Z step that changes Z by less than `tol` relative. A
//! hard-margin problem whose classes overlap has an unbounded dual: α then grows without limit,
//! and the solver says so instead of iterating.

use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;

use crate::error::{Result, TrainError};
use crate::problem::ClassProblem;
use crate::qp::{svec, svec_pairs, unsvec, Entries, QpSolution};

/// Settings, with their defaults.
#[derive(Debug, Clone)]
pub struct SmoSettings {
    /// KKT tolerance: α relative to max(1, max |y h(x) − b|) over the α candidates, β relative
    /// to max(1/σ, max |v̂ᵀ∇h|) over the β candidates. A fit
    /// ([`crate::fit::SolverKind::Smo`]) runs SMO to [`SmoSettings::polish_tol`], then by decades
    /// down to this one, and tries the exact active-set polish after each stage; if none is
    /// exact, clarabel's working-set method finishes from the last point (default 1e-3: on dense,
    /// ill-conditioned data SMO's tail is slow — at 1e-3 its objective can still be 5 % above the
    /// optimum — while its support set is already close to the optimum's).
    pub tol: f64,
    /// The first stage's tolerance (default 1e-2).
    pub polish_tol: f64,
    /// Iteration limit per solve, in iterations per variable (default 50, plus 10,000; also
    /// bounded by [`SmoSettings::max_seconds`]). A problem SMO converges on slowly (classes whose
    /// Lyapunov constraints conflict, with many β at C) is then finished by the working set.
    pub max_iter_per_variable: u64,
    /// Wall-time limit in seconds (default 600): past it the solver stops unconverged and the
    /// working-set method takes over from its point.
    pub max_seconds: f64,
    /// Column cache size in MB (default 256 per class).
    pub cache_mb: usize,
    /// A Z step every this many iterations (default 200).
    pub z_every: u64,
}

impl Default for SmoSettings {
    fn default() -> Self {
        SmoSettings {
            tol: 1e-3,
            polish_tol: 1e-2,
            max_iter_per_variable: 50,
            max_seconds: 600.0,
            cache_mb: 256,
            z_every: 200,
        }
    }
}

/// What a solve reached.
#[derive(Debug, Clone)]
pub struct SmoOutcome {
    /// The point (α, β, γ, Z, the dual objective).
    pub sol: QpSolution,
    /// Iterations (α-pair, β and Z steps).
    pub iterations: u64,
    /// Whether every KKT violation is below the tolerance.
    pub converged: bool,
    /// The α pairs' largest violation m(α) − M(α), relative (see [`SmoSettings::tol`]).
    pub alpha_violation: f64,
    /// The β's largest violation, relative (see [`SmoSettings::tol`]).
    pub beta_violation: f64,
    /// Columns computed (cache misses).
    pub columns: u64,
    /// Seconds.
    pub seconds: f64,
}

/// α beyond this means the dual is unbounded (hard margins that no h meets).
const ALPHA_UNBOUNDED: f64 = 1e13;
/// Floor of a pair's or a variable's curvature (LIBSVM's τ).
const TAU: f64 = 1e-12;

pub(crate) struct Cache {
    cols: HashMap<usize, (Arc<Vec<f64>>, u64)>,
    budget: usize,
    clock: u64,
    misses: u64,
}

impl Cache {
    /// A cache of at most `mb` megabytes of columns of `col_len` numbers (at least 4 columns).
    pub(crate) fn new(mb: usize, col_len: usize) -> Self {
        Cache { cols: HashMap::new(), budget: (mb * 1_000_000 / (col_len * 8).max(1)).max(4), clock: 0, misses: 0 }
    }

    /// Column k, made by `make` if it is not cached (the least recently used one leaves).
    pub(crate) fn get(&mut self, k: usize, make: impl FnOnce() -> Vec<f64>) -> Arc<Vec<f64>> {
        self.clock += 1;
        let clock = self.clock;
        if let Some((c, used)) = self.cols.get_mut(&k) {
            *used = clock;
            return c.clone();
        }
        self.misses += 1;
        if self.cols.len() >= self.budget {
            if let Some(old) = self.cols.iter().min_by_key(|(_, (_, used))| *used).map(|(k, _)| *k) {
                self.cols.remove(&old);
            }
        }
        let c = Arc::new(make());
        self.cols.insert(k, (c.clone(), clock));
        c
    }
}

/// The problem's data in the solver's layout: variable k < na is α_k, k ≥ na is β_{k−na}.
pub(crate) struct Data<'a> {
    pub(crate) p: &'a ClassProblem,
    pub(crate) e: Entries<'a>,
    pub(crate) na: usize,
    pub(crate) n: usize,
    /// u_k = Q_kγ, n × N.
    pub(crate) u: Vec<f64>,
    /// W_k = Q_kt, n × nz.
    pub(crate) w: Vec<f64>,
    /// Q̃_kk.
    pub(crate) diag: Vec<f64>,
    /// The linear term.
    pub(crate) q: Vec<f64>,
    pub(crate) two_lam: f64,
    pub(crate) nz: usize,
}

impl<'a> Data<'a> {
    pub(crate) fn new(p: &'a ClassProblem) -> Self {
        let e = Entries::new(p);
        let (na, nb, dim) = (p.n_alpha(), p.n_beta(), p.dim);
        let n = na + nb;
        let nz = if p.hessian_margin.is_some() { dim * (dim + 1) / 2 } else { 0 };
        let two_lam = 2.0 * p.precision;
        let mut u = vec![0.0; n * dim];
        let mut w = vec![0.0; n * nz];
        let mut diag = vec![0.0; n];
        let mut q = vec![0.0; n];
        for k in 0..n {
            for c in 0..dim {
                u[k * dim + c] = if k < na { e.ag(k, c) } else { e.bg(k - na, c) };
            }
            for m in 0..nz {
                w[k * nz + m] = if k < na { e.az(k, m) } else { e.bz(k - na, m) };
            }
            let full = if k < na { e.aa(k, k) } else { e.bb(k - na, k - na) };
            let uu: f64 = u[k * dim..(k + 1) * dim].iter().map(|v| v * v).sum();
            diag[k] = full - uu / two_lam;
            q[k] = if k < na { -p.amargin } else { -p.bmargin[k - na] };
        }
        Data { p, e, na, n, u, w, diag, q, two_lam, nz }
    }

    /// Q_lk of the full Q over the α and β variables.
    pub(crate) fn full(&self, l: usize, k: usize) -> f64 {
        let (na, e) = (self.na, &self.e);
        match (k < na, l < na) {
            (true, true) => e.aa(l, k),
            (true, false) => e.ab(k, l - na),
            (false, true) => e.ab(l, k - na),
            (false, false) => e.bb(l - na, k - na),
        }
    }

    /// Column k of the full Q over the α and β variables.
    pub(crate) fn column(&self, k: usize) -> Vec<f64> {
        let entry = |l: usize| self.full(l, k);
        if self.n >= 4096 {
            (0..self.n).into_par_iter().with_min_len(1024).map(entry).collect()
        } else {
            (0..self.n).map(entry).collect()
        }
    }

    pub(crate) fn uk(&self, k: usize) -> &[f64] {
        let d = self.p.dim;
        &self.u[k * d..(k + 1) * d]
    }

    /// Q̃_kl from Q_kl.
    pub(crate) fn reduced(&self, k: usize, l: usize, full: f64) -> f64 {
        full - self.uk(k).iter().zip(self.uk(l)).map(|(a, b)| a * b).sum::<f64>() / self.two_lam
    }
}

/// The state: the variables and the parts of the gradient g = Q̃z + Wt + q.
struct State {
    z: Vec<f64>,
    /// Q z over α and β (full Q).
    f: Vec<f64>,
    /// s = Σ u_k z_k.
    s: Vec<f64>,
    /// t = svec Z.
    t: Vec<f64>,
    /// W t.
    wt: Vec<f64>,
}

impl State {
    fn grad(&self, d: &Data, k: usize) -> f64 {
        let us: f64 = d.uk(k).iter().zip(&self.s).map(|(a, b)| a * b).sum();
        self.f[k] - us / d.two_lam + self.wt[k] + d.q[k]
    }

    /// z_k += delta, with Q z updated at the active variables only (`active: None`: at all).
    fn apply(&mut self, d: &Data, k: usize, delta: f64, col: &[f64], active: Option<&[usize]>) {
        self.z[k] += delta;
        match active {
            Some(act) => act.iter().for_each(|&l| self.f[l] += col[l] * delta),
            None => self.f.iter_mut().zip(col).for_each(|(f, c)| *f += c * delta),
        }
        for (s, u) in self.s.iter_mut().zip(d.uk(k)) {
            *s += u * delta;
        }
    }
}

/// The Z block's exact step: t minimising ½tᵀAt + cᵀt over svec of the PSD cone, with α and β
/// fixed. Returns the new t.
fn z_step(d: &Data, st: &State, a: &nalgebra::DMatrix<f64>, lip: f64) -> Vec<f64> {
    z_exact(d, &st.z, &st.t, a, lip)
}

/// The exact Z for the variables `z` (α then β), from `t0`: see [`z_step`].
pub(crate) fn z_exact(d: &Data, z: &[f64], t0: &[f64], a: &nalgebra::DMatrix<f64>, lip: f64) -> Vec<f64> {
    let (nz, dim) = (d.nz, d.p.dim);
    let delta = d.p.hessian_margin.unwrap_or(0.0);
    let pairs = svec_pairs(dim);
    let mut c = vec![0.0; nz];
    for k in 0..d.n {
        if z[k] != 0.0 {
            for m in 0..nz {
                c[m] += d.w[k * nz + m] * z[k];
            }
        }
    }
    for (m, (i, j)) in pairs.iter().enumerate() {
        if i == j {
            c[m] -= delta;
        }
    }
    let mut t = t0.to_vec();
    for _ in 0..2000 {
        let grad: Vec<f64> = (0..nz).map(|m| (0..nz).map(|l| a[(m, l)] * t[l]).sum::<f64>() + c[m]).collect();
        let step: Vec<f64> = t.iter().zip(&grad).map(|(t, g)| t - g / lip).collect();
        let next = project_psd(dim, &step);
        let change: f64 = next.iter().zip(&t).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let size: f64 = next.iter().map(|v| v.abs()).fold(0.0, f64::max);
        t = next;
        if change <= 1e-15 * size.max(1e-300) {
            break;
        }
    }
    t
}

/// The projection of svec t onto svec of the PSD cone (eigenvalues clipped at 0).
pub(crate) fn project_psd(dim: usize, t: &[f64]) -> Vec<f64> {
    let z = nalgebra::DMatrix::from_row_slice(dim, dim, &unsvec(dim, t));
    let eig = z.symmetric_eigen();
    let vals = eig.eigenvalues.map(|v| v.max(0.0));
    let r = &eig.eigenvectors * nalgebra::DMatrix::from_diagonal(&vals) * eig.eigenvectors.transpose();
    let row: Vec<f64> = (0..dim * dim).map(|k| 0.5 * (r[(k / dim, k % dim)] + r[(k % dim, k / dim)])).collect();
    svec(dim, &row)
}

/// Q z from scratch, at every variable.
fn rebuild_qz(st: &mut State, d: &Data, cache: &mut Cache) {
    st.f.iter_mut().for_each(|f| *f = 0.0);
    for k in 0..d.n {
        if st.z[k] != 0.0 {
            let col = cache.get(k, || d.column(k));
            let zk = st.z[k];
            st.f.iter_mut().zip(col.iter()).for_each(|(f, c)| *f += c * zk);
        }
    }
}

/// Solves the class's dual from `start` (α, β, Z row-major) or from 0.
pub fn solve(
    p: &ClassProblem,
    label: &str,
    s: &SmoSettings,
    start: Option<&QpSolution>,
    cancel: &dyn Fn() -> Result<()>,
    progress: &(dyn Fn(String) + Sync),
) -> Result<SmoOutcome> {
    let t0 = Instant::now();
    let d = Data::new(p);
    let (na, n, nz, dim) = (d.na, d.n, d.nz, p.dim);
    let mut cache = Cache::new(s.cache_mb, n);
    let mut st = State { z: vec![0.0; n], f: vec![0.0; n], s: vec![0.0; dim], t: vec![0.0; nz], wt: vec![0.0; n] };
    if let Some(x) = start {
        for k in 0..n {
            let v = if k < na {
                x.alpha.get(k).copied().unwrap_or(0.0).max(0.0)
            } else {
                x.beta.get(k - na).copied().unwrap_or(0.0).clamp(0.0, p.c_beta)
            };
            if v != 0.0 {
                let col = cache.get(k, || d.column(k));
                st.apply(&d, k, v, &col, None);
            }
        }
        // Σ yα = 0 exactly: scale the larger side down.
        let (pos, neg): (f64, f64) =
            (0..na).fold((0.0, 0.0), |(a, b), k| if p.ay[k] > 0.0 { (a + st.z[k], b) } else { (a, b + st.z[k]) });
        if (pos - neg).abs() > 0.0 && pos.max(neg) > 0.0 {
            let (big, ratio) = if pos > neg { (1.0, neg / pos) } else { (-1.0, pos / neg) };
            for k in 0..na {
                if p.ay[k] == big && st.z[k] != 0.0 {
                    let delta = st.z[k] * (ratio - 1.0);
                    let col = cache.get(k, || d.column(k));
                    st.apply(&d, k, delta, &col, None);
                }
            }
        }
        if nz > 0 && x.curvature.len() == dim * dim {
            st.t = project_psd(dim, &svec(dim, &x.curvature));
        }
    }
    // The Z block's quadratic term and its largest eigenvalue.
    let a_zz = nalgebra::DMatrix::from_fn(nz, nz, |m, l| d.e.zz(m, l));
    let lip = if nz > 0 { a_zz.symmetric_eigenvalues().max().max(1e-300) } else { 1.0 };
    let set_t = |st: &mut State, t: Vec<f64>| {
        for k in 0..n {
            st.wt[k] = (0..nz).map(|m| d.w[k * nz + m] * t[m]).sum();
        }
        st.t = t;
    };
    if nz > 0 {
        let t = st.t.clone();
        set_t(&mut st, t);
    }

    let max_iter = 10_000 + s.max_iter_per_variable.saturating_mul(n as u64);
    let unit_b = d.two_lam.sqrt();
    let mut g = vec![0.0; n];
    let mut iter: u64 = 0;
    let (mut viol_a, mut viol_b);
    let mut last_report = Instant::now();
    // Shrinking: the variables at a bound whose gradient holds them there more firmly than the
    // current largest violation leave the active set (LIBSVM's rule); Q z is then kept up to date
    // at the active variables only, and rebuilt for all before convergence is declared.
    let mut act_a: Vec<usize> = (0..na).collect();
    let mut act_b: Vec<usize> = (na..n).collect();
    let mut active: Vec<usize> = (0..n).collect();
    let mut shrunk = false;
    let shrink_every = (n as u64).clamp(100, 1000);
    let converged = loop {
        for &k in &active {
            g[k] = st.grad(&d, k);
        }
        // Violations are relative to the size of h (y h without b at the α, v̂ᵀ∇h at the β) or
        // to its natural unit (1, and 1/σ), whichever is larger.
        let alpha_scale = act_a.iter().map(|&k| (g[k] - d.q[k]).abs()).fold(1.0, f64::max);
        let beta_scale = act_b.iter().map(|&k| (g[k] - d.q[k]).abs()).fold(unit_b, f64::max);
        // The α pair's first index and the violation m(α) − M(α).
        let (mut gmax, mut gmin, mut i_up) = (f64::NEG_INFINITY, f64::INFINITY, usize::MAX);
        for &k in &act_a {
            let (y, a, v) = (p.ay[k], st.z[k], -p.ay[k] * g[k]);
            if (y > 0.0 || a > 0.0) && v > gmax {
                gmax = v;
                i_up = k;
            }
            if (y < 0.0 || a > 0.0) && v < gmin {
                gmin = v;
            }
        }
        viol_a = if i_up == usize::MAX || gmin == f64::INFINITY { 0.0 } else { (gmax - gmin).max(0.0) / alpha_scale };
        // The best β by its (clipped) decrease.
        let (mut best_b, mut gain_b) = (usize::MAX, 0.0);
        viol_b = 0.0f64;
        for &k in &act_b {
            let (b, gk) = (st.z[k], g[k]);
            if (b < p.c_beta && gk < 0.0) || (b > 0.0 && gk > 0.0) {
                viol_b = viol_b.max(gk.abs() / beta_scale);
                let dk = d.diag[k].max(TAU);
                let step = (b - gk / dk).clamp(0.0, p.c_beta) - b;
                let gain = -(gk * step + 0.5 * dk * step * step);
                if gain > gain_b {
                    gain_b = gain;
                    best_b = k;
                }
            }
        }
        let inner_done = viol_a <= s.tol && viol_b <= s.tol;
        if inner_done && shrunk {
            // Converged on the active set: rebuild Q z at every variable and check them all.
            rebuild_qz(&mut st, &d, &mut cache);
            act_a = (0..na).collect();
            act_b = (na..n).collect();
            active = (0..n).collect();
            shrunk = false;
            continue;
        }
        if !inner_done && iter % shrink_every == shrink_every - 1 {
            let keep_a = |k: &usize| {
                let (y, a, v) = (p.ay[*k], st.z[*k], -p.ay[*k] * g[*k]);
                // At 0, only one side of the pair selection can take it.
                !(a == 0.0 && ((y > 0.0 && v < gmin) || (y < 0.0 && v > gmax)))
            };
            let keep_b = |k: &usize| {
                let (b, gk) = (st.z[*k], g[*k]);
                let firm = gk.abs() / beta_scale > viol_b.max(s.tol);
                !((b == 0.0 && gk > 0.0 && firm) || (b >= p.c_beta && gk < 0.0 && firm))
            };
            let (na0, nb0) = (act_a.len(), act_b.len());
            act_a.retain(keep_a);
            act_b.retain(keep_b);
            if act_a.len() < na0 || act_b.len() < nb0 {
                active = act_a.iter().chain(&act_b).copied().collect();
                shrunk = true;
            }
        }
        if inner_done || (nz > 0 && iter % s.z_every == s.z_every - 1) {
            if nz > 0 {
                let t = z_step(&d, &st, &a_zz, lip);
                let change = t.iter().zip(&st.t).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                let size = t.iter().map(|v| v.abs()).fold(0.0, f64::max);
                let moved = change > s.tol * size.max(1e-300) && change > 0.0;
                set_t(&mut st, t);
                iter += 1;
                if inner_done && !moved {
                    break true;
                }
                continue;
            } else if inner_done {
                break true;
            }
        }
        if iter >= max_iter || t0.elapsed().as_secs_f64() > s.max_seconds {
            break false;
        }
        if iter.is_multiple_of(4096) {
            cancel()?;
            if last_report.elapsed().as_secs_f64() > 2.0 {
                last_report = Instant::now();
                progress(format!(
                    "SMO iteration {iter}: α violation {viol_a:.2e}, β violation {viol_b:.2e}, {:.1} s",
                    t0.elapsed().as_secs_f64()
                ));
            }
        }
        iter += 1;
        // The α pair's second index (second-order selection) and its decrease.
        let mut pair = None;
        if viol_a > s.tol {
            let ci = cache.get(i_up, || d.column(i_up));
            let yi = p.ay[i_up];
            let (mut best, mut obj_min) = (usize::MAX, f64::INFINITY);
            for &k in &act_a {
                let (y, a) = (p.ay[k], st.z[k]);
                if !(y < 0.0 || a > 0.0) {
                    continue;
                }
                let b = gmax + y * g[k];
                if b > 0.0 {
                    let quad = d.diag[i_up] + d.diag[k] - 2.0 * yi * y * d.reduced(i_up, k, ci[k]);
                    let v = -(b * b) / quad.max(TAU);
                    if v < obj_min {
                        obj_min = v;
                        best = k;
                    }
                }
            }
            if best != usize::MAX {
                pair = Some((i_up, best, -obj_min / 2.0, ci));
            }
        }
        match pair {
            Some((i, j, gain_a, ci)) if gain_a >= gain_b || best_b == usize::MAX => {
                let cj = cache.get(j, || d.column(j));
                let (yi, yj) = (p.ay[i], p.ay[j]);
                let quad = (d.diag[i] + d.diag[j] - 2.0 * yi * yj * d.reduced(i, j, ci[j])).max(TAU);
                let (ai, aj) = (st.z[i], st.z[j]);
                let (mut ni, mut nj);
                if yi != yj {
                    let delta = (-g[i] - g[j]) / quad;
                    let diff = ai - aj;
                    ni = ai + delta;
                    nj = aj + delta;
                    if diff > 0.0 && nj < 0.0 {
                        nj = 0.0;
                        ni = diff;
                    } else if diff <= 0.0 && ni < 0.0 {
                        ni = 0.0;
                        nj = -diff;
                    }
                } else {
                    let delta = (g[i] - g[j]) / quad;
                    let sum = ai + aj;
                    ni = ai - delta;
                    nj = aj + delta;
                    if ni < 0.0 {
                        ni = 0.0;
                        nj = sum;
                    } else if nj < 0.0 {
                        nj = 0.0;
                        ni = sum;
                    }
                }
                if ni.max(nj) > ALPHA_UNBOUNDED {
                    return Err(TrainError::Solver {
                        class: label.into(),
                        status: "DualUnbounded".into(),
                        iterations: iter.min(u32::MAX as u64) as u32,
                        detail: "the dual is unbounded: no h reaches every margin with this kernel width \
                                 (samples of two classes at the same place? try a smaller --sigma)"
                            .into(),
                    });
                }
                st.apply(&d, i, ni - ai, &ci, shrunk.then_some(active.as_slice()));
                st.apply(&d, j, nj - aj, &cj, shrunk.then_some(active.as_slice()));
            }
            _ if best_b != usize::MAX => {
                let k = best_b;
                let ck = cache.get(k, || d.column(k));
                let dk = d.diag[k].max(TAU);
                let b = st.z[k];
                let nb = (b - g[k] / dk).clamp(0.0, p.c_beta);
                st.apply(&d, k, nb - b, &ck, shrunk.then_some(active.as_slice()));
            }
            _ => {
                // Violations above the tolerance but no step that decreases the objective:
                // the rounding floor of this problem.
                break false;
            }
        }
    };

    if shrunk {
        rebuild_qz(&mut st, &d, &mut cache);
    }
    let seconds = t0.elapsed().as_secs_f64();
    let sol = assemble(p, &d, &st.z, &st.s, &st.f, &st.wt, &st.t, &a_zz, iter.min(u32::MAX as u64) as u32, seconds);
    Ok(SmoOutcome {
        sol,
        iterations: iter,
        converged,
        alpha_violation: viol_a,
        beta_violation: viol_b,
        columns: cache.misses,
        seconds,
    })
}

/// The QP's solution at the point (z, t) of a method working on [`Data`]: z = (α, β), t = svec Z,
/// s = Σ z_k u_k (so γ = −s / 2λ), `qz` = Q̃z and `wt` = Wt. The objective is
/// ½zᵀQ̃z + qᵀz + zᵀWt + ½tᵀAt − δ tr Z less ‖s‖² / 4λ (γ eliminated).
#[allow(clippy::too_many_arguments)]
pub(crate) fn assemble(
    p: &ClassProblem,
    d: &Data,
    z: &[f64],
    s: &[f64],
    qz: &[f64],
    wt: &[f64],
    t: &[f64],
    a_zz: &nalgebra::DMatrix<f64>,
    iterations: u32,
    seconds: f64,
) -> QpSolution {
    let (dim, na, nz) = (p.dim, p.n_alpha(), t.len());
    let gamma: Vec<f64> = s.iter().map(|v| -v / d.two_lam).collect();
    let mut obj = -0.5 * s.iter().map(|v| v * v).sum::<f64>() / d.two_lam;
    for k in 0..z.len() {
        obj += z[k] * (0.5 * qz[k] + d.q[k] + wt[k]);
    }
    if nz > 0 {
        let delta = p.hessian_margin.unwrap_or(0.0);
        for (m, (i, j)) in svec_pairs(dim).iter().enumerate() {
            let at: f64 = (0..nz).map(|l| a_zz[(m, l)] * t[l]).sum();
            obj += t[m] * 0.5 * at;
            if i == j {
                obj -= delta * t[m];
            }
        }
    }
    QpSolution {
        alpha: z[..na].to_vec(),
        beta: z[na..].to_vec(),
        gamma,
        curvature: if nz > 0 { unsvec(dim, t) } else { vec![0.0; dim * dim] },
        objective: obj,
        iterations,
        solve_time: seconds,
        build_time: 0.0,
        n: z.len() + dim + nz,
        exact_zeros: true,
    }
}

/// Problems with more variables than this are first solved thinned ([`thin`]).
pub const THIN_MIN_VARIABLES: usize = 4000;
/// The thinning cell, as a fraction of σ (0.1: neighbours within it have constraint values
/// within about a tenth of h's range across σ of each other, so the thinned optimum's support
/// set is close to the whole problem's, and the polish or the working set on the whole problem
/// corrects the rest: thinning changes where the solve starts, never the optimum).
pub const THIN_CELL_FRACTION: f64 = 0.1;

/// A thinned copy of `p`: one α candidate per label and one β candidate per coarse direction
/// (the signs and tenths of v̂) in each grid cell of side `cell`, and every β with a margin
/// (the certification's virtual constraints); with the indices of the kept candidates in `p`.
pub fn thin(p: &ClassProblem, cell: f64) -> (ClassProblem, Vec<usize>, Vec<usize>) {
    let key = |x: &[f64]| -> Vec<i64> { x.iter().map(|v| (v / cell).floor() as i64).collect() };
    let mut seen_a = std::collections::HashSet::new();
    let mut map_a = vec![];
    for i in 0..p.n_alpha() {
        let mut k = key(p.a_pos(i));
        k.push(p.ay[i] as i64);
        if seen_a.insert(k) {
            map_a.push(i);
        }
    }
    let mut seen_b = std::collections::HashSet::new();
    let mut map_b = vec![];
    for j in 0..p.n_beta() {
        let mut k = key(p.b_pos(j));
        k.extend(p.b_dir(j).iter().map(|v| (v * 10.0).round() as i64));
        if p.bmargin[j] != 0.0 || seen_b.insert(k) {
            map_b.push(j);
        }
    }
    let mut q = p.clone();
    q.ax = map_a.iter().flat_map(|&i| p.a_pos(i).to_vec()).collect();
    q.ay = map_a.iter().map(|&i| p.ay[i]).collect();
    q.bx = map_b.iter().flat_map(|&j| p.b_pos(j).to_vec()).collect();
    q.bv = map_b.iter().flat_map(|&j| p.b_dir(j).to_vec()).collect();
    q.bmargin = map_b.iter().map(|&j| p.bmargin[j]).collect();
    (q, map_a, map_b)
}
