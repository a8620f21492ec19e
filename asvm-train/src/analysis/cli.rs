//! The bodies of the `simulate`, `gridsearch`, `report` and `demo` subcommands.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::gridsearch::{parse_range, FlowOptions, GridOptions};
use super::plot::{plot_gridsearch, Format};
use super::report::{report_files, summary, ReportOptions};
use super::{load_field, model_scale, simulate, SimOptions};
use crate::data::Dataset;
use crate::error::{Result, TrainError};
use crate::outputs::Outputs;
use crate::train::TrainOptions;

/// Reads points: CSV with N numbers per row and an optional header, by the tools' one CSV reader
/// ([`crate::data::csv_reader`]: quotes, CRLF, a byte-order mark and `#` comment lines accepted).
/// The first row is the header when none of its fields is a number (`x,y`); a row with some
/// numbers and some not (`0.5,O.5`) is an error, wherever it is. With `dim`, every row must have
/// that many fields. Coordinates beyond ±[`asvm_core::COORD_LIMIT`] are refused (the evaluator
/// would clamp them). Errors name the file, the line and the column.
pub fn read_points(path: &Path, dim: Option<usize>) -> Result<Vec<Vec<f64>>> {
    let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, e))?;
    let text = crate::data::csv_text(&bytes, path)?;
    let err = |line: usize, msg: String| TrainError::Data { path: path.into(), line, msg };
    let mut out: Vec<Vec<f64>> = vec![];
    let mut width = dim;
    let mut first = true;
    for (line, fields) in crate::data::csv_records(text, path)? {
        let parsed: Vec<Option<f64>> = fields.iter().map(|f| f.parse::<f64>().ok()).collect();
        let header = first && parsed.iter().all(Option::is_none);
        first = false;
        if let Some(w) = width {
            if fields.len() != w {
                let what = if header { "header fields" } else { "fields" };
                let of = if dim.is_some() { format!(" (the model has dimension {w})") } else { String::new() };
                return Err(err(line, format!("expected {w} {what}{of}, found {}", fields.len())));
            }
        }
        width = Some(fields.len());
        if header {
            continue;
        }
        let mut row = Vec::with_capacity(fields.len());
        for (k, (f, v)) in fields.iter().zip(&parsed).enumerate() {
            let v = v.ok_or_else(|| err(line, format!("column {}: '{f}' is not a number", k + 1)))?;
            if !v.is_finite() {
                return Err(err(line, format!("column {}: '{f}' is not finite", k + 1)));
            }
            if v.abs() > asvm_core::COORD_LIMIT {
                return Err(err(
                    line,
                    format!(
                        "column {}: {f} is beyond ±{:e}, the evaluator's coordinate range",
                        k + 1,
                        asvm_core::COORD_LIMIT
                    ),
                ));
            }
            row.push(v);
        }
        out.push(row);
    }
    Ok(out)
}

/// `s` as one CSV field: as it is, or in double quotes (its quotes doubled) if it holds a comma,
/// a quote or a line break (a class label may).
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The most rows `simulate --trajectories` writes.
pub const MAX_TRAJECTORY_ROWS: usize = 20_000_000;

/// `asvm simulate`: the CSV (header `start,winner,converged,steps,x0..`) as text; the
/// trajectories (`start,step,t,x0..`) to `trajectories` if given.
pub fn simulate_cmd(model: &Path, starts: &Path, dt: f64, steps: usize, trajectories: Option<&Path>) -> Result<String> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(TrainError::Parameter(format!("--dt must be a positive number (got {dt})")));
    }
    let mut outs = Outputs::new();
    outs.input(model).input(starts);
    if let Some(t) = trajectories {
        outs.output(t, "--trajectories");
    }
    outs.check()?;
    let f = load_field(model)?;
    let pts = read_points(starts, Some(f.dim()))?;
    if trajectories.is_some() && steps.saturating_add(1).saturating_mul(pts.len()) > MAX_TRAJECTORY_ROWS {
        return Err(TrainError::Parameter(format!(
            "--trajectories: {} starts × {steps} steps is more than {MAX_TRAJECTORY_ROWS} rows; use fewer --steps or starts",
            pts.len()
        )));
    }
    let o = SimOptions { dt, steps, record_every: usize::from(trajectories.is_some()), ..SimOptions::default() };
    let b = super::bar(pts.len() as u64, "simulate", pts.len() > 50);
    let trajs: Vec<_> = pts
        .par_iter()
        .map(|p| {
            let t = simulate(f.as_ref(), p, &o);
            b.inc(1);
            t
        })
        .collect();
    b.finish_and_clear();
    let n = f.dim();
    let mut s = String::from("start,winner,converged,steps");
    for i in 0..n {
        s += &format!(",x{i}");
    }
    s.push('\n');
    for (k, t) in trajs.iter().enumerate() {
        s += &format!("{k},{},{},{}", csv_field(&f.label(t.winner)), t.converged, t.steps);
        for v in &t.end {
            s += &format!(",{v:e}");
        }
        s.push('\n');
    }
    if let Some(out) = trajectories {
        let mut c = String::from("start,step,t");
        for i in 0..n {
            c += &format!(",x{i}");
        }
        c.push('\n');
        for (k, t) in trajs.iter().enumerate() {
            for (j, p) in t.path.iter().enumerate() {
                c += &format!("{k},{j},{}", j as f64 * dt);
                for v in p {
                    c += &format!(",{v:e}");
                }
                c.push('\n');
            }
        }
        outs.put(out, c.as_bytes())?;
        outs.commit()?;
    }
    for (k, t) in trajs.iter().enumerate().filter(|(_, t)| t.non_finite) {
        crate::note!(
            "asvm: warning: start {k} ({}): the state stopped being finite after {} steps (is --dt {dt:e} too large?)",
            pts[k].iter().map(|v| v.to_string()).collect::<Vec<_>>().join(","),
            t.steps
        );
    }
    crate::note!(
        "{} starts, {} converged (tolerance {:.3e} = 1e-3 × model scale {:.3})",
        trajs.len(),
        trajs.iter().filter(|t| t.converged).count(),
        1e-3 * model_scale(f.as_ref()),
        model_scale(f.as_ref())
    );
    Ok(s)
}

/// The files `gridsearch -o OUT` writes: OUT.csv, OUT_folds.csv, OUT.png (OUT.svg with
/// `--format svg`) and (with the flow score) OUT_flow.csv, where OUT is the output with a final
/// `.csv` removed (`s-0.5.csv` → `s-0.5`; `runs/gs` → `runs/gs`).
pub fn gridsearch_files(output: &Path, flow: bool) -> Result<Vec<PathBuf>> {
    let name = output
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| TrainError::Parameter(format!("--output {}: not a UTF-8 file name", output.display())))?;
    let stem = name.strip_suffix(".csv").unwrap_or(name);
    if stem.is_empty() {
        return Err(TrainError::Parameter(format!("--output {}: empty stem", output.display())));
    }
    let dir = output.parent().unwrap_or(Path::new(""));
    let mut files =
        vec![dir.join(format!("{stem}.csv")), dir.join(format!("{stem}_folds.csv")), dir.join(format!("{stem}.png"))];
    if flow {
        files.push(dir.join(format!("{stem}_flow.csv")));
    }
    Ok(files)
}

/// The most (σ, C) pairs one grid search takes.
pub const MAX_GRID: usize = 10_000;

/// `asvm gridsearch`: writes the files of [`gridsearch_files`], all or none; returns a summary.
/// Without `sigma`, the σ values are [`crate::scale::sigma_grid`] around the σ of the data; the
/// fits run on `jobs` threads (0: one per core).
#[allow(clippy::too_many_arguments)]
pub fn gridsearch_cmd(
    data: &Path,
    sigma: Option<&str>,
    c: &str,
    folds: usize,
    output: &Path,
    flow: bool,
    certify: bool,
    format: Format,
    jobs: usize,
) -> Result<String> {
    let given = sigma.map(|s| parse_range(s, "--sigma")).transpose()?;
    let cs = parse_range(c, "--C")?;
    // The default σ grid has 7 values, within the limit with any --C.
    let sigmas = given.as_ref().map_or(crate::scale::GRID_FACTORS.len(), Vec::len);
    if sigmas.saturating_mul(cs.len()) > MAX_GRID {
        return Err(TrainError::Parameter(format!(
            "--sigma × --C: {sigmas} × {} = {} grid points, more than {MAX_GRID}",
            cs.len(),
            sigmas * cs.len()
        )));
    }
    let mut files = gridsearch_files(output, flow)?;
    files[2] = files[2].with_extension(format.extension());
    let mut outs = Outputs::creating_dirs();
    outs.input(data);
    for f in &files {
        outs.output(f, "--output");
    }
    outs.check()?;
    let ds = Dataset::load(data)?;
    super::gridsearch::check_folds(&ds, folds)?;
    for w in super::gridsearch::fold_warnings(&ds, folds) {
        crate::note!("asvm: warning: {w}");
    }
    let sigmas = match given {
        Some(v) => v,
        None => {
            let choice = crate::scale::default_sigma(&ds, &[], data)?;
            let grid = crate::scale::sigma_grid(choice.sigma);
            crate::progress::info(&format!(
                "asvm: sigma = {} ({} values around sigma = {})",
                grid.iter().map(f64::to_string).collect::<Vec<_>>().join(","),
                grid.len(),
                choice.explain()
            ));
            grid
        }
    };
    let sigma_text = sigmas.iter().map(f64::to_string).collect::<Vec<_>>().join(",");
    let mut train = TrainOptions::default();
    train.certify.enabled = certify;
    let gs_sigmas = sigmas.clone();
    let go = GridOptions { sigmas, cs, folds, train, progress: true, flow: flow.then(FlowOptions::default) };
    let gs = super::gridsearch::grid_search_jobs(&ds, None, data, &go, jobs)?;
    outs.put(&files[0], gs.summary_csv().as_bytes())?;
    outs.put(&files[1], gs.folds_csv().as_bytes())?;
    outs.put_with(&files[2], |p| plot_gridsearch(&gs, p, &format!("e_m vs σ ({folds}-fold CV over demonstrations)")))?;
    let mut s = gs.summary_csv();
    if flow {
        outs.put(&files[3], gs.flow_csv().as_bytes())?;
        s += &gs.flow_csv();
    }
    outs.commit()?;
    s += &preprocessing_lines(&ds, data, &gs_sigmas);
    s += &format!(
        "best sigma = {} (C = {}, mean test e_m {:.3}%; {})\n",
        gs.best_sigma, gs.best_c, gs.best_test_em, gs.selection
    );
    s += &format!("wrote {}\n", files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", "));
    if !gs.passed() {
        crate::stdio::out(&s);
        return Err(TrainError::QualityFailed(format!(
            "no σ of {sigma_text} passes the flow criteria (every class ≥ 99 % of its starts, r_ROA > 0.5, SVs < 10 %); \
             σ = {} came closest (see {}): try other values of --sigma",
            gs.best_sigma,
            files[3].display()
        )));
    }
    Ok(s)
}

/// The pre-processing of all of `ds` (what [`crate::train::train`] does before a fit at σ): one
/// line per σ of `sigmas` whose counts differ from the previous σ's (the merge distance grows
/// with σ), usually one line in all. Empty if the data do not pre-process (the grid search has
/// failed on them already).
fn preprocessing_lines(ds: &Dataset, path: &Path, sigmas: &[f64]) -> String {
    let mut s = String::new();
    let mut last: Option<crate::problem::Preprocessing> = None;
    for &sigma in sigmas {
        let pre = crate::problem::Preprocess::for_sigma(sigma);
        let Ok(set) = crate::problem::TrainingSet::build_with(ds, &[], path, &pre) else { return s };
        let p = set.preprocessing;
        let same = last.as_ref().is_some_and(|l| {
            (l.input, l.endpoints, l.at_rest_end, l.duplicates, l.merged, l.kept, l.at_rest, l.moving)
                == (p.input, p.endpoints, p.at_rest_end, p.duplicates, p.merged, p.kept, p.at_rest, p.moving)
        });
        if !same {
            s += &format!("pre-processing (all data, σ = {sigma}): {}\n", p.summary());
        }
        last = Some(p);
    }
    s
}

/// `asvm report`, figures in `format`.
pub fn report_cmd(model: &Path, data: &Path, test: Option<&Path>, dir: &Path, format: Format) -> Result<String> {
    let out = report_files(model, data, test, dir, &ReportOptions { format, ..ReportOptions::default() })?;
    let mut s = summary(&out.json);
    for f in &out.files {
        s += &format!("wrote {}\n", f.display());
    }
    Ok(s)
}

/// `asvm demo`, figures in `format`.
pub fn demo_cmd(dir: &Path, format: Format) -> Result<String> {
    let t0 = std::time::Instant::now();
    let mut outs = Outputs::creating_dirs();
    let stage = outs.staging_dir(dir)?;
    let (files, text, failed) = super::demo::run_demo(&stage, true, format)?;
    outs.commit()?;
    let mut s = text;
    for f in &files {
        s += &format!("wrote {}\n", dir.join(f.strip_prefix(&stage).unwrap_or(f)).display());
    }
    s += &format!("demo finished in {:.0} s\n", t0.elapsed().as_secs_f64());
    if !failed.is_empty() {
        crate::stdio::out(&s);
        return Err(TrainError::QualityFailed(format!(
            "no σ of the search passes the flow criteria for {} (see gridsearch_flow.csv there)",
            failed.join(", ")
        )));
    }
    Ok(s)
}
