//! The Rust core of `appl/BarnParams-v0`: one episode of the navigation stack per Gymnasium
//! episode, one step = one 1 s parameter period ([`appl_episodes::Episode`]), and the vector
//! form that steps N of them on threads. No Python here: the bindings (`python.rs`) only convert.
//!
//! Episodes are numbered like `appl run`'s jobs: episode k of a sub-environment with offset i in
//! a vector of N drives job j = i + N·k, which is world j mod W, run `first_run` + j div W (W
//! worlds in the spec), with the seed `appl run --seed S` gives that (world, run). So one
//! environment over one world replays runs 0, 1, 2, … of `appl run --world W --seed S --runs …`.

use crate::error::FieldError;
use appl_episodes::{Episode, run_seed, status_name};
use appl_learn::baselines::applr::ApplrHyper;
use appl_learn::feedback::{FeedbackScale, FeedbackSource, Levels, Moment, Oracle, OracleConfig};
use appl_learn::observation::{BEAMS, Normalization, OBS_DIM};
use appl_learn::policy::theta_from_box;
use appl_nav::move_base::{NavConfig, Tier};
use appl_nav::params::{DIM, PARAMS, ParamSet};
use appl_sim::{Physics, SimConfig, Status};
use appl_world::World;
use appl_world::seed::{label, stream};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::sync::Arc;

/// How actions become θ.
#[derive(Clone, Debug, PartialEq)]
pub enum ActionKind {
    /// Box(8) in [−1, 1]: the paper's box in normalised coordinates (as continuous APPLE and
    /// APPLR act), integers rounded.
    Box,
    /// Box(8) in the parameters' own units over the paper's ranges.
    Theta,
    /// Discrete(K): an index into the library.
    Library,
}

/// What an action is, before it is checked.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    Vector(Vec<f64>),
    Index(i64),
}

/// What the reward is.
#[derive(Clone, Debug, PartialEq)]
pub enum RewardKind {
    /// APPLR's: progress · Δy (+ success) (+ failure on collision or the time limit).
    Applr(ApplrHyper),
    /// The simulated oracle's feedback e = v·cos(g) at the end of the period, with its
    /// imperfections; with L levels the reward is the level's value (its bin centre), m/s.
    Oracle { levels: Levels, scale: FeedbackScale, oracle: OracleConfig },
}

/// Everything an environment is a function of, besides the seeds and the actions.
#[derive(Clone, Debug)]
pub struct EnvConfig {
    pub world_spec: String,
    pub worlds: Arc<Vec<World>>,
    pub sim: SimConfig,
    pub nav: NavConfig,
    pub action: ActionKind,
    /// The library (Discrete(K)); its first set is the θ before the first step in every mode.
    pub library: Vec<ParamSet>,
    pub reward: RewardKind,
    pub normalization: Normalization,
    /// The run of the first episode of world 0 (`appl run --first-run`).
    pub first_run: u64,
    /// The `method` of the episodes' run lines.
    pub method: String,
}

/// The keyword arguments of the environment, as text and numbers (the bindings fill this in).
#[derive(Clone, Debug)]
pub struct EnvArgs {
    pub world: String,
    pub action: String,
    pub library: Option<Vec<String>>,
    pub reward: String,
    pub progress_reward: f64,
    pub success_reward: f64,
    pub failure_reward: f64,
    pub levels: String,
    pub noise_std: f64,
    pub delay_periods: i64,
    pub miss_rate: f64,
    pub tier: String,
    pub physics: String,
    pub noise: bool,
    /// A TOML file, or a JSON object (the Python dict), of `NavConfig` fields.
    pub nav_config: Option<String>,
    pub first_run: i64,
    pub range_clip_m: f64,
    pub method: String,
}

impl Default for EnvArgs {
    fn default() -> Self {
        let h = ApplrHyper::default();
        EnvArgs {
            world: "barn:train".into(),
            action: "box".into(),
            library: None,
            reward: "applr".into(),
            progress_reward: h.progress_reward,
            success_reward: h.success_reward,
            failure_reward: h.failure_reward,
            levels: "inf".into(),
            noise_std: 0.0,
            delay_periods: 0,
            miss_rate: 0.0,
            tier: "faithful".into(),
            physics: "jackal".into(),
            noise: true,
            nav_config: None,
            first_run: 0,
            range_clip_m: 5.0,
            method: "gym".into(),
        }
    }
}

/// `world=` parsed and loaded.
pub fn load_worlds(field: &str, spec: &str) -> Result<Vec<World>, FieldError> {
    let parsed: appl_world::spec::WorldSpec = spec.parse().map_err(|e| FieldError::new(field, format!("{e}")))?;
    let worlds = parsed.load().map_err(|e| FieldError::new(field, e.to_string()))?;
    if worlds.is_empty() {
        return Err(FieldError::new(field, format!("`{spec}` names no world")));
    }
    Ok(worlds)
}

/// `physics=` and `noise=`.
pub fn sim_config(physics: &str, noise: bool) -> Result<SimConfig, FieldError> {
    let p = match physics {
        "jackal" => Physics::Jackal,
        "ideal" => Physics::Ideal,
        other => return Err(FieldError::new("physics", format!("`{other}`: expected `jackal` or `ideal`"))),
    };
    let cfg = SimConfig::with_physics(p);
    Ok(if noise { cfg } else { cfg.without_noise() })
}

/// `nav_config=` (a TOML file or a JSON object of `NavConfig` fields) and `tier=`.
pub fn nav_config(nav: Option<&str>, tier: Option<&str>) -> Result<NavConfig, FieldError> {
    let mut cfg = match nav {
        None => NavConfig::default(),
        Some(text) if text.trim_start().starts_with('{') => {
            serde_json::from_str(text).map_err(|e| FieldError::new("nav_config", e.to_string()))?
        }
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| FieldError::new("nav_config", format!("cannot read {path}: {e}")))?;
            toml::from_str(&text).map_err(|e| FieldError::new("nav_config", format!("{path}: {e}")))?
        }
    };
    match tier {
        None => {}
        Some("faithful") => cfg.tier = Tier::Faithful,
        Some("fast") => cfg.tier = Tier::Fast,
        Some(other) => return Err(FieldError::new("tier", format!("`{other}`: expected `faithful` or `fast`"))),
    }
    Ok(cfg)
}

/// `library=`: parameter sets by name, `key=value,…` or file; default θ1…θ7.
pub fn library(sets: Option<&[String]>) -> Result<Vec<ParamSet>, FieldError> {
    match sets {
        None => Ok(ParamSet::library_all()),
        Some([]) => Err(FieldError::new("library", "is empty: give at least one parameter set")),
        Some(sets) => sets
            .iter()
            .enumerate()
            .map(|(i, s)| ParamSet::parse(s).map_err(|e| FieldError::new(&format!("library[{i}]"), e.to_string())))
            .collect(),
    }
}

/// `levels=`: a whole number 2..=255 or `inf`.
pub fn levels(text: &str) -> Result<Levels, FieldError> {
    text.parse::<Levels>().map_err(|e| FieldError::new("levels", e))
}

impl EnvConfig {
    pub fn new(a: &EnvArgs) -> Result<EnvConfig, FieldError> {
        let worlds = load_worlds("world", &a.world)?;
        let action = match a.action.as_str() {
            "box" => ActionKind::Box,
            "theta" => ActionKind::Theta,
            "library" => ActionKind::Library,
            other => {
                return Err(FieldError::new("action", format!("`{other}`: expected `box`, `theta` or `library`")));
            }
        };
        let library = library(a.library.as_deref())?;
        let reward = match a.reward.as_str() {
            "applr" => {
                let h = ApplrHyper {
                    progress_reward: a.progress_reward,
                    success_reward: a.success_reward,
                    failure_reward: a.failure_reward,
                    ..ApplrHyper::default()
                };
                for (field, v) in [
                    ("progress_reward", a.progress_reward),
                    ("success_reward", a.success_reward),
                    ("failure_reward", a.failure_reward),
                ] {
                    if !v.is_finite() {
                        return Err(FieldError::new(field, format!("is {v}, expected a finite number")));
                    }
                }
                RewardKind::Applr(h)
            }
            "oracle" => {
                let levels = levels(&a.levels)?;
                if !(a.noise_std.is_finite() && a.noise_std >= 0.0) {
                    return Err(FieldError::new(
                        "noise_std",
                        format!("is {}, expected a finite number ≥ 0", a.noise_std),
                    ));
                }
                if !(0.0..=1.0).contains(&a.miss_rate) {
                    return Err(FieldError::new(
                        "miss_rate",
                        format!("is {}, expected a probability in [0, 1]", a.miss_rate),
                    ));
                }
                if !(0..=10).contains(&a.delay_periods) {
                    return Err(FieldError::new(
                        "delay_periods",
                        format!("is {}, expected a whole number of periods from 0 to 10", a.delay_periods),
                    ));
                }
                let oracle = OracleConfig {
                    delay_periods: a.delay_periods as u32,
                    noise_std: a.noise_std as f32,
                    miss_rate: a.miss_rate as f32,
                };
                oracle.validate().map_err(|e| FieldError::new("oracle", e))?;
                RewardKind::Oracle { levels, scale: FeedbackScale::default(), oracle }
            }
            other => return Err(FieldError::new("reward", format!("`{other}`: expected `applr` or `oracle`"))),
        };
        if !(a.range_clip_m.is_finite() && a.range_clip_m > 0.0 && a.range_clip_m <= 65.0) {
            return Err(FieldError::new(
                "range_clip_m",
                format!("is {}, expected a number in (0, 65] m", a.range_clip_m),
            ));
        }
        if a.first_run < 0 {
            return Err(FieldError::new("run", format!("is {}, expected a run index ≥ 0", a.first_run)));
        }
        Ok(EnvConfig {
            world_spec: a.world.clone(),
            worlds: Arc::new(worlds),
            sim: sim_config(&a.physics, a.noise)?,
            nav: nav_config(a.nav_config.as_deref(), Some(&a.tier))?,
            action,
            library,
            reward,
            normalization: Normalization { range_clip_m: a.range_clip_m as f32 },
            first_run: a.first_run as u64,
            method: a.method.clone(),
        })
    }

    /// Discrete(K)'s K.
    pub fn library_len(&self) -> usize {
        self.library.len()
    }

    /// θ for an action, checked; errors name the action's element.
    pub fn theta(&self, action: &Action) -> Result<ParamSet, FieldError> {
        match (&self.action, action) {
            (ActionKind::Library, Action::Index(k)) => {
                let k = usize::try_from(*k).ok().filter(|&k| k < self.library.len()).ok_or_else(|| {
                    FieldError::new("action", format!("{k} is outside Discrete({})", self.library.len()))
                })?;
                Ok(self.library[k].clone())
            }
            (ActionKind::Library, Action::Vector(v)) => Err(FieldError::new(
                "action",
                format!("a vector of {} numbers, expected an integer library index", v.len()),
            )),
            (_, Action::Index(k)) => {
                Err(FieldError::new("action", format!("the integer {k}, expected a vector of {DIM} numbers")))
            }
            (kind, Action::Vector(v)) => {
                if v.len() != DIM {
                    return Err(FieldError::new("action", format!("has {} numbers, expected {DIM}", v.len())));
                }
                if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                    return Err(FieldError::new(
                        &format!("action[{i}] ({})", PARAMS[i].name),
                        format!("is {}, expected a finite number", v[i]),
                    ));
                }
                Ok(match kind {
                    ActionKind::Box => theta_from_box(&std::array::from_fn(|i| v[i].clamp(-1.0, 1.0) as f32), "box"),
                    _ => {
                        let values: [f64; DIM] =
                            std::array::from_fn(|i| if PARAMS[i].integer { v[i].round() } else { v[i] });
                        let set = ParamSet { name: "theta".into(), values };
                        set.validate().map_err(|e| FieldError::new("action", e.to_string()))?;
                        set
                    }
                })
            }
        }
    }
}

/// What a step reports besides the observation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepOut {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    /// The oracle's feedback for the period (oracle rewards; `None` = silent).
    pub feedback: Option<f32>,
    pub feedback_level: Option<u16>,
    /// Set in a vector environment when this step reset a finished sub-environment instead
    /// (Gymnasium's next-step autoreset).
    pub reset: bool,
}

/// One environment: the episode in flight and where the episode stream stands.
pub struct EnvCore {
    cfg: Arc<EnvConfig>,
    offset: u64,
    stride: u64,
    base_seed: u64,
    /// The next episode's index in this environment's stream.
    next_episode: u64,
    ep: Option<Episode>,
    world: usize,
    run: u64,
    seed: u64,
    oracle: Option<Oracle<Xoshiro256PlusPlus>>,
    theta: ParamSet,
    x: Vec<f32>,
    /// Nanoseconds spent in the Rust step and observation (for the overhead benchmark).
    pub busy_ns: u128,
}

impl EnvCore {
    pub fn new(cfg: Arc<EnvConfig>, offset: u64, stride: u64) -> EnvCore {
        let theta = cfg.library[0].clone();
        EnvCore {
            cfg,
            offset,
            stride: stride.max(1),
            base_seed: 0,
            next_episode: 0,
            ep: None,
            world: 0,
            run: 0,
            seed: 0,
            oracle: None,
            theta,
            x: vec![0.0; OBS_DIM],
            busy_ns: 0,
        }
    }

    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// Starts the next episode. `seed` restarts the stream from its first episode with that base
    /// seed; `run` (and `world`, an index into the spec's worlds) pick the job directly.
    pub fn reset(&mut self, seed: Option<u64>, run: Option<u64>, world: Option<usize>) -> Result<(), FieldError> {
        let t0 = std::time::Instant::now();
        if let Some(s) = seed {
            self.base_seed = s;
            self.next_episode = 0;
        }
        let n = self.cfg.worlds.len() as u64;
        let job = self.offset + self.stride * self.next_episode;
        let (mut w, mut r) = ((job % n) as usize, self.cfg.first_run + job / n);
        if let Some(wi) = world {
            if wi >= self.cfg.worlds.len() {
                return Err(FieldError::new(
                    "options['world']",
                    format!("{wi} is not a world index of `{}` ({} worlds)", self.cfg.world_spec, n),
                ));
            }
            w = wi;
        }
        if let Some(run) = run {
            r = run;
        }
        self.next_episode += 1;
        let world = &self.cfg.worlds[w];
        let seed = run_seed(self.base_seed, world, r);
        let initial = &self.cfg.library[0];
        let ep = Episode::start(world, &self.cfg.sim, &self.cfg.nav, initial, seed, &self.cfg.method)
            .map_err(|e| FieldError::new("config", e.to_string()))?;
        self.oracle = match &self.cfg.reward {
            RewardKind::Oracle { oracle, .. } => Some(Oracle::new(*oracle, stream(seed, &[label("env-oracle")]))),
            RewardKind::Applr(_) => None,
        };
        self.theta = initial.clone();
        self.ep = Some(ep);
        (self.world, self.run, self.seed) = (w, r, seed);
        self.observe_into();
        self.busy_ns += t0.elapsed().as_nanos();
        Ok(())
    }

    fn episode(&self) -> Result<&Episode, FieldError> {
        self.ep.as_ref().ok_or_else(|| FieldError::new("reset", "call reset() before step()"))
    }

    fn observe_into(&mut self) {
        if let Some(ep) = &self.ep {
            self.cfg.normalization.observe(&ep.observation(), &mut self.x);
            // g/π is in [−1, 1] up to rounding; keep the observation inside its space.
            self.x[BEAMS] = self.x[BEAMS].clamp(-1.0, 1.0);
        }
    }

    /// The observation: 720 ranges clipped at `range_clip_m` mapped to r/clip − 0.5, then g/π.
    pub fn observation(&self) -> &[f32] {
        &self.x
    }

    /// One parameter period with the θ of `action`.
    pub fn step(&mut self, action: &Action) -> Result<StepOut, FieldError> {
        let t0 = std::time::Instant::now();
        let theta = self.cfg.theta(action)?;
        let ep = self.ep.as_mut().ok_or_else(|| FieldError::new("reset", "call reset() before step()"))?;
        if ep.is_done() {
            return Err(FieldError::new("step", "the episode has ended: call reset()"));
        }
        let y0 = ep.sim().pose().y;
        let done = ep.step(Some(&theta)).map_err(|e| FieldError::new("action", e.to_string()))?;
        let status = ep.status();
        let mut out = StepOut {
            terminated: matches!(status, Status::Success | Status::Collision),
            truncated: status == Status::Timeout,
            ..Default::default()
        };
        debug_assert_eq!(done, out.terminated || out.truncated);
        match &self.cfg.reward {
            RewardKind::Applr(h) => out.reward = h.reward(y0, ep.sim().pose().y, status),
            RewardKind::Oracle { levels, scale, .. } => {
                let end = ep.observation();
                let moment = Moment {
                    episode: self.next_episode - 1,
                    time: end.time,
                    velocity: end.velocity.v,
                    local_goal_direction: end.local_goal_direction,
                };
                let oracle = self.oracle.as_mut().expect("an oracle for oracle rewards");
                if let Some(e) = oracle.feedback(&moment) {
                    out.feedback = Some(e);
                    out.reward = match levels.count() {
                        Some(l) => {
                            let level = scale.level_of(e, l);
                            out.feedback_level = Some(level as u16);
                            scale.level_value(level, l) as f64
                        }
                        None => e as f64,
                    };
                }
            }
        }
        self.theta = theta;
        self.observe_into();
        self.busy_ns += t0.elapsed().as_nanos();
        Ok(out)
    }

    pub fn is_done(&self) -> bool {
        self.ep.as_ref().is_some_and(Episode::is_done)
    }

    /// (world name, run, seed) of the episode in flight.
    pub fn job(&self) -> (&str, u64, u64) {
        (&self.cfg.worlds[self.world].name, self.run, self.seed)
    }

    /// The world index (into the spec) of the episode in flight.
    pub fn world_index(&self) -> usize {
        self.world
    }

    /// What `info` reports each step.
    pub fn info(&self) -> Result<StepInfo, FieldError> {
        let ep = self.episode()?;
        let obs = ep.observation();
        let p = ep.sim().pose();
        Ok(StepInfo {
            time: obs.time,
            pose: [p.x, p.y, p.yaw],
            velocity: [obs.velocity.v, obs.velocity.w],
            local_goal_direction: obs.local_goal_direction,
            theta: self.theta.values,
            theta_name: self.theta.name.clone(),
            status: status_name(ep.status()),
            periods: ep.periods(),
        })
    }

    /// The global plan in world coordinates.
    pub fn plan(&self) -> Result<Vec<[f64; 2]>, FieldError> {
        Ok(self.episode()?.plan_world())
    }

    /// The raw scan (m) and g (rad).
    pub fn raw(&self) -> Result<(Vec<f32>, f64), FieldError> {
        let obs = self.episode()?.observation();
        Ok((obs.ranges.to_vec(), obs.local_goal_direction))
    }

    /// The episode's run line (the JSON `appl run --json` prints), once it has ended.
    pub fn record_json(&self) -> Result<Option<String>, FieldError> {
        let ep = self.episode()?;
        Ok(ep.line().map(|l| {
            let mut l = l.clone();
            l.run = self.run;
            serde_json::to_string(&l).expect("a run line serialises")
        }))
    }
}

/// One step's `info`, besides the plan and the record.
#[derive(Clone, Debug, PartialEq)]
pub struct StepInfo {
    pub time: f64,
    /// True pose (x m, y m, yaw rad), world frame.
    pub pose: [f64; 3],
    /// The robot's velocity estimate (v m/s, ω rad/s).
    pub velocity: [f64; 2],
    pub local_goal_direction: f64,
    /// θ applied in the period just driven (before the first step: the library's first set).
    pub theta: [f64; DIM],
    pub theta_name: String,
    pub status: &'static str,
    pub periods: u64,
}

/// N environments stepped together on a thread pool, with next-step autoreset: a
/// sub-environment whose episode ended is reset by the following `step` (its action ignored),
/// which reports reward 0 and `reset`.
pub struct VecCore {
    pub envs: Vec<EnvCore>,
    pool: rayon::ThreadPool,
}

impl VecCore {
    pub fn new(cfg: Arc<EnvConfig>, n: usize, threads: Option<usize>) -> Result<VecCore, FieldError> {
        if n == 0 {
            return Err(FieldError::new("num_envs", "must be at least 1"));
        }
        let threads = match threads {
            Some(0) => return Err(FieldError::new("threads", "must be at least 1")),
            Some(t) => t,
            None => std::thread::available_parallelism().map_or(1, |p| p.get()).min(n),
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| FieldError::new("threads", e.to_string()))?;
        let envs = (0..n).map(|i| EnvCore::new(cfg.clone(), i as u64, n as u64)).collect();
        Ok(VecCore { envs, pool })
    }

    /// Resets every sub-environment (sub-environment i with base seed `seed`; its stream starts
    /// at job i).
    pub fn reset(&mut self, seed: Option<u64>) -> Result<(), FieldError> {
        let envs = &mut self.envs;
        let results: Vec<Result<(), FieldError>> = self.pool.install(|| {
            use rayon::prelude::*;
            envs.par_iter_mut().map(|e| e.reset(seed, None, None)).collect()
        });
        results.into_iter().collect()
    }

    /// One step of every sub-environment (in parallel); results in order.
    pub fn step(&mut self, actions: &[Action]) -> Result<Vec<StepOut>, FieldError> {
        if actions.len() != self.envs.len() {
            return Err(FieldError::new(
                "actions",
                format!("{} actions for {} environments", actions.len(), self.envs.len()),
            ));
        }
        let envs = &mut self.envs;
        let results: Vec<Result<StepOut, FieldError>> = self.pool.install(|| {
            use rayon::prelude::*;
            envs.par_iter_mut()
                .zip(actions.par_iter())
                .enumerate()
                .map(|(i, (e, a))| {
                    if e.is_done() {
                        e.reset(None, None, None)?;
                        Ok(StepOut { reset: true, ..Default::default() })
                    } else {
                        e.step(a).map_err(|err| err.within(&format!("actions[{i}]")))
                    }
                })
                .collect()
        });
        results.into_iter().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use appl_episodes::{Chooser, run_one};

    fn cfg(args: EnvArgs) -> Arc<EnvConfig> {
        Arc::new(EnvConfig::new(&args).unwrap())
    }

    #[test]
    fn a_library_action_every_period_is_the_episode_a_policy_choosing_it_drives() {
        // `appl run --policy` re-applies θ every period; so does the environment.
        let c = cfg(EnvArgs { world: "barn:5".into(), action: "library".into(), ..Default::default() });
        let mut env = EnvCore::new(c.clone(), 0, 1);
        env.reset(Some(4), Some(2), None).unwrap();
        let mut steps = 0;
        while !env.is_done() {
            env.step(&Action::Index(3)).unwrap();
            steps += 1;
        }
        let got: serde_json::Value = serde_json::from_str(&env.record_json().unwrap().unwrap()).unwrap();
        // The same θ every period through the step API directly.
        let world = &c.worlds[0];
        let mut ep = Episode::start(world, &c.sim, &c.nav, &c.library[0], run_seed(4, world, 2), "gym").unwrap();
        let mut n = 0;
        while !ep.step(Some(&ParamSet::library(3))).unwrap() {
            n += 1;
        }
        assert_eq!(n + 1, steps);
        let mut line = ep.finish().unwrap().0;
        line.run = 2;
        assert_eq!(got, serde_json::to_value(&line).unwrap());
        assert_eq!(got["run"], 2);
        // A fixed θ that is never re-applied is `appl run --params`'s episode.
        let (fixed, _) =
            run_one(world, &c.sim, &c.nav, &Chooser::Fixed(ParamSet::library(0)), run_seed(4, world, 2), false)
                .unwrap();
        assert_eq!(fixed.record.seed, got["seed"].as_u64().unwrap());
    }

    #[test]
    fn reset_with_a_seed_repeats_the_episode_and_the_stream_walks_worlds_then_runs() {
        let c = cfg(EnvArgs {
            world: "barn:0,barn:1".into(),
            reward: "oracle".into(),
            levels: "3".into(),
            ..Default::default()
        });
        let mut env = EnvCore::new(c.clone(), 0, 1);
        let episode = |env: &mut EnvCore, seed| {
            env.reset(seed, None, None).unwrap();
            let mut obs = vec![env.observation().to_vec()];
            let mut rewards = vec![];
            for _ in 0..3 {
                let out = env.step(&Action::Vector(vec![0.2; DIM])).unwrap();
                obs.push(env.observation().to_vec());
                rewards.push(out.reward);
                assert!(out.feedback_level.is_some());
            }
            (env.job().0.to_string(), env.job().1, obs, rewards)
        };
        let a = episode(&mut env, Some(9));
        let b = episode(&mut env, None);
        let c2 = episode(&mut env, None);
        let a2 = episode(&mut env, Some(9));
        assert_eq!(a, a2);
        assert_eq!((a.0.as_str(), a.1), ("barn:0", 0));
        assert_eq!((b.0.as_str(), b.1), ("barn:1", 0));
        assert_eq!((c2.0.as_str(), c2.1), ("barn:0", 1));
        assert!(a.2[0].len() == OBS_DIM && a.2[0].iter().all(|v| (-1.0..=1.0).contains(v)));
    }

    #[test]
    fn bad_arguments_and_actions_name_the_field() {
        let bad = |a: EnvArgs, field: &str| {
            let e = EnvConfig::new(&a).unwrap_err();
            assert_eq!(e.field, field, "{e}");
        };
        bad(EnvArgs { world: "barn:999".into(), ..Default::default() }, "world");
        bad(EnvArgs { action: "joystick".into(), ..Default::default() }, "action");
        bad(EnvArgs { reward: "oracle".into(), levels: "1".into(), ..Default::default() }, "levels");
        bad(EnvArgs { reward: "oracle".into(), miss_rate: 2.0, ..Default::default() }, "miss_rate");
        bad(EnvArgs { tier: "slow".into(), ..Default::default() }, "tier");
        bad(EnvArgs { physics: "quantum".into(), ..Default::default() }, "physics");
        bad(
            EnvArgs { library: Some(vec!["theta1".into(), "max_vel_x=99".into()]), ..Default::default() },
            "library[1]",
        );
        bad(EnvArgs { nav_config: Some("{\"no_such_key\": 1}".into()), ..Default::default() }, "nav_config");
        let c = cfg(EnvArgs { world: "barn:0".into(), ..Default::default() });
        let mut env = EnvCore::new(c, 0, 1);
        assert_eq!(env.step(&Action::Vector(vec![0.0; DIM])).unwrap_err().field, "reset");
        env.reset(None, None, None).unwrap();
        let mut v = vec![0.0; DIM];
        v[2] = f64::NAN;
        let e = env.step(&Action::Vector(v)).unwrap_err();
        assert!(e.field.contains("vx_samples"), "{e}");
        assert_eq!(env.step(&Action::Vector(vec![0.0; 3])).unwrap_err().field, "action");
        assert_eq!(env.step(&Action::Index(1)).unwrap_err().field, "action");
    }

    #[test]
    fn a_vector_of_environments_drives_the_jobs_of_single_ones_whatever_the_threads() {
        let c = cfg(EnvArgs { world: "barn:0..3".into(), tier: "fast".into(), ..Default::default() });
        let drive = |threads| {
            let mut v = VecCore::new(c.clone(), 3, Some(threads)).unwrap();
            v.reset(Some(1)).unwrap();
            let mut obs = Vec::new();
            for _ in 0..4 {
                v.step(&vec![Action::Vector(vec![0.5; DIM]); 3]).unwrap();
                obs.push(v.envs.iter().map(|e| e.observation().to_vec()).collect::<Vec<_>>());
            }
            (obs, v.envs.iter().map(|e| e.job().0.to_string()).collect::<Vec<_>>())
        };
        let (one, worlds) = drive(1);
        assert_eq!(one, drive(3).0);
        assert_eq!(worlds, ["barn:0", "barn:1", "barn:2"]);
        let mut single = EnvCore::new(c.clone(), 0, 1);
        single.reset(Some(1), Some(0), Some(2)).unwrap();
        for _ in 0..4 {
            single.step(&Action::Vector(vec![0.5; DIM])).unwrap();
        }
        assert_eq!(single.observation(), &one[3][2][..]);
    }
}
