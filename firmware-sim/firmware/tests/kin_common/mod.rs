//! Shared helpers of the kinematics tests: the reference vectors and a small deterministic RNG.
#![allow(dead_code)]

use asvm_firmware::robot::{JointVector, RobotParams, Twist, DOF};
use nalgebra::{Matrix4, SMatrix};

/// One case of `tests/data/test_vectors.json` (Pinocchio / roboticstoolbox / numpy).
#[derive(serde::Deserialize)]
pub struct Case {
    pub q: Vec<f64>,
    #[serde(rename = "T")]
    pub t: Vec<Vec<f64>>,
    #[serde(rename = "J")]
    pub j: Vec<Vec<f64>>,
    pub xdot: Vec<f64>,
    #[serde(rename = "W_diag")]
    pub w_diag: Vec<f64>,
    pub eps: f64,
    pub lam_max: f64,
    pub sigma_min: f64,
    pub lambda2: f64,
    pub qdot: Vec<f64>,
}

impl Case {
    pub fn q(&self) -> JointVector<f64> {
        JointVector::from_column_slice(&self.q)
    }
    pub fn pose(&self) -> Matrix4<f64> {
        Matrix4::from_fn(|r, c| self.t[r][c])
    }
    pub fn jacobian(&self) -> SMatrix<f64, 6, DOF> {
        SMatrix::from_fn(|r, c| self.j[r][c])
    }
    pub fn xdot(&self) -> Twist<f64> {
        Twist::from_column_slice(&self.xdot)
    }
    pub fn weights(&self) -> JointVector<f64> {
        JointVector::from_column_slice(&self.w_diag)
    }
    pub fn qdot(&self) -> JointVector<f64> {
        JointVector::from_column_slice(&self.qdot)
    }
}

pub fn cases() -> Vec<Case> {
    let cases: Vec<Case> = serde_json::from_str(include_str!("../data/test_vectors.json")).unwrap();
    assert_eq!(cases.len(), 6);
    cases
}

/// splitmix64 ([`asvm_core::rng::splitmix64`]): reproducible random configurations without an RNG
/// crate.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        asvm_core::rng::splitmix64(&mut self.0)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    /// A configuration inside the joint limits (base x, y in ±2 m, yaw in ±π).
    pub fn configuration(&mut self, p: &RobotParams<f64>) -> JointVector<f64> {
        JointVector::from_fn(|i, _| match i {
            0 | 1 => self.uniform(-2.0, 2.0),
            2 => self.uniform(-std::f64::consts::PI, std::f64::consts::PI),
            _ => self.uniform(p.limits.lower[i], p.limits.upper[i]),
        })
    }
    /// A configuration near the stretched-arm singularity: a2, a4, a6 within ±`half_width`.
    pub fn near_stretched(&mut self, p: &RobotParams<f64>, half_width: f64) -> JointVector<f64> {
        let mut q = self.configuration(p);
        for i in [4, 6, 8] {
            q[i] = self.uniform(-half_width, half_width);
        }
        q
    }
}

pub fn max_abs_diff<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>) -> f64 {
    (a - b).abs().max()
}
