//! Synthetic models for the benchmarks: random support vectors in a box, built straight into a
//! fixed-capacity [`Model`] (no training, no allocation, `no_std`). The host benches
//! (`asvm-core/benches`, `firmware-sim/benches`) and the bare-metal one
//! (`firmware-sim/m4-bench`), through `#[path]`, use this same file, so they measure the same
//! models.
#![allow(dead_code)]

use asvm_core::{BaseDs, Centre, Class, Model, Scalar};

/// splitmix64 ([`asvm_core::rng::splitmix64`]), as in the tests.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        asvm_core::rng::splitmix64(&mut self.0)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    /// A point of the box `centre ± half`.
    pub fn point<const N: usize>(&mut self, centre: &[f64; N], half: f64) -> [f64; N] {
        core::array::from_fn(|i| centre[i] + self.uniform(-half, half))
    }
    /// A random unit vector.
    pub fn unit<const N: usize>(&mut self) -> [f64; N] {
        loop {
            let v: [f64; N] = core::array::from_fn(|_| self.uniform(-1.0, 1.0));
            let n = libm::sqrt(v.iter().map(|a| a * a).sum::<f64>());
            if n > 0.1 && n <= 1.0 {
                return v.map(|a| a / n);
            }
        }
    }
}

/// Where the support vectors lie: the box `centre ± half`, kernel width `sigma`.
#[derive(Clone, Copy)]
pub struct Scene<const N: usize> {
    pub centre: [f64; N],
    pub half: f64,
    pub sigma: f64,
}

impl<const N: usize> Scene<N> {
    /// The unit box around the origin with σ = 0.3 (as the built-in examples).
    pub fn unit() -> Self {
        Scene { centre: [0.0; N], half: 1.0, sigma: 0.3 }
    }
}

/// −(BBᵀ + ½I) + skew: stable with P = I.
fn stable_matrix<const N: usize>(rng: &mut Rng) -> [[f64; N]; N] {
    let b: [[f64; N]; N] = core::array::from_fn(|_| core::array::from_fn(|_| rng.uniform(-1.0, 1.0)));
    let mut out = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..N {
            let mut spd = if i == j { 0.5 } else { 0.0 };
            for k in 0..N {
                spd += b[i][k] * b[j][k];
            }
            out[i][j] = -spd;
        }
    }
    for i in 0..N {
        for j in i + 1..N {
            let s = rng.uniform(-1.0, 1.0);
            out[i][j] += s;
            out[j][i] -= s;
        }
    }
    out
}

fn mat<T: Scalar, const N: usize>(a: &[[f64; N]; N]) -> [[T; N]; N] {
    a.map(|r| r.map(T::from_f64))
}

const LABELS: [&str; 8] = ["c0", "c1", "c2", "c3", "c4", "c5", "c6", "c7"];

/// A random symmetric positive semidefinite curvature Z = BBᵀ (B uniform in ±√(0.1/λ), so that
/// the term is of the size of a centre's), for kernel precision `lam`.
fn curvature<const N: usize>(rng: &mut Rng, lam: f64) -> [[f64; N]; N] {
    let s = libm::sqrt(0.1 / lam);
    let b: [[f64; N]; N] = core::array::from_fn(|_| core::array::from_fn(|_| rng.uniform(-s, s)));
    let mut z = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..=i {
            let v: f64 = b[i].iter().zip(&b[j]).map(|(p, q)| p * q).sum();
            z[i][j] = v;
            z[j][i] = v;
        }
    }
    z
}

/// A model of `counts.len()` classes (at most `M`), class m with `counts[m]` support vectors
/// (at most `S`), each class with a linear base DS (K ≥ 1) and a non-zero curvature Z (so that
/// the attractor's Hessian term is measured too). Every centre is both an α and a β support
/// vector (the most expensive kind), so no kernel term is skipped for its type. Z is drawn from
/// an RNG of its own, so that the rest of the model is what it was before the models had Z.
pub fn model<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize>(
    seed: u64,
    counts: &[usize],
    scene: &Scene<N>,
) -> Model<T, N, M, S, K> {
    let mut rng = Rng(seed);
    let mut m = Model::new(T::from_f64(0.05), T::from_f64(0.1));
    let precision = 1.0 / (2.0 * scene.sigma * scene.sigma);
    let mut eye = [[0.0; N]; N];
    for (i, r) in eye.iter_mut().enumerate() {
        r[i] = 1.0;
    }
    for (ci, &count) in counts.iter().enumerate().take(M) {
        let attractor = rng.point(&scene.centre, scene.half * 0.8);
        let a = stable_matrix::<N>(&mut rng);
        let Ok(base) = BaseDs::linear(mat::<T, N>(&a), mat::<T, N>(&eye)) else { break };
        let gamma: [f64; N] = core::array::from_fn(|_| rng.uniform(-0.2, 0.2));
        let Ok(mut class) = Class::new(
            LABELS[ci % LABELS.len()],
            attractor.map(T::from_f64),
            T::from_f64(precision),
            T::from_f64(rng.uniform(-0.5, 0.5)),
            gamma.map(T::from_f64),
            base,
        ) else {
            break;
        };
        for _ in 0..count.min(S) {
            let x = rng.point(&scene.centre, scene.half);
            let ay = rng.uniform(-2.0, 2.0);
            let beta = rng.uniform(0.01, 1.0);
            let v = rng.unit::<N>();
            let _ = class.push_centre(Centre::new(
                x.map(T::from_f64),
                T::from_f64(ay),
                T::from_f64(beta),
                v.map(T::from_f64),
            ));
        }
        let mut zr = Rng(rng.0 ^ 0x2C0F_FEE5_C0FF_EE52);
        class.curvature = mat::<T, N>(&curvature::<N>(&mut zr, precision));
        let _ = m.push_class(class);
    }
    m
}

/// `P` evaluation points in the scene's box (the benches cycle through them).
pub fn points<T: Scalar, const N: usize, const P: usize>(seed: u64, scene: &Scene<N>) -> [[T; N]; P] {
    let mut rng = Rng(seed ^ 0x5EED);
    core::array::from_fn(|_| rng.point(&scene.centre, scene.half).map(T::from_f64))
}
