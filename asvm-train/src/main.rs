//! `asvm`: train, inspect and evaluate A-SVM models from the command line.
//!
//! Errors are one line on stderr (`asvm: error: FILE:LINE: cause`); nothing is written on failure
//! (`asvm_train::outputs`) except by a command that ran and then failed its quality criterion
//! (exit 3). The exit status ([`exit_status`], `asvm --help`, docs/cli.md): 2 usage error or bad
//! input, 1 runtime failure, 3 quality criterion failed. Numeric options are range-checked while
//! the command line is parsed. A closed standard output ends the program with status 141
//! (`asvm_train::stdio`). The commands run on a thread with a large stack of its own, so a model
//! of the largest capacity (N = 6, f64) decodes whatever the shell's stack limit.

use std::ffi::OsStr;
use std::marker::PhantomData;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::LazyLock;

use asvm_core::ScalarKind;
use asvm_train::analysis::cli::read_points;
use asvm_train::analysis::figure::Format;
use asvm_train::data::Dataset;
use asvm_train::data::ReadOptions;
use asvm_train::error::{Result, TrainError};
use asvm_train::examples::{example_names, generate_named, NamedOptions};
use asvm_train::fit::SolverKind;
use asvm_train::model_io::{eval_points, inspect, inspect_model, read_model, read_model_file, ModelFile};
use asvm_train::outputs::Outputs;
use asvm_train::train::{train, BaseDsChoice, TrainOptions, PARAM_MAX, SIGMA_RANGE};
use asvm_train::{note, outln};
use clap::builder::{EnumValueParser, PossibleValue, TypedValueParser};
use clap::{Parser, Subcommand, ValueEnum};

#[derive(Parser)]
#[command(
    name = "asvm",
    version,
    about = "Augmented-SVM multi-attractor dynamical systems: train, inspect, evaluate",
    after_help = AFTER_HELP
)]
struct Cli {
    /// No progress bars and no informational lines on standard error (warnings and errors
    /// still); bars are drawn only when standard error is a terminal anyway.
    #[arg(short, long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    cmd: Cmd,
}

/// The exit statuses (`asvm --help`; docs/cli.md has the same table).
const AFTER_HELP: &str = "\
Exit status:
  0    success
  1    runtime failure: the QP solver or a base DS fit failed, the model cannot be stored
       in its scalar type, writing an output failed
  2    usage error or bad input: an unknown option, a bad option value, an input file
       (CSV, model, key) that is missing, unreadable or malformed
  3    ran, but the quality criterion failed: no σ of gridsearch (or of demo) passes the
       flow criteria (its files are written); fit --strict: the model is not certified or a
       fit check failed (nothing written)
  141  standard output was closed (broken pipe)

Example:
  asvm example curved-2d -o demos.csv && asvm fit demos.csv -o model.asvm --sigma 0.8

See docs/cli.md for every command's -o (a file, a folder or a stem).";

/// Exit status: a runtime failure.
const EXIT_FAILURE: u8 = 1;
/// Exit status: a usage error or bad input (clap's own errors exit with it too).
const EXIT_USAGE: u8 = 2;
/// Exit status: the command ran, but its quality criterion failed.
const EXIT_QUALITY: u8 = 3;

/// The exit status of `e` if its variant has one ([`exit_status`]); `None` only for a variant
/// added to [`TrainError`] after this table (the `every_error_variant_has_an_exit_status` test
/// fails until it is added here). `inputs` are the files the command reads.
fn classify(e: &TrainError, inputs: &[PathBuf]) -> Option<u8> {
    Some(match e {
        // Reading a file named on the command line is bad input; any other file (an output, a
        // temporary, a cache, /dev/urandom) a runtime failure.
        TrainError::Io { path, .. } => {
            if inputs.contains(path) {
                EXIT_USAGE
            } else {
                EXIT_FAILURE
            }
        }
        TrainError::Data { .. }
        | TrainError::Csv { .. }
        | TrainError::Dataset { .. }
        | TrainError::ModelFile { .. }
        | TrainError::Key { .. }
        | TrainError::Eval { .. }
        | TrainError::Parameter(_)
        | TrainError::Can { .. }
        | TrainError::Array { .. } => EXIT_USAGE,
        TrainError::Solver { .. }
        | TrainError::SolverSetup { .. }
        | TrainError::BaseDs { .. }
        | TrainError::Covariance { .. }
        | TrainError::Capacity { .. }
        | TrainError::Plot { .. }
        | TrainError::Encode { .. }
        | TrainError::Unstorable { .. }
        | TrainError::Device { .. }
        | TrainError::Thread { .. }
        | TrainError::Cancelled => EXIT_FAILURE,
        TrainError::NotCertified(_) | TrainError::QualityFailed(_) | TrainError::Check { .. } => EXIT_QUALITY,
        // TrainError is #[non_exhaustive], so another crate's match needs this arm.
        _ => return None,
    })
}

/// The exit status of a command that failed with `e`: [`classify`], a runtime failure for an
/// unclassified variant.
fn exit_status(e: &TrainError, inputs: &[PathBuf]) -> u8 {
    classify(e, inputs).unwrap_or(EXIT_FAILURE)
}

/// The value parser of the enumerations: clap's possible values (listed in `--help`), and an
/// unknown value is one line naming the option and every value it takes
/// (`--solver 'fast': expected one of smo, working-set, full, auto`).
#[derive(Clone)]
struct Choice<E>(PhantomData<E>);

fn choice<E>() -> Choice<E> {
    Choice(PhantomData)
}

impl<E: ValueEnum + Clone + Send + Sync + 'static> TypedValueParser for Choice<E> {
    type Value = E;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &OsStr,
    ) -> std::result::Result<E, clap::Error> {
        if let Ok(v) = EnumValueParser::<E>::new().parse_ref(cmd, arg, value) {
            return Ok(v);
        }
        let names: Vec<String> = E::value_variants()
            .iter()
            .filter_map(|v| v.to_possible_value())
            .map(|p| p.get_name().to_string())
            .collect();
        let what = match arg {
            Some(a) => {
                a.get_long().map_or_else(|| format!("<{}>", a.get_id().as_str().to_uppercase()), |l| format!("--{l}"))
            }
            None => "value".into(),
        };
        let msg = format!("{what} '{}': expected one of {}\n", value.to_string_lossy(), names.join(", "));
        Err(clap::Error::raw(clap::error::ErrorKind::InvalidValue, msg).with_cmd(cmd))
    }

    fn possible_values(&self) -> Option<Box<dyn Iterator<Item = PossibleValue> + '_>> {
        Some(Box::new(E::value_variants().iter().filter_map(ValueEnum::to_possible_value)))
    }
}

/// `--solver`: the names of [`SolverKind::parse`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum SolverArg {
    /// Decomposition, then the exact polish (or clarabel's working set from its point).
    #[value(name = "smo")]
    Smo,
    /// Clarabel on growing working sets.
    #[value(name = "working-set")]
    WorkingSet,
    /// The whole QP in one clarabel solve.
    #[value(name = "full")]
    Full,
    /// = smo.
    #[value(name = "auto")]
    Auto,
}

impl SolverArg {
    fn kind(self) -> SolverKind {
        match self {
            SolverArg::Smo => SolverKind::Smo,
            SolverArg::WorkingSet => SolverKind::WorkingSet,
            SolverArg::Full => SolverKind::Full,
            SolverArg::Auto => SolverKind::Auto,
        }
    }
}

/// `--scalar`: the names of `asvm_train::model_io::parse_scalar`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum ScalarArg {
    /// 32-bit floats (the target's type).
    #[value(name = "f32")]
    F32,
    /// 64-bit floats.
    #[value(name = "f64")]
    F64,
}

impl ScalarArg {
    fn kind(self) -> ScalarKind {
        match self {
            ScalarArg::F32 => ScalarKind::F32,
            ScalarArg::F64 => ScalarKind::F64,
        }
    }
}

/// `asvm example NAME`: the names of [`example_names`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct ExampleName(&'static str);

impl ValueEnum for ExampleName {
    fn value_variants<'a>() -> &'a [Self] {
        static ALL: LazyLock<Vec<ExampleName>> =
            LazyLock::new(|| example_names().into_iter().map(ExampleName).collect());
        ALL.as_slice()
    }
    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.0))
    }
}

/// `--scenario`: the names of the robot's object scenarios.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct ScenarioName(&'static str);

impl ValueEnum for ScenarioName {
    fn value_variants<'a>() -> &'a [Self] {
        static ALL: LazyLock<Vec<ScenarioName>> =
            LazyLock::new(|| firmware_sim::plant::Scenario::ALL.iter().map(|(n, _)| ScenarioName(n)).collect());
        ALL.as_slice()
    }
    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.0))
    }
}

/// The value parser of `--base-ds` ([`BaseDsChoice::parse`], whose message an error is): an
/// enumeration but for `lpv:K`, so its possible values are listed for `--help` only.
#[derive(Clone)]
struct BaseDsParser;

impl TypedValueParser for BaseDsParser {
    type Value = BaseDsChoice;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        _arg: Option<&clap::Arg>,
        value: &OsStr,
    ) -> std::result::Result<BaseDsChoice, clap::Error> {
        let s = value.to_string_lossy();
        BaseDsChoice::parse(&s)
            .map_err(|e| clap::Error::raw(clap::error::ErrorKind::InvalidValue, format!("{e}\n")).with_cmd(cmd))
    }

    fn possible_values(&self) -> Option<Box<dyn Iterator<Item = PossibleValue> + '_>> {
        let k = asvm_core::profile::MAX_COMPONENTS;
        Some(Box::new(
            [
                PossibleValue::new("linear").help("A stable linear DS"),
                PossibleValue::new("lpv").help("A stable LPV DS, its number of components K chosen by BIC"),
                PossibleValue::new("lpv:K").help(format!("A stable LPV DS of K components, 1 ≤ K ≤ {k}")),
            ]
            .into_iter(),
        ))
    }
}

#[derive(Subcommand)]
enum Cmd {
    /// Make an Ed25519 key pair for signing models: KEY (secret, PKCS#8 PEM, mode 0600) and
    /// KEY.pub (public, PEM; what `asvm verify` and the firmware's --trusted-key read).
    #[command(after_help = "Example:\n  asvm keygen -o key")]
    Keygen {
        /// The secret key file to write (KEY.pub is written beside it).
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Sign a model file for the firmware's model flash: SIGNED = MODEL + "ASIG" + Ed25519
    /// signature. Every command that reads a model reads SIGNED too; `asvm verify` checks it.
    #[command(after_help = "Example:\n  asvm sign model.asvm --key key -o model.signed")]
    Sign {
        /// The model file.
        model: PathBuf,
        /// The secret key (KEY from `asvm keygen`).
        #[arg(long)]
        key: PathBuf,
        /// The signed image to write.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Check a signed model's signature with a public key: one line naming the key, the model's
    /// CRC-32 and SHA-512; exit 2 if the model is not signed, or its signature does not verify
    /// with KEY (another key, or a byte changed after signing).
    #[command(after_help = "Example:\n  asvm verify model.signed --key key.pub")]
    Verify {
        /// The signed image (from `asvm sign`).
        model: PathBuf,
        /// The public key (KEY.pub from `asvm keygen`: PEM, or the 32 raw bytes of older pairs).
        #[arg(long)]
        key: PathBuf,
    },
    /// Write the built-in 3-D pitcher model (three grasp points, object frame; trained once and
    /// cached) to a file: what `asvm robot` and the CAN-in-the-loop tests run.
    #[command(after_help = "Example:\n  asvm robot-model -o pitcher.asvm")]
    RobotModel {
        /// The model file to write.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Send a model to the running firmware over CAN (SocketCAN, base bus) and activate it.
    #[command(after_help = "Example:\n  asvm flash model.signed --bus vcan1")]
    Flash {
        /// The model file (signed, or signed on the fly with --key).
        model: PathBuf,
        /// The CAN FD interface of the base bus (e.g. vcan1).
        #[arg(long)]
        bus: String,
        /// Sign with this secret key (from `asvm keygen`) before sending.
        #[arg(long)]
        key: Option<PathBuf>,
        /// Verify and store only; do not activate.
        #[arg(long)]
        verify_only: bool,
        /// Give up after this many seconds (at most 86400).
        #[arg(long, default_value_t = 60.0, value_parser = positive(86_400.0))]
        timeout: f64,
        /// Wait this many ms for each answer before resending (3 resends), default 50 (the
        /// protocol's value; more on an emulated or loaded machine).
        #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u64).range(1..=60_000))]
        ack_timeout_ms: u64,
    },
    /// Train a model from demonstrations (CSV columns class, demo, optionally t, x0.., v0..).
    #[command(after_help = "Example:\n  asvm fit demos.csv -o model.asvm --sigma 0.8 -C 10")]
    Fit {
        /// The demonstrations.
        data: PathBuf,
        /// The model file to write.
        #[arg(short, long)]
        output: PathBuf,
        /// RBF kernel width σ (data units) [default: from the data: half the distance between the
        /// two closest attractors, within the demonstrations' reach and their spacing; printed,
        /// and recorded in the fit report (docs/cli.md)].
        #[arg(long, allow_hyphen_values = true, value_parser = ranged(SIGMA_RANGE.0, SIGMA_RANGE.1, false))]
        sigma: Option<f64>,
        /// Upper bound C of the Lyapunov multipliers β.
        #[arg(short = 'C', long = "C", visible_alias = "c", default_value_t = 10.0, allow_hyphen_values = true, value_parser = positive(PARAM_MAX))]
        c: f64,
        /// Deflection floor ε [default: 5% of the median demonstrated speed].
        #[arg(long, allow_hyphen_values = true, value_parser = ranged(0.0, PARAM_MAX, false))]
        epsilon: Option<f64>,
        /// Radius around each attractor within which ε fades to 0 [default: 10% of the median
        /// distance of the samples to their attractor].
        #[arg(long, allow_hyphen_values = true, value_parser = positive(PARAM_MAX))]
        fade_radius: Option<f64>,
        /// Attractor of a class, LABEL=x,y,... [default: mean of its demos' last points].
        #[arg(long = "attractor", value_name = "LABEL=x,y,...")]
        attractors: Vec<String>,
        /// Base dynamics per class.
        #[arg(long, default_value = "lpv", value_name = "BASE_DS", value_parser = BaseDsParser)]
        base_ds: BaseDsChoice,
        /// QP method.
        #[arg(long, default_value = "auto", value_parser = choice::<SolverArg>())]
        solver: SolverArg,
        /// Scalar type of the model file (the target uses f32).
        #[arg(long, default_value = "f32", value_parser = choice::<ScalarArg>())]
        scalar: ScalarArg,
        /// Fail (exit 3, nothing written) if an attractor is not a strict maximum of its h or not
        /// inside its own region, or the model is not certified.
        #[arg(long)]
        strict: bool,
        /// Skip the certification search (spurious attractors, flows that miss their attractor).
        #[arg(long)]
        no_certify: bool,
        /// The box the certification searches, LO:HI with comma-separated corners, e.g.
        /// -1,-1:1,1 [default: the data's bounding box, half-widths × 1.5].
        #[arg(long, value_name = "LO:HI", allow_hyphen_values = true)]
        workspace: Option<String>,
        /// Most certification rounds (remedies and re-solve).
        #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u64).range(0..=100))]
        certify_rounds: u64,
        /// δ·σ² of the Hessian constraint H(x*) ≼ −δI (0: H ≼ 0 only).
        #[arg(long, default_value_t = asvm_train::fit::DEFAULT_HESSIAN_MARGIN, allow_hyphen_values = true, value_parser = ranged(0.0, 1e3, false))]
        hessian_margin: f64,
        /// Where to write the fit report (JSON) [default: MODEL.report.json].
        #[arg(long)]
        report: Option<PathBuf>,
        /// A column of the CSV to skip (repeatable); any other column that is not class, demo,
        /// t, x0.. or v0.. is an error.
        #[arg(long = "ignore-column", value_name = "NAME")]
        ignore_columns: Vec<String>,
    },
    /// Print everything in a model file.
    #[command(after_help = "Example:\n  asvm inspect model.asvm")]
    Inspect {
        /// The model file.
        model: PathBuf,
        /// JSON (for other tools to recompute h).
        #[arg(long)]
        json: bool,
    },
    /// Evaluate a model at points (CSV, N coordinates per row, header optional).
    #[command(
        after_help = "Example:\n  printf 'x0,x1\\n0.5,0.5\\n-0.2,0.9\\n' > points.csv\n  asvm eval model.asvm points.csv"
    )]
    Eval {
        /// The model file.
        model: PathBuf,
        /// The points.
        points: PathBuf,
    },
    /// Write a regular grid of points over a model's workspace: the points CSV that `eval` and
    /// `simulate` read (header x0,..,x{N-1}, one point per row; n^N rows).
    #[command(
        after_help = "Example:\n  asvm grid model.asvm -n 41 -o starts.csv\n  asvm simulate model.asvm starts.csv"
    )]
    Grid {
        /// The model file.
        model: PathBuf,
        /// Points per axis (at least 2).
        #[arg(short = 'n', long, default_value_t = 21)]
        points: usize,
        /// The box LO:HI (each corner comma-separated, e.g. -1,-1:1,1) [default: the model's
        /// attractors and support vectors, grown by 50 % per side].
        #[arg(long, allow_hyphen_values = true)]
        workspace: Option<String>,
        /// Output CSV [default: standard output].
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Write a built-in demonstration set: curved or straight demonstrations of 4 attractors in
    /// 2-D or 3 in 3-D, or recorded (tablet-like handwriting: 4 shapes in m, 1000 samples per
    /// demonstration at 200 Hz, quantised to 0.01 mm, at rest on the attractors;
    /// docs/data-format.md).
    #[command(after_help = "Example:\n  asvm example curved-2d -o demos.csv")]
    Example {
        /// Which set.
        #[arg(value_parser = choice::<ExampleName>())]
        name: ExampleName,
        /// Output CSV [default: standard output].
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Demonstrations per class [default: 5; recorded: 7].
        #[arg(long)]
        demos: Option<usize>,
        /// Samples per demonstration [default: 100; recorded: 1000].
        #[arg(long)]
        samples: Option<usize>,
        /// Noise (relative standard deviation, at most 10) [default: 0]; for recorded, the scale
        /// of the per-demonstration variation, at most 3 [default: 1].
        #[arg(long, allow_hyphen_values = true, value_parser = ranged(0.0, 10.0, false))]
        noise: Option<f64>,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// recorded only: keep this many points in all, evenly spaced samples of every
        /// demonstration, its first and last always kept (e.g. 1372 = 49 per demonstration).
        #[arg(long)]
        points: Option<usize>,
    },
    /// Simulate the 10-DOF robot reaching for a grasp point at 1 kHz (lock step, faster than real
    /// time): writes DIR/summary.json, DIR/trajectory.csv and DIR/path.png.
    #[command(after_help = "Example:\n  asvm robot --scenario moved -o run")]
    Robot {
        /// A 3-D model file [default: the built-in pitcher model, trained once and cached].
        model: Option<PathBuf>,
        /// What the pitcher does.
        #[arg(long, value_parser = choice::<ScenarioName>())]
        scenario: ScenarioName,
        /// Seed of the random start.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// random, or 10 comma-separated joint values (base x, y, yaw, a1..a7).
        #[arg(long, default_value = "random", allow_hyphen_values = true)]
        start: String,
        /// Output folder.
        #[arg(short, long)]
        output: PathBuf,
        /// The figure's file format.
        #[arg(long, default_value = "png", value_parser = choice::<Format>())]
        format: Format,
    },
    /// Integrate the modulated flow (RK4, fixed step, the asvm-core evaluator of the model file's
    /// scalar type) from each start (CSV, N coordinates per row, header optional). Prints CSV
    /// `start,winner,converged,steps,x0..` (final position). converged: within 1e-3 × the model's
    /// scale (the largest distance between two attractors, at least σ) of the final winner's
    /// attractor; integration stops early within 1e-5 × scale.
    #[command(
        after_help = "Example:\n  printf '1.5,1.5\\n-1.5,0.5\\n' > starts.csv\n  asvm simulate model.asvm starts.csv --steps 1000 --trajectories paths.csv"
    )]
    Simulate {
        /// The model file.
        model: PathBuf,
        /// The starts.
        starts: PathBuf,
        /// Time step.
        #[arg(long, default_value_t = 0.01, allow_hyphen_values = true, value_parser = positive(f64::MAX))]
        dt: f64,
        /// Most steps (at most 10,000,000).
        #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
        steps: u64,
        /// Write every step of every trajectory here (CSV start,step,t,x0..).
        #[arg(long)]
        trajectories: Option<PathBuf>,
    },
    /// Cross-validate σ (and C) with folds split by demonstration: e_m per class, train and
    /// test (paper Fig. 6b); also fit each σ on all the data and score its flow (grid
    /// convergence, r_ROA). Writes OUT.csv, OUT_folds.csv, OUT_flow.csv, OUT.png and prints the
    /// best σ: the least mean test e_m among those whose flow passes.
    #[command(after_help = "Example:\n  asvm gridsearch demos.csv --sigma 0.3:1.2:4 -o gs.csv")]
    Gridsearch {
        /// The demonstrations.
        data: PathBuf,
        /// Kernel widths: LO:HI:N or a list a,b,c [default: 7 values from ½ to 2 times the σ of
        /// the data (as `asvm fit` takes it), printed].
        #[arg(long)]
        sigma: Option<String>,
        /// Upper bounds C: LO:HI:N or a list.
        #[arg(short = 'C', long = "C", visible_alias = "c", default_value = "10")]
        c: String,
        /// Folds (2 to 100, at most the most demonstrations of a class: more is an error).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(2..=100))]
        folds: u64,
        /// Fits run at once (threads) [default: one per core]; the results do not depend on it.
        #[arg(short, long, value_parser = clap::value_parser!(u64).range(1..=1024))]
        jobs: Option<u64>,
        /// Output stem.
        #[arg(short, long, default_value = "gridsearch.csv")]
        output: PathBuf,
        /// Select by e_m alone: do not also fit each σ on all the data and score its flow (grid
        /// convergence ≥ 99% and r_ROA > 0.5 per class, support vectors < 10%).
        #[arg(long)]
        no_flow: bool,
        /// Score the flow of the uncertified fit of each σ (no certification search).
        #[arg(long)]
        no_certify: bool,
        /// The figure's file format.
        #[arg(long, default_value = "png", value_parser = choice::<Format>())]
        format: Format,
    },
    /// Analyse a model: DIR/report.json (SVs, e_m, r_ROA, spurious attractors, Hessian at x*,
    /// fit checks of MODEL.report.json) and figures.
    #[command(after_help = "Example:\n  asvm report model.asvm demos.csv -o report")]
    Report {
        /// The model file.
        model: PathBuf,
        /// Its training demonstrations.
        data: PathBuf,
        /// Held-out demonstrations for test e_m.
        #[arg(long)]
        test: Option<PathBuf>,
        /// Output folder.
        #[arg(short, long)]
        output: PathBuf,
        /// The figures' file format.
        #[arg(long, default_value = "png", value_parser = choice::<Format>())]
        format: Format,
    },
    /// Built-in data end to end: examples, σ grid search, fit at the best σ, report.
    #[command(after_help = "Example:\n  asvm demo -o out/demo")]
    Demo {
        /// Output folder.
        #[arg(short, long, default_value = "out/demo")]
        output: PathBuf,
        /// The figures' file format.
        #[arg(long, default_value = "png", value_parser = choice::<Format>())]
        format: Format,
    },
}

impl Cmd {
    /// The files the command reads that its command line names: an I/O error on one of them is
    /// bad input (exit 2), on any other file a runtime failure (exit 1).
    fn inputs(&self) -> Vec<PathBuf> {
        let mut v: Vec<&PathBuf> = match self {
            Cmd::Keygen { .. } | Cmd::RobotModel { .. } | Cmd::Example { .. } | Cmd::Demo { .. } => vec![],
            Cmd::Sign { model, key, .. } | Cmd::Verify { model, key } => vec![model, key],
            Cmd::Flash { model, key, .. } => [Some(model), key.as_ref()].into_iter().flatten().collect(),
            Cmd::Fit { data, .. } | Cmd::Gridsearch { data, .. } => vec![data],
            Cmd::Inspect { model, .. } => vec![model],
            Cmd::Eval { model, points } => vec![model, points],
            Cmd::Grid { model, .. } => vec![model],
            Cmd::Robot { model, .. } => model.iter().collect(),
            Cmd::Simulate { model, starts, .. } => vec![model, starts],
            Cmd::Report { model, data, test, .. } => {
                [Some(model), Some(data), test.as_ref()].into_iter().flatten().collect()
            }
        };
        v.dedup();
        v.into_iter().cloned().collect()
    }
}

/// A clap value parser for a finite f64 in `lo..=hi` (`lo` excluded when `open`).
fn ranged(lo: f64, hi: f64, open: bool) -> impl Fn(&str) -> std::result::Result<f64, String> + Clone {
    move |s: &str| {
        let v: f64 = s.trim().parse().map_err(|_| format!("'{s}' is not a number"))?;
        let ok = v.is_finite() && (if open { v > lo } else { v >= lo }) && v <= hi;
        if ok {
            Ok(v)
        } else {
            Err(format!("{s} is out of range: allowed {}{lo:?} ..= {hi:?}", if open { "> " } else { "" }))
        }
    }
}

fn positive(hi: f64) -> impl Fn(&str) -> std::result::Result<f64, String> + Clone {
    ranged(0.0, hi, true)
}

fn parse_attractor(s: &str) -> Result<(String, Vec<f64>)> {
    let bad = || TrainError::Parameter(format!("--attractor '{s}': expected LABEL=x,y,... with numbers"));
    let (label, coords) = s.split_once('=').ok_or_else(bad)?;
    let v: Vec<f64> =
        coords.split(',').map(|c| c.trim().parse::<f64>()).collect::<std::result::Result<_, _>>().map_err(|_| bad())?;
    if label.is_empty() || v.iter().any(|x| !x.is_finite()) {
        return Err(bad());
    }
    Ok((label.to_string(), v))
}

/// A number of a model file in the shortest digits that read back to it in the file's own
/// scalar type: an f32 model's numbers (widened to f64, exactly, when read) as f32 (`0.35410905`,
/// not `0.3541090488433838`).
fn stored(v: f64, scalar: ScalarKind) -> String {
    match scalar {
        ScalarKind::F32 => format!("{}", v as f32),
        ScalarKind::F64 => format!("{v}"),
    }
}

/// A value of `asvm inspect`'s JSON as text: its numbers by [`stored`], arrays as `[a, b]`.
fn stored_json(v: &serde_json::Value, scalar: ScalarKind) -> String {
    match v {
        serde_json::Value::Number(x) if x.is_f64() => stored(x.as_f64().unwrap_or(f64::NAN), scalar),
        serde_json::Value::Array(a) => {
            format!("[{}]", a.iter().map(|x| stored_json(x, scalar)).collect::<Vec<_>>().join(", "))
        }
        other => other.to_string(),
    }
}

/// `asvm eval`'s CSV (`h0..,winner,g0..,v0..`, from `asvm_train::model_io::eval_points`, which
/// prints every number as an f64 in exponent form and the winner as its index) with every
/// number by [`stored`] and the winner as its label (`labels`, in the model's order).
fn eval_text(csv: &str, scalar: ScalarKind, labels: &[String]) -> String {
    let mut lines = csv.lines();
    let mut s = String::new();
    let Some(header) = lines.next() else { return s };
    let winner = header.split(',').position(|f| f == "winner");
    s += header;
    s.push('\n');
    for line in lines {
        let fields: Vec<String> = line
            .split(',')
            .enumerate()
            .map(|(i, f)| match (Some(i) == winner, f.parse::<usize>(), f.parse::<f64>()) {
                (true, Ok(m), _) if m < labels.len() => asvm_train::analysis::cli::csv_field(&labels[m]),
                (false, _, Ok(v)) => stored(v, scalar),
                _ => f.to_string(),
            })
            .collect();
        s += &fields.join(",");
        s.push('\n');
    }
    s
}

fn fit_cmd(cmd: Cmd) -> Result<()> {
    let Cmd::Fit {
        data,
        output,
        sigma,
        c,
        epsilon,
        fade_radius,
        attractors,
        base_ds,
        solver,
        scalar,
        strict,
        no_certify,
        workspace,
        certify_rounds,
        hessian_margin,
        report,
        ignore_columns,
    } = cmd
    else {
        unreachable!()
    };
    let scalar = scalar.kind();
    let attractors: Vec<(String, Vec<f64>)> = attractors.iter().map(|a| parse_attractor(a)).collect::<Result<_>>()?;
    for (i, (label, _)) in attractors.iter().enumerate() {
        if attractors[..i].iter().any(|(l, _)| l == label) {
            return Err(TrainError::Parameter(format!("--attractor: class '{label}' is given twice")));
        }
    }
    let mut o = TrainOptions { c, epsilon, fade_radius, attractors, base_ds, strict, ..TrainOptions::default() };
    o.fit.solver = solver.kind();
    o.fit.hessian_margin = Some(hessian_margin);
    o.certify.enabled = !no_certify;
    o.certify.scalar = scalar;
    o.certify.max_rounds = certify_rounds as usize;
    if let Some(w) = &workspace {
        o.certify.workspace = Some(asvm_train::certify::parse_workspace(w)?);
    }
    o.validate()?;
    let report_path = report.unwrap_or_else(|| {
        let mut p = output.clone().into_os_string();
        p.push(".report.json");
        p.into()
    });
    let mut outs = Outputs::new();
    outs.input(&data).output(&output, "--output").output(&report_path, "--report");
    outs.check()?;
    let ds = Dataset::load_with(&data, &ReadOptions { ignore: ignore_columns })?;
    // σ from the data when not given (asvm_train::scale): o.sigma stays SIGMA_FROM_DATA, so that
    // train() takes the same σ and the fit report says it came from the data. A given σ far from
    // it is a warning.
    match sigma {
        Some(s) => {
            o.sigma = s;
            let choice = asvm_train::scale::default_sigma(&ds, &o.attractors, &data).ok();
            if let Some(w) = choice.as_ref().and_then(|c| asvm_train::scale::units_warning(s, c)) {
                note!("asvm: warning: {w}");
            }
        }
        None => {
            let choice = asvm_train::scale::default_sigma(&ds, &o.attractors, &data)?;
            asvm_train::progress::info(&format!("asvm: sigma = {}", choice.explain()));
        }
    }
    let progress = asvm_train::progress::FitProgress::new(ds.classes.len());
    let result = train(&ds, &data, &o, &|label: &str, msg: String| progress.report(label, msg));
    progress.finish();
    let (model, warnings) = result?;
    let bytes = model.to_bytes(scalar)?;
    let rj = model.fit_report(&warnings, &bytes);
    let report_text = serde_json::to_string_pretty(&rj).expect("report serialises");
    outs.put(&output, &bytes)?;
    outs.put(&report_path, report_text.as_bytes())?;
    outs.commit()?;
    outln!(
        "model: {} classes, N = {}, σ = {}, C = {}, ε = {:.4}, fade radius = {:.4}",
        model.classes.len(),
        model.dim,
        model.sigma,
        model.c,
        model.epsilon,
        model.fade_radius
    );
    if let Some(p) = &model.preprocessing {
        outln!("pre-processing: {}", p.summary());
    }
    outln!(
        "{:>8} {:>6} {:>6} {:>6} {:>5} {:>8} {:>11} {:>10} {:>10} {:>10} {:>8}",
        "class",
        "points",
        "α-SVs",
        "β-SVs",
        "β=C",
        "time s",
        "min margin",
        "Lyap viol",
        "|∇h(x*)|",
        "max eig H",
        "base DS"
    );
    for c in &model.classes {
        outln!(
            "{:>8} {:>6} {:>6} {:>6} {:>5} {:>8.2} {:>11.3e} {:>10} {:>10.2e} {:>10.3e} {:>8}",
            c.label,
            c.points,
            c.stats.alpha_svs,
            c.stats.beta_svs,
            c.stats.beta_at_c,
            c.stats.seconds,
            c.checks.worst_margin,
            c.checks.lyapunov_violations,
            c.checks.grad_at_attractor,
            c.checks.hessian_eigenvalues.last().copied().unwrap_or(f64::NAN),
            format!("{:?}:{}", c.base.kind, c.base.components.len()).to_lowercase(),
        );
    }
    // The KKT certificate of each class's QP solution (asvm_train::kkt), one line per class.
    for c in &model.classes {
        let k = &c.checks.kkt;
        let tol = asvm_train::kkt::KKT_CERT_TOL;
        outln!(
            "{:>8} KKT residual {:.1e}, duality gap {:.1e} ({} {tol:.0e}){}",
            c.label,
            k.residual_relative,
            k.gap_relative,
            if k.certified { "certified ≤" } else { "NOT certified: above" },
            if !k.certified && k.gap_floor_relative > tol {
                format!(
                    "; f64 cannot resolve a gap below {:.1e} here ({} Lyapunov constraints near their margin, each \
                     weighed by C = {}): a lower --C",
                    k.gap_floor_relative, k.near_active, model.c
                )
            } else {
                String::new()
            }
        );
    }
    if let Some(cert) = &model.certificate {
        outln!(
            "certificate: {} starts ({} per axis{}) over {:?} ..= {:?}, {} round(s), {:.1} s",
            cert.starts,
            cert.per_axis,
            if cert.halton > 0 { format!(" + {} Halton", cert.halton) } else { String::new() },
            cert.workspace.lo,
            cert.workspace.hi,
            cert.rounds,
            cert.seconds
        );
        outln!(
            "{:>8} {:>13} {:>9} {:>9} {:>8} {:>7} {:>13} {:>9}",
            "class",
            "converged",
            "critical",
            "virtual",
            "r_ROA",
            "max eig",
            "∇h≠0 cells",
            "certified"
        );
        for c in &cert.classes {
            outln!(
                "{:>8} {:>13} {:>9} {:>9} {:>8.2} {:>7.3} {:>13} {:>9}",
                c.label,
                format!("{}/{}", c.converged, c.starts),
                c.critical_points,
                c.virtual_constraints,
                c.r_roa,
                c.hessian_eigenvalues.last().copied().unwrap_or(f64::NAN),
                format!("{}/{}", c.cells_proven, cert.cells),
                if c.certified { "yes" } else { "no" }
            );
        }
    }
    for w in &warnings {
        note!("asvm: warning: class '{}': {}", w.class, w.msg);
    }
    outln!("wrote {} ({} bytes) and {}", output.display(), bytes.len(), report_path.display());
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        cmd @ Cmd::Fit { .. } => fit_cmd(cmd),
        Cmd::Keygen { output } => {
            let public = asvm_train::sign::keygen(&output)?;
            outln!("wrote {} (secret, mode 0600) and {}", output.display(), public.display());
            Ok(())
        }
        Cmd::RobotModel { output } => {
            let mut outs = Outputs::new();
            outs.output(&output, "--output");
            outs.check()?;
            let (bytes, cached) = asvm_train::robot::pitcher_model(&asvm_train::robot::PitcherParams::default())?;
            outs.input(&cached);
            outs.check()?;
            outs.put(&output, &bytes)?;
            outs.commit()?;
            outln!("wrote {} ({} bytes; cached as {})", output.display(), bytes.len(), cached.display());
            Ok(())
        }
        Cmd::Flash { model, bus, key, verify_only, timeout, ack_timeout_ms } => {
            let line = asvm_train::flash::flash_cmd(
                &model,
                &bus,
                key.as_deref(),
                verify_only,
                std::time::Duration::from_secs_f64(timeout),
                std::time::Duration::from_millis(ack_timeout_ms),
            )?;
            outln!("{line}");
            Ok(())
        }
        Cmd::Sign { model, key, output } => {
            let n = asvm_train::sign::sign_file(&model, &key, &output)?;
            outln!("wrote {} ({n} bytes, signed)", output.display());
            Ok(())
        }
        Cmd::Verify { model, key } => {
            outln!("{}", asvm_train::sign::verify_file(&model, &key)?);
            Ok(())
        }
        Cmd::Inspect { model, json } => {
            let ModelFile { bytes, header: h, signature } = read_model_file(&model)?;
            let mut m = inspect_model(&bytes, &h, &model)?;
            // A signed image: said, with its signature, not verified (that is `asvm verify`).
            let signature = signature.map(|s| asvm_train::sign::hex(&s));
            m.signed = signature.is_some().then_some(true);
            m.signature.clone_from(&signature);
            let v = serde_json::to_value(&m).expect("the model serialises");
            let kind = ScalarKind::from_byte(h.scalar).unwrap_or(ScalarKind::F64);
            let n = |v: &serde_json::Value| stored_json(v, kind);
            if json {
                outln!("{}", serde_json::to_string_pretty(&v).expect("serialises"));
            } else {
                let mut s = format!(
                    "{}: format v{}, {}, N = {}, {} classes, ε = {}, fade radius = {}\n",
                    model.display(),
                    v["format_version"],
                    v["scalar"].as_str().unwrap_or(""),
                    v["dim"],
                    h.classes,
                    n(&v["epsilon"]),
                    n(&v["fade_radius"])
                );
                if let Some(sig) = &signature {
                    s += &format!("signed (not verified; asvm verify checks it): Ed25519 signature {sig}\n");
                }
                for c in v["classes"].as_array().into_iter().flatten() {
                    s += &format!(
                        "class {}: attractor {}, λ = {}, b = {}, {} α-SVs, {} β-SVs, γ = {}, base DS {} with {} component(s)\n",
                        c["label"],
                        n(&c["attractor"]),
                        n(&c["kernel_precision"]),
                        n(&c["bias"]),
                        c["alpha"].as_array().map_or(0, |a| a.len()),
                        c["beta"].as_array().map_or(0, |a| a.len()),
                        n(&c["gamma"]),
                        c["base_ds"]["kind"],
                        c["base_ds"]["components"].as_array().map_or(0, |a| a.len()),
                    );
                }
                asvm_train::stdio::out(&s);
            }
            Ok(())
        }
        Cmd::Eval { model, points } => {
            let (bytes, h) = read_model(&model)?;
            let pts = read_points(&points, Some(h.dim as usize))?;
            let csv = eval_points(&bytes, &h, &model, &pts)?;
            let info = inspect(&bytes, &h, &model)?;
            let labels: Vec<String> = info["classes"]
                .as_array()
                .into_iter()
                .flatten()
                .map(|c| c["label"].as_str().unwrap_or("").to_string())
                .collect();
            let kind = ScalarKind::from_byte(h.scalar).unwrap_or(ScalarKind::F64);
            asvm_train::stdio::out(&eval_text(&csv, kind, &labels));
            Ok(())
        }
        Cmd::Robot { model, scenario, seed, start, output, format } => {
            asvm_train::robot::robot_cmd(model.as_deref(), scenario.0, seed, &start, &output, format)
        }
        Cmd::Simulate { model, starts, dt, steps, trajectories } => {
            let steps = usize::try_from(steps).map_err(|_| TrainError::Parameter("--steps: too large".into()))?;
            let s = asvm_train::analysis::cli::simulate_cmd(&model, &starts, dt, steps, trajectories.as_deref())?;
            asvm_train::stdio::out(&s);
            Ok(())
        }
        Cmd::Gridsearch { data, sigma, c, folds, jobs, output, no_flow, no_certify, format } => {
            let folds = usize::try_from(folds).map_err(|_| TrainError::Parameter("--folds: too large".into()))?;
            let jobs = jobs.map_or(0, |j| j as usize);
            let s = asvm_train::analysis::cli::gridsearch_cmd(
                &data,
                sigma.as_deref(),
                &c,
                folds,
                &output,
                !no_flow,
                !no_certify,
                format,
                jobs,
            )?;
            asvm_train::stdio::out(&s);
            Ok(())
        }
        Cmd::Report { model, data, test, output, format } => {
            asvm_train::stdio::out(&asvm_train::analysis::cli::report_cmd(
                &model,
                &data,
                test.as_deref(),
                &output,
                format,
            )?);
            Ok(())
        }
        Cmd::Demo { output, format } => {
            asvm_train::stdio::out(&asvm_train::analysis::cli::demo_cmd(&output, format)?);
            Ok(())
        }
        Cmd::Grid { model, points, workspace, output } => {
            let mut outs = Outputs::new();
            outs.input(&model);
            if let Some(p) = &output {
                outs.output(p, "--output");
            }
            outs.check()?;
            let csv = asvm_train::analysis::grid::grid_cmd(&model, points, workspace.as_deref())?;
            match output {
                Some(p) => {
                    outs.put(&p, csv.as_bytes())?;
                    outs.commit()?;
                    note!("wrote {} ({} points)", p.display(), csv.lines().count() - 1);
                }
                None => asvm_train::stdio::out(&csv),
            }
            Ok(())
        }
        Cmd::Example { name, output, demos, samples, noise, seed, points } => {
            let mut outs = Outputs::new();
            if let Some(p) = &output {
                outs.output(p, "--output");
                outs.check()?;
            }
            let ds = generate_named(name.0, &NamedOptions { demos, samples, noise, seed, points })?;
            match output {
                Some(p) => {
                    outs.put(&p, ds.to_csv().as_bytes())?;
                    outs.commit()?;
                    note!("wrote {} ({} points, {} classes)", p.display(), ds.len(), ds.classes.len());
                }
                None => asvm_train::stdio::out(&ds.to_csv()),
            }
            Ok(())
        }
    }
}

/// The stack of the thread the commands run on: room for the largest model (N = 6, f64,
/// decoded by value) many times over; only the pages used are ever touched.
const STACK_BYTES: usize = 256 << 20;

/// Parses the command line; a usage error is one line (`asvm: error: …`, clap's message with its
/// lines joined) and exit 2 ([`EXIT_USAGE`]), help and version go to stdout with exit 0.
fn parse_cli() -> Cli {
    use clap::error::ErrorKind;
    match Cli::try_parse() {
        Ok(c) => c,
        Err(e) if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) => {
            asvm_train::stdio::out(&e.to_string());
            std::process::exit(0)
        }
        Err(e) if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            note!("{e}");
            std::process::exit(EXIT_USAGE.into())
        }
        Err(e) => {
            let text = e.to_string();
            let parts: Vec<&str> = text
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with("Usage:") && !l.starts_with("For more information"))
                .collect();
            let line = parts.join(" ");
            note!("asvm: error: {} (see --help)", line.strip_prefix("error: ").unwrap_or(&line));
            std::process::exit(EXIT_USAGE.into())
        }
    }
}

fn main() -> ExitCode {
    let cli = parse_cli();
    asvm_train::progress::set_quiet(cli.quiet);
    let inputs = cli.cmd.inputs();
    let _ = rayon::ThreadPoolBuilder::new().stack_size(64 << 20).build_global();
    let worker = std::thread::Builder::new().name("asvm".into()).stack_size(STACK_BYTES).spawn(move || run(cli));
    let result = match worker {
        Ok(h) => h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)),
        Err(e) => Err(TrainError::Thread { what: "cannot start the worker thread".into(), source: Box::new(e) }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            note!("asvm: error: {e}");
            ExitCode::from(exit_status(&e, &inputs))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_is_well_formed() {
        Cli::command().debug_assert();
    }

    /// An error of every variant of [`TrainError`] (in its declaration order) with the exit status
    /// it must have; an I/O error twice, on an input and on another file.
    fn samples() -> Vec<(TrainError, u8)> {
        let io = |p: &str| TrainError::io(p, std::io::Error::other("x"));
        let s = || "x".to_string();
        vec![
            (io("in.csv"), EXIT_USAGE),
            (io("out.asvm"), EXIT_FAILURE),
            (TrainError::Data { path: "in.csv".into(), line: 1, msg: s() }, EXIT_USAGE),
            (TrainError::Csv { path: "in.csv".into(), line: 1, source: std::io::Error::other("x").into() }, EXIT_USAGE),
            (TrainError::Dataset { path: "in.csv".into(), msg: s() }, EXIT_USAGE),
            (TrainError::model_file("in.asvm", asvm_core::FormatError::BadMagic), EXIT_USAGE),
            (TrainError::Key { path: "key".into(), what: s(), source: ed25519_compact::Error::ParseError }, EXIT_USAGE),
            (TrainError::Eval { point: vec![f64::NAN], source: asvm_core::EvalError::NonFiniteInput }, EXIT_USAGE),
            (TrainError::Parameter(s()), EXIT_USAGE),
            (TrainError::Solver { class: s(), status: s(), iterations: 1, detail: s() }, EXIT_FAILURE),
            (
                TrainError::SolverSetup { class: s(), source: clarabel::solver::SolverError::BadInputData("x") },
                EXIT_FAILURE,
            ),
            (TrainError::Can { bus: s(), source: std::io::Error::other("x") }, EXIT_USAGE),
            (TrainError::Device { device: s(), msg: s() }, EXIT_FAILURE),
            (TrainError::BaseDs { class: s(), source: asvm_train::base_ds::BaseDsError::Empty }, EXIT_FAILURE),
            (TrainError::Covariance { class: s(), component: 0 }, EXIT_FAILURE),
            (
                TrainError::Capacity {
                    class: None,
                    source: asvm_core::CapacityError { what: asvm_core::Capacity::Classes, needed: 9, capacity: 8 },
                    hint: None,
                },
                EXIT_FAILURE,
            ),
            (TrainError::Plot { path: "flow.png".into(), source: Box::new(std::io::Error::other("x")) }, EXIT_FAILURE),
            (TrainError::Encode { source: asvm_core::FormatError::BufferTooSmall { needed: 1 } }, EXIT_FAILURE),
            (TrainError::Array { array: s(), row: 0, msg: s() }, EXIT_USAGE),
            (
                TrainError::Unstorable { class: s(), scalar: s(), what: s(), error: 1.0, scale: 1.0, fraction: 1.0 },
                EXIT_FAILURE,
            ),
            (TrainError::Thread { what: s(), source: Box::new(std::io::Error::other("x")) }, EXIT_FAILURE),
            (TrainError::Cancelled, EXIT_FAILURE),
            (TrainError::NotCertified(s()), EXIT_QUALITY),
            (TrainError::QualityFailed(s()), EXIT_QUALITY),
            (TrainError::Check { class: s(), msg: s() }, EXIT_QUALITY),
        ]
    }

    /// `TrainError` is `#[non_exhaustive]`, so [`classify`] needs a wildcard arm and the compiler
    /// cannot force a decision for a new variant: this test does, reading the variants from
    /// error.rs.
    #[test]
    fn every_error_variant_has_an_exit_status() {
        let src = include_str!("error.rs");
        let body = &src[src.find("pub enum TrainError {").expect("the enum")..];
        let body = &body[..body.find("\n}").expect("its end")];
        let first_word = |l: &str| l.split(|c: char| !c.is_ascii_alphanumeric()).next().unwrap_or("").to_string();
        let declared: Vec<String> = body
            .lines()
            .skip(1)
            .filter_map(|l| l.strip_prefix("    "))
            .filter(|l| l.starts_with(|c: char| c.is_ascii_uppercase()))
            .map(first_word)
            .collect();
        let mut sampled: Vec<String> = samples().iter().map(|(e, _)| first_word(&format!("{e:?}"))).collect();
        sampled.dedup();
        assert!(declared.len() >= 13, "{declared:?}");
        assert_eq!(sampled, declared, "a new TrainError variant needs an exit status in classify() and a sample here");
        let inputs = [PathBuf::from("in.csv")];
        for (e, want) in samples() {
            assert_eq!(classify(&e, &inputs), Some(want), "{e:?}");
            assert_eq!(exit_status(&e, &inputs), want, "{e:?}");
        }
    }

    fn names<E: ValueEnum>() -> Vec<String> {
        E::value_variants().iter().filter_map(|v| v.to_possible_value()).map(|p| p.get_name().to_string()).collect()
    }

    /// The enumerations take exactly the spellings the library (and the Python package) parse.
    #[test]
    fn enumerations_take_the_library_spellings() {
        assert_eq!(names::<SolverArg>(), ["smo", "working-set", "full", "auto"]);
        for v in SolverArg::value_variants() {
            let name = v.to_possible_value().unwrap().get_name().to_string();
            assert_eq!(SolverKind::parse(&name).unwrap(), v.kind(), "{name}");
        }
        assert_eq!(names::<ScalarArg>(), ["f32", "f64"]);
        for v in ScalarArg::value_variants() {
            let name = v.to_possible_value().unwrap().get_name().to_string();
            assert_eq!(asvm_train::model_io::parse_scalar(&name).unwrap(), v.kind(), "{name}");
        }
        assert!(SolverKind::parse("Smo").is_err() && asvm_train::model_io::parse_scalar("F32").is_err());
        assert_eq!(names::<ExampleName>(), example_names());
        assert_eq!(names::<ExampleName>().last().map(String::as_str), Some(asvm_train::examples::RECORDED));
        for n in names::<ScenarioName>() {
            assert!(firmware_sim::plant::Scenario::parse(&n).is_some(), "{n}");
        }
        assert_eq!(names::<ScenarioName>(), ["static", "moved", "rotated", "falling", "pushed"]);
    }

    #[test]
    fn base_ds_takes_what_the_library_parses() {
        let parse = |s: &str| Cli::try_parse_from(["asvm", "fit", "d.csv", "-o", "m.asvm", "--base-ds", s]);
        for (s, want) in
            [("linear", BaseDsChoice::Linear), ("lpv", BaseDsChoice::Lpv(None)), ("lpv:3", BaseDsChoice::Lpv(Some(3)))]
        {
            match parse(s).map(|c| c.cmd) {
                Ok(Cmd::Fit { base_ds, .. }) => assert_eq!(base_ds, want, "{s}"),
                _ => panic!("{s} refused"),
            }
        }
        for s in ["lpv:0", "lpv:99", "LPV", "lpv:"] {
            let e = parse(s).err().unwrap_or_else(|| panic!("{s} taken")).to_string();
            assert!(e.contains(&format!("--base-ds '{s}'")), "{e}");
        }
    }

    #[test]
    fn stored_values_print_in_their_own_type() {
        let x = 0.354_109_05_f32;
        assert_eq!(stored(f64::from(x), ScalarKind::F32), "0.35410905");
        assert_eq!(stored(f64::from(x), ScalarKind::F64), "0.3541090488433838");
        let csv = format!("h0,h1,winner,g0\n{:e},{:e},1,{:e}\n", f64::from(x), -2.5, f64::from(-x));
        let labels = ["a".to_string(), "b,c".to_string()];
        assert_eq!(eval_text(&csv, ScalarKind::F32, &labels), "h0,h1,winner,g0\n0.35410905,-2.5,\"b,c\",-0.35410905\n");
    }
}
