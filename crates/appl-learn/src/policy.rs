//! The two APPLE learners behind one type, their frozen policies, and the map between a
//! policy's action and the θ the planner receives.

use crate::continuous::{ContinuousApple, ContinuousPolicy, ContinuousRates};
use crate::dataset::{Action, Batch};
use crate::discrete::{DiscreteApple, DiscretePolicy};
use crate::head::Head;
use crate::nets::Vars;
use appl_nav::params::{DIM, PARAMS, ParamSet};
use candle_core::Result;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Which APPLE.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Method {
    #[serde(rename = "apple-disc")]
    Discrete,
    #[serde(rename = "apple-cont")]
    Continuous,
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Discrete => "apple-disc",
            Method::Continuous => "apple-cont",
        })
    }
}

impl FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Method, String> {
        match s {
            "apple-disc" => Ok(Method::Discrete),
            "apple-cont" => Ok(Method::Continuous),
            _ => Err(format!("method `{s}`: expected apple-disc or apple-cont")),
        }
    }
}

/// θ from box coordinates a ∈ [−1, 1]^8: θ_i = min_i + (a_i + 1)/2 · (max_i − min_i), integer
/// parameters rounded to the nearest whole number (so dynamic_reconfigure's truncation is exact).
pub fn theta_from_box(a: &[f32; DIM], name: &str) -> ParamSet {
    let values = std::array::from_fn(|i| {
        let s = &PARAMS[i];
        let v = s.min + (a[i].clamp(-1.0, 1.0) as f64 + 1.0) * 0.5 * (s.max - s.min);
        if s.integer { v.round() } else { v }
    });
    ParamSet { name: name.to_string(), values }
}

/// Box coordinates of θ (values outside the box map outside [−1, 1]).
pub fn box_from_theta(theta: &ParamSet) -> [f32; DIM] {
    std::array::from_fn(|i| {
        let s = &PARAMS[i];
        (2.0 * (theta.values[i] - s.min) / (s.max - s.min) - 1.0) as f32
    })
}

/// A learner being trained.
pub enum Learner {
    Discrete(Box<DiscreteApple>),
    Continuous(Box<ContinuousApple>),
}

/// What one update reports.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    /// F_φ's (the critic's) supervised loss.
    pub loss: f32,
    pub actor_loss: f32,
    pub alpha: f32,
    pub entropy: f32,
}

impl Learner {
    pub fn new(
        method: Method,
        sets: usize,
        head: Head,
        hidden: &[usize],
        rates: ContinuousRates,
        rng: &mut impl Rng,
    ) -> Result<Learner> {
        Ok(match method {
            Method::Discrete => {
                Learner::Discrete(Box::new(DiscreteApple::new(sets, head, hidden, rates.critic_lr, rng)?))
            }
            Method::Continuous => Learner::Continuous(Box::new(ContinuousApple::new(head, hidden, rates, rng)?)),
        })
    }

    pub fn update(&mut self, batch: &Batch, rng: &mut impl Rng) -> Result<UpdateStats> {
        match self {
            Learner::Discrete(d) => Ok(UpdateStats { loss: d.update(batch)?, ..Default::default() }),
            Learner::Continuous(c) => {
                let s = c.update(batch, rng)?;
                Ok(UpdateStats { loss: s.critic_loss, actor_loss: s.actor_loss, alpha: s.alpha, entropy: s.entropy })
            }
        }
    }

    /// A frozen copy to act with while this one trains.
    pub fn policy(&self) -> Result<Policy> {
        Ok(match self {
            Learner::Discrete(d) => Policy::Discrete(d.policy()?),
            Learner::Continuous(c) => Policy::Continuous(c.policy()?),
        })
    }

    pub fn vars(&self) -> &Vars {
        match self {
            Learner::Discrete(d) => &d.vars,
            Learner::Continuous(c) => &c.vars,
        }
    }
}

/// How a policy acts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Explore {
    /// Deployment: argmax, or the actor's mean.
    None,
    /// Training: ε-greedy for discrete APPLE (ε given), a sample of π for continuous APPLE.
    Train { epsilon: f32 },
}

/// A frozen parameter policy.
#[derive(Clone)]
pub enum Policy {
    Discrete(DiscretePolicy),
    Continuous(ContinuousPolicy),
}

impl Policy {
    /// The action for features `x` (one observation).
    pub fn act(&self, x: &[f32], explore: Explore, rng: &mut impl Rng) -> Result<Action> {
        Ok(match (self, explore) {
            (Policy::Discrete(d), Explore::None) => Action::Set(d.greedy(x)? as u16),
            (Policy::Discrete(d), Explore::Train { epsilon }) => Action::Set(d.act(x, epsilon, rng)? as u16),
            (Policy::Continuous(c), e) => Action::Theta(c.act(x, e != Explore::None, rng)?),
        })
    }

    /// The θ an action applies, and the action as stored (continuous θ re-expressed after
    /// rounding, so the critic learns from what the planner actually ran).
    pub fn apply(&self, action: Action, library: &[ParamSet]) -> (ParamSet, Action) {
        match action {
            Action::Set(k) => (library[k as usize].clone(), action),
            Action::Theta(a) => {
                let theta = theta_from_box(&a, "apple-cont");
                let applied = box_from_theta(&theta);
                (theta, Action::Theta(applied))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_coordinates_map_to_the_paper_ranges_with_integers_rounded() {
        let lo = theta_from_box(&[-1.0; DIM], "x");
        let hi = theta_from_box(&[1.0; DIM], "x");
        for (i, s) in PARAMS.iter().enumerate() {
            assert_eq!(lo.values[i], s.min);
            assert!((hi.values[i] - s.max).abs() < 1e-9);
        }
        let mid = theta_from_box(&[0.0; DIM], "x");
        assert_eq!(mid.values[2], 12.0); // vx_samples: (4 + 20) / 2
        assert_eq!(mid.values[3], 24.0); // vtheta_samples: (8 + 40) / 2
        let back = box_from_theta(&mid);
        assert!((back[0]).abs() < 1e-6);
        assert!(mid.validate().is_ok());
    }
}
