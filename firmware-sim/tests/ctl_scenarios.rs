//! Every scenario with the hand-made 3-class model (nearest grasp point wins) from seeded random
//! starts (flange 0.4–0.8 m from the object): the flange reaches a grasp point (< 5 mm) within
//! the time limit, never crosses a joint limit, never exceeds a velocity limit, and every command
//! is finite. `CTL_SEEDS` sets the number of seeds per scenario (default 4; the trained-model
//! acceptance runs are in asvm-train's `robot_scenarios`).

mod ctl_common;

use firmware_sim::controller::ControllerConfig;
use firmware_sim::plant::{random_start, simulate, ObjectSim, Scenario, SceneConfig, ServoConfig, SplitMix};
use firmware_sim::robot::RobotParams;

fn seeds() -> u64 {
    std::env::var("CTL_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(4)
}

#[test]
fn every_scenario_reaches_a_grasp_point() {
    let m = ctl_common::model();
    let params = RobotParams::<f64>::lwr4_omnirob();
    let scene = SceneConfig::default();
    let mut failures = Vec::new();
    for (name, sc) in Scenario::ALL {
        for seed in 0..seeds() {
            let obj = ObjectSim::new(sc, scene);
            let mut rng = SplitMix(seed + 1000);
            let q0 = random_start(&params, &mut rng, &obj.position, scene.table_z, (0.4, 0.8), 0.7).expect("start");
            let o = simulate(&m, &params, ServoConfig::default(), scene, sc, q0, ControllerConfig::default(), |_| {});
            let ok = o.reached.is_some()
                && o.time_s < 10.0
                && o.min_joint_limit_margin_rad > 0.0
                && o.max_velocity_ratio <= 1.0 + 1e-6
                && o.nonfinite_commands == 0
                && (sc != Scenario::Static || o.winner_changes == 0);
            if !ok {
                failures.push(format!("{name} seed {seed}: {o:?}"));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
