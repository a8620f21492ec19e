//! Evenly spaced streamlines of a planar vector field (Jobard & Lefer, 1997), for the flow
//! figures.
//!
//! Each streamline follows the unit direction v/‖v‖ of the field in arclength with the adaptive
//! Dormand–Prince 5(4) pair, in both directions from its seed. It stops
//! - within [`StreamOptions::sink_radius`] of a sink (the attractors),
//! - where the field stalls (‖v‖ below [`StreamOptions::stall`]) or is not finite,
//! - where the field jumps and the flows meet: at the border of two regions the step shrinks to
//!   [`StreamOptions::min_step`], and a direction that turns by more than 60° across the jump,
//!   or a line that keeps crossing it (sliding along the border), ends there instead of
//!   zig-zagging along the border,
//! - closer than `test_ratio × sep` to another streamline, at the plot's edge, or after
//!   [`StreamOptions::max_length`].
//!
//! Seeds lie on a regular grid of spacing `sep`; a seed closer than `sep` to a streamline drawn
//! already is skipped, so no two streamlines come closer than `test_ratio × sep`.

use std::collections::HashMap;
use std::f64::consts::FRAC_PI_2;

/// Settings (plane units).
#[derive(Debug, Clone)]
pub struct StreamOptions {
    /// Lower corner of the domain.
    pub lo: (f64, f64),
    /// Upper corner.
    pub hi: (f64, f64),
    /// Separation of the seeds and of the streamlines.
    pub sep: f64,
    /// A streamline stops this fraction of `sep` from another (default 0.5).
    pub test_ratio: f64,
    /// Largest step.
    pub max_step: f64,
    /// Smallest step.
    pub min_step: f64,
    /// Local error allowed per step.
    pub tol: f64,
    /// Where streamlines end (attractors).
    pub sinks: Vec<(f64, f64)>,
    /// Stop within this distance of a sink.
    pub sink_radius: f64,
    /// ‖v‖ below this is a stall.
    pub stall: f64,
    /// Longest streamline (each direction).
    pub max_length: f64,
    /// Shortest streamline kept (both directions together).
    pub min_length: f64,
}

impl StreamOptions {
    /// Settings for the box `lo..hi`, streamlines `sep` apart, stalls below `stall`.
    pub fn new(lo: (f64, f64), hi: (f64, f64), sep: f64, stall: f64) -> Self {
        let ext = (hi.0 - lo.0).max(hi.1 - lo.1);
        StreamOptions {
            lo,
            hi,
            sep,
            test_ratio: 0.5,
            max_step: 0.25 * sep,
            min_step: 1e-4 * ext,
            tol: 2e-5 * ext,
            sinks: vec![],
            sink_radius: 0.5 * sep,
            stall,
            max_length: 6.0 * ext,
            min_length: 1.5 * sep,
        }
    }
}

/// Why a streamline (one direction) ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    /// Reached sink k.
    Sink(usize),
    /// The field stalled or stopped being finite.
    Stalled,
    /// The direction jumped (a border where flows meet).
    Discontinuity,
    /// Came too close to another streamline.
    TooClose,
    /// Left the domain.
    Boundary,
    /// Reached the longest length.
    MaxLength,
}

/// One streamline, in the field's direction.
#[derive(Debug, Clone)]
pub struct Streamline {
    /// Points from the upstream end to the downstream end.
    pub points: Vec<(f64, f64)>,
    /// Why the downstream end ended.
    pub end: End,
    /// Why the upstream end ended.
    pub start: End,
}

impl Streamline {
    /// Arclength.
    pub fn length(&self) -> f64 {
        self.points.windows(2).map(|w| dist(w[0], w[1])).sum()
    }
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

/// Points of the streamlines drawn so far, bucketed by cells of `sep`.
struct Occupancy {
    cell: f64,
    lo: (f64, f64),
    map: HashMap<(i64, i64), Vec<(f64, f64)>>,
}

impl Occupancy {
    fn key(&self, p: (f64, f64)) -> (i64, i64) {
        (((p.0 - self.lo.0) / self.cell).floor() as i64, ((p.1 - self.lo.1) / self.cell).floor() as i64)
    }
    fn add(&mut self, p: (f64, f64)) {
        let k = self.key(p);
        self.map.entry(k).or_default().push(p);
    }
    /// Whether some point lies within `r` (≤ cell) of `p`.
    fn near(&self, p: (f64, f64), r: f64) -> bool {
        let (i, j) = self.key(p);
        (-1..=1).any(|di| {
            (-1..=1).any(|dj| self.map.get(&(i + di, j + dj)).is_some_and(|v| v.iter().any(|q| dist(p, *q) < r)))
        })
    }
}

/// The points of the line being traced, with their arclength.
struct Own {
    cell: f64,
    /// Per cell: (point, arclength).
    map: HashMap<(i64, i64), Vec<Marked>>,
}

type Marked = ((f64, f64), f64);

impl Own {
    fn key(&self, p: (f64, f64)) -> (i64, i64) {
        ((p.0 / self.cell).floor() as i64, (p.1 / self.cell).floor() as i64)
    }
    fn add(&mut self, p: (f64, f64), s: f64) {
        let k = self.key(p);
        self.map.entry(k).or_default().push((p, s));
    }
    /// Whether a point of arclength below `before` lies within `r` (≤ cell) of `p`.
    fn near_before(&self, p: (f64, f64), r: f64, before: f64) -> bool {
        let (i, j) = self.key(p);
        (-1..=1).any(|di| {
            (-1..=1).any(|dj| {
                self.map.get(&(i + di, j + dj)).is_some_and(|v| v.iter().any(|(q, s)| *s < before && dist(p, *q) < r))
            })
        })
    }
}

fn angle(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 * b.0 + a.1 * b.1).clamp(-1.0, 1.0).acos()
}

/// Where the direction jumps between `p` and `q`: bisects towards the half that turns more until
/// the turn is spread out (no jump: None) or lies within `min_step` (a jump: the points on
/// either side of it).
fn jump(
    dir: &dyn Fn((f64, f64)) -> Option<(f64, f64)>,
    p: (f64, f64),
    q: (f64, f64),
    min_step: f64,
) -> Option<((f64, f64), (f64, f64))> {
    let (mut a, mut b) = (p, q);
    let (mut da, mut db) = (dir(a)?, dir(b)?);
    loop {
        if angle(da, db) < 10f64.to_radians() {
            return None;
        }
        if dist(a, b) < min_step {
            return Some((a, b));
        }
        let m = (0.5 * (a.0 + b.0), 0.5 * (a.1 + b.1));
        let Some(dm) = dir(m) else { return Some((a, b)) };
        if angle(da, dm) >= angle(dm, db) {
            (b, db) = (m, dm);
        } else {
            (a, da) = (m, dm);
        }
    }
}

/// One Dormand–Prince 5(4) step of `dir` from `p` with step `h`: the 5th-order point and the
/// error estimate, or None where the direction is undefined.
fn dp45(dir: &dyn Fn((f64, f64)) -> Option<(f64, f64)>, p: (f64, f64), h: f64) -> Option<((f64, f64), f64)> {
    const A: [[f64; 6]; 6] = [
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
        [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0, 0.0],
        [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0, 0.0],
        [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0],
    ];
    const B5: [f64; 7] = [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0, 0.0];
    const B4: [f64; 7] =
        [5179.0 / 57600.0, 0.0, 7571.0 / 16695.0, 393.0 / 640.0, -92097.0 / 339200.0, 187.0 / 2100.0, 1.0 / 40.0];
    let mut k = [(0.0, 0.0); 7];
    k[0] = dir(p)?;
    for s in 1..7 {
        let (mut x, mut y) = p;
        for (r, kr) in k.iter().enumerate().take(s) {
            x += h * A[s - 1][r] * kr.0;
            y += h * A[s - 1][r] * kr.1;
        }
        k[s] = dir((x, y))?;
    }
    let (mut x5, mut y5, mut ex, mut ey) = (p.0, p.1, 0.0, 0.0);
    for s in 0..7 {
        x5 += h * B5[s] * k[s].0;
        y5 += h * B5[s] * k[s].1;
        ex += h * (B5[s] - B4[s]) * k[s].0;
        ey += h * (B5[s] - B4[s]) * k[s].1;
    }
    Some(((x5, y5), (ex * ex + ey * ey).sqrt()))
}

/// Integrates from `seed` along `sign × v/‖v‖`; `occ` (other streamlines) ends it when near.
fn trace(
    field: &dyn Fn(f64, f64) -> Option<(f64, f64)>,
    seed: (f64, f64),
    sign: f64,
    o: &StreamOptions,
    occ: Option<&Occupancy>,
) -> (Vec<(f64, f64)>, End) {
    let dir = |p: (f64, f64)| -> Option<(f64, f64)> {
        let (u, v) = field(p.0, p.1)?;
        let n = (u * u + v * v).sqrt();
        (n.is_finite() && n > o.stall).then(|| (sign * u / n, sign * v / n))
    };
    let inside = |p: (f64, f64)| p.0 >= o.lo.0 && p.0 <= o.hi.0 && p.1 >= o.lo.1 && p.1 <= o.hi.1;
    let mut pts = vec![seed];
    let mut p = seed;
    let mut h = o.max_step;
    let mut len = 0.0;
    let Some(mut last_dir) = dir(p) else { return (pts, End::Stalled) };
    let mut own = Own { cell: o.sep, map: HashMap::new() };
    own.add(p, 0.0);
    // Arclengths of the steps taken at the smallest step with the error still above the
    // tolerance (across a jump of the field): many within half a separation is a line sliding
    // along a border where the flows meet at an angle.
    let mut forced: Vec<f64> = vec![];
    loop {
        if let Some(k) = o.sinks.iter().position(|s| dist(*s, p) <= o.sink_radius) {
            return (pts, End::Sink(k));
        }
        if len >= o.max_length {
            return (pts, End::MaxLength);
        }
        let step = dp45(&dir, p, h);
        let accepted = match step {
            Some((q, err)) if err <= o.tol || h <= o.min_step => {
                // At the smallest step a direction that turns back is a border where flows meet.
                let d = ((q.0 - p.0) / h, (q.1 - p.1) / h);
                if d.0 * last_dir.0 + d.1 * last_dir.1 < 0.0 {
                    return (pts, End::Discontinuity);
                }
                if err > o.tol {
                    forced.retain(|s| *s > len - 0.5 * o.sep);
                    forced.push(len);
                    if forced.len() > 6 {
                        return (pts, End::Discontinuity);
                    }
                }
                let grow = if err > 0.0 { (0.9 * (o.tol / err).powf(0.2)).clamp(0.2, 2.0) } else { 2.0 };
                Some((q, grow, err > o.tol))
            }
            Some((_, err)) => {
                h = (h * (0.9 * (o.tol / err).powf(0.2)).clamp(0.1, 0.5)).max(o.min_step);
                None
            }
            None if h > o.min_step => {
                h = (0.25 * h).max(o.min_step);
                None
            }
            None => return (pts, End::Stalled),
        };
        let Some((q, grow, jumped)) = accepted else { continue };
        if !inside(q) {
            return (pts, End::Boundary);
        }
        if occ.is_some_and(|oc| oc.near(q, o.test_ratio * o.sep)) {
            return (pts, End::TooClose);
        }
        // Self-approach (a spiral or a cycle): stop within the test distance of this line's own
        // points more than two separations behind.
        if own.near_before(q, o.test_ratio * o.sep, len - 2.0 * o.sep) {
            return (pts, End::TooClose);
        }
        let Some(nd) = dir(q) else { return (pts, End::Stalled) };
        // A jump of the field between p and q: the flows meet head on, or the line would slide
        // along it (a short step along the new direction crosses back).
        if angle(last_dir, nd) > 20f64.to_radians() || jumped {
            if let Some((before, after)) = jump(&dir, p, q, o.min_step) {
                let (d1, d2) = (dir(before), dir(after));
                let probe = d2.and_then(|d| dir((after.0 + 4.0 * o.min_step * d.0, after.1 + 4.0 * o.min_step * d.1)));
                let meets = match (d1, d2, probe) {
                    (Some(d1), Some(d2), Some(pr)) => angle(d1, d2) > FRAC_PI_2 || angle(pr, d2) > 10f64.to_radians(),
                    _ => true,
                };
                if meets {
                    pts.push(before);
                    return (pts, End::Discontinuity);
                }
            }
        }
        len += dist(p, q);
        last_dir = nd;
        p = q;
        pts.push(p);
        own.add(p, len);
        h = (h * grow).clamp(o.min_step, o.max_step);
    }
}

/// One streamline through `seed`, both directions, ignoring any others.
pub fn streamline(field: &dyn Fn(f64, f64) -> Option<(f64, f64)>, seed: (f64, f64), o: &StreamOptions) -> Streamline {
    let (mut back, start) = trace(field, seed, -1.0, o, None);
    let (fwd, end) = trace(field, seed, 1.0, o, None);
    back.reverse();
    back.extend_from_slice(&fwd[1..]);
    Streamline { points: back, end, start }
}

/// Evenly spaced streamlines over the domain (see the module docs).
pub fn even_streamlines(field: &dyn Fn(f64, f64) -> Option<(f64, f64)>, o: &StreamOptions) -> Vec<Streamline> {
    let mut occ = Occupancy { cell: o.sep, lo: o.lo, map: HashMap::new() };
    let nx = (((o.hi.0 - o.lo.0) / o.sep).floor() as usize).max(1);
    let ny = (((o.hi.1 - o.lo.1) / o.sep).floor() as usize).max(1);
    let mut out = vec![];
    for j in 0..ny {
        for i in 0..nx {
            let seed = (o.lo.0 + (i as f64 + 0.5) * o.sep, o.lo.1 + (j as f64 + 0.5) * o.sep);
            if occ.near(seed, o.sep) || o.sinks.iter().any(|s| dist(*s, seed) <= o.sink_radius) {
                continue;
            }
            let (mut back, start) = trace(field, seed, -1.0, o, Some(&occ));
            let (fwd, end) = trace(field, seed, 1.0, o, Some(&occ));
            back.reverse();
            back.extend_from_slice(&fwd[1..]);
            let line = Streamline { points: back, end, start };
            if line.length() < o.min_length {
                continue;
            }
            // Points are bucketed densely enough that the test distance sees every stretch.
            for w in line.points.windows(2) {
                let n = (dist(w[0], w[1]) / (0.25 * o.sep)).ceil().max(1.0) as usize;
                for k in 0..n {
                    let t = k as f64 / n as f64;
                    occ.add((w[0].0 + t * (w[1].0 - w[0].0), w[0].1 + t * (w[1].1 - w[0].1)));
                }
            }
            if let Some(p) = line.points.last() {
                occ.add(*p);
            }
            out.push(line);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spiral(x: f64, y: f64) -> Option<(f64, f64)> {
        // A stable focus at (0.3, −0.2).
        let (a, b) = (x - 0.3, y + 0.2);
        Some((-a - 2.0 * b, 2.0 * a - b))
    }

    #[test]
    fn a_streamline_of_a_stable_focus_ends_at_the_attractor() {
        let mut o = StreamOptions::new((-2.0, -2.0), (2.0, 2.0), 0.1, 1e-9);
        o.sinks = vec![(0.3, -0.2)];
        o.sink_radius = 0.02;
        let s = streamline(&spiral, (1.7, 1.5), &o);
        assert_eq!(s.end, End::Sink(0), "{:?}", s.end);
        let last = *s.points.last().unwrap();
        assert!(dist(last, (0.3, -0.2)) <= 0.02 + 1e-9);
        // It follows the flow: every step goes along v, not against it.
        for w in s.points.windows(2) {
            let v = spiral(w[0].0, w[0].1).unwrap();
            let d = (w[1].0 - w[0].0, w[1].1 - w[0].1);
            assert!(v.0 * d.0 + v.1 * d.1 > 0.0);
        }
        // Accurate: the exact trajectory of a focus keeps the angle-vs-log-radius relation
        // θ = θ0 − 2 ln(r/r0) (rate 2 in angle per unit of radial decay).
        let polar = |p: (f64, f64)| {
            let (a, b) = (p.0 - 0.3, p.1 + 0.2);
            ((a * a + b * b).sqrt(), b.atan2(a))
        };
        let (r0, _) = polar((1.7, 1.5));
        let seed_k = s.points.iter().position(|p| *p == (1.7, 1.5)).unwrap();
        let mut unwrapped = polar(s.points[seed_k]).1;
        let mut prev = unwrapped;
        for p in &s.points[seed_k + 1..] {
            let (r, t) = polar(*p);
            let mut d = t - prev;
            while d > std::f64::consts::PI {
                d -= 2.0 * std::f64::consts::PI;
            }
            while d < -std::f64::consts::PI {
                d += 2.0 * std::f64::consts::PI;
            }
            unwrapped += d;
            prev = t;
            let expect = polar((1.7, 1.5)).1 - 2.0 * (r / r0).ln();
            if r > 0.1 {
                assert!((unwrapped - expect).abs() < 1e-3, "angle {unwrapped} vs {expect} at r = {r}");
            }
        }
    }

    #[test]
    fn flows_meeting_at_a_border_end_there_without_zig_zag() {
        // Both sides push towards x = 0 and drift up: the RK steps would cross and re-cross.
        let f = |x: f64, _: f64| Some((if x > 0.0 { -1.0 } else { 1.0 }, 0.3));
        let o = StreamOptions::new((-1.0, -1.0), (1.0, 1.0), 0.1, 1e-9);
        let mut fwd = o.clone();
        fwd.max_length = 10.0;
        let s = streamline(&f, (0.6, -0.9), &fwd);
        assert_eq!(s.end, End::Discontinuity);
        let last = *s.points.last().unwrap();
        assert!(last.0.abs() < 0.01, "ended at {last:?}");
        assert!(s.points.iter().all(|p| p.0 > -1e-3), "crossed the border");
    }

    #[test]
    fn a_line_meeting_a_border_at_an_angle_stops_instead_of_sliding_along_it() {
        // Both sides drift up and push towards x = 0 at 27° from it: the solution would slide up
        // the border (x = 0) in a zig-zag of tiny steps.
        let f = |x: f64, _: f64| Some((if x > 0.0 { -0.5 } else { 0.5 }, 1.0));
        let mut o = StreamOptions::new((-1.0, -1.0), (1.0, 1.0), 0.1, 1e-9);
        o.max_length = 10.0;
        let s = streamline(&f, (0.6, -0.9), &o);
        assert_eq!(s.end, End::Discontinuity);
        let last = *s.points.last().unwrap();
        // It meets the border at y = -0.9 + 0.6 / 0.5 = 0.3 and ends there.
        assert!(last.0.abs() < 0.01 && (last.1 - 0.3).abs() < 0.05, "ended at {last:?}");
    }

    #[test]
    fn a_line_crossing_a_jump_goes_on() {
        // The flow turns by 33° at x = 0 but passes through: the line crosses and goes on.
        let f = |x: f64, _: f64| Some((1.0, if x > 0.0 { -0.3 } else { 0.3 }));
        let mut o = StreamOptions::new((-1.0, -1.0), (1.0, 1.0), 0.1, 1e-9);
        o.max_length = 10.0;
        let s = streamline(&f, (-0.9, 0.0), &o);
        assert_eq!(s.end, End::Boundary);
        assert!(s.points.last().unwrap().0 > 0.95, "{:?}", s.points.last());
    }

    #[test]
    fn even_streamlines_keep_their_distance_and_fill_the_domain() {
        let f = |x: f64, y: f64| Some((1.0, 0.3 * (3.0 * x).sin() + 0.1 * y));
        let o = StreamOptions::new((0.0, 0.0), (1.0, 1.0), 0.08, 1e-9);
        let lines = even_streamlines(&f, &o);
        assert!(lines.len() >= 8, "{} lines", lines.len());
        for (a, la) in lines.iter().enumerate() {
            for lb in &lines[a + 1..] {
                for p in &la.points {
                    for q in &lb.points {
                        assert!(dist(*p, *q) >= 0.5 * o.sep * 0.9, "streamlines {p:?} and {q:?} touch");
                    }
                }
            }
        }
        // No spot of the domain is farther than 1.5 separations from a streamline.
        for i in 0..10 {
            for j in 0..10 {
                let p = (0.05 + 0.1 * i as f64, 0.05 + 0.1 * j as f64);
                let d = lines.iter().flat_map(|l| l.points.iter()).map(|q| dist(p, *q)).fold(f64::INFINITY, f64::min);
                assert!(d < 1.5 * o.sep, "{p:?} is {d} from every streamline");
            }
        }
    }

    #[test]
    fn a_stalled_field_ends_the_line() {
        let f = |x: f64, y: f64| Some((-x * x * x, -y * y * y));
        let mut o = StreamOptions::new((-1.0, -1.0), (1.0, 1.0), 0.1, 1e-3);
        o.max_length = 50.0;
        let s = streamline(&f, (0.9, 0.7), &o);
        assert_eq!(s.end, End::Stalled);
    }
}
