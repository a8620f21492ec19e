//! Every scenario with the hand-made 3-class model (nearest grasp point wins) from seeded random
//! starts (flange 0.4–0.8 m from the object): the flange reaches a grasp point (< 5 mm) within
//! the time limit, never crosses a joint limit, never exceeds a velocity limit, and every command
//! is finite (every run), and at least 90% of the runs reach. `CTL_SEEDS` sets the number of seeds per scenario (default 4; the trained-model
//! acceptance runs are in asvm-train's `robot_scenarios`).

#[path = "../firmware/tests/ctl_common/mod.rs"]
mod ctl_common;

use asvm_firmware::controller::ControllerConfig;
use asvm_firmware::robot::ik::{MAX_HELD, SWEEP_BUDGET};
use asvm_firmware::robot::{IkConfig, RobotParams};
use firmware_sim::plant::{random_start, simulate, ObjectSim, Scenario, SceneConfig, ServoConfig, SplitMix};

fn seeds() -> u64 {
    std::env::var("CTL_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(4)
}

#[test]
fn every_scenario_reaches_a_grasp_point() {
    let m = ctl_common::model();
    let params = RobotParams::<f64>::lwr4_omnirob();
    let scene = SceneConfig::default();
    let mut failures = Vec::new();
    let (mut unsafe_runs, mut runs) = (Vec::new(), 0usize);
    let (mut capped, mut most) = (0u32, (0u8, 0u8));
    for (name, sc) in Scenario::ALL {
        for seed in 0..seeds() {
            let obj = ObjectSim::new(sc, scene);
            let mut rng = SplitMix(seed + 1000);
            let q0 = random_start(&params, &mut rng, &obj.position, scene.table_z, (0.4, 0.8), 0.7).expect("start");
            let o = simulate(
                &m,
                &params,
                ServoConfig::default(),
                scene,
                sc,
                q0,
                ControllerConfig::default(),
                IkConfig::lwr4_omnirob(),
                |_| {},
            );
            // Safety holds in every run.
            if o.min_joint_limit_margin_rad <= 0.0 || o.max_velocity_ratio > 1.0 + 1e-6 || o.nonfinite_commands > 0 {
                unsafe_runs.push(format!("{name} seed {seed}: {o:?}"));
            }
            runs += 1;
            // The IK's iterations stay within their caps; a cap hit is counted, not hidden.
            assert!(o.ik_max_work.0 <= SWEEP_BUDGET && usize::from(o.ik_max_work.1) <= 1 + MAX_HELD, "{o:?}");
            capped += o.ik_capped_steps;
            most = (most.0.max(o.ik_max_work.0), most.1.max(o.ik_max_work.1));
            let ok = o.reached.is_some() && o.time_s < 10.0 && (sc != Scenario::Static || o.winner_changes == 0);
            if !ok {
                failures.push(format!("{name} seed {seed}: {o:?}"));
            }
        }
    }
    println!("{runs} runs: {capped} steps hit an IK cap; at most {} sweeps and {} solves in a step", most.0, most.1);
    assert!(unsafe_runs.is_empty(), "{}", unsafe_runs.join("\n"));
    // The hand-made model is no trained A-SVM (its regions are not shaped by demonstrations) and the
    // IK's common scale can stall a reach at a joint's soft limit: allow 10% misses.
    assert!(failures.len() * 10 <= runs, "{} of {runs} runs missed:\n{}", failures.len(), failures.join("\n"));
}
