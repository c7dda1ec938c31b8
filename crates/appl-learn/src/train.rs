//! Online APPLE training: the planner drives the BARN training worlds, the policy re-picks θ
//! every second, the oracle answers every second, and F_φ (and π_ψ) learn as the data arrives.
//!
//! Work proceeds in rounds. In a round each of the `threads` collectors drives
//! `round_periods` parameter periods with a frozen copy of the policy from the end of the
//! previous round, while the learner — on its own thread, concurrently — makes the updates due
//! for the data gathered so far. At the end of the round the new samples join the dataset in
//! collector order and the policy is copied again. Nothing depends on timing, so a run is a
//! function of its spec (seed and thread count included).
//!
//! A run can stop at any round boundary and go on exactly as if it never stopped
//! ([`Start::Exact`]): each round hands its observer the samples it added and the
//! [`RoundState`] — counters, generators, and for each collector the θ of every period of the
//! episode it is driving. A resumed collector rebuilds that episode by driving it again from its
//! seed with those θ (an episode is a function of its seed and its θ), rather than storing the
//! simulator and the navigation stack.

use crate::apple::continuous::ContinuousRates;
use crate::apple::head::Head;
use crate::dataset::{Dataset, Sample};
use crate::feedback::{FeedbackScale, FeedbackSource, Levels, Moment, Oracle, OracleConfig};
use crate::observation::{BEAMS, Normalization};
use crate::policy::{Explore, Learner, LearnerState, Method, Policy, UpdateStats};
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
    /// θ of each period of the episode in flight: what a resume drives again to rebuild it.
    in_flight: Vec<ParamSet>,
}

/// A run's state at a round boundary, beside the learner's ([`LearnerState`]) and the dataset's
/// samples: everything the next round depends on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoundState {
    pub progress: Progress,
    pub learn_rng: Xoshiro256PlusPlus,
    /// Updates due but not made yet (the next round's learner makes them).
    pub pending_updates: u64,
    /// Updates made since the dataset began.
    pub updates_done: u64,
    /// Samples that arrived once the dataset was past its warm-up.
    pub fed_since_warm: u64,
    /// Feedback signals collected before the dataset began (0 unless a resume from counters
    /// alone restarted it empty).
    pub dataset_origin: u64,
    pub collectors: Vec<CollectorState>,
}

/// One collector's state at a round boundary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollectorState {
    /// The episode it drives (or starts next, if `in_flight` is empty).
    pub episode: u64,
    pub choices_rng: Xoshiro256PlusPlus,
    pub oracle_rng: Xoshiro256PlusPlus,
    /// The oracle's delay line.
    pub oracle_history: Vec<f32>,
    /// θ of each period of that episode driven so far.
    pub in_flight: Vec<ParamSet>,
}

/// Where a run starts.
pub enum Start<'a> {
    /// Nothing trained yet.
    Fresh,
    /// From a checkpoint's counters alone (checkpoints from before exact resume): collectors
    /// start new episodes with generators derived from the episode count, and the dataset
    /// starts empty.
    Counters(Progress),
    /// Exactly where a checkpoint left off: `state` as a round handed it to its observer, the
    /// learner restored from its [`LearnerState`], and `samples` the dataset's samples in the
    /// order they were pushed (the checkpoint's chunks, read as they are needed).
    Exact { state: RoundState, samples: Samples<'a> },
}

/// Stored samples in the order they were pushed (an error names what was wrong with the store).
pub type Samples<'a> = &'a mut dyn Iterator<Item = Result<Sample, String>>;

/// What a round hands its observer.
pub struct Round<'a> {
    pub stats: &'a RoundStats,
    /// The learner after this round (the model to save).
    pub learner: &'a Learner,
    /// The samples this round added to the dataset, in the order they were pushed.
    pub new_samples: &'a [Sample],
    /// The state the next round starts from.
    pub state: &'a RoundState,
    /// The learner the next round starts from, if it is not `learner`: the last round makes
    /// the updates due for its own samples before the model is saved, which a run going on
    /// past this budget would make during its next round instead.
    pub resume_learner: Option<&'a LearnerState>,
}

impl Round<'_> {
    /// The learner state to resume from.
    pub fn learner_state(&self) -> candle_core::Result<LearnerState> {
        match self.resume_learner {
            Some(s) => Ok(s.clone()),
            None => self.learner.state(),
        }
    }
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
            in_flight: Vec::new(),
        })
    }

    fn state(&self) -> CollectorState {
        let (oracle_rng, oracle_history) = self.oracle.state();
        CollectorState {
            episode: self.episode,
            choices_rng: self.rng.clone(),
            oracle_rng: oracle_rng.clone(),
            oracle_history,
            in_flight: self.in_flight.clone(),
        }
    }

    /// The collector `index` as `state` left it: the episode in flight is driven again from its
    /// seed with the recorded θ (no policy, no oracle, no samples).
    fn restore(spec: &TrainSpec, index: usize, state: &CollectorState) -> Result<Collector, TrainError> {
        let mut c = Collector::new(spec, index, state.episode)?;
        c.rng = state.choices_rng.clone();
        c.oracle = Oracle::restored(spec.hyper.oracle, state.oracle_rng.clone(), state.oracle_history.clone());
        if !state.in_flight.is_empty() {
            let mut drive = c.start_episode(spec);
            for theta in &state.in_flight {
                appl_nav::navigator::Planner::set_params(&mut c.nav, theta)
                    .map_err(|e| TrainError::Config(format!("resume: θ of the episode in flight: {e}")))?;
                if drive.run_period(&mut c.sim, &mut c.nav) {
                    return Err(TrainError::Config(format!(
                        "resume: collector {index}'s episode {} ended before its {} recorded periods (the checkpoint does not match this build)",
                        state.episode,
                        state.in_flight.len()
                    )));
                }
            }
            c.drive = Some(drive);
            c.in_flight = state.in_flight.clone();
        }
        Ok(c)
    }

    fn start_episode(&mut self, spec: &TrainSpec) -> Drive {
        let seed = derive(self.stream_seed, &[label("episode"), self.episode]);
        let world = &spec.worlds[(seed % spec.worlds.len() as u64) as usize];
        Drive::start(world, &mut self.sim, &mut self.nav, seed, "train", false)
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
                self.drive = Some(self.start_episode(spec));
            }
            let drive = self.drive.as_mut().expect("started above");
            let obs = drive.observation(&self.nav);
            let compact = h.normalization.observe(&obs, &mut x);
            let action = policy.act(&x, explore, &mut self.rng)?;
            let (theta, stored) = policy.apply(action, &spec.library);
            appl_nav::navigator::Planner::set_params(&mut self.nav, &theta)
                .map_err(|e| TrainError::Config(e.to_string()))?;
            let done = drive.run_period(&mut self.sim, &mut self.nav);
            self.in_flight.push(theta);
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
                self.in_flight.clear();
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

/// Receives each round (and may save the learner and what a resume needs); `Break` stops
/// training.
pub trait Observer {
    fn round(&mut self, round: &Round<'_>) -> ControlFlow<()>;
}

/// A closure that reads only the statistics and the learner.
impl<F: FnMut(&RoundStats, &Learner) -> ControlFlow<()>> Observer for F {
    fn round(&mut self, round: &Round<'_>) -> ControlFlow<()> {
        self(round.stats, round.learner)
    }
}

/// An observer that reads the whole [`Round`].
pub struct EveryRound<F>(pub F);

impl<F: FnMut(&Round<'_>) -> ControlFlow<()>> Observer for EveryRound<F> {
    fn round(&mut self, round: &Round<'_>) -> ControlFlow<()> {
        (self.0)(round)
    }
}

/// Trains `learner` until `spec.budget` feedback signals have been collected, from `start`.
/// Returns the final counters.
pub fn train(
    spec: &TrainSpec,
    learner: &mut Learner,
    start: Start<'_>,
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
    let (mut state, mut collectors, samples) = match start {
        Start::Fresh => start_from_counters(spec, Progress::default())?,
        Start::Counters(progress) => start_from_counters(spec, progress)?,
        Start::Exact { state, samples } => {
            let collectors = restore_collectors(&state.collectors, threads, |i, c| Collector::restore(spec, i, c))?;
            (state, collectors, Some(samples))
        }
    };
    // The dataset holds no more than the signals its run collects.
    let capacity = h.dataset_capacity.min((spec.budget.saturating_sub(state.dataset_origin)) as usize);
    let mut dataset = Dataset::new(BEAMS, capacity);
    if let Some(samples) = samples {
        let expected = state.progress.feedback - state.dataset_origin;
        let mut pushed = 0u64;
        for s in samples {
            let s = s.map_err(|e| TrainError::Config(format!("resume: the dataset: {e}")))?;
            if s.obs.ranges_mm.len() != BEAMS {
                return Err(TrainError::Config(format!(
                    "resume: the dataset holds scans of {} beams, expected {BEAMS}",
                    s.obs.ranges_mm.len()
                )));
            }
            dataset.push(&s);
            pushed += 1;
        }
        if pushed != expected {
            return Err(TrainError::Config(format!(
                "resume: the dataset holds {pushed} samples, the counters {expected}"
            )));
        }
    }
    // Warm-up ends at `warmup_samples` (at least a batch), or once the dataset is full if it
    // can never hold that many: a run or resume with less budget left still learns.
    let warm = h.warmup_samples.max(h.batch_size).min(capacity);
    let mut policy = learner.policy()?;
    let mut result = state.progress.clone();
    while state.progress.feedback < spec.budget {
        let progress = &mut state.progress;
        let epsilon = h.epsilon(progress.feedback, spec.budget);
        let explore = Explore::Train { epsilon };
        let left = spec.budget - progress.feedback;
        let periods = h.round_periods.min(left.div_ceil(threads as u64) as usize).max(1);
        let (pending_updates, learn_rng) = (state.pending_updates, &mut state.learn_rng);
        let (collected, updates) = std::thread::scope(|s| {
            let learner_job = s.spawn(|| -> Result<Vec<UpdateStats>, TrainError> {
                let mut stats = Vec::with_capacity(pending_updates as usize);
                for _ in 0..pending_updates {
                    let batch = dataset.batch(h.batch_size, &h.normalization, learn_rng);
                    stats.push(learner.update(&batch, learn_rng)?);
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
        let (mut sum_e, mut ended, mut succ, mut succ_time) = (0f64, 0u64, 0u64, 0f64);
        let mut new_samples = Vec::new();
        for c in collected {
            let c = c?;
            for s in &c.samples {
                dataset.push(s);
                sum_e += s.value as f64;
                if let Some(n) = stats.level_counts.get_mut(s.level as usize) {
                    *n += 1;
                }
            }
            new_samples.extend(c.samples);
            progress.periods += c.periods;
            ended += c.episodes;
            succ += c.successes;
            succ_time += c.success_time;
            progress.collisions += c.collisions;
        }
        let fed = new_samples.len() as u64;
        progress.feedback += fed;
        progress.episodes += ended;
        progress.successes += succ;
        progress.rounds += 1;
        // Updates are due for the samples that arrived once the dataset was past warm-up
        // (a resume from counters alone starts with an empty dataset and warms up again).
        if dataset.len() >= warm {
            state.fed_since_warm += fed;
        }
        let due = (h.updates_per_sample * state.fed_since_warm as f64).floor() as u64;
        state.updates_done += updates.len() as u64;
        progress.updates += updates.len() as u64;
        state.pending_updates = due.saturating_sub(state.updates_done);
        let mut model_progress = state.progress.clone();
        let mut resume_learner = None;
        if model_progress.feedback >= spec.budget && state.pending_updates > 0 {
            // The last round: no next round will make the updates due for its samples, so
            // make them now, before the observer sees (and may save) the final learner. The
            // state keeps the learner, generator and counters from before them: a run going on
            // past this budget makes them in its next round, as one that never stopped would.
            resume_learner = Some(learner.state()?);
            let mut rng = state.learn_rng.clone();
            for _ in 0..state.pending_updates {
                let batch = dataset.batch(h.batch_size, &h.normalization, &mut rng);
                updates.push(learner.update(&batch, &mut rng)?);
            }
            model_progress.updates += state.pending_updates;
        }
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
        stats.progress = model_progress.clone();
        state.collectors = collectors.iter().map(Collector::state).collect();
        policy = learner.policy()?;
        result = model_progress;
        let round = Round {
            stats: &stats,
            learner,
            new_samples: &new_samples,
            state: &state,
            resume_learner: resume_learner.as_ref(),
        };
        if observer.round(&round).is_break() {
            break;
        }
    }
    Ok(result)
}

/// Collectors as a checkpoint left them, one per thread (APPLE's and APPLR's alike).
pub(crate) fn restore_collectors<S, C>(
    states: &[S],
    threads: usize,
    restore: impl Fn(usize, &S) -> Result<C, TrainError>,
) -> Result<Vec<C>, TrainError> {
    if states.len() != threads {
        return Err(TrainError::Config(format!(
            "resume: the checkpoint has {} collectors, this run {threads} threads (the weights depend on the thread count)",
            states.len()
        )));
    }
    states.iter().enumerate().map(|(i, c)| restore(i, c)).collect()
}

/// A run's start from counters alone: collectors on new episodes, generators derived from the
/// counters, an empty dataset.
fn start_from_counters<'a>(
    spec: &TrainSpec,
    progress: Progress,
) -> Result<(RoundState, Vec<Collector>, Option<Samples<'a>>), TrainError> {
    let collectors =
        (0..spec.threads.max(1)).map(|i| Collector::new(spec, i, progress.episodes)).collect::<Result<Vec<_>, _>>()?;
    let state = RoundState {
        learn_rng: stream(spec.seed, &[label("learner"), progress.rounds]),
        pending_updates: 0,
        updates_done: 0,
        fed_since_warm: 0,
        dataset_origin: progress.feedback,
        collectors: collectors.iter().map(Collector::state).collect(),
        progress,
    };
    Ok((state, collectors, None))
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
