//! The methods, the two APPLE learners behind one type, every method's frozen policy, and the
//! map between a policy's action and the θ the planner receives.

use crate::apple::continuous::{ContinuousApple, ContinuousPolicy, ContinuousRates};
use crate::apple::discrete::{DiscreteApple, DiscretePolicy};
use crate::apple::head::Head;
use crate::baselines::appli::AppliPolicy;
use crate::baselines::applr::ApplrPolicy;
use crate::dataset::{Action, Batch};
use crate::nn::nets::Vars;
use crate::observation::{Normalization, OBS_DIM};
use appl_nav::navigator::NavObservation;
use appl_nav::params::{DIM, PARAMS, ParamSet};
use candle_core::{Result, Tensor};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::str::FromStr;

/// A learned parameter policy: the two APPLEs and the paper's two learned baselines.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Method {
    #[serde(rename = "apple-disc")]
    Discrete,
    #[serde(rename = "apple-cont")]
    Continuous,
    /// Context classifier over the library with a confidence gate.
    #[serde(rename = "appli")]
    Appli,
    /// TD3 in parameter space.
    #[serde(rename = "applr")]
    Applr,
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Discrete => "apple-disc",
            Method::Continuous => "apple-cont",
            Method::Appli => "appli",
            Method::Applr => "applr",
        })
    }
}

impl FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Method, String> {
        match s {
            "apple-disc" => Ok(Method::Discrete),
            "apple-cont" => Ok(Method::Continuous),
            "appli" => Ok(Method::Appli),
            "applr" => Ok(Method::Applr),
            _ => Err(format!("method `{s}`: expected apple-disc, apple-cont, appli or applr")),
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
            Method::Appli | Method::Applr => candle_core::bail!("{method} is not learned from feedback"),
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

    fn optimizers(&self) -> Vec<(&'static str, &crate::nn::optim::Adam)> {
        match self {
            Learner::Discrete(d) => d.optimizers(),
            Learner::Continuous(c) => c.optimizers(),
        }
    }

    fn optimizers_mut(&mut self) -> Vec<(&'static str, &mut crate::nn::optim::Adam)> {
        match self {
            Learner::Discrete(d) => d.optimizers_mut(),
            Learner::Continuous(c) => c.optimizers_mut(),
        }
    }

    /// A copy of everything its next update depends on, for an exact resume.
    pub fn state(&self) -> Result<LearnerState> {
        let mut tensors = HashMap::new();
        for (name, var) in &self.vars().named {
            tensors.insert(format!("weights.{name}"), var.as_tensor().copy()?);
        }
        let mut steps = BTreeMap::new();
        for (name, opt) in self.optimizers() {
            steps.insert(name.to_string(), opt.export(&format!("adam.{name}"), &mut tensors)?);
        }
        Ok(LearnerState { tensors, steps })
    }

    /// Continues from `state` ([`Learner::state`] of a learner of the same shape); an error names
    /// the missing or misshapen tensor.
    pub fn restore(&mut self, state: &LearnerState) -> std::result::Result<(), String> {
        let weights: HashMap<String, Tensor> = state
            .tensors
            .iter()
            .filter_map(|(n, t)| n.strip_prefix("weights.").map(|n| (n.to_string(), t.clone())))
            .collect();
        self.vars().load(&weights)?;
        let mut names = Vec::new();
        for (name, opt) in self.optimizers_mut() {
            let step =
                *state.steps.get(name).ok_or_else(|| format!("the step count of optimiser `{name}` is missing"))?;
            opt.import(&format!("adam.{name}"), &state.tensors, step)?;
            names.push(name);
        }
        if let Some(extra) = state.steps.keys().find(|k| !names.contains(&k.as_str())) {
            return Err(format!("optimiser `{extra}` does not belong to this learner"));
        }
        Ok(())
    }
}

/// A learner's whole state at a round boundary: its weights (`weights.NAME`), each optimiser's
/// moments (`adam.OPTIMISER.m.I`, `….v.I`) and step count.
#[derive(Clone, Debug)]
pub struct LearnerState {
    pub tensors: HashMap<String, Tensor>,
    pub steps: BTreeMap<String, u64>,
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
    Appli(AppliPolicy),
    Applr(ApplrPolicy),
}

impl Policy {
    /// An APPLE policy's action for features `x` (one observation, [`OBS_DIM`] values).
    pub fn act(&self, x: &[f32], explore: Explore, rng: &mut impl Rng) -> Result<Action> {
        Ok(match (self, explore) {
            (Policy::Discrete(d), Explore::None) => Action::Set(d.greedy(x)? as u16),
            (Policy::Discrete(d), Explore::Train { epsilon }) => Action::Set(d.act(x, epsilon, rng)? as u16),
            (Policy::Continuous(c), e) => Action::Theta(c.act(x, e != Explore::None, rng)?),
            (Policy::Appli(_) | Policy::Applr(_), _) => {
                candle_core::bail!("APPLI and APPLR read planner observations: use Deployed::decide")
            }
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

/// How continuous APPLE picks θ when it drives. The paper samples θ_t ∼ π_ψ(·|x_t) at
/// deployment too; the mean tanh(μ(x)) is the deterministic alternative. Discrete APPLE always
/// takes the argmax, and the baselines act as they are defined (APPLI's classifier, TD3's
/// deterministic actor), whatever the mode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Deployment {
    /// θ ∼ π(·|x), from a generator seeded by the run (the paper's choice).
    #[default]
    Sample,
    /// θ = tanh(μ(x)).
    Mean,
}

impl Deployment {
    pub fn name(self) -> &'static str {
        match self {
            Deployment::Sample => "sample",
            Deployment::Mean => "mean",
        }
    }
}

/// A model ready to drive: its name, policy, library, input normalisation and deployment
/// mode. What `appl run --policy` and the teaching UI deploy (no exploration).
#[derive(Clone)]
pub struct Deployed {
    pub name: String,
    pub method: Method,
    pub policy: Policy,
    pub library: Vec<ParamSet>,
    /// APPLE's inputs (the baselines carry their own preprocessing).
    pub normalization: Normalization,
    pub mode: Deployment,
}

impl Deployed {
    /// Whether the mode changes how this model acts (continuous APPLE only).
    pub fn samples(&self) -> bool {
        matches!(self.policy, Policy::Continuous(_)) && self.mode == Deployment::Sample
    }

    /// θ for what the planner observes now; `rng` draws continuous APPLE's sample in
    /// [`Deployment::Sample`] and is not touched otherwise.
    pub fn decide(&self, obs: &NavObservation, rng: &mut impl Rng) -> Result<ParamSet> {
        match &self.policy {
            Policy::Discrete(_) | Policy::Continuous(_) => {
                let mut x = vec![0.0f32; OBS_DIM];
                self.normalization.observe(obs, &mut x);
                let action = match &self.policy {
                    Policy::Continuous(c) => Action::Theta(c.act(&x, self.samples(), rng)?),
                    _ => self.policy.act(&x, Explore::None, rng)?,
                };
                Ok(self.policy.apply(action, &self.library).0)
            }
            Policy::Appli(p) => Ok(self.library[p.choose(obs.ranges)?].clone()),
            Policy::Applr(p) => Ok(theta_from_box(&p.act(obs)?, "applr")),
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

    #[test]
    fn continuous_apple_samples_from_the_run_stream_or_takes_the_mean_and_discrete_ignores_the_mode() {
        use crate::feedback::Levels;
        use crate::train::Hyper;
        use rand::SeedableRng;
        let ranges: Vec<f32> = (0..720).map(|i| 1.0 + (i % 37) as f32 * 0.1).collect();
        let obs = NavObservation {
            ranges: &ranges,
            local_goal_direction: 0.3,
            time: 4.0,
            velocity: appl_sim::Twist::new(0.4, 0.1),
        };
        let deployed = |method: Method, levels: Levels, mode: Deployment| {
            let hyper = Hyper::paper(method, levels);
            let learner = hyper.learner(ParamSet::library_all().len(), 0).unwrap();
            Deployed {
                name: "m".into(),
                method,
                policy: learner.policy().unwrap(),
                library: ParamSet::library_all(),
                normalization: Normalization::default(),
                mode,
            }
        };
        let rng = |seed: u64| rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
        let cont = |mode| deployed(Method::Continuous, Levels::Continuous, mode);
        let (sample, mean) = (cont(Deployment::Sample), cont(Deployment::Mean));
        let s1 = sample.decide(&obs, &mut rng(1)).unwrap().values;
        assert_eq!(s1, sample.decide(&obs, &mut rng(1)).unwrap().values, "a seeded sample repeats");
        assert_ne!(s1, sample.decide(&obs, &mut rng(2)).unwrap().values, "another stream, another θ");
        let m1 = mean.decide(&obs, &mut rng(1)).unwrap().values;
        assert_eq!(m1, mean.decide(&obs, &mut rng(2)).unwrap().values, "the mean ignores the generator");
        assert_ne!(s1, m1);
        for mode in [Deployment::Sample, Deployment::Mean] {
            let disc = deployed(Method::Discrete, Levels::Discrete(3), mode);
            assert!(!disc.samples());
            let a = disc.decide(&obs, &mut rng(1)).unwrap();
            assert_eq!(a, disc.decide(&obs, &mut rng(2)).unwrap(), "discrete APPLE takes the argmax");
        }
    }
}
