//! `asvm robot`: the 10-DOF robot reaching for grasp points on a moving object, simulated in
//! lock step at 1 kHz with the firmware's controller (`firmware_sim::controller`) against the
//! simulated servos and object (`firmware_sim::plant`).
//!
//! - [`pitcher_dataset`]: the built-in 3-D scene: three grasp points on a pitcher-sized object
//!   (handle, rim, side, about 0.1 m from its origin), demonstrations in the object frame that
//!   start where the robot's flange can be and approach each grasp point from its own side along
//!   a closed-form, stable, curved DS.
//! - [`pitcher_model`]: that set trained by [`crate::train::train`], with rounds of corrective
//!   demonstrations where the learned flow misses, cached in the user's cache folder
//!   ([`cache_dir`]: `$ASVM_CACHE_DIR`, else `~/.cache/asvm` and the like; never the source tree)
//!   keyed by a hash of the generator and training parameters.
//! - [`run_scenario`]: one run; [`write_outputs`]: `summary.json`, `trajectory.csv`, `path.png`.

pub mod plot;

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use asvm_core::profile::Standard;
use asvm_core::ScalarKind;
use asvm_firmware::controller::ControllerConfig;
use asvm_firmware::robot::{forward_kinematics, IkConfig, JointVector, RobotParams, DOF};
use firmware_sim::plant::{self, Outcome, Sample, Scenario, SceneConfig, ServoConfig, SplitMix};
use nalgebra::Vector3;
use serde_json::Value;

use crate::analysis::figure::Format;
use crate::analysis::{field_from_trained, model_scale, simulate, SimOptions};
use crate::data::{ClassData, Dataset, Demo};
use crate::error::{Result, TrainError};
use crate::examples::{velocity, Attractor};
use crate::model_io::{parse_standard, read_model, write_atomic};
use crate::outputs::Outputs;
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
    /// ε, the least climb rate of h along the flow (m/s); `None`: the trainer's default.
    pub epsilon: Option<f64>,
    /// The base DS family.
    pub base_ds: BaseDsChoice,
    /// Where the demonstrations start.
    pub starts: DemoStarts,
    /// Rounds of corrective demonstrations (see [`pitcher_model`]).
    pub corrections: usize,
    /// Start points probed per round.
    pub probes: usize,
    /// Corrective demonstrations added per round, at most.
    pub max_added: usize,
    /// Certify each training over the demonstrations' workspace box ([`crate::certify`];
    /// default false: the corrective rounds probe the robot's own start distribution instead).
    pub certify: bool,
}

/// Where the built-in demonstrations start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DemoStarts {
    /// Random directions around the object (not below −0.2 in z), 0.3–0.9 m from its origin.
    Sphere,
    /// Where the robot's flange can be: flange positions of random arm configurations 0.3–0.9 m
    /// from the object at its home pose (as a kinesthetic demonstration on this robot would
    /// start), a quarter of them seen from the object turned by the `rotated` scenario's angle.
    Workspace,
}

impl Default for PitcherParams {
    fn default() -> Self {
        Self {
            demos: 10,
            samples: 40,
            seed: 7,
            sigma: 0.25,
            c: 10.0,
            epsilon: None,
            base_ds: BaseDsChoice::Lpv(Some(2)),
            starts: DemoStarts::Workspace,
            corrections: 3,
            probes: 400,
            max_added: 6,
            certify: false,
        }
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

/// The built-in demonstrations (object frame): per grasp point `demos` starts (see
/// [`DemoStarts`]) nearer its outward direction than the other grasp points', integrated along
/// that point's curved stable DS for 4 s; the last sample rests on the point. A start that the
/// workspace cannot give ends the class's demonstrations early (it never does for the defaults).
pub fn pitcher_dataset(p: &PitcherParams) -> Dataset {
    let grasps = pitcher_grasps();
    let mut rng = SplitMix(p.seed);
    let mut ds = Dataset {
        dim: 3,
        classes: grasps.iter().map(|(label, _, _)| ClassData { label: label.to_string(), demos: Vec::new() }).collect(),
    };
    for ci in 0..grasps.len() {
        while ds.classes[ci].demos.len() < p.demos {
            let Some(x) = demo_start(p.starts, &mut rng) else { break };
            if grasp_of(&x) == ci {
                add_demo(&mut ds, &x, p.samples);
            }
        }
    }
    ds
}

/// The grasp point whose outward direction is nearest the direction of `x` (object frame): the
/// class a demonstration from `x` belongs to.
pub fn grasp_of(x: &[f64]) -> usize {
    let grasps = pitcher_grasps();
    let dot = |o: &[f64; 3]| o[0] * x[0] + o[1] * x[1] + o[2] * x[2];
    (0..3).max_by(|&i, &j| dot(&grasps[i].2).total_cmp(&dot(&grasps[j].2))).unwrap_or(0)
}

fn grasp_attractor(ci: usize) -> Attractor {
    let (label, at, out) = pitcher_grasps()[ci];
    Attractor {
        label,
        at: at.to_vec(),
        outward: out.to_vec(),
        curl: (0.45, 1.0, 0.9 * ci as f64),
        axis: vec![0.0, 0.0, 1.0],
    }
}

/// Adds the demonstration from `x0` (object frame) to its class: `samples` samples along the
/// grasp point's curved stable DS over 4 s, the last one resting on the point.
fn add_demo(ds: &mut Dataset, x0: &[f64], samples: usize) {
    let ci = grasp_of(x0);
    let a = grasp_attractor(ci);
    let t_end = 4.0;
    let dt = t_end / (samples - 1) as f64;
    let mut x = x0.to_vec();
    let (mut pos, mut vel) = (Vec::new(), Vec::new());
    for _ in 0..samples - 1 {
        pos.push(x.clone());
        vel.push(velocity(&a, &x));
        for _ in 0..8 {
            x = rk4(&a, &x, dt / 8.0);
        }
    }
    pos.push(a.at.clone());
    vel.push(vec![0.0; 3]);
    let demos = &mut ds.classes[ci].demos;
    demos.push(Demo { name: format!("{}{}", a.label, demos.len()), positions: pos, velocities: vel, lines: vec![] });
}

/// One demonstration start (object frame), `None` if the robot's workspace gave none.
fn demo_start(starts: DemoStarts, rng: &mut SplitMix) -> Option<Vec<f64>> {
    match starts {
        DemoStarts::Sphere => loop {
            let z = 2.0 * rng.uniform() - 1.0;
            let phi = 2.0 * std::f64::consts::PI * rng.uniform();
            let r = (1.0 - z * z).sqrt();
            if z < -0.2 {
                continue;
            }
            let dist = 0.3 + 0.6 * rng.uniform();
            return Some(vec![r * phi.cos() * dist, r * phi.sin() * dist, z * dist]);
        },
        DemoStarts::Workspace => {
            let scene = SceneConfig::default();
            let params = RobotParams::<f64>::lwr4_omnirob();
            let q = plant::random_start(&params, rng, &scene.object_home, scene.table_z, (0.3, 0.9), 0.7)?;
            let d = forward_kinematics(&params, &q).position - scene.object_home;
            let yaw = scene.object_yaw + if rng.uniform() < 0.25 { scene.turn_angle } else { 0.0 };
            let (s, c) = yaw.sin_cos();
            Some(vec![c * d.x + s * d.y, -s * d.x + c * d.y, d.z])
        }
    }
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

/// The environment variable naming the folder of cached models ([`cache_dir`]).
pub const CACHE_ENV: &str = "ASVM_CACHE_DIR";

/// Where cached models live: `$ASVM_CACHE_DIR` when set, else the user's cache folder by the
/// platform's convention: `$XDG_CACHE_HOME/asvm` or `~/.cache/asvm` (Linux and other Unix
/// systems), `~/Library/Caches/asvm` (macOS), `%LOCALAPPDATA%\asvm\cache` (Windows); the
/// system's temporary folder's `asvm-cache` if none of these is set.
pub fn cache_dir() -> PathBuf {
    cache_dir_from(&|k| std::env::var_os(k)).unwrap_or_else(|| std::env::temp_dir().join("asvm-cache"))
}

/// [`cache_dir`] from the environment variables `var` gives (None: no folder is named).
fn cache_dir_from(var: &dyn Fn(&str) -> Option<std::ffi::OsString>) -> Option<PathBuf> {
    let set = |k: &str| var(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    if let Some(p) = set(CACHE_ENV) {
        return Some(p);
    }
    // The platform's variables count only as absolute paths (the XDG convention).
    let absolute = |k: &str| set(k).filter(|p| p.is_absolute());
    if cfg!(windows) {
        return absolute("LOCALAPPDATA").map(|p| p.join("asvm").join("cache"));
    }
    let home = absolute("HOME");
    if cfg!(target_os = "macos") {
        return home.map(|h| h.join("Library").join("Caches").join("asvm"));
    }
    absolute("XDG_CACHE_HOME").map(|p| p.join("asvm")).or_else(|| home.map(|h| h.join(".cache").join("asvm")))
}

static TRAIN_LOCK: Mutex<()> = Mutex::new(());

/// The built-in pitcher model's file bytes (f32), trained on first use and cached.
///
/// Training runs `corrections` rounds of corrective demonstrations: after each training the
/// learned object-frame flow is run from `probes` fresh start points (the same distribution as
/// the demonstrations', another random stream), and from up to `max_added` of those where it
/// does not reach a grasp point one more demonstration is given; then the model is trained
/// again. This is how demonstrations are refined on a real robot, and it removes most of the
/// spurious maxima of h that sparse demonstrations leave (for the defaults the flow misses from
/// 37, 16 and then 6 of 400 probe starts).
pub fn pitcher_model(p: &PitcherParams) -> Result<(Vec<u8>, PathBuf)> {
    let _guard = TRAIN_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let key = fnv(&format!("pitcher-v6 {p:?} {:?}", pitcher_grasps()));
    let dir = cache_dir();
    let path = dir.join(format!("pitcher-{key:016x}.asvm"));
    if let Ok((bytes, _)) = read_model(&path) {
        if parse_standard::<f32, 3>(&bytes, &path).is_ok() {
            return Ok((bytes, path));
        }
    }
    crate::progress::info(&format!(
        "asvm: training the pitcher model once (about a minute); cached in {}",
        dir.display()
    ));
    let b = crate::progress::bar(p.corrections as u64 + 1, "pitcher model", true);
    let mut ds = pitcher_dataset(p);
    let mut opts =
        TrainOptions { sigma: p.sigma, c: p.c, epsilon: p.epsilon, base_ds: p.base_ds, ..TrainOptions::default() };
    opts.certify.enabled = p.certify;
    let mut probe_rng = SplitMix(p.seed ^ 0xc0ee_c7ed);
    let mut round = 0;
    let (bytes, warnings) = loop {
        let (model, warnings) = train(&ds, Path::new("<pitcher>"), &opts, &|_, _| {})?;
        let bytes = model.to_bytes(ScalarKind::F32)?;
        b.inc(1);
        if round == p.corrections {
            break (bytes, warnings);
        }
        round += 1;
        // Corrective demonstrations, as one would give them on the real robot: run the learned
        // flow from fresh start points and demonstrate again from those where it does not reach
        // a grasp point.
        // The flow in f32 as the firmware evaluates it, for 12 s; reached within 5 mm.
        let field = field_from_trained(&model, ScalarKind::F32)?;
        let sim =
            SimOptions { dt: 0.01, steps: 1200, tol_rel: 0.005 / model_scale(&*field), stop_rel: 1.0, record_every: 0 };
        let mut stuck = Vec::new();
        for _ in 0..p.probes {
            let Some(x) = demo_start(p.starts, &mut probe_rng) else { break };
            if !simulate(&*field, &x, &sim).converged {
                stuck.push(x);
            }
        }
        crate::progress::info_above(
            &b,
            &format!(
                "asvm: pitcher model, correction round {round}: the flow misses from {} of {} probe starts; {} demonstrations added",
                stuck.len(),
                p.probes,
                stuck.len().min(p.max_added)
            ),
        );
        if stuck.is_empty() {
            break (bytes, warnings);
        }
        for x in stuck.iter().take(p.max_added) {
            add_demo(&mut ds, x, p.samples);
        }
    };
    b.finish_and_clear();
    for w in &warnings {
        crate::note!("asvm: warning: pitcher class '{}': {}", w.class, w.msg);
    }
    std::fs::create_dir_all(&dir).map_err(|e| TrainError::io(&dir, e))?;
    write_atomic(&path, &bytes)?;
    Ok((bytes, path))
}

/// Loads a 3-D model file (f32 or f64) as the firmware's f32 model.
pub fn load_model(bytes: &[u8], path: &Path) -> Result<Box<Standard<f32, 3>>> {
    let (h, _) = asvm_core::Header::check_framing(bytes).map_err(|e| TrainError::model_file(path, e))?;
    if h.dim != 3 {
        return Err(TrainError::Dataset {
            path: path.into(),
            msg: format!("the robot needs a 3-D model (positions in the object frame); this one has N = {}", h.dim),
        });
    }
    match ScalarKind::from_byte(h.scalar) {
        Some(ScalarKind::F64) => {
            let mut out = Standard::<f32, 3>::boxed();
            parse_standard::<f64, 3>(bytes, path)?.convert_into(&mut *out);
            Ok(out)
        }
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
                let l = RobotParams::<f64>::lwr4_omnirob().limits;
                const NAMES: [&str; DOF] = ["x", "y", "yaw", "a1", "a2", "a3", "a4", "a5", "a6", "a7"];
                for i in 0..DOF {
                    if l.position_limited[i] && !(l.lower[i]..=l.upper[i]).contains(&v[i]) {
                        return Err(TrainError::Parameter(format!(
                            "--start: joint {} = {} is outside its limits {} ..= {}",
                            NAMES[i], v[i], l.lower[i], l.upper[i]
                        )));
                    }
                    if !l.position_limited[i] && v[i].abs() > 1e3 {
                        return Err(TrainError::Parameter(format!(
                            "--start: joint {} = {} rad: give an angle within ±1000 rad",
                            NAMES[i], v[i]
                        )));
                    }
                }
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

/// `summary.json` of a run, and the line `asvm robot` prints (schema
/// `docs/schemas/robot-summary.schema.json`).
#[derive(Debug, Clone, serde::Serialize, schemars::JsonSchema)]
pub struct RunSummary {
    /// The scenario's name.
    pub scenario: String,
    /// The seed of the start and the plant.
    pub seed: u64,
    /// The grasp point reached (its class label), if any.
    pub reached: Option<String>,
    /// Distance to the nearest grasp point at the end (m; null if never measured).
    #[schemars(with = "Option<f64>")]
    pub final_error_m: f64,
    /// Time of the reach, or of the end of the run (s).
    pub time_s: f64,
    /// How often the winning class changed.
    pub winner_changes: u32,
    /// Object move events.
    pub object_moves: u32,
    /// Smallest distance of a position-limited joint to its limit (rad or m; null if no cycle ran).
    #[schemars(with = "Option<f64>")]
    pub min_joint_limit_margin_rad: f64,
    /// Largest |q̇_i| / limit_i of the commands and the servos.
    #[schemars(with = "Option<f64>")]
    pub max_velocity_ratio: f64,
    /// Commands with a non-finite entry.
    pub nonfinite_commands: u32,
    /// The winner at the first cycle.
    pub first_winner: Option<String>,
    /// The controller's winner after the object settled.
    pub winner_after_event: Option<String>,
    /// The region the flange is in after the event.
    pub region_after_event: Option<String>,
    /// The controller's final state.
    pub final_state: String,
    /// Cycles simulated.
    pub cycles: u64,
    /// The start configuration (rad or m per joint).
    pub start_q: Vec<f64>,
    /// The model's grasp points in the object frame.
    pub grasp_points: Vec<GraspPoint>,
    /// Wall time of the run (s).
    pub wall_s: f64,
    /// Simulated time over wall time.
    pub realtime_factor: f64,
}

/// A grasp point of a [`RunSummary`].
#[derive(Debug, Clone, serde::Serialize, schemars::JsonSchema)]
pub struct GraspPoint {
    /// Its class label.
    pub label: String,
    /// Its position in the object frame (m).
    pub object_frame: [f64; 3],
}

impl RunSummary {
    /// The summary of `run`.
    pub fn of(run: &Run) -> Self {
        let o = &run.outcome;
        let label = |m: Option<usize>| m.and_then(|m| run.labels.get(m).cloned());
        let sim_s = o.cycles as f64 * run.scene.dt;
        RunSummary {
            scenario: run.scenario.name().to_string(),
            seed: run.seed,
            reached: label(o.reached),
            final_error_m: o.final_error_m,
            time_s: o.time_s,
            winner_changes: o.winner_changes,
            object_moves: o.object_moves,
            min_joint_limit_margin_rad: o.min_joint_limit_margin_rad,
            max_velocity_ratio: o.max_velocity_ratio,
            nonfinite_commands: o.nonfinite_commands,
            first_winner: label(o.first_winner),
            winner_after_event: label(o.winner_after_event),
            region_after_event: label(o.region_after_event),
            final_state: format!("{:?}", o.final_state),
            cycles: o.cycles,
            start_q: run.q0.iter().copied().collect(),
            grasp_points: run
                .labels
                .iter()
                .zip(&run.grasps)
                .map(|(l, g)| GraspPoint { label: l.clone(), object_frame: *g })
                .collect(),
            wall_s: run.wall_s,
            realtime_factor: if run.wall_s > 0.0 { sim_s / run.wall_s } else { 0.0 },
        }
    }
}

/// `summary.json` of a run ([`RunSummary`]) as JSON.
pub fn summary_json(run: &Run) -> Value {
    serde_json::to_value(RunSummary::of(run)).expect("the summary serialises")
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

/// Writes `summary.json`, `trajectory.csv` and `path.png` (`path.svg` in SVG) into `dir`.
pub fn write_outputs(run: &Run, dir: &Path, format: Format) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
    let summary = serde_json::to_string_pretty(&summary_json(run)).expect("serialises");
    write_atomic(&dir.join("summary.json"), summary.as_bytes())?;
    write_atomic(&dir.join("trajectory.csv"), trajectory_csv(run).as_bytes())?;
    plot::path_png(run, &dir.join(format.file_name("path.png")))
}

/// The `asvm robot` command, its figure in `format`.
pub fn robot_cmd(
    model: Option<&Path>,
    scenario: &str,
    seed: u64,
    start: &str,
    out: &Path,
    format: Format,
) -> Result<()> {
    let sc = Scenario::parse(scenario).ok_or_else(|| {
        let names: Vec<&str> = Scenario::ALL.iter().map(|(n, _)| *n).collect();
        TrainError::Parameter(format!("unknown scenario '{scenario}': expected one of {}", names.join(", ")))
    })?;
    let start = Start::parse(start)?;
    let mut outs = Outputs::creating_dirs();
    if let Some(p) = model {
        outs.input(p);
    }
    for name in ["summary.json".to_string(), "trajectory.csv".into(), format.file_name("path.png")] {
        outs.output(&out.join(name), "--output");
    }
    outs.check()?;
    let (bytes, path) = match model {
        Some(p) => (read_model(p)?.0, p.to_path_buf()),
        None => pitcher_model(&PitcherParams::default())?,
    };
    let m = load_model(&bytes, &path)?;
    let run = run_scenario(&m, sc, seed, &start, &RunConfig::default(), true)?;
    let stage = outs.staging_dir(out)?;
    write_outputs(&run, &stage, format)?;
    outs.commit()?;
    let s = summary_json(&run);
    crate::outln!("{}", serde_json::to_string(&s).expect("serialises"));
    Ok(())
}

/// Object-frame grasp point `g` in the world for the object at `p` with yaw `yaw`.
pub fn grasp_world(p: &Vector3<f64>, yaw: f64, g: &[f64; 3]) -> Vector3<f64> {
    let (s, c) = yaw.sin_cos();
    Vector3::new(p.x + c * g[0] - s * g[1], p.y + s * g[0] + c * g[1], p.z + g[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<std::ffi::OsString> + 'a {
        move |k: &str| vars.iter().find(|(n, _)| *n == k).map(|(_, v)| v.into())
    }

    #[test]
    fn the_override_wins_and_nothing_is_in_the_build_tree() {
        let d = cache_dir_from(&env(&[(CACHE_ENV, "/tmp/c"), ("HOME", "/home/u"), ("XDG_CACHE_HOME", "/x")]));
        assert_eq!(d, Some(PathBuf::from("/tmp/c")));
        // An empty override is unset.
        let d = cache_dir_from(&env(&[(CACHE_ENV, ""), ("HOME", "/home/u")])).unwrap();
        assert!(!d.starts_with(env!("CARGO_MANIFEST_DIR")) && d.ends_with("asvm"), "{d:?}");
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn linux_follows_the_xdg_convention() {
        assert_eq!(cache_dir_from(&env(&[("HOME", "/home/u")])), Some(PathBuf::from("/home/u/.cache/asvm")));
        let xdg = [("HOME", "/home/u"), ("XDG_CACHE_HOME", "/var/cache/u")];
        assert_eq!(cache_dir_from(&env(&xdg)), Some(PathBuf::from("/var/cache/u/asvm")));
        // A relative XDG_CACHE_HOME is ignored, as the specification says.
        let rel = [("HOME", "/home/u"), ("XDG_CACHE_HOME", "cache")];
        assert_eq!(cache_dir_from(&env(&rel)), Some(PathBuf::from("/home/u/.cache/asvm")));
        assert_eq!(cache_dir_from(&env(&[])), None);
    }
}
