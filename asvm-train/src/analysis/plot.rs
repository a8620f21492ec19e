//! PNG figures (plotters, bitmap backend, embedded DejaVu Sans so that text renders anywhere).

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::FontStyle;

use super::gridsearch::GridSearch;
use super::{Field, Trajectory};
use crate::data::Dataset;
use crate::error::{Result, TrainError};

static FONT: Once = Once::new();

/// Registers the embedded font as "sans-serif" (once).
pub fn register_font() {
    FONT.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../../assets/DejaVuSans.ttf"),
        );
    });
}

type PlotResult = std::result::Result<(), Box<dyn std::error::Error>>;

fn perr(path: &Path, e: Box<dyn std::error::Error>) -> TrainError {
    TrainError::Model(format!("plotting {}: {e}", path.display()))
}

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

/// Fig. 6b of the paper: e_m against σ per class, training (dashed) and test (solid), at the
/// best C.
pub fn plot_gridsearch(gs: &GridSearch, path: &Path, title: &str) -> Result<()> {
    register_font();
    let r: PlotResult = (|| {
        let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
        root.fill(&WHITE)?;
        let rows: Vec<_> = gs.summary.iter().filter(|s| s.c == gs.best_c).collect();
        let smin = rows.iter().map(|r| r.sigma).fold(f64::INFINITY, f64::min);
        let smax = rows.iter().map(|r| r.sigma).fold(f64::NEG_INFINITY, f64::max);
        let emax = rows
            .iter()
            .flat_map(|r| [r.train_em, r.test_em])
            .filter(|v| v.is_finite())
            .fold(1.0f64, f64::max)
            .min(400.0);
        let pad = if smax > smin { 0.03 * (smax - smin) } else { 0.1 * smin.max(1e-3) };
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 24))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d((smin - pad)..(smax + pad), 0.0..emax * 1.08)?;
        chart
            .configure_mesh()
            .x_desc("kernel width σ")
            .y_desc("velocity error e_m (%)")
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 18))
            .draw()?;
        for (k, l) in gs.labels.iter().enumerate() {
            let col = palette(k);
            let pts = |test: bool| -> Vec<(f64, f64)> {
                rows.iter()
                    .filter(|r| &r.class == l)
                    .map(|r| (r.sigma, if test { r.test_em } else { r.train_em }))
                    .filter(|p| p.1.is_finite())
                    .map(|(s, e)| (s, e.min(emax * 1.07)))
                    .collect()
            };
            let test = pts(true);
            chart
                .draw_series(LineSeries::new(test.clone(), col.stroke_width(2)))?
                .label(format!("class {l} test"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
            chart.draw_series(test.iter().map(|p| Circle::new(*p, 3, col.filled())))?;
            chart
                .draw_series(DashedLineSeries::new(pts(false), 6, 4, col.stroke_width(2)))?
                .label(format!("class {l} train"))
                .legend(move |(x, y)| DashedPathElement::new(vec![(x, y), (x + 20, y)], 4, 3, col.stroke_width(2)));
        }
        let best = gs.best_sigma;
        chart
            .draw_series(DashedLineSeries::new(vec![(best, 0.0), (best, emax * 1.08)], 3, 3, BLACK.stroke_width(1)))?
            .label(format!("best σ = {best:.3}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
        root.present()?;
        Ok(())
    })();
    r.map_err(|e| perr(path, e))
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
}

fn in_plane(s: &Slice, p: &[f64], near: Option<f64>) -> bool {
    match near {
        None => true,
        Some(r) => p.iter().enumerate().all(|(k, v)| k == s.axes.0 || k == s.axes.1 || (v - s.fixed[k]).abs() <= r),
    }
}

fn draw_slice<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, f: &dyn Field, s: &Slice, ov: &Overlay) -> PlotResult
where
    DB::ErrorType: 'static,
{
    let (main, side) = area.split_horizontally(area.dim_in_pixel().0 as i32 * 86 / 100);
    let res = 140usize;
    let (ai, aj) = s.axes;
    let cw = (s.hi.0 - s.lo.0) / res as f64;
    let ch = (s.hi.1 - s.lo.1) / res as f64;
    let cells: Vec<(f64, usize)> = (0..res * res)
        .map(|k| {
            let (i, j) = (k % res, k / res);
            let p = s.point(s.lo.0 + (i as f64 + 0.5) * cw, s.lo.1 + (j as f64 + 0.5) * ch);
            f.eval(&p).map_or((f64::NAN, usize::MAX), |e| (e.h[e.winner], e.winner))
        })
        .collect();
    let finite = cells.iter().map(|c| c.0).filter(|v| v.is_finite());
    let hmin = finite.clone().fold(f64::INFINITY, f64::min);
    let mut hmax = finite.fold(f64::NEG_INFINITY, f64::max);
    if !(hmax > hmin) {
        hmax = hmin + 1.0;
    }
    let mut chart = ChartBuilder::on(&main)
        .caption(&s.title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(s.lo.0..s.hi.0, s.lo.1..s.hi.1)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(format!("x{ai}"))
        .y_desc(format!("x{aj}"))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()?;
    chart.draw_series(cells.iter().enumerate().map(|(k, &(h, _))| {
        let (i, j) = (k % res, k / res);
        let x0 = s.lo.0 + i as f64 * cw;
        let y0 = s.lo.1 + j as f64 * ch;
        Rectangle::new([(x0, y0), (x0 + cw, y0 + ch)], colormap((h - hmin) / (hmax - hmin)).filled())
    }))?;
    // Region boundaries: cells whose winner differs from the right or upper neighbour.
    chart.draw_series((0..res * res).filter_map(|k| {
        let (i, j) = (k % res, k / res);
        let w = cells[k].1;
        let edge = (i + 1 < res && cells[k + 1].1 != w) || (j + 1 < res && cells[k + res].1 != w);
        edge.then(|| {
            let x0 = s.lo.0 + (i as f64 + 0.5) * cw;
            let y0 = s.lo.1 + (j as f64 + 0.5) * ch;
            Rectangle::new([(x0, y0), (x0 + cw, y0 + ch)], RGBColor(20, 20, 20).filled())
        })
    }))?;
    // Streamlines of the in-plane velocity, with a chevron at their middle.
    let seeds = 13usize;
    let step = 0.012 * ((s.hi.0 - s.lo.0).max(s.hi.1 - s.lo.1));
    let dir = |a: f64, b: f64| -> Option<(f64, f64)> {
        let e = f.eval(&s.point(a, b))?;
        let (u, v) = (e.velocity[ai], e.velocity[aj]);
        let n = (u * u + v * v).sqrt();
        (n > 1e-12 && n.is_finite()).then(|| (u / n, v / n))
    };
    let white = RGBColor(255, 255, 255).mix(0.75);
    let mut first = true;
    for si in 0..seeds {
        for sj in 0..seeds {
            let mut p = (
                s.lo.0 + (si as f64 + 0.5) / seeds as f64 * (s.hi.0 - s.lo.0),
                s.lo.1 + (sj as f64 + 0.5) / seeds as f64 * (s.hi.1 - s.lo.1),
            );
            let mut line = vec![p];
            for _ in 0..70 {
                let Some(d1) = dir(p.0, p.1) else { break };
                let Some(d2) = dir(p.0 + 0.5 * step * d1.0, p.1 + 0.5 * step * d1.1) else { break };
                p = (p.0 + step * d2.0, p.1 + step * d2.1);
                if p.0 < s.lo.0 || p.0 > s.hi.0 || p.1 < s.lo.1 || p.1 > s.hi.1 {
                    break;
                }
                let last = line[line.len() - 1];
                line.push(p);
                if ((p.0 - last.0).powi(2) + (p.1 - last.1).powi(2)).sqrt() < 0.2 * step {
                    break;
                }
            }
            if line.len() < 4 {
                continue;
            }
            let m = line.len() / 2;
            let (a, b) = (line[m - 1], line[m]);
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let n = (dx * dx + dy * dy).sqrt().max(1e-300);
            let (ux, uy) = (dx / n * 1.5 * step, dy / n * 1.5 * step);
            let back = (b.0 - ux, b.1 - uy);
            let chev = vec![(back.0 - uy * 0.6, back.1 + ux * 0.6), b, (back.0 + uy * 0.6, back.1 - ux * 0.6)];
            let series = chart.draw_series(LineSeries::new(line, white.stroke_width(1)))?;
            if first {
                series.label("streamlines").legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(200, 200, 200).stroke_width(2))
                });
                first = false;
            }
            chart.draw_series(LineSeries::new(chev, white.stroke_width(2)))?;
        }
    }
    // Demonstrations.
    if let Some(data) = ov.data {
        for (k, c) in data.classes.iter().enumerate() {
            let col = palette(k);
            let mut labelled = false;
            for d in &c.demos {
                let pts: Vec<(f64, f64)> =
                    d.positions.iter().filter(|p| in_plane(s, p, ov.near)).map(|p| (p[ai], p[aj])).collect();
                if pts.is_empty() {
                    continue;
                }
                let series = chart.draw_series(LineSeries::new(pts, col.stroke_width(2)))?;
                if !labelled {
                    series
                        .label(format!("demos {}", c.label))
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
                    labelled = true;
                }
            }
        }
    }
    // Support vectors: α hollow circles, β filled triangles.
    let mut alpha = vec![];
    let mut beta = vec![];
    for m in 0..f.classes() {
        for (x, a, b) in f.support_vectors(m) {
            if !in_plane(s, &x, ov.near) {
                continue;
            }
            if a {
                alpha.push(((x[ai], x[aj]), palette(m)));
            }
            if b {
                beta.push(((x[ai], x[aj]), palette(m)));
            }
        }
    }
    chart
        .draw_series(alpha.iter().map(|(p, _)| Circle::new(*p, 5, BLACK.stroke_width(2))))?
        .label("α support vectors")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.stroke_width(2)));
    chart.draw_series(alpha.iter().map(|(p, c)| Circle::new(*p, 3, c.filled())))?;
    chart
        .draw_series(beta.iter().map(|(p, _)| TriangleMarker::new(*p, 5, WHITE.filled())))?
        .label("β support vectors")
        .legend(|(x, y)| TriangleMarker::new((x + 10, y), 5, RGBColor(120, 120, 120).filled()));
    chart.draw_series(beta.iter().map(|(p, c)| TriangleMarker::new(*p, 3, c.filled())))?;
    // Attractors and spurious attractors.
    let att: Vec<(f64, f64)> = (0..f.classes()).map(|m| f.attractor(m)).map(|a| (a[ai], a[aj])).collect();
    chart
        .draw_series(att.iter().map(|p| Circle::new(*p, 8, BLACK.filled())))?
        .label("attractors x*")
        .legend(|(x, y)| Circle::new((x + 10, y), 6, BLACK.filled()));
    chart.draw_series(att.iter().map(|p| Circle::new(*p, 4, WHITE.filled())))?;
    let spur: Vec<(f64, f64)> =
        ov.spurious.iter().filter(|p| in_plane(s, p, ov.near)).map(|p| (p[ai], p[aj])).collect();
    if !spur.is_empty() {
        chart
            .draw_series(spur.iter().map(|p| Cross::new(*p, 9, RGBColor(255, 0, 255).stroke_width(3))))?
            .label("spurious attractors")
            .legend(|(x, y)| Cross::new((x + 10, y), 6, RGBColor(255, 0, 255).stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    // Colour bar.
    let mut bar = ChartBuilder::on(&side)
        .margin_top(40)
        .margin_bottom(50)
        .margin_right(5)
        .y_label_area_size(55)
        .caption("max h_m", ("sans-serif", 14))
        .build_cartesian_2d(0.0..1.0, hmin..hmax)?;
    bar.configure_mesh().disable_mesh().disable_x_axis().y_labels(8).label_style(("sans-serif", 12)).draw()?;
    let nb = 100;
    bar.draw_series((0..nb).map(|k| {
        let a = hmin + (hmax - hmin) * k as f64 / nb as f64;
        let b = hmin + (hmax - hmin) * (k + 1) as f64 / nb as f64;
        Rectangle::new([(0.0, a), (1.0, b)], colormap((k as f64 + 0.5) / nb as f64).filled())
    }))?;
    Ok(())
}

/// The flow map of a 2-D model: max-over-classes h as a colour map with region boundaries,
/// streamlines, demonstrations, support vectors (α, β) and attractors.
pub fn plot_flow_2d(f: &dyn Field, lo: &[f64], hi: &[f64], ov: &Overlay, path: &Path, title: &str) -> Result<()> {
    register_font();
    let r: PlotResult = (|| {
        let root = BitMapBackend::new(path, (1000, 820)).into_drawing_area();
        root.fill(&WHITE)?;
        let s = Slice {
            axes: (0, 1),
            fixed: vec![0.0; f.dim()],
            lo: (lo[0], lo[1]),
            hi: (hi[0], hi[1]),
            title: title.into(),
        };
        draw_slice(&root, f, &s, ov)?;
        root.present()?;
        Ok(())
    })();
    r.map_err(|e| perr(path, e))
}

/// The three coordinate planes through `point` of a 3-D (or higher) model, side by side.
pub fn plot_planes(
    f: &dyn Field,
    point: &[f64],
    lo: &[f64],
    hi: &[f64],
    ov: &Overlay,
    path: &Path,
    title: &str,
) -> Result<()> {
    register_font();
    let r: PlotResult = (|| {
        let root = BitMapBackend::new(path, (2100, 720)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, ("sans-serif", 24))?;
        let panels = root.split_evenly((1, 3));
        for (k, (i, j)) in [(0usize, 1usize), (0, 2), (1, 2)].into_iter().enumerate() {
            let other = 3 - i - j;
            let s = Slice {
                axes: (i, j),
                fixed: point.to_vec(),
                lo: (lo[i], lo[j]),
                hi: (hi[i], hi[j]),
                title: format!("plane x{other} = {:.3}", point[other]),
            };
            draw_slice(&panels[k], f, &s, ov)?;
        }
        root.present()?;
        Ok(())
    })();
    r.map_err(|e| perr(path, e))
}

/// 3-D trajectories (simulated, coloured by the class they end in) and demonstrations, in a
/// perspective projection.
pub fn plot_3d(
    f: &dyn Field,
    data: Option<&Dataset>,
    trajs: &[Trajectory],
    lo: &[f64],
    hi: &[f64],
    path: &Path,
    title: &str,
) -> Result<()> {
    register_font();
    let r: PlotResult = (|| {
        let root = BitMapBackend::new(path, (1000, 850)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root).caption(title, ("sans-serif", 22)).margin(20).build_cartesian_3d(
            lo[0]..hi[0],
            lo[2]..hi[2],
            lo[1]..hi[1],
        )?;
        chart.with_projection(|mut p| {
            p.pitch = 0.5;
            p.yaw = 0.6;
            p.scale = 0.85;
            p.into_matrix()
        });
        chart
            .configure_axes()
            .label_style(("sans-serif", 13))
            .x_formatter(&|v| format!("x0={v:.1}"))
            .y_formatter(&|v| format!("x2={v:.1}"))
            .z_formatter(&|v| format!("x1={v:.1}"))
            .draw()?;
        let mut labelled = vec![false; f.classes()];
        for t in trajs {
            let col = palette(t.winner).mix(0.6);
            let s =
                chart.draw_series(LineSeries::new(t.path.iter().map(|p| (p[0], p[2], p[1])), col.stroke_width(1)))?;
            if !labelled[t.winner] {
                let c = palette(t.winner);
                s.label(format!("simulated → {}", f.label(t.winner)))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
                labelled[t.winner] = true;
            }
        }
        if let Some(d) = data {
            for (k, c) in d.classes.iter().enumerate() {
                let col = palette(k);
                for (i, dm) in c.demos.iter().enumerate() {
                    let s = chart.draw_series(LineSeries::new(
                        dm.positions.iter().map(|p| (p[0], p[2], p[1])),
                        BLACK.stroke_width(2),
                    ))?;
                    if k == 0 && i == 0 {
                        s.label("demonstrations")
                            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
                    }
                    let _ = col;
                }
            }
        }
        chart
            .draw_series((0..f.classes()).map(|m| {
                let a = f.attractor(m);
                Circle::new((a[0], a[2], a[1]), 7, BLACK.filled())
            }))?
            .label("attractors x*")
            .legend(|(x, y)| Circle::new((x + 10, y), 6, BLACK.filled()));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()?;
        root.present()?;
        Ok(())
    })();
    r.map_err(|e| perr(path, e))
}
