//! The two convex programs, posed for clarabel (`min ½xᵀPx + qᵀx  s.t.  Ax + s = b, s ∈ K`).
//!
//! PSD cones use clarabel's `PSDTriangleConeT(n)`: the slack `s` holds the upper triangle of a
//! symmetric `n × n` matrix `S`, column by column (`S₀₀, S₀₁, S₁₁, S₀₂, S₁₂, S₂₂, …`), with every
//! off-diagonal entry multiplied by `√2` (so that `⟨svec X, svec Y⟩ = tr XY`), and the cone is
//! `S ≽ 0`.

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, PSDTriangleConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};
use nalgebra::DMatrix;

use super::{BaseDsError, SdpProblem, SolveInfo};

/// Triplet (COO) builder for clarabel's CSC matrices.
#[derive(Default)]
struct Triplets {
    i: Vec<usize>,
    j: Vec<usize>,
    v: Vec<f64>,
}

impl Triplets {
    fn push(&mut self, i: usize, j: usize, v: f64) {
        if v != 0.0 {
            self.i.push(i);
            self.j.push(j);
            self.v.push(v);
        }
    }
    fn into_csc(self, m: usize, n: usize) -> CscMatrix<f64> {
        CscMatrix::new_from_triplets(m, n, self.i, self.j, self.v)
    }
}

/// Index of entry `(r, c)`, `r ≤ c`, in the column-major upper-triangular vectorisation.
pub(crate) fn svec_index(r: usize, c: usize) -> usize {
    debug_assert!(r <= c);
    c * (c + 1) / 2 + r
}

/// Settings shared by both programs.
///
/// * `verbose = false` (clarabel prints by default).
/// * `tol_gap_abs = tol_gap_rel = tol_feas = 1e-8`: the problems are scaled to O(1) (unit
///   positions/velocities, `P` with mean or largest eigenvalue 1), so these are relative to 1. The
///   stability margin `δ` is ≥ 1e-4 in these units, four orders above the feasibility tolerance.
/// * `reduced_tol_*` (clarabel's `AlmostSolved` thresholds) are left at clarabel's defaults
///   (gap 5e-5, feasibility 1e-4).
/// * `max_iter = 200`, `time_limit` from the options.
/// * `direct_solve_method = "qdldl"`, `max_threads = 1`: the KKT systems have at most a few
///   thousand rows; faer's supernodal path and threads do not pay off here and the machine is
///   shared.
fn settings(time_limit: f64) -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        max_iter: 200,
        time_limit,
        tol_gap_abs: 1e-8,
        tol_gap_rel: 1e-8,
        tol_feas: 1e-8,
        direct_solve_method: "qdldl".to_owned(),
        max_threads: 1,
        ..DefaultSettings::default()
    }
}

#[allow(clippy::too_many_arguments)]
fn solve(
    problem: SdpProblem,
    p: &CscMatrix<f64>,
    q: &[f64],
    a: &CscMatrix<f64>,
    b: &[f64],
    cones: &[SupportedConeT<f64>],
    time_limit: f64,
) -> Result<(Vec<f64>, SolveInfo), BaseDsError> {
    let t0 = Instant::now();
    let mut solver = DefaultSolver::new(p, q, a, b, cones, settings(time_limit))
        .map_err(|e| BaseDsError::SolverSetup { problem, message: e.to_string() })?;
    solver.solve();
    let sol = &solver.solution;
    let info = SolveInfo {
        status: sol.status,
        iterations: sol.iterations,
        solve_time: sol.solve_time,
        wall_time: t0.elapsed().as_secs_f64(),
        objective: sol.obj_val,
        r_prim: sol.r_prim,
        r_dual: sol.r_dual,
    };
    match sol.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            if sol.x.iter().all(|v| v.is_finite()) {
                Ok((sol.x.clone(), info))
            } else {
                Err(BaseDsError::NonFinite("solver solution"))
            }
        }
        status => Err(BaseDsError::Solver {
            problem,
            status,
            iterations: info.iterations,
            r_prim: info.r_prim,
            r_dual: info.r_dual,
        }),
    }
}

/// Lyapunov fitting: a symmetric `P` with `tr P = dim` and `P ≽ μ·I` that makes as many
/// demonstrations as possible descend `V = eᵀPe`, i.e.
///
/// ```text
/// min  (1/m) Σ_i t_i + ε ‖P − I‖_F²
/// s.t. t_i ≥ 0,  t_i ≥ û_iᵀ P ê_i + margin     (û = ẋ/‖ẋ‖, ê = (x − x*)/‖x − x*‖)
///      tr P = dim,  P − μ I ≽ 0
/// ```
///
/// `ûᵀPê` is linear in `P`, so this is an SDP with a linear hinge objective (the `ε` term picks the
/// `P` closest to `I` among the minimisers; `ε = 1e-3`). Points with `e = 0` or `ẋ = 0` are
/// skipped by the caller.
pub(crate) fn fit_lyapunov(
    dim: usize,
    unit_e: &[f64],
    unit_v: &[f64],
    margin: f64,
    mu: f64,
    time_limit: f64,
) -> Result<(DMatrix<f64>, SolveInfo), BaseDsError> {
    let m = unit_e.len() / dim;
    let np = dim * (dim + 1) / 2;
    let nvar = np + m;
    let eps = 1e-3;
    let sqrt2 = std::f64::consts::SQRT_2;

    // objective
    let mut pt = Triplets::default();
    let mut q = vec![0.0; nvar];
    for c in 0..dim {
        for r in 0..=c {
            let t = svec_index(r, c);
            if r == c {
                pt.push(t, t, 2.0 * eps);
                q[t] = -2.0 * eps;
            } else {
                pt.push(t, t, 4.0 * eps);
            }
        }
    }
    for qi in q.iter_mut().skip(np) {
        *qi = 1.0 / m as f64;
    }

    // constraints: [ZeroCone(1); PSD(dim); Nonneg(2m)]
    let mut at = Triplets::default();
    let mut b = Vec::with_capacity(1 + np + 2 * m);
    // tr P = dim
    for c in 0..dim {
        at.push(0, svec_index(c, c), 1.0);
    }
    b.push(dim as f64);
    // P − μI ≽ 0:  s = svec(P) − svec(μI) = b − Ax  with  A = −svec, b = −svec(μI)
    let row0 = 1;
    b.resize(1 + np, 0.0);
    for c in 0..dim {
        for r in 0..=c {
            let t = svec_index(r, c);
            if r == c {
                at.push(row0 + t, t, -1.0);
                b[row0 + t] = -mu;
            } else {
                at.push(row0 + t, t, -sqrt2);
            }
        }
    }
    // t_i ≥ 0 and t_i − c_i(P) − margin ≥ 0
    let row1 = 1 + np;
    for i in 0..m {
        let ti = np + i;
        at.push(row1 + 2 * i, ti, -1.0);
        b.push(0.0);
        at.push(row1 + 2 * i + 1, ti, -1.0);
        let u = &unit_v[i * dim..(i + 1) * dim];
        let e = &unit_e[i * dim..(i + 1) * dim];
        for c in 0..dim {
            for r in 0..=c {
                let coef = if r == c { u[r] * e[r] } else { u[r] * e[c] + u[c] * e[r] };
                at.push(row1 + 2 * i + 1, svec_index(r, c), coef);
            }
        }
        b.push(-margin);
    }
    let cones = [ZeroConeT(1), PSDTriangleConeT(dim), NonnegativeConeT(2 * m)];
    let pm = pt.into_csc(nvar, nvar);
    let am = at.into_csc(b.len(), nvar);
    let (x, info) = solve(SdpProblem::Lyapunov, &pm, &q, &am, &b, &cones, time_limit)?;
    let mut pmat = DMatrix::zeros(dim, dim);
    for c in 0..dim {
        for r in 0..=c {
            let v = x[svec_index(r, c)];
            pmat[(r, c)] = v;
            pmat[(c, r)] = v;
        }
    }
    Ok((pmat, info))
}

/// Stable LPV least squares with `P` fixed, in scaled units (`e = (x − x*)/L`, `v = ẋ/V`):
///
/// ```text
/// min  (1/n) Σ_i ‖Σ_k γ_ik A_k e_i − v_i‖² + ρ Σ_k ‖A_k‖_F²
/// s.t. −(A_kᵀP + P A_k) − δ I ≽ 0      for every k   (K PSD cones of size dim)
/// ```
///
/// The objective is a convex quadratic in `vec(A_1..A_K)` and goes into clarabel's `P` matrix; the
/// constraints are linear in `A_k`. Row `d` of every `A_k` only meets output `d`, so the Hessian is
/// block diagonal: `2(G + ρI)` per output with `G = ΦᵀΦ/n`, `Φ_i = (γ_ik e_ij)_{k,j}`.
/// Variable `(k, d, j)` (entry `A_k[d, j]`) has index `k·dim² + d·dim + j`.
///
/// Returns the `A_k` (scaled), the solve information, and the objective including its constant
/// (the mean squared scaled velocity error plus the ridge term; accurate only to the solver's
/// tolerance relative to the mean squared velocity).
#[allow(clippy::too_many_arguments)]
pub(crate) fn fit_a(
    dim: usize,
    e: &[f64],
    v: &[f64],
    gamma: &[f64],
    k: usize,
    p: &DMatrix<f64>,
    delta: f64,
    ridge: f64,
    time_limit: f64,
) -> Result<(Vec<DMatrix<f64>>, SolveInfo, f64), BaseDsError> {
    let n = e.len() / dim;
    let kn = k * dim;
    let nvar = k * dim * dim;
    let sqrt2 = std::f64::consts::SQRT_2;
    let var = |kk: usize, d: usize, j: usize| kk * dim * dim + d * dim + j;

    // G = ΦᵀΦ/n (kn × kn) and H = Φᵀv/n (kn × dim)
    let mut g = vec![0.0; kn * kn];
    let mut h = vec![0.0; kn * dim];
    let mut phi = vec![0.0; kn];
    let mut vsq = 0.0;
    for i in 0..n {
        let ei = &e[i * dim..(i + 1) * dim];
        let vi = &v[i * dim..(i + 1) * dim];
        for kk in 0..k {
            let gik = gamma[i * k + kk];
            for j in 0..dim {
                phi[kk * dim + j] = gik * ei[j];
            }
        }
        for a in 0..kn {
            if phi[a] == 0.0 {
                continue;
            }
            for bb in a..kn {
                g[a * kn + bb] += phi[a] * phi[bb];
            }
            for d in 0..dim {
                h[a * dim + d] += phi[a] * vi[d];
            }
        }
        vsq += vi.iter().map(|x| x * x).sum::<f64>();
    }
    let inv_n = 1.0 / n as f64;
    g.iter_mut().for_each(|x| *x *= inv_n);
    h.iter_mut().for_each(|x| *x *= inv_n);
    vsq *= inv_n;
    // ridge relative to the mean diagonal of G, plus an absolute floor so that components with
    // (numerically) no data still get a unique A_k
    let mean_diag = (0..kn).map(|a| g[a * kn + a]).sum::<f64>() / kn as f64;
    let rho = ridge * mean_diag.max(1e-12) + 1e-12;

    let mut pt = Triplets::default();
    let mut q = vec![0.0; nvar];
    for d in 0..dim {
        for a in 0..kn {
            let (ka, ja) = (a / dim, a % dim);
            let va = var(ka, d, ja);
            for bb in a..kn {
                let (kb, jb) = (bb / dim, bb % dim);
                let vb = var(kb, d, jb);
                let mut val = 2.0 * g[a * kn + bb];
                if a == bb {
                    val += 2.0 * rho;
                }
                // va < vb holds because the index is increasing in (k, j) for fixed d
                pt.push(va.min(vb), va.max(vb), val);
            }
            q[va] = -2.0 * h[a * dim + d];
        }
    }

    // K PSD cones: s = svec(−δI − M_k),  M_k = A_kᵀP + P A_k
    //   coefficient of A_k[i, j] in M_k[r, c] = [j = r] P[i, c] + [j = c] P[r, i]
    let np = dim * (dim + 1) / 2;
    let mut at = Triplets::default();
    let mut b = vec![0.0; k * np];
    for kk in 0..k {
        for c in 0..dim {
            for r in 0..=c {
                let row = kk * np + svec_index(r, c);
                let scale = if r == c { 1.0 } else { sqrt2 };
                if r == c {
                    b[row] = -delta;
                }
                for i in 0..dim {
                    for j in 0..dim {
                        let mut coef = 0.0;
                        if j == r {
                            coef += p[(i, c)];
                        }
                        if j == c {
                            coef += p[(r, i)];
                        }
                        at.push(row, var(kk, i, j), scale * coef);
                    }
                }
            }
        }
    }
    let cones: Vec<SupportedConeT<f64>> = (0..k).map(|_| PSDTriangleConeT(dim)).collect();
    let pm = pt.into_csc(nvar, nvar);
    let am = at.into_csc(k * np, nvar);
    let (x, info) = solve(SdpProblem::StableLeastSquares, &pm, &q, &am, &b, &cones, time_limit)?;
    let mats = (0..k).map(|kk| DMatrix::from_fn(dim, dim, |d, j| x[var(kk, d, j)])).collect();
    let objective = info.objective + vsq;
    Ok((mats, info, objective))
}
