//! debug
use asvm_core::ScalarKind;
use asvm_train::analysis::*;
use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::train::{train, TrainOptions};
use std::path::Path;
#[test]
#[ignore]
fn debug_grid() {
    let data = generate(ExampleKind::Curved2d, &ExampleOptions { demos: 5, samples: 30, ..ExampleOptions::default() });
    let quiet = |_: &str, _: String| {};
    for sigma in [0.5, 0.7, 1.0] {
    let (model, w) = train(&data, Path::new("small.csv"), &TrainOptions{sigma, ..TrainOptions::default()}, &quiet).unwrap();
    for x in w { println!("warn {} {}", x.class, x.msg); }
    let f = field_from_trained(&model, ScalarKind::F32).unwrap();
    let region = Region::around(Some(&data), f.as_ref(), 1.5);
    let starts = region.grid(21);
    let o = SimOptions { stop_rel: 1.0, ..SimOptions::default() };
    let (g, _trajs) = grid_convergence(f.as_ref(), &starts, &o, false);
    println!("sigma {sigma} {:?}", g.fraction);
    let region = Region::around(Some(&data), f.as_ref(), 1.0);
    let (g, _trajs) = grid_convergence(f.as_ref(), &region.grid(21), &o, false);
    println!("sigma {sigma} 1.0x {:?}", g.fraction);
    }
}
