//! The Hessian constraint and the certification search on planted failures: a saddle at x*
//! that the paper's QP produces (now a strict maximum), and a spurious attractor in a gap
//! between demonstrations (now removed, the model certified, checked on a denser grid than the
//! trainer's).

use asvm_core::ScalarKind;
use asvm_train::analysis::{
    field_from_trained, find_spurious, grid_convergence, hessian_eigenvalues, Region, SimOptions,
};
use asvm_train::certify::box_gradient_nonzero;
use asvm_train::data::{ClassData, Dataset, Demo};
use asvm_train::hfun::HFunction;
use asvm_train::train::{train, BaseDsChoice, TrainOptions};
use std::path::Path;

/// A demonstration of `n` equal steps from `from` to `to` at unit speed, at rest at the end.
fn demo(name: &str, from: [f64; 2], to: [f64; 2], n: usize) -> Demo {
    let mut positions = vec![];
    let mut velocities = vec![];
    for k in 0..=n {
        let t = k as f64 / n as f64;
        positions.push(vec![from[0] + t * (to[0] - from[0]), from[1] + t * (to[1] - from[1])]);
        let s = if k == n { 0.0 } else { 1.0 };
        velocities.push(vec![s * (to[0] - from[0]), s * (to[1] - from[1])]);
    }
    Demo { name: name.into(), lines: vec![], positions, velocities }
}

/// Class a reaches (0, 0) along the y axis from both sides: its α support vectors sit on both
/// sides of x* along y, so the unconstrained h_a dips at x* along y (a saddle).
fn saddle_data() -> Dataset {
    Dataset {
        dim: 2,
        classes: vec![
            ClassData {
                label: "a".into(),
                demos: vec![demo("a0", [0.0, 1.0], [0.0, 0.0], 5), demo("a1", [0.0, -1.0], [0.0, 0.0], 5)],
            },
            ClassData {
                label: "b".into(),
                demos: vec![demo("b0", [1.0, 1.0], [1.0, 0.0], 5), demo("b1", [1.0, -1.0], [1.0, 0.0], 5)],
            },
        ],
    }
}

#[test]
fn planted_saddle_becomes_a_strict_maximum() {
    let data = saddle_data();
    let sigma = 0.1;
    let mut old = TrainOptions { sigma, ..TrainOptions::default() };
    old.fit.hessian_margin = None;
    let (m0, _) = train(&data, Path::new("saddle"), &old, &|_, _| {}).unwrap();
    let a0 = &m0.classes[0];
    assert!(!a0.checks.strict_maximum, "the planted saddle is not there: {:?}", a0.checks.hessian_eigenvalues);
    assert!(*a0.checks.hessian_eigenvalues.last().unwrap() > 10.0, "{:?}", a0.checks.hessian_eigenvalues);

    let (m, warnings) =
        train(&data, Path::new("saddle"), &TrainOptions { sigma, ..TrainOptions::default() }, &|_, _| {}).unwrap();
    let delta = asvm_train::fit::DEFAULT_HESSIAN_MARGIN / (sigma * sigma);
    for c in &m.classes {
        let top = *c.checks.hessian_eigenvalues.last().unwrap();
        assert!(
            c.checks.strict_maximum && top <= -delta * (1.0 - 1e-6),
            "{}: {:?}",
            c.label,
            c.checks.hessian_eigenvalues
        );
        // The model as stored (f32) meets the margins and has no Lyapunov violation.
        assert!(c.checks.worst_margin >= 0.0, "{}: margin {}", c.label, c.checks.worst_margin);
        assert_eq!(c.checks.lyapunov_violations, 0);
        // The QP's own optimum (the trainer's f64 h, against the margins it solved, which include
        // the f32 safety margins) holds them exactly: margins 1, no violation, ∇h(x*) = 0.
        let t = c.checks.trainer_f64.as_ref().expect("the trainer's checks");
        assert!(t.worst_margin >= -1e-9, "{}: margin {}", c.label, t.worst_margin);
        assert_eq!(t.lyapunov_violations, 0);
        assert!(t.grad_at_attractor < 1e-9);
        // ‖w‖² = Σα + δ tr Z at the optimum (complementarity of the LMI).
        let rel = (c.checks.w_norm2 - c.checks.w_norm2_expected).abs() / c.checks.w_norm2;
        assert!(rel < 1e-7, "{}: ‖w‖² {} vs {}", c.label, c.checks.w_norm2, c.checks.w_norm2_expected);
        assert_eq!(c.checks.hessian_margin, Some(delta));
    }
    // The constraint is active for a (it changed the optimum: the primal ½‖w‖², minus the dual
    // objective, grew) and x* is now a maximum at exactly the margin along y.
    let a = &m.classes[0];
    assert!(a.checks.curvature_active && a.h.has_curvature());
    assert!(a.stats.objective < a0.stats.objective - 1e-3, "{} vs {}", a.stats.objective, a0.stats.objective);
    // The QP's δ is δ plus the f32 safety margin (checks.safety.hessian_margin); the trainer's h
    // meets it exactly, the stored model at least δ.
    let solved = a.checks.safety.as_ref().and_then(|s| s.hessian_margin).expect("the δ solved");
    assert!(solved >= delta && solved < 1.01 * delta, "{solved} vs {delta}");
    let t = a.checks.trainer_f64.as_ref().expect("the trainer's checks");
    assert!((t.hessian_eigenvalues.last().unwrap() + solved).abs() < 1e-6 * solved, "{:?}", t.hessian_eigenvalues);
    assert!(*a.checks.hessian_eigenvalues.last().unwrap() <= -delta, "{:?}", a.checks.hessian_eigenvalues);
    assert!(!warnings.iter().any(|w| w.msg.contains("NOT a strict maximum")));
    // The model as written (f32, the core evaluator's curvature term): still a strict maximum,
    // and the trainer's h agrees with the f64 file's evaluator.
    let f32f = field_from_trained(&m, ScalarKind::F32).unwrap();
    let ev = hessian_eigenvalues(f32f.as_ref(), 0, &f32f.attractor(0));
    assert!(ev.iter().all(|e| *e < -0.5 * delta), "f32 file: {ev:?}");
    let f64f = field_from_trained(&m, ScalarKind::F64).unwrap();
    for x in [[0.0, 0.05], [0.03, -0.2], [0.5, 0.5], [-0.1, 0.0]] {
        let (h, g) = a.h.value_grad(&x);
        let (hc, gc) = f64f.class_value_grad(0, &x);
        assert!((h - hc).abs() < 1e-9 * (1.0 + h.abs()), "h at {x:?}: {h} vs {hc}");
        for i in 0..2 {
            assert!((g[i] - gc[i]).abs() < 1e-8 * (1.0 + g[i].abs()), "∇h at {x:?}: {g:?} vs {gc:?}");
        }
    }
}

fn rest_demo(name: &str, pts: &[[f64; 2]], vel: [f64; 2]) -> Demo {
    let n = pts.len();
    Demo {
        name: name.into(),
        lines: vec![],
        positions: pts.iter().map(|p| p.to_vec()).collect(),
        velocities: (0..n).map(|k| if k + 1 == n { vec![0.0, 0.0] } else { vel.to_vec() }).collect(),
    }
}

/// Class a: a dense demonstration from (−1, 0) to x* = (0, 0), and one whose samples stop at
/// x = 1.2 and then jump to x* (a gap of 4σ): without certification h_a has a maximum at the
/// gap's start that traps the starts around it.
fn gap_data() -> Dataset {
    let mut a0: Vec<[f64; 2]> = (0..=10).map(|k| [-1.0 + 0.1 * k as f64, 0.0]).collect();
    a0[10] = [0.0, 0.0];
    let a1 = [[1.6, 0.0], [1.4, 0.0], [1.2, 0.0], [0.0, 0.0]];
    Dataset {
        dim: 2,
        classes: vec![
            ClassData {
                label: "a".into(),
                demos: vec![rest_demo("a0", &a0, [1.0, 0.0]), rest_demo("a1", &a1, [-1.0, 0.0])],
            },
            ClassData {
                label: "b".into(),
                demos: vec![demo("b0", [-1.0, 3.0], [0.0, 3.0], 10), demo("b1", [1.0, 3.0], [0.0, 3.0], 10)],
            },
        ],
    }
}

#[test]
fn planted_spurious_attractor_is_removed() {
    let data = gap_data();
    let opts = |certify: bool| {
        let mut o = TrainOptions { sigma: 0.3, base_ds: BaseDsChoice::Linear, ..TrainOptions::default() };
        o.certify.enabled = certify;
        o
    };
    let sim = SimOptions { stop_rel: 1.0, ..SimOptions::default() };
    let (m0, _) = train(&data, Path::new("gap"), &opts(false), &|_, _| {}).unwrap();
    let f0 = field_from_trained(&m0, ScalarKind::F32).unwrap();
    // A grid denser than the certification's 41 × 41.
    let starts = Region::around(Some(&data), f0.as_ref(), 1.5).grid(61);
    let (g0, t0) = grid_convergence(f0.as_ref(), &starts, &sim, false);
    let planted = find_spurious(f0.as_ref(), &t0);
    let in_gap = |p: &[f64]| p[0] > 0.5 && p[0] < 2.0 && p[1].abs() < 0.5;
    assert!(
        planted.iter().any(|s| s.class == "a" && in_gap(&s.position) && s.starts > 100),
        "the planted spurious attractor is not there: {planted:?}"
    );
    assert!(g0.fraction[0] < 0.95, "{:?}", g0.fraction);

    let (m, _) = train(&data, Path::new("gap"), &opts(true), &|_, _| {}).unwrap();
    let cert = m.certificate.as_ref().expect("a certificate");
    assert_eq!(cert.starts, 41 * 41);
    let ca = &cert.classes[0];
    assert!(ca.virtual_constraints > 0 && ca.fraction >= 0.99, "{ca:?}");
    // The virtual constraints are β support vectors of the model as written.
    let f = field_from_trained(&m, ScalarKind::F32).unwrap();
    let betas = |f: &dyn asvm_train::analysis::Field| f.support_vectors(0).iter().filter(|s| s.2).count();
    assert!(betas(f.as_ref()) > betas(f0.as_ref()));
    // Rechecked on the denser grid: the trap in the gap is gone and both classes converge from
    // at least 99 % of their starts.
    let (g, t) = grid_convergence(f.as_ref(), &starts, &sim, false);
    let left = find_spurious(f.as_ref(), &t);
    assert!(!left.iter().any(|s| in_gap(&s.position)), "{left:?}");
    for m in 0..2 {
        assert!(g.fraction[m] >= 0.99, "class {m}: {}/{}", g.converged_own[m], g.starts[m]);
    }
    // The certificate's own count agrees with the denser recount to within a point.
    assert!((g.fraction[0] - ca.fraction).abs() < 0.01, "{} vs {}", g.fraction[0], ca.fraction);
    // x* stays a strict maximum.
    for m in 0..2 {
        let ev = hessian_eigenvalues(f.as_ref(), m, &f.attractor(m));
        assert!(ev.iter().all(|e| *e < 0.0), "{ev:?}");
    }
}

#[test]
fn workspace_must_match_the_data() {
    let data = gap_data();
    let mut o = TrainOptions { sigma: 0.3, base_ds: BaseDsChoice::Linear, ..TrainOptions::default() };
    o.certify.enabled = true;
    o.certify.workspace = Some(asvm_train::certify::parse_workspace("-1,-1,-1:1,1,1").unwrap());
    let e = train(&data, Path::new("gap"), &o, &|_, _| {}).unwrap_err().to_string();
    assert!(e.contains("--workspace") && e.contains("dimension 2"), "{e}");
    for bad in ["1,2", "0,0:1", "1,0:0,1", "a,0:1,1", "0,0:inf,1", ""] {
        assert!(asvm_train::certify::parse_workspace(bad).is_err(), "{bad:?} accepted");
    }
    let r = asvm_train::certify::parse_workspace("-1,-2:1,2").unwrap();
    assert_eq!((r.lo, r.hi), (vec![-1.0, -2.0], vec![1.0, 2.0]));
}

/// A deterministic stream in [−1, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// A random h in `n` dimensions: `k` centres with α and β terms, γ and a PSD curvature Z.
fn random_h(r: &mut Lcg, n: usize, k: usize, sigma: f64) -> HFunction {
    let centres = (0..k)
        .map(|_| {
            let x: Vec<f64> = (0..n).map(|_| 2.0 * r.next()).collect();
            let v: Vec<f64> = (0..n).map(|_| r.next()).collect();
            let vn = v.iter().map(|a| a * a).sum::<f64>().sqrt().max(1e-9);
            (x, 3.0 * r.next(), 2.0 * (r.next() + 1.0), v.iter().map(|a| a / vn).collect())
        })
        .collect();
    let att: Vec<f64> = (0..n).map(|_| r.next()).collect();
    let gamma: Vec<f64> = (0..n).map(|_| r.next()).collect();
    let b: Vec<f64> = (0..n * n).map(|_| r.next()).collect();
    // Z = BBᵀ.
    let z: Vec<f64> =
        (0..n * n).map(|ij| (0..n).map(|l| b[(ij / n) * n + l] * b[(ij % n) * n + l]).sum::<f64>()).collect();
    HFunction::new(1.0 / (2.0 * sigma * sigma), 0.3, centres, att, gamma).with_curvature(&z)
}

fn spectral_norm(m: &[f64], n: usize) -> f64 {
    let a = nalgebra::DMatrix::from_row_slice(n, n, m);
    let s = a.clone() + a.transpose();
    (s * 0.5).symmetric_eigenvalues().iter().fold(0.0f64, |acc, e| acc.max(e.abs()))
}

#[test]
fn hessian_bound_bounds_the_hessian_and_the_gradient_change() {
    let mut r = Lcg(42);
    let mut tight = 0.0f64;
    for case in 0..60 {
        let n = 1 + case % 3;
        let sigma = [0.2, 0.5, 1.3][case % 3];
        let h = random_h(&mut r, n, 1 + case % 7, sigma);
        let p: Vec<f64> = (0..n).map(|_| 2.5 * r.next()).collect();
        let rho = sigma * (0.05 + 1.5 * (r.next() + 1.0));
        let bound = h.hessian_bound(&p, rho);
        let (_, gp) = h.value_grad(&p);
        for _ in 0..200 {
            // A point of the ball (directions and radii spread, the boundary included).
            let d: Vec<f64> = (0..n).map(|_| r.next()).collect();
            let dn = d.iter().map(|a| a * a).sum::<f64>().sqrt().max(1e-12);
            let t = rho * (r.next() * 0.5 + 0.5).min(1.0);
            let x: Vec<f64> = (0..n).map(|i| p[i] + t * d[i] / dn).collect();
            let hn = spectral_norm(&h.hessian(&x), n);
            assert!(hn <= bound, "case {case}: ‖H(x)‖ = {hn} above the bound {bound}");
            tight = tight.max(hn / bound);
            let (_, gx) = h.value_grad(&x);
            let dg = gx.iter().zip(&gp).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
            assert!(dg <= bound * t * (1.0 + 1e-9) + 1e-12, "case {case}: ‖Δ∇h‖ = {dg} > {bound}·{t}");
        }
    }
    // Not vacuous: somewhere the bound is within a factor of 20 of the Hessian it bounds.
    assert!(tight > 0.05, "the bound is never tighter than {tight}");
}

#[test]
fn a_ball_about_a_critical_point_is_never_proven() {
    let mut r = Lcg(7);
    let mut tried = 0;
    for case in 0..20 {
        let n = 1 + case % 3;
        let h = random_h(&mut r, n, 4, 0.5);
        // Climb h to a critical point (small steps along ∇h until it vanishes).
        let mut x: Vec<f64> = (0..n).map(|_| r.next()).collect();
        for _ in 0..20000 {
            let (_, g) = h.value_grad(&x);
            x.iter_mut().zip(&g).for_each(|(a, b)| *a += 0.002 * b);
        }
        let (_, g) = h.value_grad(&x);
        if g.iter().map(|a| a * a).sum::<f64>().sqrt() > 1e-6 {
            continue;
        }
        tried += 1;
        for rho in [1e-3, 0.05, 0.3] {
            let off: Vec<f64> = x.iter().map(|a| a + 0.5 * rho / (n as f64).sqrt()).collect();
            assert!(!h.gradient_nonzero_in_ball(&off, rho), "case {case}: critical point at {x:?} in a proven ball");
            // A box off-centre about it, halved down to 4 times.
            let half = vec![rho / (n as f64).sqrt(); n];
            let c: Vec<f64> = x.iter().zip(&half).map(|(a, w)| a + 0.7 * w).collect();
            assert!(!box_gradient_nonzero(&h, &c, &half, 8), "case {case}: critical point at {x:?} in a proven box");
        }
    }
    assert!(tried >= 5, "only {tried} of 20 ascents reached a critical point");
}

#[test]
fn certificate_proves_cells_free_of_critical_points() {
    let data = gap_data();
    let mut o = TrainOptions { sigma: 0.3, base_ds: BaseDsChoice::Linear, ..TrainOptions::default() };
    o.certify.enabled = true;
    let (m, _) = train(&data, Path::new("gap"), &o, &|_, _| {}).unwrap();
    let cert = m.certificate.as_ref().unwrap();
    assert_eq!((cert.cells, cert.proof_depth), (41 * 41, 10));
    let s = &cert.grid_spacing;
    assert!((cert.cell_radius - 0.5 * (s[0] * s[0] + s[1] * s[1]).sqrt()).abs() < 1e-12);
    for (ci, c) in cert.classes.iter().enumerate() {
        assert!(c.own_cells_proven <= c.starts && c.own_cells_proven <= c.cells_proven && c.cells_proven <= cert.cells);
        // The halvings prove most of the box; what they leave are cells about critical points
        // (x*'s among them) and far from the data, where ∇h_m fades faster than the bound.
        assert!(c.cells_proven > cert.cells / 2, "{c:?}");
        // Recount from the trained h: the cell of x* is not proven.
        let h = &m.classes[ci].h;
        assert!(!h.gradient_nonzero_in_ball(&h.attractor, cert.cell_radius));
    }
}
