//! Certification: after a fit, search the workspace for starts whose modulated flow does not
//! reach its own attractor and for critical points of h_m other than x*_m, remove what is found
//! with virtual constraints, re-solve, and repeat until nothing is found or the budget is spent.
//!
//! The search runs the model as it is written (the core evaluator in the file's scalar type,
//! f32 by default): from every start of a grid over the workspace (k^N points, optionally plus a
//! Halton set), the flow is integrated (RK4, as `asvm report`) and h_m of the start's class is
//! climbed by gradient ascent. A start *fails* when its flow does not end converged at the
//! attractor of the class that wins at the start. Each failure gets a remedy, in the same
//! convex QP: a *virtual stability constraint* v̂ᵀ∇h_w(x) ≥ μ at a point x, with v̂ the unit
//! base DS f_w(x) and μ = `margin`/σ (h units per data unit, as ‖∇h‖ ≈ 1/σ for unit margins).
//! It is a Lyapunov constraint like the demonstrations' (a β variable bounded by C), so h_w
//! increases along f_w there and no critical point of h_w survives at that point.
//!
//! - **a stall** (the flow stops short, or is still crawling at the end): at the point where it
//!   stops, refined to the local maximum of h_w of the class w winning there;
//! - **a critical point** found by ascent: at that point;
//! - **a crossing** (the flow leaves the start's region and converges at another class's
//!   attractor): at the exit point, the last point of the flow still in the start's region, for
//!   the start's class, so that its flow there climbs its own h instead of leaving.
//!
//! A place that fails again gets its margin raised (×1.5, at most 16μ). Virtual constraints
//! appear in the model as β support vectors like any other (`asvm inspect --json`). The base DS
//! and the demonstrations are never changed.
//!
//! What a sampled search proves: that the flow from every start tried reaches its attractor
//! (to the simulation's tolerance and step count), in the scalar type of the file. It does not
//! prove it for points between the starts: a basin of a spurious attractor smaller than the
//! spacing, or a failure caused by the integration step, can be missed. The certificate says
//! how dense the search was.

use std::time::Instant;

use asvm_core::ScalarKind;
use rayon::prelude::*;
use serde::Serialize;

use crate::analysis::{
    ascend, field_from_trained, hessian_eigenvalues, model_scale, roa, simulate, Field, Region, RoaOptions, SimOptions,
};
use crate::data::Dataset;
use crate::error::Result;
use crate::hfun::HFunction;
use crate::model_io::TrainedModel;
use crate::problem::{TrainingSet, VirtualConstraint};
use crate::train::{fit_classes, TrainOptions};

/// Certification settings, with defaults.
#[derive(Debug, Clone)]
pub struct CertifyOptions {
    /// Run the search (default false in the library; `asvm fit`, `gridsearch` and `demo` turn it
    /// on, `--no-certify` off).
    pub enabled: bool,
    /// The workspace box (default: the bounding box of the data and the attractors, its
    /// half-widths × 1.5 about its centre: the box `asvm report` uses).
    pub workspace: Option<Region>,
    /// Grid starts per axis (0: 41 in 2-D, 13 in 3-D, 6 in 4-D, 4 above; 1-D: 201).
    pub per_axis: usize,
    /// Halton starts added to the grid (None: none). On the built-in curved-3d set, adding 549
    /// to the 13³ grid made the remedies worse (96.7 % of class a's grid starts converge, against
    /// 99.1 % with the grid alone), so the default is the grid.
    pub halton: Option<usize>,
    /// Most rounds of remedies and re-solve (default 8).
    pub max_rounds: usize,
    /// Most full searches (default 2: the full search costs about as much as a fit; the coarse
    /// rounds between them a tenth of that).
    pub max_full_searches: usize,
    /// Most virtual constraints and samples added per class and round (default 24).
    pub max_new_per_round: usize,
    /// μ·σ of the virtual stability constraints (default 0.1).
    pub margin: f64,
    /// The scalar type the model will be written in (default f32): the search evaluates that.
    pub scalar: ScalarKind,
    /// Simulation of each start (default: `asvm report`'s, 2000 steps of 0.01).
    pub sim: SimOptions,
    /// Also compute r_ROA per class for the certificate (default true).
    pub r_roa: bool,
}

impl Default for CertifyOptions {
    fn default() -> Self {
        CertifyOptions {
            enabled: false,
            workspace: None,
            per_axis: 0,
            halton: None,
            max_rounds: 8,
            max_full_searches: 2,
            max_new_per_round: 24,
            margin: 0.1,
            scalar: ScalarKind::F32,
            sim: SimOptions { stop_rel: 1.0, ..SimOptions::default() },
            r_roa: true,
        }
    }
}

/// The certificate of one class.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub struct ClassCertificate {
    /// Label.
    pub label: String,
    /// Starts won by the class at the start.
    pub starts: usize,
    /// Of them, those whose flow ended converged at the class's attractor.
    pub converged: usize,
    /// converged / starts (1 when the class wins no start).
    pub fraction: f64,
    /// Failing starts left after the last round.
    pub failures: usize,
    /// Critical points of h_m other than x*_m found by ascent in the class's region.
    pub critical_points: usize,
    /// Virtual stability constraints added to this class's QP.
    pub virtual_constraints: usize,
    /// Eigenvalues of the Hessian of h_m at x*_m (of the model as written), ascending.
    pub hessian_eigenvalues: Vec<f64>,
    /// r_ROA (`docs/method.md` §5; NaN, in JSON null, when not computed).
    #[schemars(with = "Option<f64>")]
    pub r_roa: f64,
    /// Grid cells (of [`Certificate::cells`]) in which ∇h_m ≠ 0 is proven: no critical point of
    /// h_m lies there ([`box_gradient_nonzero`]: [`HFunction::gradient_nonzero_in_ball`] over
    /// the cell's ball, or over those of its halves, down to [`Certificate::proof_depth`] splits).
    pub cells_proven: usize,
    /// Of the grid nodes the class wins, those whose cell is proven (the cell of x*_m never is).
    pub own_cells_proven: usize,
    /// No failure and no critical point remains, and x* is a strict maximum.
    pub certified: bool,
}

/// The certificate of a model: what was searched and what was found.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub struct Certificate {
    /// The workspace box searched.
    pub workspace: Region,
    /// The scalar type of the evaluator searched.
    pub scalar: String,
    /// Grid starts per axis.
    pub per_axis: usize,
    /// Halton starts.
    pub halton: usize,
    /// Starts tried per round (grid + Halton); ascent runs from each as well.
    pub starts: usize,
    /// Spacing of the grid along each axis.
    pub grid_spacing: Vec<f64>,
    /// Grid cells: boxes of the grid's spacing centred on its nodes, which cover the box.
    pub cells: usize,
    /// Half the diagonal of a grid cell.
    pub cell_radius: f64,
    /// Most splits of a cell in two in the proof ([`proof_depth`]).
    pub proof_depth: usize,
    /// Rounds of search (the last one searched the final model).
    pub rounds: usize,
    /// The round budget was spent with failures left.
    pub budget_spent: bool,
    /// Why the search stopped before its budget, if a re-solve failed (the model is then the best
    /// one before that re-solve).
    pub stopped: Option<String>,
    /// μ of the virtual stability constraints (absolute).
    pub margin: f64,
    /// Seconds spent in the search and the re-solves.
    pub seconds: f64,
    /// Per class.
    pub classes: Vec<ClassCertificate>,
    /// Every class certified.
    pub certified: bool,
    /// What the search does not prove.
    pub scope: String,
}

impl Certificate {
    /// One line for an error message or a log: which classes fail and what to change.
    pub fn summary(&self) -> String {
        let bad: Vec<String> = self
            .classes
            .iter()
            .filter(|c| !c.certified)
            .map(|c| {
                format!(
                    "'{}' {}/{} starts converge, {} critical point(s){}",
                    c.label,
                    c.converged,
                    c.starts,
                    c.critical_points,
                    if c.hessian_eigenvalues.iter().all(|e| *e < 0.0) { "" } else { ", x* not a strict maximum" }
                )
            })
            .collect();
        if bad.is_empty() {
            return format!("certified: {} starts per round, {} round(s)", self.starts, self.rounds);
        }
        let stopped = self.stopped.as_ref().map_or(String::new(), |w| format!(" (the search stopped early, {w})"));
        format!(
            "not certified after {} round(s) over {} starts: {}{stopped}; try another --sigma (asvm gridsearch) or \
             a larger --certify-rounds",
            self.rounds,
            self.starts,
            bad.join("; ")
        )
    }
}

/// Parses `--workspace LO:HI` (each corner comma-separated, LO < HI on every axis).
pub fn parse_workspace(s: &str) -> Result<Region> {
    let bad = |m: String| crate::error::TrainError::Parameter(format!("--workspace '{s}': {m}"));
    let (lo, hi) = s.split_once(':').ok_or_else(|| bad("expected LO:HI, e.g. -1,-1:1,1".into()))?;
    let nums = |t: &str| -> Result<Vec<f64>> {
        t.split(',')
            .map(|v| match v.trim().parse::<f64>() {
                Ok(x) if x.is_finite() && x.abs() <= 1e10 => Ok(x),
                _ => Err(bad(format!("'{v}' is not a number within ±1e10"))),
            })
            .collect()
    };
    let (lo, hi) = (nums(lo)?, nums(hi)?);
    if lo.len() != hi.len() {
        return Err(bad(format!("{} lower and {} upper coordinates", lo.len(), hi.len())));
    }
    if let Some(i) = (0..lo.len()).find(|&i| !(lo[i] < hi[i])) {
        return Err(bad(format!("axis {i}: {} is not below {}", lo[i], hi[i])));
    }
    Ok(Region { lo, hi })
}

/// One start of the search: the class winning there, whether its flow converged, what went
/// wrong if not, and the critical point of h its ascent found (point, class).
type StartResult = (Option<usize>, bool, Option<Outcome>, Option<(Vec<f64>, usize)>);

/// What the search of one model found.
struct Search {
    /// The class winning at each start (None where h is not finite).
    winner: Vec<Option<usize>>,
    starts: Vec<usize>,
    converged: Vec<usize>,
    /// (start, class winning at the start, what happened).
    failures: Vec<(Vec<f64>, usize, Outcome)>,
    /// (point, class) of critical points of h found by ascent.
    critical: Vec<(Vec<f64>, usize)>,
}

enum Outcome {
    /// Converged at another class's attractor.
    Crossed,
    /// Stopped (or crawling) at this point.
    Stalled(Vec<f64>),
    /// A non-finite value on the way.
    NonFinite,
}

/// The search's starts: the grid of `per_axis`^N points over `ws` (x0 varying fastest, as
/// [`Region::grid`]), then the first `halton` points of the Halton sequence (bases 2, 3, 5, ...)
/// scaled to `ws`.
pub fn search_starts(ws: &Region, per_axis: usize, halton: usize) -> Vec<Vec<f64>> {
    let mut s = ws.grid(per_axis);
    let n = ws.lo.len();
    const PRIMES: [u64; 6] = [2, 3, 5, 7, 11, 13];
    for i in 1..=halton as u64 {
        s.push(
            (0..n)
                .map(|d| {
                    let (mut f, mut r, mut k) = (1.0, 0.0, i);
                    let b = PRIMES[d % PRIMES.len()];
                    while k > 0 {
                        f /= b as f64;
                        r += f * (k % b) as f64;
                        k /= b;
                    }
                    ws.lo[d] + r * (ws.hi[d] - ws.lo[d])
                })
                .collect(),
        );
    }
    s
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt()
}

fn norm(a: &[f64]) -> f64 {
    a.iter().map(|v| v * v).sum::<f64>().sqrt()
}

fn search(f: &dyn Field, pts: &[Vec<f64>], sim: &SimOptions) -> Search {
    let mc = f.classes();
    let scale = model_scale(f);
    let radius = 0.05 * scale;
    let results: Vec<StartResult> = pts
        .par_iter()
        .map(|s| {
            let Some(e) = f.eval(s) else { return (None, false, Some(Outcome::NonFinite), None) };
            let m = e.winner;
            let t = simulate(f, s, sim);
            let outcome = if t.non_finite {
                Some(Outcome::NonFinite)
            } else if t.converged && t.winner == m {
                None
            } else if t.converged {
                Some(Outcome::Crossed)
            } else {
                Some(Outcome::Stalled(t.end.clone()))
            };
            // Ascent on h_m: a critical point other than x*_m inside m's region.
            let top = ascend(f, m, s, scale);
            let crit = (dist(&top, &f.attractor(m)) > 0.01 * scale
                && f.eval(&top).is_some_and(|e| e.winner == m)
                && hessian_eigenvalues(f, m, &top).iter().all(|ev| *ev < -1e-4 / (f.sigma(m) * f.sigma(m))))
            .then_some((top, m));
            (Some(m), outcome.is_none(), outcome, crit)
        })
        .collect();
    let mut out =
        Search { winner: vec![], starts: vec![0; mc], converged: vec![0; mc], failures: vec![], critical: vec![] };
    for (s, (m, ok, outcome, crit)) in pts.iter().zip(results) {
        out.winner.push(m);
        let m = m.unwrap_or(0);
        out.starts[m] += 1;
        if ok {
            out.converged[m] += 1;
        }
        if let Some(o) = outcome {
            out.failures.push((s.clone(), m, o));
        }
        if let Some((p, c)) = crit {
            if !out.critical.iter().any(|(q, d)| *d == c && dist(q, &p) < radius) {
                out.critical.push((p, c));
            }
        }
    }
    out
}

impl Search {
    /// The progress line of a search.
    fn line(&self, round: usize, kind: &str, t0: Instant) -> String {
        format!(
            "round {round}: {kind} {} starts, {} fail, {} critical point(s) ({:.1} s)",
            self.winner.len(),
            self.failures.len(),
            self.critical.len(),
            t0.elapsed().as_secs_f64()
        )
    }
}

/// The last point of the flow from `s` at which class `m` still wins (None if the flow never
/// leaves).
fn exit_point(f: &dyn Field, s: &[f64], m: usize, sim: &SimOptions) -> Option<Vec<f64>> {
    let t = simulate(f, s, &SimOptions { record_every: 1, ..sim.clone() });
    let mut prev: Option<&Vec<f64>> = None;
    for x in &t.path {
        let e = f.eval(x)?;
        if e.winner == m {
            prev = Some(x);
        } else {
            return prev.cloned();
        }
    }
    None
}

/// Adds (or raises) the virtual stability constraints that answer the failures of one search:
/// at most `max_new_per_round` per class, one per cluster of radius σ/4. Returns which classes
/// changed and how many constraints were added or raised.
fn remedies(
    f: &dyn Field,
    found: &Search,
    set: &mut TrainingSet,
    co: &CertifyOptions,
    mu: f64,
    sigma: f64,
) -> (Vec<bool>, usize) {
    let mc = f.classes();
    let scale = model_scale(f);
    let radius = 0.25 * sigma;
    // (class, point) per cluster.
    let mut wanted: Vec<(usize, Vec<f64>)> = vec![];
    let mut push = |w: usize, p: Vec<f64>| {
        if !wanted.iter().any(|(c, q)| *c == w && dist(q, &p) < radius) {
            wanted.push((w, p));
        }
    };
    for (p, c) in &found.critical {
        push(*c, p.clone());
    }
    for (s, m, out) in &found.failures {
        match out {
            Outcome::Stalled(end) => {
                // Where the flow stops, refined to the maximum of the winner's h there.
                let Some(e) = f.eval(end) else { continue };
                let w = e.winner;
                let top = ascend(f, w, end, scale);
                push(w, if dist(&top, &f.attractor(w)) > 0.01 * scale { top } else { end.clone() });
            }
            Outcome::Crossed => {
                // Where the flow leaves m's region: h_m must climb along f_m there.
                let Some(x) = exit_point(f, s, *m, &co.sim) else { continue };
                push(*m, x);
            }
            Outcome::NonFinite => {}
        }
    }
    let mut per_class = vec![0usize; mc];
    let mut refit = vec![false; mc];
    let mut added = 0;
    for (w, p) in wanted {
        if per_class[w] >= co.max_new_per_round {
            continue;
        }
        let fv = f.base_velocity(w, &p);
        let sp = norm(&fv);
        if !(sp > 0.0) {
            continue;
        }
        let dir: Vec<f64> = fv.iter().map(|v| v / sp).collect();
        match set.virtual_constraints.iter_mut().find(|v| v.class == w && dist(&v.x, &p) < radius) {
            // The same place failed again: ask for more.
            Some(v) => {
                v.margin = (1.5 * v.margin).min(16.0 * mu);
                v.dir = dir;
            }
            None => set.virtual_constraints.push(VirtualConstraint { class: w, x: p, dir, margin: mu }),
        }
        per_class[w] += 1;
        refit[w] = true;
        added += 1;
    }
    (refit, added)
}

/// The defaults of [`CertifyOptions::per_axis`] and [`CertifyOptions::halton`] for dimension n.
pub fn density(o: &CertifyOptions, n: usize) -> (usize, usize) {
    let k = if o.per_axis > 0 {
        o.per_axis
    } else {
        match n {
            1 => 201,
            2 => 41,
            3 => 13,
            4 => 6,
            _ => 4,
        }
    };
    (k, o.halton.unwrap_or(0))
}

/// Certifies `model` (fitted on `set`): searches, adds virtual constraints,
/// re-solves the classes they change, and repeats; returns the final model and its certificate.
pub fn certify(
    data: &Dataset,
    mut set: TrainingSet,
    mut model: TrainedModel,
    o: &TrainOptions,
    progress: &(dyn Fn(&str, String) + Sync),
) -> Result<(TrainedModel, Certificate)> {
    let t0 = Instant::now();
    let co = &o.certify;
    let n = data.dim;
    let mc = set.labels.len();
    let field0 = field_from_trained(&model, co.scalar)?;
    let ws = co.workspace.clone().unwrap_or_else(|| Region::around(Some(data), field0.as_ref(), 1.5));
    if ws.lo.len() != n {
        return Err(crate::error::TrainError::Parameter(format!(
            "--workspace has {} coordinates per corner, but the data has dimension {n}",
            ws.lo.len()
        )));
    }
    drop(field0);
    let (k, halton) = density(co, n);
    let pts = search_starts(&ws, k, halton);
    let mu = co.margin / o.sigma;
    // Rounds search a coarser set of starts with a coarser test (every other grid line, twice
    // the time step, converged within 2 % of the scale, where x*'s strict maximum holds the
    // flow); once that finds nothing, or the budget is spent, the full search with the test of
    // `co.sim` (`asvm report`'s) is the certificate. The best model seen is kept: a round's
    // remedies can move failures elsewhere.
    let coarse_pts = search_starts(&ws, k.div_ceil(2).max(2), halton / 2);
    let coarse = SimOptions {
        tol_rel: co.sim.tol_rel.max(0.02),
        stop_rel: 1.0,
        dt: 2.0 * co.sim.dt,
        steps: co.sim.steps.div_ceil(2),
        ..co.sim.clone()
    };
    let score = |f: &dyn Field, x: &Search| -> (f64, usize) {
        let worst = (0..f.classes())
            .map(|m| if x.starts[m] > 0 { x.converged[m] as f64 / x.starts[m] as f64 } else { 1.0 })
            .fold(1.0, f64::min);
        (worst, x.failures.len() + x.critical.len())
    };
    let better = |a: (f64, usize), b: (f64, usize)| a.0 > b.0 || (a.0 == b.0 && a.1 < b.1);
    type Best = ((f64, usize), TrainedModel, TrainingSet, Search, Box<dyn Field>);
    let mut best: Option<Best> = None;
    let mut rounds = 0;
    let mut full_searches = 0;
    let mut stopped: Option<String> = None;
    'outer: loop {
        // Coarse rounds until the coarse search is clean, stops improving, or the budget ends.
        let mut coarse_best: Option<(f64, usize)> = None;
        let mut stale = 0;
        loop {
            o.fit.check_cancel()?;
            let field = field_from_trained(&model, co.scalar)?;
            let f = field.as_ref();
            let found = search(f, &coarse_pts, &coarse);
            let sc = score(f, &found);
            progress("certify", found.line(rounds, "coarse", t0));
            match coarse_best {
                Some(b) if !better(sc, b) => stale += 1,
                _ => {
                    coarse_best = Some(sc);
                    stale = 0;
                }
            }
            if sc.1 == 0 || rounds >= co.max_rounds || stale >= 2 {
                break;
            }
            let before = set.clone();
            let (refit, added) = remedies(f, &found, &mut set, co, mu, o.sigma);
            if added == 0 {
                break;
            }
            rounds += 1;
            progress("certify", format!("round {rounds}: {added} stability constraint(s) added or raised; re-solving"));
            match resolve(fit_classes(data, &set, o, Some((&model, &refit)), progress), rounds, progress)? {
                Ok(m) => model = m,
                Err(why) => {
                    set = before;
                    stopped = Some(why);
                    break;
                }
            }
        }
        // The full search of this model.
        let field = field_from_trained(&model, co.scalar)?;
        let found = search(field.as_ref(), &pts, &co.sim);
        full_searches += 1;
        let sc = score(field.as_ref(), &found);
        progress("certify", found.line(rounds, "full search,", t0));
        let improved = best.as_ref().is_none_or(|b| better(sc, b.0));
        let go_on = stopped.is_none() && rounds < co.max_rounds && full_searches < co.max_full_searches;
        let added = if sc.1 > 0 && go_on && improved {
            remedies(field.as_ref(), &found, &mut set.clone(), co, mu, o.sigma).1
        } else {
            0
        };
        if improved {
            best = Some((sc, model.clone(), set.clone(), found, field));
        }
        if added == 0 {
            break 'outer;
        }
        // Remedies from the full search's failures, then coarse rounds again.
        let (_, _, bset, bfound, bfield) = best.as_ref().expect("just set");
        let mut next = bset.clone();
        let (refit2, _) = remedies(bfield.as_ref(), bfound, &mut next, co, mu, o.sigma);
        set = next;
        rounds += 1;
        progress("certify", format!("round {rounds}: remedies from the full search; re-solving"));
        match resolve(
            fit_classes(data, &set, o, Some((&best.as_ref().expect("set").1, &refit2)), progress),
            rounds,
            progress,
        )? {
            Ok(m) => model = m,
            Err(why) => {
                stopped = Some(why);
                break 'outer;
            }
        }
    }
    let (_, model, set, found, field) = best.expect("the loop searches at least once");
    let f = field.as_ref();
    // The Lipschitz proof: cells of the grid in which ∇h_m cannot vanish.
    let spacing: Vec<f64> = (0..n).map(|i| (ws.hi[i] - ws.lo[i]) / (k.max(2) - 1) as f64).collect();
    let half: Vec<f64> = spacing.iter().map(|s| 0.5 * s).collect();
    let rho = norm(&half);
    let depth = proof_depth(n);
    // The grid is the first k^N of the search's starts, and the search kept their winners.
    let cells = k.pow(n as u32);
    let (nodes, node_winner) = (&pts[..cells], &found.winner[..cells]);
    let proofs: Vec<(usize, usize)> =
        (0..mc).map(|m| proven_cells(&model.classes[m].h, nodes, node_winner, m, &half, depth)).collect();
    let ro = RoaOptions { levels: 10, rays: 24, ..RoaOptions::default() };
    let classes: Vec<ClassCertificate> = (0..mc)
        .into_par_iter()
        .map(|m| {
            let ev = hessian_eigenvalues(f, m, &f.attractor(m));
            let failures = found.failures.iter().filter(|x| x.1 == m).count();
            let critical = found.critical.iter().filter(|x| x.1 == m).count();
            let strict = ev.iter().all(|e| *e < 0.0);
            ClassCertificate {
                label: set.labels[m].clone(),
                starts: found.starts[m],
                converged: found.converged[m],
                fraction: if found.starts[m] > 0 { found.converged[m] as f64 / found.starts[m] as f64 } else { 1.0 },
                failures,
                critical_points: critical,
                virtual_constraints: set.virtual_constraints.iter().filter(|v| v.class == m).count(),
                hessian_eigenvalues: ev,
                r_roa: if co.r_roa { roa(f, m, &ro).r_roa } else { f64::NAN },
                cells_proven: proofs[m].0,
                own_cells_proven: proofs[m].1,
                certified: failures == 0 && critical == 0 && strict,
            }
        })
        .collect();
    let certified = classes.iter().all(|c| c.certified);
    let cert = Certificate {
        scalar: scalar_name(co.scalar).into(),
        per_axis: k,
        halton,
        starts: pts.len(),
        cells,
        cell_radius: rho,
        proof_depth: depth,
        scope: scope(co.scalar, pts.len(), &spacing, depth),
        grid_spacing: spacing,
        rounds,
        budget_spent: !certified && rounds >= co.max_rounds,
        stopped,
        margin: mu,
        seconds: t0.elapsed().as_secs_f64(),
        certified,
        workspace: ws,
        classes,
    };
    Ok((model, cert))
}

/// A re-solve's result: the model, or (for a solver failure) why the search stops; other errors
/// (cancellation) pass through.
fn resolve(
    r: Result<TrainedModel>,
    round: usize,
    progress: &(dyn Fn(&str, String) + Sync),
) -> Result<std::result::Result<TrainedModel, String>> {
    match r {
        Ok(m) => Ok(Ok(m)),
        Err(e @ crate::error::TrainError::Solver { .. }) => {
            let why = format!("round {round}: the re-solve with the virtual constraints failed ({e}); the model is the best before it");
            progress("certify", why.clone());
            Ok(Err(why))
        }
        Err(e) => Err(e),
    }
}

/// How many times a cell that the bound does not prove at once is split in two, across its
/// longest side, before a part counts as unproven: 5 halvings of every side in 1-D and 2-D (10
/// splits in 2-D), 3 in 3-D (9 splits), 2 above (2N splits).
pub fn proof_depth(n: usize) -> usize {
    match n {
        0 | 1 => 5,
        2 => 10,
        3 => 9,
        _ => 2 * n,
    }
}

/// Whether ∇h ≠ 0 on the whole box `centre` ± `half`: proven on its circumscribed ball, or on
/// both halves across its longest side (recursively, at most `depth` splits deep).
pub fn box_gradient_nonzero(h: &HFunction, centre: &[f64], half: &[f64], depth: usize) -> bool {
    if h.gradient_nonzero_in_ball(centre, norm(half)) {
        return true;
    }
    if depth == 0 {
        return false;
    }
    let axis = (0..half.len()).fold(0, |a, i| if half[i] > half[a] { i } else { a });
    let mut child = half.to_vec();
    child[axis] *= 0.5;
    [-1.0, 1.0].iter().all(|side| {
        let mut c = centre.to_vec();
        c[axis] += side * child[axis];
        box_gradient_nonzero(h, &c, &child, depth - 1)
    })
}

/// (cells, of all grid nodes, where ∇h_m ≠ 0 is proven; of them, those at nodes class m wins).
fn proven_cells(
    h: &HFunction,
    nodes: &[Vec<f64>],
    winner: &[Option<usize>],
    m: usize,
    half: &[f64],
    depth: usize,
) -> (usize, usize) {
    let proven: Vec<bool> = nodes.par_iter().map(|p| box_gradient_nonzero(h, p, half, depth)).collect();
    let all = proven.iter().filter(|p| **p).count();
    let own = proven.iter().zip(winner).filter(|(p, w)| **p && **w == Some(m)).count();
    (all, own)
}

fn scalar_name(s: ScalarKind) -> &'static str {
    match s {
        ScalarKind::F32 => "f32",
        ScalarKind::F64 => "f64",
    }
}

/// What the search proves and what it does not, in words (the certificate's `scope`).
fn scope(scalar: ScalarKind, starts: usize, spacing: &[f64], depth: usize) -> String {
    let s = scalar_name(scalar);
    let spacing: Vec<String> = spacing.iter().map(|v| format!("{v:.4}")).collect();
    format!(
        "sampled: the flow of the model as written ({s}) from each of the {starts} starts reaches the attractor of \
         the class winning at the start, and ascent from each finds no other maximum of that class's h; points \
         between the starts (grid spacing {}) are not proven, nor is the box's outside. Proven: in cells_proven \
         of the grid's cells (boxes of its spacing about its nodes, covering the box) grad h_m cannot vanish, so \
         no critical point of h_m lies there (a bound on the Hessian of h_m over the cell's ball, or over those \
         of its halves across the longest side, down to {depth} splits, for the trained f64 coefficients); it \
         says nothing about flows that leave a region",
        spacing.join(", ")
    )
}
