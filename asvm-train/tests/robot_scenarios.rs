//! The robot scenarios with the built-in pitcher model (trained once, cached under
//! `target/asvm-cache/`): seeded random starts with the flange 0.4–0.8 m from the object.
//!
//! A run succeeds when the flange reaches a grasp point (< 5 mm) within `TIME_LIMIT_S`, no joint
//! crosses a limit, no command exceeds a velocity limit, no command is non-finite; in `static`
//! the winner never changes; in `moved` and `rotated` the grasp point reached is the one whose
//! region (argmax_m h_m, the model's partition) the flange is in once the object has stopped
//! moving.
//!
//! This is issue #6's acceptance: 50 seeded starts per scenario (`ROBOT_SEEDS`, first seed
//! `ROBOT_SEED0`, default 0), at least 98% successful (`ROBOT_MIN_SUCCESS`). Safety (limits,
//! finiteness) is required in every run. The built-in model measures 98–100% per scenario over
//! seeds 0–49 and 96–100% over seeds 50–149. `ROBOT_DEMOS`, `ROBOT_SAMPLES`, `ROBOT_SIGMA`,
//! `ROBOT_C`, `ROBOT_EPS`, `ROBOT_BASE` (`linear`, `lpv`, `lpv:K`), `ROBOT_STARTS` (`workspace`,
//! `sphere`), `ROBOT_CORRECTIONS`, `ROBOT_MAX_ADDED` and `ROBOT_CERTIFY` (`true`: certify each
//! training) change the built-in model's generator and training settings (each setting is
//! trained once and cached):
//! `ROBOT_SEED0=50 cargo test --release -p asvm-train --test robot_scenarios -- --nocapture`.
//!
//! The corrective demonstrations are still needed with the Hessian constraint and certification
//! (issue #15): without them (`ROBOT_CORRECTIONS=0`) seeds 0–49 give 96 / 94 / 100 / 100 / 100 %
//! per scenario, and certified 98 / 92 / 100 / 100 / 98 %; with both, 100 % in all five (README).

use asvm_train::robot::{load_model, pitcher_model, run_scenario, DemoStarts, PitcherParams, RunConfig, Start};
use asvm_train::train::BaseDsChoice;
use firmware_sim::plant::Scenario;

const TIME_LIMIT_S: f64 = 10.0;

fn env<T: std::str::FromStr>(k: &str, d: T) -> T {
    std::env::var(k).ok().and_then(|s| s.parse().ok()).unwrap_or(d)
}

#[test]
fn scenarios_reach_a_grasp_point() {
    let seeds: u64 = env("ROBOT_SEEDS", 50);
    let seed0: u64 = env("ROBOT_SEED0", 0);
    let min_success: f64 = env("ROBOT_MIN_SUCCESS", 0.98);
    let d = PitcherParams::default();
    let params = PitcherParams {
        demos: env("ROBOT_DEMOS", d.demos),
        samples: env("ROBOT_SAMPLES", d.samples),
        corrections: env("ROBOT_CORRECTIONS", d.corrections),
        max_added: env("ROBOT_MAX_ADDED", d.max_added),
        certify: env("ROBOT_CERTIFY", d.certify),
        sigma: env("ROBOT_SIGMA", d.sigma),
        c: env("ROBOT_C", d.c),
        epsilon: std::env::var("ROBOT_EPS").ok().and_then(|s| s.parse().ok()).or(d.epsilon),
        base_ds: std::env::var("ROBOT_BASE")
            .ok()
            .map(|s| BaseDsChoice::parse(&s).expect("ROBOT_BASE"))
            .unwrap_or(d.base_ds),
        starts: match std::env::var("ROBOT_STARTS").as_deref() {
            Ok("workspace") => DemoStarts::Workspace,
            Ok("sphere") => DemoStarts::Sphere,
            _ => d.starts,
        },
        ..d
    };
    let (bytes, path) = pitcher_model(&params).expect("pitcher model");
    let model = load_model(&bytes, &path).expect("loads");
    let mut cfg = RunConfig::default();
    cfg.controller.hysteresis = env("ROBOT_HYST", cfg.controller.hysteresis);
    let gain: f32 = env("ROBOT_NULL_GAIN", cfg.ik.null_space_gain[3]);
    for i in 3..10 {
        cfg.ik.null_space_gain[i] = gain;
    }
    let mut report = Vec::new();
    let mut hard = Vec::new();
    for (name, sc) in Scenario::ALL {
        let (mut ok, mut times, mut wall, mut sim) = (0u64, Vec::new(), 0.0, 0.0);
        let mut fails = Vec::new();
        for seed in seed0..seed0 + seeds {
            let run = run_scenario(&model, sc, seed, &Start::Random, &cfg, false).expect("runs");
            let o = run.outcome;
            wall += run.wall_s;
            sim += o.cycles as f64 * 0.001;
            // Safety properties must hold in every run.
            if o.min_joint_limit_margin_rad <= 0.0 || o.max_velocity_ratio > 1.0 + 1e-6 || o.nonfinite_commands > 0 {
                hard.push(format!("{name} seed {seed}: {o:?}"));
            }
            let region_ok = match sc {
                Scenario::Static => o.winner_changes == 0,
                Scenario::Moved | Scenario::Rotated => o.reached.is_some() && o.reached == o.region_after_event,
                _ => true,
            };
            if o.reached.is_some() && o.time_s <= TIME_LIMIT_S && region_ok {
                ok += 1;
                times.push(o.time_s);
            } else {
                fails.push(format!(
                    "seed {seed}: reached {:?} region after event {:?} (winner {:?}) first {:?} err {:.4} t {:.2} changes {}",
                    o.reached, o.region_after_event, o.winner_after_event, o.first_winner, o.final_error_m, o.time_s, o.winner_changes
                ));
            }
        }
        times.sort_by(f64::total_cmp);
        let med = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
        let max = times.last().copied().unwrap_or(f64::NAN);
        let rate = ok as f64 / seeds as f64;
        println!(
            "{name:>8}: {ok}/{seeds} ({:.0}%), time to reach median {med:.2} s max {max:.2} s, sim {:.0}× real time",
            100.0 * rate,
            sim / wall.max(1e-9)
        );
        for f in &fails {
            println!("          fail {f}");
        }
        if rate < min_success {
            report.push(format!("{name}: {ok}/{seeds} < {min_success}: {}", fails.join("; ")));
        }
    }
    assert!(hard.is_empty(), "safety violations:\n{}", hard.join("\n"));
    assert!(report.is_empty(), "{}", report.join("\n"));
}
