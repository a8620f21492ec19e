//! From demonstrations to the per-class training problem: α candidates (every sample but each
//! demo's end, labelled ±1 one-vs-all), β candidates (the class's own samples that move, with
//! unit velocities), duplicates removed and cross-class conflicts reported.
//!
//! Pre-processing (`docs/preprocessing.md`), in data order, deterministic, every change counted
//! in [`Preprocessing`]:
//!
//! 1. **At rest at the end.** A demonstration's end is its last sample together with the run of
//!    samples before it on the same position (within the merge distance; exact equality by
//!    default), whatever their velocity: recorded demonstrations dwell on their attractor for
//!    tens of samples, the first of them with the filtered velocity of the arrival. The whole run
//!    is the end point (neither α nor β candidate), as a single final sample is
//!    ([`Preprocessing::at_rest_end`]): a β candidate there would repeat ∇h(x*) = 0, a
//!    degenerate constraint.
//! 2. **Exact duplicates.** A sample at exactly the position of an earlier kept sample of its
//!    class is dropped ([`Preprocessing::duplicates`]); at the position of another class's sample
//!    it is an error.
//! 3. **Merging.** With a merge distance d > 0 ([`Preprocess::merge_distance`];
//!    [`Preprocess::for_sigma`] gives d = [`MERGE_FRACTION`]·σ), a sample within d of an earlier
//!    kept sample of its class is dropped: the earlier sample stands for both
//!    ([`Preprocessing::merged`]).
//! 4. **At rest.** A kept sample slower than [`MIN_SPEED_FRACTION`] of its class's median speed
//!    has no direction: an α candidate only, not a β candidate ([`Preprocessing::at_rest`]).

use std::collections::HashMap;
use std::path::Path;

use crate::data::Dataset;
use crate::error::{Result, TrainError};

/// Points slower than this fraction of their class's median speed have no direction and are not
/// β candidates.
pub const MIN_SPEED_FRACTION: f64 = 0.01;

/// One sample that survived preprocessing.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Position.
    pub x: Vec<f64>,
    /// Class index.
    pub class: usize,
    /// Unit velocity, if the sample moves fast enough to have a direction.
    pub dir: Option<Vec<f64>>,
    /// Source line (0 if generated).
    pub line: usize,
}

/// A stability constraint the certification search adds: h of `class` must increase along the
/// unit direction `dir` (the class's base DS there) at `x` by at least `margin`.
#[derive(Debug, Clone)]
pub struct VirtualConstraint {
    /// Class index.
    pub class: usize,
    /// Position.
    pub x: Vec<f64>,
    /// Unit direction.
    pub dir: Vec<f64>,
    /// The least v̂ᵀ∇h (h units per data unit).
    pub margin: f64,
}

/// The preprocessed data set shared by all classes' problems.
#[derive(Debug, Clone)]
pub struct TrainingSet {
    /// State dimension.
    pub dim: usize,
    /// Class labels.
    pub labels: Vec<String>,
    /// Attractor of each class.
    pub attractors: Vec<Vec<f64>>,
    /// The α candidates (all classes).
    pub samples: Vec<Sample>,
    /// Samples removed as exact duplicates of an earlier one of the same class.
    pub duplicates_removed: usize,
    /// Final samples of demos (neither α nor β candidates), one per demonstration.
    pub endpoints: usize,
    /// What pre-processing did, counted (`duplicates_removed` and `endpoints` repeated there).
    pub preprocessing: Preprocessing,
    /// Stability constraints added by the certification search.
    pub virtual_constraints: Vec<VirtualConstraint>,
}

/// The QP data of one class: α candidates with labels y = ±1, β candidates with directions.
#[derive(Debug, Clone)]
pub struct ClassProblem {
    /// Class index.
    pub class: usize,
    /// State dimension.
    pub dim: usize,
    /// Kernel precision λ = 1/(2σ²).
    pub precision: f64,
    /// Upper bound C of β.
    pub c_beta: f64,
    /// The attractor.
    pub attractor: Vec<f64>,
    /// α candidate positions, flattened (P × N).
    pub ax: Vec<f64>,
    /// α labels ±1.
    pub ay: Vec<f64>,
    /// β candidate positions, flattened (B × N).
    pub bx: Vec<f64>,
    /// β unit velocities, flattened (B × N).
    pub bv: Vec<f64>,
    /// The least v̂ᵀ∇h of each β candidate: 0 for demonstrations, the margin for virtual ones.
    pub bmargin: Vec<f64>,
    /// The margin every α candidate must reach, y_i h(x_i) ≥ `amargin` (1 in the paper).
    pub amargin: f64,
    /// The Hessian constraint H(x*) ≼ −δI: `Some(δ)` (absolute, h units per data unit²), or
    /// `None` for the unconstrained A-SVM of the paper.
    pub hessian_margin: Option<f64>,
}

impl ClassProblem {
    /// Number of α candidates.
    pub fn n_alpha(&self) -> usize {
        self.ay.len()
    }
    /// Number of β candidates.
    pub fn n_beta(&self) -> usize {
        self.bx.len() / self.dim
    }
    /// Position of α candidate i.
    pub fn a_pos(&self, i: usize) -> &[f64] {
        &self.ax[i * self.dim..(i + 1) * self.dim]
    }
    /// Position of β candidate j.
    pub fn b_pos(&self, j: usize) -> &[f64] {
        &self.bx[j * self.dim..(j + 1) * self.dim]
    }
    /// Direction of β candidate j.
    pub fn b_dir(&self, j: usize) -> &[f64] {
        &self.bv[j * self.dim..(j + 1) * self.dim]
    }
}

fn key(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| if *v == 0.0 { 0 } else { v.to_bits() }).collect()
}

/// The merge distance of [`Preprocess::for_sigma`], as a fraction of σ: samples of one class
/// closer than 1e-5 σ are one sample. Their kernel rows differ by at most about 1e-5 relative
/// (k by (d/σ)²/2 ≤ 5e-11, its gradient by d/σ), below what the QP's 1e-8 tolerances can tell
/// apart, so merging them moves the optimum by O(d/σ) only: a dropped sample's margin y·h differs
/// from its representative's by at most max|∇h|·d, its v̂ᵀ∇h by at most ‖H‖·d. Chosen below the
/// closest pairs of the built-in sets (2.6e-5 apart in curved-2d, so nothing merges there for
/// σ < 2.6), whose models therefore do not change; a larger distance is an explicit choice
/// ([`Preprocess::merge_distance`]).
pub const MERGE_FRACTION: f64 = 1e-5;

/// Pre-processing settings of [`TrainingSet::build_with`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Preprocess {
    /// Samples of one class at most this far apart (Euclidean, data units) are merged into the
    /// earliest; 0 (the default) merges exact duplicates only.
    pub merge_distance: f64,
}

impl Preprocess {
    /// Exact duplicates only (what [`TrainingSet::build`] does).
    pub fn exact() -> Self {
        Preprocess { merge_distance: 0.0 }
    }

    /// The merge distance [`MERGE_FRACTION`]·σ for a fit at kernel width σ.
    pub fn for_sigma(sigma: f64) -> Self {
        Preprocess { merge_distance: if sigma.is_finite() && sigma > 0.0 { MERGE_FRACTION * sigma } else { 0.0 } }
    }
}

/// What pre-processing did to the samples, every change counted (see the module documentation).
/// `input = endpoints + at_rest_end + duplicates + merged + kept`.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, schemars::JsonSchema)]
pub struct Preprocessing {
    /// Samples read.
    pub input: usize,
    /// The merge distance used (data units; 0: exact duplicates only).
    pub merge_distance: f64,
    /// Demonstration ends (one per demonstration).
    pub endpoints: usize,
    /// Samples on their demonstration's end position before the last one, collapsed into the end.
    pub at_rest_end: usize,
    /// Samples dropped as exact duplicates of an earlier kept sample of their class.
    pub duplicates: usize,
    /// Samples dropped as within the merge distance of an earlier kept sample of their class.
    pub merged: usize,
    /// Samples kept (the α candidates).
    pub kept: usize,
    /// Kept samples at rest (slower than the β threshold): α candidates without a direction.
    pub at_rest: usize,
    /// Kept samples with a direction (the β candidates of their class).
    pub moving: usize,
}

impl Preprocessing {
    /// One line for the CLI, e.g. `1372 samples: 28 demo ends, 81 at rest on them, 3 exact
    /// duplicates, 0 merged (≤ 1e-5), 1260 kept (151 at rest, 1109 moving)`.
    pub fn summary(&self) -> String {
        format!(
            "{} samples: {} demo ends, {} at rest on them, {} exact duplicates, {} merged (within {}), {} kept ({} at rest, {} moving)",
            self.input,
            self.endpoints,
            self.at_rest_end,
            self.duplicates,
            self.merged,
            crate::scale::sig3(self.merge_distance),
            self.kept,
            self.at_rest,
            self.moving
        )
    }
}

/// Kept positions of one class, found by distance: a hash grid of cell size d (exact keys when
/// d = 0).
struct Near {
    d: f64,
    cells: HashMap<Vec<i64>, Vec<usize>>,
    pos: Vec<Vec<f64>>,
}

impl Near {
    fn new(d: f64) -> Self {
        Near { d, cells: HashMap::new(), pos: vec![] }
    }
    fn cell(&self, x: &[f64]) -> Vec<i64> {
        x.iter().map(|v| (v / self.d).floor() as i64).collect()
    }
    /// True if a kept position lies within d of x.
    fn any_within(&self, x: &[f64]) -> bool {
        let c = self.cell(x);
        let n = c.len();
        let d2 = self.d * self.d;
        // Every neighbouring cell (3^N of them).
        let mut off = vec![-1i64; n];
        loop {
            let k: Vec<i64> = c.iter().zip(&off).map(|(a, b)| a.saturating_add(*b)).collect();
            if let Some(ids) = self.cells.get(&k) {
                if ids.iter().any(|&i| self.pos[i].iter().zip(x).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() <= d2) {
                    return true;
                }
            }
            let mut j = 0;
            while j < n && off[j] == 1 {
                off[j] = -1;
                j += 1;
            }
            if j == n {
                return false;
            }
            off[j] += 1;
        }
    }
    fn insert(&mut self, x: &[f64]) {
        let c = self.cell(x);
        self.cells.entry(c).or_default().push(self.pos.len());
        self.pos.push(x.to_vec());
    }
}

impl TrainingSet {
    /// Preprocesses a validated data set with exact-duplicate removal only
    /// ([`Preprocess::exact`]; see [`TrainingSet::build_with`]). `attractors` overrides the
    /// default (mean endpoint) per class label.
    pub fn build(data: &Dataset, attractors: &[(String, Vec<f64>)], path: &Path) -> Result<TrainingSet> {
        Self::build_with(data, attractors, path, &Preprocess::exact())
    }

    /// Preprocesses a validated data set (the steps of the module documentation). `attractors`
    /// overrides the default (mean endpoint) per class label.
    pub fn build_with(
        data: &Dataset,
        attractors: &[(String, Vec<f64>)],
        path: &Path,
        pre: &Preprocess,
    ) -> Result<TrainingSet> {
        for (label, a) in attractors {
            if !data.classes.iter().any(|c| &c.label == label) {
                return Err(TrainError::Parameter(format!(
                    "--attractor {label}=…: no class '{label}' in {}",
                    path.display()
                )));
            }
            if a.len() != data.dim {
                return Err(TrainError::Parameter(format!(
                    "--attractor {label}=…: {} coordinates, but the data has dimension {}",
                    a.len(),
                    data.dim
                )));
            }
        }
        let tol = pre.merge_distance;
        if !(tol.is_finite() && tol >= 0.0) {
            return Err(TrainError::Parameter(format!("merge distance must be finite and ≥ 0 (got {tol})")));
        }
        let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
        let dist2 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>();
        let mut samples = Vec::new();
        let mut seen: HashMap<Vec<u64>, (usize, usize)> = HashMap::new();
        let mut pp = Preprocessing { merge_distance: tol, ..Preprocessing::default() };
        let mut atts = Vec::new();
        for (ci, c) in data.classes.iter().enumerate() {
            let att = attractors
                .iter()
                .find(|(l, _)| *l == c.label)
                .map(|(_, a)| a.clone())
                .unwrap_or_else(|| c.mean_endpoint(data.dim));
            atts.push(att);
            let mut speeds: Vec<f64> =
                c.demos.iter().flat_map(|d| &d.velocities).map(|v| norm(v)).filter(|s| *s > 0.0).collect();
            speeds.sort_by(f64::total_cmp);
            let min_speed = speeds.get(speeds.len() / 2).copied().unwrap_or(0.0) * MIN_SPEED_FRACTION;
            let moving = |s: f64| s > min_speed && s > 0.0;
            let mut near = (tol > 0.0).then(|| Near::new(tol));
            for d in &c.demos {
                let n = d.positions.len();
                pp.input += n;
                // The end: the last sample and the run at rest on it before.
                let mut first_end = n.saturating_sub(1);
                if let Some(last) = d.positions.last() {
                    while first_end > 0 && dist2(&d.positions[first_end - 1], last) <= tol * tol {
                        first_end -= 1;
                    }
                }
                for k in 0..n {
                    let line = d.lines.get(k).copied().unwrap_or(0);
                    if k + 1 == n {
                        pp.endpoints += 1;
                        continue;
                    }
                    if k >= first_end {
                        pp.at_rest_end += 1;
                        continue;
                    }
                    let x = &d.positions[k];
                    match seen.get(&key(x)) {
                        Some(&(other, _)) if other == ci => {
                            pp.duplicates += 1;
                            continue;
                        }
                        Some(&(other, oline)) => {
                            return Err(TrainError::Dataset {
                                path: path.into(),
                                msg: format!(
                                    "classes '{}' (line {oline}) and '{}' (line {line}) both have a point at {:?}: no function can separate them",
                                    data.classes[other].label, c.label, x
                                ),
                            });
                        }
                        None => {}
                    }
                    if let Some(g) = near.as_mut() {
                        if g.any_within(x) {
                            pp.merged += 1;
                            seen.insert(key(x), (ci, line));
                            continue;
                        }
                        g.insert(x);
                    }
                    seen.insert(key(x), (ci, line));
                    let v = &d.velocities[k];
                    let s = norm(v);
                    let dir: Option<Vec<f64>> = moving(s).then(|| v.iter().map(|a| a / s).collect());
                    if dir.is_some() {
                        pp.moving += 1;
                    } else {
                        pp.at_rest += 1;
                    }
                    samples.push(Sample { x: x.clone(), class: ci, dir, line });
                }
            }
        }
        pp.kept = samples.len();
        let set = TrainingSet {
            dim: data.dim,
            labels: data.classes.iter().map(|c| c.label.clone()).collect(),
            attractors: atts,
            samples,
            duplicates_removed: pp.duplicates,
            endpoints: pp.endpoints,
            preprocessing: pp,
            virtual_constraints: vec![],
        };
        for (ci, l) in set.labels.iter().enumerate() {
            if !set.samples.iter().any(|s| s.class == ci && s.dir.is_some()) {
                return Err(TrainError::Dataset {
                    path: path.into(),
                    msg: format!("class '{l}': no moving sample left after removing demo end points (every velocity is zero or each demo has one point)"),
                });
            }
        }
        Ok(set)
    }

    /// The QP data of class `class` for kernel width σ, Lyapunov bound C and Hessian margin δ
    /// (see [`ClassProblem::hessian_margin`]).
    pub fn class_problem(&self, class: usize, sigma: f64, c_beta: f64, hessian_margin: Option<f64>) -> ClassProblem {
        let mut p = ClassProblem {
            class,
            dim: self.dim,
            precision: 1.0 / (2.0 * sigma * sigma),
            c_beta,
            attractor: self.attractors[class].clone(),
            ax: vec![],
            ay: vec![],
            bx: vec![],
            bv: vec![],
            bmargin: vec![],
            amargin: 1.0,
            hessian_margin,
        };
        for s in &self.samples {
            p.ax.extend_from_slice(&s.x);
            p.ay.push(if s.class == class { 1.0 } else { -1.0 });
            if s.class == class {
                if let Some(d) = &s.dir {
                    p.bx.extend_from_slice(&s.x);
                    p.bv.extend_from_slice(d);
                    p.bmargin.push(0.0);
                }
            }
        }
        for v in self.virtual_constraints.iter().filter(|v| v.class == class) {
            p.bx.extend_from_slice(&v.x);
            p.bv.extend_from_slice(&v.dir);
            p.bmargin.push(v.margin);
        }
        p
    }

    /// Positions and velocities of class `class`'s samples (all of them, for the base DS).
    pub fn class_points(data: &Dataset, class: usize) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let c = &data.classes[class];
        let x = c.demos.iter().flat_map(|d| d.positions.iter().cloned()).collect();
        let v = c.demos.iter().flat_map(|d| d.velocities.iter().cloned()).collect();
        (x, v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{ClassData, Demo};

    fn demo(name: &str, pts: &[([f64; 2], [f64; 2])]) -> Demo {
        Demo {
            name: name.into(),
            positions: pts.iter().map(|(p, _)| p.to_vec()).collect(),
            velocities: pts.iter().map(|(_, v)| v.to_vec()).collect(),
            lines: vec![],
        }
    }

    /// Class a: one demo moving to (0,0), resting there 3 samples, then its end; a second demo
    /// with an exact duplicate of the first's start and a point 1e-6 from its second sample.
    /// Class b: one plain demo to (1,1).
    fn data() -> Dataset {
        let a0 = demo(
            "a0",
            &[
                ([-1.0, 0.0], [1.0, 0.0]),
                ([-0.5, 0.0], [1.0, 0.0]),
                ([-0.2, 0.0], [0.5, 0.0]),
                ([0.0, 0.0], [0.0, 0.0]),
                ([0.0, 0.0], [0.0, 0.0]),
                ([0.0, 0.0], [0.0, 0.0]),
                ([0.0, 0.0], [0.0, 0.0]),
            ],
        );
        let a1 = demo(
            "a1",
            &[
                ([-1.0, 0.0], [1.0, 0.0]),
                ([-0.5, 1e-6], [1.0, 0.0]),
                ([-0.3, 0.3], [1.0, -1.0]),
                ([0.0, 0.0], [0.0, 0.0]),
            ],
        );
        let b0 = demo("b0", &[([2.0, 2.0], [-1.0, -1.0]), ([1.5, 1.5], [-1.0, -1.0]), ([1.0, 1.0], [0.0, 0.0])]);
        Dataset {
            dim: 2,
            classes: vec![
                ClassData { label: "a".into(), demos: vec![a0, a1] },
                ClassData { label: "b".into(), demos: vec![b0] },
            ],
        }
    }

    #[test]
    fn rest_at_the_end_collapses_into_the_end_and_duplicates_are_counted() {
        let set = TrainingSet::build(&data(), &[], Path::new("t")).unwrap();
        let p = &set.preprocessing;
        assert_eq!(p.input, 14);
        assert_eq!(p.endpoints, 3);
        // a0's three samples resting on (0,0) before its last one.
        assert_eq!(p.at_rest_end, 3);
        assert_eq!(p.duplicates, 1);
        assert_eq!(p.merged, 0);
        assert_eq!(p.kept, 7);
        assert_eq!(p.at_rest, 0);
        assert_eq!(p.moving, 7);
        assert_eq!(p.input, p.endpoints + p.at_rest_end + p.duplicates + p.merged + p.kept);
        assert_eq!(set.duplicates_removed, 1);
        assert_eq!(set.endpoints, 3);
        assert!(!set.samples.iter().any(|s| s.x == [0.0, 0.0]), "no α candidate on the attractor");
    }

    #[test]
    fn merging_drops_the_later_of_two_close_samples_only_within_the_distance() {
        let d = data();
        let exact = TrainingSet::build_with(&d, &[], Path::new("t"), &Preprocess { merge_distance: 0.0 }).unwrap();
        let small = TrainingSet::build_with(&d, &[], Path::new("t"), &Preprocess { merge_distance: 5e-7 }).unwrap();
        let merge = TrainingSet::build_with(&d, &[], Path::new("t"), &Preprocess { merge_distance: 2e-6 }).unwrap();
        assert_eq!(exact.samples.len(), small.samples.len());
        assert_eq!(small.preprocessing.merged, 0);
        assert_eq!(merge.preprocessing.merged, 1);
        assert_eq!(merge.samples.len() + 1, exact.samples.len());
        // The earlier sample stands for both.
        assert!(merge.samples.iter().any(|s| s.x == [-0.5, 0.0]));
        assert!(!merge.samples.iter().any(|s| s.x == [-0.5, 1e-6]));
        assert_eq!(Preprocess::for_sigma(0.01).merge_distance, MERGE_FRACTION * 0.01);
        assert!(TrainingSet::build_with(&d, &[], Path::new("t"), &Preprocess { merge_distance: f64::NAN }).is_err());
    }

    #[test]
    fn a_slow_sample_is_at_rest_and_not_a_beta_candidate() {
        let mut d = data();
        // Median speed of class a is 1; 0.005 is below the 1% threshold.
        d.classes[0].demos[1].velocities[2] = vec![0.005, 0.0];
        let set = TrainingSet::build(&d, &[], Path::new("t")).unwrap();
        assert_eq!(set.preprocessing.at_rest, 1);
        let p = set.class_problem(0, 0.5, 10.0, None);
        assert_eq!(p.n_beta(), set.preprocessing.moving - 2, "class b's two moving samples are not a's β");
    }

    #[test]
    fn the_grid_finds_neighbours_across_cells_in_every_dimension() {
        let mut g = Near::new(0.1);
        g.insert(&[0.099, 0.0, -0.001]);
        assert!(g.any_within(&[0.101, 0.0, 0.001]));
        assert!(!g.any_within(&[0.2, 0.0, 0.0]));
        assert!(!g.any_within(&[0.099, 0.08, 0.08]));
    }
}
