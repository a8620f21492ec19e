//! Analysis of trained models with the run-time (`asvm-core`) evaluator: simulation of the
//! modulated flow (RK4), the paper's velocity error e_m and region-of-attraction ratio r_ROA
//! (`docs/method.md` §5), the search for spurious attractors, σ grid search by
//! cross-validation over demonstrations, reports with figures, and the one-command demo.
//!
//! Everything works through [`Field`], a dimension-erased view of a core model of the file's own
//! scalar type (an f32 model file is evaluated by the f32 evaluator).

pub mod cli;
pub mod contour;
pub mod demo;
pub mod figure;
pub mod grid;
pub mod gridsearch;
pub mod plot;
pub mod report;
pub mod streamline;

use std::path::Path;

use asvm_core::profile::Standard;
use asvm_core::{Scalar, ScalarKind};
use rayon::prelude::*;

use crate::data::Dataset;
use crate::error::{Result, TrainError};
use crate::model_io::{parse_standard, read_model, TrainedModel};

/// One evaluation of the modulated flow, in f64.
#[derive(Debug, Clone)]
pub struct FieldEval {
    /// h_m(x) of every class.
    pub h: Vec<f64>,
    /// argmax_m h_m(x).
    pub winner: usize,
    /// The modulated velocity.
    pub velocity: Vec<f64>,
}

/// A model seen through the core evaluator, with the dimension erased.
pub trait Field: Sync + Send {
    /// N.
    fn dim(&self) -> usize;
    /// Number of classes.
    fn classes(&self) -> usize;
    /// Label of class m.
    fn label(&self, m: usize) -> String;
    /// Attractor of class m.
    fn attractor(&self, m: usize) -> Vec<f64>;
    /// Kernel width σ of class m.
    fn sigma(&self, m: usize) -> f64;
    /// The support vectors of class m: (position, is α-SV, is β-SV).
    fn support_vectors(&self, m: usize) -> Vec<(Vec<f64>, bool, bool)>;
    /// Evaluates every class and the modulated velocity at x (None for a non-finite x).
    fn eval(&self, x: &[f64]) -> Option<FieldEval>;
    /// h_m(x) and ∇h_m(x) of one class.
    fn class_value_grad(&self, m: usize, x: &[f64]) -> (f64, Vec<f64>);
    /// The base DS f_m(x) of one class (before modulation).
    fn base_velocity(&self, m: usize, x: &[f64]) -> Vec<f64>;
    /// The scalar type of the evaluator.
    fn scalar(&self) -> ScalarKind;
}

/// [`Field`] over a core model of dimension N.
pub struct CoreField<T: Scalar, const N: usize>(pub Box<Standard<T, N>>);

fn to_arr<T: Scalar, const N: usize>(x: &[f64]) -> [T; N] {
    core::array::from_fn(|i| T::from_f64(x.get(i).copied().unwrap_or(0.0)))
}

impl<T: Scalar + Sync + Send, const N: usize> Field for CoreField<T, N> {
    fn dim(&self) -> usize {
        N
    }
    fn classes(&self) -> usize {
        self.0.classes.len()
    }
    fn label(&self, m: usize) -> String {
        self.0.classes[m].label.as_str().to_string()
    }
    fn attractor(&self, m: usize) -> Vec<f64> {
        self.0.classes[m].attractor.iter().map(|v| v.to_f64()).collect()
    }
    fn sigma(&self, m: usize) -> f64 {
        (1.0 / (2.0 * self.0.classes[m].precision().to_f64())).sqrt()
    }
    fn support_vectors(&self, m: usize) -> Vec<(Vec<f64>, bool, bool)> {
        self.0.classes[m]
            .centres()
            .iter()
            .map(|c| (c.x.iter().map(|v| v.to_f64()).collect(), c.ay != T::ZERO, c.beta != T::ZERO))
            .collect()
    }
    fn eval(&self, x: &[f64]) -> Option<FieldEval> {
        let e = self.0.evaluate(&to_arr::<T, N>(x)).ok()?;
        let mc = self.0.classes.len();
        Some(FieldEval {
            h: e.h[..mc].iter().map(|v| v.to_f64()).collect(),
            winner: e.winner,
            velocity: e.velocity.iter().map(|v| v.to_f64()).collect(),
        })
    }
    fn class_value_grad(&self, m: usize, x: &[f64]) -> (f64, Vec<f64>) {
        let mut g = [T::ZERO; N];
        let h = self.0.classes[m].value_and_gradient(&to_arr::<T, N>(x), &mut g);
        (h.to_f64(), g.iter().map(|v| v.to_f64()).collect())
    }
    fn base_velocity(&self, m: usize, x: &[f64]) -> Vec<f64> {
        let c = &self.0.classes[m];
        let mut out = [T::ZERO; N];
        c.base.velocity(&to_arr::<T, N>(x), &c.attractor, &mut out);
        out.iter().map(|v| v.to_f64()).collect()
    }
    fn scalar(&self) -> ScalarKind {
        T::KIND
    }
}

fn boxed<T: Scalar + Sync + Send, const N: usize>(bytes: &[u8], path: &Path) -> Result<Box<dyn Field>> {
    Ok(Box::new(CoreField::<T, N>(parse_standard::<T, N>(bytes, path)?)))
}

fn from_core_bytes<T: Scalar + Sync + Send>(dim: usize, bytes: &[u8], path: &Path) -> Result<Box<dyn Field>> {
    match dim {
        1 => boxed::<T, 1>(bytes, path),
        2 => boxed::<T, 2>(bytes, path),
        3 => boxed::<T, 3>(bytes, path),
        4 => boxed::<T, 4>(bytes, path),
        5 => boxed::<T, 5>(bytes, path),
        6 => boxed::<T, 6>(bytes, path),
        n => Err(TrainError::Parameter(format!("dimension {n} is not supported"))),
    }
}

/// The field of model bytes (dispatch on the header's scalar type and dimension).
pub fn field_from_bytes(bytes: &[u8], path: &Path) -> Result<Box<dyn Field>> {
    let (h, _) = asvm_core::Header::check_framing(bytes).map_err(|e| TrainError::model_file(path, e))?;
    match ScalarKind::from_byte(h.scalar) {
        Some(ScalarKind::F32) => from_core_bytes::<f32>(h.dim as usize, bytes, path),
        Some(ScalarKind::F64) => from_core_bytes::<f64>(h.dim as usize, bytes, path),
        None => Err(TrainError::Dataset { path: path.into(), msg: format!("unknown scalar type {}", h.scalar) }),
    }
}

/// The field of a model file.
pub fn load_field(path: &Path) -> Result<Box<dyn Field>> {
    let (bytes, _) = read_model(path)?;
    field_from_bytes(&bytes, path)
}

/// The field of a trained model, evaluated by the core evaluator in `scalar`.
pub fn field_from_trained(m: &TrainedModel, scalar: ScalarKind) -> Result<Box<dyn Field>> {
    let bytes = m.to_bytes(scalar)?;
    field_from_bytes(&bytes, Path::new("<trained model>"))
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt()
}

/// The model's length scale: the largest distance between two attractors, at least the
/// largest σ (so a one-class model has a scale too).
pub fn model_scale(f: &dyn Field) -> f64 {
    let mut s: f64 = 0.0;
    for i in 0..f.classes() {
        s = s.max(f.sigma(i));
        for j in 0..i {
            s = s.max(dist(&f.attractor(i), &f.attractor(j)));
        }
    }
    if s > 0.0 && s.is_finite() {
        s
    } else {
        1.0
    }
}

/// Simulation settings.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// Time step (default 0.01).
    pub dt: f64,
    /// Most steps (default 2000).
    pub steps: usize,
    /// Converged: within `tol_rel × scale` of the winner's attractor (default 1e-3).
    pub tol_rel: f64,
    /// Stop once within `stop_rel × tolerance` of the winner's attractor (default 0.01; 1 for
    /// speed where only convergence matters).
    pub stop_rel: f64,
    /// Keep the path (every `record_every` steps; 0: do not keep it).
    pub record_every: usize,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions { dt: 0.01, steps: 2000, tol_rel: 1e-3, stop_rel: 0.01, record_every: 0 }
    }
}

/// Where a trajectory went.
#[derive(Debug, Clone)]
pub struct Trajectory {
    /// Winner at the start.
    pub start_winner: usize,
    /// Winner at the end.
    pub winner: usize,
    /// Within the tolerance of the end winner's attractor.
    pub converged: bool,
    /// Steps taken.
    pub steps: usize,
    /// Final position.
    pub end: Vec<f64>,
    /// ‖ẋ‖ at the end.
    pub end_speed: f64,
    /// Recorded positions (with `record_every > 0`), the start first.
    pub path: Vec<Vec<f64>>,
    /// A NaN or infinite value was met (the trajectory stopped there).
    pub non_finite: bool,
    /// Distance moved over the last 10% of the steps (0 if it stopped early): large for a
    /// trajectory still travelling (e.g. escaping), small for one trapped or converged.
    pub drift: f64,
}

/// Integrates the modulated flow from `x0` with RK4 at fixed step.
pub fn simulate(f: &dyn Field, x0: &[f64], o: &SimOptions) -> Trajectory {
    let tol = o.tol_rel * model_scale(f);
    let n = f.dim();
    let attractors: Vec<Vec<f64>> = (0..f.classes()).map(|m| f.attractor(m)).collect();
    let mut x = x0.to_vec();
    let mut path = vec![];
    if o.record_every > 0 {
        path.push(x.clone());
    }
    let first = f.eval(&x);
    let start_winner = first.as_ref().map_or(0, |e| e.winner);
    let mut winner = start_winner;
    let mut non_finite = first.is_none();
    let mut steps = 0;
    let mut mark: Option<Vec<f64>> = None;
    let add = |p: &[f64], k: &[f64], h: f64| -> Vec<f64> { p.iter().zip(k).map(|(a, b)| a + h * b).collect() };
    while steps < o.steps && !non_finite {
        if dist(&x, &attractors[winner]) <= o.stop_rel * tol {
            break;
        }
        let step = (|| {
            let k1 = f.eval(&x)?.velocity;
            let k2 = f.eval(&add(&x, &k1, o.dt / 2.0))?.velocity;
            let k3 = f.eval(&add(&x, &k2, o.dt / 2.0))?.velocity;
            let k4 = f.eval(&add(&x, &k3, o.dt))?.velocity;
            Some((0..n).map(|i| x[i] + o.dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])).collect::<Vec<f64>>())
        })();
        match step {
            Some(nx) if nx.iter().all(|v| v.is_finite()) => x = nx,
            _ => {
                non_finite = true;
                break;
            }
        }
        steps += 1;
        if steps == o.steps - o.steps / 10 {
            mark = Some(x.clone());
        }
        match f.eval(&x) {
            Some(e) => winner = e.winner,
            None => non_finite = true,
        }
        if o.record_every > 0 && steps % o.record_every == 0 {
            path.push(x.clone());
        }
    }
    let end_eval = f.eval(&x);
    let end_speed = end_eval.as_ref().map_or(f64::NAN, |e| norm(&e.velocity));
    if o.record_every > 0 && path.last() != Some(&x) {
        path.push(x.clone());
    }
    let converged = !non_finite && dist(&x, &attractors[winner]) <= tol;
    let drift = if steps == o.steps { mark.map_or(0.0, |m| dist(&m, &x)) } else { 0.0 };
    Trajectory { start_winner, winner, converged, steps, end: x, end_speed, path, non_finite, drift }
}

/// A progress bar with an ETA (hidden when `show` is false, and as [`crate::progress`] says).
pub fn bar(len: u64, msg: &str, show: bool) -> indicatif::ProgressBar {
    crate::progress::bar(len, msg, show)
}

/// The velocity error of math §5 per class: the mean over the class's points with non-zero
/// demonstrated speed of ‖ẋ_i − ẋ(x_i)‖/‖ẋ_i‖ × 100 %. NaN for a class with no such point.
pub fn velocity_error(f: &dyn Field, data: &Dataset) -> Vec<f64> {
    data.classes
        .iter()
        .map(|c| {
            let pts: Vec<(&Vec<f64>, &Vec<f64>)> = c
                .demos
                .iter()
                .flat_map(|d| d.positions.iter().zip(&d.velocities))
                .filter(|(_, v)| norm(v) > 0.0)
                .collect();
            if pts.is_empty() {
                return f64::NAN;
            }
            let sum: f64 = pts
                .iter()
                .map(|(x, v)| match f.eval(x) {
                    Some(e) => dist(&e.velocity, v) / norm(v),
                    None => f64::NAN,
                })
                .sum();
            100.0 * sum / pts.len() as f64
        })
        .collect()
}

/// An axis-aligned box.
#[derive(Debug, Clone, PartialEq, serde::Serialize, schemars::JsonSchema)]
pub struct Region {
    /// Lower corner.
    pub lo: Vec<f64>,
    /// Upper corner.
    pub hi: Vec<f64>,
}

impl Region {
    /// The bounding box of the data's positions and the model's attractors, scaled by `factor`
    /// about its centre.
    pub fn around(data: Option<&Dataset>, f: &dyn Field, factor: f64) -> Region {
        let n = f.dim();
        let mut lo = vec![f64::INFINITY; n];
        let mut hi = vec![f64::NEG_INFINITY; n];
        let mut take = |p: &[f64]| {
            for i in 0..n {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        };
        for m in 0..f.classes() {
            take(&f.attractor(m));
        }
        if let Some(d) = data {
            for c in &d.classes {
                for dm in &c.demos {
                    for p in &dm.positions {
                        take(p);
                    }
                }
            }
        }
        let scale = model_scale(f);
        for i in 0..n {
            let c = 0.5 * (lo[i] + hi[i]);
            let h = (0.5 * (hi[i] - lo[i])).max(0.05 * scale) * factor;
            lo[i] = c - h;
            hi[i] = c + h;
        }
        Region { lo, hi }
    }

    /// A grid of `k` points per axis (k^N points).
    pub fn grid(&self, k: usize) -> Vec<Vec<f64>> {
        let n = self.lo.len();
        let total = k.pow(n as u32);
        (0..total)
            .map(|mut idx| {
                (0..n)
                    .map(|i| {
                        let j = idx % k;
                        idx /= k;
                        let t = if k > 1 { j as f64 / (k - 1) as f64 } else { 0.5 };
                        self.lo[i] + t * (self.hi[i] - self.lo[i])
                    })
                    .collect()
            })
            .collect()
    }
}

/// Per-class result of [`grid_convergence`].
#[derive(Debug, Clone, serde::Serialize)]
pub struct GridConvergence {
    /// Starts whose winner at the start is the class.
    pub starts: Vec<usize>,
    /// Of them, those that ended converged at the class's own attractor.
    pub converged_own: Vec<usize>,
    /// converged_own / starts.
    pub fraction: Vec<f64>,
    /// Starts with a NaN or infinite value anywhere on the way.
    pub non_finite: usize,
    /// All starts.
    pub total: usize,
    /// Starts not converged and still travelling at the end (drift over the last 10% of the
    /// steps above 0.05 × scale): escaping or very slow.
    pub travelling: usize,
}

/// Simulates from every point of a grid and counts, per class m, the starts won by m that end
/// converged at x*_m.
pub fn grid_convergence(
    f: &dyn Field,
    starts: &[Vec<f64>],
    o: &SimOptions,
    progress: bool,
) -> (GridConvergence, Vec<Trajectory>) {
    let b = bar(starts.len() as u64, "grid", progress);
    let trajs: Vec<Trajectory> = starts
        .par_iter()
        .map(|s| {
            let t = simulate(f, s, o);
            b.inc(1);
            t
        })
        .collect();
    b.finish_and_clear();
    let mc = f.classes();
    let mut g = GridConvergence {
        starts: vec![0; mc],
        converged_own: vec![0; mc],
        fraction: vec![0.0; mc],
        non_finite: 0,
        total: starts.len(),
        travelling: 0,
    };
    let radius = 0.05 * model_scale(f);
    for t in &trajs {
        g.starts[t.start_winner] += 1;
        if t.converged && t.winner == t.start_winner {
            g.converged_own[t.start_winner] += 1;
        }
        if !t.converged && t.drift >= radius {
            g.travelling += 1;
        }
        if t.non_finite || t.end.iter().any(|v| !v.is_finite()) || !t.end_speed.is_finite() {
            g.non_finite += 1;
        }
    }
    for m in 0..mc {
        g.fraction[m] = if g.starts[m] > 0 { g.converged_own[m] as f64 / g.starts[m] as f64 } else { f64::NAN };
    }
    (g, trajs)
}

/// Unit directions from x*: `k` angles in 2-D, about `k` points of a Fibonacci sphere in 3-D and
/// above (in N > 3 the sphere of the first three axes plus ± each further axis).
pub fn directions(n: usize, k: usize) -> Vec<Vec<f64>> {
    match n {
        1 => vec![vec![1.0], vec![-1.0]],
        2 => (0..k)
            .map(|i| {
                let a = 2.0 * std::f64::consts::PI * i as f64 / k as f64;
                vec![a.cos(), a.sin()]
            })
            .collect(),
        _ => {
            let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
            let mut out: Vec<Vec<f64>> = (0..k)
                .map(|i| {
                    let z = 1.0 - 2.0 * (i as f64 + 0.5) / k as f64;
                    let r = (1.0 - z * z).sqrt();
                    let t = golden * i as f64;
                    let mut v = vec![0.0; n];
                    v[0] = r * t.cos();
                    v[1] = r * t.sin();
                    v[2] = z;
                    v
                })
                .collect();
            for j in 3..n {
                for s in [1.0, -1.0] {
                    let mut v = vec![0.0; n];
                    v[j] = s;
                    out.push(v);
                }
            }
            out
        }
    }
}

/// Region-of-attraction settings.
#[derive(Debug, Clone)]
pub struct RoaOptions {
    /// Levels c scanned from h_m(x*) down to 0 (default 20).
    pub levels: usize,
    /// Rays from x* (default 48 in 2-D, 96 in 3-D).
    pub rays: usize,
    /// How far a ray is searched, in units of the model's scale (default 3).
    pub reach: f64,
    /// Simulation of each start.
    pub sim: SimOptions,
}

impl Default for RoaOptions {
    fn default() -> Self {
        RoaOptions { levels: 20, rays: 0, reach: 3.0, sim: SimOptions { stop_rel: 1.0, ..SimOptions::default() } }
    }
}

/// r_ROA of one class (math §5).
#[derive(Debug, Clone, serde::Serialize, schemars::JsonSchema)]
pub struct Roa {
    /// h_m(x*).
    pub h_star: f64,
    /// The lowest level c whose trajectories (and those of every level above) all reach x*_m.
    pub h_roa: f64,
    /// (h_m(x*) − h_ROA)/h_m(x*).
    pub r_roa: f64,
    /// Levels that passed.
    pub levels_passed: usize,
    /// Trajectories simulated.
    pub trajectories: usize,
    /// Where the first failing trajectory started (if a level failed).
    pub first_failure: Option<Vec<f64>>,
    /// Level-set points skipped because another class wins there.
    pub skipped_foreign: usize,
}

/// The point where h_m first drops to `c` along the ray x* + t·u, t ∈ (0, reach]: marching and
/// bisection.
fn level_point(f: &dyn Field, m: usize, xs: &[f64], u: &[f64], c: f64, reach: f64) -> Option<Vec<f64>> {
    let at = |t: f64| -> Vec<f64> { xs.iter().zip(u).map(|(a, b)| a + t * b).collect() };
    let steps = 200;
    let mut t0 = 0.0;
    for i in 1..=steps {
        let t = reach * i as f64 / steps as f64;
        let h = f.class_value_grad(m, &at(t)).0;
        if h <= c {
            let (mut a, mut b) = (t0, t);
            for _ in 0..40 {
                let mid = 0.5 * (a + b);
                if f.class_value_grad(m, &at(mid)).0 > c {
                    a = mid;
                } else {
                    b = mid;
                }
            }
            return Some(at(0.5 * (a + b)));
        }
        t0 = t;
    }
    None
}

/// r_ROA of class m: levels c_k = h*(1 − k/K), k = 1..K, are scanned downward; on each, start
/// points are where rays from x*_m first meet h_m = c (points where another class wins are
/// skipped: they belong to that class's region). A level passes when every trajectory ends
/// converged at x*_m; h_ROA is the last level before the first failure.
pub fn roa(f: &dyn Field, m: usize, o: &RoaOptions) -> Roa {
    let xs = f.attractor(m);
    let h_star = f.class_value_grad(m, &xs).0;
    let rays = if o.rays > 0 {
        o.rays
    } else if f.dim() == 2 {
        48
    } else {
        96
    };
    let dirs = directions(f.dim(), rays);
    let reach = o.reach * model_scale(f);
    let mut res = Roa {
        h_star,
        h_roa: h_star,
        r_roa: 0.0,
        levels_passed: 0,
        trajectories: 0,
        first_failure: None,
        skipped_foreign: 0,
    };
    if !(h_star > 0.0) {
        return res;
    }
    for k in 1..=o.levels {
        let c = h_star * (1.0 - k as f64 / o.levels as f64);
        let starts: Vec<Vec<f64>> = dirs.iter().filter_map(|u| level_point(f, m, &xs, u, c, reach)).collect();
        let outcome: Vec<(bool, bool, Vec<f64>)> = starts
            .par_iter()
            .map(|s| {
                let own = f.eval(s).is_some_and(|e| e.winner == m);
                if !own {
                    return (false, true, s.clone());
                }
                let t = simulate(f, s, &o.sim);
                (t.converged && t.winner == m, false, s.clone())
            })
            .collect();
        res.skipped_foreign += outcome.iter().filter(|o| o.1).count();
        res.trajectories += outcome.iter().filter(|o| !o.1).count();
        if let Some(fail) = outcome.iter().find(|o| !o.0 && !o.1) {
            res.first_failure = Some(fail.2.clone());
            break;
        }
        res.levels_passed = k;
        res.h_roa = c;
    }
    res.r_roa = (h_star - res.h_roa) / h_star;
    res
}

/// A spurious attractor: where trajectories end that is not an attractor.
#[derive(Debug, Clone, serde::Serialize, schemars::JsonSchema)]
pub struct Spurious {
    /// Position (refined to the local maximum of the winner's h).
    pub position: Vec<f64>,
    /// The class winning there.
    pub class: String,
    /// Starts that ended there.
    pub starts: usize,
    /// ‖ẋ‖ at the position (≥ ε where ε does not fade: the flow chatters about the point).
    pub speed: f64,
    /// ‖∇h‖ of the winner at the position.
    pub grad_norm: f64,
    /// h of the winner at the position.
    pub h: f64,
}

/// Finds spurious attractors: trajectories whose end points are not converged at an attractor
/// and that have stopped travelling (drift over the last 10% of steps below the cluster radius)
/// are clustered (radius 0.05 × scale), each cluster's mean is refined by gradient ascent on the
/// winner's h, and kept if it is a strict local maximum of h_m (Hessian negative definite): the
/// flow climbs h_m and is trapped there.
pub fn find_spurious(f: &dyn Field, trajs: &[Trajectory]) -> Vec<Spurious> {
    let scale = model_scale(f);
    let radius = 0.05 * scale;
    let mut clusters: Vec<(Vec<f64>, usize)> = vec![];
    for t in trajs.iter().filter(|t| !t.converged && !t.non_finite && t.drift < radius) {
        match clusters.iter_mut().find(|(c, _)| dist(c, &t.end) < radius) {
            Some((c, n)) => {
                for (ci, ei) in c.iter_mut().zip(&t.end) {
                    *ci = (*ci * *n as f64 + ei) / (*n as f64 + 1.0);
                }
                *n += 1;
            }
            None => clusters.push((t.end.clone(), 1)),
        }
    }
    let mut out: Vec<Spurious> = vec![];
    for (c, n) in clusters {
        let Some(e) = f.eval(&c) else { continue };
        let m = e.winner;
        let x = ascend(f, m, &c, scale);
        let (h, g) = f.class_value_grad(m, &x);
        if dist(&x, &f.attractor(m)) < 0.01 * scale {
            continue; // a slow trajectory toward the real attractor
        }
        // A trap of this flow is a strict local maximum of h_m; far from the data, where every
        // kernel term has underflowed, h is flat and nothing is trapped.
        let ev = hessian_eigenvalues(f, m, &x);
        let sigma = f.sigma(m);
        if !ev.iter().all(|e| *e < -1e-4 / (sigma * sigma)) {
            continue;
        }
        if let Some(s) = out.iter_mut().find(|s| dist(&s.position, &x) < radius) {
            s.starts += n;
            continue;
        }
        let speed = f.eval(&x).map_or(f64::NAN, |e| norm(&e.velocity));
        out.push(Spurious { position: x, class: f.label(m), starts: n, speed, grad_norm: norm(&g), h });
    }
    out
}

/// Gradient ascent on h_m with backtracking, from x (at most 500 steps).
pub fn ascend(f: &dyn Field, m: usize, x0: &[f64], scale: f64) -> Vec<f64> {
    let mut x = x0.to_vec();
    let (mut h, mut g) = f.class_value_grad(m, &x);
    let mut step = 0.01 * scale;
    for _ in 0..500 {
        let gn = norm(&g);
        if gn < 1e-12 || step < 1e-9 * scale {
            break;
        }
        let cand: Vec<f64> = x.iter().zip(&g).map(|(a, b)| a + step * b / gn).collect();
        let (hc, gc) = f.class_value_grad(m, &cand);
        if hc > h {
            x = cand;
            h = hc;
            g = gc;
            step *= 1.5;
        } else {
            step *= 0.3;
        }
    }
    x
}

/// Eigenvalues (ascending) of the Hessian of h_m at x, by central differences of ∇h.
pub fn hessian_eigenvalues(f: &dyn Field, m: usize, x: &[f64]) -> Vec<f64> {
    let n = f.dim();
    let step = if f.scalar() == ScalarKind::F32 { 3e-3 } else { 1e-4 } * f.sigma(m);
    let mut hm = nalgebra::DMatrix::<f64>::zeros(n, n);
    for j in 0..n {
        let mut a = x.to_vec();
        let mut b = x.to_vec();
        a[j] += step;
        b[j] -= step;
        let ga = f.class_value_grad(m, &a).1;
        let gb = f.class_value_grad(m, &b).1;
        for i in 0..n {
            hm[(i, j)] = (ga[i] - gb[i]) / (2.0 * step);
        }
    }
    let sym = (&hm + hm.transpose()) * 0.5;
    let mut ev: Vec<f64> = sym.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    ev
}
