//! The bodies of the `simulate`, `gridsearch`, `report` and `demo` subcommands.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::gridsearch::{grid_search, parse_range, FlowOptions, GridOptions};
use super::plot::plot_gridsearch;
use super::report::{report_files, summary, ReportOptions};
use super::{load_field, model_scale, simulate, SimOptions};
use crate::data::Dataset;
use crate::error::{Result, TrainError};
use crate::model_io::write_atomic;
use crate::train::TrainOptions;

/// Reads points: CSV with N numbers per row, an optional header.
pub fn read_points(path: &Path) -> Result<Vec<Vec<f64>>> {
    let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
    let mut out: Vec<Vec<f64>> = vec![];
    let mut header_seen = false;
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let row: std::result::Result<Vec<f64>, _> = line.split(',').map(|f| f.trim().parse::<f64>()).collect();
        match row {
            Ok(r) => {
                if r.iter().any(|v| !v.is_finite()) {
                    return Err(TrainError::Data {
                        path: path.into(),
                        line: i + 1,
                        msg: "a value is not finite".into(),
                    });
                }
                if let Some(w) = out.first().map(|p| p.len()) {
                    if r.len() != w {
                        return Err(TrainError::Data {
                            path: path.into(),
                            line: i + 1,
                            msg: format!("expected {w} fields, found {}", r.len()),
                        });
                    }
                }
                out.push(r);
            }
            Err(_) if out.is_empty() && !header_seen => header_seen = true,
            Err(_) => {
                return Err(TrainError::Data { path: path.into(), line: i + 1, msg: "a field is not a number".into() })
            }
        }
    }
    Ok(out)
}

/// `asvm simulate`: the CSV (header `start,winner,converged,steps,x0..`) as text; the
/// trajectories (`start,step,t,x0..`) to `trajectories` if given.
pub fn simulate_cmd(model: &Path, starts: &Path, dt: f64, steps: usize, trajectories: Option<&Path>) -> Result<String> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(TrainError::Parameter(format!("--dt must be a positive number (got {dt})")));
    }
    let f = load_field(model)?;
    let pts = read_points(starts)?;
    if let Some((i, p)) = pts.iter().enumerate().find(|(_, p)| p.len() != f.dim()) {
        return Err(TrainError::Parameter(format!(
            "{}: start {} has {} coordinates, the model has dimension {}",
            starts.display(),
            i,
            p.len(),
            f.dim()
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
        s += &format!("{k},{},{},{}", f.label(t.winner), t.converged, t.steps);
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
        write_atomic(out, c.as_bytes())?;
    }
    eprintln!(
        "{} starts, {} converged (tolerance {:.3e} = 1e-3 × model scale {:.3})",
        trajs.len(),
        trajs.iter().filter(|t| t.converged).count(),
        1e-3 * model_scale(f.as_ref()),
        model_scale(f.as_ref())
    );
    Ok(s)
}

/// `asvm gridsearch`: writes `OUT.csv` (means), `OUT_folds.csv` and `OUT.png`; returns a summary.
pub fn gridsearch_cmd(data: &Path, sigma: &str, c: &str, folds: usize, output: &Path, flow: bool) -> Result<String> {
    let sigmas = parse_range(sigma, "--sigma")?;
    let cs = parse_range(c, "--C")?;
    let ds = Dataset::load(data)?;
    if let Some(dir) = output.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
    }
    let go = GridOptions {
        sigmas,
        cs,
        folds,
        train: TrainOptions::default(),
        progress: true,
        flow: flow.then(FlowOptions::default),
    };
    let gs = grid_search(&ds, data, &go)?;
    let stem = output.with_extension("");
    let csv = stem.with_extension("csv");
    let fcsv = PathBuf::from(format!("{}_folds.csv", stem.display()));
    let png = stem.with_extension("png");
    write_atomic(&csv, gs.summary_csv().as_bytes())?;
    write_atomic(&fcsv, gs.folds_csv().as_bytes())?;
    plot_gridsearch(&gs, &png, &format!("e_m vs σ ({folds}-fold CV over demonstrations)"))?;
    let mut s = gs.summary_csv();
    let mut written = vec![csv.display().to_string(), fcsv.display().to_string(), png.display().to_string()];
    if flow {
        let flow_csv = PathBuf::from(format!("{}_flow.csv", stem.display()));
        write_atomic(&flow_csv, gs.flow_csv().as_bytes())?;
        s += &gs.flow_csv();
        written.push(flow_csv.display().to_string());
    }
    s += &format!(
        "best sigma = {} (C = {}, mean test e_m {:.3}%; {})\n",
        gs.best_sigma, gs.best_c, gs.best_test_em, gs.selection
    );
    s += &format!("wrote {}\n", written.join(", "));
    Ok(s)
}

/// `asvm report`.
pub fn report_cmd(model: &Path, data: &Path, test: Option<&Path>, dir: &Path) -> Result<String> {
    let out = report_files(model, data, test, dir, &ReportOptions::default())?;
    let mut s = summary(&out.json);
    for f in &out.files {
        s += &format!("wrote {}\n", f.display());
    }
    Ok(s)
}

/// `asvm demo`.
pub fn demo_cmd(dir: &Path) -> Result<String> {
    let t0 = std::time::Instant::now();
    let (files, text) = super::demo::run_demo(dir, true)?;
    let mut s = text;
    for f in &files {
        s += &format!("wrote {}\n", f.display());
    }
    s += &format!("demo finished in {:.0} s\n", t0.elapsed().as_secs_f64());
    Ok(s)
}
