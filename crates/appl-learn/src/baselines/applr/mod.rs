//! APPLR (Xu, Liu, Xiao, Wang, Stone, "APPLR: Adaptive Planner Parameter Learning from
//! Reinforcement", ICRA 2021): reinforcement learning in parameter space. The agent's action is
//! θ itself (the paper's box), held for one RL step = 1 s of driving, and it learns by trial and
//! error with TD3 ([`self::td3`]) from
//!
//!   r_t = progress_reward · Δy  (+ success_reward when the goal is reached)
//!                               (+ failure_reward when the time limit runs out or the robot collides)
//!
//! Observation: the 720 ranges clipped at 2 m and mapped to (r − 1)/2, plus g/π.
//!
//! Collisions: in the 2022 code's Gazebo runs a collision does not end the episode; under the
//! BARN protocol (and in our simulator) the first contact ends the run as a failure, so it
//! is scored like the time limit — with no penalty, crashing would be a cheap way out of the
//! time-limit penalty.
//!
//! Training runs in rounds like APPLE's ([`crate::train`]): collectors drive with a frozen actor
//! while the learner, concurrently, makes the updates due; transitions merge in collector order,
//! so a run is a function of (spec, seed, thread count).

pub mod td3;

use self::td3::{NStep, Replay, Td3, Td3Actor, Td3Config, Td3Stats};
use crate::policy::{box_from_theta, theta_from_box};
use crate::train::{Progress, TrainError};
use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Drive, NavObservation, Navigator, Planner};
use appl_nav::params::{DIM, ParamSet};
use appl_sim::{Sim, SimConfig, Status};
use appl_world::World;
use appl_world::seed::{derive, label, stream};
use rand::Rng;
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
use std::sync::Arc;

/// The observation width: 720 beams and g.
pub const APPLR_OBS_DIM: usize = 721;

/// Every setting of an APPLR run, saved beside the model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApplrHyper {
    pub td3: Td3Config,
    /// Ranges are clipped here (m) and mapped to (r − clip/2)/clip.
    pub range_clip_m: f32,
    pub progress_reward: f64,
    pub success_reward: f64,
    pub failure_reward: f64,
    /// Gaussian exploration noise (std, box coordinates), linear from start to end over the budget.
    pub exploration_start: f64,
    pub exploration_end: f64,
    /// Uniformly random actions for this many first steps, and no updates before.
    pub warmup_steps: u64,
    /// Updates per environment step (fractions accumulate).
    pub updates_per_step: f64,
    pub buffer_capacity: usize,
    /// Steps each collector drives per round.
    pub round_steps: usize,
}

impl Default for ApplrHyper {
    fn default() -> Self {
        ApplrHyper {
            td3: Td3Config::default(),
            range_clip_m: 2.0,
            progress_reward: 1.0,
            success_reward: 20.0,
            failure_reward: -100.0,
            exploration_start: 0.2,
            exploration_end: 0.05,
            warmup_steps: 2048,
            updates_per_step: 1.0,
            buffer_capacity: 200_000,
            round_steps: 50,
        }
    }
}

impl ApplrHyper {
    pub fn validate(&self) -> Result<(), String> {
        self.td3.validate()?;
        if !(self.range_clip_m.is_finite() && self.range_clip_m > 0.0 && self.range_clip_m <= 65.0) {
            return Err(format!("range_clip_m is {}, expected a number in (0, 65] m", self.range_clip_m));
        }
        for (name, v) in [
            ("progress_reward", self.progress_reward),
            ("success_reward", self.success_reward),
            ("failure_reward", self.failure_reward),
        ] {
            if !v.is_finite() {
                return Err(format!("{name} is {v}, expected a finite number"));
            }
        }
        for (name, v) in [("exploration_start", self.exploration_start), ("exploration_end", self.exploration_end)] {
            if !(v.is_finite() && (0.0..=2.0).contains(&v)) {
                return Err(format!("{name} is {v}, expected a number in [0, 2]"));
            }
        }
        if !(self.updates_per_step.is_finite() && (0.0..=64.0).contains(&self.updates_per_step)) {
            return Err(format!("updates_per_step is {}, expected a number in [0, 64]", self.updates_per_step));
        }
        if self.buffer_capacity == 0 || self.round_steps == 0 {
            return Err("buffer_capacity and round_steps must be at least 1".into());
        }
        Ok(())
    }

    /// σ after `steps` of `budget`.
    pub fn exploration(&self, steps: u64, budget: u64) -> f64 {
        let f = (steps as f64 / budget.max(1) as f64).min(1.0);
        self.exploration_start + (self.exploration_end - self.exploration_start) * f
    }

    pub fn agent(&self, seed: u64) -> candle_core::Result<Td3> {
        let mut rng: Xoshiro256PlusPlus = stream(seed, &[label("init")]);
        Td3::new(self.td3.clone(), APPLR_OBS_DIM, DIM, &mut rng)
    }

    /// The agent's inputs for a planner observation.
    pub fn features(&self, obs: &NavObservation, out: &mut [f32]) {
        let c = self.range_clip_m;
        for (o, &r) in out.iter_mut().zip(obs.ranges) {
            let r = if r.is_finite() { r.clamp(0.0, c) } else { c };
            *o = (r - c / 2.0) / c;
        }
        let g = if obs.local_goal_direction.is_finite() { obs.local_goal_direction } else { 0.0 };
        out[obs.ranges.len()] = (g / std::f64::consts::PI) as f32;
    }

    /// The reward of a step that moved the robot from `y0` to `y1` and ended in `status`.
    pub fn reward(&self, y0: f64, y1: f64, status: Status) -> f64 {
        self.progress_reward * (y1 - y0)
            + match status {
                Status::Success => self.success_reward,
                Status::Timeout | Status::Collision => self.failure_reward,
                Status::Running => 0.0,
            }
    }
}

/// APPLR deployed: the actor's θ for an observation.
#[derive(Clone)]
pub struct ApplrPolicy {
    pub actor: Td3Actor,
    pub hyper: ApplrHyper,
}

impl ApplrPolicy {
    /// Box coordinates of π(s).
    pub fn act(&self, obs: &NavObservation) -> candle_core::Result<[f32; DIM]> {
        let mut x = vec![0.0f32; APPLR_OBS_DIM];
        self.hyper.features(obs, &mut x);
        let a = self.actor.act(&x)?;
        Ok(std::array::from_fn(|i| a[i]))
    }
}

/// What everything an APPLR run depends on.
#[derive(Clone)]
pub struct ApplrSpec {
    pub hyper: ApplrHyper,
    pub worlds: Arc<Vec<World>>,
    pub sim: SimConfig,
    pub nav: NavConfig,
    /// The θ the robot starts each episode with (θ1) before the first choice.
    pub initial: ParamSet,
    /// Environment steps to take in total.
    pub budget: u64,
    pub seed: u64,
    pub threads: usize,
}

/// One row of the learning curve.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ApplrRound {
    pub progress: Progress,
    pub exploration: f64,
    /// Mean reward per step this round.
    pub mean_reward: f32,
    /// Means over this round's updates (NaN if none).
    pub critic_loss: f32,
    pub actor_loss: f32,
    pub q_mean: f32,
    pub episodes_ended: u64,
    pub success_rate: f32,
    /// Mean undiscounted return of the episodes that ended this round.
    pub mean_return: f32,
    pub buffer_len: usize,
}

struct Collector {
    sim: Sim,
    nav: Navigator,
    drive: Option<Drive>,
    nstep: NStep,
    rng: Xoshiro256PlusPlus,
    episode: u64,
    episode_return: f64,
    stream_seed: u64,
    x: Vec<f32>,
    /// The box action of each step of the episode in flight: what a resume drives again.
    in_flight: Vec<[f32; DIM]>,
}

/// An APPLR run's state at a round boundary, beside the agent's and the replay buffer's
/// transitions: everything the next round depends on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApplrState {
    pub progress: Progress,
    pub learn_rng: Xoshiro256PlusPlus,
    pub pending_updates: u64,
    pub updates_done: u64,
    pub steps_since_warm: u64,
    /// Whether the run began fresh, so its first `warmup_steps` act at random (a resume from
    /// counters alone does not warm up again).
    pub random_warmup: bool,
    pub collectors: Vec<ApplrCollectorState>,
}

/// One APPLR collector's state at a round boundary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApplrCollectorState {
    pub episode: u64,
    pub rng: Xoshiro256PlusPlus,
    /// The box action of each step of that episode driven so far.
    pub in_flight: Vec<[f32; DIM]>,
}

/// Where an APPLR run starts.
pub enum ApplrStart<'a> {
    Fresh,
    /// From a checkpoint's counters alone: new episodes, an empty replay buffer, no random
    /// warm-up.
    Counters(Progress),
    /// Exactly where a checkpoint left off (the agent restored from its state, `transitions` the
    /// replay buffer's in the order they were pushed).
    Exact {
        state: ApplrState,
        transitions: &'a mut dyn Iterator<Item = Result<self::td3::Transition, String>>,
    },
}

/// What an APPLR round hands its observer.
pub struct ApplrView<'a> {
    pub round: &'a ApplrRound,
    pub agent: &'a Td3,
    /// The transitions this round added to the replay buffer, in order.
    pub new_transitions: &'a [self::td3::Transition],
    pub state: &'a ApplrState,
}

#[derive(Default)]
struct Collected {
    transitions: Vec<self::td3::Transition>,
    steps: u64,
    reward: f64,
    episodes: u64,
    successes: u64,
    collisions: u64,
    returns: f64,
}

impl Collector {
    fn new(spec: &ApplrSpec, index: usize, resume_episode: u64) -> Result<Collector, TrainError> {
        let stream_seed = derive(spec.seed, &[label("applr-collector"), index as u64]);
        let sim = Sim::new(spec.sim.clone()).map_err(|e| TrainError::Config(e.to_string()))?;
        let nav = Navigator::new(spec.nav.clone(), &spec.initial, &spec.sim.laser)
            .map_err(|e| TrainError::Config(e.to_string()))?;
        Ok(Collector {
            sim,
            nav,
            drive: None,
            nstep: NStep::new(spec.hyper.td3.n_step, spec.hyper.td3.gamma),
            rng: stream(stream_seed, &[label("actions"), resume_episode]),
            episode: resume_episode,
            episode_return: 0.0,
            stream_seed,
            x: vec![0.0; APPLR_OBS_DIM],
            in_flight: Vec::new(),
        })
    }

    fn state(&self) -> ApplrCollectorState {
        ApplrCollectorState { episode: self.episode, rng: self.rng.clone(), in_flight: self.in_flight.clone() }
    }

    /// The collector `index` as `state` left it: the episode in flight is driven again from its
    /// seed with the recorded actions, rebuilding the n-step window and the return (the
    /// transitions it completes are already in the replay buffer).
    fn restore(spec: &ApplrSpec, index: usize, state: &ApplrCollectorState) -> Result<Collector, TrainError> {
        let mut c = Collector::new(spec, index, state.episode)?;
        c.rng = state.rng.clone();
        if !state.in_flight.is_empty() {
            c.start_episode(spec)?;
            for a in &state.in_flight {
                if c.step(spec, *a)?.2 {
                    return Err(TrainError::Config(format!(
                        "resume: APPLR collector {index}'s episode {} ended before its {} recorded steps (the checkpoint does not match this build)",
                        state.episode,
                        state.in_flight.len()
                    )));
                }
            }
        }
        Ok(c)
    }

    fn start_episode(&mut self, spec: &ApplrSpec) -> Result<(), TrainError> {
        let seed = derive(self.stream_seed, &[label("episode"), self.episode]);
        let world = &spec.worlds[(seed % spec.worlds.len() as u64) as usize];
        self.nav.set_params(&spec.initial).map_err(|e| TrainError::Config(e.to_string()))?;
        self.drive = Some(Drive::start(world, &mut self.sim, &mut self.nav, seed, "applr", false));
        self.nstep.clear();
        self.episode_return = 0.0;
        self.in_flight.clear();
        Ok(())
    }

    /// One step with box action `a`: the transitions it completes, its reward, and whether the
    /// episode ended.
    fn step(&mut self, spec: &ApplrSpec, a: [f32; DIM]) -> Result<(Vec<self::td3::Transition>, f64, bool), TrainError> {
        let h = &spec.hyper;
        let drive = self.drive.as_mut().expect("an episode in flight");
        // The observation the action was chosen from (the collector computed the same).
        h.features(&drive.observation(&self.nav), &mut self.x);
        let obs = self.x.clone();
        let theta = theta_from_box(&a, "applr");
        self.nav.set_params(&theta).map_err(|e| TrainError::Config(e.to_string()))?;
        let applied = box_from_theta(&theta);
        let y0 = self.sim.pose().y;
        let done = drive.run_period(&mut self.sim, &mut self.nav);
        let r = h.reward(y0, self.sim.pose().y, self.sim.status());
        h.features(&drive.observation(&self.nav), &mut self.x);
        let transitions = self.nstep.push(obs, applied.to_vec(), r, &self.x, done);
        self.episode_return += r;
        self.in_flight.push(a);
        Ok((transitions, r, done))
    }

    fn collect(
        &mut self,
        spec: &ApplrSpec,
        actor: &Td3Actor,
        sigma: f64,
        random: bool,
        steps: usize,
    ) -> Result<Collected, TrainError> {
        let h = &spec.hyper;
        let mut out = Collected::default();
        for _ in 0..steps {
            if self.drive.is_none() {
                self.start_episode(spec)?;
            }
            let drive = self.drive.as_ref().expect("started above");
            h.features(&drive.observation(&self.nav), &mut self.x);
            let a: [f32; DIM] = if random {
                std::array::from_fn(|_| self.rng.random_range(-1.0..=1.0f32))
            } else {
                let mean = actor.act(&self.x)?;
                std::array::from_fn(|i| {
                    let e: f64 = self.rng.sample(StandardNormal);
                    (mean[i] as f64 + sigma * e).clamp(-1.0, 1.0) as f32
                })
            };
            let (transitions, r, done) = self.step(spec, a)?;
            out.transitions.extend(transitions);
            out.steps += 1;
            out.reward += r;
            if done {
                let record = self.drive.take().expect("running").finish(&self.sim, &self.nav).record;
                out.episodes += 1;
                out.successes += record.success as u64;
                out.collisions += record.collided as u64;
                out.returns += self.episode_return;
                self.episode += 1;
                self.in_flight.clear();
            }
        }
        Ok(out)
    }
}

/// Trains `agent` until `spec.budget` environment steps have been taken, from `start`. In
/// [`Progress`], `feedback` counts environment steps (each one reward).
pub fn train_applr(
    spec: &ApplrSpec,
    agent: &mut Td3,
    start: ApplrStart<'_>,
    observer: &mut dyn FnMut(&ApplrView<'_>) -> ControlFlow<()>,
) -> Result<Progress, TrainError> {
    let h = &spec.hyper;
    h.validate().map_err(TrainError::Config)?;
    if spec.worlds.is_empty() {
        return Err(TrainError::Config("no training worlds".into()));
    }
    let threads = spec.threads.max(1);
    let from_counters = |progress: Progress, random_warmup: bool| -> Result<_, TrainError> {
        let collectors =
            (0..threads).map(|i| Collector::new(spec, i, progress.episodes)).collect::<Result<Vec<_>, _>>()?;
        let state = ApplrState {
            learn_rng: stream(spec.seed, &[label("applr-learner"), progress.rounds]),
            pending_updates: 0,
            updates_done: 0,
            steps_since_warm: 0,
            random_warmup,
            collectors: collectors.iter().map(Collector::state).collect(),
            progress,
        };
        Ok((state, collectors, None))
    };
    let (mut state, mut collectors, transitions) = match start {
        ApplrStart::Fresh => from_counters(Progress::default(), true)?,
        // A resumed run does not warm up with random actions again; it only refills the buffer.
        ApplrStart::Counters(p) => from_counters(p, false)?,
        ApplrStart::Exact { state, transitions } => {
            let collectors =
                crate::train::restore_collectors(&state.collectors, threads, |i, c| Collector::restore(spec, i, c))?;
            (state, collectors, Some(transitions))
        }
    };
    let mut replay = Replay::new(APPLR_OBS_DIM, DIM, h.buffer_capacity);
    if let Some(transitions) = transitions {
        for t in transitions {
            let t = t.map_err(|e| TrainError::Config(format!("resume: the replay buffer: {e}")))?;
            replay.push(&t).map_err(|m| TrainError::Config(format!("resume: the replay buffer: {m}")))?;
        }
    }
    let mut actor = agent.actor()?;
    let warm = h.warmup_steps.max(h.td3.batch_size as u64);
    while state.progress.feedback < spec.budget {
        let progress = &mut state.progress;
        let sigma = h.exploration(progress.feedback, spec.budget);
        let random = state.random_warmup && progress.feedback < h.warmup_steps;
        let left = spec.budget - progress.feedback;
        let steps = h.round_steps.min(left.div_ceil(threads as u64) as usize).max(1);
        let (pending, learn_rng) = (state.pending_updates, &mut state.learn_rng);
        let (collected, updates) = std::thread::scope(|s| {
            let learner = s.spawn(|| -> Result<Vec<Td3Stats>, TrainError> {
                let mut stats = Vec::with_capacity(pending as usize);
                for _ in 0..pending {
                    let b = replay.batch(h.td3.batch_size, learn_rng);
                    stats.push(agent.update(&b, learn_rng)?);
                }
                Ok(stats)
            });
            let jobs: Vec<_> =
                collectors.iter_mut().map(|c| s.spawn(|| c.collect(spec, &actor, sigma, random, steps))).collect();
            let collected: Vec<_> = jobs.into_iter().map(|j| j.join().expect("collector thread")).collect();
            (collected, learner.join().expect("learner thread"))
        });
        let updates = updates?;
        let mut round = ApplrRound { exploration: if random { f64::NAN } else { sigma }, ..Default::default() };
        let (mut n, mut reward, mut ended, mut succ, mut returns) = (0u64, 0f64, 0u64, 0u64, 0f64);
        let mut new_transitions = Vec::new();
        for c in collected {
            let c = c?;
            for t in &c.transitions {
                replay.push(t).map_err(|m| TrainError::Config(format!("replay buffer: {m}")))?;
            }
            new_transitions.extend(c.transitions);
            n += c.steps;
            reward += c.reward;
            ended += c.episodes;
            succ += c.successes;
            returns += c.returns;
            progress.collisions += c.collisions;
        }
        progress.feedback += n;
        progress.periods += n;
        progress.episodes += ended;
        progress.successes += succ;
        progress.updates += updates.len() as u64;
        progress.rounds += 1;
        if replay.len() as u64 >= warm.min(h.buffer_capacity as u64) {
            state.steps_since_warm += n;
        }
        state.updates_done += updates.len() as u64;
        state.pending_updates =
            ((h.updates_per_step * state.steps_since_warm as f64).floor() as u64).saturating_sub(state.updates_done);
        let mean = |f: fn(&Td3Stats) -> f32| {
            let v: Vec<f32> = updates.iter().map(f).filter(|v| v.is_finite()).collect();
            if v.is_empty() { f32::NAN } else { v.iter().sum::<f32>() / v.len() as f32 }
        };
        round.critic_loss = mean(|u| u.critic_loss);
        round.actor_loss = mean(|u| u.actor_loss);
        round.q_mean = mean(|u| u.q_mean);
        round.mean_reward = if n > 0 { (reward / n as f64) as f32 } else { f32::NAN };
        round.episodes_ended = ended;
        round.success_rate = if ended > 0 { succ as f32 / ended as f32 } else { f32::NAN };
        round.mean_return = if ended > 0 { (returns / ended as f64) as f32 } else { f32::NAN };
        round.buffer_len = replay.len();
        round.progress = state.progress.clone();
        state.collectors = collectors.iter().map(Collector::state).collect();
        actor = agent.actor()?;
        let view = ApplrView { round: &round, agent, new_transitions: &new_transitions, state: &state };
        if observer(&view).is_break() {
            break;
        }
    }
    Ok(state.progress)
}
