//! `asvm grid`: a regular grid of points over a model's workspace, as the points/starts CSV that
//! `asvm eval` and `asvm simulate` read (header `x0,..,x{N-1}`, one point per row).
//!
//! The box is `--workspace LO:HI`, or else the bounding box of the model's attractors and support
//! vectors grown by 50 % per side (the certification search's rule for the data's box,
//! `docs/certification.md`, applied to what the model holds). Coordinates are printed with the
//! shortest digits that read back to the same f64.

use std::path::Path;

use super::{load_field, Field, Region};
use crate::error::{Result, TrainError};

/// The most points `asvm grid` writes (`n^N`).
pub const MAX_GRID_POINTS: usize = 10_000_000;

/// The default box of [`grid_points`]: the model's attractors and support vectors, grown by 50 %
/// per side (an axis of zero extent gets ±5 % of the model's scale, as [`Region::around`]).
pub fn model_box(f: &dyn Field) -> Region {
    let mut r = Region::around(None, f, 1.0);
    for m in 0..f.classes() {
        for (p, _, _) in f.support_vectors(m) {
            for i in 0..f.dim() {
                r.lo[i] = r.lo[i].min(p[i]);
                r.hi[i] = r.hi[i].max(p[i]);
            }
        }
    }
    for i in 0..f.dim() {
        let (c, h) = (0.5 * (r.lo[i] + r.hi[i]), 0.5 * (r.hi[i] - r.lo[i]));
        r.lo[i] = c - 2.0 * h;
        r.hi[i] = c + 2.0 * h;
    }
    r
}

/// `n` points per axis over `region` (or [`model_box`]), as CSV text.
pub fn grid_points(f: &dyn Field, n: usize, region: Option<&Region>) -> Result<String> {
    let dim = f.dim();
    if n < 2 {
        return Err(TrainError::Parameter(format!("-n {n}: at least 2 points per axis")));
    }
    let total = (0..dim).try_fold(1usize, |t, _| t.checked_mul(n)).filter(|t| *t <= MAX_GRID_POINTS);
    let Some(total) = total else {
        return Err(TrainError::Parameter(format!(
            "-n {n}: {n}^{dim} points is more than {MAX_GRID_POINTS}; give a smaller -n"
        )));
    };
    let region = match region {
        Some(r) if r.lo.len() != dim => {
            return Err(TrainError::Parameter(format!(
                "--workspace has {} coordinates per corner; the model has dimension {dim}",
                r.lo.len()
            )))
        }
        Some(r) => r.clone(),
        None => model_box(f),
    };
    let mut s = (0..dim).map(|i| format!("x{i}")).collect::<Vec<_>>().join(",");
    s.push('\n');
    s.reserve(total * dim * 12);
    for p in region.grid(n) {
        let row: Vec<String> = p.iter().map(|v| format!("{v}")).collect();
        s += &row.join(",");
        s.push('\n');
    }
    Ok(s)
}

/// `asvm grid MODEL -n N [--workspace LO:HI]`: the CSV text.
pub fn grid_cmd(model: &Path, n: usize, workspace: Option<&str>) -> Result<String> {
    let f = load_field(model)?;
    let region = workspace.map(crate::certify::parse_workspace).transpose()?;
    grid_points(f.as_ref(), n, region.as_ref())
}
