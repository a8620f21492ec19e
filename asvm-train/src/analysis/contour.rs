//! Marching squares: the curves where a function sampled on a regular grid crosses a level, as
//! polylines, the crossing on each cell edge placed by linear interpolation. The figures draw
//! region borders with it (the zero set of h_m − max_{k≠m} h_k) instead of cell staircases.
//!
//! Segments are joined into polylines through the cell edges they share, so a closed curve comes
//! back as one polyline whose last point equals its first. A saddle cell (two opposite corners
//! above the level) is resolved by the mean of its four corners.

use std::collections::HashMap;

/// Values on a regular grid of `nx × ny` nodes spanning `lo..=hi`, row-major (`i + nx·j`).
#[derive(Debug, Clone)]
pub struct Grid {
    /// Nodes along x.
    pub nx: usize,
    /// Nodes along y.
    pub ny: usize,
    /// Lower corner.
    pub lo: (f64, f64),
    /// Upper corner.
    pub hi: (f64, f64),
    /// The values (NaN where unknown: no curve crosses a cell with a NaN corner).
    pub values: Vec<f64>,
}

impl Grid {
    /// The position of node (i, j).
    pub fn node(&self, i: usize, j: usize) -> (f64, f64) {
        let t = |k: usize, n: usize| if n > 1 { k as f64 / (n - 1) as f64 } else { 0.0 };
        (self.lo.0 + t(i, self.nx) * (self.hi.0 - self.lo.0), self.lo.1 + t(j, self.ny) * (self.hi.1 - self.lo.1))
    }

    /// The value at node (i, j).
    pub fn at(&self, i: usize, j: usize) -> f64 {
        self.values[i + self.nx * j]
    }

    /// Samples `f` at every node.
    pub fn sample(nx: usize, ny: usize, lo: (f64, f64), hi: (f64, f64), f: impl Fn(f64, f64) -> f64) -> Grid {
        let mut g = Grid { nx, ny, lo, hi, values: vec![] };
        g.values = (0..nx * ny)
            .map(|k| {
                let p = g.node(k % nx, k / nx);
                f(p.0, p.1)
            })
            .collect();
        g
    }
}

/// A cell edge: horizontal from node (i, j) to (i+1, j), or vertical from (i, j) to (i, j+1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Edge {
    H(usize, usize),
    V(usize, usize),
}

/// The level-`level` curves of `g` (see the module docs).
pub fn contour(g: &Grid, level: f64) -> Vec<Vec<(f64, f64)>> {
    if g.nx < 2 || g.ny < 2 || g.values.len() != g.nx * g.ny {
        return vec![];
    }
    let point = |e: Edge| -> (f64, f64) {
        let ((ia, ja), (ib, jb)) = match e {
            Edge::H(i, j) => ((i, j), (i + 1, j)),
            Edge::V(i, j) => ((i, j), (i, j + 1)),
        };
        let (va, vb) = (g.at(ia, ja), g.at(ib, jb));
        let t = ((level - va) / (vb - va)).clamp(0.0, 1.0);
        let (pa, pb) = (g.node(ia, ja), g.node(ib, jb));
        (pa.0 + t * (pb.0 - pa.0), pa.1 + t * (pb.1 - pa.1))
    };
    let mut segs: Vec<(Edge, Edge)> = vec![];
    for j in 0..g.ny - 1 {
        for i in 0..g.nx - 1 {
            let v = [g.at(i, j), g.at(i + 1, j), g.at(i + 1, j + 1), g.at(i, j + 1)];
            if !v.iter().all(|x| x.is_finite()) {
                continue;
            }
            let up: Vec<bool> = v.iter().map(|x| *x > level).collect();
            // Edges: 0 bottom (00–10), 1 right (10–11), 2 top (01–11), 3 left (00–01).
            let e = [Edge::H(i, j), Edge::V(i + 1, j), Edge::H(i, j + 1), Edge::V(i, j)];
            let cut = [up[0] != up[1], up[1] != up[2], up[3] != up[2], up[0] != up[3]];
            let n = cut.iter().filter(|c| **c).count();
            if n == 2 {
                let k: Vec<usize> = (0..4).filter(|k| cut[*k]).collect();
                segs.push((e[k[0]], e[k[1]]));
            } else if n == 4 {
                let centre_up = v.iter().sum::<f64>() / 4.0 > level;
                if centre_up == up[0] {
                    // Corners 00 and 11 joined through the centre: cut off corners 10 and 01.
                    segs.push((e[0], e[1]));
                    segs.push((e[2], e[3]));
                } else {
                    segs.push((e[3], e[0]));
                    segs.push((e[1], e[2]));
                }
            }
        }
    }
    chain(&segs).into_iter().map(|c| c.into_iter().map(point).collect()).collect()
}

/// Joins segments sharing an edge into chains (every edge is in at most two segments).
fn chain(segs: &[(Edge, Edge)]) -> Vec<Vec<Edge>> {
    let mut at: HashMap<Edge, Vec<usize>> = HashMap::new();
    for (k, (a, b)) in segs.iter().enumerate() {
        at.entry(*a).or_default().push(k);
        at.entry(*b).or_default().push(k);
    }
    let mut used = vec![false; segs.len()];
    let mut out = vec![];
    let walk = |start: Edge, first: usize, used: &mut Vec<bool>| -> Vec<Edge> {
        let mut line = vec![start];
        let (mut node, mut seg) = (start, Some(first));
        while let Some(s) = seg {
            used[s] = true;
            let (a, b) = segs[s];
            node = if a == node { b } else { a };
            line.push(node);
            seg = at[&node].iter().copied().find(|k| !used[*k]);
        }
        line
    };
    // Open curves first, from an end (an edge on the grid's border or next to a NaN cell).
    let mut ends: Vec<Edge> = at.iter().filter(|(_, v)| v.len() == 1).map(|(e, _)| *e).collect();
    ends.sort_by_key(|e| match e {
        Edge::H(i, j) => (0, *j, *i),
        Edge::V(i, j) => (1, *j, *i),
    });
    for e in ends {
        if let Some(&s) = at[&e].iter().find(|k| !used[**k]) {
            out.push(walk(e, s, &mut used));
        }
    }
    for s in 0..segs.len() {
        if !used[s] {
            out.push(walk(segs[s].0, s, &mut used));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_is_one_closed_curve_on_the_true_circle() {
        let g = Grid::sample(61, 61, (-1.5, -1.5), (1.5, 1.5), |x, y| x * x + y * y);
        let c = contour(&g, 1.0);
        assert_eq!(c.len(), 1, "{} curves", c.len());
        let l = &c[0];
        assert!(l.len() > 100);
        assert_eq!(l.first(), l.last(), "not closed");
        // Linear interpolation of x² + y² on a 0.05 grid: within 0.002 of radius 1.
        let worst = l.iter().map(|p| ((p.0 * p.0 + p.1 * p.1).sqrt() - 1.0).abs()).fold(0.0, f64::max);
        assert!(worst < 2e-3, "off the circle by {worst}");
        // All the way round: no angular gap wider than two cells.
        let mut ang: Vec<f64> = l.iter().map(|p| p.1.atan2(p.0)).collect();
        ang.sort_by(f64::total_cmp);
        let gap = ang
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(2.0 * std::f64::consts::PI - (ang[ang.len() - 1] - ang[0]), f64::max);
        assert!(gap < 0.1, "angular gap {gap}");
        // Successive points are neighbours (a chain, not a scatter of segments).
        assert!(l.windows(2).all(|w| ((w[1].0 - w[0].0).powi(2) + (w[1].1 - w[0].1).powi(2)).sqrt() < 0.08));
    }

    #[test]
    fn a_straight_border_is_one_open_line_at_its_place() {
        let g = Grid::sample(21, 11, (0.0, 0.0), (1.0, 1.0), |x, _| x - 0.33);
        let c = contour(&g, 0.0);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].len(), 11);
        assert!(c[0].iter().all(|p| (p.0 - 0.33).abs() < 1e-12));
        let (y0, y1) = (c[0][0].1, c[0][10].1);
        assert!((y0 - y1).abs() == 1.0);
    }

    #[test]
    fn two_circles_give_two_curves_and_nan_cells_none() {
        let f = |x: f64, y: f64| ((x + 1.0).powi(2) + y * y).min((x - 1.0).powi(2) + y * y);
        let g = Grid::sample(81, 41, (-2.0, -1.0), (2.0, 1.0), f);
        assert_eq!(contour(&g, 0.25).len(), 2);
        let mut g = g;
        for v in g.values.iter_mut() {
            *v = f64::NAN;
        }
        assert!(contour(&g, 0.25).is_empty());
    }
}
