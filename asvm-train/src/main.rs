//! `asvm`: train, inspect and evaluate A-SVM models from the command line.
//!
//! Errors are one line on stderr (`asvm: error: FILE:LINE: cause`) with exit code 2; nothing is
//! written on failure (`asvm_train::outputs`). Numeric options are range-checked while the
//! command line is parsed. A closed standard output ends the program with status 141
//! (`asvm_train::stdio`). The commands run on a thread with a large stack of its own, so a model
//! of the largest capacity (N = 6, f64) decodes whatever the shell's stack limit.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Mutex;

use asvm_train::analysis::cli::read_points;
use asvm_train::data::Dataset;
use asvm_train::data::ReadOptions;
use asvm_train::error::{Result, TrainError};
use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::fit::SolverKind;
use asvm_train::model_io::{eval_points, inspect, parse_scalar, read_model};
use asvm_train::outputs::Outputs;
use asvm_train::train::{train, BaseDsChoice, TrainOptions, PARAM_MAX, SIGMA_RANGE};
use asvm_train::{note, outln};
use clap::{Parser, Subcommand};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

#[derive(Parser)]
#[command(name = "asvm", version, about = "Augmented-SVM multi-attractor dynamical systems: train, inspect, evaluate")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Make an Ed25519 key pair for signing models: KEY (secret, mode 0600) and KEY.pub.
    Keygen {
        /// The secret key file to write (KEY.pub is written beside it).
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Sign a model file for the firmware's model flash: SIGNED = MODEL + Ed25519 signature.
    Sign {
        /// The model file.
        model: PathBuf,
        /// The secret key (from `asvm keygen`).
        #[arg(long)]
        key: PathBuf,
        /// The signed image to write.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Write the built-in 3-D pitcher model (three grasp points, object frame; trained once and
    /// cached) to a file: what `asvm robot` and the CAN-in-the-loop tests run.
    RobotModel {
        /// The model file to write.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Send a model to the running firmware over CAN (SocketCAN, base bus) and activate it.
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
    /// Train a model from demonstrations (CSV: class,demo[,t],x0..,v0..).
    Fit {
        /// The demonstrations.
        data: PathBuf,
        /// The model file to write.
        #[arg(short, long)]
        output: PathBuf,
        /// RBF kernel width σ (data units).
        #[arg(long, default_value_t = 0.3, allow_hyphen_values = true, value_parser = ranged(SIGMA_RANGE.0, SIGMA_RANGE.1, false))]
        sigma: f64,
        /// Upper bound C of the Lyapunov multipliers β.
        #[arg(long = "C", default_value_t = 10.0, allow_hyphen_values = true, value_parser = positive(PARAM_MAX))]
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
        /// Base dynamics per class: linear, lpv (K by BIC) or lpv:K.
        #[arg(long, default_value = "lpv")]
        base_ds: String,
        /// QP method: smo (default: decomposition, then the exact polish or clarabel's working set from its point), working-set, full, or auto (= smo).
        #[arg(long, default_value = "auto")]
        solver: String,
        /// Scalar type of the model file (the target uses f32).
        #[arg(long, default_value = "f32")]
        scalar: String,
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
    Inspect {
        /// The model file.
        model: PathBuf,
        /// JSON (for other tools to recompute h).
        #[arg(long)]
        json: bool,
    },
    /// Evaluate a model at points (CSV, N coordinates per row, header optional).
    Eval {
        /// The model file.
        model: PathBuf,
        /// The points.
        points: PathBuf,
    },
    /// Write a built-in demonstration set: curved-2d, straight-2d, curved-3d, straight-3d, or
    /// recorded (tablet-like handwriting: 4 shapes in m, 1000 samples per demonstration at 200 Hz,
    /// quantised to 0.01 mm, at rest on the attractors; docs/data-format.md).
    Example {
        /// Which set.
        name: String,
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
    Robot {
        /// A 3-D model file [default: the built-in pitcher model, trained once and cached].
        model: Option<PathBuf>,
        /// static, moved, rotated, falling or pushed.
        #[arg(long)]
        scenario: String,
        /// Seed of the random start.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// random, or 10 comma-separated joint values (base x, y, yaw, a1..a7).
        #[arg(long, default_value = "random", allow_hyphen_values = true)]
        start: String,
        /// Output folder.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Integrate the modulated flow (RK4, fixed step, the asvm-core evaluator of the model file's
    /// scalar type) from each start (CSV, N coordinates per row, header optional). Prints CSV
    /// `start,winner,converged,steps,x0..` (final position). converged: within 1e-3 × the model's
    /// scale (the largest distance between two attractors, at least σ) of the final winner's
    /// attractor; integration stops early within 1e-5 × scale.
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
    Gridsearch {
        /// The demonstrations.
        data: PathBuf,
        /// Kernel widths: LO:HI:N or a list a,b,c.
        #[arg(long)]
        sigma: String,
        /// Upper bounds C: LO:HI:N or a list.
        #[arg(long = "C", default_value = "10")]
        c: String,
        /// Folds (2 to 100, at most the number of demonstrations of a class).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(2..=100))]
        folds: u64,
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
    },
    /// Analyse a model: DIR/report.json (SVs, e_m, r_ROA, spurious attractors, Hessian at x*,
    /// fit checks of MODEL.report.json) and figures.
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
    },
    /// Built-in data end to end: examples, σ grid search, fit at the best σ, report.
    Demo {
        /// Output folder.
        #[arg(short, long, default_value = "out/demo")]
        output: PathBuf,
    },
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
    let scalar = parse_scalar(&scalar)?;
    let attractors: Vec<(String, Vec<f64>)> = attractors.iter().map(|a| parse_attractor(a)).collect::<Result<_>>()?;
    for (i, (label, _)) in attractors.iter().enumerate() {
        if attractors[..i].iter().any(|(l, _)| l == label) {
            return Err(TrainError::Parameter(format!("--attractor: class '{label}' is given twice")));
        }
    }
    let mut o = TrainOptions {
        sigma,
        c,
        epsilon,
        fade_radius,
        attractors,
        base_ds: BaseDsChoice::parse(&base_ds)?,
        strict,
        ..TrainOptions::default()
    };
    o.fit.solver = SolverKind::parse(&solver)?;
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
    let mp = MultiProgress::new();
    let style = ProgressStyle::with_template("{spinner} {prefix:>8} {elapsed:>4} {wide_msg}").expect("valid template");
    let bars: Mutex<Vec<(String, ProgressBar)>> = Mutex::new(Vec::new());
    let progress = |label: &str, msg: String| {
        let mut b = bars.lock().expect("progress lock");
        let bar = match b.iter().find(|(l, _)| l == label) {
            Some((_, bar)) => bar.clone(),
            None => {
                let bar = mp.add(ProgressBar::new_spinner().with_style(style.clone()).with_prefix(label.to_string()));
                bar.enable_steady_tick(std::time::Duration::from_millis(200));
                b.push((label.to_string(), bar.clone()));
                bar
            }
        };
        bar.set_message(msg);
    };
    let result = train(&ds, &data, &o, &progress);
    for (_, b) in bars.lock().expect("progress lock").iter() {
        b.finish();
    }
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
            "{:>8} KKT residual {:.1e}, duality gap {:.1e} ({} {tol:.0e})",
            c.label,
            k.residual_relative,
            k.gap_relative,
            if k.certified { "certified ≤" } else { "NOT certified: above" }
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
        Cmd::Inspect { model, json } => {
            let (bytes, h) = read_model(&model)?;
            let v = inspect(&bytes, &h, &model)?;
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
                    v["epsilon"],
                    v["fade_radius"]
                );
                for c in v["classes"].as_array().into_iter().flatten() {
                    s += &format!(
                        "class {}: attractor {}, λ = {}, b = {}, {} α-SVs, {} β-SVs, γ = {}, base DS {} with {} component(s)\n",
                        c["label"],
                        c["attractor"],
                        c["kernel_precision"],
                        c["bias"],
                        c["alpha"].as_array().map_or(0, |a| a.len()),
                        c["beta"].as_array().map_or(0, |a| a.len()),
                        c["gamma"],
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
            asvm_train::stdio::out(&eval_points(&bytes, &h, &model, &pts)?);
            Ok(())
        }
        Cmd::Robot { model, scenario, seed, start, output } => {
            asvm_train::robot::robot_cmd(model.as_deref(), &scenario, seed, &start, &output)
        }
        Cmd::Simulate { model, starts, dt, steps, trajectories } => {
            let steps = usize::try_from(steps).map_err(|_| TrainError::Parameter("--steps: too large".into()))?;
            let s = asvm_train::analysis::cli::simulate_cmd(&model, &starts, dt, steps, trajectories.as_deref())?;
            asvm_train::stdio::out(&s);
            Ok(())
        }
        Cmd::Gridsearch { data, sigma, c, folds, output, no_flow, no_certify } => {
            let folds = usize::try_from(folds).map_err(|_| TrainError::Parameter("--folds: too large".into()))?;
            let s =
                asvm_train::analysis::cli::gridsearch_cmd(&data, &sigma, &c, folds, &output, !no_flow, !no_certify)?;
            asvm_train::stdio::out(&s);
            Ok(())
        }
        Cmd::Report { model, data, test, output } => {
            asvm_train::stdio::out(&asvm_train::analysis::cli::report_cmd(&model, &data, test.as_deref(), &output)?);
            Ok(())
        }
        Cmd::Demo { output } => {
            asvm_train::stdio::out(&asvm_train::analysis::cli::demo_cmd(&output)?);
            Ok(())
        }
        Cmd::Example { name, output, demos, samples, noise, seed, points } => {
            let mut outs = Outputs::new();
            if let Some(p) = &output {
                outs.output(p, "--output");
                outs.check()?;
            }
            let ds = if name == asvm_train::examples::RECORDED {
                let d = asvm_train::examples::RecordedOptions::default();
                let o = asvm_train::examples::RecordedOptions {
                    demos: demos.unwrap_or(d.demos),
                    samples: samples.unwrap_or(d.samples),
                    variation: noise.unwrap_or(d.variation),
                    seed,
                    points,
                };
                o.validate()?;
                asvm_train::examples::generate_recorded(&o)
            } else {
                let kind = ExampleKind::parse(&name).ok_or_else(|| {
                    let mut names: Vec<&str> = ExampleKind::ALL.iter().map(|(n, _)| *n).collect();
                    names.push(asvm_train::examples::RECORDED);
                    TrainError::Parameter(format!("unknown example '{name}': expected one of {}", names.join(", ")))
                })?;
                if points.is_some() {
                    return Err(TrainError::Parameter(format!(
                        "--points: only the recorded example subsamples (not {name})"
                    )));
                }
                let d = ExampleOptions::default();
                let o = ExampleOptions {
                    demos: demos.unwrap_or(d.demos),
                    samples: samples.unwrap_or(d.samples),
                    noise: noise.unwrap_or(d.noise),
                    seed,
                };
                o.validate(kind)?;
                generate(kind, &o)
            };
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
/// lines joined) and exit 2, help and version go to stdout with exit 0.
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
            std::process::exit(2)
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
            std::process::exit(2)
        }
    }
}

fn main() -> ExitCode {
    let cli = parse_cli();
    let _ = rayon::ThreadPoolBuilder::new().stack_size(64 << 20).build_global();
    let worker = std::thread::Builder::new().name("asvm".into()).stack_size(STACK_BYTES).spawn(move || run(cli));
    let result = match worker {
        Ok(h) => h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)),
        Err(e) => Err(TrainError::Model(format!("cannot start the worker thread: {e}"))),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            note!("asvm: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
