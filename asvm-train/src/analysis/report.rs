//! `asvm report`: the paper's quantities for a model and its data (JSON) plus figures.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use schemars::JsonSchema;
use serde::Serialize;
use serde_json::Value;

use super::plot::{plot_3d, plot_flow_2d, plot_planes, Format, Overlay};
use super::{
    find_spurious, grid_convergence, hessian_eigenvalues, load_field, model_scale, roa, velocity_error, Field, Region,
    Roa, RoaOptions, SimOptions, Spurious,
};
use crate::data::Dataset;
use crate::error::{Result, TrainError};
use crate::model_io::{write_atomic, ScalarName};
use crate::outputs::Outputs;

/// Report settings.
#[derive(Debug, Clone)]
pub struct ReportOptions {
    /// Starts per axis of the convergence grid over 1.5× the data's bounding box (default: 41 in
    /// 2-D, 13 in 3-D, 5 above).
    pub grid: usize,
    /// Region-of-attraction settings.
    pub roa: RoaOptions,
    /// Simulation settings of the grid.
    pub sim: SimOptions,
    /// Show progress bars.
    pub progress: bool,
    /// A title prefix for the figures.
    pub title: String,
    /// The figures' file format.
    pub format: Format,
}

impl Default for ReportOptions {
    fn default() -> Self {
        ReportOptions {
            grid: 0,
            roa: RoaOptions::default(),
            sim: SimOptions { stop_rel: 1.0, ..SimOptions::default() },
            progress: true,
            title: String::new(),
            format: Format::Png,
        }
    }
}

/// What [`report`] produced.
#[derive(Debug, Clone)]
pub struct ReportOutput {
    /// The report (also written to `DIR/report.json`).
    pub json: Value,
    /// Every file written.
    pub files: Vec<PathBuf>,
}

/// `report.json` of `asvm report` (schema `docs/schemas/report.schema.json`): the paper's
/// quantities for a model on its data.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct Analysis {
    /// State dimension N.
    pub dim: usize,
    /// The model's scalar type.
    pub scalar: ScalarName,
    /// The model's length scale (the tolerances below are fractions of it).
    pub scale: f64,
    /// Training points of the data.
    pub training_points: usize,
    /// Support vectors of all classes.
    pub support_vectors_total: usize,
    /// support_vectors_total / training_points.
    pub support_vector_fraction: f64,
    /// The convergence grid.
    pub grid: GridSummary,
    /// Every spurious attractor found from the grid.
    pub spurious_attractors: Vec<Spurious>,
    /// Per class, in the model's order.
    pub classes: Vec<ClassAnalysis>,
    /// The trainer's certificate (`MODEL.report.json`), when the fit report matches the model.
    #[schemars(with = "Option<crate::certify::Certificate>")]
    pub certificate: Option<Value>,
}

/// The convergence grid of a report.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct GridSummary {
    /// Starts per axis.
    pub per_axis: usize,
    /// The box the grid covers.
    pub region: Region,
    /// Simulation time step.
    pub dt: f64,
    /// Most steps per start.
    pub steps: usize,
    /// Distance to an attractor that counts as converged.
    pub tolerance: f64,
    /// Starts.
    pub starts: usize,
    /// Starts with a NaN or infinite value on the way.
    pub non_finite: usize,
    /// Starts not converged and still travelling at the end.
    pub travelling_at_end: usize,
    /// Starts that converged at the attractor of the class that won them, over all classes.
    pub converged_own_total: usize,
}

/// One class of a report.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct ClassAnalysis {
    /// Label.
    pub label: String,
    /// The attractor x*.
    pub attractor: Vec<f64>,
    /// Points of the class in the data (null if the data have no such class).
    pub points: Option<usize>,
    /// The class's support vectors.
    pub support_vectors: SupportVectors,
    /// e_m on the data, % (null if the data have no such class; `docs/method.md` §5).
    pub train_em_percent: Option<f64>,
    /// e_m on `--test`, % (null without it).
    pub test_em_percent: Option<f64>,
    /// r_ROA.
    pub roa: Roa,
    /// Eigenvalues of the Hessian of h_m at x*, ascending.
    pub hessian_eigenvalues_at_attractor: Vec<f64>,
    /// All of them negative: x* is a strict maximum.
    pub strict_maximum: bool,
    /// Grid starts the class wins.
    pub grid_starts_won: usize,
    /// Of them, those that converged at its attractor.
    pub grid_converged_own: usize,
    /// grid_converged_own / grid_starts_won (NaN, in JSON null, when the class wins no start).
    #[schemars(with = "Option<f64>")]
    pub grid_fraction: f64,
    /// The spurious attractors in the class's region.
    pub spurious_attractors: Vec<Spurious>,
    /// The class's checks from `MODEL.report.json`, when the fit report matches the model.
    #[schemars(with = "Option<crate::fit::FitChecks>")]
    pub fit_checks: Option<Value>,
}

/// Support vector counts of a class.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct SupportVectors {
    /// α or β.
    pub total: usize,
    /// α.
    pub alpha: usize,
    /// β.
    pub beta: usize,
    /// total / all training points.
    pub fraction_of_all_training_points: f64,
}

/// Analyses `f` on `data` (and `test`), writes `dir/report.json` and the figures.
pub fn report(
    f: &dyn Field,
    data: &Dataset,
    test: Option<&Dataset>,
    fit_report: Option<&Value>,
    dir: &Path,
    o: &ReportOptions,
) -> Result<ReportOutput> {
    if data.dim != f.dim() {
        return Err(TrainError::Parameter(format!("the data have dimension {}, the model {}", data.dim, f.dim())));
    }
    if let Some(t) = test.filter(|t| t.dim != f.dim()) {
        return Err(TrainError::Parameter(format!("--test: the data have dimension {}, the model {}", t.dim, f.dim())));
    }
    std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
    let n = f.dim();
    let region = Region::around(Some(data), f, 1.5);
    let k = if o.grid > 0 {
        o.grid
    } else if n == 2 {
        41
    } else if n == 3 {
        13
    } else {
        5
    };
    let starts = region.grid(k);
    let (conv, trajs) = grid_convergence(f, &starts, &o.sim, o.progress);
    let spurious = find_spurious(f, &trajs);
    let train_em = velocity_error(f, data);
    let test_em = test.map(|t| velocity_error(f, t));
    let b = crate::progress::bar(f.classes() as u64, "r_ROA", o.progress);
    let roas: Vec<_> = (0..f.classes())
        .into_par_iter()
        .map(|m| {
            let r = roa(f, m, &o.roa);
            b.inc(1);
            r
        })
        .collect();
    b.finish_and_clear();
    let total_points: usize = data.len();
    let classes: Vec<ClassAnalysis> = (0..f.classes())
        .map(|m| {
            let label = f.label(m);
            let svs = f.support_vectors(m);
            let na = svs.iter().filter(|s| s.1).count();
            let nb = svs.iter().filter(|s| s.2).count();
            let xs = f.attractor(m);
            let ev = hessian_eigenvalues(f, m, &xs);
            let di = data.classes.iter().position(|c| c.label == label);
            let checks = fit_report
                .and_then(|r| r["classes"].as_array())
                .and_then(|a| a.iter().find(|c| c["label"].as_str() == Some(label.as_str())))
                .map(|c| c["checks"].clone());
            ClassAnalysis {
                attractor: xs,
                points: di.map(|i| data.classes[i].len()),
                support_vectors: SupportVectors {
                    total: svs.len(),
                    alpha: na,
                    beta: nb,
                    fraction_of_all_training_points: svs.len() as f64 / total_points.max(1) as f64,
                },
                train_em_percent: di.map(|i| train_em[i]),
                test_em_percent: test_em
                    .as_ref()
                    .and_then(|t| test.and_then(|d| d.classes.iter().position(|c| c.label == label)).map(|i| t[i])),
                roa: roas[m].clone(),
                strict_maximum: ev.iter().all(|e| *e < 0.0),
                hessian_eigenvalues_at_attractor: ev,
                grid_starts_won: conv.starts[m],
                grid_converged_own: conv.converged_own[m],
                grid_fraction: conv.fraction[m],
                spurious_attractors: spurious.iter().filter(|s| s.class == label).cloned().collect(),
                fit_checks: checks,
                label,
            }
        })
        .collect();
    let total_svs: usize = (0..f.classes()).map(|m| f.support_vectors(m).len()).sum();
    let analysis = Analysis {
        dim: n,
        scalar: f.scalar().into(),
        scale: model_scale(f),
        training_points: total_points,
        support_vectors_total: total_svs,
        support_vector_fraction: total_svs as f64 / total_points.max(1) as f64,
        grid: GridSummary {
            per_axis: k,
            region: region.clone(),
            dt: o.sim.dt,
            steps: o.sim.steps,
            tolerance: o.sim.tol_rel * model_scale(f),
            starts: conv.total,
            non_finite: conv.non_finite,
            travelling_at_end: conv.travelling,
            converged_own_total: conv.converged_own.iter().sum::<usize>(),
        },
        spurious_attractors: spurious.clone(),
        classes,
        certificate: fit_report.map(|r| r["certificate"].clone()),
    };
    let json = serde_json::to_value(&analysis).expect("the report serialises");
    let mut files = vec![];
    let rp = dir.join("report.json");
    write_atomic(&rp, serde_json::to_string_pretty(&json).expect("serialises").as_bytes())?;
    files.push(rp);
    let ov = Overlay {
        data: Some(data),
        spurious: spurious.iter().map(|s| s.position.clone()).collect(),
        near: None,
        c: fit_report.and_then(|r| r["C"].as_f64()),
    };
    let prefix = if o.title.is_empty() { String::new() } else { format!("{}: ", o.title) };
    let figures = match n {
        2 => 1,
        n if n >= 3 => f.classes() as u64 + 1,
        _ => 0,
    };
    let fb = crate::progress::bar(figures, "figures", o.progress && figures > 0);
    if n == 2 {
        let p = dir.join(o.format.file_name("flow.png"));
        plot_flow_2d(f, &region.lo, &region.hi, &ov, &p, &format!("{prefix}A-SVM flow, max h_m and regions"))?;
        files.push(p);
        fb.inc(1);
    } else if n >= 3 {
        let near = 0.15 * model_scale(f);
        let names = figure_names(f);
        let names: Vec<String> = names.iter().map(|n| o.format.file_name(n)).collect();
        for (m, name) in names.iter().enumerate() {
            let p = dir.join(name);
            let ovm = Overlay { data: Some(data), spurious: ov.spurious.clone(), near: Some(near), c: ov.c };
            plot_planes(
                f,
                &f.attractor(m),
                &region.lo,
                &region.hi,
                &ovm,
                &p,
                &format!("{prefix}planes through attractor {}", f.label(m)),
            )?;
            files.push(p);
            fb.inc(1);
        }
        // Trajectories from the demonstrations' starts and a coarse grid.
        let mut tstarts: Vec<Vec<f64>> =
            data.classes.iter().flat_map(|c| c.demos.iter().filter_map(|d| d.positions.first().cloned())).collect();
        tstarts.extend(region.grid(4));
        let sim = SimOptions { record_every: 5, ..o.sim.clone() };
        let trajs: Vec<_> = tstarts.par_iter().map(|s| super::simulate(f, s, &sim)).collect();
        let p = dir.join(o.format.file_name("trajectories_3d.png"));
        plot_3d(
            f,
            Some(data),
            ov.c,
            &trajs,
            &region.lo,
            &region.hi,
            &p,
            &format!("{prefix}simulated trajectories (3-D)"),
        )?;
        files.push(p);
        fb.inc(1);
    }
    fb.finish_and_clear();
    Ok(ReportOutput { json, files })
}

/// The per-class figure names of a model of dimension ≥ 3: `planes_LABEL.png`, with the label's
/// letters and digits kept (any script), other characters as `_`, and `-K` (the class index)
/// appended where two labels would give one name.
pub fn figure_names(f: &dyn Field) -> Vec<String> {
    let clean: Vec<String> = (0..f.classes())
        .map(|m| {
            f.label(m).chars().map(|c| if c.is_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
        })
        .collect();
    clean
        .iter()
        .enumerate()
        .map(|(m, c)| {
            let folded = c.to_lowercase();
            let clash = clean.iter().enumerate().any(|(k, o)| k != m && o.to_lowercase() == folded);
            if clash {
                format!("planes_{c}-{m}.png")
            } else {
                format!("planes_{c}.png")
            }
        })
        .collect()
}

/// Every file [`report`] writes for `f` with figures in `format`, by name.
pub fn report_file_names(f: &dyn Field, format: Format) -> Vec<String> {
    let mut v = vec!["report.json".to_string()];
    match f.dim() {
        2 => v.push("flow.png".into()),
        n if n >= 3 => {
            v.extend(figure_names(f));
            v.push("trajectories_3d.png".into());
        }
        _ => {}
    }
    v.into_iter().map(|n| if n.ends_with(".png") { format.file_name(&n) } else { n }).collect()
}

/// The hex SHA-512 of a model file, written into its fit report so that a report can be matched
/// to its model.
pub fn model_digest(bytes: &[u8]) -> String {
    ed25519_compact::sha512::Hash::hash(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// `asvm report MODEL DATA [--test DATA2] -o DIR`: reads the files (and `MODEL.report.json` if
/// present) and writes the report.
pub fn report_files(
    model: &Path,
    data: &Path,
    test: Option<&Path>,
    dir: &Path,
    o: &ReportOptions,
) -> Result<ReportOutput> {
    let f = load_field(model)?;
    let mut outs = Outputs::creating_dirs();
    outs.input(model).input(data);
    if let Some(t) = test {
        outs.input(t);
    }
    let names = report_file_names(f.as_ref(), o.format);
    let finals: Vec<PathBuf> = names.iter().map(|n| dir.join(n)).collect();
    for p in &finals {
        outs.output(p, "--output");
    }
    outs.check()?;
    let d = Dataset::load(data)?;
    let t = test.map(Dataset::load).transpose()?;
    let mut rp = model.as_os_str().to_owned();
    rp.push(".report.json");
    let rp = PathBuf::from(rp);
    let mut fit: Option<Value> = std::fs::read_to_string(&rp).ok().and_then(|s| serde_json::from_str(&s).ok());
    if let Some(digest) = fit.as_ref().and_then(|v| v["model_file"]["sha512"].as_str().map(str::to_owned)) {
        // Of a signed image, the model's bytes: its fit report is the model's.
        let (bytes, _) = crate::model_io::read_model(model)?;
        if digest != model_digest(&bytes) {
            crate::note!(
                "asvm: warning: {} belongs to another model (its model_file.sha512 differs): its fit checks are not used",
                rp.display()
            );
            fit = None;
        }
    }
    let stage = outs.staging_dir(dir)?;
    let mut out = report(f.as_ref(), &d, t.as_ref(), fit.as_ref(), &stage, o)?;
    outs.commit()?;
    for p in &mut out.files {
        *p = dir.join(p.strip_prefix(&stage).unwrap_or(p));
    }
    Ok(out)
}

/// A short human summary of a report.
pub fn summary(json: &Value) -> String {
    let mut s = format!(
        "support vectors: {} of {} training points ({:.1}%); grid: {} starts, {} non-finite\n",
        json["support_vectors_total"],
        json["training_points"],
        100.0 * json["support_vector_fraction"].as_f64().unwrap_or(f64::NAN),
        json["grid"]["starts"],
        json["grid"]["non_finite"],
    );
    s += &format!(
        "{:>8} {:>6} {:>5} {:>5} {:>9} {:>9} {:>8} {:>12} {:>9}\n",
        "class", "points", "α-SV", "β-SV", "train e_m", "test e_m", "r_ROA", "grid conv.", "spurious"
    );
    for c in json["classes"].as_array().into_iter().flatten() {
        let pct = |v: &Value| v.as_f64().map_or("-".to_string(), |x| format!("{x:.2}%"));
        s += &format!(
            "{:>8} {:>6} {:>5} {:>5} {:>9} {:>9} {:>8.3} {:>12} {:>9}\n",
            c["label"].as_str().unwrap_or(""),
            c["points"],
            c["support_vectors"]["alpha"],
            c["support_vectors"]["beta"],
            pct(&c["train_em_percent"]),
            pct(&c["test_em_percent"]),
            c["roa"]["r_roa"].as_f64().unwrap_or(f64::NAN),
            format!("{}/{}", c["grid_converged_own"], c["grid_starts_won"]),
            c["spurious_attractors"].as_array().map_or(0, |a| a.len()),
        );
    }
    let cert = &json["certificate"];
    if cert.is_object() {
        s += &format!(
            "certificate (fit report): {} starts ({} per axis), {} round(s), {}\n",
            cert["starts"],
            cert["per_axis"],
            cert["rounds"],
            if cert["certified"].as_bool() == Some(true) { "certified" } else { "NOT certified" }
        );
        for c in cert["classes"].as_array().into_iter().flatten() {
            s += &format!(
                "{:>8} converged {}/{}, {} critical point(s), {} virtual constraint(s), r_ROA {}, no critical point \
                 proven in {}/{} cells, {}\n",
                c["label"].as_str().unwrap_or(""),
                c["converged"],
                c["starts"],
                c["critical_points"],
                c["virtual_constraints"],
                c["r_roa"],
                c["cells_proven"],
                cert["cells"],
                if c["certified"].as_bool() == Some(true) { "certified" } else { "not certified" }
            );
        }
        s += &format!("scope: {}\n", cert["scope"].as_str().unwrap_or(""));
    } else {
        s += "certificate: none (the fit report is missing, does not match, or the fit was not certified)\n";
    }
    s
}
