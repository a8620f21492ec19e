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
pub use asvm_core::rng::SplitMix;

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

// ---------------------------------------------------------------------------------------------
// The recorded-like set: as hard as tablet handwriting.

/// The CLI name of the recorded-like set (`asvm example recorded`).
pub const RECORDED: &str = "recorded";

/// Settings of the recorded-like generator ([`generate_recorded`]), with defaults.
#[derive(Debug, Clone)]
pub struct RecordedOptions {
    /// Demonstrations per shape (default 7).
    pub demos: usize,
    /// Samples per demonstration, at [`RECORDED_RATE_HZ`] (default 1000).
    pub samples: usize,
    /// Scale of the per-demo variation (start offset, rotation, scale, wobble); 1 is the default,
    /// 0 gives 7 identical demonstrations per shape (before quantisation).
    pub variation: f64,
    /// Seed (default 1).
    pub seed: u64,
    /// Keep this many points in all (`--points`): every demonstration keeps about the same number
    /// of evenly spaced samples, its first and last always among them [default: all].
    pub points: Option<usize>,
}

impl Default for RecordedOptions {
    fn default() -> Self {
        RecordedOptions { demos: 7, samples: 1000, variation: 1.0, seed: 1, points: None }
    }
}

/// The sample rate of the recorded-like set: 200 Hz, so 1000 samples are 5 s.
pub const RECORDED_RATE_HZ: f64 = 200.0;
/// The tablet's position resolution before scaling to metres: 0.01 mm.
pub const RECORDED_QUANTUM_MM: f64 = 0.01;
/// The distance between neighbouring attractors: 0.12 m (a square of side 120 mm).
pub const RECORDED_SPACING_M: f64 = 0.12;

/// One handwriting-like shape: waypoints in mm in a frame where the stroke ends at the origin and
/// starts on the +y side (rotated outward from the scene centre when placed).
struct Shape {
    label: &'static str,
    way: &'static [[f64; 2]],
}

const SHAPES: [Shape; 4] = [
    // An S written from the top: two bends of opposite curvature.
    Shape {
        label: "Sshape",
        way: &[
            [16.0, 50.0],
            [2.0, 54.0],
            [-14.0, 48.0],
            [-16.0, 36.0],
            [-4.0, 28.0],
            [10.0, 22.0],
            [15.0, 10.0],
            [8.0, 2.0],
            [0.0, 0.0],
        ],
    },
    // A W: down, up, down, up, then into the attractor.
    Shape {
        label: "Wshape",
        way: &[
            [-30.0, 46.0],
            [-26.0, 24.0],
            [-20.0, 8.0],
            [-13.0, 28.0],
            [-6.0, 34.0],
            [0.0, 18.0],
            [4.0, 6.0],
            [0.0, 0.0],
        ],
    },
    // An angle: a long straight stroke, a tight corner, a short stroke.
    Shape {
        label: "Angle",
        way: &[[-22.0, 50.0], [-21.0, 34.0], [-20.0, 16.0], [-18.0, 4.0], [-12.0, 1.0], [-5.0, 0.5], [0.0, 0.0]],
    },
    // A loop that crosses its own path before coming down to the attractor.
    Shape {
        label: "Loop",
        way: &[
            [20.0, 48.0],
            [4.0, 44.0],
            [-12.0, 34.0],
            [-10.0, 18.0],
            [4.0, 16.0],
            [10.0, 26.0],
            [2.0, 34.0],
            [-6.0, 26.0],
            [-5.0, 12.0],
            [-2.0, 4.0],
            [0.0, 0.0],
        ],
    },
];

/// The attractors of the recorded-like set in mm: the corners of a 120 mm square.
pub const RECORDED_ATTRACTORS_MM: [[f64; 2]; 4] = [[0.0, 0.0], [120.0, 0.0], [120.0, 120.0], [0.0, 120.0]];

/// The class labels of the recorded-like set, in order.
pub fn recorded_labels() -> Vec<&'static str> {
    SHAPES.iter().map(|s| s.label).collect()
}

/// A point of the centripetal-free (uniform) Catmull–Rom spline through `w` at u ∈ [0, 1].
fn catmull_rom(w: &[[f64; 2]], u: f64) -> [f64; 2] {
    let segs = w.len() - 1;
    let t = (u.clamp(0.0, 1.0) * segs as f64).min(segs as f64 - 1e-12);
    let i = t.floor() as usize;
    let f = t - i as f64;
    let p = |k: isize| -> [f64; 2] {
        let k = k.clamp(0, segs as isize) as usize;
        w[k]
    };
    let (p0, p1, p2, p3) = (p(i as isize - 1), p(i as isize), p(i as isize + 1), p(i as isize + 2));
    let mut out = [0.0; 2];
    for d in 0..2 {
        out[d] = 0.5
            * (2.0 * p1[d]
                + (-p0[d] + p2[d]) * f
                + (2.0 * p0[d] - 5.0 * p1[d] + 4.0 * p2[d] - p3[d]) * f * f
                + (-p0[d] + 3.0 * p1[d] - 3.0 * p2[d] + p3[d]) * f * f * f);
    }
    out
}

/// The spline sampled by arc length: `table[j]` is the point at arc-length fraction j/(len−1).
fn arc_table(w: &[[f64; 2]], len: usize) -> Vec<[f64; 2]> {
    let fine = 20 * len;
    let pts: Vec<[f64; 2]> = (0..=fine).map(|k| catmull_rom(w, k as f64 / fine as f64)).collect();
    let mut cum = vec![0.0];
    for k in 1..pts.len() {
        let d = ((pts[k][0] - pts[k - 1][0]).powi(2) + (pts[k][1] - pts[k - 1][1]).powi(2)).sqrt();
        cum.push(cum[k - 1] + d);
    }
    let total = *cum.last().unwrap_or(&0.0);
    let mut out = Vec::with_capacity(len);
    let mut k = 0;
    for j in 0..len {
        let s = total * j as f64 / (len - 1) as f64;
        while k + 1 < cum.len() - 1 && cum[k + 1] < s {
            k += 1;
        }
        let seg = cum[k + 1] - cum[k];
        let f = if seg > 0.0 { ((s - cum[k]) / seg).clamp(0.0, 1.0) } else { 0.0 };
        out.push([pts[k][0] + f * (pts[k + 1][0] - pts[k][0]), pts[k][1] + f * (pts[k + 1][1] - pts[k][1])]);
    }
    out[len - 1] = *w.last().unwrap_or(&[0.0, 0.0]);
    out
}

fn lookup(table: &[[f64; 2]], s: f64) -> [f64; 2] {
    let t = s.clamp(0.0, 1.0) * (table.len() - 1) as f64;
    let i = (t.floor() as usize).min(table.len() - 2);
    let f = t - i as f64;
    [table[i][0] + f * (table[i + 1][0] - table[i][0]), table[i][1] + f * (table[i + 1][1] - table[i][1])]
}

/// The minimum-jerk progress 10τ³ − 15τ⁴ + 6τ⁵: at rest at both ends.
fn min_jerk(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// The velocity smoothing of [`generate_recorded`]: a Gaussian of 2 samples' deviation cut at
/// ±5 samples (weights normalised), as a recording pipeline's filter would be.
fn smoothing_weights() -> Vec<f64> {
    let w: Vec<f64> = (-5i32..=5).map(|k| (-(k * k) as f64 / 8.0).exp()).collect();
    let s: f64 = w.iter().sum();
    w.iter().map(|v| v / s).collect()
}

impl RecordedOptions {
    /// Checks the options: at least one demonstration of at least 20 samples, a finite
    /// non-negative variation of at most 3, at most [`MAX_EXAMPLE_POINTS`] points, and a
    /// `points` target with at least 2 samples per demonstration and at most all of them.
    pub fn validate(&self) -> crate::error::Result<()> {
        use crate::error::TrainError;
        if self.demos == 0
            || self.samples < 20
            || !(self.variation.is_finite() && (0.0..=3.0).contains(&self.variation))
        {
            return Err(TrainError::Parameter(
                "recorded: --demos ≥ 1, --samples ≥ 20 and 0 ≤ --noise ≤ 3 (the per-demo variation) are required"
                    .into(),
            ));
        }
        let total = self.demos.saturating_mul(self.samples).saturating_mul(SHAPES.len());
        if total > MAX_EXAMPLE_POINTS {
            return Err(TrainError::Parameter(format!(
                "{} demos × {} samples × {} classes is more than {MAX_EXAMPLE_POINTS} points",
                self.demos,
                self.samples,
                SHAPES.len()
            )));
        }
        if let Some(p) = self.points {
            let demos = self.demos * SHAPES.len();
            if p < 2 * demos || p > total {
                return Err(TrainError::Parameter(format!(
                    "--points {p}: between {} (2 per demonstration) and {total} (all) for {demos} demonstrations of {} samples",
                    2 * demos,
                    self.samples
                )));
            }
        }
        Ok(())
    }
}

/// Generates the recorded-like set (call [`RecordedOptions::validate`] first): 4 handwriting-like
/// shapes (S, W, an angle, a loop), `demos` demonstrations each of `samples` samples at
/// [`RECORDED_RATE_HZ`], written in mm and stored in m, the attractors the corners of a square of
/// side [`RECORDED_SPACING_M`].
///
/// Each demonstration: a start offset (±6 mm per axis, fading along the stroke), a rotation
/// (±8°) and a scale (±10 %) of its shape about the attractor, a smooth wobble (≤ 0.4 mm,
/// vanishing at the end) and a time warp (the minimum-jerk progress of a power-warped time, the
/// stroke taking 88–96 % of the recording, at rest on the attractor for the rest). Positions are
/// quantised to [`RECORDED_QUANTUM_MM`] as a tablet reports them, so slow parts repeat positions
/// exactly and every demonstration ends with tens of samples exactly on its attractor.
/// Velocities are central differences of the quantised positions, smoothed by a Gaussian of 2
/// samples cut at ±5: exactly zero where the positions rest (the end, and stalls in slow parts),
/// down to about 1e-5 m/s where one quantum step enters the filter's tail.
pub fn generate_recorded(o: &RecordedOptions) -> Dataset {
    let n = o.samples.max(20);
    let dt = 1.0 / RECORDED_RATE_HZ;
    let q = RECORDED_QUANTUM_MM;
    let centre = [60.0, 60.0];
    let weights = smoothing_weights();
    let mut rng = SplitMix(o.seed ^ 0x7265_636f_7264_6564);
    let var = o.variation;
    let mut classes: Vec<ClassData> = SHAPES
        .iter()
        .zip(RECORDED_ATTRACTORS_MM.iter())
        .map(|(shape, att)| {
            let table = arc_table(shape.way, 2000);
            // The outward direction from the scene centre, as the shape's +y axis.
            let out = [att[0] - centre[0], att[1] - centre[1]];
            let on = (out[0] * out[0] + out[1] * out[1]).sqrt();
            let base_angle = (out[1] / on).atan2(out[0] / on) - std::f64::consts::FRAC_PI_2;
            let demos = (0..o.demos)
                .map(|k| {
                    let rot = base_angle + var * 8f64.to_radians() * (2.0 * rng.uniform() - 1.0);
                    let scale = 1.0 + var * 0.1 * (2.0 * rng.uniform() - 1.0);
                    let off = [var * 6.0 * (2.0 * rng.uniform() - 1.0), var * 6.0 * (2.0 * rng.uniform() - 1.0)];
                    let warp = (var * 0.25 * (2.0 * rng.uniform() - 1.0)).exp();
                    let stroke = 0.88 + 0.08 * rng.uniform();
                    // Wobble: three slow sinusoids per axis.
                    let wob: Vec<(f64, f64, f64)> = (0..6)
                        .map(|_| (var * 0.4 / 3.0 * rng.normal(), 1.0 + 4.0 * rng.uniform(), 6.3 * rng.uniform()))
                        .collect();
                    let (c, s) = (rot.cos(), rot.sin());
                    let mut pos_mm: Vec<[f64; 2]> = Vec::with_capacity(n);
                    for i in 0..n {
                        let tau = (i as f64 / ((n - 1) as f64 * stroke)).min(1.0);
                        let prog = min_jerk(tau.powf(warp));
                        let p = lookup(&table, prog);
                        let fade = (1.0 - prog) * (1.0 - prog);
                        let mut l = [scale * p[0] + off[0] * fade, scale * p[1] + off[1] * fade];
                        for (a, (amp, f, ph)) in wob.iter().enumerate() {
                            l[a / 3] += amp * (1.0 - prog) * (f * std::f64::consts::TAU * prog + ph).sin();
                        }
                        let g = [att[0] + c * l[0] - s * l[1], att[1] + s * l[0] + c * l[1]];
                        // The tablet's resolution (the attractors lie on its grid).
                        pos_mm.push([(g[0] / q).round() * q, (g[1] / q).round() * q]);
                    }
                    // Central differences (one-sided at the ends), then the smoothing filter.
                    let fd: Vec<[f64; 2]> = (0..n)
                        .map(|i| {
                            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
                            let h = (b - a) as f64 * dt;
                            [(pos_mm[b][0] - pos_mm[a][0]) / h, (pos_mm[b][1] - pos_mm[a][1]) / h]
                        })
                        .collect();
                    let vel_mm: Vec<[f64; 2]> = (0..n)
                        .map(|i| {
                            let mut v = [0.0; 2];
                            for (j, w) in weights.iter().enumerate() {
                                let idx = (i as isize + j as isize - 5).clamp(0, n as isize - 1) as usize;
                                for d in 0..2 {
                                    v[d] += w * fd[idx][d];
                                }
                            }
                            // A window of zero differences gives exactly zero, not rounding dust.
                            if (0..weights.len()).all(|j| {
                                let idx = (i as isize + j as isize - 5).clamp(0, n as isize - 1) as usize;
                                fd[idx] == [0.0, 0.0]
                            }) {
                                v = [0.0, 0.0];
                            }
                            v
                        })
                        .collect();
                    Demo {
                        name: format!("{}{k}", shape.label),
                        positions: pos_mm.iter().map(|p| vec![p[0] / 1000.0, p[1] / 1000.0]).collect(),
                        velocities: vel_mm.iter().map(|v| vec![v[0] / 1000.0, v[1] / 1000.0]).collect(),
                        lines: vec![],
                    }
                })
                .collect();
            ClassData { label: shape.label.to_string(), demos }
        })
        .collect();
    if let Some(p) = o.points {
        subsample(&mut classes, p);
    }
    Dataset { dim: 2, classes }
}

/// Keeps `points` samples in all: demonstration d (in order) keeps m_d evenly spaced samples
/// (indices round(j (n − 1)/(m_d − 1))), the first and the last among them, the m_d as equal as
/// the total allows (the earlier demonstrations take the remainder).
pub fn subsample(classes: &mut [ClassData], points: usize) {
    let demos: usize = classes.iter().map(|c| c.demos.len()).sum();
    if demos == 0 {
        return;
    }
    let (each, extra) = (points / demos, points % demos);
    let mut d_index = 0;
    for c in classes.iter_mut() {
        for d in c.demos.iter_mut() {
            let n = d.positions.len();
            let m = (each + usize::from(d_index < extra)).clamp(2.min(n), n);
            d_index += 1;
            if m >= n {
                continue;
            }
            let idx: Vec<usize> = (0..m).map(|j| ((j * (n - 1)) as f64 / (m - 1) as f64).round() as usize).collect();
            d.positions = idx.iter().map(|&i| d.positions[i].clone()).collect();
            d.velocities = idx.iter().map(|&i| d.velocities[i].clone()).collect();
            if !d.lines.is_empty() {
                d.lines = idx.iter().map(|&i| d.lines[i]).collect();
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Every built-in set by name: what `asvm example NAME` and `asvm.datasets.example(name)` run.

/// The names of the built-in sets, as `asvm example` takes them: the [`ExampleKind::ALL`]
/// names, then [`RECORDED`].
pub fn example_names() -> Vec<&'static str> {
    let mut names: Vec<&'static str> = ExampleKind::ALL.iter().map(|(n, _)| *n).collect();
    names.push(RECORDED);
    names
}

/// The settings of [`generate_named`]: a `None` takes the set's own default ([`ExampleOptions`]:
/// 5 demonstrations of 100 samples, no noise; [`RecordedOptions`]: 7 of 1000, variation 1,
/// which `noise` sets); `points` subsamples the recorded set only.
#[derive(Debug, Clone)]
pub struct NamedOptions {
    /// Demonstrations per class.
    pub demos: Option<usize>,
    /// Samples per demonstration.
    pub samples: Option<usize>,
    /// Noise; for the recorded set, the scale of its per-demonstration variation.
    pub noise: Option<f64>,
    /// Seed (default 1).
    pub seed: u64,
    /// Recorded only: keep this many points in all ([`RecordedOptions::points`]).
    pub points: Option<usize>,
}

impl Default for NamedOptions {
    fn default() -> Self {
        NamedOptions { demos: None, samples: None, noise: None, seed: 1, points: None }
    }
}

/// The built-in set called `name` (one of [`example_names`]): checks the options for that set
/// ([`ExampleOptions::validate`], [`RecordedOptions::validate`]), then generates it. An unknown
/// name, or `points` for a set other than the recorded one, is a
/// [`crate::error::TrainError::Parameter`].
pub fn generate_named(name: &str, o: &NamedOptions) -> crate::error::Result<Dataset> {
    use crate::error::TrainError;
    if name == RECORDED {
        let d = RecordedOptions::default();
        let r = RecordedOptions {
            demos: o.demos.unwrap_or(d.demos),
            samples: o.samples.unwrap_or(d.samples),
            variation: o.noise.unwrap_or(d.variation),
            seed: o.seed,
            points: o.points,
        };
        r.validate()?;
        return Ok(generate_recorded(&r));
    }
    let kind = ExampleKind::parse(name).ok_or_else(|| {
        TrainError::Parameter(format!("unknown example '{name}': expected one of {}", example_names().join(", ")))
    })?;
    if o.points.is_some() {
        return Err(TrainError::Parameter(format!("--points: only the recorded example subsamples (not {name})")));
    }
    let d = ExampleOptions::default();
    let e = ExampleOptions {
        demos: o.demos.unwrap_or(d.demos),
        samples: o.samples.unwrap_or(d.samples),
        noise: o.noise.unwrap_or(d.noise),
        seed: o.seed,
    };
    e.validate(kind)?;
    Ok(generate(kind, &e))
}
