//! From generated demonstrations to the firmware's f32 evaluator: train, write the model file,
//! parse it as the target does, and integrate the modulated flow from the demonstrations' starts:
//! along every trajectory its class's h never decreases, and it ends at its attractor.

use std::path::Path;

use asvm_core::profile::Standard;
use asvm_core::ScalarKind;
use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::train::{train, BaseDsChoice, TrainOptions};

#[test]
fn trained_model_drives_every_demo_start_to_its_attractor_in_f32() {
    let data = generate(ExampleKind::Curved2d, &ExampleOptions { demos: 3, samples: 40, ..Default::default() });
    // σ = 0.6: with only 3 demos per class, σ = 0.35 leaves spurious maxima of h between the
    // demos where 3 of 12 starts stall (measured with `asvm simulate`); 0.6 covers the gaps.
    let o = TrainOptions { sigma: 0.6, base_ds: BaseDsChoice::Lpv(Some(2)), ..Default::default() };
    let (model, _) = train(&data, Path::new("curved-2d"), &o, &|_, _| {}).unwrap();
    let bytes = model.to_bytes(ScalarKind::F32).unwrap();
    let fw = Standard::<f32, 2>::from_bytes(&bytes).unwrap();
    let dt = 0.002f32;
    for (ci, class) in data.classes.iter().enumerate() {
        for demo in &class.demos {
            let mut x = [demo.positions[0][0] as f32, demo.positions[0][1] as f32];
            let first = fw.evaluate(&x).unwrap().winner;
            assert_eq!(first, ci, "demo start of class {} is in region {first}", class.label);
            let mut h_prev = f32::MIN;
            for _ in 0..20_000 {
                let e = fw.evaluate(&x).unwrap();
                assert_eq!(e.winner, ci, "left its region at {x:?}");
                assert!(e.h[ci] >= h_prev - 1e-5, "h fell from {h_prev} to {} at {x:?}", e.h[ci]);
                h_prev = e.h[ci];
                // Heun (explicit trapezoid) step.
                let p = [x[0] + dt * e.velocity[0], x[1] + dt * e.velocity[1]];
                let e2 = fw.evaluate(&p).unwrap();
                x = [
                    x[0] + 0.5 * dt * (e.velocity[0] + e2.velocity[0]),
                    x[1] + 0.5 * dt * (e.velocity[1] + e2.velocity[1]),
                ];
            }
            let a = fw.classes[ci].attractor;
            let err = ((x[0] - a[0]).powi(2) + (x[1] - a[1]).powi(2)).sqrt();
            assert!(err < 1e-3, "class {} ended {err} from its attractor", class.label);
        }
    }
}
