//! Demonstration data: the CSV format (`docs/data-format.md`), its validating reader and writer.
//!
//! A file has a header row naming its columns: `class`, `demo`, optionally `t`, positions
//! `x0..x{N-1}` and velocities `v0..v{N-1}`, in any order. Columns are taken by name; an unknown
//! column is an error unless ignored by name ([`ReadOptions::ignore`]). With a `t` column the rows
//! of a demonstration are put in time order (two rows at one time are an error); without one they
//! keep the file's order. A demonstration's rows need not be contiguous. Fields follow RFC 4180
//! (quotes, an optional UTF-8 byte-order mark) and are trimmed.
//!
//! The model format's limits are checked here, at the line that breaks them, before any
//! training: N within 1..=6, at most 8 classes, labels of at most 16 bytes, every number within
//! ±1e10, and each class's speeds not vanishingly small against its extent.

use std::path::Path;

use asvm_core::profile::{DIMS, MAX_CLASSES};
use asvm_core::MAGNITUDE_LIMIT;

use crate::error::{Result, TrainError};

/// Options of the CSV reader.
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// Columns to skip (by header name); any other unknown column is an error.
    pub ignore: Vec<String>,
}

/// The smallest ratio of a class's median speed to its extent (the largest distance between two
/// of its positions) that training accepts: below it the base dynamics' fit and the Lyapunov
/// constraint work with numbers near the floating-point floor.
pub const MIN_SPEED_RATIO: f64 = 1e-9;

/// The one CSV reader of the tools (demonstrations, points, starts): RFC 4180 fields (quotes,
/// CRLF or LF line ends), trimmed, rows of any width (checked by the caller, naming the line), and
/// lines starting with `#` skipped as comments. `text` has its byte-order mark removed already
/// ([`strip_bom`]).
pub fn csv_reader(text: &str) -> csv::Reader<&[u8]> {
    csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes())
}

/// `text` without a leading UTF-8 byte-order mark (what Excel writes at the start of "CSV UTF-8").
pub fn strip_bom(text: &str) -> &str {
    text.strip_prefix('\u{feff}').unwrap_or(text)
}

/// `bytes` as UTF-8 text without its byte-order mark, or a [`TrainError::Data`] naming the line
/// of the first invalid byte.
pub fn csv_text<'a>(bytes: &'a [u8], path: &Path) -> Result<&'a str> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()].iter().filter(|b| **b == b'\n').count() + 1;
        TrainError::Data { path: path.into(), line, msg: "not UTF-8 text".into() }
    })?;
    Ok(strip_bom(text))
}

/// The records of CSV text (by [`csv_reader`]) without blank lines (a blank or all-space line
/// reads as one empty field; a line of empty fields, `,,`, is a row), each with its line number,
/// or an error naming the line for malformed CSV ([`TrainError::Csv`]) and for a record that runs
/// over a line end (no field of the tools' files holds a line break: it is an unclosed quote,
/// which the csv crate would otherwise read to the end of the file).
pub fn csv_records(text: &str, path: &Path) -> Result<Vec<(usize, csv::StringRecord)>> {
    let mut rd = csv_reader(text);
    let mut out = vec![];
    loop {
        let mut r = csv::StringRecord::new();
        match rd.read_record(&mut r) {
            Ok(false) => return Ok(out),
            Ok(true) => {}
            Err(e) => {
                let line = e.position().map_or(0, |p| p.line() as usize);
                return Err(TrainError::Csv { path: path.into(), line, source: e });
            }
        }
        // The record's text runs from where the reader stood (before any comment or blank lines
        // it skipped) to where it stands now: its own line, then only comment or blank lines,
        // and its quotes balanced.
        let mut line = r.position().map_or(0, |p| p.line() as usize);
        let start = r.position().map_or(0, |p| p.byte() as usize);
        let raw = text.get(start..rd.position().byte() as usize).unwrap_or("");
        let skipped = |l: &str| l.trim().is_empty() || l.starts_with('#');
        let mut lines = raw.split_inclusive('\n');
        let mut first = "";
        for l in lines.by_ref() {
            if skipped(l) {
                line += 1;
            } else {
                first = l;
                break;
            }
        }
        let one_line = lines.all(skipped);
        if !one_line || first.matches('"').count() % 2 == 1 {
            return Err(TrainError::Data {
                path: path.into(),
                line,
                msg: "a quoted field runs over a line end (a quote not closed?)".into(),
            });
        }
        if !(r.len() == 1 && r[0].is_empty()) {
            out.push((line, r));
        }
    }
}

/// Where each named column is.
struct Columns {
    class: usize,
    demo: usize,
    t: Option<usize>,
    x: Vec<usize>,
    v: Vec<usize>,
    dim: usize,
}

impl Columns {
    fn from_header(h: &csv::StringRecord, ignore: &[String]) -> std::result::Result<Columns, String> {
        let expected = "expected class,demo[,t],x0..x{N-1},v0..v{N-1}";
        let (mut class, mut demo, mut t) = (None, None, None);
        let mut xs: Vec<(usize, usize)> = vec![];
        let mut vs: Vec<(usize, usize)> = vec![];
        let index = |name: &str, p: char| -> Option<usize> {
            let d = name.strip_prefix(p)?;
            let k: usize = d.parse().ok()?;
            (k.to_string() == d).then_some(k)
        };
        for (i, name) in h.iter().enumerate() {
            let slot = match name {
                "class" => &mut class,
                "demo" => &mut demo,
                "t" => &mut t,
                _ => {
                    if let Some(k) = index(name, 'x') {
                        xs.push((k, i));
                    } else if let Some(k) = index(name, 'v') {
                        vs.push((k, i));
                    } else if !ignore.iter().any(|g| g == name) {
                        return Err(format!("unknown column '{name}' ({expected}; --ignore-column '{name}' skips it)"));
                    }
                    continue;
                }
            };
            if slot.replace(i).is_some() {
                return Err(format!("column '{name}' appears twice"));
            }
        }
        let class = class.ok_or_else(|| format!("no 'class' column ({expected})"))?;
        let demo = demo.ok_or_else(|| format!("no 'demo' column ({expected})"))?;
        let columns = |mut c: Vec<(usize, usize)>, p: char| -> std::result::Result<Vec<usize>, String> {
            c.sort();
            for (j, (k, _)) in c.iter().enumerate() {
                if *k != j {
                    return Err(if *k < j {
                        format!("column '{p}{k}' appears twice")
                    } else {
                        format!("column '{p}{j}' is missing ({expected})")
                    });
                }
            }
            Ok(c.into_iter().map(|(_, i)| i).collect())
        };
        let x = columns(xs, 'x')?;
        let v = columns(vs, 'v')?;
        if x.is_empty() {
            return Err(format!("no position columns ({expected})"));
        }
        if x.len() != v.len() {
            return Err(format!("{} position columns but {} velocity columns ({expected})", x.len(), v.len()));
        }
        let dim = x.len();
        if !DIMS.contains(&dim) {
            return Err(format!("N = {dim} position columns: the tools support N = {}..={}", DIMS.start(), DIMS.end()));
        }
        Ok(Columns { class, demo, t, x, v, dim })
    }
}

/// A label must fit the model's label field.
fn check_label(label: &str) -> std::result::Result<(), String> {
    let cap = asvm_core::model::LABEL_CAPACITY;
    if label.len() > cap {
        return Err(format!("the label is {} bytes; a model's labels hold at most {cap}", label.len()));
    }
    Ok(())
}

/// Sorts a demonstration's samples by their times `t` (stable); two samples at one time are an
/// error naming the later line.
fn order_by_time(d: &mut Demo, t: &[f64]) -> std::result::Result<(), (usize, String)> {
    let mut idx: Vec<usize> = (0..t.len()).collect();
    idx.sort_by(|a, b| t[*a].total_cmp(&t[*b]));
    for w in idx.windows(2) {
        if t[w[0]] == t[w[1]] {
            let (a, b) = (d.lines[w[0]].min(d.lines[w[1]]), d.lines[w[0]].max(d.lines[w[1]]));
            return Err((b, format!("two samples at t = {} (lines {a} and {b})", t[w[0]])));
        }
    }
    d.positions = idx.iter().map(|i| d.positions[*i].clone()).collect();
    d.velocities = idx.iter().map(|i| d.velocities[*i].clone()).collect();
    d.lines = idx.iter().map(|i| d.lines[*i]).collect();
    Ok(())
}

/// A class whose speeds are vanishingly small against its extent is refused (see
/// [`MIN_SPEED_RATIO`]).
fn check_speed_scale(c: &ClassData) -> std::result::Result<(), String> {
    let pts: Vec<&Vec<f64>> = c.demos.iter().flat_map(|d| &d.positions).collect();
    let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
    let (mut lo, mut hi) = (pts[0].clone(), pts[0].clone());
    for p in &pts {
        for k in 0..p.len() {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let extent = norm(&lo.iter().zip(&hi).map(|(a, b)| b - a).collect::<Vec<_>>());
    let mut speeds: Vec<f64> =
        c.demos.iter().flat_map(|d| &d.velocities).map(|v| norm(v)).filter(|s| *s > 0.0).collect();
    if speeds.is_empty() || extent == 0.0 {
        return Ok(()); // every velocity zero, or one point: refused with its own message later
    }
    speeds.sort_by(f64::total_cmp);
    let median = speeds[speeds.len() / 2];
    if median < MIN_SPEED_RATIO * extent {
        return Err(format!(
            "the median speed {median:.3e} is {:.1e} times the extent of the positions {extent:.3e}; \
             at least {MIN_SPEED_RATIO:e} is needed: rescale time (velocity units)",
            median / extent
        ));
    }
    Ok(())
}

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

    /// The mean of the demos' last points: the default attractor. When every demo ends at the
    /// same point (recorded demonstrations at rest on their target), that point exactly: a mean
    /// rounded one ulp away would put the attractor beside the samples resting on it.
    pub fn mean_endpoint(&self, dim: usize) -> Vec<f64> {
        let mut a = vec![0.0; dim];
        let ends: Vec<&Vec<f64>> = self.demos.iter().filter_map(|d| d.positions.last()).collect();
        if let Some(first) = ends.first() {
            if first.len() == dim && ends.iter().all(|e| e == first) {
                return first.to_vec();
            }
        }
        for e in &ends {
            for i in 0..dim {
                a[i] += e[i] / ends.len() as f64;
            }
        }
        a
    }
}

/// Checks a class label seen for the first time against the model's limits (label bytes,
/// [`MAX_CLASSES`]), given the classes so far.
fn check_new_class(classes: &[ClassData], class: &str) -> std::result::Result<(), String> {
    check_label(class).map_err(|m| format!("class '{class}': {m}"))?;
    if classes.len() == MAX_CLASSES {
        return Err(format!(
            "class '{class}' is class {}: a model holds at most {MAX_CLASSES} (classes {})",
            MAX_CLASSES + 1,
            classes.iter().map(|c| format!("'{}'", c.label)).collect::<Vec<_>>().join(", ")
        ));
    }
    Ok(())
}

/// Appends a sample to its demonstration of its class, both made on first appearance; returns
/// the class's and the demonstration's index.
fn push_sample(
    classes: &mut Vec<ClassData>,
    class: &str,
    demo: &str,
    x: &[f64],
    v: &[f64],
    line: usize,
) -> (usize, usize) {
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
    (ci, di)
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

    /// Reads and validates a CSV file (the format of `docs/data-format.md`).
    pub fn load(path: &Path) -> Result<Dataset> {
        Self::load_with(path, &ReadOptions::default())
    }

    /// [`Dataset::load`] with options.
    pub fn load_with(path: &Path, o: &ReadOptions) -> Result<Dataset> {
        let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, e))?;
        let text = csv_text(&bytes, path)?;
        Self::parse_with(text, path, o)
    }

    /// Parses CSV text; `path` only names the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Dataset> {
        Self::parse_with(text, path, &ReadOptions::default())
    }

    /// [`Dataset::parse`] with options.
    pub fn parse_with(text: &str, path: &Path, o: &ReadOptions) -> Result<Dataset> {
        let data_err = |line: usize, msg: String| TrainError::Data { path: path.into(), line, msg };
        let set_err = |msg: String| TrainError::Dataset { path: path.into(), msg };
        let text = strip_bom(text);
        let mut records = csv_records(text, path)?.into_iter();
        let Some((hline, header)) = records.next() else {
            return Err(set_err("empty file".into()));
        };
        let cols = Columns::from_header(&header, &o.ignore).map_err(|m| data_err(hline, m))?;
        let dim = cols.dim;
        let mut classes: Vec<ClassData> = Vec::new();
        let mut times: Vec<Vec<Vec<f64>>> = Vec::new();
        let mut class_lines: Vec<usize> = Vec::new();
        let mut rows = 0usize;
        let mut x = vec![0.0; dim];
        let mut v = vec![0.0; dim];
        for (ln, r) in records {
            if r.len() != header.len() {
                return Err(data_err(ln, format!("expected {} fields, found {}", header.len(), r.len())));
            }
            let (class, demo) = (&r[cols.class], &r[cols.demo]);
            if class.is_empty() || demo.is_empty() {
                return Err(data_err(ln, "empty class or demo label".into()));
            }
            let number = |i: usize| -> Result<f64> {
                let (f, name, col) = (&r[i], &header[i], i + 1);
                let v: f64 =
                    f.parse().map_err(|_| data_err(ln, format!("column {col} ('{name}'): '{f}' is not a number")))?;
                if !v.is_finite() {
                    return Err(data_err(ln, format!("column {col} ('{name}'): '{f}' is not finite")));
                }
                if v.abs() > MAGNITUDE_LIMIT {
                    return Err(data_err(
                        ln,
                        format!(
                            "column {col} ('{name}'): {f} exceeds {MAGNITUDE_LIMIT:e} in magnitude, the model format's limit: \
                             rescale the data (other units)"
                        ),
                    ));
                }
                Ok(v)
            };
            for k in 0..dim {
                x[k] = number(cols.x[k])?;
                v[k] = number(cols.v[k])?;
            }
            let t = cols.t.map(number).transpose()?;
            if !classes.iter().any(|c| c.label == class) {
                check_new_class(&classes, class).map_err(|m| data_err(ln, m))?;
                class_lines.push(ln);
            }
            let (ci, di) = push_sample(&mut classes, class, demo, &x, &v, ln);
            times.resize_with(classes.len(), Vec::new);
            times[ci].resize_with(classes[ci].demos.len(), Vec::new);
            if let Some(t) = t {
                times[ci][di].push(t);
            }
            rows += 1;
        }
        if rows == 0 {
            return Err(set_err("no data rows after the header".into()));
        }
        if cols.t.is_some() {
            for (c, ct) in classes.iter_mut().zip(&times) {
                for (d, t) in c.demos.iter_mut().zip(ct) {
                    order_by_time(d, t)
                        .map_err(|(line, m)| data_err(line, format!("class '{}' demo '{}': {m}", c.label, d.name)))?;
                }
            }
        }
        let ds = Dataset { dim, classes };
        for (c, ln) in ds.classes.iter().zip(&class_lines) {
            check_speed_scale(c).map_err(|m| data_err(*ln, format!("class '{}': {m}", c.label)))?;
        }
        Ok(ds)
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
        if !DIMS.contains(&dim) {
            return Err(TrainError::Parameter(format!(
                "X has {dim} columns (dimension {dim}): the tools support dimensions {}..={}",
                DIMS.start(),
                DIMS.end()
            )));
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
                if let Some(c) = row.iter().position(|a| a.abs() > MAGNITUDE_LIMIT) {
                    return Err(arr_err(
                        name,
                        i,
                        format!("column {c}: {} exceeds {MAGNITUDE_LIMIT:e} in magnitude, the model format's limit: rescale the data", row[c]),
                    ));
                }
            }
            let class = labels[i].as_str();
            if class.is_empty() {
                return Err(arr_err("labels", i, "empty class label".into()));
            }
            if !classes.iter().any(|c| c.label == class) {
                check_new_class(&classes, class).map_err(|m| arr_err("labels", i, m))?;
            }
            let demo = demos.map_or("0", |d| d[i].as_str());
            if demo.is_empty() {
                return Err(arr_err("demo", i, "empty demonstration label".into()));
            }
            push_sample(&mut classes, class, demo, xi, vi, 0);
        }
        for c in &classes {
            check_speed_scale(c).map_err(|m| TrainError::Parameter(format!("class '{}': {m}", c.label)))?;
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
