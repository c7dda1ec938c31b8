//! Online APPLE training: the planner drives the BARN training worlds, the policy re-picks θ
//! every second, the oracle answers every second, and F_φ (and π_ψ) learn as the data arrives.
//!
//! Work proceeds in rounds. In a round each of the `threads` collectors drives
//! `round_periods` parameter periods with a frozen copy of the policy from the end of the
//! previous round, while the learner — on its own thread, concurrently — makes the updates due
//! for the data gathered so far. At the end of the round the new samples join the dataset in
//! collector order and the policy is copied again. Nothing depends on timing, so a run is a
//! function of its spec (seed and thread count included).

use crate::continuous::ContinuousRates;
use crate::dataset::{Dataset, Sample};
use crate::feedback::{FeedbackScale, FeedbackSource, Levels, Moment, Oracle, OracleConfig};
use crate::head::Head;
use crate::observation::{BEAMS, Normalization};
use crate::policy::{Explore, Learner, Method, Policy, UpdateStats};
use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Drive, Navigator};
use appl_nav::params::ParamSet;
use appl_sim::{Sim, SimConfig};
use appl_world::World;
use appl_world::seed::{derive, label, stream};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
use std::sync::Arc;

/// Every hyperparameter of a run, saved beside the model so the run can be replayed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hyper {
    pub method: Method,
    /// Feedback resolution: L levels (cross-entropy) or `inf` (MSE).
    pub levels: Levels,
    /// How the levels divide feedback values (m/s): the bin scheme and, once resolved for the
    /// run ([`Hyper::resolve_bins`]), its edges.
    pub scale: FeedbackScale,
    pub normalization: Normalization,
    pub oracle: OracleConfig,
    /// Hidden layer widths of every network (the paper: 128, 128).
    pub hidden: Vec<usize>,
    /// Minibatch size of each update.
    pub batch_size: usize,
    /// Network updates per new feedback sample (fractions accumulate).
    pub updates_per_sample: f64,
    /// No updates until the dataset holds this many samples.
    pub warmup_samples: usize,
    /// Adam learning rate of F_φ (the critic, for continuous APPLE).
    pub lr: f64,
    pub actor_lr: f64,
    pub alpha_lr: f64,
    pub initial_alpha: f64,
    /// ε-greedy schedule (discrete APPLE): linear from start to end over the first
    /// `epsilon_decay_fraction` of the feedback budget, then constant.
    pub epsilon_start: f32,
    pub epsilon_end: f32,
    pub epsilon_decay_fraction: f32,
    /// Parameter periods each collector drives per round.
    pub round_periods: usize,
    /// Samples kept (oldest overwritten beyond this).
    pub dataset_capacity: usize,
}

impl Hyper {
    /// The paper's settings where it gives them, ours (documented above) where it does not.
    pub fn paper(method: Method, levels: Levels) -> Hyper {
        Hyper {
            method,
            levels,
            scale: FeedbackScale::default(),
            normalization: Normalization::default(),
            oracle: OracleConfig::default(),
            hidden: vec![128, 128],
            batch_size: 128,
            updates_per_sample: 1.0,
            warmup_samples: 512,
            lr: 1e-3,
            actor_lr: 3e-4,
            alpha_lr: 3e-3,
            initial_alpha: 0.05,
            epsilon_start: 0.3,
            epsilon_end: 0.02,
            epsilon_decay_fraction: 0.5,
            round_periods: 50,
            dataset_capacity: 2_500_000,
        }
    }

    /// Checks every field; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        self.scale.validate(self.levels)?;
        self.normalization.validate()?;
        self.oracle.validate()?;
        if self.hidden.is_empty() || self.hidden.iter().any(|&h| h == 0 || h > 65536) {
            return Err(format!("hidden is {:?}, expected one or more layer widths in 1..=65536", self.hidden));
        }
        let positive = [
            ("lr", self.lr),
            ("actor_lr", self.actor_lr),
            ("alpha_lr", self.alpha_lr),
            ("initial_alpha", self.initial_alpha),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} is {v}, expected a finite number > 0"));
            }
        }
        if !(self.updates_per_sample.is_finite() && self.updates_per_sample >= 0.0 && self.updates_per_sample <= 64.0) {
            return Err(format!("updates_per_sample is {}, expected a number in [0, 64]", self.updates_per_sample));
        }
        for (name, v) in [
            ("epsilon_start", self.epsilon_start),
            ("epsilon_end", self.epsilon_end),
            ("epsilon_decay_fraction", self.epsilon_decay_fraction),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{name} is {v}, expected a number in [0, 1]"));
            }
        }
        for (name, v) in [
            ("batch_size", self.batch_size),
            ("round_periods", self.round_periods),
            ("dataset_capacity", self.dataset_capacity),
        ] {
            if v == 0 {
                return Err(format!("{name} is 0, expected at least 1"));
            }
        }
        Ok(())
    }

    /// ε after `fed` of `budget` feedback signals.
    pub fn epsilon(&self, fed: u64, budget: u64) -> f32 {
        let span = (self.epsilon_decay_fraction as f64 * budget as f64).max(1.0);
        let f = (fed as f64 / span).min(1.0) as f32;
        self.epsilon_start + (self.epsilon_end - self.epsilon_start) * f
    }

    pub fn head(&self) -> candle_core::Result<Head> {
        Head::new(self.levels, self.scale.clone())
    }

    /// The largest max_vel_x this method can choose, m/s (the `equal-top` scheme's v_top): the
    /// library's largest for discrete APPLE, the box's upper bound for continuous APPLE.
    pub fn top_speed(&self, library: &[ParamSet]) -> f32 {
        let i = appl_nav::params::index_of("max_vel_x").expect("max_vel_x is a parameter");
        match self.method {
            Method::Discrete => library.iter().map(|s| s.values[i]).fold(f64::NEG_INFINITY, f64::max) as f32,
            _ => appl_nav::params::PARAMS[i].max as f32,
        }
    }

    /// These hyperparameters with the bin scheme resolved for a run with `library`
    /// ([`FeedbackScale::resolved`]): `sample` is called only when quantile bins need fitting
    /// (pass [`bin_sample`] over the training worlds).
    pub fn resolve_bins(
        &self,
        library: &[ParamSet],
        sample: impl FnOnce() -> Result<Vec<f32>, TrainError>,
    ) -> Result<Hyper, TrainError> {
        let scale = self.scale.resolved(self.levels, self.top_speed(library), sample)?;
        Ok(Hyper { scale, ..self.clone() })
    }

    pub fn rates(&self) -> ContinuousRates {
        ContinuousRates {
            critic_lr: self.lr,
            actor_lr: self.actor_lr,
            alpha_lr: self.alpha_lr,
            initial_alpha: self.initial_alpha,
        }
    }

    /// A new learner with weights drawn from `seed`.
    pub fn learner(&self, sets: usize, seed: u64) -> candle_core::Result<Learner> {
        let mut rng: Xoshiro256PlusPlus = stream(seed, &[label("init")]);
        Learner::new(self.method, sets, self.head()?, &self.hidden, self.rates(), &mut rng)
    }
}

/// Everything a training run depends on.
#[derive(Clone)]
pub struct TrainSpec {
    pub hyper: Hyper,
    /// The parameter library (discrete APPLE picks from it; continuous APPLE ignores it).
    pub library: Vec<ParamSet>,
    pub worlds: Arc<Vec<World>>,
    pub sim: SimConfig,
    pub nav: NavConfig,
    /// Total feedback signals to collect (the paper: 2.5 M).
    pub budget: u64,
    pub seed: u64,
    /// Collector threads (the learner runs on one more).
    pub threads: usize,
}

/// Counters that a checkpoint carries so training can resume.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// Feedback signals collected (= samples labelled).
    pub feedback: u64,
    /// Parameter periods driven (including ones the oracle stayed silent on).
    pub periods: u64,
    pub episodes: u64,
    pub successes: u64,
    pub collisions: u64,
    pub updates: u64,
    pub rounds: u64,
}

/// One row of the learning curve.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RoundStats {
    pub progress: Progress,
    /// ε used in this round (discrete APPLE).
    pub epsilon: f32,
    /// Mean feedback value over this round's samples.
    pub mean_feedback: f32,
    /// Means over this round's updates (NaN if none).
    pub loss: f32,
    pub alpha: f32,
    pub entropy: f32,
    /// Success rate and mean traversal time (successes) of episodes that ended this round.
    pub episodes_ended: u64,
    pub success_rate: f32,
    pub mean_time_s: f32,
    pub dataset_len: usize,
    /// This round's samples per feedback level (empty for continuous feedback): how the bins
    /// split what the oracle said.
    pub level_counts: Vec<u64>,
}

/// A collector: one simulator and planner driving an endless stream of training episodes.
struct Collector {
    sim: Sim,
    nav: Navigator,
    drive: Option<Drive>,
    rng: Xoshiro256PlusPlus,
    oracle: Oracle<Xoshiro256PlusPlus>,
    episode: u64,
    stream_seed: u64,
}

#[derive(Default)]
struct Collected {
    samples: Vec<Sample>,
    periods: u64,
    episodes: u64,
    successes: u64,
    collisions: u64,
    success_time: f64,
}

impl Collector {
    fn new(spec: &TrainSpec, index: usize, resume_episode: u64) -> Result<Collector, TrainError> {
        let stream_seed = derive(spec.seed, &[label("collector"), index as u64]);
        let sim = Sim::new(spec.sim.clone()).map_err(|e| TrainError::Config(e.to_string()))?;
        let nav = Navigator::new(spec.nav.clone(), &spec.library[0], &spec.sim.laser)
            .map_err(|e| TrainError::Config(e.to_string()))?;
        Ok(Collector {
            sim,
            nav,
            drive: None,
            rng: stream(stream_seed, &[label("choices"), resume_episode]),
            oracle: Oracle::new(spec.hyper.oracle, stream(stream_seed, &[label("oracle"), resume_episode])),
            episode: resume_episode,
            stream_seed,
        })
    }

    fn collect(
        &mut self,
        spec: &TrainSpec,
        policy: &Policy,
        explore: Explore,
        periods: usize,
    ) -> Result<Collected, TrainError> {
        let h = &spec.hyper;
        let mut out = Collected::default();
        let mut x = vec![0.0f32; BEAMS + 1];
        for _ in 0..periods {
            if self.drive.is_none() {
                let seed = derive(self.stream_seed, &[label("episode"), self.episode]);
                let world = &spec.worlds[(seed % spec.worlds.len() as u64) as usize];
                self.drive = Some(Drive::start(world, &mut self.sim, &mut self.nav, seed, "train", false));
            }
            let drive = self.drive.as_mut().expect("started above");
            let obs = drive.observation(&self.nav);
            let compact = h.normalization.observe(&obs, &mut x);
            let action = policy.act(&x, explore, &mut self.rng)?;
            let (theta, stored) = policy.apply(action, &spec.library);
            appl_nav::navigator::Planner::set_params(&mut self.nav, &theta)
                .map_err(|e| TrainError::Config(e.to_string()))?;
            let done = drive.run_period(&mut self.sim, &mut self.nav);
            out.periods += 1;
            let end = drive.observation(&self.nav);
            let moment = Moment {
                episode: self.episode,
                time: end.time,
                velocity: end.velocity.v,
                local_goal_direction: end.local_goal_direction,
            };
            if let Some(e) = self.oracle.feedback(&moment) {
                let level = h.levels.count().map_or(0, |l| h.scale.level_of(e, l) as u16);
                out.samples.push(Sample { obs: compact, action: stored, value: e, level });
            }
            if done {
                let record = self.drive.take().expect("running").finish(&self.sim, &self.nav).record;
                out.episodes += 1;
                if record.success {
                    out.successes += 1;
                    out.success_time += record.time_s;
                }
                out.collisions += record.collided as u64;
                self.oracle.episode_ended();
                self.episode += 1;
            }
        }
        Ok(out)
    }
}

/// The sets quantile bins are fitted over: Default (θ1) and every library set, each once.
pub fn bin_sets(library: &[ParamSet]) -> Vec<ParamSet> {
    let mut sets = vec![ParamSet::default_dwa()];
    for s in library {
        if !sets.iter().any(|t| t.values == s.values) {
            sets.push(s.clone());
        }
    }
    sets
}

/// The oracle's values e = v·cos(g) (noiseless, read as each period ends) that quantile bins
/// are fitted to: each of [`bin_sets`] drives `periods_per_set` parameter periods of training
/// episodes in `worlds` (one episode after another, the world of each drawn from the seed),
/// collected in set order. A function of the seed: each set has its own streams, so the thread
/// count does not matter.
pub fn bin_sample(
    library: &[ParamSet],
    worlds: &[World],
    sim_config: &SimConfig,
    nav_config: &NavConfig,
    periods_per_set: usize,
    seed: u64,
    threads: usize,
) -> Result<Vec<f32>, TrainError> {
    if worlds.is_empty() {
        return Err(TrainError::Config("quantile bins: no training worlds to fit them on".into()));
    }
    let sets = bin_sets(library);
    let drive_set = |k: usize| -> Result<Vec<f32>, TrainError> {
        let stream_seed = derive(seed, &[label("bins"), k as u64]);
        let config = TrainError::Config;
        let mut sim = Sim::new(sim_config.clone()).map_err(|e| config(e.to_string()))?;
        let mut nav =
            Navigator::new(nav_config.clone(), &sets[k], &sim_config.laser).map_err(|e| config(e.to_string()))?;
        let mut values = Vec::with_capacity(periods_per_set);
        let mut episode = 0u64;
        while values.len() < periods_per_set {
            let seed = derive(stream_seed, &[label("episode"), episode]);
            let world = &worlds[(seed % worlds.len() as u64) as usize];
            let mut drive = Drive::start(world, &mut sim, &mut nav, seed, "bins", false);
            appl_nav::navigator::Planner::set_params(&mut nav, &sets[k]).map_err(|e| config(e.to_string()))?;
            loop {
                let done = drive.run_period(&mut sim, &mut nav);
                let end = drive.observation(&nav);
                values.push(Oracle::<Xoshiro256PlusPlus>::value(&Moment {
                    episode,
                    time: end.time,
                    velocity: end.velocity.v,
                    local_goal_direction: end.local_goal_direction,
                }));
                if done || values.len() >= periods_per_set {
                    break;
                }
            }
            episode += 1;
        }
        Ok(values)
    };
    let (n, threads) = (sets.len(), threads.clamp(1, sets.len()));
    let mut per_set: Vec<Option<Result<Vec<f32>, TrainError>>> = (0..n).map(|_| None).collect();
    std::thread::scope(|s| {
        let jobs: Vec<_> = (0..threads)
            .map(|t| {
                let drive_set = &drive_set;
                s.spawn(move || (t..n).step_by(threads).map(|k| (k, drive_set(k))).collect::<Vec<_>>())
            })
            .collect();
        for j in jobs {
            for (k, r) in j.join().expect("bin sample thread") {
                per_set[k] = Some(r);
            }
        }
    });
    let mut values = Vec::with_capacity(n * periods_per_set);
    for r in per_set {
        values.extend(r.expect("every set driven")?);
    }
    Ok(values)
}

/// Why training stopped early.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("training configuration: {0}")]
    Config(String),
    #[error("network: {0}")]
    Network(#[from] candle_core::Error),
}

impl From<String> for TrainError {
    fn from(message: String) -> TrainError {
        TrainError::Config(message)
    }
}

/// Receives each round's statistics (and may save the learner); `Break` stops training.
pub trait Observer {
    fn round(&mut self, stats: &RoundStats, learner: &Learner) -> ControlFlow<()>;
}

impl<F: FnMut(&RoundStats, &Learner) -> ControlFlow<()>> Observer for F {
    fn round(&mut self, stats: &RoundStats, learner: &Learner) -> ControlFlow<()> {
        self(stats, learner)
    }
}

/// Trains `learner` until `spec.budget` feedback signals have been collected, starting from
/// `progress` (zero for a fresh run, a checkpoint's counters to resume).
pub fn train(
    spec: &TrainSpec,
    learner: &mut Learner,
    mut progress: Progress,
    observer: &mut dyn Observer,
) -> Result<Progress, TrainError> {
    let h = &spec.hyper;
    h.validate().map_err(TrainError::Config)?;
    if !h.scale.is_resolved() {
        return Err(TrainError::Config(
            "scale.scheme is quantile but its edges are not fitted yet (Hyper::resolve_bins)".into(),
        ));
    }
    if spec.library.is_empty() {
        return Err(TrainError::Config("the parameter library is empty".into()));
    }
    if spec.worlds.is_empty() {
        return Err(TrainError::Config("no training worlds".into()));
    }
    let threads = spec.threads.max(1);
    let resume_episode = progress.episodes;
    let mut collectors =
        (0..threads).map(|i| Collector::new(spec, i, resume_episode)).collect::<Result<Vec<_>, _>>()?;
    // The dataset holds no more than the signals left to collect.
    let capacity = h.dataset_capacity.min((spec.budget - progress.feedback.min(spec.budget)) as usize);
    let mut dataset = Dataset::new(BEAMS, capacity);
    // Warm-up ends at `warmup_samples` (at least a batch), or once the dataset is full if it
    // can never hold that many: a run or resume with less budget left still learns.
    let warm = h.warmup_samples.max(h.batch_size).min(capacity);
    let mut learn_rng: Xoshiro256PlusPlus = stream(spec.seed, &[label("learner"), progress.rounds]);
    let mut policy = learner.policy()?;
    let (mut pending_updates, mut updates_done, mut fed_since_warm) = (0u64, 0u64, 0u64);
    while progress.feedback < spec.budget {
        let epsilon = h.epsilon(progress.feedback, spec.budget);
        let explore = Explore::Train { epsilon };
        let left = spec.budget - progress.feedback;
        let periods = h.round_periods.min(left.div_ceil(threads as u64) as usize).max(1);
        let (collected, updates) = std::thread::scope(|s| {
            let learner_job = s.spawn(|| -> Result<Vec<UpdateStats>, TrainError> {
                let mut stats = Vec::with_capacity(pending_updates as usize);
                for _ in 0..pending_updates {
                    let batch = dataset.batch(h.batch_size, &h.normalization, &mut learn_rng);
                    stats.push(learner.update(&batch, &mut learn_rng)?);
                }
                Ok(stats)
            });
            let jobs: Vec<_> =
                collectors.iter_mut().map(|c| s.spawn(|| c.collect(spec, &policy, explore, periods))).collect();
            let collected: Vec<_> = jobs.into_iter().map(|j| j.join().expect("collector thread")).collect();
            (collected, learner_job.join().expect("learner thread"))
        });
        let mut updates = updates?;
        let mut stats =
            RoundStats { epsilon, level_counts: vec![0; h.levels.count().unwrap_or(0)], ..Default::default() };
        let (mut fed, mut sum_e, mut ended, mut succ, mut succ_time) = (0u64, 0f64, 0u64, 0u64, 0f64);
        for c in collected {
            let c = c?;
            for s in &c.samples {
                dataset.push(s);
                sum_e += s.value as f64;
                if let Some(n) = stats.level_counts.get_mut(s.level as usize) {
                    *n += 1;
                }
            }
            fed += c.samples.len() as u64;
            progress.periods += c.periods;
            ended += c.episodes;
            succ += c.successes;
            succ_time += c.success_time;
            progress.collisions += c.collisions;
        }
        progress.feedback += fed;
        progress.episodes += ended;
        progress.successes += succ;
        progress.rounds += 1;
        // Updates are due for the samples that arrived once the dataset was past warm-up
        // (a resumed run starts with an empty dataset and warms up again).
        if dataset.len() >= warm {
            fed_since_warm += fed;
        }
        let due = (h.updates_per_sample * fed_since_warm as f64).floor() as u64;
        if progress.feedback >= spec.budget {
            // The last round: no next round will make the updates due for its samples, so
            // make them now, before the observer sees (and may save) the final learner.
            for _ in updates_done + updates.len() as u64..due {
                let batch = dataset.batch(h.batch_size, &h.normalization, &mut learn_rng);
                updates.push(learner.update(&batch, &mut learn_rng)?);
            }
        }
        progress.updates += updates.len() as u64;
        updates_done += updates.len() as u64;
        pending_updates = due.saturating_sub(updates_done);
        let mean = |f: fn(&UpdateStats) -> f32| {
            if updates.is_empty() { f32::NAN } else { updates.iter().map(f).sum::<f32>() / updates.len() as f32 }
        };
        stats.loss = mean(|u| u.loss);
        stats.alpha = mean(|u| u.alpha);
        stats.entropy = mean(|u| u.entropy);
        stats.mean_feedback = if fed > 0 { (sum_e / fed as f64) as f32 } else { f32::NAN };
        stats.episodes_ended = ended;
        stats.success_rate = if ended > 0 { succ as f32 / ended as f32 } else { f32::NAN };
        stats.mean_time_s = if succ > 0 { (succ_time / succ as f64) as f32 } else { f32::NAN };
        stats.dataset_len = dataset.len();
        stats.progress = progress.clone();
        policy = learner.policy()?;
        if observer.round(&stats, learner).is_break() {
            break;
        }
    }
    Ok(progress)
}

/// Offline training on a fixed dataset (e.g. a recorded teaching session): `updates` minibatch
/// steps drawn from a stream of `seed`. Returns the mean statistics of the last tenth.
pub fn fit(
    hyper: &Hyper,
    learner: &mut Learner,
    dataset: &Dataset,
    updates: u64,
    seed: u64,
) -> Result<UpdateStats, TrainError> {
    hyper.validate().map_err(TrainError::Config)?;
    if dataset.is_empty() {
        return Err(TrainError::Config("no samples to learn from".into()));
    }
    let mut rng: Xoshiro256PlusPlus = stream(seed, &[label("offline")]);
    let tail = (updates / 10).max(1);
    let mut sum = UpdateStats::default();
    for i in 0..updates {
        let batch = dataset.batch(hyper.batch_size, &hyper.normalization, &mut rng);
        let s = learner.update(&batch, &mut rng)?;
        if i + tail >= updates {
            sum.loss += s.loss / tail as f32;
            sum.actor_loss += s.actor_loss / tail as f32;
            sum.alpha += s.alpha / tail as f32;
            sum.entropy += s.entropy / tail as f32;
        }
    }
    Ok(sum)
}
