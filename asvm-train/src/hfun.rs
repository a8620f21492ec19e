//! The trainer's own f64 evaluation of h, ∇h and the Hessian of h for any dimension: used for the
//! working set's KKT checks, the fit checks and the bias. (The run-time evaluator is
//! `asvm-core`'s; tests check that the two agree.)

/// h of one class in expanded form: a bias, kernel centres and the attractor term.
#[derive(Debug, Clone)]
pub struct HFunction {
    /// State dimension.
    pub dim: usize,
    /// λ = 1/(2σ²).
    pub precision: f64,
    /// b.
    pub bias: f64,
    /// Support vectors: position, α·y, β, unit velocity.
    pub centres: Vec<(Vec<f64>, f64, f64, Vec<f64>)>,
    /// x*.
    pub attractor: Vec<f64>,
    /// γ.
    pub gamma: Vec<f64>,
    /// Z, the multipliers of the Hessian constraint H(x*) ≼ −δI (row-major N × N, symmetric
    /// positive semidefinite; all 0 when the constraint is inactive). Its term is
    /// −k(x, x*)·(4λ² dᵀZd − 2λ tr Z) with d = x − x*.
    pub curvature: Vec<f64>,
    /// Each term is k(x, c)·(a + 2λ dᵀw) with w = β v̂, or w = −γ at the attractor.
    terms: Vec<(Vec<f64>, f64, Vec<f64>)>,
}

impl HFunction {
    /// h from its parts.
    pub fn new(
        precision: f64,
        bias: f64,
        centres: Vec<(Vec<f64>, f64, f64, Vec<f64>)>,
        attractor: Vec<f64>,
        gamma: Vec<f64>,
    ) -> Self {
        let terms = centres
            .iter()
            .map(|(x, ay, b, v)| (x.clone(), *ay, v.iter().map(|vi| b * vi).collect()))
            .chain(std::iter::once((attractor.clone(), 0.0, gamma.iter().map(|g| -g).collect())))
            .collect();
        let n = attractor.len();
        HFunction { dim: n, precision, bias, centres, attractor, gamma, curvature: vec![0.0; n * n], terms }
    }

    /// The same h with curvature multipliers Z (row-major N × N, symmetrised here).
    pub fn with_curvature(mut self, z: &[f64]) -> Self {
        let n = self.dim;
        assert_eq!(z.len(), n * n, "Z must be N × N");
        for i in 0..n {
            for j in 0..n {
                self.curvature[i * n + j] = 0.5 * (z[i * n + j] + z[j * n + i]);
            }
        }
        self
    }

    /// Whether Z has a non-zero entry.
    pub fn has_curvature(&self) -> bool {
        self.curvature.iter().any(|z| *z != 0.0)
    }

    /// Parts of the curvature term at x: d = x − x*, u = 4λ² dᵀZd − 2λ tr Z, Zd and k(x, x*).
    fn curvature_parts(&self, x: &[f64]) -> (Vec<f64>, f64, Vec<f64>, f64) {
        let n = self.dim;
        let lam = self.precision;
        let d: Vec<f64> = (0..n).map(|i| x[i] - self.attractor[i]).collect();
        let zd: Vec<f64> = (0..n).map(|i| (0..n).map(|j| self.curvature[i * n + j] * d[j]).sum()).collect();
        let dzd: f64 = (0..n).map(|i| d[i] * zd[i]).sum();
        let tr: f64 = (0..n).map(|i| self.curvature[i * n + i]).sum();
        let u = 4.0 * lam * lam * dzd - 2.0 * lam * tr;
        let k = (-lam * d.iter().map(|a| a * a).sum::<f64>()).exp();
        (d, u, zd, k)
    }

    fn terms(&self) -> impl Iterator<Item = (&[f64], f64, &[f64])> + '_ {
        self.terms.iter().map(|(c, a, w)| (c.as_slice(), *a, w.as_slice()))
    }

    /// h(x) − b, and ∇h(x) into `grad`.
    pub fn value_grad_no_bias(&self, x: &[f64], grad: &mut [f64]) -> f64 {
        let lam = self.precision;
        grad.iter_mut().for_each(|g| *g = 0.0);
        let mut h = 0.0;
        let mut d = vec![0.0; self.dim];
        for (c, a, w) in self.terms() {
            let mut r2 = 0.0;
            let mut s = 0.0;
            for i in 0..self.dim {
                d[i] = x[i] - c[i];
                r2 += d[i] * d[i];
                s += d[i] * w[i];
            }
            let k = (-lam * r2).exp();
            if k == 0.0 {
                continue;
            }
            let coef = a + 2.0 * lam * s;
            h += k * coef;
            for i in 0..self.dim {
                grad[i] += 2.0 * lam * k * (w[i] - d[i] * coef);
            }
        }
        if self.has_curvature() {
            // −k·u, gradient −k·(8λ² Zd − 2λ d u).
            let (d, u, zd, k) = self.curvature_parts(x);
            h -= k * u;
            for i in 0..self.dim {
                grad[i] -= k * (8.0 * lam * lam * zd[i] - 2.0 * lam * d[i] * u);
            }
        }
        h
    }

    /// h(x) and ∇h(x).
    pub fn value_grad(&self, x: &[f64]) -> (f64, Vec<f64>) {
        let mut g = vec![0.0; self.dim];
        let h = self.value_grad_no_bias(x, &mut g) + self.bias;
        (h, g)
    }

    /// A rounding bound of v̂ᵀ∇h(x) as [`Self::value_grad`] computes it: ε times the sum of the
    /// sizes of the terms it adds (each term's value carries a relative error of a few ε, and the
    /// sum loses at most ε of every partial sum). Where ∇h is a sum of large terms that cancel
    /// (dense data at large C: terms C·2λ cancelling to v̂ᵀ∇h of order √(2λ)), this is the
    /// accuracy f64 gives a Lyapunov value.
    pub fn lyapunov_rounding(&self, x: &[f64], v: &[f64]) -> f64 {
        let lam = self.precision;
        let mut size = 0.0;
        let mut d = vec![0.0; self.dim];
        for (c, a, w) in self.terms() {
            let (mut r2, mut s, mut wv, mut dv) = (0.0, 0.0, 0.0, 0.0);
            for i in 0..self.dim {
                d[i] = x[i] - c[i];
                r2 += d[i] * d[i];
                s += d[i] * w[i];
                wv += (w[i] * v[i]).abs();
                dv += (d[i] * v[i]).abs();
            }
            let k = (-lam * r2).exp();
            let coef = a.abs() + 2.0 * lam * s.abs();
            size += 2.0 * lam * k * (wv + dv * coef);
        }
        if self.has_curvature() {
            let (d, u, zd, k) = self.curvature_parts(x);
            let l2 = lam * lam;
            size += k
                * (0..self.dim)
                    .map(|i| v[i].abs() * (8.0 * l2 * zd[i].abs() + 2.0 * lam * (d[i] * u).abs()))
                    .sum::<f64>();
        }
        f64::EPSILON * size
    }

    /// The Hessian of h at x (row-major, dim × dim):
    /// Σ 2λk[−c I + 2λ c d dᵀ − 2λ(w dᵀ + d wᵀ)] over terms with coefficient c = a + 2λ dᵀw.
    pub fn hessian(&self, x: &[f64]) -> Vec<f64> {
        let n = self.dim;
        let lam = self.precision;
        let mut hs = vec![0.0; n * n];
        let mut d = vec![0.0; n];
        for (c, a, w) in self.terms() {
            let mut r2 = 0.0;
            let mut s = 0.0;
            for i in 0..n {
                d[i] = x[i] - c[i];
                r2 += d[i] * d[i];
                s += d[i] * w[i];
            }
            let k = (-lam * r2).exp();
            let coef = a + 2.0 * lam * s;
            for i in 0..n {
                for j in 0..n {
                    let eye = if i == j { 1.0 } else { 0.0 };
                    hs[i * n + j] += 2.0
                        * lam
                        * k
                        * (-coef * eye + 2.0 * lam * coef * d[i] * d[j] - 2.0 * lam * (w[i] * d[j] + d[i] * w[j]));
                }
            }
        }
        if self.has_curvature() {
            // −k[8λ²Z − 2λuI − 2λ(d∇uᵀ + ∇u dᵀ) + 4λ²u ddᵀ] with ∇u = 8λ² Zd.
            let (d, u, zd, k) = self.curvature_parts(x);
            let l2 = lam * lam;
            for i in 0..n {
                for j in 0..n {
                    let eye = if i == j { 1.0 } else { 0.0 };
                    let gu_i = 8.0 * l2 * zd[i];
                    let gu_j = 8.0 * l2 * zd[j];
                    hs[i * n + j] -= k
                        * (8.0 * l2 * self.curvature[i * n + j]
                            - 2.0 * lam * u * eye
                            - 2.0 * lam * (d[i] * gu_j + gu_i * d[j])
                            + 4.0 * l2 * u * d[i] * d[j]);
                }
            }
        }
        hs
    }

    /// An upper bound of the spectral norm of the Hessian of h over the ball of radius `rho`
    /// about `p`: a Lipschitz constant of ∇h there.
    ///
    /// With t = λ‖x − c‖², each term's Hessian is bounded by derivatives of the kernel
    /// k = e^{−t}: ‖∇²(a k)‖ ≤ |a| λ e^{−t}(2 + 4t), ‖∇²(2λ dᵀw k)‖ = ‖∇³k\[w\]‖ ≤
    /// ‖w‖ λ^{3/2} e^{−t}(8 t^{3/2} + 12 t^{1/2}), and the curvature term, −Σ Z_ij ∂_i∂_j k,
    /// ≤ ‖Z‖_* λ² e^{−t}(16t² + 48t + 12). Splitting e^{−t} = e^{−t/2}·e^{−t/2} and
    /// t^k e^{−t/2} ≤ (2k/e)^k bounds each over all x with ‖x − c‖ ≥ r by a constant times
    /// e^{−λr²/2}, and r is at least ‖p − c‖ − ρ in the ball.
    pub fn hessian_bound(&self, p: &[f64], rho: f64) -> f64 {
        let lam = self.precision;
        let e = std::f64::consts::E;
        let c2 = lam * (2.0 + 8.0 / e);
        let c3 = lam.powf(1.5) * (8.0 * (3.0 / e).powf(1.5) + 12.0 / e.sqrt());
        let c4 = lam * lam * (16.0 * (4.0 / e).powi(2) + 96.0 / e + 12.0);
        let tail = |c: &[f64]| {
            let r = (c.iter().zip(p).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt() - rho).max(0.0);
            (-0.5 * lam * r * r).exp()
        };
        let mut bound = 0.0;
        for (c, a, w) in self.terms() {
            let wn = w.iter().map(|v| v * v).sum::<f64>().sqrt();
            bound += (a.abs() * c2 + wn * c3) * tail(c);
        }
        if self.has_curvature() {
            // The nuclear norm of Z, at most √N times its Frobenius norm.
            let fro = self.curvature.iter().map(|z| z * z).sum::<f64>().sqrt();
            bound += (self.dim as f64).sqrt() * fro * c4 * tail(&self.attractor);
        }
        bound
    }

    /// Whether ∇h has no zero in the ball of radius `rho` about `p`, proven by
    /// ‖∇h(p)‖ > ρ·[`HFunction::hessian_bound`] (with a relative allowance of 1e-9 for rounding).
    pub fn gradient_nonzero_in_ball(&self, p: &[f64], rho: f64) -> bool {
        let (_, g) = self.value_grad(p);
        let gn = g.iter().map(|v| v * v).sum::<f64>().sqrt();
        gn > rho * self.hessian_bound(p, rho) * (1.0 + 1e-9)
    }
}

#[cfg(test)]
mod tests {
    use super::HFunction;

    /// A Lyapunov value made of large cancelling terms (β = ±C at centres closer than σ, as on
    /// dense data at large C), summed in two orders: the two differ by rounding alone, which
    /// [`HFunction::lyapunov_rounding`] bounds; on a value with no cancellation the bound is a few
    /// ulps of it.
    #[test]
    fn lyapunov_rounding_bounds_the_rounding_of_cancelling_sums() {
        let (sigma, c) = (0.012_f64, 1000.0);
        let lam = 1.0 / (2.0 * sigma * sigma);
        let mut state = 0x9E37_79B9_7F4A_7C15_u64;
        let mut u = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let centres: Vec<(Vec<f64>, f64, f64, Vec<f64>)> = (0..400)
            .map(|i| {
                let x = vec![0.3 * sigma * (u() - 0.5), 0.3 * sigma * (u() - 0.5)];
                let a = u() * 2.0 * std::f64::consts::PI;
                (x, 0.0, if i % 2 == 0 { c } else { c * (1.0 - 1e-3 * u()) }, vec![a.cos(), a.sin()])
            })
            .collect();
        let reversed: Vec<_> = centres.iter().rev().cloned().collect();
        let h = HFunction::new(lam, 0.0, centres, vec![1.0, 1.0], vec![0.0, 0.0]);
        let hr = HFunction::new(lam, 0.0, reversed, vec![1.0, 1.0], vec![0.0, 0.0]);
        let (mut worst, mut most) = (0.0_f64, 0.0_f64);
        for _ in 0..200 {
            let x = [0.5 * sigma * (u() - 0.5), 0.5 * sigma * (u() - 0.5)];
            let a = u() * 2.0 * std::f64::consts::PI;
            let v = [a.cos(), a.sin()];
            let lyap = |h: &HFunction| {
                let (_, g) = h.value_grad(&x);
                v[0] * g[0] + v[1] * g[1]
            };
            let (l1, l2) = (lyap(&h), lyap(&hr));
            let bound = h.lyapunov_rounding(&x, &v);
            assert!(bound > 0.0 && (l1 - l2).abs() <= bound, "orders differ by {:e}, bound {bound:e}", l1 - l2);
            worst = worst.max((l1 - l2).abs() / bound);
            most = most.max(bound / l1.abs().max(1e-300));
        }
        // The terms (C·2λ ≈ 7e6) cancel: the bound is many ulps of the value itself.
        assert!(most > 1e3 * f64::EPSILON, "bound/value at most {most:e}");
        assert!(worst > 0.0, "the two orders never differed: the test does not exercise rounding");

        // One centre, no cancellation: a few ulps of the value.
        let one =
            HFunction::new(lam, 0.0, vec![(vec![0.0, 0.0], 0.0, c, vec![1.0, 0.0])], vec![1.0, 1.0], vec![0.0, 0.0]);
        let (x, v) = ([0.2 * sigma, 0.1 * sigma], [1.0, 0.0]);
        let (_, g) = one.value_grad(&x);
        let b = one.lyapunov_rounding(&x, &v);
        assert!(b <= 4.0 * f64::EPSILON * g[0].abs() && b > 0.0, "bound {b:e} for a value {:e}", g[0]);
    }
}
