//! Quality acceptance of the built-in 2-D, 4-attractor example (`asvm example curved-2d`, default
//! settings: 2000 points) at σ = 0.8, the σ that `asvm demo`'s flow-scored grid search selects:
//! support vectors < 10% of the training points; from a 41×41 grid of starts over 1.5× the data's
//! bounding box, ≥ 99% of the starts won by each class end converged at its attractor, with no
//! NaN; r_ROA > 0.5 for every class. (At the old σ = 0.3 the same grid gives 68–97% per class and
//! r_ROA 0–0.3: spurious maxima of h between and beyond the demonstrations.)

use asvm_core::ScalarKind;
use asvm_train::analysis::{field_from_trained, grid_convergence, roa, Region, RoaOptions, SimOptions};
use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::train::{train, TrainOptions};
use std::path::Path;

#[test]
fn builtin_curved_2d_converges_from_the_whole_grid() {
    let data = generate(ExampleKind::Curved2d, &ExampleOptions::default());
    assert_eq!(data.len(), 2000);
    let opts = TrainOptions { sigma: 0.8, ..TrainOptions::default() };
    let (model, _) = train(&data, Path::new("curved-2d"), &opts, &|_, _| {}).unwrap();
    let f = field_from_trained(&model, ScalarKind::F32).unwrap();
    let svs: usize = (0..f.classes()).map(|m| f.support_vectors(m).len()).sum();
    assert!((svs as f64) < 0.1 * data.len() as f64, "{svs} support vectors");
    let starts = Region::around(Some(&data), f.as_ref(), 1.5).grid(41);
    let (g, trajs) =
        grid_convergence(f.as_ref(), &starts, &SimOptions { stop_rel: 1.0, ..SimOptions::default() }, false);
    assert_eq!(g.non_finite, 0);
    assert!(trajs.iter().all(|t| t.end.iter().all(|v| v.is_finite()) && t.end_speed.is_finite()));
    for m in 0..f.classes() {
        assert!(g.starts[m] > 200, "class {m} wins only {} starts", g.starts[m]);
        assert!(g.fraction[m] >= 0.99, "class {m}: {}/{} converged", g.converged_own[m], g.starts[m]);
        let r = roa(f.as_ref(), m, &RoaOptions::default());
        assert!(r.r_roa > 0.5, "class {m}: {r:?}");
    }
}
