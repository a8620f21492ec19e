//! The base DS on the built-in examples: held-out velocity error of the LPV-DS against the stable
//! linear DS (lower on the curved sets), and global convergence of every class's base DS from
//! 1000 random starts in a box three times the data's extent.
mod base_ds_common;

use asvm_train::base_ds::{fit_linear, fit_lpv, velocity_error_percent, BaseDsOptions};
use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use base_ds_common::convergence;

/// Training positions and velocities, held-out positions and velocities, and the attractor.
type Split = (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<f64>);

fn split(kind: ExampleKind, class: usize, held: usize) -> Split {
    let data = generate(kind, &ExampleOptions::default());
    let c = &data.classes[class];
    let (mut xt, mut vt, mut xh, mut vh) = (vec![], vec![], vec![], vec![]);
    for (i, d) in c.demos.iter().enumerate() {
        let (x, v) = if i == held { (&mut xh, &mut vh) } else { (&mut xt, &mut vt) };
        x.extend(d.positions.iter().cloned());
        v.extend(d.velocities.iter().cloned());
    }
    let att = c.mean_endpoint(data.dim);
    (xt, vt, xh, vh, att)
}

#[test]
fn lpv_beats_linear_on_held_out_curved_demos() {
    for (name, kind) in [("curved-2d", ExampleKind::Curved2d), ("curved-3d", ExampleKind::Curved3d)] {
        let classes = generate(kind, &ExampleOptions::default()).classes.len();
        let (mut lin_sum, mut lpv_sum) = (0.0, 0.0);
        for class in 0..classes {
            let (xt, vt, xh, vh, att) = split(kind, class, 2);
            let o = BaseDsOptions::default();
            let lin = fit_linear(&xt, &vt, &att, &o).unwrap();
            let lpv = fit_lpv(&xt, &vt, &att, &o).unwrap();
            let (el, ep) = (velocity_error_percent(&lin, &xh, &vh, &att), velocity_error_percent(&lpv, &xh, &vh, &att));
            println!(
                "{name} class {class}: held-out e_m linear {el:.2} %, LPV (K = {}) {ep:.2} %",
                lpv.components.len()
            );
            lin_sum += el;
            lpv_sum += ep;
        }
        let (lin, lpv) = (lin_sum / classes as f64, lpv_sum / classes as f64);
        println!("{name}: mean held-out e_m linear {lin:.2} %, LPV {lpv:.2} %");
        assert!(lpv < lin, "{name}: LPV {lpv} not below linear {lin}");
    }
}

#[test]
fn every_base_ds_of_every_builtin_example_converges() {
    for (name, kind) in ExampleKind::ALL {
        let data = generate(kind, &ExampleOptions::default());
        for (ci, c) in data.classes.iter().enumerate() {
            let x: Vec<Vec<f64>> = c.demos.iter().flat_map(|d| d.positions.iter().cloned()).collect();
            let v: Vec<Vec<f64>> = c.demos.iter().flat_map(|d| d.velocities.iter().cloned()).collect();
            let att = c.mean_endpoint(data.dim);
            let (lo, hi) = base_ds_common::bbox(&x);
            let extent = lo.iter().zip(&hi).map(|(a, b)| (b - a) * (b - a)).sum::<f64>().sqrt();
            for fit in [
                fit_linear(&x, &v, &att, &BaseDsOptions::default()).unwrap(),
                fit_lpv(&x, &v, &att, &BaseDsOptions::default()).unwrap(),
            ] {
                let (ok, worst, steps) = convergence(&fit, &x, &att, 1000, 3.0, 1e-3 * extent, 11 + ci as u64);
                println!("{name} class {ci} {:?} K={}: {ok}/1000 converged, worst final distance {worst:.2e}, max steps {steps}", fit.kind, fit.components.len());
                assert_eq!(ok, 1000, "{name} class {ci}");
            }
        }
    }
}
