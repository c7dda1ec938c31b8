//! APPLE trained from feedback the caller supplies, one sample at a time: the policy picks θ for
//! an observation (with exploration), the caller drives the period and says how it went, the
//! sample joins the dataset and F_φ (and, for continuous APPLE, π_ψ) makes the updates due
//! (`updates_per_sample` per sample once `warmup_samples` are in), on the caller's thread. A
//! run is a function of its seed and the (observation, action, feedback) sequence.

use crate::error::FieldError;
use crate::model::{Decision, ModelCore, Obs};
use appl_learn::Learner;
use appl_learn::checkpoint::{self, MethodHyper, ModelCard};
use appl_learn::dataset::{Action as StoredAction, Dataset, Sample};
use appl_learn::feedback::Levels;
use appl_learn::observation::{BEAMS, CompactObservation, OBS_DIM};
use appl_learn::policy::{Deployed, Deployment, Explore, Method, Policy};
use appl_learn::train::{Hyper, Progress};
use appl_nav::params::{DIM, ParamSet};
use appl_world::seed::{StreamRng, label, stream};

/// What the trainer has done so far.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrainerStatus {
    pub samples: u64,
    pub updates: u64,
    /// The last update's loss (NaN before the first).
    pub loss: f32,
}

pub struct FeedbackTrainer {
    pub hyper: Hyper,
    pub library: Vec<ParamSet>,
    pub name: String,
    seed: u64,
    /// Feedback signals the schedule of ε is planned over (discrete APPLE), if given.
    budget: Option<u64>,
    learner: Learner,
    dataset: Dataset,
    act_rng: StreamRng,
    learn_rng: StreamRng,
    policy: Option<Policy>,
    owed: f64,
    status: TrainerStatus,
}

/// The method's paper hyperparameters with `overrides` (a JSON object of `Hyper` fields) applied.
pub fn hyper(method: Method, levels: Levels, overrides: Option<&str>) -> Result<Hyper, FieldError> {
    let mut h = Hyper::paper(method, levels);
    if let Some(text) = overrides {
        let mut base = serde_json::to_value(&h).expect("Hyper serialises");
        let patch: serde_json::Value =
            serde_json::from_str(text).map_err(|e| FieldError::new("hyper", format!("not a JSON object: {e}")))?;
        let (Some(base_map), Some(patch_map)) = (base.as_object_mut(), patch.as_object()) else {
            return Err(FieldError::new("hyper", "expected a dict of hyperparameters"));
        };
        for (k, v) in patch_map {
            if !base_map.contains_key(k) {
                return Err(FieldError::new(&format!("hyper.{k}"), "is not a hyperparameter"));
            }
            if k == "method" || k == "levels" {
                return Err(FieldError::new(&format!("hyper.{k}"), "is set by the trainer's own argument"));
            }
            base_map.insert(k.clone(), v.clone());
        }
        h = serde_json::from_value(base).map_err(|e| FieldError::new("hyper", e.to_string()))?;
    }
    h.validate().map_err(|e| {
        let field = e.split_whitespace().next().unwrap_or("").trim_end_matches(':');
        FieldError::new(&format!("hyper.{field}"), e.clone())
    })?;
    if !h.scale.is_resolved() {
        return Err(FieldError::new("hyper.scale", "quantile bins need their edges: give `edges` (and `values`)"));
    }
    Ok(h)
}

/// `method=`.
pub fn method(text: &str) -> Result<Method, FieldError> {
    match text.parse::<Method>() {
        Ok(m @ (Method::Discrete | Method::Continuous)) => Ok(m),
        Ok(m) => Err(FieldError::new(
            "method",
            format!("{m} is not trained from feedback: expected apple-disc or apple-cont"),
        )),
        Err(e) => Err(FieldError::new("method", e)),
    }
}

impl FeedbackTrainer {
    pub fn new(
        hyper: Hyper,
        library: Vec<ParamSet>,
        seed: u64,
        budget: Option<u64>,
        name: Option<String>,
    ) -> Result<FeedbackTrainer, FieldError> {
        if library.is_empty() {
            return Err(FieldError::new("library", "is empty"));
        }
        let learner = hyper.learner(library.len(), seed).map_err(|e| FieldError::new("hyper", e.to_string()))?;
        let capacity = hyper.dataset_capacity.min(budget.unwrap_or(1 << 20) as usize).max(1);
        let name = name.unwrap_or_else(|| format!("{}-l{}", hyper.method, hyper.levels));
        Ok(FeedbackTrainer {
            dataset: Dataset::new(BEAMS, capacity),
            act_rng: stream(seed, &[label("py-trainer-act")]),
            learn_rng: stream(seed, &[label("py-trainer-learn")]),
            hyper,
            library,
            name,
            seed,
            budget,
            learner,
            policy: None,
            owed: 0.0,
            status: TrainerStatus { loss: f32::NAN, ..Default::default() },
        })
    }

    fn policy(&mut self) -> Result<&Policy, FieldError> {
        if self.policy.is_none() {
            self.policy = Some(self.learner.policy().map_err(|e| FieldError::new("learner", e.to_string()))?);
        }
        Ok(self.policy.as_ref().expect("set above"))
    }

    /// ε now: from `epsilon_start` to `epsilon_end` over the budget if one was given, else
    /// `epsilon_start`.
    pub fn epsilon(&self) -> f32 {
        match self.budget {
            Some(b) => self.hyper.epsilon(self.status.samples, b),
            None => self.hyper.epsilon_start,
        }
    }

    /// The features of an observation (raw observations go through the model's normalisation).
    fn features(&self, obs: &Obs) -> Result<(Vec<f32>, CompactObservation), FieldError> {
        obs.check()?;
        let n = &self.hyper.normalization;
        let (ranges, g) = match obs {
            Obs::Raw { ranges, goal_direction } => (ranges.clone(), *goal_direction),
            Obs::Features(x) => {
                let clip = n.range_clip_m;
                (x[..BEAMS].iter().map(|v| (v + 0.5) * clip).collect(), x[BEAMS] as f64 * std::f64::consts::PI)
            }
        };
        let compact = n.compact(&ranges, g);
        let mut x = vec![0.0; OBS_DIM];
        n.features_into(&compact.ranges_mm, compact.goal_direction, &mut x);
        Ok((x, compact))
    }

    /// The θ to drive the next period with, exploring (ε-greedy, or a sample of π) if asked.
    pub fn act(&mut self, obs: &Obs, explore: bool, epsilon: Option<f32>) -> Result<Decision, FieldError> {
        if let Some(e) = epsilon
            && !(0.0..=1.0).contains(&e)
        {
            return Err(FieldError::new("epsilon", format!("is {e}, expected a probability in [0, 1]")));
        }
        let (x, _) = self.features(obs)?;
        let explore =
            if explore { Explore::Train { epsilon: epsilon.unwrap_or_else(|| self.epsilon()) } } else { Explore::None };
        let mut rng = self.act_rng.clone();
        let library = self.library.clone();
        let policy = self.policy()?;
        let action = policy.act(&x, explore, &mut rng).map_err(|e| FieldError::new("learner", e.to_string()))?;
        let theta = policy.apply(action, &library).0;
        let discrete = matches!(policy, Policy::Discrete(_));
        self.act_rng = rng;
        Ok(Decision::new(theta, &library, discrete))
    }

    /// One labelled sample: `obs` the period was chosen from, the `action` taken (a library index
    /// for discrete APPLE, box coordinates for continuous), and the feedback `value` (m/s on
    /// the oracle's scale: levels are its bins). Makes the updates due; returns the status.
    pub fn feedback(
        &mut self,
        obs: &Obs,
        action: &crate::env::Action,
        value: f64,
    ) -> Result<TrainerStatus, FieldError> {
        if !value.is_finite() {
            return Err(FieldError::new("value", format!("is {value}, expected a finite feedback value")));
        }
        let (_, compact) = self.features(obs)?;
        let stored = match (self.hyper.method, action) {
            (Method::Discrete, crate::env::Action::Index(k)) => {
                let k = usize::try_from(*k).ok().filter(|&k| k < self.library.len()).ok_or_else(|| {
                    FieldError::new("action", format!("{k} is not an index into the library of {}", self.library.len()))
                })?;
                StoredAction::Set(k as u16)
            }
            (Method::Continuous, crate::env::Action::Vector(v))
                if v.len() == DIM && v.iter().all(|x| x.is_finite()) =>
            {
                // What the planner ran: integers rounded, re-expressed in box coordinates.
                let theta = appl_learn::policy::theta_from_box(&std::array::from_fn(|i| v[i] as f32), "apple-cont");
                StoredAction::Theta(appl_learn::policy::box_from_theta(&theta))
            }
            (Method::Discrete, _) => {
                return Err(FieldError::new("action", "expected a library index (discrete APPLE)"));
            }
            _ => {
                return Err(FieldError::new(
                    "action",
                    format!("expected {DIM} finite box coordinates (continuous APPLE)"),
                ));
            }
        };
        let value = value as f32;
        let level = self.hyper.levels.count().map_or(0, |l| self.hyper.scale.level_of(value, l) as u16);
        self.dataset.push(&Sample { obs: compact, action: stored, value, level });
        self.status.samples += 1;
        self.owed += self.hyper.updates_per_sample;
        let warm = self.hyper.warmup_samples.max(self.hyper.batch_size).min(self.dataset_capacity());
        while self.owed >= 1.0 && self.dataset.len() >= warm {
            self.owed -= 1.0;
            let batch = self.dataset.batch(self.hyper.batch_size, &self.hyper.normalization, &mut self.learn_rng);
            let s = self
                .learner
                .update(&batch, &mut self.learn_rng)
                .map_err(|e| FieldError::new("learner", e.to_string()))?;
            self.status.updates += 1;
            self.status.loss = s.loss;
            self.policy = None;
        }
        if self.dataset.len() < warm {
            // Warm-up: updates are owed only for the samples that arrive after it.
            self.owed = 0.0;
        }
        Ok(self.status)
    }

    fn dataset_capacity(&self) -> usize {
        self.hyper.dataset_capacity.min(self.budget.unwrap_or(1 << 20) as usize).max(1)
    }

    pub fn status(&self) -> TrainerStatus {
        self.status
    }

    /// The policy as it is now, ready to drive.
    pub fn model(&mut self, deploy: Deployment) -> Result<ModelCore, FieldError> {
        let policy = self.policy()?.clone();
        Ok(ModelCore::new(Deployed {
            name: self.name.clone(),
            method: self.hyper.method,
            policy,
            library: self.library.clone(),
            normalization: self.hyper.normalization,
            mode: deploy,
        }))
    }

    /// Writes `DIR/model.json` + `DIR/model.safetensors` in `appl train`'s format (`appl run
    /// --policy DIR` and `appl.load_model` read it).
    pub fn save(
        &self,
        dir: &str,
        worlds: &str,
        tier: appl_nav::move_base::Tier,
        physics: appl_sim::Physics,
    ) -> Result<String, FieldError> {
        let dir = std::path::Path::new(dir);
        std::fs::create_dir_all(dir).map_err(|e| FieldError::new("path", format!("{}: {e}", dir.display())))?;
        let card = ModelCard {
            seed: self.seed,
            budget: self.budget.unwrap_or(self.status.samples),
            worlds: worlds.to_string(),
            tier,
            physics,
            progress: Progress {
                feedback: self.status.samples,
                periods: self.status.samples,
                updates: self.status.updates,
                ..Progress::default()
            },
            ..ModelCard::new(
                self.name.clone(),
                self.hyper.method,
                self.library.clone(),
                MethodHyper::Apple(self.hyper.clone()),
                format!("{} (appl-py)", env!("CARGO_PKG_VERSION")),
            )
        };
        let file = dir.join("model.json");
        checkpoint::save(&file, &card, self.learner.vars()).map_err(|e| FieldError::new("path", e.to_string()))?;
        Ok(file.display().to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Action;

    fn obs(i: usize) -> Obs {
        Obs::Raw {
            ranges: (0..BEAMS).map(|b| 0.5 + ((b + i) % 50) as f32 * 0.1).collect(),
            goal_direction: 0.1 * i as f64,
        }
    }

    #[test]
    fn feedback_trains_discrete_apple_and_the_saved_model_loads_and_decides_the_same() {
        let h = hyper(
            Method::Discrete,
            Levels::Discrete(3),
            Some(r#"{"warmup_samples": 8, "batch_size": 8, "hidden": [16]}"#),
        )
        .unwrap();
        let mut t = FeedbackTrainer::new(h, ParamSet::library_all(), 5, Some(40), None).unwrap();
        for i in 0..40 {
            let d = t.act(&obs(i), true, None).unwrap();
            let k = d.index.unwrap() as i64;
            t.feedback(&obs(i), &Action::Index(k), if k == 2 { 1.8 } else { 0.1 }).unwrap();
        }
        let s = t.status();
        assert_eq!(s.samples, 40);
        assert!(s.updates >= 32 && s.loss.is_finite(), "{s:?}");
        let dir = std::env::temp_dir().join(format!("appl-py-trainer-{}", std::process::id()));
        t.save(dir.to_str().unwrap(), "python", appl_nav::move_base::Tier::Faithful, appl_sim::Physics::Jackal)
            .unwrap();
        let mut loaded = ModelCore::load(dir.to_str().unwrap(), "mean").unwrap();
        let mut live = t.model(Deployment::Mean).unwrap();
        for i in 0..5 {
            assert_eq!(loaded.decide(&obs(i)).unwrap(), live.decide(&obs(i)).unwrap());
        }
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn bad_hyperparameters_and_feedback_name_the_field() {
        let e = hyper(Method::Continuous, Levels::Continuous, Some(r#"{"lr": -1}"#)).unwrap_err();
        assert_eq!(e.field, "hyper.lr", "{e}");
        let e = hyper(Method::Continuous, Levels::Continuous, Some(r#"{"no_such": 1}"#)).unwrap_err();
        assert_eq!(e.field, "hyper.no_such");
        assert_eq!(method("applr").unwrap_err().field, "method");
        let h = hyper(Method::Continuous, Levels::Continuous, None).unwrap();
        let mut t = FeedbackTrainer::new(h, ParamSet::library_all(), 1, None, None).unwrap();
        assert_eq!(t.feedback(&obs(0), &Action::Index(1), 0.5).unwrap_err().field, "action");
        assert_eq!(t.feedback(&obs(0), &Action::Vector(vec![0.0; DIM]), f64::NAN).unwrap_err().field, "value");
        assert_eq!(t.act(&Obs::Features(vec![0.0; 3]), true, None).unwrap_err().field, "obs");
    }
}
