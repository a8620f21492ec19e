//! The analysis figures, PNG or SVG by the file's extension ([`super::figure`]):
//! - [`plot_flow_2d`] (`flow.png`): max_m h_m as a colour map, region borders as contours of
//!   h_m − max_{k≠m} h_k = 0 ([`super::contour`]), evenly spaced streamlines of the modulated
//!   field ([`super::streamline`]), demonstrations, support vectors, attractors, a class label
//!   in every region;
//! - [`plot_planes`] (`planes_LABEL.png`): the same on the three coordinate planes through a
//!   point of a 3-D model, equal aspect, one colour scale;
//! - [`plot_3d`] (`trajectories_3d.png`): simulated trajectories and demonstrations in 3-D with
//!   the region borders on a stack of horizontal slices;
//! - [`plot_gridsearch`] (`gridsearch.png`): e_m against σ, mean ± std over the folds, with the
//!   flow criteria that choose σ and the chosen σ.
//!
//! Every legend lists only what is drawn.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::element::{DashedPathElement, Drawable, PointCollection};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters_backend::{BackendCoord, DrawingErrorKind};
use rayon::prelude::*;

use super::contour::{contour, Grid};
use super::figure::{layout, render, Area, Canvas, DrawResult};
use super::gridsearch::{FlowOptions, FlowScore, GridSearch};
use super::streamline::{even_streamlines, StreamOptions};
use super::{Field, Trajectory};
use crate::data::Dataset;
use crate::error::Result;

pub use super::figure::{register_font, Format};

/// Class colours.
pub fn palette(i: usize) -> RGBColor {
    const P: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
    ];
    P[i % P.len()]
}

/// A viridis-like colour map, t ∈ [0, 1].
pub fn colormap(t: f64) -> RGBColor {
    const A: [(f64, f64, f64); 5] =
        [(68.0, 1.0, 84.0), (59.0, 82.0, 139.0), (33.0, 145.0, 140.0), (94.0, 201.0, 98.0), (253.0, 231.0, 37.0)];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 } * (A.len() - 1) as f64;
    let i = (t.floor() as usize).min(A.len() - 2);
    let u = t - i as f64;
    let l = |a: f64, b: f64| (a + u * (b - a)).round() as u8;
    RGBColor(l(A[i].0, A[i + 1].0), l(A[i].1, A[i + 1].1), l(A[i].2, A[i + 1].2))
}

/// A number in at most 4 significant digits, trailing zeros dropped (0.79999995 → "0.8").
pub fn num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let digits = (3 - v.abs().log10().floor() as i32).clamp(0, 12) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn text_at(size: f64, c: &RGBColor, h: HPos, v: VPos) -> TextStyle<'static> {
    TextStyle { font: ("sans-serif", size).into_font(), color: c.to_backend_color(), pos: Pos::new(h, v) }
}

const DARK: RGBColor = RGBColor(25, 25, 25);
const BORDER: RGBColor = RGBColor(15, 15, 15);
const SPURIOUS: RGBColor = RGBColor(255, 0, 255);

/// An RGB image drawn with its upper-left corner at a data coordinate.
struct Image {
    corner: (f64, f64),
    size: (u32, u32),
    rgb: Vec<u8>,
}

impl<'a> PointCollection<'a, (f64, f64)> for &'a Image {
    type Point = &'a (f64, f64);
    type IntoIter = std::iter::Once<&'a (f64, f64)>;
    fn point_iter(self) -> Self::IntoIter {
        std::iter::once(&self.corner)
    }
}

impl<DB: DrawingBackend> Drawable<DB> for Image {
    fn draw<I: Iterator<Item = BackendCoord>>(
        &self,
        mut pos: I,
        backend: &mut DB,
        _: (u32, u32),
    ) -> std::result::Result<(), DrawingErrorKind<DB::ErrorType>> {
        match pos.next() {
            Some(p) => backend.blit_bitmap(p, self.size, &self.rgb),
            None => Ok(()),
        }
    }
}

/// The symbol of a legend entry.
#[derive(Debug, Clone, PartialEq)]
enum Sym {
    Line(RGBAColor, u32),
    Dashed(RGBAColor, u32),
    Band(RGBAColor),
    Alpha(RGBColor),
    Beta(RGBColor),
    Attractor,
    Spurious,
}

type Legend = Vec<(Sym, String)>;

fn add(l: &mut Legend, s: Sym, label: impl Into<String>) {
    let label = label.into();
    if !l.iter().any(|(_, t)| *t == label) {
        l.push((s, label));
    }
}

/// Draws marker `s` centred at pixel `p` of `area`.
fn marker(area: &Area, p: (i32, i32), s: &Sym) -> DrawResult {
    let (x, y) = p;
    match s {
        Sym::Line(c, w) => area.draw(&PathElement::new(vec![(x - 12, y), (x + 12, y)], c.stroke_width(*w)))?,
        Sym::Dashed(c, w) => {
            area.draw(&DashedPathElement::new(vec![(x - 12, y), (x + 12, y)], 5, 3, c.stroke_width(*w)))?
        }
        Sym::Band(c) => area.draw(&Rectangle::new([(x - 12, y - 6), (x + 12, y + 6)], c.filled()))?,
        Sym::Alpha(c) => {
            area.draw(&Circle::new((x, y), 4, c.filled()))?;
            area.draw(&Circle::new((x, y), 4, BLACK.stroke_width(1)))?;
        }
        Sym::Beta(c) => {
            let tri = |r: i32| vec![(x, y - r), (x + r * 87 / 100, y + r / 2), (x - r * 87 / 100, y + r / 2)];
            area.draw(&Polygon::new(tri(7), BLACK.filled()))?;
            area.draw(&Polygon::new(tri(5), c.filled()))?;
        }
        Sym::Attractor => {
            area.draw(&Circle::new((x, y), 7, BLACK.filled()))?;
            area.draw(&Circle::new((x, y), 3, WHITE.filled()))?;
        }
        Sym::Spurious => {
            let st = SPURIOUS.stroke_width(3);
            area.draw(&PathElement::new(vec![(x - 6, y - 6), (x + 6, y + 6)], st))?;
            area.draw(&PathElement::new(vec![(x - 6, y + 6), (x + 6, y - 6)], st))?;
        }
    }
    Ok(())
}

/// A legend box with its upper-left corner at `at` (pixels of `area`), `width` wide; returns
/// its height.
fn draw_legend(
    area: &Area,
    at: (i32, i32),
    width: i32,
    entries: &Legend,
    size: f64,
) -> std::result::Result<i32, Box<dyn std::error::Error>> {
    if entries.is_empty() {
        return Ok(0);
    }
    let row = (size * 1.45).ceil() as i32;
    // Long labels wrap at spaces to the box width.
    let max_w = (width - 44) as f32;
    let mut lines: Vec<(Option<&Sym>, String)> = vec![];
    for (s, label) in entries {
        let mut cur = String::new();
        let mut first = true;
        for word in label.split(' ') {
            let cand = if cur.is_empty() { word.to_string() } else { format!("{cur} {word}") };
            if layout(&cand, size).width > max_w && !cur.is_empty() {
                lines.push((first.then_some(s), std::mem::take(&mut cur)));
                first = false;
                cur = word.to_string();
            } else {
                cur = cand;
            }
        }
        lines.push((first.then_some(s), cur));
    }
    let h = row * lines.len() as i32 + 10;
    area.draw(&Rectangle::new([at, (at.0 + width, at.1 + h)], WHITE.mix(0.92).filled()))?;
    area.draw(&Rectangle::new([at, (at.0 + width, at.1 + h)], RGBColor(120, 120, 120).stroke_width(1)))?;
    for (k, (s, label)) in lines.iter().enumerate() {
        let y = at.1 + 5 + row * k as i32 + row / 2;
        if let Some(s) = s {
            marker(area, (at.0 + 20, y), s)?;
        }
        area.draw(&Text::new(label.clone(), (at.0 + 38, y), text_at(size, &DARK, HPos::Left, VPos::Center)))?;
    }
    Ok(h)
}

/// A vertical colour bar for `lo..hi` in `rect` (pixels of `area`), titled.
fn colour_bar(area: &Area, rect: ((i32, i32), (i32, i32)), lo: f64, hi: f64, title: &str) -> DrawResult {
    let ((x0, y0), (x1, y1)) = rect;
    area.draw(&Text::new(title.to_string(), (x0, y0 - 12), text_at(15.0, &DARK, HPos::Left, VPos::Bottom)))?;
    let n = (y1 - y0).max(1);
    for k in 0..n {
        let t = 1.0 - (k as f64 + 0.5) / n as f64;
        area.draw(&Rectangle::new([(x0, y0 + k), (x1, y0 + k)], colormap(t).filled()))?;
    }
    area.draw(&Rectangle::new([(x0, y0), (x1, y1)], DARK.stroke_width(1)))?;
    for v in ticks(lo, hi, 7) {
        let y = y1 - ((v - lo) / (hi - lo) * (y1 - y0) as f64).round() as i32;
        area.draw(&PathElement::new(vec![(x1, y), (x1 + 5, y)], DARK.stroke_width(1)))?;
        area.draw(&Text::new(num(v), (x1 + 8, y), text_at(13.0, &DARK, HPos::Left, VPos::Center)))?;
    }
    Ok(())
}

/// About `n` round tick values within `lo..=hi`.
fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(hi > lo) || !lo.is_finite() || !hi.is_finite() {
        return vec![];
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let p = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0].iter().map(|m| m * p).find(|s| *s >= raw).unwrap_or(10.0 * p);
    let mut v = (lo / step).ceil() * step;
    let mut out = vec![];
    while v <= hi + 1e-9 * step {
        out.push(if v.abs() < 1e-12 * step { 0.0 } else { v });
        v += step;
    }
    out
}

/// Expands `lo..hi` about its centre so that one data unit is as many pixels along x as along y
/// on a plotting area of `px` pixels.
fn equal_aspect(lo: (f64, f64), hi: (f64, f64), px: (u32, u32)) -> ((f64, f64), (f64, f64)) {
    let (w, h) = (px.0.max(1) as f64, px.1.max(1) as f64);
    let upp = ((hi.0 - lo.0) / w).max((hi.1 - lo.1) / h);
    let (cx, cy) = (0.5 * (lo.0 + hi.0), 0.5 * (lo.1 + hi.1));
    ((cx - 0.5 * upp * w, cy - 0.5 * upp * h), (cx + 0.5 * upp * w, cy + 0.5 * upp * h))
}

/// Title and subtitle at the top of `root`; returns the area below them.
fn headed<'a>(
    root: &Area<'a>,
    title: &str,
    subtitle: &str,
) -> std::result::Result<Area<'a>, Box<dyn std::error::Error>> {
    let w = root.dim_in_pixel().0 as i32;
    root.draw(&Text::new(title.to_string(), (w / 2, 10), text_at(22.0, &DARK, HPos::Center, VPos::Top)))?;
    let mut top = 42;
    if !subtitle.is_empty() {
        root.draw(&Text::new(
            subtitle.to_string(),
            (w / 2, 40),
            text_at(15.0, &RGBColor(70, 70, 70), HPos::Center, VPos::Top),
        ))?;
        top = 64;
    }
    Ok(root.split_vertically(top).1)
}

/// A 2-D slice through the state space: axes (i, j), the other coordinates fixed.
#[derive(Debug, Clone)]
pub struct Slice {
    /// The plotted axes.
    pub axes: (usize, usize),
    /// The full point whose other coordinates are held.
    pub fixed: Vec<f64>,
    /// Lower corner (axis i, axis j).
    pub lo: (f64, f64),
    /// Upper corner.
    pub hi: (f64, f64),
    /// Title.
    pub title: String,
}

impl Slice {
    fn point(&self, a: f64, b: f64) -> Vec<f64> {
        let mut x = self.fixed.clone();
        x[self.axes.0] = a;
        x[self.axes.1] = b;
        x
    }
}

/// What to overlay on a flow map besides the field itself.
#[derive(Default)]
pub struct Overlay<'a> {
    /// Demonstrations.
    pub data: Option<&'a Dataset>,
    /// Spurious attractors found.
    pub spurious: Vec<Vec<f64>>,
    /// Only draw data and support vectors within this distance of the slice (None: all).
    pub near: Option<f64>,
    /// The upper bound C of the fit, for the subtitle (None: not known).
    pub c: Option<f64>,
}

fn in_plane(s: &Slice, p: &[f64], near: Option<f64>) -> bool {
    match near {
        None => true,
        Some(r) => p.iter().enumerate().all(|(k, v)| k == s.axes.0 || k == s.axes.1 || (v - s.fixed[k]).abs() <= r),
    }
}

/// The field on a slice's grid nodes: every class's h, and the in-plane speed.
struct SliceGrid {
    nx: usize,
    ny: usize,
    lo: (f64, f64),
    hi: (f64, f64),
    classes: usize,
    h: Vec<f64>,
    speed: Vec<f64>,
}

impl SliceGrid {
    fn eval(f: &dyn Field, s: &Slice, nx: usize, ny: usize) -> SliceGrid {
        let mc = f.classes();
        let proto = Grid { nx, ny, lo: s.lo, hi: s.hi, values: vec![] };
        let rows: Vec<(Vec<f64>, f64)> = (0..nx * ny)
            .into_par_iter()
            .map(|k| {
                let (a, b) = proto.node(k % nx, k / nx);
                match f.eval(&s.point(a, b)) {
                    Some(e) if e.h.iter().all(|v| v.is_finite()) => {
                        let (u, v) = (e.velocity[s.axes.0], e.velocity[s.axes.1]);
                        (e.h, (u * u + v * v).sqrt())
                    }
                    _ => (vec![f64::NAN; mc], f64::NAN),
                }
            })
            .collect();
        let mut h = Vec::with_capacity(nx * ny * mc);
        let mut speed = Vec::with_capacity(nx * ny);
        for (hv, sp) in rows {
            h.extend(hv);
            speed.push(sp);
        }
        SliceGrid { nx, ny, lo: s.lo, hi: s.hi, classes: mc, h, speed }
    }

    fn max_h(&self, k: usize) -> f64 {
        self.h[k * self.classes..(k + 1) * self.classes].iter().copied().fold(f64::NAN, f64::max)
    }

    fn winner(&self, k: usize) -> Option<usize> {
        let hs = &self.h[k * self.classes..(k + 1) * self.classes];
        (0..self.classes).filter(|m| hs[*m].is_finite()).max_by(|a, b| hs[*a].total_cmp(&hs[*b]))
    }

    fn range(&self) -> (f64, f64) {
        let v: Vec<f64> = (0..self.nx * self.ny).map(|k| self.max_h(k)).filter(|v| v.is_finite()).collect();
        (v.iter().copied().fold(f64::INFINITY, f64::min), v.iter().copied().fold(f64::NEG_INFINITY, f64::max))
    }

    /// Bilinear interpolation of every class's h at (a, b).
    fn interp(&self, a: f64, b: f64) -> Vec<f64> {
        let fx = ((a - self.lo.0) / (self.hi.0 - self.lo.0) * (self.nx - 1) as f64).clamp(0.0, (self.nx - 1) as f64);
        let fy = ((b - self.lo.1) / (self.hi.1 - self.lo.1) * (self.ny - 1) as f64).clamp(0.0, (self.ny - 1) as f64);
        let (i, j) = ((fx.floor() as usize).min(self.nx - 2), (fy.floor() as usize).min(self.ny - 2));
        let (u, v) = (fx - i as f64, fy - j as f64);
        let at = |i: usize, j: usize, m: usize| self.h[(i + self.nx * j) * self.classes + m];
        (0..self.classes)
            .map(|m| {
                (1.0 - u) * (1.0 - v) * at(i, j, m)
                    + u * (1.0 - v) * at(i + 1, j, m)
                    + u * v * at(i + 1, j + 1, m)
                    + (1.0 - u) * v * at(i, j + 1, m)
            })
            .collect()
    }

    /// The borders of region m (h_m − max_{k≠m} h_k = 0), each border between two regions once:
    /// the stretches of m's border whose neighbour region has a larger index.
    fn borders(&self) -> Vec<Vec<(f64, f64)>> {
        let mut out = vec![];
        if self.classes < 2 {
            return out;
        }
        for m in 0..self.classes {
            let values = (0..self.nx * self.ny)
                .map(|k| {
                    let hs = &self.h[k * self.classes..(k + 1) * self.classes];
                    let other = (0..self.classes).filter(|q| *q != m).map(|q| hs[q]).fold(f64::NEG_INFINITY, f64::max);
                    hs[m] - other
                })
                .collect();
            let g = Grid { nx: self.nx, ny: self.ny, lo: self.lo, hi: self.hi, values };
            for line in contour(&g, 0.0) {
                let mut run: Vec<(f64, f64)> = vec![];
                for w in line.windows(2) {
                    let mid = (0.5 * (w[0].0 + w[1].0), 0.5 * (w[0].1 + w[1].1));
                    let hs = self.interp(mid.0, mid.1);
                    let next = (0..self.classes).filter(|q| *q != m).max_by(|a, b| hs[*a].total_cmp(&hs[*b]));
                    if next.is_some_and(|q| q > m) {
                        if run.is_empty() {
                            run.push(w[0]);
                        }
                        run.push(w[1]);
                    } else if run.len() > 1 {
                        out.push(std::mem::take(&mut run));
                    } else {
                        run.clear();
                    }
                }
                if run.len() > 1 {
                    out.push(run);
                }
            }
        }
        out
    }

    /// One label position per connected region of at least 1 % of the nodes: the node farthest
    /// from the region's border, the plot's edge (chamfer distance) and the `obstacles` (what
    /// else is drawn there: demonstrations, attractors).
    fn label_spots(&self, obstacles: &[(f64, f64)]) -> Vec<(usize, (f64, f64))> {
        let step = obstacles.len().div_ceil(400).max(1);
        let obst: Vec<(f64, f64)> = obstacles
            .iter()
            .step_by(step)
            .map(|p| {
                (
                    (p.0 - self.lo.0) / (self.hi.0 - self.lo.0) * (self.nx - 1) as f64,
                    (p.1 - self.lo.1) / (self.hi.1 - self.lo.1) * (self.ny - 1) as f64,
                )
            })
            .collect();
        let (nx, ny) = (self.nx, self.ny);
        let win: Vec<Option<usize>> = (0..nx * ny).map(|k| self.winner(k)).collect();
        let mut comp = vec![usize::MAX; nx * ny];
        let mut out = vec![];
        for start in 0..nx * ny {
            if comp[start] != usize::MAX || win[start].is_none() {
                continue;
            }
            let id = start;
            let mut stack = vec![start];
            let mut members = vec![];
            comp[start] = id;
            while let Some(k) = stack.pop() {
                members.push(k);
                let (i, j) = (k % nx, k / nx);
                let mut nb = vec![];
                if i > 0 {
                    nb.push(k - 1);
                }
                if i + 1 < nx {
                    nb.push(k + 1);
                }
                if j > 0 {
                    nb.push(k - nx);
                }
                if j + 1 < ny {
                    nb.push(k + nx);
                }
                for q in nb {
                    if comp[q] == usize::MAX && win[q] == win[start] {
                        comp[q] = id;
                        stack.push(q);
                    }
                }
            }
            if members.len() * 100 < nx * ny {
                continue;
            }
            // Chamfer distance to the outside of this component (the edge counts as outside).
            let mut d = vec![f64::INFINITY; nx * ny];
            for &k in &members {
                let (i, j) = (k % nx, k / nx);
                if i == 0 || j == 0 || i + 1 == nx || j + 1 == ny {
                    d[k] = 1.0;
                }
            }
            let inside = |k: usize| comp[k] == id;
            for k in 0..nx * ny {
                if !inside(k) {
                    d[k] = 0.0;
                }
            }
            let s2 = std::f64::consts::SQRT_2;
            for j in 0..ny {
                for i in 0..nx {
                    let k = i + nx * j;
                    let mut v = d[k];
                    if i > 0 {
                        v = v.min(d[k - 1] + 1.0);
                    }
                    if j > 0 {
                        v = v.min(d[k - nx] + 1.0);
                        if i > 0 {
                            v = v.min(d[k - nx - 1] + s2);
                        }
                        if i + 1 < nx {
                            v = v.min(d[k - nx + 1] + s2);
                        }
                    }
                    d[k] = v;
                }
            }
            for j in (0..ny).rev() {
                for i in (0..nx).rev() {
                    let k = i + nx * j;
                    let mut v = d[k];
                    if i + 1 < nx {
                        v = v.min(d[k + 1] + 1.0);
                    }
                    if j + 1 < ny {
                        v = v.min(d[k + nx] + 1.0);
                        if i + 1 < nx {
                            v = v.min(d[k + nx + 1] + s2);
                        }
                        if i > 0 {
                            v = v.min(d[k + nx - 1] + s2);
                        }
                    }
                    d[k] = v;
                }
            }
            let score = |k: usize| {
                let (i, j) = ((k % nx) as f64, (k / nx) as f64);
                let o =
                    obst.iter().map(|p| ((p.0 - i).powi(2) + (p.1 - j).powi(2)).sqrt()).fold(f64::INFINITY, f64::min);
                d[k].min(o)
            };
            let cands: Vec<usize> =
                members.iter().copied().filter(|k| (k % nx) % 2 == 0 && (k / nx) % 2 == 0).collect();
            let cands = if cands.is_empty() { members.clone() } else { cands };
            if let Some(&best) = cands.iter().max_by(|a, b| score(**a).total_cmp(&score(**b))) {
                let g = Grid { nx, ny, lo: self.lo, hi: self.hi, values: vec![] };
                if let Some(m) = win[best] {
                    out.push((m, g.node(best % nx, best / nx)));
                }
            }
        }
        out
    }
}

type Polyline = Vec<(f64, f64)>;

/// (σ, mean, std).
type MeanStd = (f64, f64, f64);

/// A flow criterion in the grid-search figure: name, colour, threshold, its relation, value.
type Metric<'a> = (&'a str, RGBColor, f64, &'a str, Box<dyn Fn(&FlowScore) -> f64>);

type Chart2<'a, 'b> = ChartContext<'a, Canvas<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws one slice into `area` with the colour scale `scale`; returns the legend entries of
/// what it drew.
/// The chart of a slice on `area` (below its title line when it has one).
fn slice_chart<'a, 'b>(
    area: &'a Area<'b>,
    s: &Slice,
) -> std::result::Result<Chart2<'a, 'b>, Box<dyn std::error::Error>> {
    Ok(ChartBuilder::on(area)
        .margin(8)
        .x_label_area_size(42)
        .y_label_area_size(58)
        .build_cartesian_2d(s.lo.0..s.hi.0, s.lo.1..s.hi.1)?)
}

/// The area under a slice's title line.
fn under_title<'b>(area: &Area<'b>, s: &Slice) -> Area<'b> {
    if s.title.is_empty() {
        area.clone()
    } else {
        area.split_vertically(28).1
    }
}

/// `s` with its ranges widened about their centres for equal aspect on `area`.
fn fit_slice(area: &Area, s: &Slice) -> std::result::Result<Slice, Box<dyn std::error::Error>> {
    let a = under_title(area, s);
    let px = slice_chart(&a, s)?.plotting_area().dim_in_pixel();
    let (lo, hi) = equal_aspect(s.lo, s.hi, px);
    Ok(Slice { lo, hi, ..s.clone() })
}

/// Grid nodes along the axes of `s` for about `n` along the longer one.
fn grid_dims(s: &Slice, n: usize) -> (usize, usize) {
    let (rx, ry) = (s.hi.0 - s.lo.0, s.hi.1 - s.lo.1);
    if rx >= ry {
        (n, ((n as f64) * ry / rx).ceil().max(3.0) as usize)
    } else {
        (((n as f64) * rx / ry).ceil().max(3.0) as usize, n)
    }
}

fn draw_slice(
    area: &Area,
    f: &dyn Field,
    s: &Slice,
    grid: &SliceGrid,
    ov: &Overlay,
    scale: (f64, f64),
) -> std::result::Result<Legend, Box<dyn std::error::Error>> {
    let mut legend = Legend::new();
    let (ai, aj) = s.axes;
    if !s.title.is_empty() {
        let w = area.dim_in_pixel().0 as i32;
        area.draw(&Text::new(s.title.clone(), (w / 2, 6), text_at(17.0, &DARK, HPos::Center, VPos::Top)))?;
    }
    let plot_area = under_title(area, s);
    let mut chart = slice_chart(&plot_area, s)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(format!("x{ai}"))
        .y_desc(format!("x{aj}"))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()?;
    // The colour map, one pixel at a time, h interpolated between the grid's nodes.
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    let (w, h) = ((xr.end - xr.start).max(1) as u32, (yr.end - yr.start).max(1) as u32);
    let (hmin, hmax) = scale;
    let rgb: Vec<u8> = (0..(w * h) as usize)
        .into_par_iter()
        .flat_map_iter(|k| {
            let (px, py) = ((k % w as usize) as f64, (k / w as usize) as f64);
            let a = s.lo.0 + (px + 0.5) / w as f64 * (s.hi.0 - s.lo.0);
            let b = s.hi.1 - (py + 0.5) / h as f64 * (s.hi.1 - s.lo.1);
            let v = grid.interp(a, b).into_iter().fold(f64::NAN, f64::max);
            let c = if v.is_finite() { colormap((v - hmin) / (hmax - hmin)) } else { RGBColor(200, 200, 200) };
            [c.0, c.1, c.2]
        })
        .collect();
    chart.plotting_area().draw(&Image { corner: (s.lo.0, s.hi.1), size: (w, h), rgb })?;
    // Region borders.
    let borders = grid.borders();
    if !borders.is_empty() {
        for b in borders {
            chart.draw_series(std::iter::once(PathElement::new(b, BORDER.stroke_width(2))))?;
        }
        add(&mut legend, Sym::Line(BORDER.to_rgba(), 2), "region border h_m = max_{k≠m} h_k");
    }
    // Streamlines of the modulated field, in the plane.
    let sinks: Vec<(f64, f64)> = (0..f.classes())
        .map(|m| f.attractor(m))
        .filter(|a| in_plane(s, a, Some(ov.near.unwrap_or(0.0).max(1e-9 * (s.hi.0 - s.lo.0)))) || f.dim() == 2)
        .map(|a| (a[ai], a[aj]))
        .collect();
    let mut speeds: Vec<f64> = grid.speed.iter().copied().filter(|v| v.is_finite()).collect();
    speeds.sort_by(f64::total_cmp);
    let median = speeds.get(speeds.len() / 2).copied().unwrap_or(1.0);
    let ext = (s.hi.0 - s.lo.0).max(s.hi.1 - s.lo.1);
    let px_per_unit = w as f64 / (s.hi.0 - s.lo.0);
    let sep = (22.0 / px_per_unit).max(ext / 60.0);
    let mut so = StreamOptions::new(s.lo, s.hi, sep, 1e-3 * median);
    so.sinks = sinks;
    so.sink_radius = 0.45 * sep;
    let field = |a: f64, b: f64| -> Option<(f64, f64)> {
        let e = f.eval(&s.point(a, b))?;
        let (u, v) = (e.velocity[ai], e.velocity[aj]);
        (u.is_finite() && v.is_finite()).then_some((u, v))
    };
    let lines = even_streamlines(&field, &so);
    let white = RGBColor(255, 255, 255).mix(0.85);
    for l in &lines {
        chart.draw_series(std::iter::once(PathElement::new(l.points.clone(), white.stroke_width(1))))?;
        // Arrowheads every 5 separations (one in the middle of a shorter line).
        let len = l.length();
        let mut marks = vec![];
        if len < 5.0 * sep {
            marks.push(0.5 * len);
        } else {
            let mut t = 2.5 * sep;
            while t < len - sep {
                marks.push(t);
                t += 5.0 * sep;
            }
        }
        let mut acc = 0.0;
        let mut mi = 0;
        for wdw in l.points.windows(2) {
            let d = ((wdw[1].0 - wdw[0].0).powi(2) + (wdw[1].1 - wdw[0].1).powi(2)).sqrt();
            while mi < marks.len() && acc + d >= marks[mi] {
                let p0 = chart.backend_coord(&wdw[0]);
                let p1 = chart.backend_coord(&wdw[1]);
                let (dx, dy) = ((p1.0 - p0.0) as f64, (p1.1 - p0.1) as f64);
                let n = (dx * dx + dy * dy).sqrt();
                if n > 0.0 {
                    let (ux, uy) = (dx / n, dy / n);
                    let r = (marks[mi] - acc) / d.max(1e-300);
                    let tip = (wdw[0].0 + r * (wdw[1].0 - wdw[0].0), wdw[0].1 + r * (wdw[1].1 - wdw[0].1));
                    let head = vec![
                        (0, 0),
                        ((-7.0 * ux - 3.5 * uy).round() as i32, (-7.0 * uy + 3.5 * ux).round() as i32),
                        ((-7.0 * ux + 3.5 * uy).round() as i32, (-7.0 * uy - 3.5 * ux).round() as i32),
                    ];
                    let (tx, ty) = (ux * 3.5, uy * 3.5);
                    let head: Vec<(i32, i32)> =
                        head.into_iter().map(|(a, b)| (a + tx.round() as i32, b + ty.round() as i32)).collect();
                    chart.draw_series(std::iter::once(EmptyElement::at(tip) + Polygon::new(head, white.filled())))?;
                }
                mi += 1;
            }
            acc += d;
        }
    }
    if !lines.is_empty() {
        add(&mut legend, Sym::Line(RGBColor(150, 150, 150).to_rgba(), 1), "streamlines of the modulated flow");
    }
    let inside = |p: (f64, f64)| p.0 >= s.lo.0 && p.0 <= s.hi.0 && p.1 >= s.lo.1 && p.1 <= s.hi.1;
    // Demonstrations, on a white halo.
    if let Some(data) = ov.data {
        for (k, c) in data.classes.iter().enumerate() {
            let col = palette(k);
            for d in &c.demos {
                let pts: Vec<(f64, f64)> =
                    d.positions.iter().filter(|p| in_plane(s, p, ov.near)).map(|p| (p[ai], p[aj])).collect();
                if pts.len() < 2 {
                    continue;
                }
                chart.draw_series(std::iter::once(PathElement::new(pts.clone(), WHITE.mix(0.9).stroke_width(5))))?;
                chart.draw_series(std::iter::once(PathElement::new(pts, col.stroke_width(2))))?;
                add(&mut legend, Sym::Line(col.to_rgba(), 2), format!("demonstrations of class {}", c.label));
            }
        }
    }
    // Support vectors: α filled circles, β triangles, in the class colour.
    let (mut na, mut nb) = (0, 0);
    for m in 0..f.classes() {
        let col = palette(m);
        for (x, a, b) in f.support_vectors(m) {
            let p = (x[ai], x[aj]);
            if !in_plane(s, &x, ov.near) || !inside(p) {
                continue;
            }
            if a {
                na += 1;
                chart.draw_series(std::iter::once(EmptyElement::at(p) + Circle::new((0, 0), 4, col.filled())))?;
                chart.draw_series(std::iter::once(
                    EmptyElement::at(p) + Circle::new((0, 0), 4, BLACK.stroke_width(1)),
                ))?;
            }
            if b {
                nb += 1;
                let tri = |r: i32| vec![(0, -r), (r * 87 / 100, r / 2), (-r * 87 / 100, r / 2)];
                chart.draw_series(std::iter::once(EmptyElement::at(p) + Polygon::new(tri(7), BLACK.filled())))?;
                chart.draw_series(std::iter::once(EmptyElement::at(p) + Polygon::new(tri(5), col.filled())))?;
            }
        }
    }
    if na > 0 {
        add(
            &mut legend,
            Sym::Alpha(RGBColor(150, 150, 150)),
            "α support vectors (colour: the class whose h_m uses them)",
        );
    }
    if nb > 0 {
        add(
            &mut legend,
            Sym::Beta(RGBColor(150, 150, 150)),
            "β support vectors (colour: the class whose h_m uses them)",
        );
    }
    // Attractors and spurious attractors.
    let mut drawn_att = false;
    for m in 0..f.classes() {
        let a = f.attractor(m);
        let p = (a[ai], a[aj]);
        if inside(p) && (f.dim() == 2 || in_plane(s, &a, Some(ov.near.unwrap_or(f64::INFINITY)))) {
            chart.draw_series(std::iter::once(EmptyElement::at(p) + Circle::new((0, 0), 7, BLACK.filled())))?;
            chart.draw_series(std::iter::once(EmptyElement::at(p) + Circle::new((0, 0), 3, WHITE.filled())))?;
            drawn_att = true;
        }
    }
    if drawn_att {
        add(&mut legend, Sym::Attractor, "attractors x*_m");
    }
    let spur: Vec<(f64, f64)> =
        ov.spurious.iter().filter(|p| in_plane(s, p, ov.near)).map(|p| (p[ai], p[aj])).filter(|p| inside(*p)).collect();
    for p in &spur {
        let st = SPURIOUS.stroke_width(3);
        chart.draw_series(std::iter::once(EmptyElement::at(*p) + PathElement::new(vec![(-6, -6), (6, 6)], st)))?;
        chart.draw_series(std::iter::once(EmptyElement::at(*p) + PathElement::new(vec![(-6, 6), (6, -6)], st)))?;
    }
    if !spur.is_empty() {
        add(&mut legend, Sym::Spurious, format!("spurious attractors ({})", spur.len()));
    }
    // A class label in every region.
    let mut obstacles: Vec<(f64, f64)> = (0..f.classes()).map(|m| f.attractor(m)).map(|a| (a[ai], a[aj])).collect();
    if let Some(data) = ov.data {
        for c in &data.classes {
            for d in &c.demos {
                obstacles.extend(d.positions.iter().filter(|p| in_plane(s, p, ov.near)).map(|p| (p[ai], p[aj])));
            }
        }
    }
    for (m, p) in grid.label_spots(&obstacles) {
        let label = f.label(m);
        let l = layout(&label, 20.0);
        let (bw, bh) = ((l.width / 2.0).ceil() as i32 + 6, (l.height / 2.0).ceil() as i32 + 3);
        chart.draw_series(std::iter::once(
            EmptyElement::at(p) + Rectangle::new([(-bw, -bh), (bw, bh)], WHITE.mix(0.85).filled()),
        ))?;
        chart.draw_series(std::iter::once(
            EmptyElement::at(p) + Rectangle::new([(-bw, -bh), (bw, bh)], palette(m).stroke_width(2)),
        ))?;
        chart.draw_series(std::iter::once(
            EmptyElement::at(p) + Text::new(label, (0, 0), text_at(20.0, &DARK, HPos::Center, VPos::Center)),
        ))?;
    }
    Ok(legend)
}

/// σ (and C) in words for a subtitle.
fn params_text(f: &dyn Field, c: Option<f64>) -> String {
    let sig: Vec<String> = (0..f.classes()).map(|m| num(f.sigma(m))).collect();
    let mut s = if sig.iter().all(|v| *v == sig[0]) {
        format!("σ = {}", sig.first().cloned().unwrap_or_default())
    } else {
        format!("σ = {}", sig.join(", "))
    };
    if let Some(c) = c {
        s += &format!(", C = {}", num(c));
    }
    s
}

/// Lays out a figure of plots side by side (each `plot` pixels square-ish, with axes) and a
/// side panel for the colour bar and the legend: returns (figure size, slices' box sizes).
const SIDE: u32 = 270;

/// The flow map of a 2-D model: max-over-classes h as a colour map with region borders,
/// streamlines, demonstrations, support vectors (α, β), attractors and class labels.
pub fn plot_flow_2d(f: &dyn Field, lo: &[f64], hi: &[f64], ov: &Overlay, path: &Path, title: &str) -> Result<()> {
    let (rx, ry) = (hi[0] - lo[0], hi[1] - lo[1]);
    let pw = 700.0;
    let ph = (pw * ry / rx).clamp(420.0, 820.0);
    let size = ((pw as u32) + 58 + 16 + SIDE, (ph as u32) + 42 + 16 + 64 + 30);
    let subtitle = format!("{}; colour: max_m h_m(x)", params_text(f, ov.c));
    render(path, size, title, |root| {
        root.fill(&WHITE)?;
        let body = headed(root, title, &subtitle)?;
        let (main, side) = body.split_horizontally(size.0 - SIDE);
        let s0 = Slice {
            axes: (0, 1),
            fixed: vec![0.0; f.dim()],
            lo: (lo[0], lo[1]),
            hi: (hi[0], hi[1]),
            title: String::new(),
        };
        let s = fit_slice(&main, &s0)?;
        let (nx, ny) = grid_dims(&s, 181);
        let grid = SliceGrid::eval(f, &s, nx, ny);
        let scale = fix_scale(grid.range());
        let legend = draw_slice(&main, f, &s, &grid, ov, scale)?;
        side_panel(&side, scale, &legend)?;
        Ok(())
    })
}

fn fix_scale((lo, hi): (f64, f64)) -> (f64, f64) {
    if lo.is_finite() && hi.is_finite() && hi > lo {
        (lo, hi)
    } else if lo.is_finite() {
        (lo, lo + 1.0)
    } else {
        (0.0, 1.0)
    }
}

fn side_panel(side: &Area, scale: (f64, f64), legend: &Legend) -> DrawResult {
    let (w, h) = side.dim_in_pixel();
    let bar_h = ((h as i32) / 2 - 40).clamp(120, 300);
    colour_bar(side, ((12, 48), (36, 48 + bar_h)), scale.0, scale.1, "max_m h_m(x)")?;
    draw_legend(side, (8, 48 + bar_h + 30), w as i32 - 16, legend, 13.0)?;
    Ok(())
}

/// The three coordinate planes through `point` of a 3-D (or higher) model, side by side, in
/// equal aspect (a cube around the region's centre) and one colour scale.
pub fn plot_planes(
    f: &dyn Field,
    point: &[f64],
    lo: &[f64],
    hi: &[f64],
    ov: &Overlay,
    path: &Path,
    title: &str,
) -> Result<()> {
    let (clo, chi) = cube(lo, hi);
    let panel = 560u32;
    let size = (3 * panel + SIDE, panel + 64 + 30);
    let subtitle = format!("{}; colour: max_m h_m(x) on each plane, one scale", params_text(f, ov.c));
    render(path, size, title, |root| {
        root.fill(&WHITE)?;
        let body = headed(root, title, &subtitle)?;
        let (main, side) = body.split_horizontally(size.0 - SIDE);
        let panels = main.split_evenly((1, 3));
        let mut slices = vec![];
        for (k, (i, j)) in [(0usize, 1usize), (0, 2), (1, 2)].into_iter().enumerate() {
            let other = 3 - i - j;
            let s = Slice {
                axes: (i, j),
                fixed: point.to_vec(),
                lo: (clo[i], clo[j]),
                hi: (chi[i], chi[j]),
                title: format!("plane x{other} = {}", num(point[other])),
            };
            let s = fit_slice(&panels[k], &s)?;
            let (nx, ny) = grid_dims(&s, 141);
            let grid = SliceGrid::eval(f, &s, nx, ny);
            slices.push((s, grid));
        }
        let ranges: Vec<(f64, f64)> = slices.iter().map(|(_, g)| g.range()).collect();
        let scale = fix_scale((
            ranges.iter().map(|r| r.0).fold(f64::INFINITY, f64::min),
            ranges.iter().map(|r| r.1).fold(f64::NEG_INFINITY, f64::max),
        ));
        let mut legend = Legend::new();
        for (k, (s, grid)) in slices.iter().enumerate() {
            for e in draw_slice(&panels[k], f, s, grid, ov, scale)? {
                add(&mut legend, e.0, e.1);
            }
        }
        side_panel(&side, scale, &legend)?;
        Ok(())
    })
}

/// The cube around the box's centre whose side is the box's longest side.
fn cube(lo: &[f64], hi: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let half = lo.iter().zip(hi).map(|(a, b)| 0.5 * (b - a)).fold(0.0, f64::max);
    let c: Vec<f64> = lo.iter().zip(hi).map(|(a, b)| 0.5 * (a + b)).collect();
    (c.iter().map(|v| v - half).collect(), c.iter().map(|v| v + half).collect())
}

/// 3-D trajectories (simulated, coloured by the class they end in), demonstrations and the
/// region borders (h_m = max_{k≠m} h_k) on horizontal slices, in a perspective projection of
/// a cube around the region; `c` the C shown in the subtitle, when known.
#[allow(clippy::too_many_arguments)]
pub fn plot_3d(
    f: &dyn Field,
    data: Option<&Dataset>,
    c: Option<f64>,
    trajs: &[Trajectory],
    lo: &[f64],
    hi: &[f64],
    path: &Path,
    title: &str,
) -> Result<()> {
    let (clo, chi) = cube(lo, hi);
    let size = (1150u32, 950u32);
    let subtitle = format!("{}; region borders on slices x2 = const (grey, darker: higher)", params_text(f, c));
    // Region borders at a few heights of the vertical axis (x2).
    let levels = 6usize;
    let slices: Vec<(f64, Vec<Polyline>)> = (0..levels)
        .map(|k| {
            let z = clo[2] + (k as f64 + 0.5) / levels as f64 * (chi[2] - clo[2]);
            let mut fixed = vec![0.0; f.dim()];
            fixed[2] = z;
            for (d, v) in fixed.iter_mut().enumerate().skip(3) {
                *v = 0.5 * (lo[d] + hi[d]);
            }
            let s = Slice { axes: (0, 1), fixed, lo: (clo[0], clo[1]), hi: (chi[0], chi[1]), title: String::new() };
            (z, SliceGrid::eval(f, &s, 81, 81).borders())
        })
        .collect();
    render(path, size, title, |root| {
        root.fill(&WHITE)?;
        let body = headed(root, title, &subtitle)?;
        let mut chart =
            ChartBuilder::on(&body).margin(20).build_cartesian_3d(clo[0]..chi[0], clo[2]..chi[2], clo[1]..chi[1])?;
        chart.with_projection(|mut p| {
            p.pitch = 0.45;
            p.yaw = 0.65;
            p.scale = 0.8;
            p.into_matrix()
        });
        chart
            .configure_axes()
            .label_style(("sans-serif", 13))
            .x_formatter(&|v| num(*v))
            .y_formatter(&|v| num(*v))
            .z_formatter(&|v| num(*v))
            .draw()?;
        let mut legend = Legend::new();
        for (k, (z, lines)) in slices.iter().enumerate() {
            let g = (170.0 - 120.0 * k as f64 / (levels.max(2) - 1) as f64) as u8;
            let col = RGBColor(g, g, g);
            for l in lines {
                chart.draw_series(std::iter::once(PathElement::new(
                    l.iter().map(|p| (p.0, *z, p.1)).collect::<Vec<_>>(),
                    col.stroke_width(2),
                )))?;
            }
            if !lines.is_empty() {
                add(
                    &mut legend,
                    Sym::Line(RGBColor(110, 110, 110).to_rgba(), 2),
                    "region borders h_m = max_{k≠m} h_k on slices x2 = const",
                );
            }
        }
        for t in trajs {
            let col = palette(t.winner).mix(0.7);
            chart.draw_series(std::iter::once(PathElement::new(
                t.path.iter().map(|p| (p[0], p[2], p[1])).collect::<Vec<_>>(),
                col.stroke_width(1),
            )))?;
            add(
                &mut legend,
                Sym::Line(palette(t.winner).to_rgba(), 2),
                format!("simulated, ends in class {}", f.label(t.winner)),
            );
        }
        if let Some(d) = data {
            for c in &d.classes {
                for dm in &c.demos {
                    chart.draw_series(std::iter::once(PathElement::new(
                        dm.positions.iter().map(|p| (p[0], p[2], p[1])).collect::<Vec<_>>(),
                        BLACK.stroke_width(2),
                    )))?;
                    add(&mut legend, Sym::Line(BLACK.to_rgba(), 2), "demonstrations");
                }
            }
        }
        for m in 0..f.classes() {
            let a = f.attractor(m);
            let p = (a[0], a[2], a[1]);
            chart.draw_series(std::iter::once(EmptyElement::at(p) + Circle::new((0, 0), 7, BLACK.filled())))?;
            chart.draw_series(std::iter::once(EmptyElement::at(p) + Circle::new((0, 0), 3, WHITE.filled())))?;
            chart.draw_series(std::iter::once(
                EmptyElement::at(p) + Text::new(f.label(m), (10, -10), text_at(18.0, &DARK, HPos::Left, VPos::Bottom)),
            ))?;
            add(&mut legend, Sym::Attractor, "attractors x*_m (labelled)");
        }
        // Which axis is which: a triad at the corner where the three back panels meet.
        let o = (clo[0], clo[2], clo[1]);
        let l = 0.3 * (chi[0] - clo[0]);
        for (d, name) in [((l, 0.0, 0.0), "x0"), ((0.0, 0.0, l), "x1"), ((0.0, l, 0.0), "x2")] {
            let end = (o.0 + d.0, o.1 + d.1, o.2 + d.2);
            chart.draw_series(std::iter::once(PathElement::new(vec![o, end], DARK.stroke_width(3))))?;
            let at = (o.0 + 1.2 * d.0, o.1 + 1.2 * d.1, o.2 + 1.2 * d.2);
            chart.draw_series(std::iter::once(
                EmptyElement::at(at) + Text::new(name, (0, 0), text_at(17.0, &DARK, HPos::Center, VPos::Center)),
            ))?;
        }
        draw_legend(root, (14, 72), 330, &legend, 13.0)?;
        Ok(())
    })
}

/// Mean and standard deviation (n − 1; 0 for one value) of the finite values.
fn mean_std(v: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let s =
        if v.len() > 1 { (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt() } else { 0.0 };
    Some((m, s))
}

/// Fig. 6b of the paper and the flow criteria of the σ selection: e_m against σ per class,
/// test (solid) and training (dashed), mean ± std over the folds as bands, at the best C; below
/// it (with flow scores) the worst class's grid convergence and r_ROA and the support-vector
/// fraction per σ with their thresholds, passing σ shaded green; the selected σ marked.
pub fn plot_gridsearch(gs: &GridSearch, path: &Path, title: &str) -> Result<()> {
    let fo = FlowOptions::default();
    let mut sigmas: Vec<f64> = gs.summary.iter().filter(|s| s.c == gs.best_c).map(|s| s.sigma).collect();
    sigmas.sort_by(f64::total_cmp);
    sigmas.dedup();
    let flow: Vec<_> = gs.flow.iter().filter(|f| f.c == gs.best_c).collect();
    let has_flow = !flow.is_empty();
    let size = (1150u32, if has_flow { 980 } else { 640 });
    let subtitle = format!("C = {}; selected σ = {}: {}", num(gs.best_c), num(gs.best_sigma), gs.selection);
    // (class, test?, [(σ, mean, std)])
    let mut curves: Vec<(usize, bool, Vec<MeanStd>)> = vec![];
    for (k, l) in gs.labels.iter().enumerate() {
        for test in [true, false] {
            let pts: Vec<(f64, f64, f64)> = sigmas
                .iter()
                .filter_map(|&s| {
                    let folds = gs
                        .folds
                        .iter()
                        .filter(|r| r.sigma == s && r.c == gs.best_c && &r.class == l && r.error.is_none());
                    mean_std(folds.map(|r| if test { r.test_em } else { r.train_em })).map(|(m, sd)| (s, m, sd))
                })
                .collect();
            curves.push((k, test, pts));
        }
    }
    render(path, size, title, |root| {
        root.fill(&WHITE)?;
        let body = headed(root, title, &subtitle)?;
        let (top, bottom) = if has_flow { body.split_vertically(560) } else { (body.clone(), body.clone()) };
        let (plot_top, side_top) = top.split_horizontally(size.0 - SIDE);
        let smin = sigmas.first().copied().unwrap_or(0.0);
        let smax = sigmas.last().copied().unwrap_or(1.0);
        let pad = if smax > smin { 0.05 * (smax - smin) } else { 0.1 * smin.abs().max(1e-3) };
        let xr = (smin - pad)..(smax + pad);
        let emax = curves
            .iter()
            .flat_map(|c| c.2.iter().map(|p| p.1 + p.2))
            .filter(|v| v.is_finite())
            .fold(1.0f64, f64::max)
            .min(400.0)
            * 1.08;
        let mut chart = ChartBuilder::on(&plot_top)
            .margin(12)
            .x_label_area_size(if has_flow { 20 } else { 45 })
            .y_label_area_size(70)
            .build_cartesian_2d(xr.clone(), 0.0..emax)?;
        let mut mesh = chart.configure_mesh();
        mesh.light_line_style(WHITE.mix(0.0)).bold_line_style(RGBColor(225, 225, 225));
        mesh.y_desc("velocity error e_m (%)").label_style(("sans-serif", 14)).axis_desc_style(("sans-serif", 17));
        if has_flow {
            mesh.x_labels(0);
        } else {
            mesh.x_desc("kernel width σ");
        }
        mesh.draw()?;
        let mut legend = Legend::new();
        let clip = |v: f64| v.clamp(0.0, emax);
        for (k, test, pts) in &curves {
            if pts.is_empty() {
                continue;
            }
            let col = palette(*k);
            let band_alpha = if *test { 0.12 } else { 0.06 };
            let mut poly: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, clip(p.1 + p.2))).collect();
            poly.extend(pts.iter().rev().map(|p| (p.0, clip(p.1 - p.2))));
            if pts.len() > 1 {
                chart.draw_series(std::iter::once(Polygon::new(poly, col.mix(band_alpha).filled())))?;
                if *test {
                    for sign in [-1.0, 1.0] {
                        let edge: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, clip(p.1 + sign * p.2))).collect();
                        chart.draw_series(std::iter::once(PathElement::new(edge, col.mix(0.45).stroke_width(1))))?;
                    }
                }
            }
            let line: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, clip(p.1))).collect();
            if *test {
                chart.draw_series(LineSeries::new(line.clone(), col.stroke_width(2)))?;
                chart.draw_series(line.iter().map(|p| Circle::new(*p, 4, col.filled())))?;
                add(
                    &mut legend,
                    Sym::Line(col.to_rgba(), 2),
                    format!("class {}: test e_m, mean ± std over folds", gs.labels[*k]),
                );
            } else {
                chart.draw_series(DashedLineSeries::new(line, 7, 4, col.stroke_width(2)))?;
                add(&mut legend, Sym::Dashed(col.to_rgba(), 2), format!("class {}: training e_m", gs.labels[*k]));
            }
        }
        let best = gs.best_sigma;
        if best.is_finite() {
            chart.draw_series(DashedLineSeries::new(vec![(best, 0.0), (best, emax)], 4, 4, BLACK.stroke_width(2)))?;
            chart.draw_series(std::iter::once(Text::new(
                format!(" selected σ = {}", num(best)),
                (best, emax * 0.97),
                text_at(15.0, &DARK, HPos::Left, VPos::Top),
            )))?;
            add(&mut legend, Sym::Dashed(BLACK.to_rgba(), 2), "selected σ");
        }
        if has_flow {
            let (plot_bot, side_bot) = bottom.split_horizontally(size.0 - SIDE);
            let mut fc = ChartBuilder::on(&plot_bot)
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(70)
                .build_cartesian_2d(xr.clone(), 0.0..1.05)?;
            fc.configure_mesh()
                .light_line_style(WHITE.mix(0.0))
                .bold_line_style(RGBColor(225, 225, 225))
                .x_desc("kernel width σ")
                .y_desc("flow criteria (fraction)")
                .label_style(("sans-serif", 14))
                .axis_desc_style(("sans-serif", 17))
                .draw()?;
            let mut fl = Legend::new();
            // Pass / fail shading per σ.
            for (k, s) in sigmas.iter().enumerate() {
                let Some(sc) = flow.iter().find(|f| f.sigma == *s) else { continue };
                let left = if k > 0 { 0.5 * (sigmas[k - 1] + s) } else { xr.start };
                let right = if k + 1 < sigmas.len() { 0.5 * (sigmas[k + 1] + s) } else { xr.end };
                let col = if sc.passed { RGBColor(60, 170, 60).mix(0.16) } else { RGBColor(220, 60, 60).mix(0.10) };
                fc.draw_series(std::iter::once(Rectangle::new([(left, 0.0), (right, 1.05)], col.filled())))?;
                add(
                    &mut fl,
                    Sym::Band(if sc.passed { RGBColor(60, 170, 60).mix(0.3) } else { RGBColor(220, 60, 60).mix(0.25) }),
                    if sc.passed { "σ passes every flow criterion" } else { "σ fails a flow criterion" },
                );
            }
            let metrics: [Metric; 3] = [
                (
                    "worst class: grid starts converged",
                    RGBColor(31, 119, 180),
                    fo.min_fraction,
                    "≥",
                    Box::new(|f: &FlowScore| f.worst_fraction()),
                ),
                (
                    "worst class: r_ROA",
                    RGBColor(230, 120, 0),
                    fo.min_r_roa,
                    ">",
                    Box::new(|f: &FlowScore| f.worst_r_roa()),
                ),
                (
                    "support vectors / training points",
                    RGBColor(120, 60, 160),
                    fo.max_sv_fraction,
                    "<",
                    Box::new(|f: &FlowScore| f.sv_fraction),
                ),
            ];
            for (name, col, thr, op, get) in &metrics {
                let pts: Vec<(f64, f64)> = sigmas
                    .iter()
                    .filter_map(|s| flow.iter().find(|f| f.sigma == *s).map(|f| (*s, get(f))))
                    .filter(|p| p.1.is_finite())
                    .map(|(s, v)| (s, v.clamp(0.0, 1.05)))
                    .collect();
                fc.draw_series(DashedLineSeries::new(
                    vec![(xr.start, *thr), (xr.end, *thr)],
                    5,
                    5,
                    col.mix(0.8).stroke_width(1),
                ))?;
                fc.draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))?;
                fc.draw_series(pts.iter().map(|p| Circle::new(*p, 4, col.filled())))?;
                add(&mut fl, Sym::Line(col.to_rgba(), 2), format!("{name} (criterion {op} {})", num(*thr)));
            }
            let failed: Vec<(f64, f64)> = flow.iter().filter(|f| f.error.is_some()).map(|f| (f.sigma, 0.02)).collect();
            for p in &failed {
                fc.draw_series(std::iter::once(
                    EmptyElement::at(*p) + PathElement::new(vec![(-6, -6), (6, 6)], RED.stroke_width(2)),
                ))?;
                fc.draw_series(std::iter::once(
                    EmptyElement::at(*p) + PathElement::new(vec![(-6, 6), (6, -6)], RED.stroke_width(2)),
                ))?;
            }
            if !failed.is_empty() {
                add(&mut fl, Sym::Spurious, "fit failed");
            }
            if best.is_finite() {
                fc.draw_series(DashedLineSeries::new(vec![(best, 0.0), (best, 1.05)], 4, 4, BLACK.stroke_width(2)))?;
            }
            let (w, _) = side_bot.dim_in_pixel();
            draw_legend(&side_bot, (6, 14), w as i32 - 12, &fl, 13.0)?;
        }
        let (w, _) = side_top.dim_in_pixel();
        draw_legend(&side_top, (6, 14), w as i32 - 12, &legend, 13.0)?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_short() {
        assert_eq!(num(0.79999995), "0.8");
        assert_eq!(num(10.0), "10");
        assert_eq!(num(0.25), "0.25");
        assert_eq!(num(1234.7), "1235");
        assert_eq!(num(-0.0125), "-0.0125");
    }

    #[test]
    fn ticks_are_round_and_inside() {
        let t = ticks(-3.2, 7.9, 7);
        assert!(t.iter().all(|v| (-3.2..=7.9).contains(v)));
        assert!(t.contains(&0.0) && t.contains(&4.0), "{t:?}");
        assert!(ticks(1.0, 1.0, 5).is_empty());
    }

    #[test]
    fn equal_aspect_gives_one_scale() {
        let (lo, hi) = equal_aspect((0.0, 0.0), (7.0, 1.0), (700, 500));
        assert!((((hi.0 - lo.0) / 700.0) - ((hi.1 - lo.1) / 500.0)).abs() < 1e-12);
        assert!(lo.0 <= 0.0 && hi.0 >= 7.0 && lo.1 <= 0.0 && hi.1 >= 1.0);
    }
}
