//! Shared helpers of the `base_ds_*` tests: synthetic demonstrations, RK4, a tiny RNG.
#![allow(dead_code, missing_docs)]

use asvm_train::base_ds::{BaseDsFit, Evaluator};

/// SplitMix64 ([`asvm_core::rng::splitmix64`], pinned by its reference outputs there) with the
/// tests' helpers.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    pub fn u64(&mut self) -> u64 {
        asvm_core::rng::splitmix64(&mut self.0)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// One RK4 step of `ẋ = f(x)`.
pub fn rk4_step(f: &dyn Fn(&[f64], &mut [f64]), x: &mut [f64], dt: f64) {
    let n = x.len();
    let mut k1 = vec![0.0; n];
    let mut k2 = vec![0.0; n];
    let mut k3 = vec![0.0; n];
    let mut k4 = vec![0.0; n];
    let mut tmp = vec![0.0; n];
    f(x, &mut k1);
    for i in 0..n {
        tmp[i] = x[i] + 0.5 * dt * k1[i];
    }
    f(&tmp, &mut k2);
    for i in 0..n {
        tmp[i] = x[i] + 0.5 * dt * k2[i];
    }
    f(&tmp, &mut k3);
    for i in 0..n {
        tmp[i] = x[i] + dt * k3[i];
    }
    f(&tmp, &mut k4);
    for i in 0..n {
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

/// A demonstration: positions and velocities sampled along one trajectory.
pub struct Demo {
    pub x: Vec<Vec<f64>>,
    pub xdot: Vec<Vec<f64>>,
}

/// Integrates `ẋ = f(x)` from `x0` with RK4 (`dt`), recording every `every`-th state and its
/// exact velocity, until `‖x − x*‖ < stop` or `t_max`.
pub fn demo(
    f: &dyn Fn(&[f64], &mut [f64]),
    x0: &[f64],
    attractor: &[f64],
    dt: f64,
    every: usize,
    stop: f64,
    t_max: f64,
) -> Demo {
    let mut x = x0.to_vec();
    let mut d = Demo { x: Vec::new(), xdot: Vec::new() };
    let mut v = vec![0.0; x.len()];
    let steps = (t_max / dt) as usize;
    for s in 0..steps {
        if s % every == 0 {
            f(&x, &mut v);
            d.x.push(x.clone());
            d.xdot.push(v.clone());
        }
        if dist(&x, attractor) < stop {
            break;
        }
        rk4_step(f, &mut x, dt);
    }
    d
}

pub fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt()
}

/// Concatenates demos.
pub fn stack(demos: &[&Demo]) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let mut x = Vec::new();
    let mut v = Vec::new();
    for d in demos {
        x.extend(d.x.iter().cloned());
        v.extend(d.xdot.iter().cloned());
    }
    (x, v)
}

/// Axis-aligned bounding box (lo, hi).
pub fn bbox(x: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let n = x[0].len();
    let mut lo = vec![f64::INFINITY; n];
    let mut hi = vec![f64::NEG_INFINITY; n];
    for p in x {
        for i in 0..n {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    (lo, hi)
}

/// A 2-D curved demonstration set: in latent coordinates `z`,
/// `ż = −z + 3 tanh(2 z₁) J z` (J the 90° rotation): the turning direction flips across `z₁ = 0`,
/// so trajectories are S-shaped, and `‖z‖` decreases monotonically; positions are
/// `x = x* + T z` with an anisotropic `T`, and the demos (starting at 160°…220° in `z`) move away
/// from x* in Euclidean distance for a while, so `P = I` is not a Lyapunov matrix of the data.
pub fn curved_2d() -> (Vec<Demo>, Vec<f64>) {
    let attractor = vec![1.0, -2.0];
    let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    // T = R(30°) diag(2, SY)
    const SY: f64 = 0.3;
    let t = [[2.0 * c, -SY * s], [2.0 * s, SY * c]];
    let det = t[0][0] * t[1][1] - t[0][1] * t[1][0];
    let tinv = [[t[1][1] / det, -t[0][1] / det], [-t[1][0] / det, t[0][0] / det]];
    let a = attractor.clone();
    let f = move |x: &[f64], out: &mut [f64]| {
        let e = [x[0] - a[0], x[1] - a[1]];
        let z = [tinv[0][0] * e[0] + tinv[0][1] * e[1], tinv[1][0] * e[0] + tinv[1][1] * e[1]];
        let w = 3.0 * (2.0 * z[0]).tanh();
        let zd = [-z[0] - w * z[1], -z[1] + w * z[0]];
        out[0] = t[0][0] * zd[0] + t[0][1] * zd[1];
        out[1] = t[1][0] * zd[0] + t[1][1] * zd[1];
    };
    let demos = (0..6)
        .map(|i| {
            let ang = (160.0 + 12.0 * i as f64).to_radians();
            let z0 = [ang.cos(), ang.sin()];
            let x0 =
                [attractor[0] + t[0][0] * z0[0] + t[0][1] * z0[1], attractor[1] + t[1][0] * z0[0] + t[1][1] * z0[1]];
            demo(&f, &x0, &attractor, 0.01, 4, 1e-3, 8.0)
        })
        .collect();
    (demos, attractor)
}

/// A 3-D curved set: `ż = −(1 + 0.8 z₁²) z + 2.5 tanh(2 z₃) (ω × z)`, `ω = (1, 1, 1)/√3`, positions
/// `x = x* + diag(1.5, 1, 0.7) z`.
pub fn curved_3d() -> (Vec<Demo>, Vec<f64>) {
    curved_3d_with(9, 20.0, 15.0, 30.0, 2.0)
}

/// [`curved_3d`] with `n` demos starting at azimuth `az0 + daz·i`, elevation `el0 + del·i` (°).
pub fn curved_3d_with(n: usize, az0: f64, daz: f64, el0: f64, del: f64) -> (Vec<Demo>, Vec<f64>) {
    let attractor = vec![0.5, 0.0, -1.0];
    let scale = [1.5, 1.0, 0.7];
    let w = 1.0 / 3f64.sqrt();
    let a = attractor.clone();
    let f = move |x: &[f64], out: &mut [f64]| {
        let z: Vec<f64> = (0..3).map(|i| (x[i] - a[i]) / scale[i]).collect();
        let rate = 1.0 + 0.8 * z[0] * z[0];
        let spin = 2.5 * (2.0 * z[2]).tanh();
        let cross = [w * (z[2] - z[1]), w * (z[0] - z[2]), w * (z[1] - z[0])];
        for i in 0..3 {
            out[i] = scale[i] * (-rate * z[i] + spin * cross[i]);
        }
    };
    let demos = (0..n)
        .map(|i| {
            let az = (az0 + daz * i as f64).to_radians();
            let el = (el0 + del * i as f64).to_radians();
            let z0 = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
            let x0: Vec<f64> = (0..3).map(|k| attractor[k] + scale[k] * z0[k]).collect();
            demo(&f, &x0, &attractor, 0.01, 4, 1e-3, 8.0)
        })
        .collect();
    (demos, attractor)
}

/// Integrates the fitted DS with RK4 from `n_starts` uniform starts in the box of `factor` times
/// the data's bounding box (same centre) and returns `(converged, worst final distance, max
/// steps used)`; a start converges when `‖x − x*‖ < tol`.
pub fn convergence(
    fit: &BaseDsFit,
    data: &[Vec<f64>],
    attractor: &[f64],
    n_starts: usize,
    factor: f64,
    tol: f64,
    seed: u64,
) -> (usize, f64, usize) {
    let ev: Evaluator = fit.evaluator().unwrap();
    let rep = fit.check_stability().unwrap();
    let (lo, hi) = bbox(data);
    let n = attractor.len();
    // step from the largest Frobenius norm of the A_k (bounds the local Lipschitz constant of the
    // linear part); horizon from the guaranteed decay rate of V (Lyapunov bound), so no start
    // may take longer than t_max
    let amax = fit.components.iter().map(|c| c.a.norm()).fold(0.0, f64::max);
    let dt = 0.05 / amax;
    let cond = (rep.p_max_eig / rep.p_min_eig).sqrt();
    let mut rng = Rng::new(seed);
    let starts: Vec<Vec<f64>> = (0..n_starts)
        .map(|_| {
            (0..n)
                .map(|i| {
                    let c = 0.5 * (lo[i] + hi[i]);
                    let h = 0.5 * factor * (hi[i] - lo[i]);
                    rng.range(c - h, c + h)
                })
                .collect()
        })
        .collect();
    let f = |x: &[f64], out: &mut [f64]| ev.velocity_into(x, attractor, out);
    let mut converged = 0;
    let mut worst: f64 = 0.0;
    let mut max_steps = 0;
    for x0 in starts {
        let e0 = dist(&x0, attractor);
        let t_max = 1.2 * 2.0 / rep.decay_rate * (e0 * cond / tol).max(1.0).ln() + 10.0 * dt;
        let steps = (t_max / dt).ceil() as usize;
        let mut x = x0.clone();
        let mut used = steps;
        for s in 0..steps {
            if dist(&x, attractor) < tol {
                used = s;
                break;
            }
            rk4_step(&f, &mut x, dt);
        }
        let d = dist(&x, attractor);
        max_steps = max_steps.max(used);
        worst = worst.max(d);
        if d < tol {
            converged += 1;
        }
    }
    (converged, worst, max_steps)
}
