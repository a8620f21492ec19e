//! A KKT certificate of one class's fit: the duality gap between the trainer's QP solution (the
//! dual point) and its model h (the primal point), and the largest violation of the KKT
//! conditions, both relative, computed in f64 ([`certificate`]; reported in
//! [`crate::fit::FitChecks::kkt`]).
//!
//! # The primal of the QP, and the gap
//!
//! With the feature map φ of the kernel (⟨φ(x), φ(x')⟩ = k(x, x'), J = ∂φ/∂x), h(x) = ⟨w, φ(x)⟩ + b.
//! The primal that [`crate::qp`]'s QP is the dual of (a = `amargin`, μ_j = `bmargin[j]`,
//! δ = `hessian_margin`, C = `c_beta`):
//!
//! ```text
//! minimise    P = ½‖w‖² + C Σ_j ξ_j
//! subject to  y_i h(x_i) ≥ a                     (α_i ≥ 0)
//!             v̂_jᵀ∇h(x_j) ≥ μ_j − ξ_j,  ξ_j ≥ 0  (β_j, and C − β_j ≥ 0 for ξ_j ≥ 0)
//!             ∇h(x*) = 0                         (γ free)
//!             H(x*) ≼ −δI                        (Z ≽ 0; only with the Hessian constraint)
//! ```
//!
//! Its Lagrangian, minimised over w, b and ξ, gives w = Σ α_i y_i φ(x_i) + Σ β_j J(x_j)v̂_j
//! − Σ γ_c J(x*)e_c − Σ_ab Z_ab ∂²_ab φ(x*) (so ‖w‖² = zᵀQz, math §3), Σ yα = 0 and 0 ≤ β ≤ C, and
//! the dual function −D with
//!
//! ```text
//! D = ½zᵀQz − a Σα − Σ μ_j β_j − δ tr Z
//! ```
//!
//! the QP's objective as it is minimised (`QpSolution::objective`). The Hessian constraint has
//! no term in P: δ enters only D. Weak duality: P ≥ −D for every primal-feasible (w, b, ξ) and
//! every dual-feasible z, with equality at the optimum, so the gap P + D ≥ 0 bounds how far both
//! points are from the optimum. At w = w(z), ‖w‖² = Σ α_i y_i (h(x_i) − b) + Σ β_j v̂_jᵀ∇h(x_j)
//! − γᵀ∇h(x*) − tr(Z H(x*)), and the gap is a sum of complementarity products, each ≥ 0 at a
//! feasible pair:
//!
//! ```text
//! P + D = Σ α_i (y_i h(x_i) − a) + Σ_j [β_j s_j + C ξ_j] − γᵀ∇h(x*) − tr(Z (H(x*) + δI)) − b Σ y α
//! ```
//!
//! with s_j = v̂_jᵀ∇h(x_j) − μ_j and ξ_j = max(0, −s_j) (β_j s_j + C ξ_j = (C − β_j)|s_j| where
//! s_j < 0).
//!
//! Here the dual point is the solution as the solver returned it (α, β, γ, Z; zᵀQz summed from
//! Q's entries, [`crate::qp::Entries`], independently of h), and the primal point is the model
//! (h from [`crate::fit::h_from_solution`], thresholded, with its own γ and b; ‖w‖² from h by
//! the identity above, ξ from its Lyapunov values). The gap is then P + D by weak duality, not
//! by the identity, and holds for any pair.
//!
//! # The residual
//!
//! The largest of (each relative, so that 1e-6 means the same on data in mm or in m):
//!
//! - **α**: with m_i = y_i h(x_i) − a in units of the α margin (g_i = m_i/a) and α_i in units of
//!   the largest α (u_i = α_i/max α), the natural residual |u_i − max(0, u_i − g_i)|: |g_i| for a
//!   margin below a (α_i = 0 needs m_i ≥ 0), and min(u_i, g_i) for a positive margin (α_i > 0
//!   needs m_i = 0; a multiplier at the rounding level of an interior point counts as its size).
//! - **β**: with s_j relative to max(1/σ, max_j |v̂_jᵀ∇h(x_j)|) (g_j, the scale of
//!   [`crate::smo::SmoSettings::tol`]) and β_j in the same units as α, by the solver's variable
//!   scaling (u_j = √(2λ)·β_j/max α, bound U = √(2λ)·C/max α), |u_j − clamp(u_j − g_j, 0, U)|:
//!   β_j = 0 needs s_j ≥ 0, 0 < β_j < C needs s_j = 0, β_j = C needs s_j ≤ 0.
//! - **Σ yα = 0**, relative to Σα.
//! - **∇h(x*) = 0**, relative to max ‖∇h‖ over the training points.
//! - **Hessian** (with the constraint): its feasibility, max(0, λ_max(H(x*)) + δ) relative to
//!   max(1/σ², ‖H(x*)‖₂); Z ≽ 0; and, if Z ≠ 0, the complementarity tr(Z (H(x*) + δI)) per unit
//!   of tr Z, relative to the same Hessian scale, at most Z's size in α units (2λ tr Z/max α:
//!   Z adds 2λ tr Z to h(x*)).
//!
//! # The rounding floor of the gap
//!
//! Each Lyapunov value v̂_jᵀ∇h(x_j) is a sum of kernel terms; on dense data at large C they are of
//! size C·2λ and cancel to values of order √(2λ), and f64 computes the value only to e_j = ε
//! times the sum of their sizes ([`HFunction::lyapunov_rounding`]). The gap weighs that error by
//! β_j in ‖w‖² and, on a constraint at or near its margin (β_j < C, s_j ≤ 1e-6 of the Lyapunov
//! scale), by up to C in its complementarity term: at the optimum such a constraint is active
//! and its computed s_j is as likely below 0 as above. `gap_floor_relative` =
//! (Σ_near C e_j + Σ_other β_j e_j) / max(1, |P|, |D|) bounds the gap that the rounding of the
//! Lyapunov values alone gives an exact optimum. Where it exceeds [`KKT_CERT_TOL`], no point
//! can be certified in f64 (fewer nearly active constraints, or a lower C, are what lower it).
//!
//! [`KktCertificate::certified`]: gap and residual both at most [`KKT_CERT_TOL`].

use rayon::prelude::*;

use crate::hfun::HFunction;
use crate::problem::ClassProblem;
use crate::qp::{entry, svec, Entries, QpSolution, Var};

/// The relative gap and residual a certified fit reaches (issue #20: "KKT residual and duality
/// gap ≤ 1e-6 relative").
pub const KKT_CERT_TOL: f64 = 1e-6;

/// The KKT certificate of one class's QP solution and model (see the module documentation).
#[derive(Debug, Clone, PartialEq, serde::Serialize, schemars::JsonSchema)]
pub struct KktCertificate {
    /// D = ½zᵀQz − aΣα − Σμβ − δ tr Z of the solver's solution (the QP's objective as
    /// minimised, ≤ 0; `QpSolution::objective` up to rounding).
    pub dual_objective: f64,
    /// P = ½‖w‖² + C Σ max(0, μ_j − v̂_jᵀ∇h(x_j)) of the model h (≥ −D for a feasible h).
    pub primal_objective: f64,
    /// The duality gap |P + D| / max(1, |P|, |D|).
    pub gap_relative: f64,
    /// The largest of the relative KKT violations below.
    pub residual_relative: f64,
    /// α: margins below the α margin, and margins above it where α > 0.
    pub alpha_residual: f64,
    /// β: Lyapunov values below their margin where β < C, above it where β > 0.
    pub beta_residual: f64,
    /// |Σ yα| / Σα.
    pub equality_residual: f64,
    /// ‖∇h(x*)‖ / max ‖∇h‖ over the training points.
    pub stationarity_residual: f64,
    /// The Hessian constraint: H(x*) ≼ −δI, Z ≽ 0 and tr(Z (H(x*) + δI)) = 0 (0 without it).
    pub hessian_residual: f64,
    /// `gap_relative` and `residual_relative` both at most [`KKT_CERT_TOL`] (1e-6).
    pub certified: bool,
    /// The gap that the rounding of the Lyapunov values alone allows an exact optimum (see the
    /// module documentation); above [`KKT_CERT_TOL`] the gap cannot be certified in f64.
    pub gap_floor_relative: f64,
    /// The Lyapunov constraints at or near their margin with β < C that the floor counts at C.
    pub near_active: usize,
}

/// The certificate of solution `sol` of `p`'s QP with model `h` (normally
/// `h_from_solution(p, sol, threshold)`).
pub fn certificate(p: &ClassProblem, sol: &QpSolution, h: &HFunction) -> KktCertificate {
    let (margins, lyap, gmax) = crate::fit::kkt_values(p, h);
    certificate_from(p, sol, h, &margins, &lyap, gmax)
}

/// The largest of `v`, NaN if any is NaN (a NaN must not certify).
fn max_nan(v: impl IntoIterator<Item = f64>) -> f64 {
    v.into_iter().fold(0.0, |m, x| if m.is_nan() || x.is_nan() { f64::NAN } else { m.max(x) })
}

/// [`certificate`] with the margins y_i h(x_i) − a, Lyapunov values v̂_jᵀ∇h(x_j) − μ_j and
/// max ‖∇h‖ of h already computed (`fit::kkt_values`).
pub fn certificate_from(
    p: &ClassProblem,
    sol: &QpSolution,
    h: &HFunction,
    margins: &[f64],
    lyap: &[f64],
    gmax: f64,
) -> KktCertificate {
    let n = p.dim;
    let two_lam = 2.0 * p.precision;
    let delta = p.hessian_margin.unwrap_or(0.0);
    let tr_z: f64 = (0..n).map(|i| sol.curvature[i * n + i]).sum();

    // D from Q's entries over the solution's non-zero variables.
    let d_obj = 0.5 * quadratic_form(p, sol)
        - p.amargin * sol.alpha.iter().sum::<f64>()
        - sol.beta.iter().zip(&p.bmargin).map(|(b, m)| b * m).sum::<f64>()
        - delta * tr_z;

    // P from the model: ‖w‖² by the identity of the module documentation, ξ from its Lyapunov
    // values.
    let (_, g_star) = h.value_grad(&p.attractor);
    let hess = h.hessian(&p.attractor);
    // Terms collected in order and summed serially: a parallel reduction would make the last bits
    // depend on the thread schedule, and the report must be the same from run to run.
    let terms: Vec<f64> = h
        .centres
        .par_iter()
        .map(|(x, ay, b, v)| {
            let (val, g) = h.value_grad(x);
            ay * (val - h.bias) + b * v.iter().zip(&g).map(|(a, c)| a * c).sum::<f64>()
        })
        .collect();
    let w2 = terms.iter().sum::<f64>()
        - h.gamma.iter().zip(&g_star).map(|(a, c)| a * c).sum::<f64>()
        - h.curvature.iter().zip(&hess).map(|(z, e)| z * e).sum::<f64>();
    let xi: f64 = lyap.iter().map(|s| (-s).max(0.0)).sum();
    let p_obj = 0.5 * w2 + p.c_beta * xi;
    let gap_relative = (p_obj + d_obj).abs() / 1f64.max(p_obj.abs()).max(d_obj.abs());

    // α: the natural residual |u − max(0, u − g)|.
    let amax = sol.alpha.iter().cloned().fold(0.0, f64::max).max(1e-300);
    let alpha_residual = max_nan(margins.iter().zip(&sol.alpha).map(|(m, a)| {
        let (u, g) = (a / amax, m / p.amargin);
        (u - (u - g).max(0.0)).abs()
    }));
    // β: the natural residual of the box, |u − clamp(u − g, 0, U)|.
    let lyap_scale = lyap.iter().zip(&p.bmargin).map(|(s, m)| (s + m).abs()).fold(two_lam.sqrt(), f64::max);
    let unit = two_lam.sqrt() / amax;
    let upper = p.c_beta * unit;
    let beta_residual = max_nan(lyap.iter().zip(&sol.beta).map(|(s, b)| {
        let (u, g) = (b * unit, s / lyap_scale);
        (u - (u - g).clamp(0.0, upper)).abs()
    }));
    let (sum_ay, sum_a) = sol.alpha.iter().zip(&p.ay).fold((0.0, 0.0), |(s, t), (a, y)| (s + a * y, t + a));
    let equality_residual = sum_ay.abs() / sum_a.max(1e-300);
    let stationarity_residual = g_star.iter().map(|g| g * g).sum::<f64>().sqrt() / gmax.max(1e-300);
    let hessian_residual = hessian_residual(p, sol, &hess, amax);

    let residual_relative =
        max_nan([alpha_residual, beta_residual, equality_residual, stationarity_residual, hessian_residual]);
    // The rounding floor of the gap (module documentation).
    let rounding: Vec<f64> =
        (0..p.n_beta()).into_par_iter().map(|j| h.lyapunov_rounding(p.b_pos(j), p.b_dir(j))).collect();
    let (mut floor, mut near_active) = (0.0, 0);
    for ((e, s), b) in rounding.iter().zip(lyap).zip(&sol.beta) {
        if *b < p.c_beta && *s <= KKT_CERT_TOL * lyap_scale {
            floor += p.c_beta * e;
            near_active += 1;
        } else {
            floor += b * e;
        }
    }
    let gap_floor_relative = floor / 1f64.max(p_obj.abs()).max(d_obj.abs());
    KktCertificate {
        dual_objective: d_obj,
        primal_objective: p_obj,
        gap_relative,
        residual_relative,
        alpha_residual,
        beta_residual,
        equality_residual,
        stationarity_residual,
        hessian_residual,
        certified: gap_relative <= KKT_CERT_TOL && residual_relative <= KKT_CERT_TOL,
        gap_floor_relative,
        near_active,
    }
}

/// zᵀQz over the non-zero variables of `sol` (α, β, γ and svec Z), from Q's entries.
fn quadratic_form(p: &ClassProblem, sol: &QpSolution) -> f64 {
    let n = p.dim;
    let mut z: Vec<(Var, f64)> = Vec::new();
    z.extend(sol.alpha.iter().enumerate().filter(|(_, a)| **a != 0.0).map(|(i, a)| (Var::A(i), *a)));
    z.extend(sol.beta.iter().enumerate().filter(|(_, b)| **b != 0.0).map(|(j, b)| (Var::B(j), *b)));
    z.extend(sol.gamma.iter().enumerate().filter(|(_, g)| **g != 0.0).map(|(c, g)| (Var::G(c), *g)));
    if sol.curvature.iter().any(|v| *v != 0.0) {
        let t = svec(n, &sol.curvature);
        z.extend(t.iter().enumerate().filter(|(_, t)| **t != 0.0).map(|(k, t)| (Var::Z(k), *t)));
    }
    let e = Entries::new(p);
    let rows: Vec<f64> = (0..z.len())
        .into_par_iter()
        .map(|r| {
            let (rv, zr) = z[r];
            let off: f64 = z[r + 1..].iter().map(|&(cv, zc)| entry(&e, rv, cv) * zc).sum();
            zr * (entry(&e, rv, rv) * zr + 2.0 * off)
        })
        .collect();
    rows.iter().sum()
}

/// The Hessian part of the residual (see the module documentation); `hess` is H(x*) of the model.
fn hessian_residual(p: &ClassProblem, sol: &QpSolution, hess: &[f64], amax: f64) -> f64 {
    let n = p.dim;
    let z_nonzero = sol.curvature.iter().any(|v| *v != 0.0);
    let Some(delta) = p.hessian_margin else {
        // The QP has no Z: a non-zero one is not a solution of it.
        return if z_nonzero { 1.0 } else { 0.0 };
    };
    let two_lam = 2.0 * p.precision;
    let hs = nalgebra::DMatrix::from_row_slice(n, n, hess);
    let hs = (&hs + hs.transpose()) * 0.5;
    let eig = hs.symmetric_eigenvalues();
    let scale = eig.iter().fold(two_lam, |m, e| m.max(e.abs()));
    let feasibility = (eig.max() + delta).max(0.0) / scale;
    if !z_nonzero {
        return feasibility;
    }
    let z = nalgebra::DMatrix::from_row_slice(n, n, &sol.curvature);
    let z = (&z + z.transpose()) * 0.5;
    let zeig = z.symmetric_eigenvalues();
    let zmax = zeig.max().max(1e-300);
    let psd = (-zeig.min()).max(0.0) / zmax;
    let tr_z = z.trace();
    let compl = if tr_z > 0.0 {
        // tr(Z (H + δI)) ≤ 0 for feasible H and Z ≽ 0; per unit of tr Z, relative to the scale.
        let tzs: f64 = (z.clone() * (&hs + nalgebra::DMatrix::identity(n, n) * delta)).trace();
        (tzs.abs() / (tr_z * scale)).min(two_lam * tr_z / amax)
    } else {
        0.0
    };
    max_nan([feasibility, psd, compl])
}
