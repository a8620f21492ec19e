//! Gaussian mixture over positions: seeded k-means++ initialisation, EM, BIC model selection and
//! log-sum-exp posteriors.
//!
//! Everything is plain `f64` on row-major `n × dim` data (`Vec<f64>` of length `n·dim`). Points are
//! few (a class has at most some thousands of samples) and `dim ≤ 8`, so dense loops are fine.

use asvm_core::rng::SplitMix;
use nalgebra::{Cholesky, DMatrix, DVector};

use super::BaseDsError;

/// One fitted Gaussian: prior, mean, regularised covariance.
#[derive(Debug, Clone)]
pub(crate) struct Gaussian {
    pub prior: f64,
    pub mean: DVector<f64>,
    pub cov: DMatrix<f64>,
}

/// EM settings (copied from `BaseDsOptions`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct EmSettings {
    pub max_iter: usize,
    pub tol: f64,
    pub cov_reg: f64,
    pub restarts: usize,
    pub seed: u64,
}

/// A fitted mixture with its log-likelihood and BIC.
#[derive(Debug, Clone)]
pub(crate) struct GmmFit {
    pub comps: Vec<Gaussian>,
    pub log_lik: f64,
    pub bic: f64,
    pub iterations: usize,
}

/// Precomputed log-density terms for fast evaluation: `log π_k − ½ log det Σ_k − (d/2) log 2π`
/// and the inverse Cholesky factor `L_k⁻¹` (row-major, lower triangular) so that the Mahalanobis
/// distance is `‖L_k⁻¹ (x − μ_k)‖²`.
#[derive(Debug, Clone)]
pub(crate) struct LogDensity {
    pub dim: usize,
    pub log_norm: Vec<f64>,
    pub means: Vec<f64>,
    pub linv: Vec<f64>,
}

impl LogDensity {
    /// Fails if a covariance is not positive definite or a prior is not positive and finite.
    pub(crate) fn new(
        dim: usize,
        comps: impl Iterator<Item = (f64, DVector<f64>, DMatrix<f64>)>,
    ) -> Result<Self, BaseDsError> {
        let mut log_norm = Vec::new();
        let mut means = Vec::new();
        let mut linv = Vec::new();
        for (k, (prior, mean, cov)) in comps.enumerate() {
            if mean.len() != dim || cov.nrows() != dim || cov.ncols() != dim {
                return Err(BaseDsError::DimensionMismatch {
                    what: "component mean/covariance",
                    expected: dim,
                    got: mean.len(),
                });
            }
            if !(prior > 0.0 && prior.is_finite()) {
                return Err(BaseDsError::BadComponent {
                    component: k,
                    reason: format!("prior {prior} is not positive and finite"),
                });
            }
            let sym = (&cov + cov.transpose()) * 0.5;
            let chol = Cholesky::new(sym).ok_or_else(|| BaseDsError::BadComponent {
                component: k,
                reason: "covariance is not positive definite".to_owned(),
            })?;
            let l = chol.l();
            let logdet: f64 = (0..dim).map(|i| l[(i, i)].ln()).sum::<f64>() * 2.0;
            let li = l.solve_lower_triangular(&DMatrix::identity(dim, dim)).ok_or_else(|| {
                BaseDsError::BadComponent { component: k, reason: "covariance Cholesky factor is singular".to_owned() }
            })?;
            log_norm.push(prior.ln() - 0.5 * logdet - 0.5 * dim as f64 * (2.0 * std::f64::consts::PI).ln());
            means.extend(mean.iter());
            for i in 0..dim {
                for j in 0..dim {
                    linv.push(li[(i, j)]);
                }
            }
        }
        Ok(Self { dim, log_norm, means, linv })
    }

    pub(crate) fn k(&self) -> usize {
        self.log_norm.len()
    }

    /// Writes `log π_k N(x | μ_k, Σ_k)` for every k into `out`.
    pub(crate) fn log_joint(&self, x: &[f64], out: &mut [f64], diff: &mut [f64]) {
        let d = self.dim;
        for (k, o) in out.iter_mut().enumerate().take(self.k()) {
            let mu = &self.means[k * d..(k + 1) * d];
            for i in 0..d {
                diff[i] = x[i] - mu[i];
            }
            let li = &self.linv[k * d * d..(k + 1) * d * d];
            let mut m2 = 0.0;
            for i in 0..d {
                let row = &li[i * d..i * d + i + 1];
                let mut s = 0.0;
                for j in 0..=i {
                    s += row[j] * diff[j];
                }
                m2 += s * s;
            }
            *o = self.log_norm[k] - 0.5 * m2;
        }
    }

    /// Posteriors `γ_k(x)` by log-sum-exp into `out` and returns `log Σ_k π_k N(x|k)`.
    ///
    /// Finite for every finite `x`: the largest log term is subtracted before exponentiating, so
    /// the largest weight is `exp(0) = 1` before normalisation and the denominator is `≥ 1`, even
    /// when every density underflows to 0 (far from all components the weights tend to a hard
    /// assignment instead of 0/0). For a non-finite `x` the weights are NaN.
    pub(crate) fn posteriors(&self, x: &[f64], out: &mut [f64], diff: &mut [f64]) -> f64 {
        self.log_joint(x, out, diff);
        let m = out.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !m.is_finite() {
            out.iter_mut().for_each(|g| *g = f64::NAN);
            return f64::NAN;
        }
        let mut s = 0.0;
        for g in out.iter_mut() {
            *g = (*g - m).exp();
            s += *g;
        }
        for g in out.iter_mut() {
            *g /= s;
        }
        m + s.ln()
    }
}

/// Number of distinct points (exact equality).
pub(crate) fn distinct_points(x: &[f64], dim: usize) -> usize {
    let mut rows: Vec<&[f64]> = x.chunks_exact(dim).collect();
    rows.sort_by(|a, b| {
        a.iter().zip(b.iter()).map(|(p, q)| p.total_cmp(q)).find(|o| o.is_ne()).unwrap_or(std::cmp::Ordering::Equal)
    });
    rows.dedup();
    rows.len()
}

/// Sample covariance of all points (ML, divided by n).
pub(crate) fn data_cov(x: &[f64], dim: usize) -> (DVector<f64>, DMatrix<f64>) {
    let n = x.len() / dim;
    let mut mean = DVector::zeros(dim);
    for row in x.chunks_exact(dim) {
        for i in 0..dim {
            mean[i] += row[i];
        }
    }
    mean /= n as f64;
    let mut cov = DMatrix::zeros(dim, dim);
    for row in x.chunks_exact(dim) {
        for i in 0..dim {
            for j in 0..dim {
                cov[(i, j)] += (row[i] - mean[i]) * (row[j] - mean[j]);
            }
        }
    }
    cov /= n as f64;
    (mean, cov)
}

/// Absolute covariance regularisation `cov_reg · tr(Σ_data)/dim` (scale-aware). Falls back to
/// `cov_reg` when all points coincide.
pub(crate) fn reg_scale(x: &[f64], dim: usize, cov_reg: f64) -> f64 {
    let (_, cov) = data_cov(x, dim);
    let v = cov.trace() / dim as f64;
    if v > 0.0 && v.is_finite() {
        cov_reg * v
    } else {
        cov_reg
    }
}

/// Number of free parameters of a `k`-component full-covariance mixture in `dim` dimensions.
pub(crate) fn n_params(k: usize, dim: usize) -> usize {
    (k - 1) + k * dim + k * dim * (dim + 1) / 2
}

fn sqdist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum()
}

/// k-means++ seeding (Arthur & Vassilvitskii 2007) followed by a few Lloyd iterations; returns
/// the hard labels.
fn kmeans_pp(x: &[f64], dim: usize, k: usize, rng: &mut SplitMix) -> Vec<usize> {
    let n = x.len() / dim;
    let row = |i: usize| &x[i * dim..(i + 1) * dim];
    let mut centres: Vec<f64> = Vec::with_capacity(k * dim);
    centres.extend_from_slice(row(rng.below(n)));
    let mut d2: Vec<f64> = (0..n).map(|i| sqdist(row(i), &centres[0..dim])).collect();
    while centres.len() < k * dim {
        let total: f64 = d2.iter().sum();
        let pick = if total > 0.0 {
            let r = rng.uniform() * total;
            let mut acc = 0.0;
            let mut pick = n - 1;
            for (i, &w) in d2.iter().enumerate() {
                acc += w;
                if acc > r && w > 0.0 {
                    pick = i;
                    break;
                }
            }
            // guard against rounding at the end of the scan landing on a zero-weight point
            if d2[pick] == 0.0 {
                pick = d2.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, _)| i).unwrap_or(0);
            }
            pick
        } else {
            rng.below(n)
        };
        let c0 = centres.len();
        centres.extend_from_slice(row(pick));
        for (i, di) in d2.iter_mut().enumerate() {
            *di = di.min(sqdist(row(i), &centres[c0..c0 + dim]));
        }
    }
    let mut labels = vec![0usize; n];
    for _ in 0..20 {
        let mut changed = false;
        for (i, l) in labels.iter_mut().enumerate() {
            let best = (0..k)
                .map(|c| (c, sqdist(row(i), &centres[c * dim..(c + 1) * dim])))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(c, _)| c)
                .unwrap_or(0);
            if best != *l {
                *l = best;
                changed = true;
            }
        }
        let mut sums = vec![0.0; k * dim];
        let mut counts = vec![0usize; k];
        for (i, &l) in labels.iter().enumerate() {
            counts[l] += 1;
            for j in 0..dim {
                sums[l * dim + j] += x[i * dim + j];
            }
        }
        for c in 0..k {
            if counts[c] > 0 {
                for j in 0..dim {
                    centres[c * dim + j] = sums[c * dim + j] / counts[c] as f64;
                }
            }
        }
        if !changed {
            break;
        }
    }
    labels
}

/// M-step from responsibilities `r` (row-major `n × k`). Components whose total responsibility is
/// below `1e-9·n` (or below one point's worth of support in the sense of being empty) are dropped.
fn m_step(x: &[f64], dim: usize, r: &[f64], k: usize, reg: f64) -> Vec<Gaussian> {
    let n = x.len() / dim;
    let mut out = Vec::with_capacity(k);
    for c in 0..k {
        let nk: f64 = (0..n).map(|i| r[i * k + c]).sum();
        if nk.is_nan() || nk <= 1e-9 * n as f64 {
            continue;
        }
        let mut mean = DVector::zeros(dim);
        for i in 0..n {
            let w = r[i * k + c];
            for j in 0..dim {
                mean[j] += w * x[i * dim + j];
            }
        }
        mean /= nk;
        let mut cov = DMatrix::zeros(dim, dim);
        for i in 0..n {
            let w = r[i * k + c];
            if w == 0.0 {
                continue;
            }
            for a in 0..dim {
                let da = x[i * dim + a] - mean[a];
                for b in a..dim {
                    cov[(a, b)] += w * da * (x[i * dim + b] - mean[b]);
                }
            }
        }
        for a in 0..dim {
            for b in a..dim {
                let v = cov[(a, b)] / nk;
                cov[(a, b)] = v;
                cov[(b, a)] = v;
            }
            cov[(a, a)] += reg;
        }
        out.push(Gaussian { prior: nk / n as f64, mean, cov });
    }
    out
}

fn density_of(dim: usize, comps: &[Gaussian]) -> Result<LogDensity, BaseDsError> {
    LogDensity::new(dim, comps.iter().map(|g| (g.prior, g.mean.clone(), g.cov.clone())))
}

/// E-step: responsibilities into `r` (`n × k`), returns the total log-likelihood.
fn e_step(x: &[f64], dim: usize, dens: &LogDensity, r: &mut Vec<f64>) -> f64 {
    let n = x.len() / dim;
    let k = dens.k();
    r.resize(n * k, 0.0);
    let mut diff = vec![0.0; dim];
    let mut ll = 0.0;
    for i in 0..n {
        ll += dens.posteriors(&x[i * dim..(i + 1) * dim], &mut r[i * k..(i + 1) * k], &mut diff);
    }
    ll
}

/// Fits a `k`-component mixture with `restarts` seeded EM runs and keeps the best likelihood.
/// `k` must not exceed the number of distinct points (checked by the caller). May return fewer
/// than `k` components if some die during EM.
pub(crate) fn fit_gmm(x: &[f64], dim: usize, k: usize, s: &EmSettings) -> Result<GmmFit, BaseDsError> {
    let n = x.len() / dim;
    let reg = reg_scale(x, dim, s.cov_reg);
    let mut best: Option<GmmFit> = None;
    // K = 1 has a unique EM fixed point from the all-ones responsibilities: one run suffices
    let restarts = if k == 1 { 1 } else { s.restarts.max(1) };
    for restart in 0..restarts {
        let mut rng = SplitMix::new(
            s.seed
                ^ (k as u64).wrapping_mul(0xA24B_AED4_963E_E407)
                ^ (restart as u64).wrapping_mul(0x9FB2_1C65_1E98_DF25),
        );
        let labels = if k == 1 { vec![0; n] } else { kmeans_pp(x, dim, k, &mut rng) };
        let mut r = vec![0.0; n * k];
        for (i, &l) in labels.iter().enumerate() {
            r[i * k + l] = 1.0;
        }
        let mut comps = m_step(x, dim, &r, k, reg);
        let mut prev = f64::NEG_INFINITY;
        let mut ll = f64::NEG_INFINITY;
        let mut iterations = 0;
        for it in 0..s.max_iter.max(1) {
            iterations = it + 1;
            let dens = density_of(dim, &comps)?;
            ll = e_step(x, dim, &dens, &mut r);
            if !ll.is_finite() {
                return Err(BaseDsError::NonFinite("EM log-likelihood"));
            }
            let kk = dens.k();
            comps = m_step(x, dim, &r, kk, reg);
            // EM never decreases the likelihood; stop when the per-point gain is below tol.
            if (ll - prev) < s.tol * n as f64 {
                break;
            }
            prev = ll;
        }
        // final likelihood of the returned parameters
        let dens = density_of(dim, &comps)?;
        let ll_final = e_step(x, dim, &dens, &mut r);
        let ll = if ll_final.is_finite() { ll_final } else { ll };
        let kk = comps.len();
        let bic = -2.0 * ll + n_params(kk, dim) as f64 * (n as f64).ln();
        let fit = GmmFit { comps, log_lik: ll, bic, iterations };
        if best.as_ref().is_none_or(|b| fit.log_lik > b.log_lik) {
            best = Some(fit);
        }
    }
    best.ok_or(BaseDsError::NonFinite("EM"))
}
