//! The figure of a run (`path.png` or `path.svg`, [`crate::analysis::figure`]): top view (x–y)
//! and side view (x–z) of the flange path in equal aspect with the grasp points at the start and
//! the end of the run and the object's path, the run's events (object moving, released, landed,
//! arm pushed, winner changes, reach) numbered on the path, and below them the distance from the
//! flange to every grasp point against time, on a log scale, with the events and the reach
//! tolerance.

use std::path::Path;

use firmware_sim::plant::Scenario;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{grasp_world, Run};
use crate::analysis::figure::{layout, render, Area, DrawResult};
use crate::analysis::plot::{num, palette};
use crate::error::Result;

const DARK: RGBColor = RGBColor(25, 25, 25);

fn text_at(size: f64, c: &RGBColor, h: HPos, v: VPos) -> TextStyle<'static> {
    TextStyle { font: ("sans-serif", size).into_font(), color: c.to_backend_color(), pos: Pos::new(h, v) }
}

/// Something that happened during a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// When (s).
    pub t: f64,
    /// Until when, for an event that lasts (the object moving or falling).
    pub until: Option<f64>,
    /// What, in words.
    pub what: String,
    /// The sample nearest `t`.
    pub sample: usize,
}

/// The events of a run: the scenario's object event (moving or turning from its start to its
/// end, released and landed, or the push), changes of the winning class, and the reach.
pub fn events(run: &Run) -> Vec<Event> {
    let s = &run.samples;
    let Some(last) = s.last() else { return vec![] };
    let at = |t: f64| s.iter().position(|p| p.t >= t - 1e-9).unwrap_or(s.len() - 1);
    let sc = &run.scene;
    let mut ev = vec![];
    let mut push = |t: f64, until: Option<f64>, what: String| {
        if t <= last.t + 1e-9 {
            ev.push(Event { t, until, what, sample: at(t) });
        }
    };
    match run.scenario {
        Scenario::Static => {}
        Scenario::Moved => push(
            sc.event_time,
            Some(sc.event_time + sc.move_duration),
            format!("object moved by {} m", num(sc.move_offset.norm())),
        ),
        Scenario::Rotated => push(
            sc.event_time,
            Some(sc.event_time + sc.move_duration),
            format!("object turned by {}°", num(sc.turn_angle.to_degrees())),
        ),
        Scenario::Falling => {
            let landed = s.iter().find(|p| p.t >= sc.event_time && p.object.z <= sc.object_home.z + 1e-9).map(|p| p.t);
            push(sc.event_time, landed, "object released, falls".into());
            if let Some(t) = landed {
                push(t, None, "object landed".into());
            }
        }
        Scenario::Pushed => push(sc.event_time, None, "arm pushed".into()),
    }
    let mut changes = vec![];
    for w in s.windows(2) {
        if let (Some(a), Some(b)) = (w[0].winner, w[1].winner) {
            if a != b {
                changes.push((w[1].t, b));
            }
        }
    }
    // Winner changes are listed one by one while they are few.
    if changes.len() <= 8 {
        for (t, b) in changes {
            push(t, None, format!("winner → '{}'", run.labels.get(b).cloned().unwrap_or_default()));
        }
    }
    if let Some(m) = run.outcome.reached {
        push(
            run.outcome.time_s,
            None,
            format!(
                "reached '{}' (error {} mm)",
                run.labels.get(m).cloned().unwrap_or_default(),
                num(run.outcome.final_error_m * 1000.0)
            ),
        );
    }
    ev.sort_by(|a, b| a.t.total_cmp(&b.t));
    ev
}

/// Every `k`-th index (and the last) so that at most `n` remain.
fn decimate(len: usize, n: usize) -> Vec<usize> {
    let k = len.div_ceil(n.max(1)).max(1);
    let mut v: Vec<usize> = (0..len).step_by(k).collect();
    if len > 0 && v.last() != Some(&(len - 1)) {
        v.push(len - 1);
    }
    v
}

fn numbered(area: &Area, p: (i32, i32), n: usize) -> DrawResult {
    area.draw(&Circle::new(p, 9, WHITE.filled()))?;
    area.draw(&Circle::new(p, 9, BLACK.stroke_width(1)))?;
    area.draw(&Text::new(n.to_string(), p, text_at(12.0, &DARK, HPos::Center, VPos::Center)))?;
    Ok(())
}

/// Writes the figure of `run` to `path` (PNG, or SVG for a `.svg` path).
pub fn path_png(run: &Run, path: &Path) -> Result<()> {
    let title = format!(
        "asvm robot: scenario '{}', seed {}, reached {} in {:.2} s (error {:.1} mm)",
        run.scenario.name(),
        run.seed,
        run.outcome.reached.and_then(|m| run.labels.get(m).cloned()).unwrap_or_else(|| "nothing".into()),
        run.outcome.time_s,
        run.outcome.final_error_m * 1000.0
    );
    let size = (1500u32, 1180u32);
    let ev = events(run);
    render(path, size, &title, |root| {
        root.fill(&WHITE)?;
        root.draw(&Text::new(title.clone(), (size.0 as i32 / 2, 10), text_at(22.0, &DARK, HPos::Center, VPos::Top)))?;
        let body = root.split_vertically(44).1;
        let (views, time) = body.split_vertically(640);
        let (views, side) = views.split_horizontally(size.0 - 330);
        let panels = views.split_evenly((1, 2));
        let s = &run.samples;
        let (Some(first), Some(last)) = (s.first(), s.last()) else {
            body.draw(&Text::new("no samples recorded", (40, 40), text_at(18.0, &DARK, HPos::Left, VPos::Top)))?;
            return Ok(());
        };
        let idx = decimate(s.len(), 2500);
        let colors: Vec<RGBColor> = (0..run.grasps.len()).map(palette).collect();
        for (k, panel) in panels.iter().enumerate() {
            // k = 0: top view (x, y); k = 1: side view (x, z).
            let pick = |v: &nalgebra::Vector3<f64>| if k == 0 { (v.x, v.y) } else { (v.x, v.z) };
            let mut pts: Vec<(f64, f64)> = idx.iter().map(|&i| pick(&s[i].ee)).collect();
            pts.extend(idx.iter().map(|&i| pick(&s[i].object)));
            for g in &run.grasps {
                pts.push(pick(&grasp_world(&first.object, first.object_yaw, g)));
                pts.push(pick(&grasp_world(&last.object, last.object_yaw, g)));
            }
            let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
            for (x, y) in &pts {
                x0 = x0.min(*x);
                x1 = x1.max(*x);
                y0 = y0.min(*y);
                y1 = y1.max(*y);
            }
            let pad = 0.08 * (x1 - x0).max(y1 - y0).max(0.1);
            let (lo, hi) = ((x0 - pad, y0 - pad), (x1 + pad, y1 + pad));
            let build = |lo: (f64, f64), hi: (f64, f64)| {
                ChartBuilder::on(panel)
                    .caption(if k == 0 { "top view" } else { "side view" }, ("sans-serif", 18))
                    .margin(12)
                    .x_label_area_size(42)
                    .y_label_area_size(62)
                    .build_cartesian_2d(lo.0..hi.0, lo.1..hi.1)
            };
            let px = build(lo, hi)?.plotting_area().dim_in_pixel();
            let (w, h) = (px.0.max(1) as f64, px.1.max(1) as f64);
            let upp = ((hi.0 - lo.0) / w).max((hi.1 - lo.1) / h);
            let (cx, cy) = (0.5 * (lo.0 + hi.0), 0.5 * (lo.1 + hi.1));
            let (lo, hi) = ((cx - 0.5 * upp * w, cy - 0.5 * upp * h), (cx + 0.5 * upp * w, cy + 0.5 * upp * h));
            let mut chart = build(lo, hi)?;
            chart
                .configure_mesh()
                .light_line_style(WHITE.mix(0.0))
                .bold_line_style(RGBColor(220, 220, 220))
                .x_desc("x (m)")
                .y_desc(if k == 0 { "y (m)" } else { "z (m)" })
                .label_style(("sans-serif", 13))
                .axis_desc_style(("sans-serif", 16))
                .draw()?;
            if k == 1 {
                let z = run.scene.table_z;
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(lo.0, lo.1.min(z)), (hi.0, z)],
                    RGBColor(200, 180, 150).mix(0.35).filled(),
                )))?;
                chart.draw_series(std::iter::once(Text::new(
                    " table",
                    (lo.0, z),
                    text_at(13.0, &RGBColor(120, 100, 70), HPos::Left, VPos::Bottom),
                )))?;
            }
            chart.draw_series(std::iter::once(PathElement::new(
                idx.iter().map(|&i| pick(&s[i].object)).collect::<Vec<_>>(),
                RGBColor(90, 90, 90).stroke_width(2),
            )))?;
            chart.draw_series(std::iter::once(PathElement::new(
                idx.iter().map(|&i| pick(&s[i].ee)).collect::<Vec<_>>(),
                BLUE.stroke_width(2),
            )))?;
            chart.draw_series(std::iter::once(Circle::new(pick(&first.ee), 6, BLUE.filled())))?;
            chart.draw_series(std::iter::once(Circle::new(pick(&last.object), 6, RGBColor(90, 90, 90).filled())))?;
            for (m, g) in run.grasps.iter().enumerate() {
                let c = colors[m];
                let g0 = grasp_world(&first.object, first.object_yaw, g);
                let g1 = grasp_world(&last.object, last.object_yaw, g);
                chart.draw_series(std::iter::once(
                    EmptyElement::at(pick(&g0)) + PathElement::new(vec![(-6, -6), (6, 6)], c.stroke_width(2)),
                ))?;
                chart.draw_series(std::iter::once(
                    EmptyElement::at(pick(&g0)) + PathElement::new(vec![(-6, 6), (6, -6)], c.stroke_width(2)),
                ))?;
                let tri = |r: i32| vec![(0, -r), (r * 87 / 100, r / 2), (-r * 87 / 100, r / 2)];
                chart
                    .draw_series(std::iter::once(EmptyElement::at(pick(&g1)) + Polygon::new(tri(9), BLACK.filled())))?;
                chart.draw_series(std::iter::once(EmptyElement::at(pick(&g1)) + Polygon::new(tri(7), c.filled())))?;
            }
            // Markers of events at one place stack upwards instead of hiding each other.
            let mut placed: Vec<(i32, i32)> = vec![];
            for (n, e) in ev.iter().enumerate() {
                let p = chart.backend_coord(&pick(&s[e.sample].ee));
                let mut at = (p.0 + 14, p.1 - 14);
                while placed.iter().any(|q| (q.0 - at.0).abs() < 19 && (q.1 - at.1).abs() < 19) {
                    at.1 -= 20;
                }
                placed.push(at);
                root.draw(&PathElement::new(vec![p, (at.0 - 4, at.1 + 4)], BLACK.stroke_width(1)))?;
                numbered(root, at, n + 1)?;
            }
        }
        // The legend of the views and the events.
        let mut y = 20;
        let lx = 12;
        let row = 21;
        let item = |y: i32, label: &str| -> DrawResult {
            side.draw(&Text::new(label.to_string(), (lx + 34, y), text_at(13.0, &DARK, HPos::Left, VPos::Center)))?;
            Ok(())
        };
        side.draw(&PathElement::new(vec![(lx, y), (lx + 24, y)], BLUE.stroke_width(2)))?;
        item(y, "flange path (● start)")?;
        y += row;
        side.draw(&PathElement::new(vec![(lx, y), (lx + 24, y)], RGBColor(90, 90, 90).stroke_width(2)))?;
        item(y, "object origin (● end)")?;
        y += row;
        for (m, l) in run.labels.iter().enumerate() {
            let c = colors[m];
            side.draw(&PathElement::new(vec![(lx + 6, y - 5), (lx + 16, y + 5)], c.stroke_width(2)))?;
            side.draw(&PathElement::new(vec![(lx + 6, y + 5), (lx + 16, y - 5)], c.stroke_width(2)))?;
            item(y, &format!("grasp '{l}': × at start, ▲ at end"))?;
            y += row;
        }
        y += 10;
        if !ev.is_empty() {
            side.draw(&Text::new("events", (lx, y), text_at(15.0, &DARK, HPos::Left, VPos::Center)))?;
            y += row;
        }
        for (n, e) in ev.iter().enumerate() {
            numbered(&side, (lx + 12, y), n + 1)?;
            let when = match e.until {
                Some(u) => format!("t = {}–{} s", num(e.t), num(u)),
                None => format!("t = {} s", num(e.t)),
            };
            let label = format!("{when}: {}", e.what);
            let l = layout(&label, 13.0);
            if l.width > 280.0 {
                item(y, &when)?;
                y += row - 4;
                item(y, &e.what)?;
            } else {
                item(y, &label)?;
            }
            y += row;
        }
        // Distance to every grasp point against time.
        let dist: Vec<Vec<(f64, f64)>> = (0..run.grasps.len())
            .map(|m| {
                idx.iter()
                    .map(|&i| {
                        let p = &s[i];
                        (p.t, (p.ee - grasp_world(&p.object, p.object_yaw, &run.grasps[m])).norm())
                    })
                    .collect()
            })
            .collect();
        let tol = run.scene.tolerance;
        let dmin = dist.iter().flatten().map(|p| p.1).fold(f64::INFINITY, f64::min).min(tol).max(1e-5) * 0.5;
        let dmax = dist.iter().flatten().map(|p| p.1).fold(tol, f64::max) * 1.5;
        let t1 = last.t.max(1e-3);
        let (plot, tside) = time.split_horizontally(size.0 - 330);
        let mut chart = ChartBuilder::on(&plot)
            .caption("distance from the flange to each grasp point", ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(80)
            .build_cartesian_2d(0.0..t1, (dmin..dmax).log_scale())?;
        chart
            .configure_mesh()
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(RGBColor(220, 220, 220))
            .x_desc("time t (s)")
            .y_desc("distance (m, log scale)")
            .y_label_formatter(&|v| num(*v))
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        for e in &ev {
            if let Some(u) = e.until {
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(e.t, dmin), (u.min(t1), dmax)],
                    RGBColor(255, 170, 60).mix(0.18).filled(),
                )))?;
            }
        }
        // The winner's grasp point: a wide grey band under its class's line.
        let winner_d: Vec<(f64, f64)> = idx
            .iter()
            .filter_map(|&i| {
                let p = &s[i];
                p.winner.map(|w| (p.t, (p.ee - grasp_world(&p.object, p.object_yaw, &run.grasps[w])).norm()))
            })
            .collect();
        chart.draw_series(std::iter::once(PathElement::new(
            winner_d,
            RGBColor(120, 120, 120).mix(0.35).stroke_width(9),
        )))?;
        for (m, d) in dist.iter().enumerate() {
            chart.draw_series(std::iter::once(PathElement::new(d.clone(), colors[m].stroke_width(2))))?;
        }
        chart.draw_series(std::iter::once(DashedPathElement::new(
            vec![(0.0, tol), (t1, tol)],
            6,
            4,
            BLACK.stroke_width(1),
        )))?;
        chart.draw_series(std::iter::once(Text::new(
            format!("reach tolerance {} mm", num(tol * 1000.0)),
            (0.01 * t1, tol),
            text_at(13.0, &DARK, HPos::Left, VPos::Bottom),
        )))?;
        for (n, e) in ev.iter().enumerate() {
            chart.draw_series(std::iter::once(DashedPathElement::new(
                vec![(e.t, dmin), (e.t, dmax)],
                3,
                3,
                BLACK.mix(0.6).stroke_width(1),
            )))?;
            let p = chart.backend_coord(&(e.t, dmax));
            numbered(root, (p.0, p.1 + 12 + 20 * (n as i32 % 2)), n + 1)?;
        }
        let mut y = 30;
        for (m, l) in run.labels.iter().enumerate() {
            tside.draw(&PathElement::new(vec![(lx, y), (lx + 24, y)], colors[m].stroke_width(2)))?;
            tside.draw(&Text::new(
                format!("to grasp '{l}'"),
                (lx + 34, y),
                text_at(13.0, &DARK, HPos::Left, VPos::Center),
            ))?;
            y += row;
        }
        tside
            .draw(&PathElement::new(vec![(lx, y), (lx + 24, y)], RGBColor(120, 120, 120).mix(0.35).stroke_width(9)))?;
        tside.draw(&Text::new(
            "to the winning class's grasp",
            (lx + 34, y),
            text_at(13.0, &DARK, HPos::Left, VPos::Center),
        ))?;
        y += row;
        if ev.iter().any(|e| e.until.is_some()) {
            tside.draw(&Rectangle::new([(lx, y - 6), (lx + 24, y + 6)], RGBColor(255, 170, 60).mix(0.35).filled()))?;
            tside.draw(&Text::new("object moving", (lx + 34, y), text_at(13.0, &DARK, HPos::Left, VPos::Center)))?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::decimate;

    #[test]
    fn decimation_keeps_the_ends() {
        assert_eq!(decimate(10, 100), (0..10).collect::<Vec<_>>());
        let d = decimate(12001, 2500);
        assert!(d.len() <= 2502 && d[0] == 0 && *d.last().unwrap() == 12000);
        assert!(decimate(0, 5).is_empty());
    }
}
