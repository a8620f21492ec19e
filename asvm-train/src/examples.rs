//! Built-in demonstration data: several attractors, each approached by demonstrations that
//! follow a closed-form, globally stable dynamical system, straight or curved, in 2-D or 3-D,
//! with optional noise, from a seed. No third-party data set is shipped.
//!
//! The curved systems are ẋ = −κ R(φ(x)) (x − x*), a rotation R of the straight flow by an angle
//! that varies over space: φ = φ₀ sin(ν·θ + θ₀)·min(1, ‖x − x*‖/ℓ) with θ the bearing from x*.
//! Since |φ| < π/2, d/dt ½‖x − x*‖² = −κ‖x − x*‖² cos φ (plus a non-negative term in 3-D) < 0:
//! every demonstration converges to its attractor, yet no single linear system reproduces it.

use crate::data::{ClassData, Dataset, Demo};

/// Which built-in set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExampleKind {
    /// 2-D, four attractors, curved demonstrations.
    Curved2d,
    /// 2-D, four attractors, straight-line demonstrations.
    Straight2d,
    /// 3-D, three attractors, curved demonstrations.
    Curved3d,
    /// 3-D, three attractors, straight demonstrations.
    Straight3d,
}

impl ExampleKind {
    /// All kinds with their CLI names.
    pub const ALL: [(&'static str, ExampleKind); 4] = [
        ("curved-2d", ExampleKind::Curved2d),
        ("straight-2d", ExampleKind::Straight2d),
        ("curved-3d", ExampleKind::Curved3d),
        ("straight-3d", ExampleKind::Straight3d),
    ];

    /// The kind named `s`.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.iter().find(|(n, _)| *n == s).map(|(_, k)| *k)
    }

    /// State dimension.
    pub fn dim(self) -> usize {
        match self {
            ExampleKind::Curved2d | ExampleKind::Straight2d => 2,
            _ => 3,
        }
    }

    fn curved(self) -> bool {
        matches!(self, ExampleKind::Curved2d | ExampleKind::Curved3d)
    }
}

/// Generator settings with defaults.
#[derive(Debug, Clone)]
pub struct ExampleOptions {
    /// Demonstrations per class (default 5).
    pub demos: usize,
    /// Samples per demonstration, the last one at rest on the attractor (default 100).
    pub samples: usize,
    /// Standard deviation of Gaussian noise added to positions, relative to the scene size,
    /// and to velocities, relative to their speed (default 0).
    pub noise: f64,
    /// Seed (default 1).
    pub seed: u64,
}

/// Most points a generated set may have (classes × demos × samples): beyond it the generator
/// would allocate without bound.
pub const MAX_EXAMPLE_POINTS: usize = 10_000_000;

impl ExampleOptions {
    /// Checks the options for `kind` before anything is generated: at least one demonstration of
    /// at least two samples, a finite non-negative noise, at most [`MAX_EXAMPLE_POINTS`] points.
    pub fn validate(&self, kind: ExampleKind) -> crate::error::Result<()> {
        use crate::error::TrainError;
        if self.demos == 0 || self.samples < 2 || !(self.noise.is_finite() && self.noise >= 0.0) {
            return Err(TrainError::Parameter("--demos ≥ 1, --samples ≥ 2 and --noise ≥ 0 are required".into()));
        }
        let classes = attractors(kind).len();
        if self.demos.saturating_mul(self.samples).saturating_mul(classes) > MAX_EXAMPLE_POINTS {
            return Err(TrainError::Parameter(format!(
                "{} demos × {} samples × {classes} classes is more than {MAX_EXAMPLE_POINTS} points",
                self.demos, self.samples
            )));
        }
        Ok(())
    }
}

impl Default for ExampleOptions {
    fn default() -> Self {
        ExampleOptions { demos: 5, samples: 100, noise: 0.0, seed: 1 }
    }
}

/// The seeded generator of the examples (splitmix64 with Box–Muller normals), shared with the
/// robot simulation: deterministic across platforms.
pub use firmware_sim::plant::SplitMix;

/// One attractor of a scene and where its demonstrations start.
#[derive(Debug, Clone)]
pub struct Attractor {
    /// Label.
    pub label: &'static str,
    /// x*.
    pub at: Vec<f64>,
    /// Unit direction pointing away from the scene centre: demos start on that side.
    pub outward: Vec<f64>,
    /// Curvature parameters (φ₀, ν, θ₀).
    pub curl: (f64, f64, f64),
    /// Rotation axis (3-D).
    pub axis: Vec<f64>,
}

/// The attractors of a scene.
pub fn attractors(kind: ExampleKind) -> Vec<Attractor> {
    let curl = |p: f64, n: f64, t: f64| if kind.curved() { (p, n, t) } else { (0.0, 0.0, 0.0) };
    if kind.dim() == 2 {
        let pts = [("a", [1.0, 0.0]), ("b", [0.0, 1.0]), ("c", [-1.0, 0.0]), ("d", [0.0, -1.0])];
        pts.iter()
            .enumerate()
            .map(|(i, (l, p))| Attractor {
                label: l,
                at: p.to_vec(),
                outward: p.to_vec(),
                curl: curl(0.9, 2.0, 0.7 * i as f64),
                axis: vec![],
            })
            .collect()
    } else {
        let s3 = 3f64.sqrt() / 2.0;
        let pts = [("a", [1.0, 0.0, 0.0]), ("b", [-0.5, s3, 0.0]), ("c", [-0.5, -s3, 0.0])];
        pts.iter()
            .enumerate()
            .map(|(i, (l, p))| Attractor {
                label: l,
                at: vec![p[0] * 0.8, p[1] * 0.8, 0.1 * i as f64],
                outward: p.to_vec(),
                curl: curl(0.9, 2.0, 0.9 * i as f64),
                axis: {
                    let a = [0.3 * p[1], -0.3 * p[0], 1.0];
                    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                    a.iter().map(|v| v / n).collect()
                },
            })
            .collect()
    }
}

/// The closed-form DS of attractor `a` at x: −κ R(φ) (x − x*).
pub fn velocity(a: &Attractor, x: &[f64]) -> Vec<f64> {
    const KAPPA: f64 = 1.5;
    const ELL: f64 = 0.3;
    let e: Vec<f64> = x.iter().zip(&a.at).map(|(p, q)| p - q).collect();
    let r = e.iter().map(|v| v * v).sum::<f64>().sqrt();
    let (p0, nu, t0) = a.curl;
    let theta = e[1].atan2(e[0]);
    let phi = p0 * (nu * theta + t0).sin() * (r / ELL).min(1.0);
    let (c, s) = (phi.cos(), phi.sin());
    let re = if e.len() == 2 {
        vec![c * e[0] - s * e[1], s * e[0] + c * e[1]]
    } else {
        // Rodrigues: R e = e cos φ + (u × e) sin φ + u (uᵀe)(1 − cos φ).
        let u = &a.axis;
        let ue = u[0] * e[0] + u[1] * e[1] + u[2] * e[2];
        let cr = [u[1] * e[2] - u[2] * e[1], u[2] * e[0] - u[0] * e[2], u[0] * e[1] - u[1] * e[0]];
        (0..3).map(|i| e[i] * c + cr[i] * s + u[i] * ue * (1.0 - c)).collect()
    };
    re.iter().map(|v| -KAPPA * v).collect()
}

fn rk4(a: &Attractor, x: &[f64], dt: f64) -> Vec<f64> {
    let add = |p: &[f64], k: &[f64], h: f64| p.iter().zip(k).map(|(u, v)| u + h * v).collect::<Vec<f64>>();
    let k1 = velocity(a, x);
    let k2 = velocity(a, &add(x, &k1, dt / 2.0));
    let k3 = velocity(a, &add(x, &k2, dt / 2.0));
    let k4 = velocity(a, &add(x, &k3, dt));
    (0..x.len()).map(|i| x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])).collect()
}

/// A start point on the outward side of attractor `a`: within ±50° of its outward direction, at
/// distance 0.6 to 0.9.
fn start(a: &Attractor, rng: &mut SplitMix, k: usize, demos: usize) -> Vec<f64> {
    let frac = if demos > 1 { k as f64 / (demos - 1) as f64 } else { 0.5 };
    let ang = (frac - 0.5) * 100f64.to_radians() + 0.1 * (rng.uniform() - 0.5);
    let dist = 0.6 + 0.3 * rng.uniform();
    let o = &a.outward;
    let (c, s) = (ang.cos(), ang.sin());
    let mut d = vec![c * o[0] - s * o[1], s * o[0] + c * o[1]];
    if a.at.len() == 3 {
        d.push(0.4 * (rng.uniform() - 0.5));
    }
    a.at.iter().zip(&d).map(|(p, q)| p + dist * q).collect()
}

/// Generates a built-in data set.
pub fn generate(kind: ExampleKind, o: &ExampleOptions) -> Dataset {
    let mut rng = SplitMix(o.seed);
    let samples = o.samples.max(2);
    let classes = attractors(kind)
        .iter()
        .map(|a| {
            let demos = (0..o.demos)
                .map(|k| {
                    let mut x = start(a, &mut rng, k, o.demos);
                    // Integrate for 4 time constants; record `samples − 1` points, then rest at x*.
                    let t_end = 4.0;
                    let dt = t_end / (samples - 1) as f64;
                    let mut pos = Vec::with_capacity(samples);
                    let mut vel = Vec::with_capacity(samples);
                    for _ in 0..samples - 1 {
                        pos.push(x.clone());
                        vel.push(velocity(a, &x));
                        for _ in 0..4 {
                            x = rk4(a, &x, dt / 4.0);
                        }
                    }
                    pos.push(a.at.clone());
                    vel.push(vec![0.0; a.at.len()]);
                    if o.noise > 0.0 {
                        for (p, v) in pos.iter_mut().zip(vel.iter_mut()).take(samples - 1) {
                            let sp = v.iter().map(|u| u * u).sum::<f64>().sqrt();
                            for i in 0..p.len() {
                                p[i] += o.noise * rng.normal();
                                v[i] += o.noise * sp * rng.normal();
                            }
                        }
                    }
                    Demo { name: format!("{}{k}", a.label), positions: pos, velocities: vel, lines: vec![] }
                })
                .collect();
            ClassData { label: a.label.to_string(), demos }
        })
        .collect();
    Dataset { dim: kind.dim(), classes }
}
