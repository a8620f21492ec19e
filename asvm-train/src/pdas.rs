//! A primal-dual active-set finish (Hintermüller, Ito & Kunisch 2002) of one class's dual, from
//! the point of [`crate::newton`].
//!
//! With γ eliminated and Z held (as in [`crate::smo`]) the dual is a box-constrained QP with one
//! equality Σ yα = 0. Each iteration predicts the whole active set at once from the point and its
//! gradient: a variable the last solve put outside its box goes to that bound, a variable at a
//! bound whose multiplier has the wrong sign is freed, the rest keep their place. The free set F
//! is then solved exactly: the minimiser on F with the others at their bounds and Σ yα = 0, by the
//! Jacobi-scaled dense Cholesky factorisation of [`crate::newton`] with iterative refinement. It
//! stops when the set repeats. It changes hundreds of bounds per iteration, so on a degenerate
//! face (hundreds of nearly active constraints) it does not cycle the way a method that releases
//! and fixes one variable at a time does.
//!
//! The gradient of a dense problem at large C is a sum of terms of size C·2λ that cancel to the
//! Lyapunov values: its rounding error (ε times the sum of the terms' sizes, per variable) can
//! exceed the tolerance, and a multiplier within it of zero has no measurable sign. Such a
//! variable keeps its place ([`PdasSettings::noise`]).

use crate::error::Result;
use crate::newton::{bias, DenseFactor, Work};
use crate::problem::ClassProblem;

/// Settings, with their defaults.
#[derive(Debug, Clone)]
pub struct PdasSettings {
    /// Most iterations (set predictions) before it gives up (default 10).
    pub max_iter: usize,
    /// A fixed variable is freed only if its multiplier is wrong-signed by more than this many
    /// times the rounding bound of its gradient (ε Σ_l |Q̃_kl x_l|, default 0.1).
    pub noise: f64,
    /// Refinement solves per iteration (default 3).
    pub refine: usize,
    /// Most free variables (default 5,000: the factorisation costs |F|³/3).
    pub max_free: usize,
}

impl Default for PdasSettings {
    fn default() -> Self {
        PdasSettings { max_iter: 10, noise: 0.1, refine: 3, max_free: 5000 }
    }
}

/// What a PDAS run reached.
#[derive(Debug, Clone)]
pub struct PdasReport {
    /// The set repeated with every free variable inside its box.
    pub converged: bool,
    /// Set predictions.
    pub iterations: usize,
    /// Free variables at the end.
    pub free: usize,
    /// Bounds changed in all.
    pub changes: usize,
}

/// PDAS gives up when this many predictions in a row have not changed fewer bounds than the
/// fewest so far.
const STALL: usize = 3;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Place {
    Lower,
    Upper,
    Free,
}

/// Runs PDAS on `w` (α, β in the box with Σ yα = 0; Z held at `w.t`). On convergence `w.x` is its
/// point; otherwise `w.x` is restored to where it started.
pub(crate) fn face(
    p: &ClassProblem,
    w: &mut Work,
    s: &PdasSettings,
    cancel: &dyn Fn() -> Result<()>,
) -> Result<PdasReport> {
    let (na, n) = (w.d.na, w.d.n);
    let x0 = w.x.clone();
    let mut g = w.gradient();
    let eta: Vec<f64> = w.noise.iter().map(|v| v * s.noise).collect();
    let mut place: Vec<Place> = (0..n)
        .map(|k| {
            if w.x[k] <= 0.0 {
                Place::Lower
            } else if w.x[k] >= w.ub(k) {
                Place::Upper
            } else {
                Place::Free
            }
        })
        .collect();
    let free_a: Vec<usize> = (0..na).filter(|&k| place[k] == Place::Free).collect();
    let mut nu = bias(p, &g, &free_a);
    w.f.clear();
    w.k.clear();
    let mut report = PdasReport { converged: false, iterations: 0, free: 0, changes: 0 };
    let (mut fewest, mut stalled) = (usize::MAX, 0);
    for it in 0..s.max_iter {
        cancel()?;
        report.iterations = it + 1;
        let mut next = place.clone();
        let mut changed = 0;
        for k in 0..n {
            let r = g[k] + if k < na { nu * p.ay[k] } else { 0.0 };
            next[k] = match place[k] {
                Place::Free if w.x[k] <= 0.0 => Place::Lower,
                Place::Free if w.x[k] >= w.ub(k) => Place::Upper,
                Place::Lower if r < -eta[k] => Place::Free,
                Place::Upper if r > eta[k] => Place::Free,
                q => q,
            };
            if next[k] != place[k] {
                changed += 1;
            }
        }
        if changed == 0 && it > 0 {
            report.converged = true;
            break;
        }
        // Not settling: the face is too degenerate for a prediction of the whole set.
        if changed < fewest {
            (fewest, stalled) = (changed, 0);
        } else {
            stalled += 1;
            if stalled >= STALL {
                break;
            }
        }
        report.changes += changed;
        for k in 0..n {
            match next[k] {
                Place::Lower => w.x[k] = 0.0,
                Place::Upper => w.x[k] = w.ub(k),
                Place::Free => {}
            }
        }
        // F: the kept free variables (their rows of Q̃_FF are kept), then the new ones.
        let keep: Vec<usize> = (0..w.f.len()).filter(|&i| next[w.f[i]] == Place::Free).collect();
        let mut in_f = vec![false; n];
        w.f.iter().for_each(|&k| in_f[k] = true);
        let add: Vec<usize> = (0..n).filter(|&k| next[k] == Place::Free && !in_f[k]).collect();
        place = next;
        if keep.len() + add.len() > s.max_free {
            break;
        }
        w.reshape(&keep, &add);
        let m = w.f.len();
        g = w.gradient();
        if m > 0 {
            let a_f: Vec<f64> = w.f.iter().map(|&k| if k < na { p.ay[k] } else { 0.0 }).collect();
            let mut gf: Vec<f64> = w.f.iter().map(|&k| g[k]).collect();
            let Some(factor) = DenseFactor::new(&w.k, m) else {
                w.x = x0;
                w.gradient();
                return Ok(report);
            };
            let a_sol = factor.solve(std::slice::from_ref(&a_f)).remove(0);
            let aw2: f64 = a_f.iter().zip(&a_sol).map(|(a, b)| a * b).sum();
            for _ in 0..=s.refine {
                // Σ yα after the fixed α moved.
                let e: f64 = -(0..na).map(|k| w.x[k] * p.ay[k]).sum::<f64>();
                let rhs1: Vec<f64> = gf.iter().map(|v| -v).collect();
                let sol = factor.solve(&[rhs1]).remove(0);
                let aw1: f64 = a_f.iter().zip(&sol).map(|(a, b)| a * b).sum();
                let step_nu = if aw2.abs() > 0.0 { (aw1 - e) / aw2 } else { 0.0 };
                let dir: Vec<f64> = (0..m).map(|i| sol[i] - step_nu * a_sol[i]).collect();
                for i in 0..m {
                    w.x[w.f[i]] += dir[i];
                }
                // The gradient on F after the step, from Q̃_FF (exact in exact arithmetic).
                for i in 0..m {
                    gf[i] += (0..m).map(|j| w.k[i * m + j] * dir[j]).sum::<f64>();
                }
                if aw2.abs() > 0.0 {
                    nu = step_nu;
                }
            }
            g = w.gradient();
            if a_f.iter().all(|a| *a == 0.0) {
                let free_a: Vec<usize> = vec![];
                nu = bias(p, &g, &free_a);
            }
        }
        report.free = m;
    }
    if !report.converged {
        w.x = x0;
        w.gradient();
    }
    Ok(report)
}

/// [`face`], then Z's exact value for its α and β and [`face`] again until Z no longer moves
/// (relative `tol`). On convergence `w` is at the point found; otherwise `w` (α, β and Z) is
/// restored.
pub(crate) fn refine(
    p: &ClassProblem,
    w: &mut Work,
    s: &PdasSettings,
    zz: (&nalgebra::DMatrix<f64>, f64),
    tol: f64,
    cancel: &dyn Fn() -> Result<()>,
) -> Result<PdasReport> {
    let (x0, t0) = (w.x.clone(), w.t.clone());
    let mut total = face(p, w, s, cancel)?;
    for _ in 0..5 {
        if !total.converged || w.d.nz == 0 {
            break;
        }
        let t = crate::smo::z_exact(&w.d, &w.x, &w.t, zz.0, zz.1);
        let change = t.iter().zip(&w.t).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let size = t.iter().map(|v| v.abs()).fold(0.0, f64::max);
        w.set_t(t);
        if !(change > tol * size.max(1e-300)) {
            break;
        }
        let rep = face(p, w, s, cancel)?;
        total =
            PdasReport { iterations: total.iterations + rep.iterations, changes: total.changes + rep.changes, ..rep };
    }
    if !total.converged {
        w.x = x0;
        w.set_t(t0);
        w.gradient();
    }
    Ok(total)
}
