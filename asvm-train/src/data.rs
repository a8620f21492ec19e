//! Demonstration data: the CSV format, its validating reader and writer.
//!
//! A file has a header row `class,demo[,t],x0..x{N-1},v0..v{N-1}` (position columns, then as many
//! velocity columns; N is inferred and the names after `class,demo[,t]` are free) and one row per
//! sample, the rows of one demonstration in time order. `class` and `demo` are labels (any text
//! without commas); a demo's rows need not be contiguous but keep their order.

use std::path::Path;

use crate::error::{Result, TrainError};

/// One demonstrated trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Demo {
    /// The demo's label.
    pub name: String,
    /// Positions, in time order.
    pub positions: Vec<Vec<f64>>,
    /// Velocities, same length.
    pub velocities: Vec<Vec<f64>>,
    /// 1-based line of each sample in the source file (0 when generated).
    pub lines: Vec<usize>,
}

/// The demonstrations toward one attractor.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassData {
    /// The class label.
    pub label: String,
    /// Its demos.
    pub demos: Vec<Demo>,
}

impl ClassData {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.demos.iter().map(|d| d.positions.len()).sum()
    }

    /// True if the class has no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The mean of the demos' last points: the default attractor.
    pub fn mean_endpoint(&self, dim: usize) -> Vec<f64> {
        let mut a = vec![0.0; dim];
        let ends: Vec<&Vec<f64>> = self.demos.iter().filter_map(|d| d.positions.last()).collect();
        for e in &ends {
            for i in 0..dim {
                a[i] += e[i] / ends.len() as f64;
            }
        }
        a
    }
}

/// Appends a sample to its demonstration of its class, both made on first appearance.
fn push_sample(classes: &mut Vec<ClassData>, class: &str, demo: &str, x: &[f64], v: &[f64], line: usize) {
    let ci = match classes.iter().position(|c| c.label == class) {
        Some(ci) => ci,
        None => {
            classes.push(ClassData { label: class.to_string(), demos: Vec::new() });
            classes.len() - 1
        }
    };
    let demos = &mut classes[ci].demos;
    let di = match demos.iter().position(|d| d.name == demo) {
        Some(di) => di,
        None => {
            demos.push(Demo { name: demo.to_string(), positions: vec![], velocities: vec![], lines: vec![] });
            demos.len() - 1
        }
    };
    let d = &mut demos[di];
    d.positions.push(x.to_vec());
    d.velocities.push(v.to_vec());
    d.lines.push(line);
}

/// A whole data set.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// State dimension N.
    pub dim: usize,
    /// Classes in order of first appearance.
    pub classes: Vec<ClassData>,
}

impl Dataset {
    /// Total samples.
    pub fn len(&self) -> usize {
        self.classes.iter().map(|c| c.len()).sum()
    }

    /// True if there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Reads and validates a CSV file.
    pub fn load(path: &Path) -> Result<Dataset> {
        let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Parses CSV text; `path` only names the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Dataset> {
        let data_err = |line: usize, msg: String| TrainError::Data { path: path.into(), line, msg };
        let set_err = |msg: String| TrainError::Dataset { path: path.into(), msg };
        let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
        let Some((hline, header)) = lines.next() else {
            return Err(set_err("empty file".into()));
        };
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        if names.len() < 2 || names[0] != "class" || names[1] != "demo" {
            return Err(data_err(
                hline + 1,
                format!("bad header '{}': expected class,demo[,t],x0..,v0..", header.trim()),
            ));
        }
        let has_t = names.get(2) == Some(&"t");
        let first = 2 + has_t as usize;
        let numeric = names.len() - first;
        if numeric == 0 || numeric % 2 != 0 {
            return Err(data_err(
                hline + 1,
                format!("header has {numeric} position/velocity columns; expected 2N (N positions, then N velocities)"),
            ));
        }
        let dim = numeric / 2;
        let mut classes: Vec<ClassData> = Vec::new();
        let mut rows = 0usize;
        for (i, line) in lines {
            let ln = i + 1;
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != names.len() {
                return Err(data_err(ln, format!("expected {} fields, found {}", names.len(), fields.len())));
            }
            let (class, demo) = (fields[0], fields[1]);
            if class.is_empty() || demo.is_empty() {
                return Err(data_err(ln, "empty class or demo label".into()));
            }
            let mut vals = Vec::with_capacity(2 * dim);
            for (f, name) in fields[first..].iter().zip(&names[first..]) {
                let v: f64 = f.parse().map_err(|_| data_err(ln, format!("field '{name}': '{f}' is not a number")))?;
                if !v.is_finite() {
                    return Err(data_err(ln, format!("field '{name}': '{f}' is not finite")));
                }
                vals.push(v);
            }
            if has_t {
                let t = fields[2];
                let tv: f64 = t.parse().map_err(|_| data_err(ln, format!("field 't': '{t}' is not a number")))?;
                if !tv.is_finite() {
                    return Err(data_err(ln, format!("field 't': '{t}' is not finite")));
                }
            }
            push_sample(&mut classes, class, demo, &vals[..dim], &vals[dim..], ln);
            rows += 1;
        }
        if rows == 0 {
            return Err(set_err("no data rows after the header".into()));
        }
        Ok(Dataset { dim, classes })
    }

    /// A data set from arrays in memory (the Python package): `x` and `v` are row-major n×dim,
    /// `labels[i]` the class of row i, `demos[i]` its demonstration (`None`: one demonstration per
    /// class, its rows in order). Classes and demonstrations are taken in order of first
    /// appearance and rows keep their order, as [`Dataset::parse`] does for a file, so the same
    /// rows give the same data set (and the same model) either way. Errors name the array and the
    /// 0-based row.
    pub fn from_arrays(
        dim: usize,
        x: &[f64],
        v: &[f64],
        labels: &[String],
        demos: Option<&[String]>,
    ) -> Result<Dataset> {
        let arr_err = |array: &str, row: usize, msg: String| TrainError::Array { array: array.into(), row, msg };
        let n = labels.len();
        if dim == 0 {
            return Err(TrainError::Parameter("X has 0 columns: each row needs at least one coordinate".into()));
        }
        if x.len() != n * dim || v.len() != n * dim {
            return Err(TrainError::Parameter(format!(
                "X has {} values and V {} values; with {n} labels and dimension {dim} both need {}",
                x.len(),
                v.len(),
                n * dim
            )));
        }
        if let Some(d) = demos {
            if d.len() != n {
                return Err(TrainError::Parameter(format!("demo has {} entries, labels {n}: one per row", d.len())));
            }
        }
        if n == 0 {
            return Err(TrainError::Parameter("no rows: X, V and labels are empty".into()));
        }
        let mut classes: Vec<ClassData> = Vec::new();
        for i in 0..n {
            let (xi, vi) = (&x[i * dim..(i + 1) * dim], &v[i * dim..(i + 1) * dim]);
            for (name, row) in [("X", xi), ("V", vi)] {
                if let Some(c) = row.iter().position(|a| !a.is_finite()) {
                    return Err(arr_err(name, i, format!("column {c}: {} is not finite", row[c])));
                }
            }
            let class = labels[i].as_str();
            if class.is_empty() {
                return Err(arr_err("labels", i, "empty class label".into()));
            }
            let demo = demos.map_or("0", |d| d[i].as_str());
            if demo.is_empty() {
                return Err(arr_err("demo", i, "empty demonstration label".into()));
            }
            push_sample(&mut classes, class, demo, xi, vi, 0);
        }
        Ok(Dataset { dim, classes })
    }

    /// The rows as arrays, the inverse of [`Dataset::from_arrays`]: row-major positions and
    /// velocities, and each row's class and demonstration label (class by class, demonstration by
    /// demonstration, rows in order).
    pub fn to_arrays(&self) -> (Vec<f64>, Vec<f64>, Vec<String>, Vec<String>) {
        let (mut x, mut v, mut labels, mut demos) = (vec![], vec![], vec![], vec![]);
        for c in &self.classes {
            for d in &c.demos {
                for (p, q) in d.positions.iter().zip(&d.velocities) {
                    x.extend_from_slice(p);
                    v.extend_from_slice(q);
                    labels.push(c.label.clone());
                    demos.push(d.name.clone());
                }
            }
        }
        (x, v, labels, demos)
    }

    /// Checks what training needs beyond a well-formed file.
    pub fn validate_for_training(&self, path: &Path) -> Result<()> {
        let set_err = |msg: String| TrainError::Dataset { path: path.into(), msg };
        if self.classes.len() < 2 {
            return Err(set_err(format!(
                "only one class ('{}'): A-SVM needs at least two",
                self.classes.first().map(|c| c.label.as_str()).unwrap_or("")
            )));
        }
        for c in &self.classes {
            if c.len() < 2 {
                return Err(set_err(format!("class '{}' has {} point; needs at least 2", c.label, c.len())));
            }
            let moving = c.demos.iter().flat_map(|d| &d.velocities).any(|v| v.iter().any(|x| *x != 0.0));
            if !moving {
                return Err(set_err(format!("class '{}': all velocities are zero", c.label)));
            }
        }
        Ok(())
    }

    /// Writes the data set as CSV (header `class,demo,x0..,v0..`).
    pub fn to_csv(&self) -> String {
        let mut s = String::from("class,demo");
        for i in 0..self.dim {
            s += &format!(",x{i}");
        }
        for i in 0..self.dim {
            s += &format!(",v{i}");
        }
        s.push('\n');
        for c in &self.classes {
            for d in &c.demos {
                for (p, v) in d.positions.iter().zip(&d.velocities) {
                    s += &format!("{},{}", c.label, d.name);
                    for x in p.iter().chain(v) {
                        s += &format!(",{x}");
                    }
                    s.push('\n');
                }
            }
        }
        s
    }
}
