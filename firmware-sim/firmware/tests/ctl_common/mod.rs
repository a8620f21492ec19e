//! A small hand-made 3-class model for the controller tests: an RBF bump at each grasp point
//! (so the nearest grasp point wins) and the linear base DS ẋ = −1.5 (x − x*).
#![allow(dead_code)]

use asvm_core::{BaseDs, Centre, Class, Model};

/// Capacities of the test model.
pub type TestModel = Model<f32, 3, 4, 4, 1>;

/// The grasp points (object frame).
pub const GRASPS: [[f32; 3]; 3] = [[-0.06, -0.09, 0.0], [0.0, 0.0, 0.12], [-0.05, 0.09, 0.0]];

pub fn model() -> TestModel {
    let mut m = TestModel::new(0.02, 0.02);
    let a = [[-1.5, 0.0, 0.0], [0.0, -1.5, 0.0], [0.0, 0.0, -1.5]];
    let p = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for (i, g) in GRASPS.iter().enumerate() {
        let base = BaseDs::linear(a, p).unwrap();
        let mut c = Class::new(["handle", "rim", "side"][i], *g, 4.0, -0.1, [0.0; 3], base).unwrap();
        c.set_centres(&[Centre::new(*g, 1.0, 0.0, [0.0; 3])]).unwrap();
        m.push_class(c).unwrap();
    }
    m
}
