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
        HFunction { dim: attractor.len(), precision, bias, centres, attractor, gamma, terms }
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
        h
    }

    /// h(x) and ∇h(x).
    pub fn value_grad(&self, x: &[f64]) -> (f64, Vec<f64>) {
        let mut g = vec![0.0; self.dim];
        let h = self.value_grad_no_bias(x, &mut g) + self.bias;
        (h, g)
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
        hs
    }
}
