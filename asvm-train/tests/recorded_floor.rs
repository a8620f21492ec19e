//! A dense class whose duality gap f64 cannot resolve (issue 20): the `Loop` class of the
//! 7,000-point recorded-like set at σ = 0.012, C = 1000, stored in f64. Its QP has 7,590
//! variables (past `smo::THIN_MIN_VARIABLES`: a thinned copy, then the Newton finish on the whole
//! problem), and hundreds of Lyapunov constraints sit at their margin, each weighed by C in the
//! gap, so rounding alone allows a gap far above the 1e-6 the certificate asks
//! (`KktCertificate::gap_floor_relative`). The fit keeps the first Newton pass's point (KKT
//! residual ≤ 1e-7) instead of a fine pass that would cycle, says in its certificate why it is not
//! certified, and the model as stored still meets every constraint the QP imposes. The other
//! classes of the same set are certified. (The 28,000-point set, the same path at four times the
//! size, is a benchmark: BENCHMARKS.md, "The QP solvers side by side".)

use std::path::Path;

use asvm_train::examples::{generate_recorded, RecordedOptions};
use asvm_train::kkt::KKT_CERT_TOL;
use asvm_train::train::{train, BaseDsChoice, TrainOptions};

#[test]
fn a_gap_below_the_rounding_floor_is_not_chased_and_the_stored_model_holds() {
    let data = generate_recorded(&RecordedOptions { points: Some(7000), ..RecordedOptions::default() });
    assert_eq!(data.len(), 7000);
    let mut o = TrainOptions { sigma: 0.012, c: 1000.0, base_ds: BaseDsChoice::Linear, ..TrainOptions::default() };
    o.certify.scalar = asvm_core::ScalarKind::F64;
    o.certify.enabled = false;
    let (m, _) = train(&data, Path::new("recorded-7000"), &o, &|_, _| {}).expect("the 7,000-point set trains");
    for c in &m.classes {
        let k = &c.checks;
        let cert = &k.kkt;
        println!(
            "{}: {} α-SVs, {} β-SVs ({} at C), {:.2} s; KKT residual {:.1e}, gap {:.1e}, floor {:.1e} ({} near their margin); \
             stored f64: margin {:.2e}, Lyapunov violations {} (below C {})",
            c.label,
            c.stats.alpha_svs,
            c.stats.beta_svs,
            c.stats.beta_at_c,
            c.stats.seconds,
            cert.residual_relative,
            cert.gap_relative,
            cert.gap_floor_relative,
            cert.near_active,
            k.worst_margin,
            k.lyapunov_violations,
            k.lyapunov_violations_below_c
        );
        assert_eq!(k.evaluator, "f64", "{}", c.label);
        assert!(k.worst_margin >= 0.0, "{}: margin {:e}", c.label, k.worst_margin);
        assert_eq!(k.lyapunov_violations_below_c, 0, "{}", c.label);
        assert!(k.strict_maximum, "{}: {:?}", c.label, k.hessian_eigenvalues);
        assert!(k.safety.as_ref().is_some_and(|s| !s.violated), "{}: {:?}", c.label, k.safety);
        if c.label == "Loop" {
            assert!(c.stats.beta_at_c > 0, "the loop's conflicting Lyapunov constraints");
            assert!(!cert.certified, "Loop: {cert:?}");
            assert!(
                cert.gap_floor_relative > KKT_CERT_TOL && cert.gap_relative > KKT_CERT_TOL,
                "Loop: the gap is above 1e-6 because its floor is: {cert:?}"
            );
            assert!(cert.residual_relative <= 1e-7, "Loop: the first pass's point: {cert:?}");
            assert!(cert.near_active > 0, "{cert:?}");
        } else {
            assert!(cert.certified, "{}: {cert:?}", c.label);
            assert!(cert.gap_floor_relative <= KKT_CERT_TOL, "{}: {cert:?}", c.label);
        }
    }
}
