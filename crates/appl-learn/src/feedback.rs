//! Evaluative feedback e_t: where it comes from and how it is discretised.
//!
//! The paper's simulated oracle scores each 1 s parameter period by e = v · cos(g): the robot's
//! linear velocity projected on the local goal direction, read when the period ends (the moment
//! a watching person would react to what θ_t just did). Discrete feedback with L levels divides
//! the oracle's values into L bins by a [`BinScheme`] (the paper does not say how):
//!
//! - `equal` (the default): L equal bins over [`FeedbackScale::min`, `FeedbackScale::max`] =
//!   [0, 2] m/s (2 m/s is the top of the max_vel_x box); a level stands for its bin's centre.
//! - `equal-top`: L equal bins over [0, v_top], v_top the largest max_vel_x the method can
//!   choose (the library's for discrete APPLE, 1.91 m/s for θ1…θ7; the box's 2 m/s for
//!   continuous APPLE); centres as above.
//! - `quantile`: edges fitted once before training so each level holds an equal share of the
//!   oracle's values over Default and library driving on the training worlds
//!   ([`fit_quantile`], `train::bin_sample`). A level stands for the mean of the fitted values
//!   in its bin, not its centre: the mean is E[e | level], so the expected feedback
//!   Σ_ℓ p_ℓ · value_ℓ is E[e] when p is right, whereas the end bins' centres would hang on the
//!   sample's extremes (one stray e would move the top level's value).
//! - `edges`: edges given by the user, centres (or given `values`).
//!
//! Values outside the outer edges fall into the end bins. The edges in force are saved in the
//! model card (`hyper.scale`) and reused on resume and deployment.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// How finely feedback is resolved: L discrete levels or continuous (∞).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Levels {
    Discrete(u16),
    Continuous,
}

impl Levels {
    /// The number of levels, or `None` for continuous feedback.
    pub fn count(self) -> Option<usize> {
        match self {
            Levels::Discrete(l) => Some(l as usize),
            Levels::Continuous => None,
        }
    }
}

impl fmt::Display for Levels {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Levels::Discrete(l) => write!(f, "{l}"),
            Levels::Continuous => write!(f, "inf"),
        }
    }
}

impl FromStr for Levels {
    type Err = String;
    fn from_str(s: &str) -> Result<Levels, String> {
        match s.trim() {
            "inf" | "∞" | "continuous" => Ok(Levels::Continuous),
            t => match t.parse::<u16>() {
                Ok(l) if (2..=255).contains(&l) => Ok(Levels::Discrete(l)),
                _ => Err(format!("feedback levels `{t}`: expected a whole number from 2 to 255, or `inf`")),
            },
        }
    }
}

/// How the L levels' bin edges are chosen (`[scale] scheme` in `--hyper`, `--bins` on
/// `appl train`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BinScheme {
    /// L equal bins over [`FeedbackScale::min`, `FeedbackScale::max`] (default [0, 2] m/s, the
    /// top of the max_vel_x box). The default, and what cards from before schemes existed mean.
    #[default]
    Equal,
    /// L equal bins over [0, v_top], v_top the largest max_vel_x the method can choose: the
    /// library's largest for discrete APPLE, the box's upper bound for continuous APPLE.
    EqualTop,
    /// Edges fitted once, before training, so that each level holds an equal share of the
    /// oracle's values over Default and library driving on the training worlds; a level stands
    /// for the mean of the fitted values in its bin.
    Quantile,
    /// Edges given by the user (`[scale] edges = [...]`, `--bins 0,0.3,0.6,2`).
    Edges,
}

impl BinScheme {
    pub fn name(self) -> &'static str {
        match self {
            BinScheme::Equal => "equal",
            BinScheme::EqualTop => "equal-top",
            BinScheme::Quantile => "quantile",
            BinScheme::Edges => "edges",
        }
    }

    /// Whether levels are read from explicit edges (rather than computed from min and max).
    pub fn has_own_edges(self) -> bool {
        matches!(self, BinScheme::Quantile | BinScheme::Edges)
    }
}

impl fmt::Display for BinScheme {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What a user types after `--bins`: a scheme's name, or the edges themselves.
#[derive(Clone, Debug, PartialEq)]
pub enum BinsChoice {
    Scheme(BinScheme),
    Edges(Vec<f32>),
}

impl FromStr for BinsChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<BinsChoice, String> {
        match s.trim() {
            "equal" => Ok(BinsChoice::Scheme(BinScheme::Equal)),
            "equal-top" => Ok(BinsChoice::Scheme(BinScheme::EqualTop)),
            "quantile" => Ok(BinsChoice::Scheme(BinScheme::Quantile)),
            t if t.contains(',') => t
                .split(',')
                .map(|v| v.trim().parse::<f32>().map_err(|_| format!("bins `{t}`: `{}` is not a number", v.trim())))
                .collect::<Result<Vec<f32>, String>>()
                .map(BinsChoice::Edges),
            t => Err(format!(
                "bins `{t}`: expected equal, equal-top, quantile, or the edges as comma-separated numbers (L + 1 of them, increasing)"
            )),
        }
    }
}

/// Periods each set drives when quantile bins are fitted (the default of
/// [`FeedbackScale::fit_periods`]).
pub const DEFAULT_FIT_PERIODS: u32 = 200;

fn default_fit_periods() -> u32 {
    DEFAULT_FIT_PERIODS
}

/// How feedback values are divided into levels: the scheme, the range of the equal schemes, and
/// (once resolved for a run, see `Hyper::resolve_bins`) the edges in force. A card without
/// `scheme`, `edges` and `values` (written before schemes existed) reads as equal bins over
/// [min, max], today's [0, 2] m/s.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeedbackScale {
    /// The range the equal schemes divide, m/s (equal-top sets it to [0, v_top]; the
    /// edge schemes to their outer edges).
    pub min: f32,
    pub max: f32,
    #[serde(default)]
    pub scheme: BinScheme,
    /// The L + 1 bin edges, increasing, m/s. For `equal`/`equal-top` they follow from min, max
    /// and L and are filled in for the record (empty is the same); for `edges` the user gives
    /// them; for `quantile` the fit fills them (given ones are reused, not refitted). Values
    /// below the first or above the last edge fall into the end bins.
    #[serde(default)]
    pub edges: Vec<f32>,
    /// What each level stands for (L values), m/s: empty = the bins' centres. The quantile
    /// fit fills in each bin's mean of the fitted values.
    #[serde(default)]
    pub values: Vec<f32>,
    /// Quantile bins: parameter periods that Default and each library set drive to collect
    /// the oracle's values the edges are fitted to.
    #[serde(default = "default_fit_periods")]
    pub fit_periods: u32,
}

impl Default for FeedbackScale {
    fn default() -> Self {
        FeedbackScale {
            min: 0.0,
            max: 2.0,
            scheme: BinScheme::Equal,
            edges: Vec::new(),
            values: Vec::new(),
            fit_periods: DEFAULT_FIT_PERIODS,
        }
    }
}

impl FeedbackScale {
    /// Whether the edges are read from `edges` (the quantile and explicit schemes).
    fn own_edges(&self) -> bool {
        self.scheme.has_own_edges() && self.edges.len() >= 2
    }

    /// The level (0-based) of a feedback value among `levels` bins. The equal schemes compute
    /// it from min and max exactly as before schemes existed; the others count the interior
    /// edges at or below the value. NaN is level 0; values outside fall into the end bins.
    pub fn level_of(&self, value: f32, levels: usize) -> usize {
        if self.own_edges() {
            let interior = &self.edges[1..self.edges.len() - 1];
            return interior.partition_point(|&e| e <= value).min(levels - 1);
        }
        let x = (value - self.min) / (self.max - self.min) * levels as f32;
        if x.is_nan() { 0 } else { (x.floor().max(0.0) as usize).min(levels - 1) }
    }

    /// The value a level stands for: its entry in `values` if given (the quantile fit's bin
    /// mean), else its bin's centre.
    pub fn level_value(&self, level: usize, levels: usize) -> f32 {
        if let Some(&v) = self.values.get(level) {
            return v;
        }
        if self.own_edges() {
            return 0.5 * (self.edges[level] + self.edges[level + 1]);
        }
        self.min + (level as f32 + 0.5) * (self.max - self.min) / levels as f32
    }

    /// The bin edges in force, `levels + 1` of them.
    pub fn bin_edges(&self, levels: usize) -> Vec<f32> {
        if self.own_edges() {
            return self.edges.clone();
        }
        (0..=levels).map(|i| self.min + i as f32 * (self.max - self.min) / levels as f32).collect()
    }

    /// Whether the edges are known (a quantile scheme must be fitted before training).
    pub fn is_resolved(&self) -> bool {
        self.scheme != BinScheme::Quantile || !self.edges.is_empty()
    }

    /// "quantile: edges 0.000 / 0.213 / 0.431 / 1.910 m/s" (for continuous feedback, the
    /// scheme alone: nothing is binned).
    pub fn describe(&self, levels: Levels) -> String {
        match levels.count() {
            Some(l) if self.is_resolved() => {
                let e: Vec<String> = self.bin_edges(l).iter().map(|e| format!("{e:.3}")).collect();
                format!("{}: edges {} m/s", self.scheme, e.join(" / "))
            }
            Some(_) => format!("{} (not fitted yet)", self.scheme),
            None => format!("{} (continuous feedback: not binned)", self.scheme),
        }
    }

    /// Checks the scale for `levels`; the message names the field (`scale.…`).
    pub fn validate(&self, levels: Levels) -> Result<(), String> {
        if !(self.min.is_finite() && self.max.is_finite() && self.max > self.min) {
            return Err(format!("feedback scale [{}, {}] must be finite with max > min", self.min, self.max));
        }
        if self.fit_periods == 0 || self.fit_periods > 100_000 {
            return Err(format!("scale.fit_periods is {}, expected 1 to 100000", self.fit_periods));
        }
        // Continuous feedback has no levels: the scheme is recorded but nothing is binned.
        let Some(l) = levels.count() else { return Ok(()) };
        let edges = &self.edges;
        if let Some(i) = edges.iter().position(|e| !e.is_finite()) {
            return Err(format!("scale.edges[{i}] is {}, expected a finite number", edges[i]));
        }
        if !edges.is_empty() && edges.len() != l + 1 {
            return Err(format!(
                "scale.edges has {} entries, {l} levels need {} (L + 1, from the lowest edge to the highest)",
                edges.len(),
                l + 1
            ));
        }
        if let Some(i) = (1..edges.len()).find(|&i| edges[i] <= edges[i - 1]) {
            return Err(format!(
                "scale.edges must increase: edges[{i}] = {} is not above edges[{}] = {}",
                edges[i],
                i - 1,
                edges[i - 1]
            ));
        }
        match self.scheme {
            BinScheme::Equal | BinScheme::EqualTop => {
                if !edges.is_empty() {
                    let computed = self.bin_edges(l);
                    let tol = 1e-5 * (self.max - self.min);
                    if edges.iter().zip(&computed).any(|(a, b)| (a - b).abs() > tol) {
                        return Err(format!(
                            "scale.edges {edges:?} are not the {} scheme's equal edges over [{}, {}] ({computed:?}): set scheme = \"edges\" to give edges of your own",
                            self.scheme, self.min, self.max
                        ));
                    }
                }
                if !self.values.is_empty() {
                    return Err(format!(
                        "scale.values: with scheme `{}` a level stands for its bin centre; leave values empty (or set scheme = \"edges\")",
                        self.scheme
                    ));
                }
            }
            BinScheme::Edges if edges.is_empty() => {
                return Err(format!("scale.edges: scheme `edges` needs the {} edges of {l} levels", l + 1));
            }
            BinScheme::Edges | BinScheme::Quantile => {}
        }
        if !self.values.is_empty() {
            if edges.is_empty() {
                return Err("scale.values are given but scale.edges are not".into());
            }
            if self.values.len() != l {
                return Err(format!("scale.values has {} entries, expected one per level ({l})", self.values.len()));
            }
            for (i, &v) in self.values.iter().enumerate() {
                if !(v.is_finite() && v >= edges[i] && v <= edges[i + 1]) {
                    return Err(format!(
                        "scale.values[{i}] is {v}, expected a number within its bin [{}, {}]",
                        edges[i],
                        edges[i + 1]
                    ));
                }
            }
        }
        Ok(())
    }

    /// This scale made ready for a run at `levels`: `equal` gets its edges filled in,
    /// `equal-top` becomes equal bins over [0, `v_top`], `quantile` without edges is fitted to
    /// the values `sample` returns (called only then); the result is validated.
    pub fn resolved<E: From<String>>(
        &self,
        levels: Levels,
        v_top: f32,
        sample: impl FnOnce() -> Result<Vec<f32>, E>,
    ) -> Result<FeedbackScale, E> {
        let mut s = self.clone();
        if let Some(l) = levels.count() {
            match s.scheme {
                BinScheme::Equal => s.edges = s.bin_edges(l),
                BinScheme::EqualTop => {
                    if !(v_top.is_finite() && v_top > 0.0) {
                        return Err(
                            format!("scale.scheme equal-top: the top speed v_top is {v_top}, expected > 0").into()
                        );
                    }
                    (s.min, s.max) = (0.0, v_top);
                    s.edges = s.bin_edges(l);
                }
                BinScheme::Quantile if s.edges.is_empty() => {
                    let (edges, values) = fit_quantile(&sample()?, l)?;
                    s.edges = edges;
                    s.values = values;
                }
                BinScheme::Quantile | BinScheme::Edges => {}
            }
            if s.scheme.has_own_edges() && s.edges.len() >= 2 {
                (s.min, s.max) = (s.edges[0], s.edges[s.edges.len() - 1]);
            }
        }
        s.validate(levels)?;
        Ok(s)
    }
}

/// Quantile bins for `levels` levels fitted to `values`: the L + 1 edges (the lowest value,
/// L − 1 interior edges, the highest value) and each bin's mean. With the values sorted, the
/// interior edge k lies between the values ranked ⌊k·n/L⌋ − 1 and ⌊k·n/L⌋, so bin k holds exactly
/// the ranks ⌊k·n/L⌋ … ⌊(k+1)·n/L⌋ − 1: the counts differ by at most one (none when L divides
/// n). Non-finite values are ignored; too few values, or ties at an edge, are an error.
pub fn fit_quantile(values: &[f32], levels: usize) -> Result<(Vec<f32>, Vec<f32>), String> {
    let mut s: Vec<f32> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let n = s.len();
    if levels < 2 || n < 2 * levels {
        return Err(format!(
            "quantile bins: {n} finite oracle values for {levels} levels, need at least {} (raise scale.fit_periods)",
            2 * levels.max(2)
        ));
    }
    s.sort_by(f32::total_cmp);
    let rank = |k: usize| k * n / levels;
    let mut edges = vec![s[0]];
    for k in 1..levels {
        let (lo, hi) = (s[rank(k) - 1], s[rank(k)]);
        if lo >= hi {
            return Err(format!(
                "quantile bins: the oracle's values tie at {lo} m/s across the edge between levels {} and {k}, so {levels} levels cannot hold equal shares (use fewer levels or another scheme)",
                k - 1
            ));
        }
        let mid = lo + 0.5 * (hi - lo);
        edges.push(if mid > lo { mid } else { hi });
    }
    let top = s[n - 1];
    let last = edges[levels - 1];
    // The top edge must lie above the last interior one (they meet only when the highest
    // values are adjacent floats).
    edges.push(if top > last { top } else { last + f32::EPSILON * last.abs().max(1.0) });
    let means = (0..levels)
        .map(|k| {
            let bin = &s[rank(k)..rank(k + 1)];
            let m = (bin.iter().map(|&v| v as f64).sum::<f64>() / bin.len() as f64) as f32;
            m.clamp(edges[k], edges[k + 1])
        })
        .collect();
    Ok((edges, means))
}

/// The end of one parameter period, as a feedback source sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Moment {
    /// Episode number within the stream that produced it.
    pub episode: u64,
    /// Simulated time in the episode, s.
    pub time: f64,
    /// Linear velocity from odometry, m/s.
    pub velocity: f64,
    /// Local goal direction g, rad.
    pub local_goal_direction: f64,
}

/// Produces the feedback e_t for the parameter period that has just ended, if any is given.
pub trait FeedbackSource: Send {
    /// Called once per period end, in time order; `None` = no feedback for this period.
    fn feedback(&mut self, at: &Moment) -> Option<f32>;
    /// Called when an episode ends, before the next one's first period.
    fn episode_ended(&mut self) {}
}

/// The oracle's imperfections, all off by default (the paper's setting).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
pub struct OracleConfig {
    /// The oracle answers about the state this many whole periods ago (0 = the period just ended).
    pub delay_periods: u32,
    /// Standard deviation of Gaussian noise added to e, m/s.
    pub noise_std: f32,
    /// Probability that a period gets no feedback.
    pub miss_rate: f32,
}

impl OracleConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(format!("oracle.noise_std is {}, expected a finite number ≥ 0", self.noise_std));
        }
        if !(0.0..=1.0).contains(&self.miss_rate) {
            return Err(format!("oracle.miss_rate is {}, expected a probability in [0, 1]", self.miss_rate));
        }
        if self.delay_periods > 10 {
            return Err(format!("oracle.delay_periods is {}, expected at most 10", self.delay_periods));
        }
        Ok(())
    }
}

/// The paper's simulated oracle: e = v · cos(g).
pub struct Oracle<R> {
    cfg: OracleConfig,
    rng: R,
    history: std::collections::VecDeque<f32>,
}

impl<R: Rng + Send> Oracle<R> {
    pub fn new(cfg: OracleConfig, rng: R) -> Self {
        Oracle { cfg, rng, history: Default::default() }
    }

    /// Its generator and the values it still owes (the delay line), for an exact resume.
    pub fn state(&self) -> (&R, Vec<f32>) {
        (&self.rng, self.history.iter().copied().collect())
    }

    /// An oracle that goes on from [`Oracle::state`].
    pub fn restored(cfg: OracleConfig, rng: R, history: Vec<f32>) -> Self {
        Oracle { cfg, rng, history: history.into() }
    }

    /// The noiseless oracle value at a moment.
    pub fn value(at: &Moment) -> f32 {
        (at.velocity * at.local_goal_direction.cos()) as f32
    }
}

impl<R: Rng + Send> FeedbackSource for Oracle<R> {
    fn feedback(&mut self, at: &Moment) -> Option<f32> {
        self.history.push_back(Self::value(at));
        let delay = self.cfg.delay_periods as usize;
        if self.history.len() <= delay {
            return None;
        }
        let e = self.history.pop_front().expect("history holds more than `delay` values");
        // Draw both random numbers every period so the streams do not depend on each other.
        let miss = self.rng.random::<f32>() < self.cfg.miss_rate;
        let noise = if self.cfg.noise_std > 0.0 {
            Normal::new(0.0, self.cfg.noise_std).expect("validated").sample(&mut self.rng)
        } else {
            0.0
        };
        (!miss).then_some(e + noise)
    }

    fn episode_ended(&mut self) {
        self.history.clear();
    }
}

/// Feedback replayed from a recording: one value (or silence) per (episode, period end time).
pub struct Recorded {
    events: std::collections::HashMap<(u64, i64), Option<f32>>,
}

/// One recorded feedback event.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeedbackEvent {
    pub episode: u64,
    /// Period end time, s.
    pub time: f64,
    /// The value given; `None` records explicit silence.
    pub value: Option<f32>,
}

impl Recorded {
    pub fn new(events: impl IntoIterator<Item = FeedbackEvent>) -> Self {
        Recorded { events: events.into_iter().map(|e| ((e.episode, Self::key(e.time)), e.value)).collect() }
    }

    fn key(time: f64) -> i64 {
        // Period ends fall on whole controller periods; 10 ms keys absorb float noise.
        (time * 100.0).round() as i64
    }
}

impl FeedbackSource for Recorded {
    fn feedback(&mut self, at: &Moment) -> Option<f32> {
        self.events.get(&(at.episode, Self::key(at.time))).copied().flatten()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    #[test]
    fn bins_map_oracle_values_to_the_documented_levels() {
        let s = FeedbackScale::default();
        // 3 levels over [0, 2]: edges 0, 2/3, 4/3, 2.
        assert_eq!(s.bin_edges(3), vec![0.0, 2.0 / 3.0, 4.0 / 3.0, 2.0]);
        let cases = [(-0.4, 0), (0.0, 0), (0.5, 0), (0.67, 1), (1.3, 1), (1.34, 2), (1.91, 2), (2.0, 2), (9.0, 2)];
        for (e, l) in cases {
            assert_eq!(s.level_of(e, 3), l, "e = {e}");
        }
        assert_eq!(s.level_of(0.99, 2), 0);
        assert_eq!(s.level_of(1.0, 2), 1);
        assert_eq!(s.level_of(f32::NAN, 5), 0);
        assert!((s.level_value(1, 3) - 1.0).abs() < 1e-6);
        assert!((s.level_value(0, 2) - 0.5).abs() < 1e-6);
    }

    /// The level and value formulas exactly as they were before bin schemes existed.
    fn old_level_of(min: f32, max: f32, value: f32, levels: usize) -> usize {
        let x = (value - min) / (max - min) * levels as f32;
        if x.is_nan() { 0 } else { (x.floor().max(0.0) as usize).min(levels - 1) }
    }

    fn old_level_value(min: f32, max: f32, level: usize, levels: usize) -> f32 {
        min + (level as f32 + 0.5) * (max - min) / levels as f32
    }

    #[test]
    fn the_equal_scheme_is_bit_identical_to_the_old_bins() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let mut values: Vec<f32> = (0..20_000).map(|_| rng.random_range(-1.0f32..3.0)).collect();
        values.extend([f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.0, 0.0, 2.0, 1.0, 0.5, 2.0 / 3.0, 4.0 / 3.0]);
        for (min, max) in [(0.0, 2.0), (0.0, 1.91), (-0.5, 3.0)] {
            let plain = FeedbackScale { min, max, ..Default::default() };
            for levels in [2usize, 3, 5, 10, 255] {
                // Also with the edges filled in, as a resolved card holds them.
                let resolved = plain
                    .resolved(Levels::Discrete(levels as u16), 9.9, || Err::<Vec<f32>, String>("no fit".into()))
                    .unwrap();
                assert_eq!(resolved.edges.len(), levels + 1);
                let grid = (0..=levels).map(|i| min + i as f32 * (max - min) / levels as f32);
                values.extend(grid);
                for s in [&plain, &resolved] {
                    for &v in &values {
                        assert_eq!(s.level_of(v, levels), old_level_of(min, max, v, levels), "{v} at L = {levels}");
                    }
                    for l in 0..levels {
                        assert_eq!(s.level_value(l, levels).to_bits(), old_level_value(min, max, l, levels).to_bits());
                    }
                }
                values.truncate(20_010);
            }
        }
    }

    /// A synthetic stand-in for the oracle's values: mostly slow, a long fast tail.
    fn synthetic(seed: u64, n: usize) -> Vec<f32> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        (0..n)
            .map(|_| match rng.random_range(0..10) {
                0..4 => rng.random_range(-0.2f32..0.1),
                4..8 => rng.random_range(0.2f32..0.5),
                _ => rng.random_range(0.5f32..1.91),
            })
            .collect()
    }

    #[test]
    fn quantile_bins_hold_equal_counts_and_are_a_function_of_the_seed() {
        let sample = synthetic(3, 3000);
        for levels in [2usize, 3, 5, 7] {
            let scale = FeedbackScale { scheme: BinScheme::Quantile, ..Default::default() };
            let s = scale.resolved(Levels::Discrete(levels as u16), 2.0, || Ok::<_, String>(sample.clone())).unwrap();
            assert_eq!((s.edges.len(), s.values.len()), (levels + 1, levels));
            let mut counts = vec![0usize; levels];
            for &v in &sample {
                counts[s.level_of(v, levels)] += 1;
            }
            let (lo, hi) = (counts.iter().min().unwrap(), counts.iter().max().unwrap());
            if 3000 % levels == 0 {
                assert!(counts.iter().all(|&c| c == 3000 / levels), "{counts:?} at L = {levels}");
            } else {
                assert!(hi - lo <= 1, "{counts:?} at L = {levels}");
            }
            // A level stands for its bin's mean, inside the bin, increasing.
            for l in 0..levels {
                let inside: Vec<f32> = sample.iter().copied().filter(|&v| s.level_of(v, levels) == l).collect();
                let mean = (inside.iter().map(|&v| v as f64).sum::<f64>() / inside.len() as f64) as f32;
                assert!((s.level_value(l, levels) - mean).abs() < 1e-6);
                assert!(s.edges[l] <= s.values[l] && s.values[l] <= s.edges[l + 1]);
            }
            assert_eq!((s.edges[0], s.edges[levels]), (s.min, s.max));
            assert_eq!(s.bin_edges(levels), s.edges);
            s.validate(Levels::Discrete(levels as u16)).unwrap();
            // Fitted edges are reused, never refitted.
            let again = s.resolved(Levels::Discrete(levels as u16), 2.0, || Err::<Vec<f32>, String>("refit".into()));
            assert_eq!(again.unwrap(), s);
        }
        let fit = |seed| fit_quantile(&synthetic(seed, 3000), 5).unwrap();
        assert_eq!(fit(3), fit(3));
        assert_ne!(fit(3).0, fit(4).0);
        // Non-finite values are left out of the fit.
        let mut with_nan = synthetic(3, 3000);
        with_nan.extend([f32::NAN, f32::INFINITY]);
        assert_eq!(fit_quantile(&with_nan, 5).unwrap(), fit(3));
    }

    #[test]
    fn quantile_fits_refuse_too_few_values_and_ties_at_an_edge() {
        assert!(fit_quantile(&[0.1, 0.2, 0.3], 2).unwrap_err().contains("fit_periods"));
        let ties = [0.0f32; 50].iter().chain(&[0.5f32; 50]).copied().collect::<Vec<_>>();
        assert!(fit_quantile(&ties, 3).unwrap_err().contains("tie"));
        let (edges, values) = fit_quantile(&ties, 2).unwrap();
        assert_eq!((edges, values), (vec![0.0, 0.25, 0.5], vec![0.0, 0.5]));
    }

    #[test]
    fn explicit_edges_bin_by_edges_and_bad_edges_name_the_field() {
        let s = FeedbackScale { scheme: BinScheme::Edges, edges: vec![0.0, 0.3, 0.6, 2.0], ..Default::default() };
        let s = s.resolved(Levels::Discrete(3), 2.0, || Err::<Vec<f32>, String>("no fit".into())).unwrap();
        let cases = [(-1.0, 0), (0.0, 0), (0.29, 0), (0.3, 1), (0.59, 1), (0.6, 2), (5.0, 2), (f32::NAN, 0)];
        for (e, l) in cases {
            assert_eq!(s.level_of(e, 3), l, "e = {e}");
        }
        assert_eq!((s.level_value(0, 3), s.level_value(2, 3)), (0.15, 1.3));
        let l3 = Levels::Discrete(3);
        let with = |f: &dyn Fn(&mut FeedbackScale)| {
            let mut t = s.clone();
            f(&mut t);
            t.validate(l3).unwrap_err()
        };
        assert!(with(&|t| t.edges = vec![0.0, 0.6, 0.3, 2.0]).contains("scale.edges must increase: edges[2]"));
        assert!(with(&|t| t.edges = vec![0.0, 0.3, 0.3, 2.0]).contains("scale.edges must increase"));
        assert!(with(&|t| t.edges = vec![0.0, 1.0, 2.0]).contains("scale.edges has 3 entries, 3 levels need 4"));
        assert!(with(&|t| t.edges[1] = f32::NAN).contains("scale.edges[1] is NaN"));
        assert!(with(&|t| t.edges.clear()).contains("scale.edges: scheme `edges` needs the 4 edges"));
        assert!(with(&|t| t.values = vec![0.1, 0.2]).contains("scale.values has 2 entries"));
        assert!(with(&|t| t.values = vec![0.1, 0.2, 0.3]).contains("scale.values[1] is 0.2"));
        assert!(with(&|t| t.fit_periods = 0).contains("scale.fit_periods"));
        // Edges that are not the equal scheme's need scheme = "edges".
        assert!(with(&|t| t.scheme = BinScheme::Equal).contains("set scheme = \"edges\""));
        assert!(
            with(&|t| {
                *t = FeedbackScale { values: vec![0.1, 1.0, 1.5], ..Default::default() };
            })
            .contains("scale.values")
        );
        // Continuous feedback has no levels: the edges are not read.
        assert!(FeedbackScale { edges: vec![f32::NAN], ..Default::default() }.validate(Levels::Continuous).is_ok());
    }

    #[test]
    fn bins_parse_a_scheme_or_edges_and_old_cards_read_as_equal() {
        assert_eq!("quantile".parse::<BinsChoice>().unwrap(), BinsChoice::Scheme(BinScheme::Quantile));
        assert_eq!("equal-top".parse::<BinsChoice>().unwrap(), BinsChoice::Scheme(BinScheme::EqualTop));
        assert_eq!("0, 0.5,2".parse::<BinsChoice>().unwrap(), BinsChoice::Edges(vec![0.0, 0.5, 2.0]));
        assert!("median".parse::<BinsChoice>().unwrap_err().contains("median"));
        assert!("0,fast,2".parse::<BinsChoice>().unwrap_err().contains("`fast` is not a number"));
        let old: FeedbackScale = serde_json::from_str(r#"{"min": 0.0, "max": 2.0}"#).unwrap();
        assert_eq!(old, FeedbackScale::default());
        let s = FeedbackScale {
            scheme: BinScheme::Quantile,
            edges: vec![0.0, 0.3, 2.0],
            values: vec![0.1, 0.9],
            ..Default::default()
        };
        let back: FeedbackScale = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(back, s);
        assert!(serde_json::from_str::<FeedbackScale>(r#"{"min": 0.0, "max": 2.0, "scheme": "median"}"#).is_err());
    }

    #[test]
    fn levels_parse_and_reject_bad_text() {
        assert_eq!("3".parse::<Levels>().unwrap(), Levels::Discrete(3));
        assert_eq!("inf".parse::<Levels>().unwrap(), Levels::Continuous);
        for bad in ["1", "0", "-2", "x", "300"] {
            assert!(bad.parse::<Levels>().unwrap_err().contains(bad));
        }
    }

    #[test]
    fn oracle_is_velocity_along_the_goal_direction_with_optional_delay() {
        let at = |v: f64, g: f64| Moment { episode: 0, time: 1.0, velocity: v, local_goal_direction: g };
        let rng = Xoshiro256PlusPlus::seed_from_u64(0);
        let mut o = Oracle::new(OracleConfig::default(), rng.clone());
        assert_eq!(o.feedback(&at(1.0, 0.0)), Some(1.0));
        assert!((o.feedback(&at(2.0, std::f64::consts::FRAC_PI_3)).unwrap() - 1.0).abs() < 1e-6);
        assert!(o.feedback(&at(0.5, std::f64::consts::PI)).unwrap() < 0.0);
        let mut d = Oracle::new(OracleConfig { delay_periods: 1, ..Default::default() }, rng.clone());
        assert_eq!(d.feedback(&at(1.0, 0.0)), None);
        assert_eq!(d.feedback(&at(0.3, 0.0)), Some(1.0));
        d.episode_ended();
        assert_eq!(d.feedback(&at(0.7, 0.0)), None);
        let mut m = Oracle::new(OracleConfig { miss_rate: 1.0, ..Default::default() }, rng);
        assert_eq!(m.feedback(&at(1.0, 0.0)), None);
    }

    #[test]
    fn recorded_feedback_replays_by_episode_and_time() {
        let mut r = Recorded::new([
            FeedbackEvent { episode: 0, time: 1.0, value: Some(0.5) },
            FeedbackEvent { episode: 1, time: 1.0, value: Some(-1.0) },
        ]);
        let at = |episode, time| Moment { episode, time, velocity: 9.0, local_goal_direction: 0.0 };
        assert_eq!(r.feedback(&at(0, 1.0000001)), Some(0.5));
        assert_eq!(r.feedback(&at(1, 1.0)), Some(-1.0));
        assert_eq!(r.feedback(&at(0, 2.0)), None);
    }
}
