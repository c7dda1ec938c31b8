//! Evaluative feedback e_t: where it comes from and how it is discretised.
//!
//! The paper's simulated oracle scores each 1 s parameter period by e = v · cos(g): the robot's
//! linear velocity projected on the local goal direction, read when the period ends (the moment
//! a watching person would react to what θ_t just did). Discrete feedback with L levels splits
//! the oracle's range [`FeedbackScale::min`, `FeedbackScale::max`] = [0, 2] m/s (2 m/s is the top
//! of the max_vel_x box) into L equal bins; values outside are clipped into the end bins, and a
//! level stands for its bin's centre when expected feedback is computed.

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

/// The range of feedback values that the levels divide.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeedbackScale {
    pub min: f32,
    pub max: f32,
}

impl Default for FeedbackScale {
    fn default() -> Self {
        FeedbackScale { min: 0.0, max: 2.0 }
    }
}

impl FeedbackScale {
    /// The level (0-based) of a feedback value among `levels` equal bins.
    pub fn level_of(&self, value: f32, levels: usize) -> usize {
        let x = (value - self.min) / (self.max - self.min) * levels as f32;
        if x.is_nan() { 0 } else { (x.floor().max(0.0) as usize).min(levels - 1) }
    }

    /// The value a level stands for: its bin's centre.
    pub fn level_value(&self, level: usize, levels: usize) -> f32 {
        self.min + (level as f32 + 0.5) * (self.max - self.min) / levels as f32
    }

    /// The bin edges, `levels + 1` of them.
    pub fn edges(&self, levels: usize) -> Vec<f32> {
        (0..=levels).map(|i| self.min + i as f32 * (self.max - self.min) / levels as f32).collect()
    }

    pub fn validate(&self) -> Result<(), String> {
        if !(self.min.is_finite() && self.max.is_finite() && self.max > self.min) {
            return Err(format!("feedback scale [{}, {}] must be finite with max > min", self.min, self.max));
        }
        Ok(())
    }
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
        assert_eq!(s.edges(3), vec![0.0, 2.0 / 3.0, 4.0 / 3.0, 2.0]);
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
