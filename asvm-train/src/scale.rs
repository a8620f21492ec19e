//! Defaults that follow the units of the data: the kernel width σ a fit takes when none is given
//! ([`default_sigma`]: `asvm fit` without `--sigma`, [`crate::train::TrainOptions::default`],
//! `asvm.fit(sigma=None)`), the σ grid a search runs around it ([`sigma_grid`]: `asvm gridsearch`
//! without `--sigma`, and `asvm demo`), where the σ of a fit came from ([`SigmaSource`],
//! [`SigmaRule`]: the fit report's `sigma_source` and `sigma_rule`), and what to tell the user
//! when σ is far from it or a model outgrows the evaluator's capacity ([`units_warning`],
//! [`CapacityHint`]).
//!
//! # The rule
//!
//! σ = max(L, min(D/2, R)), rounded to two significant digits, where
//!
//! - **D** is the distance between the two closest attractors. Each class's h must fall from
//!   its attractor to the next one's, which a kernel as wide as their distance cannot do: σ is at
//!   most half of it.
//! - **R** is the demonstrations' reach: the median over demonstrations of the largest distance
//!   of a sample from its class's attractor. A kernel wider than that sees a class's
//!   demonstrations as one blob (this bound matters only for attractors far apart).
//! - **L** is the larger of the median gap between neighbouring demonstrations of a class (from
//!   each demonstration's first sample to the nearest sample of another demonstration of its
//!   class) and twice the median step between consecutive samples of a demonstration. A kernel
//!   narrower than the gaps leaves a bump of h on each demonstration, with spurious maxima between
//!   them, and one narrower than the steps a support vector per sample (more than the
//!   evaluator's [`asvm_core::profile::MAX_CENTRES`] per class on large data sets). L wins over D/2
//!   when the two conflict (attractors close together, demonstrations long and far apart).
//!
//! Every term is a distance between positions, so σ follows the data's units: the same
//! demonstrations in mm get 1000 times the σ they get in m (`asvm-train/tests/data_scaled_sigma.rs`).
//!
//! On the built-in sets (`asvm example NAME`; certified fits by `asvm fit`, 41² starts in 2-D,
//! 13³ in 3-D, over 1.5 times the data's box; the share of each class's starts whose flow
//! reaches its attractor):
//!
//! | set | D | R | L | σ | the flow converges from (per class) |
//! |---|---|---|---|---|---|
//! | curved-2d, straight-2d | 1.41 | 0.78 | 0.30 | 0.71 (D/2) | 100 / 100 / 100 / 100 %, certified; `asvm demo`'s search selects it for curved-2d |
//! | curved-3d | 1.39 | 0.76 | 0.28 | 0.69 (D/2) | 98.8 / 99.5 / 99.4 % (σ = 0.8, which `asvm demo` selects: 99.1 / 100 / 99.5 %) |
//! | recorded, 1372 points (m) | 0.12 | 0.054 | 0.0015 | 0.054 (R) | 93 / 88 / 96 / 98 % (σ = 0.01: 85 / 100 / 100 / 21 %, the `Loop` class winning most of the box) |
//! | the robot's pitcher scene | 0.16 | 0.59 | 0.14 | 0.14 (L) | (its model is trained at σ = 0.25) |
//!
//! On the recorded set the velocity error e_m is the same at σ = 0.01 and 0.054 (235 / 314 / 269
//! / 519 % per class), while σ = 0.054 needs 174 support vectors instead of 394 and trains about 5
//! times faster. The rule is a starting point, not a replacement for `asvm gridsearch`, which searches
//! [`sigma_grid`] around it by default.

use std::path::Path;

use crate::data::Dataset;
use crate::error::{Result, TrainError};

/// Which term of the rule (module documentation) set σ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum SigmaBound {
    /// Half the distance between the two closest attractors (D/2).
    AttractorSpacing,
    /// The demonstrations' reach (R).
    Reach,
    /// The median gap between neighbouring demonstrations of a class (L).
    DemoGap,
    /// Twice the median step between consecutive samples (L).
    SampleStep,
}

impl SigmaBound {
    /// The term in words.
    pub fn describe(self) -> &'static str {
        match self {
            SigmaBound::AttractorSpacing => "half the distance between the two closest attractors",
            SigmaBound::Reach => "the demonstrations' reach",
            SigmaBound::DemoGap => "the gap between neighbouring demonstrations",
            SigmaBound::SampleStep => "twice the step between consecutive samples",
        }
    }
}

/// The σ of [`default_sigma`] and the figures it came from (all in the data's units).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SigmaChoice {
    /// σ, rounded to two significant digits.
    pub sigma: f64,
    /// D: the distance between the two closest attractors (infinite with one attractor).
    pub attractor_spacing: f64,
    /// R: the median over demonstrations of the largest distance of a sample from its attractor.
    pub reach: f64,
    /// The median over demonstrations of the distance from its first sample to the nearest sample
    /// of another demonstration of its class (0 when no class has two demonstrations).
    pub demo_gap: f64,
    /// The median distance between consecutive samples of a demonstration (repeated positions
    /// skipped).
    pub sample_step: f64,
    /// The term that set σ.
    pub bound: SigmaBound,
}

/// The rule in one line.
pub const RULE: &str = "sigma = max(L, min(D/2, R)), 2 significant digits; D: distance between the two closest \
                        attractors; R: median reach of a demonstration from its attractor; L: the larger of the \
                        median gap between neighbouring demonstrations of a class and twice the median sample step";

impl SigmaChoice {
    /// One line for the user: `0.71 (from the data: half the distance between the two closest
    /// attractors, 1.41; …)`.
    pub fn explain(&self) -> String {
        format!(
            "{} (from the data: {}; attractors {} apart, reach {}, gap between demonstrations {}, sample step {}; \
             docs/cli.md)",
            self.sigma,
            self.bound.describe(),
            sig3(self.attractor_spacing),
            sig3(self.reach),
            sig3(self.demo_gap),
            sig3(self.sample_step)
        )
    }
}

/// `v` in three significant digits, as text.
pub(crate) fn sig3(v: f64) -> String {
    if !v.is_finite() {
        return "∞".into();
    }
    format!("{v:.2e}").parse::<f64>().map_or_else(|_| v.to_string(), |r| r.to_string())
}

/// `v` rounded to two significant digits (0.7071 → 0.71, 707.1 → 710).
pub fn round2(v: f64) -> f64 {
    if !(v.is_finite() && v > 0.0) {
        return v;
    }
    format!("{v:.1e}").parse().unwrap_or(v)
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt()
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}

/// The attractor of each class: given by label in `attractors`, else the mean of its
/// demonstrations' last points (as [`crate::problem::TrainingSet::build_with`] takes them; a
/// given attractor of the wrong dimension is left to it to refuse).
fn class_attractors(data: &Dataset, attractors: &[(String, Vec<f64>)]) -> Vec<Vec<f64>> {
    data.classes
        .iter()
        .map(|c| {
            attractors
                .iter()
                .find(|(l, a)| *l == c.label && a.len() == data.dim)
                .map(|(_, a)| a.clone())
                .unwrap_or_else(|| c.mean_endpoint(data.dim))
        })
        .collect()
}

/// The default σ of `data` by the rule of the module documentation, with attractors given by
/// label in `attractors` (the rest: the mean of each class's last points). An error
/// ([`TrainError::Dataset`] naming `path`) when the positions have no extent, or when the σ of the
/// rule is outside [`crate::train::SIGMA_RANGE`] (positions in units far too small or large).
pub fn default_sigma(data: &Dataset, attractors: &[(String, Vec<f64>)], path: &Path) -> Result<SigmaChoice> {
    let atts = class_attractors(data, attractors);
    let mut spacing = f64::INFINITY;
    for (i, a) in atts.iter().enumerate() {
        for b in &atts[i + 1..] {
            spacing = spacing.min(dist(a, b));
        }
    }
    let (mut reaches, mut gaps, mut steps) = (vec![], vec![], vec![]);
    for (c, att) in data.classes.iter().zip(&atts) {
        for (k, d) in c.demos.iter().enumerate() {
            if let Some(r) = d.positions.iter().map(|p| dist(p, att)).max_by(f64::total_cmp) {
                reaches.push(r);
            }
            steps.extend(d.positions.windows(2).map(|w| dist(&w[0], &w[1])).filter(|s| *s > 0.0));
            let Some(first) = d.positions.first() else { continue };
            let gap = c
                .demos
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != k)
                .flat_map(|(_, o)| o.positions.iter().map(|p| dist(first, p)))
                .min_by(f64::total_cmp);
            if let Some(g) = gap {
                gaps.push(g);
            }
        }
    }
    let reach = median(reaches).unwrap_or(0.0);
    let demo_gap = median(gaps).unwrap_or(0.0);
    let sample_step = median(steps).unwrap_or(0.0);
    // An attractor pair at one point bounds nothing: the other terms decide.
    let half = if spacing > 0.0 { spacing / 2.0 } else { f64::INFINITY };
    let (upper, upper_bound) =
        if half <= reach || reach <= 0.0 { (half, SigmaBound::AttractorSpacing) } else { (reach, SigmaBound::Reach) };
    let (lower, lower_bound) = if demo_gap >= 2.0 * sample_step {
        (demo_gap, SigmaBound::DemoGap)
    } else {
        (2.0 * sample_step, SigmaBound::SampleStep)
    };
    let (raw, bound) = if lower > upper || !upper.is_finite() { (lower, lower_bound) } else { (upper, upper_bound) };
    let set_err = |msg: String| TrainError::Dataset { path: path.into(), msg };
    if !(raw.is_finite() && raw > 0.0) {
        return Err(set_err(
            "the positions have no extent (every demonstration rests on one point): σ cannot be derived from \
             the data; give --sigma"
                .into(),
        ));
    }
    let sigma = round2(raw);
    let (lo, hi) = crate::train::SIGMA_RANGE;
    if !(lo..=hi).contains(&sigma) {
        return Err(set_err(format!(
            "σ from the data would be {sigma:e} ({}), outside {lo:e} ..= {hi:e}: rescale the positions (other units)",
            bound.describe()
        )));
    }
    Ok(SigmaChoice { sigma, attractor_spacing: spacing, reach, demo_gap, sample_step, bound })
}

/// The factors of [`sigma_grid`]: 7 values from ½ to 2, in equal ratios of 2^(1/3).
pub const GRID_FACTORS: [f64; 7] = [0.5, 0.63, 0.79, 1.0, 1.26, 1.59, 2.0];

/// The σ values a grid search takes by default around `sigma` (the σ of [`default_sigma`]):
/// `sigma` × [`GRID_FACTORS`], each rounded to two significant digits.
pub fn sigma_grid(sigma: f64) -> Vec<f64> {
    let mut v: Vec<f64> = GRID_FACTORS.iter().map(|f| round2(f * sigma)).collect();
    v.dedup();
    v
}

/// The ratio of `sigma` to the σ the data suggest beyond which [`units_warning`] warns.
pub const UNITS_RATIO: f64 = 20.0;

/// A warning when a given σ is more than [`UNITS_RATIO`] times smaller or larger than the σ of
/// the data (`choice`): the usual cause is σ chosen for other units than the data's (mm data,
/// σ in m). None when it is within that ratio.
pub fn units_warning(sigma: f64, choice: &SigmaChoice) -> Option<String> {
    let ratio = sigma / choice.sigma;
    let (what, by) = if ratio < 1.0 / UNITS_RATIO {
        ("smaller", 1.0 / ratio)
    } else if ratio > UNITS_RATIO {
        ("larger", ratio)
    } else {
        return None;
    };
    Some(format!(
        "--sigma {sigma} is {} times {what} than the σ the data suggest, {}: are σ and the positions in the same \
         units? (without --sigma the fit takes the data's σ)",
        sig3(by),
        choice.explain()
    ))
}

/// Where the σ of a fit came from (the fit report's `sigma_source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum SigmaSource {
    /// Given to the fit: `asvm fit --sigma`, `asvm.fit(sigma=…)`, the σ a grid search selected
    /// (`asvm demo`), or, in the library, a `TrainOptions::sigma` other than `SIGMA_FROM_DATA`.
    Option,
    /// From the data, by the rule of [`default_sigma`] (docs/cli.md).
    Data,
}

/// The figures the rule σ = max(L, min(D/2, R)) took σ from (docs/cli.md, "σ from the data"),
/// as the fit report writes them (`sigma_rule`), in the data's units.
#[derive(Debug, Clone, PartialEq, serde::Serialize, schemars::JsonSchema)]
pub struct SigmaRule {
    /// D: the distance between the two closest attractors (null with a single attractor).
    #[serde(rename = "D")]
    pub attractor_spacing: Option<f64>,
    /// R: the median over demonstrations of the largest distance of a sample from its attractor.
    #[serde(rename = "R")]
    pub reach: f64,
    /// L: the larger of `demo_gap` and twice `sample_step`.
    #[serde(rename = "L")]
    pub lower: f64,
    /// The median gap between neighbouring demonstrations of a class (0 when no class has two
    /// demonstrations).
    pub demo_gap: f64,
    /// The median distance between consecutive samples of a demonstration.
    pub sample_step: f64,
    /// The term that set σ = max(L, min(D/2, R)).
    pub bound: SigmaBound,
}

impl From<&SigmaChoice> for SigmaRule {
    fn from(c: &SigmaChoice) -> Self {
        SigmaRule {
            attractor_spacing: c.attractor_spacing.is_finite().then_some(c.attractor_spacing),
            reach: c.reach,
            lower: c.demo_gap.max(2.0 * c.sample_step),
            demo_gap: c.demo_gap,
            sample_step: c.sample_step,
            bound: c.bound,
        }
    }
}

/// What a user can change when a class needs more kernel centres (support vectors) than the
/// evaluator holds ([`CapacityHint::fixes`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CapacityFix {
    /// A wider kernel: a larger `--sigma` (or none, when the data's σ is larger than the one
    /// given).
    LargerSigma,
    /// Fewer training points: every k-th sample of each demonstration.
    Subsample,
    /// A larger capacity: asvm-core and the firmware rebuilt with a larger
    /// [`asvm_core::profile::MAX_CENTRES`].
    LargerCapacity,
}

/// Why a class outgrew the evaluator's capacity for kernel centres, and what to change: the σ
/// of the fit, where it came from, and the σ the data suggest. The hint of
/// [`TrainError::Capacity`]; its [`CapacityHint::explain`] is the error's message.
#[derive(Debug, Clone, PartialEq)]
pub struct CapacityHint {
    /// The σ of the fit.
    pub sigma: f64,
    /// Where it came from.
    pub sigma_source: SigmaSource,
    /// The σ of the data ([`default_sigma`]), None if they suggest none.
    pub data_sigma: Option<SigmaChoice>,
}

impl CapacityHint {
    /// The fixes, in the order the message names them.
    pub fn fixes(&self) -> [CapacityFix; 3] {
        [CapacityFix::LargerSigma, CapacityFix::Subsample, CapacityFix::LargerCapacity]
    }

    /// Whether leaving `--sigma` out gives a wider kernel: σ was given, and the data's is larger.
    fn data_sigma_is_wider(&self) -> bool {
        self.sigma_source == SigmaSource::Option && self.data_sigma.as_ref().is_some_and(|c| c.sigma > self.sigma)
    }

    /// The message of `class` (None: the model) needing `needed` kernel centres where the
    /// evaluator holds `capacity` per class: the cause, how far σ is from the data's, and the
    /// [`Self::fixes`].
    pub fn explain(&self, class: Option<&str>, needed: usize, capacity: usize) -> String {
        let sigma = self.sigma;
        let who = class.map_or_else(|| "the model".to_string(), |c| format!("class '{c}'"));
        let scale = match (&self.data_sigma, self.sigma_source) {
            (Some(_), SigmaSource::Data) => format!("σ = {sigma} (from the data)"),
            (Some(c), SigmaSource::Option) if sigma < c.sigma / 2.0 => format!(
                "σ = {sigma} is {} times smaller than the σ they suggest, {} (are σ and the positions in the same \
                 units?)",
                sig3(c.sigma / sigma),
                c.sigma
            ),
            (Some(c), SigmaSource::Option) => format!("σ = {sigma}; they suggest {}", c.sigma),
            (None, _) => format!("σ = {sigma}"),
        };
        let fixes: Vec<&str> = self
            .fixes()
            .iter()
            .map(|f| match f {
                CapacityFix::LargerSigma if self.data_sigma_is_wider() => "Give a larger --sigma (or leave it out)",
                CapacityFix::LargerSigma => "Give a larger --sigma",
                CapacityFix::Subsample => ", or fewer points (e.g. every k-th sample of each demonstration)",
                CapacityFix::LargerCapacity => {
                    "; a larger capacity means rebuilding asvm-core and the firmware with a larger MAX_CENTRES"
                }
            })
            .collect();
        format!(
            "{who} needs {needed} kernel centres (support vectors); the evaluator holds {capacity} per class \
             (asvm_core::profile::MAX_CENTRES). The kernel is too narrow for these data: {scale}. {}",
            fixes.concat()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{ClassData, Demo};

    fn demo(points: &[[f64; 2]]) -> Demo {
        Demo {
            name: "d".into(),
            positions: points.iter().map(|p| p.to_vec()).collect(),
            velocities: points.iter().map(|_| vec![1.0, 0.0]).collect(),
            lines: vec![],
        }
    }

    /// A straight demonstration from `a` to `b` in `n` samples.
    fn line(a: [f64; 2], b: [f64; 2], n: usize) -> Demo {
        let t = |i: usize| i as f64 / (n - 1) as f64;
        demo(&(0..n).map(|i| [a[0] + (b[0] - a[0]) * t(i), a[1] + (b[1] - a[1]) * t(i)]).collect::<Vec<_>>())
    }

    fn set(classes: Vec<Vec<Demo>>) -> Dataset {
        Dataset {
            dim: 2,
            classes: classes
                .into_iter()
                .enumerate()
                .map(|(i, demos)| ClassData { label: format!("c{i}"), demos })
                .collect(),
        }
    }

    #[test]
    fn half_the_attractor_spacing_when_the_demonstrations_are_close_and_dense() {
        // Attractors (0,0) and (4,0); two demonstrations each from 2 away, their starts 0.2 apart.
        let d = set(vec![
            vec![line([-2.0, 0.0], [0.0, 0.0], 41), line([-2.0, 0.2], [0.0, 0.0], 41)],
            vec![line([6.0, 0.0], [4.0, 0.0], 41), line([6.0, 0.2], [4.0, 0.0], 41)],
        ]);
        let c = default_sigma(&d, &[], Path::new("t")).unwrap();
        assert_eq!((c.sigma, c.bound), (2.0, SigmaBound::AttractorSpacing), "{c:?}");
        assert_eq!(c.attractor_spacing, 4.0);
        assert!((c.reach - 0.2_f64.hypot(2.0)).abs() < 1e-9 && (c.demo_gap - 0.2).abs() < 1e-12, "{c:?}");
        // A given attractor moves D: (0,0) and (1,0) are 1 apart.
        let c = default_sigma(&d, &[("c1".into(), vec![1.0, 0.0])], Path::new("t")).unwrap();
        assert_eq!((c.sigma, c.bound), (0.5, SigmaBound::AttractorSpacing));
        // Attractors far apart: the reach bounds σ.
        let far = set(vec![
            vec![line([-2.0, 0.0], [0.0, 0.0], 41), line([-2.0, 0.2], [0.0, 0.0], 41)],
            vec![line([102.0, 0.0], [100.0, 0.0], 41), line([102.0, 0.2], [100.0, 0.0], 41)],
        ]);
        let c = default_sigma(&far, &[], Path::new("t")).unwrap();
        assert_eq!((c.sigma, c.bound), (2.0, SigmaBound::Reach), "{c:?}");
    }

    #[test]
    fn the_gap_between_demonstrations_wins_over_close_attractors() {
        // Attractors 0.1 apart; the demonstrations of a class 3 apart, side by side.
        let d = set(vec![
            vec![line([0.0, 5.0], [0.0, 0.0], 51), line([3.0, 5.0], [3.0, 0.0], 51)],
            vec![line([0.1, -5.0], [0.1, 0.0], 51), line([3.1, -5.0], [3.1, 0.0], 51)],
        ]);
        let c = default_sigma(&d, &[], Path::new("t")).unwrap();
        assert_eq!((c.sigma, c.bound), (3.0, SigmaBound::DemoGap), "{c:?}");
        // Sparse samples: twice the step wins.
        let sparse = set(vec![
            vec![line([0.0, 5.0], [0.0, 0.0], 3), line([3.0, 5.0], [3.0, 0.0], 3)],
            vec![line([0.1, -5.0], [0.1, 0.0], 3), line([3.1, -5.0], [3.1, 0.0], 3)],
        ]);
        let c = default_sigma(&sparse, &[], Path::new("t")).unwrap();
        assert_eq!((c.sigma, c.bound), (5.0, SigmaBound::SampleStep), "{c:?}");
    }

    #[test]
    fn scales_with_the_units_and_rounds_to_two_digits() {
        let d = set(vec![vec![line([-1.0, 0.3], [0.0, 0.0], 21)], vec![line([2.0, 0.3], [1.0, 0.0], 21)]]);
        let m = default_sigma(&d, &[], Path::new("t")).unwrap();
        let mut mm = d.clone();
        for c in &mut mm.classes {
            for dm in &mut c.demos {
                for p in dm.positions.iter_mut().chain(dm.velocities.iter_mut()) {
                    p.iter_mut().for_each(|v| *v *= 1000.0);
                }
            }
        }
        let k = default_sigma(&mm, &[], Path::new("t")).unwrap();
        assert_eq!((m.sigma, k.sigma), (0.5, 500.0));
        assert_eq!(round2(std::f64::consts::FRAC_1_SQRT_2), 0.71);
        assert_eq!(round2(1000.0 * std::f64::consts::FRAC_1_SQRT_2), 710.0);
        assert_eq!(round2(0.012345), 0.012);
        assert_eq!(sigma_grid(0.71), [0.35, 0.45, 0.56, 0.71, 0.89, 1.1, 1.4]);
    }

    #[test]
    fn no_extent_is_an_error_naming_the_file() {
        let d = set(vec![vec![demo(&[[0.0, 0.0], [0.0, 0.0]])], vec![demo(&[[0.0, 0.0], [0.0, 0.0]])]]);
        let e = default_sigma(&d, &[], Path::new("flat.csv")).unwrap_err().to_string();
        assert!(e.starts_with("flat.csv: the positions have no extent"), "{e}");
        let tiny = set(vec![vec![demo(&[[1e-9, 0.0], [0.0, 0.0]])], vec![demo(&[[3e-9, 0.0], [2e-9, 0.0]])]]);
        let e = default_sigma(&tiny, &[], Path::new("t.csv")).unwrap_err().to_string();
        assert!(e.contains("outside 1e-5 ..= 1e8: rescale the positions"), "{e}");
    }

    #[test]
    fn warnings_name_the_units_and_the_fix() {
        let c = SigmaChoice {
            sigma: 60.0,
            attractor_spacing: 120.0,
            reach: 61.0,
            demo_gap: 1.5,
            sample_step: 0.12,
            bound: SigmaBound::AttractorSpacing,
        };
        let w = units_warning(0.3, &c).unwrap();
        assert!(
            w.starts_with("--sigma 0.3 is 200 times smaller than the σ the data suggest, 60 (from the data"),
            "{w}"
        );
        assert!(units_warning(30.0, &c).is_none() && units_warning(2000.0, &c).is_some());
        let hint = |sigma, sigma_source, data_sigma| CapacityHint { sigma, sigma_source, data_sigma };
        let a = hint(0.3, SigmaSource::Option, Some(c.clone())).explain(Some("Loop"), 1145, 1024);
        assert!(a.starts_with("class 'Loop' needs 1145 kernel centres") && a.contains("holds 1024 per class"), "{a}");
        assert!(a.contains("200 times smaller") && a.contains("a larger --sigma (or leave it out), or fewer"), "{a}");
        assert!(a.ends_with("firmware with a larger MAX_CENTRES"), "{a}");
        // Leaving --sigma out is no fix when σ came from the data or the data's σ is no wider.
        let a = hint(60.0, SigmaSource::Data, Some(c.clone())).explain(Some("Loop"), 1145, 1024);
        assert!(a.contains("σ = 60 (from the data). Give a larger --sigma, or fewer points"), "{a}");
        let a = hint(90.0, SigmaSource::Option, Some(c.clone())).explain(None, 1145, 1024);
        assert!(
            a.starts_with("the model needs") && a.contains("σ = 90; they suggest 60. Give a larger --sigma, or"),
            "{a}"
        );
        let a = hint(90.0, SigmaSource::Option, None).explain(None, 1145, 1024);
        assert!(a.contains("these data: σ = 90. Give"), "{a}");
    }

    #[test]
    fn the_report_names_the_rule_s_inputs() {
        let c = SigmaChoice {
            sigma: 0.71,
            attractor_spacing: 1.41,
            reach: 0.78,
            demo_gap: 0.3,
            sample_step: 0.2,
            bound: SigmaBound::AttractorSpacing,
        };
        let r = serde_json::to_value(SigmaRule::from(&c)).unwrap();
        assert_eq!(
            r,
            serde_json::json!({"D": 1.41, "R": 0.78, "L": 0.4, "demo_gap": 0.3, "sample_step": 0.2,
                               "bound": "attractor_spacing"})
        );
        let one = SigmaChoice { attractor_spacing: f64::INFINITY, ..c };
        assert_eq!(SigmaRule::from(&one).attractor_spacing, None);
        assert_eq!(serde_json::to_value(SigmaSource::Option).unwrap(), "option");
        assert_eq!(serde_json::to_value(SigmaSource::Data).unwrap(), "data");
    }
}
