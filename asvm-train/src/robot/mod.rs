//! `asvm robot`: the 10-DOF robot reaching for grasp points on a moving object, simulated in
//! lock step at 1 kHz with the firmware's controller (`firmware_sim::controller`) against the
//! simulated servos and object (`firmware_sim::plant`).
//!
//! - [`pitcher_dataset`]: the built-in 3-D scene: three grasp points on a pitcher-sized object
//!   (handle, rim, side, about 0.1 m from its origin), demonstrations in the object frame that
//!   approach each grasp point from its own side along a closed-form, stable, curved DS.
//! - [`pitcher_model`]: that set trained by [`crate::train::train`], cached under
//!   `target/asvm-cache/` keyed by a hash of the generator and training parameters.
//! - [`run_scenario`]: one run; [`write_outputs`]: `summary.json`, `trajectory.csv`, `path.png`.

pub mod plot;

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use asvm_core::profile::Standard;
use asvm_core::ScalarKind;
use firmware_sim::controller::ControllerConfig;
use firmware_sim::plant::{self, Outcome, Sample, Scenario, SceneConfig, ServoConfig, SplitMix};
use firmware_sim::robot::{IkConfig, JointVector, RobotParams, DOF};
use nalgebra::Vector3;
use serde_json::{json, Value};

use crate::data::{ClassData, Dataset, Demo};
use crate::error::{Result, TrainError};
use crate::examples::{velocity, Attractor};
use crate::model_io::{parse_standard, read_model, write_atomic};
use crate::train::{train, BaseDsChoice, TrainOptions};

/// Generator and training parameters of the built-in pitcher model.
#[derive(Debug, Clone, PartialEq)]
pub struct PitcherParams {
    /// Demonstrations per grasp point.
    pub demos: usize,
    /// Samples per demonstration.
    pub samples: usize,
    /// Seed of the start points.
    pub seed: u64,
    /// Kernel width σ (m).
    pub sigma: f64,
    /// C.
    pub c: f64,
}

impl Default for PitcherParams {
    fn default() -> Self {
        Self { demos: 6, samples: 40, seed: 7, sigma: 0.25, c: 10.0 }
    }
}

/// The grasp points (object frame, m), their labels and outward approach directions.
pub fn pitcher_grasps() -> [(&'static str, [f64; 3], [f64; 3]); 3] {
    let n = |v: [f64; 3]| {
        let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        [v[0] / l, v[1] / l, v[2] / l]
    };
    let handle = n([-0.5, -0.85, 0.0]);
    let side = n([-0.5, 0.85, 0.0]);
    let rim = n([-0.3, 0.0, 1.0]);
    [
        ("handle", [0.11 * handle[0], 0.11 * handle[1], 0.0], handle),
        ("rim", [0.0, 0.0, 0.12], rim),
        ("side", [0.10 * side[0], 0.10 * side[1], 0.0], side),
    ]
}

/// The built-in demonstrations (object frame): per grasp point `demos` starts 0.3–0.9 m from
/// the object origin in random directions (not below −0.2 in z) nearer its outward direction
/// than the other grasp points', integrated along that point’s curved stable DS for 4 s; the last
/// sample rests on the point.
pub fn pitcher_dataset(p: &PitcherParams) -> Dataset {
    let grasps = pitcher_grasps();
    let mut rng = SplitMix(p.seed);
    let classes = grasps
        .iter()
        .enumerate()
        .map(|(ci, (label, at, out))| {
            let a = Attractor {
                label,
                at: at.to_vec(),
                outward: out.to_vec(),
                curl: (0.45, 1.0, 0.9 * ci as f64),
                axis: vec![0.0, 0.0, 1.0],
            };
            let mut demos = Vec::new();
            // Uniform random start directions, not below −0.2 in z, kept when nearer this
            // class's outward direction than the others'.
            while demos.len() < p.demos {
                let z = 2.0 * rng.uniform() - 1.0;
                let phi = 2.0 * std::f64::consts::PI * rng.uniform();
                let r = (1.0 - z * z).sqrt();
                let d = [r * phi.cos(), r * phi.sin(), z];
                if z < -0.2 {
                    continue;
                }
                let dot = |o: &[f64; 3]| o[0] * d[0] + o[1] * d[1] + o[2] * d[2];
                let best = (0..3).max_by(|&i, &j| dot(&grasps[i].2).total_cmp(&dot(&grasps[j].2))).unwrap_or(0);
                if best != ci {
                    continue;
                }
                let dist = 0.3 + 0.6 * rng.uniform();
                let mut x: Vec<f64> = (0..3).map(|i| d[i] * dist).collect();
                let t_end = 4.0;
                let dt = t_end / (p.samples - 1) as f64;
                let (mut pos, mut vel) = (Vec::new(), Vec::new());
                for _ in 0..p.samples - 1 {
                    pos.push(x.clone());
                    vel.push(velocity(&a, &x));
                    for _ in 0..8 {
                        x = rk4(&a, &x, dt / 8.0);
                    }
                }
                pos.push(at.to_vec());
                vel.push(vec![0.0; 3]);
                demos.push(Demo {
                    name: format!("{label}{}", demos.len()),
                    positions: pos,
                    velocities: vel,
                    lines: vec![],
                });
            }
            ClassData { label: label.to_string(), demos }
        })
        .collect();
    Dataset { dim: 3, classes }
}

fn rk4(a: &Attractor, x: &[f64], dt: f64) -> Vec<f64> {
    let add = |p: &[f64], k: &[f64], h: f64| p.iter().zip(k).map(|(u, v)| u + h * v).collect::<Vec<f64>>();
    let k1 = velocity(a, x);
    let k2 = velocity(a, &add(x, &k1, dt / 2.0));
    let k3 = velocity(a, &add(x, &k2, dt / 2.0));
    let k4 = velocity(a, &add(x, &k3, dt));
    (0..x.len()).map(|i| x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])).collect()
}

fn fnv(s: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in s.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100_0000_01b3);
    }
    h
}

/// Where cached models live: `<workspace>/target/asvm-cache/`.
pub fn cache_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("target").join("asvm-cache")
}

static TRAIN_LOCK: Mutex<()> = Mutex::new(());

/// The built-in pitcher model's file bytes (f32), trained on first use and cached.
pub fn pitcher_model(p: &PitcherParams) -> Result<(Vec<u8>, PathBuf)> {
    let _guard = TRAIN_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let key = fnv(&format!("pitcher-v3 {p:?} {:?}", pitcher_grasps()));
    let dir = cache_dir();
    let path = dir.join(format!("pitcher-{key:016x}.asvm"));
    if let Ok((bytes, _)) = read_model(&path) {
        if parse_standard::<f32, 3>(&bytes, &path).is_ok() {
            return Ok((bytes, path));
        }
    }
    let ds = pitcher_dataset(p);
    let opts = TrainOptions { sigma: p.sigma, c: p.c, base_ds: BaseDsChoice::Linear, ..TrainOptions::default() };
    let (model, warnings) = train(&ds, Path::new("<pitcher>"), &opts, &|_, _| {})?;
    for w in &warnings {
        eprintln!("asvm: warning: pitcher class '{}': {}", w.class, w.msg);
    }
    let bytes = model.to_bytes(ScalarKind::F32)?;
    std::fs::create_dir_all(&dir).map_err(|e| TrainError::io(&dir, e))?;
    write_atomic(&path, &bytes)?;
    Ok((bytes, path))
}

/// Loads a 3-D model file (f32 or f64) as the firmware's f32 model.
pub fn load_model(bytes: &[u8], path: &Path) -> Result<Box<Standard<f32, 3>>> {
    let (h, _) = asvm_core::Header::check_framing(bytes)
        .map_err(|e| TrainError::Dataset { path: path.into(), msg: e.to_string() })?;
    if h.dim != 3 {
        return Err(TrainError::Dataset {
            path: path.into(),
            msg: format!("the robot needs a 3-D model (positions in the object frame); this one has N = {}", h.dim),
        });
    }
    match ScalarKind::from_byte(h.scalar) {
        Some(ScalarKind::F64) => Ok(Box::new(parse_standard::<f64, 3>(bytes, path)?.convert::<f32>())),
        _ => parse_standard::<f32, 3>(bytes, path),
    }
}

/// How the run starts.
#[derive(Debug, Clone, PartialEq)]
pub enum Start {
    /// A seeded random arm configuration with the flange 0.4–0.8 m from the object.
    Random,
    /// A given joint configuration.
    Config(JointVector<f64>),
}

impl Start {
    /// Parses `random` or 10 comma-separated joint values.
    pub fn parse(s: &str) -> Result<Self> {
        if s == "random" {
            return Ok(Start::Random);
        }
        let v: std::result::Result<Vec<f64>, _> = s.split(',').map(|f| f.trim().parse::<f64>()).collect();
        match v {
            Ok(v) if v.len() == DOF && v.iter().all(|x| x.is_finite()) => {
                Ok(Start::Config(JointVector::from_column_slice(&v)))
            }
            _ => Err(TrainError::Parameter(format!("--start '{s}': expected random or {DOF} comma-separated numbers"))),
        }
    }
}

/// One finished run.
pub struct Run {
    /// Scenario.
    pub scenario: Scenario,
    /// Seed.
    pub seed: u64,
    /// Start configuration.
    pub q0: JointVector<f64>,
    /// Summary.
    pub outcome: Outcome,
    /// Every cycle (empty unless recorded).
    pub samples: Vec<Sample>,
    /// Class labels.
    pub labels: Vec<String>,
    /// Grasp points (object frame).
    pub grasps: Vec<[f64; 3]>,
    /// Wall-clock seconds of the simulation.
    pub wall_s: f64,
    /// Scene used.
    pub scene: SceneConfig,
}

/// The start configuration for `seed` in `scenario`.
pub fn start_config(scene: &SceneConfig, scenario: Scenario, seed: u64) -> Result<JointVector<f64>> {
    let params = RobotParams::<f64>::lwr4_omnirob();
    let obj = plant::ObjectSim::new(scenario, *scene);
    let mut rng = SplitMix(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0x5eed);
    plant::random_start(&params, &mut rng, &obj.position, scene.table_z, (0.4, 0.8), 0.7)
        .ok_or_else(|| TrainError::Parameter("no random start found".into()))
}

/// Controller and IK settings of a run.
#[derive(Debug, Clone, Copy)]
pub struct RunConfig {
    /// Controller settings.
    pub controller: ControllerConfig,
    /// IK settings.
    pub ik: IkConfig<f32>,
}

impl Default for RunConfig {
    /// [`ControllerConfig::default`] with a winner hysteresis of [`DEFAULT_HYSTERESIS`]; the IK's
    /// defaults with a mid-range gain of [`DEFAULT_NULL_GAIN`] on the arm joints.
    fn default() -> Self {
        let mut ik = IkConfig::<f32>::lwr4_omnirob();
        for i in 3..DOF {
            ik.null_space_gain[i] = DEFAULT_NULL_GAIN;
        }
        Self { controller: ControllerConfig { hysteresis: DEFAULT_HYSTERESIS, ..ControllerConfig::default() }, ik }
    }
}

/// Winner hysteresis of the robot runs (h units).
pub const DEFAULT_HYSTERESIS: f32 = 0.5;
/// Mid-range pull of the arm joints in the robot runs (1/s).
pub const DEFAULT_NULL_GAIN: f32 = 1.0;

/// Runs one scenario; `record` keeps every cycle's sample.
pub fn run_scenario(
    model: &Standard<f32, 3>,
    scenario: Scenario,
    seed: u64,
    start: &Start,
    config: &RunConfig,
    record: bool,
) -> Result<Run> {
    let scene = SceneConfig::default();
    let params = RobotParams::<f64>::lwr4_omnirob();
    let q0 = match start {
        Start::Random => start_config(&scene, scenario, seed)?,
        Start::Config(q) => *q,
    };
    let mut samples = Vec::new();
    let t0 = std::time::Instant::now();
    let outcome = plant::simulate(
        model,
        &params,
        ServoConfig::default(),
        scene,
        scenario,
        q0,
        config.controller,
        config.ik,
        |s| {
            if record {
                samples.push(*s);
            }
        },
    );
    let wall_s = t0.elapsed().as_secs_f64();
    Ok(Run {
        scenario,
        seed,
        q0,
        outcome,
        samples,
        labels: model.classes.iter().map(|c| c.label.as_str().to_string()).collect(),
        grasps: model.classes.iter().map(|c| c.attractor.map(|v| v as f64)).collect(),
        wall_s,
        scene,
    })
}

/// `summary.json` of a run.
pub fn summary_json(run: &Run) -> Value {
    let o = &run.outcome;
    let label = |m: Option<usize>| m.and_then(|m| run.labels.get(m).cloned());
    let sim_s = o.cycles as f64 * run.scene.dt;
    json!({
        "scenario": run.scenario.name(),
        "seed": run.seed,
        "reached": label(o.reached),
        "final_error_m": o.final_error_m,
        "time_s": o.time_s,
        "winner_changes": o.winner_changes,
        "object_moves": o.object_moves,
        "min_joint_limit_margin_rad": o.min_joint_limit_margin_rad,
        "max_velocity_ratio": o.max_velocity_ratio,
        "nonfinite_commands": o.nonfinite_commands,
        "first_winner": label(o.first_winner),
        "winner_after_event": label(o.winner_after_event),
        "final_state": format!("{:?}", o.final_state),
        "cycles": o.cycles,
        "start_q": run.q0.iter().copied().collect::<Vec<f64>>(),
        "grasp_points": run.labels.iter().zip(&run.grasps).map(|(l, g)| json!({"label": l, "object_frame": g})).collect::<Vec<_>>(),
        "wall_s": run.wall_s,
        "realtime_factor": if run.wall_s > 0.0 { sim_s / run.wall_s } else { 0.0 },
    })
}

/// `trajectory.csv` of a run.
pub fn trajectory_csv(run: &Run) -> String {
    let mut s = String::from("t");
    for i in 0..DOF {
        s += &format!(",q{i}");
    }
    for i in 0..DOF {
        s += &format!(",qdot_cmd{i}");
    }
    s += ",ee_x,ee_y,ee_z,obj_x,obj_y,obj_z,obj_yaw,winner,state,nearest_m,nearest_class\n";
    for p in &run.samples {
        s += &format!("{:.4}", p.t);
        for v in p.q.iter().chain(p.qdot_cmd.iter()) {
            s += &format!(",{v:.6}");
        }
        s += &format!(
            ",{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{},{:?},{:.6},{}\n",
            p.ee.x,
            p.ee.y,
            p.ee.z,
            p.object.x,
            p.object.y,
            p.object.z,
            p.object_yaw,
            p.winner.and_then(|w| run.labels.get(w).cloned()).unwrap_or_default(),
            p.state,
            p.nearest.0,
            run.labels.get(p.nearest.1).cloned().unwrap_or_default(),
        );
    }
    s
}

/// Writes `summary.json`, `trajectory.csv` and `path.png` into `dir`.
pub fn write_outputs(run: &Run, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
    let summary = serde_json::to_string_pretty(&summary_json(run)).expect("serialises");
    write_atomic(&dir.join("summary.json"), summary.as_bytes())?;
    write_atomic(&dir.join("trajectory.csv"), trajectory_csv(run).as_bytes())?;
    plot::path_png(run, &dir.join("path.png"))
}

/// The `asvm robot` command.
pub fn robot_cmd(model: Option<&Path>, scenario: &str, seed: u64, start: &str, out: &Path) -> Result<()> {
    let sc = Scenario::parse(scenario).ok_or_else(|| {
        let names: Vec<&str> = Scenario::ALL.iter().map(|(n, _)| *n).collect();
        TrainError::Parameter(format!("unknown scenario '{scenario}': expected one of {}", names.join(", ")))
    })?;
    let start = Start::parse(start)?;
    let (bytes, path) = match model {
        Some(p) => (read_model(p)?.0, p.to_path_buf()),
        None => pitcher_model(&PitcherParams::default())?,
    };
    let m = load_model(&bytes, &path)?;
    let run = run_scenario(&m, sc, seed, &start, &RunConfig::default(), true)?;
    write_outputs(&run, out)?;
    let s = summary_json(&run);
    println!("{}", serde_json::to_string(&s).expect("serialises"));
    Ok(())
}

/// Object-frame grasp point `g` in the world for the object at `p` with yaw `yaw`.
pub fn grasp_world(p: &Vector3<f64>, yaw: f64, g: &[f64; 3]) -> Vector3<f64> {
    let (s, c) = yaw.sin_cos();
    Vector3::new(p.x + c * g[0] - s * g[1], p.y + s * g[0] + c * g[1], p.z + g[2])
}
