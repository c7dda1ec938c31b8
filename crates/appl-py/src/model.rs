//! Trained models from Python: load a checkpoint (`appl train`'s, or one the feedback trainer
//! saved) and decide θ for an observation, as `appl run --policy` does each period.

use crate::error::FieldError;
use appl_learn::dataset::Action as StoredAction;
use appl_learn::observation::{BEAMS, OBS_DIM};
use appl_learn::policy::{Deployed, Deployment, Explore, Policy, box_from_theta};
use appl_nav::navigator::NavObservation;
use appl_nav::params::{DIM, ParamSet};
use appl_sim::Twist;
use appl_world::seed::StreamRng;

/// What a policy is shown.
#[derive(Clone, Debug, PartialEq)]
pub enum Obs {
    /// The environment's observation: the 721 features x (ranges clipped at 5 m mapped to
    /// r/5 − 0.5, then g/π).
    Features(Vec<f32>),
    /// The raw scan (720 ranges, m) and the local goal direction (rad).
    Raw { ranges: Vec<f32>, goal_direction: f64 },
}

impl Obs {
    pub fn check(&self) -> Result<(), FieldError> {
        match self {
            Obs::Features(x) if x.len() != OBS_DIM => {
                Err(FieldError::new("obs", format!("has {} values, expected {OBS_DIM} (720 ranges and g)", x.len())))
            }
            Obs::Raw { ranges, .. } if ranges.len() != BEAMS => {
                Err(FieldError::new("obs['ranges']", format!("has {} values, expected {BEAMS}", ranges.len())))
            }
            Obs::Raw { goal_direction, .. } if !goal_direction.is_finite() => {
                Err(FieldError::new("obs['goal_direction']", format!("is {goal_direction}, expected a finite angle")))
            }
            Obs::Features(x) => match x.iter().position(|v| !v.is_finite()) {
                Some(i) => Err(FieldError::new(&format!("obs[{i}]"), format!("is {}, expected a finite number", x[i]))),
                None => Ok(()),
            },
            Obs::Raw { .. } => Ok(()),
        }
    }

    /// The raw form (features are mapped back with a 5 m clip: ranges beyond it read as 5 m).
    pub fn raw(&self) -> (Vec<f32>, f64) {
        match self {
            Obs::Raw { ranges, goal_direction } => (ranges.clone(), *goal_direction),
            Obs::Features(x) => {
                let ranges = x[..BEAMS].iter().map(|v| (v + 0.5) * 5.0).collect();
                (ranges, x[BEAMS] as f64 * std::f64::consts::PI)
            }
        }
    }
}

/// A decision: θ, the library index it came from (library methods), and its box coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    pub theta: ParamSet,
    pub index: Option<usize>,
    pub box_coords: [f32; DIM],
}

impl Decision {
    pub fn new(theta: ParamSet, library: &[ParamSet], from_library: bool) -> Decision {
        let index = if from_library { library.iter().position(|s| s.values == theta.values) } else { None };
        Decision { box_coords: box_from_theta(&theta), theta, index }
    }
}

/// A deployed model and the generator continuous APPLE samples θ from in `sample` mode.
pub struct ModelCore {
    pub deployed: Deployed,
    rng: StreamRng,
}

/// `deploy=`.
pub fn deployment(text: &str) -> Result<Deployment, FieldError> {
    match text {
        "mean" => Ok(Deployment::Mean),
        "sample" => Ok(Deployment::Sample),
        other => Err(FieldError::new("deploy", format!("`{other}`: expected `mean` or `sample`"))),
    }
}

impl ModelCore {
    pub fn load(path: &str, deploy: &str) -> Result<ModelCore, FieldError> {
        let mode = deployment(deploy)?;
        let loaded = appl_learn::checkpoint::load(std::path::Path::new(path))
            .map_err(|e| FieldError::new("path", e.to_string()))?;
        Ok(ModelCore::new(loaded.deployed(mode)))
    }

    pub fn new(deployed: Deployed) -> ModelCore {
        ModelCore { deployed, rng: appl_episodes::deploy_rng(0) }
    }

    /// Restarts the sampling stream as `appl run --policy --deploy sample` does for the run with
    /// this episode seed (the environment's `info["seed"]`).
    pub fn reset(&mut self, episode_seed: u64) {
        self.rng = appl_episodes::deploy_rng(episode_seed);
    }

    /// θ for `obs`. For the APPLE methods the features are the network's input as they are (so a
    /// policy driving the environment repeats `appl run --policy` exactly); APPLI and APPLR read
    /// the raw scan, which features give up to 5 m.
    pub fn decide(&mut self, obs: &Obs) -> Result<Decision, FieldError> {
        obs.check()?;
        let d = &self.deployed;
        let err = |e: candle_core::Error| FieldError::new("model", format!("{}: {e}", d.name));
        let from_library = matches!(d.policy, Policy::Discrete(_) | Policy::Appli(_));
        let theta = match (obs, &d.policy) {
            (Obs::Features(x), Policy::Discrete(_) | Policy::Continuous(_)) => {
                let action = match &d.policy {
                    Policy::Continuous(c) => StoredAction::Theta(c.act(x, d.samples(), &mut self.rng).map_err(err)?),
                    p => p.act(x, Explore::None, &mut self.rng).map_err(err)?,
                };
                d.policy.apply(action, &d.library).0
            }
            _ => {
                let (ranges, g) = obs.raw();
                let nav = NavObservation {
                    ranges: &ranges,
                    local_goal_direction: g,
                    time: 0.0,
                    velocity: Twist::new(0.0, 0.0),
                };
                d.decide(&nav, &mut self.rng).map_err(err)?
            }
        };
        Ok(Decision::new(theta, &d.library, from_library))
    }
}
