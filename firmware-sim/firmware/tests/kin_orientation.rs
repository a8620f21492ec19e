//! The rotation log map and the orientation-hold law.

mod kin_common;

use asvm_firmware::robot::orientation::{hold_orientation_twist, log_map, orientation_hold, rotation_error};
use kin_common::Rng;
use nalgebra::{Rotation3, Unit, Vector3};

fn random_axis(rng: &mut Rng) -> Unit<Vector3<f64>> {
    loop {
        let v = Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
        if v.norm() > 0.1 {
            return Unit::new_normalize(v);
        }
    }
}

#[test]
fn log_map_inverts_axis_angle_for_all_angles() {
    let mut rng = Rng(5);
    for n in 0..500 {
        let axis = random_axis(&mut rng);
        let angle = match n % 5 {
            0 => rng.uniform(0.0, 1e-9),
            1 => std::f64::consts::PI - rng.uniform(0.0, 1e-6),
            _ => rng.uniform(0.0, std::f64::consts::PI),
        };
        let r = Rotation3::from_axis_angle(&axis, angle);
        let w = log_map(&r);
        // Near π the axis sign is ambiguous; the rotation it gives is not.
        assert!((Rotation3::new(w).matrix() - r.matrix()).abs().max() < 1e-12, "angle {angle}");
        assert!((w.norm() - angle).abs() < 1e-9, "angle {angle}: |log| = {}", w.norm());
        if angle < 3.0 {
            assert!((w - axis.into_inner() * angle).norm() < 1e-12);
        }
    }
    assert_eq!(log_map(&Rotation3::<f64>::identity()), Vector3::zeros());
}

#[test]
fn orientation_hold_converges_to_the_desired_rotation() {
    let mut rng = Rng(9);
    let (gain, dt) = (5.0, 1e-3);
    for _ in 0..20 {
        let desired = Rotation3::from_axis_angle(&random_axis(&mut rng), rng.uniform(0.0, 3.1));
        let mut r = Rotation3::from_axis_angle(&random_axis(&mut rng), rng.uniform(0.0, 3.1));
        let mut last = rotation_error(&desired, &r).norm();
        for _ in 0..2000 {
            let w = orientation_hold(&desired, &r, gain);
            r = Rotation3::new(w * dt) * r; // world-frame angular velocity
            let e = rotation_error(&desired, &r).norm();
            assert!(e <= last + 1e-12, "error grew: {last} -> {e}");
            last = e;
        }
        assert!(last < 1e-3, "left {last} rad");
    }
}

#[test]
fn hold_twist_is_linear_then_angular() {
    let desired = Rotation3::from_euler_angles(0.1, -0.2, 0.3);
    let current = Rotation3::identity();
    let v = Vector3::new(0.1, 0.2, 0.3);
    let t = hold_orientation_twist(&v, &desired, &current, 2.0);
    assert_eq!(t.fixed_rows::<3>(0).into_owned(), v);
    assert!((t.fixed_rows::<3>(3).into_owned() - desired.scaled_axis() * 2.0).norm() < 1e-12);
}
