//! The A-SVM dual QP of one class (math §3) restricted to a subset of its variables, built as a
//! dense upper-triangular matrix and solved with clarabel.
//!
//! Variables z = (α over the chosen α candidates, β over the chosen β candidates, γ ∈ R^N, and
//! with the Hessian constraint the upper triangle t of Z ∈ S^N): minimise
//! ½zᵀQz − Σα − Σ μ_j β_j − δ tr Z subject to Σ yα = 0, α ≥ 0, 0 ≤ β ≤ C, γ free, Z ≽ 0.
//! Variables outside the subset are fixed at 0, so a subset solve is the full problem with those
//! variables removed.
//!
//! Z is the multiplier of the primal constraint H(x*) = wᵀ∇²φ(x*) ≼ −δI (an LMI: the Hessian of
//! h at x* is linear in w, like ∇h(x*) is). Stationarity puts −Σ Z_ab ∂²φ(x*)/∂x*_a∂x*_b into w,
//! so h gains the term −k(x, x*)(4λ² dᵀZd − 2λ tr Z), d = x − x* (`docs/certification.md`).
//! Clarabel's PSD cone holds t = svec Z: the upper triangle column by column, off-diagonals times
//! √2, so Z_ab = t_k/√2 (a ≠ b) and the basis function of t_k is −c_k ∂²_ab φ(x*), c_k = 1 or √2.
//! μ_j is a β candidate's margin (0 for demonstrations; > 0 for the certification's virtual
//! constraints v̂ᵀ∇h(x) ≥ μ).

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, PSDTriangleConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};

use crate::error::{Result, TrainError};
use crate::problem::ClassProblem;

/// Solver settings with their defaults.
#[derive(Debug, Clone)]
pub struct QpSettings {
    /// Clarabel's gap and feasibility tolerances, tried in order until one ends `Solved`
    /// (default 1e-12, then 1e-10: at 1e-12 the multipliers of inactive constraints fall ~6
    /// orders below the support vectors', so the support set is unambiguous and margins come
    /// out within ~1e-8 of 1; 1e-10 is the fallback for harder problems).
    pub tolerances: Vec<f64>,
    /// Whether `AlmostSolved` at the loosest tolerance is accepted (default true): the caller's
    /// KKT check on the whole data set (the working set's, the polish's) then judges the point,
    /// so a reduced-accuracy subproblem costs a round instead of failing the fit.
    pub accept_almost_solved: bool,
    /// Interior-point iteration limit (default 200, clarabel's own).
    pub max_iter: u32,
    /// Threads for the factorisation (default 1: classes already train in parallel).
    pub threads: usize,
}

impl Default for QpSettings {
    fn default() -> Self {
        QpSettings { tolerances: vec![1e-12, 1e-10], accept_almost_solved: true, max_iter: 200, threads: 1 }
    }
}

/// The optimum of a (sub)problem, scattered back to full-length vectors.
#[derive(Debug, Clone)]
pub struct QpSolution {
    /// α per α candidate (0 outside the subset).
    pub alpha: Vec<f64>,
    /// β per β candidate (0 outside the subset).
    pub beta: Vec<f64>,
    /// γ.
    pub gamma: Vec<f64>,
    /// Z, row-major N × N (all 0 without the Hessian constraint).
    pub curvature: Vec<f64>,
    /// The dual objective at the optimum.
    pub objective: f64,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Seconds in clarabel (setup + solve).
    pub solve_time: f64,
    /// Seconds to build Q.
    pub build_time: f64,
    /// Number of variables.
    pub n: usize,
    /// Whether the inactive multipliers are exactly 0 (an active-set or SMO point; an interior
    /// point leaves them near 0, and the model then drops them below a threshold).
    pub exact_zeros: bool,
}

#[inline]
fn sqdist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum()
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p * q).sum()
}

/// The (row, column) of Z that svec entry k holds: the upper triangle, column by column.
pub fn svec_pairs(n: usize) -> Vec<(usize, usize)> {
    (0..n).flat_map(|b| (0..=b).map(move |a| (a, b))).collect()
}

/// The weight c_k of svec entry (a, b): 1 on the diagonal, √2 off it.
fn svec_weight(a: usize, b: usize) -> f64 {
    if a == b {
        1.0
    } else {
        std::f64::consts::SQRT_2
    }
}

/// Z (row-major) from t = svec Z.
pub fn unsvec(n: usize, t: &[f64]) -> Vec<f64> {
    let mut z = vec![0.0; n * n];
    for (k, (a, b)) in svec_pairs(n).into_iter().enumerate() {
        let v = t[k] / svec_weight(a, b);
        z[a * n + b] = v;
        z[b * n + a] = v;
    }
    z
}

/// t = svec Z from Z (row-major).
pub fn svec(n: usize, z: &[f64]) -> Vec<f64> {
    svec_pairs(n).into_iter().map(|(a, b)| svec_weight(a, b) * z[a * n + b]).collect()
}

/// The entries of Q, in the notation of math §3.
pub struct Entries<'a> {
    p: &'a ClassProblem,
    pairs: Vec<(usize, usize)>,
}

impl<'a> Entries<'a> {
    /// Entries of `p`'s Q.
    pub fn new(p: &'a ClassProblem) -> Self {
        Entries { p, pairs: svec_pairs(p.dim) }
    }
    /// ∂²k(x, x*)/∂x*_a∂x*_b = k(x, x*)(4λ² d_a d_b − 2λδ_ab), d = x − x*.
    fn g2(&self, x: &[f64], a: usize, b: usize) -> f64 {
        let lam = self.p.precision;
        let att = &self.p.attractor;
        let (da, db) = (x[a] - att[a], x[b] - att[b]);
        let eye = if a == b { 1.0 } else { 0.0 };
        self.k(x, att) * (4.0 * lam * lam * da * db - 2.0 * lam * eye)
    }
    /// ⟨B_k, y_i φ(x_i)⟩ = −c_k y_i ∂²_ab k(x_i, x*).
    pub fn az(&self, i: usize, k: usize) -> f64 {
        let (a, b) = self.pairs[k];
        -svec_weight(a, b) * self.p.ay[i] * self.g2(self.p.a_pos(i), a, b)
    }
    /// ⟨B_k, ψ_j⟩ = −c_k v̂_jᵀ∇_x ∂²_ab k(x, x*) at x_j.
    pub fn bz(&self, j: usize, k: usize) -> f64 {
        let (a, b) = self.pairs[k];
        let lam = self.p.precision;
        let (x, v, att) = (self.p.b_pos(j), self.p.b_dir(j), &self.p.attractor);
        let d: Vec<f64> = x.iter().zip(att).map(|(p, q)| p - q).collect();
        let dv = dot(&d, v);
        let eye = if a == b { 1.0 } else { 0.0 };
        let g = self.k(x, att)
            * (4.0 * lam * lam * (v[a] * d[b] + v[b] * d[a])
                - 2.0 * lam * dv * (4.0 * lam * lam * d[a] * d[b] - 2.0 * lam * eye));
        -svec_weight(a, b) * g
    }
    /// ⟨B_k, B_l⟩ = c_k c_l 4λ²(δ_ac δ_bd + δ_ad δ_bc + δ_ab δ_cd), the fourth derivative of k at
    /// coincident points.
    pub fn zz(&self, k: usize, l: usize) -> f64 {
        let ((a, b), (c, d)) = (self.pairs[k], self.pairs[l]);
        let e = |i: usize, j: usize| if i == j { 1.0 } else { 0.0 };
        let lam = self.p.precision;
        svec_weight(a, b)
            * svec_weight(c, d)
            * 4.0
            * lam
            * lam
            * (e(a, c) * e(b, d) + e(a, d) * e(b, c) + e(a, b) * e(c, d))
    }
    fn k(&self, a: &[f64], b: &[f64]) -> f64 {
        (-self.p.precision * sqdist(a, b)).exp()
    }
    /// K_ij = y_i y_j k_ij.
    pub fn aa(&self, i: usize, j: usize) -> f64 {
        self.p.ay[i] * self.p.ay[j] * self.k(self.p.a_pos(i), self.p.a_pos(j))
    }
    /// G_ij = y_i 2λ k_ij (x_i − x_j)ᵀ v̂_j.
    pub fn ab(&self, i: usize, j: usize) -> f64 {
        let (xi, xj, vj) = (self.p.a_pos(i), self.p.b_pos(j), self.p.b_dir(j));
        let dv: f64 = (0..self.p.dim).map(|c| (xi[c] - xj[c]) * vj[c]).sum();
        self.p.ay[i] * 2.0 * self.p.precision * self.k(xi, xj) * dv
    }
    /// −G*_ic = −y_i 2λ k(x_i, x*) (x_i − x*)_c.
    pub fn ag(&self, i: usize, c: usize) -> f64 {
        let xi = self.p.a_pos(i);
        -self.p.ay[i] * 2.0 * self.p.precision * self.k(xi, &self.p.attractor) * (xi[c] - self.p.attractor[c])
    }
    /// H_jl = 2λ k_jl [v̂_jᵀv̂_l − 2λ (d_jlᵀv̂_j)(d_jlᵀv̂_l)].
    pub fn bb(&self, j: usize, l: usize) -> f64 {
        let (xj, xl, vj, vl) = (self.p.b_pos(j), self.p.b_pos(l), self.p.b_dir(j), self.p.b_dir(l));
        let lam = self.p.precision;
        let (mut dj, mut dl) = (0.0, 0.0);
        for c in 0..self.p.dim {
            let d = xj[c] - xl[c];
            dj += d * vj[c];
            dl += d * vl[c];
        }
        2.0 * lam * self.k(xj, xl) * (dot(vj, vl) - 2.0 * lam * dj * dl)
    }
    /// −H*_jc = −2λ k(x_j, x*) [v̂_jc − 2λ ((x_j − x*)ᵀv̂_j)(x_j − x*)_c].
    pub fn bg(&self, j: usize, c: usize) -> f64 {
        let (xj, vj, a) = (self.p.b_pos(j), self.p.b_dir(j), &self.p.attractor);
        let lam = self.p.precision;
        let dv: f64 = (0..self.p.dim).map(|i| (xj[i] - a[i]) * vj[i]).sum();
        -2.0 * lam * self.k(xj, a) * (vj[c] - 2.0 * lam * dv * (xj[c] - a[c]))
    }
    /// H** = 2λ I.
    pub fn gg(&self, c: usize, e: usize) -> f64 {
        if c == e {
            2.0 * self.p.precision
        } else {
            0.0
        }
    }
}

/// Which variable a QP row or column is.
#[derive(Clone, Copy, Debug)]
pub enum Var {
    /// α of α candidate i.
    #[allow(missing_docs)]
    A(usize),
    /// β of β candidate j.
    B(usize),
    /// γ_c.
    G(usize),
    /// svec entry k of Z.
    Z(usize),
}

/// Q between two variables.
pub fn entry(e: &Entries, r: Var, c: Var) -> f64 {
    match (r, c) {
        (Var::A(i), Var::A(j)) => e.aa(i, j),
        (Var::A(i), Var::B(j)) => e.ab(i, j),
        (Var::B(j), Var::A(i)) => e.ab(i, j),
        (Var::A(i), Var::G(k)) | (Var::G(k), Var::A(i)) => e.ag(i, k),
        (Var::B(j), Var::B(l)) => e.bb(j, l),
        (Var::B(j), Var::G(k)) | (Var::G(k), Var::B(j)) => e.bg(j, k),
        (Var::G(k), Var::G(l)) => e.gg(k, l),
        (Var::A(i), Var::Z(k)) | (Var::Z(k), Var::A(i)) => e.az(i, k),
        (Var::B(j), Var::Z(k)) | (Var::Z(k), Var::B(j)) => e.bz(j, k),
        // A third derivative of k at coincident points.
        (Var::G(_), Var::Z(_)) | (Var::Z(_), Var::G(_)) => 0.0,
        (Var::Z(k), Var::Z(l)) => e.zz(k, l),
    }
}

/// The upper triangle of Q over `vars`, as clarabel wants it (CSC, rows ≤ column).
fn upper_q(e: &Entries, vars: &[Var]) -> CscMatrix<f64> {
    let n = vars.len();
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::with_capacity(n * (n + 1) / 2);
    let mut nzval = Vec::with_capacity(n * (n + 1) / 2);
    colptr.push(0);
    for (j, &cv) in vars.iter().enumerate() {
        for (i, &rv) in vars.iter().enumerate().take(j + 1) {
            let v = entry(e, rv, cv);
            if v != 0.0 || i == j {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(n, n, colptr, rowval, nzval)
}

/// Solves the QP over the α candidates `ia` and β candidates `ib` (γ, and Z with the Hessian
/// constraint, always included).
pub fn solve_subset(p: &ClassProblem, ia: &[usize], ib: &[usize], label: &str, s: &QpSettings) -> Result<QpSolution> {
    let t0 = Instant::now();
    let e = Entries::new(p);
    let (na, nb, ng) = (ia.len(), ib.len(), p.dim);
    let nz = if p.hessian_margin.is_some() { ng * (ng + 1) / 2 } else { 0 };
    let vars: Vec<Var> = ia
        .iter()
        .map(|&i| Var::A(i))
        .chain(ib.iter().map(|&j| Var::B(j)))
        .chain((0..ng).map(Var::G))
        .chain((0..nz).map(Var::Z))
        .collect();
    let n = vars.len();
    // Variables scaled to unit curvature: Q's α block is O(1), its β and γ blocks O(2λ) and its
    // Z block O(4λ²); with σ = 0.01 the spread is 10⁸, and clarabel stalls on it.
    let scale: Vec<f64> = vars.iter().map(|v| variable_scale(p, *v)).collect();
    let mut q_mat = upper_q(&e, &vars);
    for col in 0..n {
        for k in q_mat.colptr[col]..q_mat.colptr[col + 1] {
            q_mat.nzval[k] *= scale[q_mat.rowval[k]] * scale[col];
        }
    }
    let mut q = vec![0.0; n];
    q[..na].iter_mut().for_each(|v| *v = -p.amargin);
    for (k, &j) in ib.iter().enumerate() {
        q[na + k] = -p.bmargin[j];
    }
    let pairs = svec_pairs(ng);
    if let Some(delta) = p.hessian_margin {
        for k in 0..nz {
            if pairs[k].0 == pairs[k].1 {
                q[na + nb + ng + k] = -delta;
            }
        }
    }

    // Rows: [Σyα = 0] [−α ≤ 0] [−β ≤ 0] [β ≤ C] [−t ∈ PSD].
    let m = 1 + na + 2 * nb + nz;
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for (k, &i) in ia.iter().enumerate() {
        rowval.extend([0, 1 + k]);
        nzval.extend([p.ay[i], -1.0]);
        colptr.push(rowval.len());
    }
    for k in 0..nb {
        rowval.extend([1 + na + k, 1 + na + nb + k]);
        nzval.extend([-1.0, 1.0]);
        colptr.push(rowval.len());
    }
    for _ in 0..ng {
        colptr.push(rowval.len());
    }
    for k in 0..nz {
        rowval.push(1 + na + 2 * nb + k);
        nzval.push(-1.0);
        colptr.push(rowval.len());
    }
    let a_mat = CscMatrix::new(m, n, colptr, rowval, nzval);
    q.iter_mut().zip(&scale).for_each(|(q, s)| *q *= s);
    let mut b = vec![0.0; m];
    for k in 0..nb {
        b[1 + na + nb + k] = p.c_beta / scale[na + k];
    }
    let mut cones: Vec<SupportedConeT<f64>> = vec![ZeroConeT(1), NonnegativeConeT(na + 2 * nb)];
    if nz > 0 {
        cones.push(PSDTriangleConeT(ng));
    }
    let build_time = t0.elapsed().as_secs_f64();

    let mut last = None;
    for (k, &tol) in s.tolerances.iter().enumerate() {
        let loosest = k + 1 == s.tolerances.len();
        match solve_built(&q_mat, &q, &a_mat, &b, &cones, tol, s, label, loosest && s.accept_almost_solved) {
            Ok(mut sol) => {
                sol.x.iter_mut().zip(&scale).for_each(|(x, s)| *x *= s);
                return Ok(scatter(p, ia, ib, sol, build_time, n));
            }
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or_else(|| TrainError::Parameter("QpSettings.tolerances is empty".into())))
}

/// The factor a variable is scaled by in the solve (solved for x, the variable is scale·x): 1
/// for α, 1/√(2λ) for β and γ, 1/(2λ) for Z.
fn variable_scale(p: &ClassProblem, v: Var) -> f64 {
    let two_lam = 2.0 * p.precision;
    match v {
        Var::A(_) => 1.0,
        Var::B(_) | Var::G(_) => 1.0 / two_lam.sqrt(),
        Var::Z(_) => 1.0 / two_lam,
    }
}

struct RawSolution {
    x: Vec<f64>,
    objective: f64,
    iterations: u32,
    solve_time: f64,
}

fn scatter(p: &ClassProblem, ia: &[usize], ib: &[usize], sol: RawSolution, build_time: f64, n: usize) -> QpSolution {
    let na = ia.len();
    let nb = ib.len();
    let mut alpha = vec![0.0; p.n_alpha()];
    let mut beta = vec![0.0; p.n_beta()];
    for (k, &i) in ia.iter().enumerate() {
        alpha[i] = sol.x[k].max(0.0);
    }
    for (k, &j) in ib.iter().enumerate() {
        beta[j] = sol.x[na + k].clamp(0.0, p.c_beta);
    }
    let ng = p.dim;
    let curvature = if sol.x.len() > na + nb + ng {
        let z = unsvec(ng, &sol.x[na + nb + ng..]);
        // Z ≽ 0: an interior point leaves it inside the cone; clip rounding below 0.
        let sym = nalgebra::DMatrix::from_row_slice(ng, ng, &z);
        let eig = sym.symmetric_eigen();
        let mut vals = eig.eigenvalues.clone();
        vals.iter_mut().for_each(|v| *v = v.max(0.0));
        let r = &eig.eigenvectors * nalgebra::DMatrix::from_diagonal(&vals) * eig.eigenvectors.transpose();
        (0..ng * ng).map(|k| 0.5 * (r[(k / ng, k % ng)] + r[(k % ng, k / ng)])).collect()
    } else {
        vec![0.0; ng * ng]
    };
    QpSolution {
        alpha,
        beta,
        gamma: sol.x[na + nb..na + nb + ng].to_vec(),
        curvature,
        objective: sol.objective,
        iterations: sol.iterations,
        solve_time: sol.solve_time,
        build_time,
        n,
        exact_zeros: false,
    }
}

#[allow(clippy::too_many_arguments)]
fn solve_built(
    q_mat: &CscMatrix<f64>,
    q: &[f64],
    a_mat: &CscMatrix<f64>,
    b: &[f64],
    cones: &[SupportedConeT<f64>],
    tolerance: f64,
    s: &QpSettings,
    label: &str,
    accept_almost: bool,
) -> Result<RawSolution> {
    // DefaultSolver::new validates the settings as well as the data.
    let settings = DefaultSettings {
        verbose: false,
        direct_solve_method: "faer".to_owned(),
        max_threads: s.threads as u32,
        max_iter: s.max_iter,
        tol_gap_abs: tolerance,
        tol_gap_rel: tolerance,
        tol_feas: tolerance,
        tol_ktratio: tolerance.max(1e-8),
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(q_mat, q, a_mat, b, cones, settings)
        .map_err(|source| TrainError::SolverSetup { class: label.to_string(), source })?;
    solver.solve();
    let sol = &solver.solution;
    if sol.status != SolverStatus::Solved && !(accept_almost && sol.status == SolverStatus::AlmostSolved) {
        let detail = match sol.status {
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                "the dual is unbounded: the classes cannot be separated with this kernel width (overlapping points?)"
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => "the constraints are infeasible",
            SolverStatus::MaxIterations => "iteration limit reached; try another sigma or more iterations",
            SolverStatus::AlmostSolved => "only reduced accuracy reached; try another sigma or C",
            _ => "numerical trouble; try another sigma or C",
        };
        return Err(TrainError::Solver {
            class: label.to_string(),
            status: format!("{:?}", sol.status),
            iterations: sol.iterations,
            detail: detail.into(),
        });
    }
    Ok(RawSolution { x: sol.x.clone(), objective: sol.obj_val, iterations: sol.iterations, solve_time: sol.solve_time })
}
