//! The PNG of a run: top view (x–y) and side view (x–z) of the flange path, the grasp points at
//! the start and the end of the run, and the object origin.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;

use super::{grasp_world, Run};
use crate::error::{Result, TrainError};

static FONT: Once = Once::new();

fn register() {
    FONT.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../../assets/DejaVuSans.ttf"),
        );
    });
}

fn err(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::io(path, std::io::Error::other(e.to_string()))
}

/// Writes the two-view plot of `run` to `path`.
pub fn path_png(run: &Run, path: &Path) -> Result<()> {
    register();
    let root = BitMapBackend::new(path, (1400, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let title = format!(
        "asvm robot: scenario '{}', seed {}, reached {} in {:.2} s (error {:.1} mm)",
        run.scenario.name(),
        run.seed,
        run.outcome.reached.and_then(|m| run.labels.get(m).cloned()).unwrap_or_else(|| "nothing".into()),
        run.outcome.time_s,
        run.outcome.final_error_m * 1000.0
    );
    let root = root.titled(&title, ("sans-serif", 22)).map_err(|e| err(path, e))?;
    let panels = root.split_evenly((1, 2));
    let s = &run.samples;
    let (first, last) = match (s.first(), s.last()) {
        (Some(a), Some(b)) => (a, b),
        _ => return Ok(()),
    };
    let colors = [RGBColor(200, 30, 30), RGBColor(30, 140, 30), RGBColor(120, 30, 180), RGBColor(200, 120, 0)];
    for (k, panel) in panels.iter().enumerate() {
        // k = 0: top view (x, y); k = 1: side view (x, z).
        let pick = |v: &nalgebra::Vector3<f64>| if k == 0 { (v.x, v.y) } else { (v.x, v.z) };
        let mut pts: Vec<(f64, f64)> = s.iter().map(|p| pick(&p.ee)).collect();
        pts.extend(s.iter().map(|p| pick(&p.object)));
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for (x, y) in &pts {
            x0 = x0.min(*x);
            x1 = x1.max(*x);
            y0 = y0.min(*y);
            y1 = y1.max(*y);
        }
        let span = (x1 - x0).max(y1 - y0).max(0.2) * 0.6 + 0.05;
        let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        let mut chart = ChartBuilder::on(panel)
            .caption(if k == 0 { "top view" } else { "side view" }, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(cx - span..cx + span, cy - span..cy + span)
            .map_err(|e| err(path, e))?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc(if k == 0 { "y (m)" } else { "z (m)" })
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|e| err(path, e))?;
        chart
            .draw_series(LineSeries::new(s.iter().map(|p| pick(&p.ee)), BLUE.stroke_width(2)))
            .map_err(|e| err(path, e))?
            .label("end-effector path")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
        chart
            .draw_series(LineSeries::new(s.iter().map(|p| pick(&p.object)), BLACK.mix(0.5)))
            .map_err(|e| err(path, e))?
            .label("object origin")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.5)));
        chart
            .draw_series(std::iter::once(Circle::new(pick(&first.ee), 6, BLUE.filled())))
            .map_err(|e| err(path, e))?
            .label("start")
            .legend(|(x, y)| Circle::new((x + 10, y), 5, BLUE.filled()));
        chart
            .draw_series(std::iter::once(Circle::new(pick(&last.object), 40, BLACK.mix(0.25).filled())))
            .map_err(|e| err(path, e))?
            .label("object (final)")
            .legend(|(x, y)| Circle::new((x + 10, y), 6, BLACK.mix(0.25).filled()));
        for (m, g) in run.grasps.iter().enumerate() {
            let c = colors[m % colors.len()];
            let g0 = grasp_world(&first.object, first.object_yaw, g);
            let g1 = grasp_world(&last.object, last.object_yaw, g);
            chart
                .draw_series(std::iter::once(Cross::new(pick(&g0), 6, c.stroke_width(2))))
                .map_err(|e| err(path, e))?;
            chart
                .draw_series(std::iter::once(TriangleMarker::new(pick(&g1), 8, c.filled())))
                .map_err(|e| err(path, e))?
                .label(format!("grasp '{}' (× start, ▲ end)", run.labels[m]))
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, c.filled()));
        }
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 13))
            .border_style(BLACK)
            .background_style(WHITE.mix(0.85))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| err(path, e))?;
    }
    root.present().map_err(|e| err(path, e))?;
    Ok(())
}
