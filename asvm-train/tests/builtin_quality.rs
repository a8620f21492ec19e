//! Quality acceptance of the built-in examples at default generator settings, fitted as
//! `asvm fit` does (Hessian constraint and certification on), at σ = 0.8, in the range `asvm
//! demo` searches. curved-2d (4 attractors, 2000 points): support vectors < 10% of the training
//! points; from a 41×41 grid of starts over 1.5× the data's bounding box (the grid of `asvm
//! report`), ≥ 99.5% of the starts won by each class end converged at its attractor, with no
//! NaN; r_ROA > 0.5 for every class. curved-3d (3 attractors, 1500 points): ≥ 99% of a 13³ grid
//! per class, r_ROA > 0.5. The certificate's counts are recounted. (Uncertified, at σ = 0.8, curved-3d's class a converges from 93.8% of
//! its starts: flows that leave its region for c's; at the old σ = 0.3 the 2-D grid gives 68–97%
//! per class: spurious maxima of h between and beyond the demonstrations.)

use asvm_core::ScalarKind;
use asvm_train::analysis::{field_from_trained, grid_convergence, roa, Region, RoaOptions, SimOptions};
use asvm_train::certify::search_starts;
use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::train::{train, TrainOptions};
use std::path::Path;

fn check(kind: ExampleKind, per_axis: usize, min_fraction: f64) {
    let data = generate(kind, &ExampleOptions::default());
    let mut opts = TrainOptions { sigma: 0.8, ..TrainOptions::default() };
    opts.certify.enabled = true;
    let (model, _) = train(&data, Path::new("builtin"), &opts, &|_, _| {}).unwrap();
    let cert = model.certificate.as_ref().expect("certified fit");
    let f = field_from_trained(&model, ScalarKind::F32).unwrap();
    let svs: usize = (0..f.classes()).map(|m| f.support_vectors(m).len()).sum();
    assert!((svs as f64) < 0.1 * data.len() as f64, "{svs} support vectors");
    let region = Region::around(Some(&data), f.as_ref(), 1.5);
    assert_eq!((&region.lo, &region.hi), (&cert.workspace.lo, &cert.workspace.hi));
    let starts = region.grid(per_axis);
    let sim = SimOptions { stop_rel: 1.0, ..SimOptions::default() };
    let (g, trajs) = grid_convergence(f.as_ref(), &starts, &sim, false);
    // The certificate's search: the grid, and Halton points only when asked for.
    assert_eq!((cert.per_axis, cert.halton), (per_axis, 0));
    let all = search_starts(&region, per_axis, cert.halton);
    assert_eq!(&all[..starts.len()], &starts[..]);
    let (gh, _) = grid_convergence(f.as_ref(), &all[starts.len()..], &sim, false);
    assert_eq!(g.non_finite, 0);
    assert!(trajs.iter().all(|t| t.end.iter().all(|v| v.is_finite()) && t.end_speed.is_finite()));
    for m in 0..f.classes() {
        assert!(g.starts[m] > 200, "class {m} wins only {} starts", g.starts[m]);
        assert!(
            g.fraction[m] >= min_fraction,
            "class {m}: {}/{} converged ({})",
            g.converged_own[m],
            g.starts[m],
            cert.summary()
        );
        let r = roa(f.as_ref(), m, &RoaOptions::default());
        assert!(r.r_roa > 0.5, "class {m}: {r:?}");
        // The certificate counted the same starts with the same simulation.
        let (conv, won) = if cert.halton > 0 {
            (g.converged_own[m] + gh.converged_own[m], g.starts[m] + gh.starts[m])
        } else {
            (g.converged_own[m], g.starts[m])
        };
        assert_eq!((cert.classes[m].converged, cert.classes[m].starts), (conv, won));
        assert!(model.classes[m].checks.strict_maximum);
    }
}

#[test]
fn builtin_curved_2d_converges_from_the_whole_grid() {
    check(ExampleKind::Curved2d, 41, 0.995);
}

#[test]
fn builtin_curved_3d_converges_from_the_whole_grid() {
    check(ExampleKind::Curved3d, 13, 0.99);
}
