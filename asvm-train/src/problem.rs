//! From demonstrations to the per-class training problem: α candidates (every sample but each
//! demo's last, labelled ±1 one-vs-all), β candidates (the class's own samples that move, with
//! unit velocities), duplicates removed and cross-class conflicts reported.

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
    /// Final samples of demos (neither α nor β candidates).
    pub endpoints: usize,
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

impl TrainingSet {
    /// Preprocesses a validated data set. `attractors` overrides the default (mean endpoint) per
    /// class label.
    pub fn build(data: &Dataset, attractors: &[(String, Vec<f64>)], path: &Path) -> Result<TrainingSet> {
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
        let mut samples = Vec::new();
        let mut seen: HashMap<Vec<u64>, (usize, usize)> = HashMap::new();
        let (mut dups, mut ends) = (0, 0);
        let mut atts = Vec::new();
        for (ci, c) in data.classes.iter().enumerate() {
            let att = attractors
                .iter()
                .find(|(l, _)| *l == c.label)
                .map(|(_, a)| a.clone())
                .unwrap_or_else(|| c.mean_endpoint(data.dim));
            atts.push(att);
            let mut speeds: Vec<f64> = c
                .demos
                .iter()
                .flat_map(|d| &d.velocities)
                .map(|v| v.iter().map(|a| a * a).sum::<f64>().sqrt())
                .filter(|s| *s > 0.0)
                .collect();
            speeds.sort_by(f64::total_cmp);
            let min_speed = speeds.get(speeds.len() / 2).copied().unwrap_or(0.0) * MIN_SPEED_FRACTION;
            for d in &c.demos {
                let n = d.positions.len();
                for k in 0..n {
                    let line = d.lines.get(k).copied().unwrap_or(0);
                    if k + 1 == n {
                        ends += 1;
                        continue;
                    }
                    let x = &d.positions[k];
                    match seen.get(&key(x)) {
                        Some(&(other, _)) if other == ci => {
                            dups += 1;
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
                        None => {
                            seen.insert(key(x), (ci, line));
                        }
                    }
                    let v = &d.velocities[k];
                    let s = v.iter().map(|a| a * a).sum::<f64>().sqrt();
                    let dir = (s > min_speed && s > 0.0).then(|| v.iter().map(|a| a / s).collect());
                    samples.push(Sample { x: x.clone(), class: ci, dir, line });
                }
            }
        }
        let set = TrainingSet {
            dim: data.dim,
            labels: data.classes.iter().map(|c| c.label.clone()).collect(),
            attractors: atts,
            samples,
            duplicates_removed: dups,
            endpoints: ends,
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
