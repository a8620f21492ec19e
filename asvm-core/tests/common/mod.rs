//! Random models and an independent f64 reference of h and ∇h, written from the formulas of
//! `docs/method.md` §2 and of the curvature term in `docs/model-format.md`, term
//! by term (not through the crate's code path).
#![allow(dead_code)]

use asvm_core::{BaseDs, Centre, Class, Component, Model};

pub type M3<T> = Model<T, 3, 4, 64, 4>;
pub type M2<T> = Model<T, 2, 4, 64, 4>;

/// splitmix64 ([`asvm_core::rng::splitmix64`]) with the tests' helpers: no RNG crate.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        asvm_core::rng::splitmix64(&mut self.0)
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    pub fn point<const N: usize>(&mut self, lo: f64, hi: f64) -> [f64; N] {
        core::array::from_fn(|_| self.uniform(lo, hi))
    }
    pub fn unit<const N: usize>(&mut self) -> [f64; N] {
        loop {
            let v: [f64; N] = self.point(-1.0, 1.0);
            let n = v.iter().map(|a| a * a).sum::<f64>().sqrt();
            if n > 0.1 && n <= 1.0 {
                return v.map(|a| a / n);
            }
        }
    }
}

/// A random stable matrix: −(SPD) + skew, so AᵀI + IA = −2·SPD ≺ 0 with P = I.
pub fn stable_matrix<const N: usize>(rng: &mut Rng) -> [[f64; N]; N] {
    let b: [[f64; N]; N] = core::array::from_fn(|_| rng.point(-1.0, 1.0));
    let mut out = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..N {
            let spd: f64 = (0..N).map(|k| b[i][k] * b[j][k]).sum::<f64>() + if i == j { 0.5 } else { 0.0 };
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

pub fn identity<const N: usize>() -> [[f64; N]; N] {
    core::array::from_fn(|i| core::array::from_fn(|j| if i == j { 1.0 } else { 0.0 }))
}

/// A random class with `s` centres around the unit box.
pub fn random_class<const N: usize, const S: usize, const K: usize>(
    rng: &mut Rng,
    label: &str,
    s: usize,
    lpv_components: usize,
) -> Class<f64, N, S, K> {
    let attractor = rng.point(-1.0, 1.0);
    let precision = rng.uniform(0.5, 20.0);
    let base = if lpv_components == 0 {
        BaseDs::linear(stable_matrix(rng), identity()).unwrap()
    } else {
        let prior = 1.0 / lpv_components as f64;
        let comps: Vec<Component<f64, N>> = (0..lpv_components)
            .map(|_| {
                let mut l = [[0.0; N]; N];
                for i in 0..N {
                    l[i][i] = rng.uniform(0.1, 0.6);
                    for j in 0..i {
                        l[i][j] = rng.uniform(-0.2, 0.2);
                    }
                }
                Component::new(prior, rng.point(-1.5, 1.5), l, stable_matrix(rng))
            })
            .collect();
        BaseDs::lpv(identity(), &comps).unwrap()
    };
    let mut c = Class::new(label, attractor, precision, rng.uniform(-1.0, 1.0), rng.point(-0.5, 0.5), base).unwrap();
    let centres: Vec<Centre<f64, N>> = (0..s)
        .map(|i| {
            let beta = if i % 2 == 0 { rng.uniform(0.0, 1.0) } else { 0.0 };
            let ay = if i % 3 == 0 { 0.0 } else { rng.uniform(-2.0, 2.0) };
            Centre::new(rng.point(-1.5, 1.5), ay, beta, rng.unit())
        })
        .collect();
    c.set_centres(&centres).unwrap();
    c
}

/// A random symmetric positive semidefinite Z = BBᵀ for kernel precision `lam`, scaled so that
/// the curvature term is about as large as the others (|Z| ~ 1/λ), rank `rank` (≤ N).
pub fn random_curvature<const N: usize>(rng: &mut Rng, lam: f64, rank: usize) -> [[f64; N]; N] {
    let s = (0.5 / lam).sqrt();
    let b: [[f64; N]; N] =
        core::array::from_fn(|_| core::array::from_fn(|k| if k < rank { rng.uniform(-s, s) } else { 0.0 }));
    let mut z = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..=i {
            let v: f64 = (0..N).map(|k| b[i][k] * b[j][k]).sum();
            z[i][j] = v;
            z[j][i] = v;
        }
    }
    z
}

/// Gives every class but the first a random PSD curvature Z (of rank 1 to N), drawn from its own
/// RNG so that the rest of the model (and models of other tests with the same seed) is unchanged.
pub fn curve_model<const N: usize, const M: usize, const S: usize, const K: usize>(
    m: &mut Model<f64, N, M, S, K>,
    seed: u64,
) {
    let mut rng = Rng(seed ^ 0xC0C0_A7A7_5EED_0001);
    for (i, c) in m.classes.iter_mut().enumerate().skip(1) {
        let rank = 1 + (i + seed as usize) % N;
        c.curvature = random_curvature(&mut rng, c.precision(), rank);
    }
}

pub fn random_model<const N: usize, const M: usize, const S: usize, const K: usize>(
    seed: u64,
    classes: usize,
    lpv_components: usize,
) -> Model<f64, N, M, S, K> {
    let mut rng = Rng(seed);
    let mut m = Model::new(rng.uniform(0.01, 0.3), rng.uniform(0.05, 0.3));
    for c in 0..classes {
        let s = 1 + (rng.next_u64() % (S as u64 - 1)) as usize;
        m.push_class(random_class(&mut rng, &format!("c{c}"), s, lpv_components)).unwrap();
    }
    m
}

/// h(x) and ∇h(x) straight from the formulas, separating α, β, γ and Z terms (f64); the third
/// value is the sum of the absolute values of h's terms.
pub fn reference_h_grad<const N: usize, const S: usize, const K: usize>(
    c: &Class<f64, N, S, K>,
    x: &[f64; N],
) -> (f64, [f64; N], f64) {
    let lam = c.precision();
    let kern = |a: &[f64], b: &[f64]| (-lam * a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>()).exp();
    let mut h = c.bias;
    let mut g = [0.0; N];
    let mut scale = c.bias.abs();
    for s in c.centres() {
        let k = kern(x, &s.x);
        let d: Vec<f64> = (0..N).map(|i| x[i] - s.x[i]).collect();
        // α term: α y k(x, x_i); ∇ = −2λ α y k (x − x_i)
        h += s.ay * k;
        for i in 0..N {
            g[i] += -2.0 * lam * s.ay * k * d[i];
        }
        // β term: 2λ β k (x − x_j)ᵀ v̂; ∇ = 2λ β k [v̂ − 2λ (x − x_j)((x − x_j)ᵀ v̂)]
        let dv: f64 = (0..N).map(|i| d[i] * s.v[i]).sum();
        h += 2.0 * lam * s.beta * k * dv;
        for i in 0..N {
            g[i] += 2.0 * lam * s.beta * k * (s.v[i] - 2.0 * lam * d[i] * dv);
        }
        scale += (s.ay * k).abs() + (2.0 * lam * s.beta * k * dv).abs();
    }
    let k = kern(x, &c.attractor);
    let d: Vec<f64> = (0..N).map(|i| x[i] - c.attractor[i]).collect();
    let dg: f64 = (0..N).map(|i| d[i] * c.gamma[i]).sum();
    h -= 2.0 * lam * k * dg;
    for i in 0..N {
        g[i] -= 2.0 * lam * k * (c.gamma[i] - 2.0 * lam * d[i] * dg);
    }
    scale += (2.0 * lam * k * dg).abs();
    // Z term: h_Z = −k (4λ² dᵀZd − 2λ tr Z); ∇h_Z = −k [8λ² Zd − 2λ d (4λ² dᵀZd − 2λ tr Z)]
    let z = &c.curvature;
    let zd: Vec<f64> = (0..N).map(|i| (0..N).map(|j| z[i][j] * d[j]).sum()).collect();
    let dzd: f64 = (0..N).map(|i| d[i] * zd[i]).sum();
    let tr: f64 = (0..N).map(|i| z[i][i]).sum();
    let inner = 4.0 * lam * lam * dzd - 2.0 * lam * tr;
    h -= k * inner;
    for i in 0..N {
        g[i] -= k * (8.0 * lam * lam * zd[i] - 2.0 * lam * d[i] * inner);
    }
    scale += (k * 4.0 * lam * lam * dzd).abs() + (k * 2.0 * lam * tr).abs();
    (h, g, scale)
}
