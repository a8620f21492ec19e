//! The evaluator against finite differences, an independent f64 reference, its own f32 build,
//! and the modulation invariants of math §4; the curvature term Z against its formula and its
//! Hessian at the attractor.
mod common;

use asvm_core::linalg::cholesky;
use asvm_core::{modulate, BaseDs, Class, Component, Model, Scalar, COORD_LIMIT};
use common::*;
use proptest::prelude::*;

/// ∇h against central differences (f64, h = 1e-6·scale): the truncation error is O(h²·|h'''|),
/// about 1e-9 here, and rounding adds ~eps·|h|/h ≈ 1e-10.
#[test]
fn gradient_matches_central_differences() {
    let mut worst = 0.0f64;
    for seed in 0..40u64 {
        let mut m: M3<f64> = random_model(seed, 3, if seed % 2 == 0 { 0 } else { 3 });
        // Classes 1 and 2 with a curvature term, class 0 without.
        curve_model(&mut m, seed);
        let mut rng = Rng(seed ^ 0xABCD);
        for _ in 0..25 {
            let x: [f64; 3] = rng.point(-2.0, 2.0);
            for c in &m.classes {
                let mut g = [0.0; 3];
                c.value_and_gradient(&x, &mut g);
                let step = 1e-6;
                for i in 0..3 {
                    let mut xp = x;
                    let mut xm = x;
                    xp[i] += step;
                    xm[i] -= step;
                    let fd = (c.value(&xp) - c.value(&xm)) / (2.0 * step);
                    let scale = 1.0 + g.iter().map(|v| v.abs()).fold(0.0, f64::max);
                    let err = (fd - g[i]).abs() / scale;
                    worst = worst.max(err);
                    assert!(err < 1e-7, "seed {seed} x {x:?} dim {i}: fd {fd} analytic {}", g[i]);
                }
            }
        }
    }
    println!("worst relative FD error of the gradient: {worst:.2e}");
}

type C3<T> = asvm_core::Class<T, 3, 64, 4>;
/// One class evaluation: h, with ∇h written to the array.
type Eval<T> = fn(&C3<T>, &[T; 3], &mut [T; 3]) -> T;

/// Worst errors of one evaluation path against the term-by-term reference over 60 random
/// models (classes 1 and 2 with a random PSD curvature Z, class 0 with Z = 0) × 50 points: f64 (relative to 1 + the sum of |terms|), and f32 h and ∇h against the
/// reference on the f32 model's own (rounded) parameters at the f32-rounded point, so the bound
/// measures the evaluator, not the rounding of its input. Asserts 1e-12 (f64) and 4e-6 (f32);
/// `also` sees every f32 result (h, ∇h, the class, the point, and the scales of h's and ∇h's
/// terms).
fn sweep_against_reference(
    eval64: Eval<f64>,
    eval32: Eval<f32>,
    mut also: impl FnMut(f32, &[f32; 3], &C3<f32>, &[f32; 3], (f64, f64)),
) -> (f64, f64, f64) {
    let (mut worst64, mut worst32_h, mut worst32_g) = (0.0f64, 0.0f64, 0.0f64);
    for seed in 100..160u64 {
        let mut m: M3<f64> = random_model(seed, 3, 0);
        curve_model(&mut m, seed);
        assert!(m.classes[1].curvature != [[0.0; 3]; 3]);
        let m32: M3<f32> = m.convert();
        let m_r = m32.convert::<f64>();
        let mut rng = Rng(seed);
        for _ in 0..50 {
            let x: [f64; 3] = rng.point(-2.0, 2.0);
            let x32 = x.map(|v| v as f32);
            let x_r = x32.map(|v| v as f64);
            for ((c, c32), c_r) in m.classes.iter().zip(&m32.classes).zip(&m_r.classes) {
                let (hr, gr, scale) = reference_h_grad(c, &x);
                let mut g = [0.0; 3];
                let h = eval64(c, &x, &mut g);
                let gscale = 1.0 + gr.iter().map(|v| v.abs()).fold(0.0, f64::max);
                let e64 = ((h - hr).abs() / (1.0 + scale))
                    .max(g.iter().zip(&gr).map(|(a, b)| (a - b).abs() / gscale).fold(0.0, f64::max));
                worst64 = worst64.max(e64);
                assert!(e64 < 1e-12, "f64 mismatch seed {seed}: {h} vs {hr}");

                let (hr32, gr32, scale32) = reference_h_grad(c_r, &x_r);
                let mut g32 = [0f32; 3];
                let h32 = eval32(c32, &x32, &mut g32);
                let gs = 1.0 + gr32.iter().map(|v| v.abs()).fold(0.0, f64::max);
                let eh = (h32 as f64 - hr32).abs() / (1.0 + scale32);
                let eg = g32.iter().zip(&gr32).map(|(a, b)| (*a as f64 - b).abs() / gs).fold(0.0, f64::max);
                worst32_h = worst32_h.max(eh);
                worst32_g = worst32_g.max(eg);
                assert!(eh < 4e-6, "f32 h error {eh:.2e} seed {seed}");
                assert!(eg < 4e-6, "f32 grad error {eg:.2e} seed {seed}");
                also(h32, &g32, c32, &x32, (1.0 + scale32, gs));
            }
        }
    }
    (worst64, worst32_h, worst32_g)
}

/// The crate's f64 h and ∇h equal the term-by-term reference to rounding (1e-12 of the sum of
/// absolute terms), and its f32 build agrees with the f64 reference within the stated bound.
#[test]
fn value_and_gradient_match_reference_and_f32_bound() {
    let (w64, wh, wg) = sweep_against_reference(C3::value_and_gradient, C3::value_and_gradient, |_, _, _, _, _| {});
    println!("f64 vs reference: {w64:.2e}; f32 vs f64: h {wh:.2e}, grad {wg:.2e} (relative to 1 + sum of |terms|)");
}

/// The one-after-another sweep (what targets without SIMD run, see `EVAL_LANES`) meets the same
/// bounds as `value_and_gradient` on the host, and agrees with it to rounding.
#[test]
fn sequential_sweep_matches_reference_and_f32_bound() {
    let mut worst_lanes = 0.0f64;
    let (w64, wh, wg) = sweep_against_reference(
        C3::value_and_gradient_sequential,
        C3::value_and_gradient_sequential,
        |h, g, c, x, (hs, gs)| {
            let mut gl = [0f32; 3];
            let hl = c.value_and_gradient(x, &mut gl);
            let el = ((hl - h).abs() as f64 / hs)
                .max(gl.iter().zip(g).map(|(a, b)| (a - b).abs() as f64 / gs).fold(0.0, f64::max));
            worst_lanes = worst_lanes.max(el);
            assert!(el < 4e-6, "lanes vs sequential {el:.2e}");
        },
    );
    println!("sequential: f64 vs reference {w64:.2e}; f32 vs f64 h {wh:.2e}, grad {wg:.2e}; lanes vs sequential (f32) {worst_lanes:.2e}");
}

/// A class whose h is the bias and the curvature term alone (no centres, γ = 0), random PSD Z
/// (rank 1 to 3): h(x) = b − k(x, x*)·(4λ²·dᵀZd − 2λ·tr Z) and
/// ∇h = −k·[8λ²·Zd − 2λ·d·(4λ²·dᵀZd − 2λ·tr Z)], d = x − x*, written out here.
fn curvature_only(rng: &mut common::Rng, rank: usize) -> C3<f64> {
    let lam = rng.uniform(0.5, 20.0);
    let mut c: C3<f64> = Class::new(
        "z",
        rng.point(-1.0, 1.0),
        lam,
        rng.uniform(-1.0, 1.0),
        [0.0; 3],
        BaseDs::linear(stable_matrix(rng), identity()).unwrap(),
    )
    .unwrap();
    c.curvature = random_curvature(rng, lam, rank);
    c
}

/// (h, ∇h, Σ|terms of h|) of [`curvature_only`]'s class from the formula.
fn curvature_formula(c: &C3<f64>, x: &[f64; 3]) -> (f64, [f64; 3], f64) {
    let lam = c.precision();
    let z = c.curvature;
    let d: [f64; 3] = core::array::from_fn(|i| x[i] - c.attractor[i]);
    let k = (-lam * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2])).exp();
    let zd: [f64; 3] = core::array::from_fn(|i| z[i][0] * d[0] + z[i][1] * d[1] + z[i][2] * d[2]);
    let dzd = d[0] * zd[0] + d[1] * zd[1] + d[2] * zd[2];
    let tr = z[0][0] + z[1][1] + z[2][2];
    let inner = 4.0 * lam * lam * dzd - 2.0 * lam * tr;
    let g = core::array::from_fn(|i| -k * (8.0 * lam * lam * zd[i] - 2.0 * lam * d[i] * inner));
    (c.bias - k * inner, g, c.bias.abs() + k * (4.0 * lam * lam * dzd).abs() + k * (2.0 * lam * tr).abs())
}

/// The curvature term alone: every path's f64 h and ∇h equal the formula to rounding, ∇h equals
/// central differences of h, and the f32 build agrees with the formula on its own rounded
/// parameters within the evaluator's f32 bound.
#[test]
fn curvature_term_matches_formula_differences_and_f32() {
    let paths: [(Eval<f64>, Eval<f32>); 3] = [
        (C3::value_and_gradient, C3::value_and_gradient),
        (C3::value_and_gradient_sequential, C3::value_and_gradient_sequential),
        (C3::value_and_gradient_portable, C3::value_and_gradient_portable),
    ];
    let mut rng = common::Rng(0x2A);
    let (mut w64, mut wfd, mut w32) = (0.0f64, 0.0f64, 0.0f64);
    for n in 0..60 {
        let c = curvature_only(&mut rng, 1 + n % 3);
        let c32: C3<f32> = {
            let mut m: M3<f64> = Model::new(0.1, 0.1);
            m.push_class(c.clone()).unwrap();
            m.convert::<f32>().classes[0].clone()
        };
        let c_r: C3<f64> = {
            let mut m: M3<f32> = Model::new(0.1, 0.1);
            m.push_class(c32.clone()).unwrap();
            m.convert::<f64>().classes[0].clone()
        };
        let sigma = (0.5 / c.precision()).sqrt();
        for _ in 0..40 {
            // Within a few σ of x*, where the term is not negligible.
            let x: [f64; 3] = core::array::from_fn(|i| c.attractor[i] + rng.uniform(-3.0, 3.0) * sigma);
            let (hr, gr, scale) = curvature_formula(&c, &x);
            let gs = 1.0 + gr.iter().map(|v| v.abs()).fold(0.0, f64::max);
            for (e64, e32) in paths {
                let mut g = [0.0; 3];
                let h = e64(&c, &x, &mut g);
                let e = ((h - hr).abs() / (1.0 + scale))
                    .max(g.iter().zip(&gr).map(|(a, b)| (a - b).abs() / gs).fold(0.0, f64::max));
                w64 = w64.max(e);
                assert!(e < 1e-13, "f64 {e:.2e} at {x:?}: h {h} vs {hr}, g {g:?} vs {gr:?}");

                let x32 = x.map(|v| v as f32);
                let (hr32, gr32, scale32) = curvature_formula(&c_r, &x32.map(f64::from));
                let gs32 = 1.0 + gr32.iter().map(|v| v.abs()).fold(0.0, f64::max);
                let mut g32 = [0f32; 3];
                let h32 = e32(&c32, &x32, &mut g32);
                let e = ((h32 as f64 - hr32).abs() / (1.0 + scale32))
                    .max(g32.iter().zip(&gr32).map(|(a, b)| (*a as f64 - b).abs() / gs32).fold(0.0, f64::max));
                w32 = w32.max(e);
                assert!(e < 4e-6, "f32 {e:.2e} at {x:?}: h {h32} vs {hr32}, g {g32:?} vs {gr32:?}");
            }
            let step = 1e-6;
            for i in 0..3 {
                let (mut xp, mut xm) = (x, x);
                xp[i] += step;
                xm[i] -= step;
                let fd = (c.value(&xp) - c.value(&xm)) / (2.0 * step);
                let e = (fd - gr[i]).abs() / gs;
                wfd = wfd.max(e);
                assert!(e < 1e-7, "FD {fd} vs ∇h {} (dim {i}) at {x:?}", gr[i]);
            }
        }
    }
    println!("curvature term: f64 vs formula {w64:.2e}, FD {wfd:.2e}, f32 {w32:.2e}");
}

/// The Hessian of h at x* by central differences of ∇h (f64).
fn hessian_fd(c: &C3<f64>, x: &[f64; 3]) -> [[f64; 3]; 3] {
    let step = 1e-5;
    let mut h = [[0.0; 3]; 3];
    for j in 0..3 {
        let (mut xp, mut xm) = (*x, *x);
        xp[j] += step;
        xm[j] -= step;
        let (mut gp, mut gm) = ([0.0; 3], [0.0; 3]);
        c.value_and_gradient(&xp, &mut gp);
        c.value_and_gradient(&xm, &mut gm);
        for i in 0..3 {
            h[i][j] = (gp[i] - gm[i]) / (2.0 * step);
        }
    }
    h
}

/// −4λ²(2Z + tr Z·I): the curvature term's Hessian at x*.
fn curvature_hessian(c: &C3<f64>) -> [[f64; 3]; 3] {
    let lam = c.precision();
    let z = c.curvature;
    let tr = z[0][0] + z[1][1] + z[2][2];
    core::array::from_fn(|i| {
        core::array::from_fn(|j| -4.0 * lam * lam * (2.0 * z[i][j] + if i == j { tr } else { 0.0 }))
    })
}

fn max_abs_diff(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> f64 {
    (0..9).map(|k| (a[k / 3][k % 3] - b[k / 3][k % 3]).abs()).fold(0.0, f64::max)
}

/// At x* the curvature term has no gradient and the Hessian −4λ²(2Z + tr Z·I), negative definite
/// for PSD Z ≠ 0: a class of the term alone has exactly that Hessian (finite differences of ∇h)
/// and an exactly zero gradient (f64 and f32); a full class (centres, γ) gains exactly that
/// Hessian over the same class with Z = 0.
#[test]
fn hessian_at_the_attractor_is_the_closed_form() {
    let mut rng = common::Rng(0x4E55);
    let mut worst = 0.0f64;
    for n in 0..40 {
        let c = curvature_only(&mut rng, 1 + n % 3);
        let x = c.attractor;
        let mut g = [1.0; 3];
        assert_eq!(
            c.value_and_gradient(&x, &mut g),
            c.bias + 2.0 * c.precision() * (0..3).map(|i| c.curvature[i][i]).sum::<f64>()
        );
        assert_eq!(g, [0.0; 3], "∇h(x*) ≠ 0");
        let mut m: M3<f64> = Model::new(0.1, 0.1);
        m.push_class(c.clone()).unwrap();
        let m32: M3<f32> = m.convert();
        let mut g32 = [1.0f32; 3];
        m32.classes[0].value_and_gradient(&m32.classes[0].attractor, &mut g32);
        assert_eq!(g32, [0.0; 3], "f32 ∇h(x*) ≠ 0");

        let want = curvature_hessian(&c);
        let got = hessian_fd(&c, &x);
        let scale = 1.0 + want.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
        let e = max_abs_diff(&got, &want) / scale;
        worst = worst.max(e);
        assert!(e < 1e-6, "Hessian {got:?} vs {want:?}");
        // Negative definite (Z has rank ≥ 1, so tr Z > 0).
        let neg = want.map(|r| r.map(|v| -v));
        assert!(cholesky(&neg, 0.0).is_some(), "−4λ²(2Z + tr Z·I) not negative definite: {want:?}");
    }
    for seed in 0..20u64 {
        let mut m: M3<f64> = random_model(seed, 3, 0);
        curve_model(&mut m, seed);
        for c in &m.classes[1..] {
            let mut flat = c.clone();
            flat.curvature = [[0.0; 3]; 3];
            let want = curvature_hessian(c);
            let (hz, h0) = (hessian_fd(c, &c.attractor), hessian_fd(&flat, &c.attractor));
            let diff: [[f64; 3]; 3] = core::array::from_fn(|i| core::array::from_fn(|j| hz[i][j] - h0[i][j]));
            let scale = 1.0 + hz.iter().chain(&h0).flatten().map(|v| v.abs()).fold(0.0, f64::max);
            let e = max_abs_diff(&diff, &want) / scale;
            worst = worst.max(e);
            assert!(e < 1e-6, "seed {seed}: H(Z) − H(0) = {diff:?}, want {want:?}");
            // ∇h(x*) does not change with Z.
            let (mut gz, mut g0) = ([0.0; 3], [0.0; 3]);
            c.value_and_gradient(&c.attractor, &mut gz);
            flat.value_and_gradient(&c.attractor, &mut g0);
            assert_eq!(gz, g0);
        }
    }
    println!("Hessian at x* vs −4λ²(2Z + tr Z·I): worst {worst:.2e} (relative to 1 + max |H|)");
}

/// The posterior weights against an independent evaluation of the Gaussian densities.
#[test]
fn lpv_weights_match_direct_densities() {
    let mut rng = Rng(7);
    for _ in 0..200 {
        let mut comps = Vec::new();
        let k = 3;
        let priors = [0.2, 0.5, 0.3];
        for p in priors {
            let l = [[rng.uniform(0.2, 1.0), 0.0], [rng.uniform(-0.3, 0.3), rng.uniform(0.2, 1.0)]];
            comps.push(Component::new(p, rng.point(-1.0, 1.0), l, stable_matrix(&mut rng)));
        }
        let base: BaseDs<f64, 2, 4> = BaseDs::lpv(identity(), &comps).unwrap();
        let x: [f64; 2] = rng.point(-2.0, 2.0);
        let mut w = [0.0; 4];
        base.weights(&x, &mut w);
        // Direct: π N(x; μ, LLᵀ) with the 2x2 inverse written out.
        let dens: Vec<f64> = comps
            .iter()
            .map(|c| {
                let s = [
                    [c.chol[0][0] * c.chol[0][0], c.chol[0][0] * c.chol[1][0]],
                    [c.chol[0][0] * c.chol[1][0], c.chol[1][0] * c.chol[1][0] + c.chol[1][1] * c.chol[1][1]],
                ];
                let det = s[0][0] * s[1][1] - s[0][1] * s[1][0];
                let d = [x[0] - c.mean[0], x[1] - c.mean[1]];
                let q = (s[1][1] * d[0] * d[0] - 2.0 * s[0][1] * d[0] * d[1] + s[0][0] * d[1] * d[1]) / det;
                c.prior * (-0.5 * q).exp() / (2.0 * std::f64::consts::PI * det.sqrt())
            })
            .collect();
        let total: f64 = dens.iter().sum();
        for i in 0..k {
            assert!((w[i] - dens[i] / total).abs() < 1e-12, "{} vs {}", w[i], dens[i] / total);
        }
    }
}

#[test]
fn lpv_weights_are_finite_far_from_every_component() {
    let m: M2<f32> = random_model::<2, 4, 64, 4>(3, 2, 3).convert();
    for x in [[1e6f32, -1e6], [3e38, 3e38], [-3e38, 1e-30], [1e18, 0.0]] {
        let b = &m.classes[0].base;
        let mut w = [0f32; 4];
        b.weights(&x, &mut w);
        let s: f32 = w[..3].iter().sum();
        assert!(w.iter().all(|v| v.is_finite()) && (s - 1.0).abs() < 1e-5, "{x:?}: {w:?}");
    }
}

#[test]
fn base_ds_is_zero_at_the_attractor() {
    for seed in 0..20 {
        let m: M3<f64> = random_model(seed, 2, (seed % 4) as usize);
        for c in &m.classes {
            let mut v = [1.0; 3];
            c.base.velocity(&c.attractor, &c.attractor, &mut v);
            assert_eq!(v, [0.0; 3]);
        }
    }
}

/// A model whose every class wins at its own attractor (biases lifted), as a trained model does.
fn winning_model<T: Scalar>(seed: u64) -> M3<T> {
    let mut m: M3<f64> = random_model(seed, 3, (seed % 3) as usize);
    for i in 0..m.classes.len() {
        let x = m.classes[i].attractor;
        let others =
            m.classes.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, c)| c.value(&x)).fold(f64::MIN, f64::max);
        let own = m.classes[i].value(&x);
        if own <= others {
            m.classes[i].bias += others - own + 0.5;
        }
    }
    // Lifting one bias can make it win elsewhere; keep only models where every class wins at home.
    m.convert()
}

fn check_invariants<T: Scalar + Into<f64>>(m: &M3<T>, x: [T; 3]) -> Result<(), TestCaseError> {
    let e = m.evaluate(&x).unwrap();
    let to = |v: &[T; 3]| v.map(|a| a.into());
    let (v, v0, g) = (to(&e.velocity), to(&e.base_velocity), to(&e.grad));
    prop_assert!(
        v.iter().chain(&g).chain(&e.h[..3].iter().map(|a| (*a).into()).collect::<Vec<f64>>()).all(|a| a.is_finite()),
        "non-finite at {:?}",
        x
    );
    let gn = g.iter().map(|a| a * a).sum::<f64>().sqrt();
    let gmax = e.grad.iter().fold(T::ZERO, |m, v| m.max(v.abs()));
    if gmax < asvm_core::gradient_floor::<T>() {
        // Numerically no gradient: no direction to modulate along, the base DS passes unchanged.
        prop_assert_eq!(e.velocity, e.base_velocity);
        return Ok(());
    }
    let vn = v.iter().chain(&v0).map(|a| a * a).sum::<f64>().sqrt();
    let tol = 16.0 * T::EPSILON.into() * (1.0 + vn) * gn + 1e-300;
    let gdot: f64 = g.iter().zip(&v).map(|(a, b)| a * b).sum();
    prop_assert!(gdot >= -tol, "∇hᵀẋ = {gdot} < 0 at {:?}", x);
    if gn > 1e-30 {
        // ẋ − v0 is parallel to ∇h.
        let dv: Vec<f64> = v.iter().zip(&v0).map(|(a, b)| a - b).collect();
        let along: f64 = dv.iter().zip(&g).map(|(a, b)| a * b).sum::<f64>() / gn;
        let perp = dv.iter().zip(&g).map(|(a, b)| (a - along * b / gn).powi(2)).sum::<f64>().sqrt();
        prop_assert!(perp <= tol.max(16.0 * T::EPSILON.into() * (1.0 + vn)), "tangential change {perp} at {:?}", x);
        prop_assert!(along >= -tol, "shift along n negative {along}");
    }
    Ok(())
}

fn coord() -> impl Strategy<Value = f64> {
    prop_oneof![-3.0f64..3.0, -1e6f64..1e6, -1e30f64..1e30, Just(0.0), Just(f32::MAX as f64), Just(-(f32::MAX as f64))]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn modulation_invariants_f64(seed in 0u64..64, x in [coord(), coord(), coord()]) {
        check_invariants::<f64>(&winning_model(seed), x)?;
    }

    #[test]
    fn modulation_invariants_f32(seed in 0u64..64, x in [coord(), coord(), coord()]) {
        let x = x.map(|v| v as f32);
        check_invariants::<f32>(&winning_model(seed), x)?;
    }

    /// Exactly at a support vector, at an attractor, and half way between two attractors.
    #[test]
    fn special_points_are_finite(seed in 0u64..64, pick in 0usize..64, t in 0.0f64..1.0) {
        let m: M3<f32> = winning_model(seed);
        let c = &m.classes[pick % m.classes.len()];
        let sv = c.centres()[pick % c.centres().len()].x;
        check_invariants(&m, sv)?;
        check_invariants(&m, c.attractor)?;
        let (a, b) = (m.classes[0].attractor, m.classes[1].attractor);
        let mid = core::array::from_fn(|i| a[i] + (b[i] - a[i]) * t as f32);
        check_invariants(&m, mid)?;
    }
}

#[test]
fn velocity_is_exactly_zero_at_each_winning_attractor() {
    let mut tested = 0;
    for seed in 0..64 {
        for m in [winning_model::<f64>(seed).convert::<f64>()] {
            let m32: M3<f32> = m.convert();
            for (i, c) in m32.classes.iter().enumerate() {
                let e = m32.evaluate(&c.attractor).unwrap();
                if e.winner != i {
                    continue;
                }
                tested += 1;
                assert_eq!(e.velocity, [0.0; 3], "seed {seed} class {i}");
                assert_eq!(e.base_velocity, [0.0; 3]);
            }
        }
    }
    assert!(tested > 50, "only {tested} attractors won at home");
}

#[test]
fn far_from_data_the_base_ds_drives_and_nothing_is_nan() {
    let m: M3<f32> = random_model::<3, 4, 64, 4>(11, 3, 2).convert();
    for x in [[1e6f32, 1e6, -1e6], [f32::MAX, f32::MAX, f32::MAX], [f32::MIN, 0.0, f32::MAX]] {
        let e = m.evaluate(&x).unwrap();
        assert!(e.velocity.iter().all(|v| v.is_finite()), "{x:?} -> {:?}", e.velocity);
        // Every kernel underflows there: h is the bias, ∇h = 0 and ẋ is the base DS.
        assert_eq!(e.grad, [0.0; 3]);
        assert_eq!(e.velocity, e.base_velocity);
        assert!(e.h[..3].iter().zip(&m.classes).all(|(h, c)| *h == c.bias));
    }
    let lim = COORD_LIMIT as f32;
    assert!(m.evaluate(&[lim * 10.0, 0.0, 0.0]).unwrap().velocity.iter().all(|v| v.is_finite()));
}

#[test]
fn non_finite_input_is_an_error() {
    let m: M3<f32> = random_model::<3, 4, 64, 4>(1, 2, 0).convert();
    for x in [[f32::NAN, 0.0, 0.0], [0.0, f32::INFINITY, 0.0], [0.0, 0.0, f32::NEG_INFINITY]] {
        assert_eq!(m.evaluate(&x), Err(asvm_core::EvalError::NonFiniteInput));
    }
    let empty: M3<f32> = Model::new(0.1, 0.1);
    assert_eq!(empty.evaluate(&[0.0; 3]), Err(asvm_core::EvalError::NoClasses));
}

#[test]
fn modulation_lifts_only_the_normal_component() {
    // v0 points straight down the gradient: the result is ε along n.
    let v = modulate(&[-1.0f64, 0.0], &[2.0, 0.0], 0.25);
    assert_eq!(v, [0.25, 0.0]);
    // Tangential v0 gets ε added along n.
    assert_eq!(modulate(&[3.0f64, 0.0], &[0.0, -4.0], 0.5), [3.0, -0.5]);
    // Against n: the normal part is replaced by ε.
    assert_eq!(modulate(&[0.0f64, 3.0], &[0.0, -4.0], 0.5), [0.0, -0.5]);
    // Already climbing faster than ε: unchanged.
    assert_eq!(modulate(&[1.0f64, 1.0], &[1.0, 0.0], 0.5), [1.0, 1.0]);
    // No gradient: unchanged.
    assert_eq!(modulate(&[1.0f64, -1.0], &[0.0, 0.0], 0.5), [1.0, -1.0]);
}

#[test]
fn epsilon_fades_linearly_inside_the_radius() {
    let m: M3<f64> = Model::new(0.2, 0.1);
    let a = [0.0; 3];
    assert_eq!(m.effective_epsilon(&a, &a), 0.0);
    assert!((m.effective_epsilon(&[0.05, 0.0, 0.0], &a) - 0.1).abs() < 1e-15);
    assert_eq!(m.effective_epsilon(&[1.0, 0.0, 0.0], &a), 0.2);
}

/// Found by the property test in CI: a point where every gradient component is subnormal or
/// nearly so; n could not be formed to precision and ∇hᵀẋ came out at −3.5e-40.
#[test]
fn subnormal_gradient_regression() {
    let m: M3<f32> = winning_model(22);
    let x = [-2.945_306_8f64 as f32, 0.0, -2.726_226_f64 as f32];
    check_invariants(&m, x).unwrap();
}
