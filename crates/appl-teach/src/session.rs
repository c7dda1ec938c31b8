//! A teaching session: the simulated Jackal drives trial after trial through one world, the
//! policy re-picks θ every second (30 % of the picks at random while teaching), and a person's
//! presses become labels, one per half-second window, that the learner trains on.
//!
//! Pure state: no clock, socket or file. The server calls [`TeachSession::step`] at the pace it
//! wants (real time × speed) and writes the returned [`Event`]s to the log and the page.
//!
//! Labels. A trial is cut into windows of [`WINDOW_TICKS`] controller periods (0.5 s: the
//! paper's 2 Hz); windows align with the 1 s parameter periods, so each window has one θ. A
//! press names the tick the page was showing; it counts for the window holding that tick. A
//! window's label is made [`GRACE_TICKS`] after it ends (so a press that is late by a reaction
//! time still counts), or when the trial ends. Negative-only mode: a window with a `bad` press
//! is bad, any other window good. Explicit mode: the last press decides; no press, no label. A
//! window that a pause for lost attention cut into gets no label in either mode.

use crate::learner::{Learn, LearnerStatus};
use crate::protocol::{Judgement, Mode, Source};
use crate::windows::{Pick, Windows, pick};
use appl_learn::dataset::Action;
use appl_learn::feedback::FeedbackScale;
use appl_learn::observation::{Normalization, OBS_DIM};
use appl_learn::policy::{Method, Policy, box_from_theta};
use appl_learn::record::LoggedSample;
use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Drive, Navigator, PARAM_PERIOD_TICKS, Planner};
use appl_nav::params::{DIM, ParamSet};
use appl_sim::{EpisodeRecord, Sim, SimConfig};
use appl_world::World;
use appl_world::seed::{derive, label, stream};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

/// Controller periods per feedback window: 0.5 s at 20 Hz.
pub const WINDOW_TICKS: u64 = 10;
/// A window's label waits this many controller periods after its end for late presses, at real
/// time; the server scales it with the playback speed ([`TeachSession::set_grace_ticks`]) so
/// that a person always has the same wall-clock time to react.
pub const GRACE_TICKS: u64 = 20;

/// Everything a session is made of.
#[derive(Clone)]
pub struct SessionConfig {
    pub world: World,
    pub mode: Mode,
    pub method: Method,
    pub library: Vec<ParamSet>,
    /// Share of the 1 s picks made uniformly at random while teaching (the paper: 0.3).
    pub explore_rate: f64,
    pub normalization: Normalization,
    /// The feedback range whose two halves stand for bad and good (the learner's 2 levels).
    pub scale: FeedbackScale,
    pub sim: SimConfig,
    pub nav: NavConfig,
    pub seed: u64,
}

/// What the session is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Activity {
    /// Before the first trial, or between trials.
    Idle,
    Teaching,
    /// Deployment, first the learned policy (no exploration)…
    DeployLearned,
    /// …then Default (θ1), same world and seed.
    DeployDefault,
}

/// How a drive ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// success, collision, timeout or aborted.
    pub outcome: String,
    /// Traversal time, s (BARN's clock).
    pub time_s: f64,
    pub path_length_m: f64,
}

impl Outcome {
    fn of(record: &EpisodeRecord, aborted: bool) -> Outcome {
        let outcome = if aborted {
            "aborted"
        } else if record.success {
            "success"
        } else if record.collided {
            "collision"
        } else {
            "timeout"
        };
        Outcome { outcome: outcome.into(), time_s: record.time_s, path_length_m: record.path_length_m }
    }
}

/// A finished teaching trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    pub trial: u64,
    #[serde(flatten)]
    pub outcome: Outcome,
    /// Labels made in the trial.
    pub good: u64,
    pub bad: u64,
}

/// A deployment comparison.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DeployResult {
    pub seed: u64,
    pub learned: Outcome,
    pub default: Outcome,
    /// Labelled samples the learned policy had learned from.
    pub samples: usize,
}

/// A press, acknowledged.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Ack {
    pub tick: u64,
    pub window: u64,
    pub value: Judgement,
    /// False when the window gets no label (cut by a pause).
    pub counted: bool,
}

/// A window's label, as the timeline and the log show it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LabelMade {
    pub window: u64,
    pub trial: u64,
    pub tick_start: u64,
    pub tick_end: u64,
    /// Library index (discrete APPLE), or null for a continuous θ.
    pub set: Option<usize>,
    pub set_name: String,
    /// null: no label (explicit mode with no press, or a window cut by a pause).
    pub value: Option<Judgement>,
    pub presses: usize,
    pub exploring: bool,
}

/// What a step or a command produced, for the server to log and show.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    Label(LabelMade),
    /// The training sample of a window (logged; also when it has no label).
    Sample(Box<LoggedSample>),
    Trial(TrialResult),
    Deploy(DeployResult),
    /// The activity or pause state changed.
    State,
}

/// The most recent bad label, kept to show what the model now thinks of that moment.
#[derive(Clone)]
struct LastLabel {
    window: u64,
    features: Vec<f32>,
    action: Action,
    set_name: String,
    value: Judgement,
    predicted_then: f32,
}

/// A teaching session.
pub struct TeachSession {
    cfg: SessionConfig,
    sim: Sim,
    nav: Navigator,
    drive: Option<Drive>,
    learner: Box<dyn Learn>,
    rng: Xoshiro256PlusPlus,
    activity: Activity,
    running: bool,
    pause_reason: Option<String>,
    /// Controller periods simulated in this session (all trials and deployments).
    tick: u64,
    trial: u64,
    drive_ticks: u64,
    current: Pick,
    windows: Windows,
    trials: Vec<TrialResult>,
    deploys: Vec<DeployResult>,
    deploy_learned: Option<Outcome>,
    last_label: Option<LastLabel>,
    trial_counts: (u64, u64),
    totals: (u64, u64),
    grace_ticks: u64,
}

/// Counters a resumed session starts from (read from its log).
#[derive(Clone, Debug, Default)]
pub struct Resume {
    pub tick: u64,
    pub next_window: u64,
    pub trials: Vec<TrialResult>,
    pub deploys: Vec<DeployResult>,
    pub good: u64,
    pub bad: u64,
}

impl TeachSession {
    pub fn new(cfg: SessionConfig, learner: Box<dyn Learn>, resume: Resume) -> Result<TeachSession, String> {
        if cfg.library.is_empty() {
            return Err("the library is empty".into());
        }
        if !(0.0..=1.0).contains(&cfg.explore_rate) {
            return Err(format!("explore_rate is {}, expected a number in [0, 1]", cfg.explore_rate));
        }
        let sim = Sim::new(cfg.sim.clone()).map_err(|e| e.to_string())?;
        let nav = Navigator::new(cfg.nav.clone(), &cfg.library[0], &cfg.sim.laser).map_err(|e| e.to_string())?;
        let rng = stream(cfg.seed, &[label("teach-explore"), resume.trials.len() as u64]);
        let current = Pick::first(&cfg.library);
        Ok(TeachSession {
            sim,
            nav,
            drive: None,
            learner,
            rng,
            activity: Activity::Idle,
            running: false,
            pause_reason: None,
            tick: resume.tick,
            trial: resume.trials.iter().map(|t| t.trial).max().unwrap_or(0),
            drive_ticks: 0,
            current,
            windows: Windows::new(resume.next_window),
            trials: resume.trials,
            deploys: resume.deploys,
            deploy_learned: None,
            last_label: None,
            trial_counts: (0, 0),
            totals: (resume.good, resume.bad),
            grace_ticks: GRACE_TICKS,
            cfg,
        })
    }

    pub fn config(&self) -> &SessionConfig {
        &self.cfg
    }
    pub fn activity(&self) -> Activity {
        self.activity
    }
    pub fn running(&self) -> bool {
        self.running && self.activity != Activity::Idle
    }
    pub fn pause_reason(&self) -> Option<&str> {
        self.pause_reason.as_deref()
    }
    pub fn tick(&self) -> u64 {
        self.tick
    }
    pub fn trial(&self) -> u64 {
        self.trial
    }
    pub fn trials(&self) -> &[TrialResult] {
        &self.trials
    }
    pub fn deploys(&self) -> &[DeployResult] {
        &self.deploys
    }
    pub fn mode(&self) -> Mode {
        self.cfg.mode
    }
    pub fn learner_status(&self) -> LearnerStatus {
        self.learner.status()
    }
    pub fn learner(&mut self) -> &mut dyn Learn {
        self.learner.as_mut()
    }
    /// Labels made so far: (good, bad).
    pub fn label_totals(&self) -> (u64, u64) {
        self.totals
    }

    /// The name of the state, as the page shows it.
    pub fn state_name(&self) -> &'static str {
        match (self.activity, self.running) {
            (Activity::Idle, _) if self.trial == 0 => "ready",
            (Activity::Idle, _) => "between_trials",
            (_, false) => "paused",
            (Activity::Teaching, true) => "teaching",
            (Activity::DeployLearned, true) => "deploy_learned",
            (Activity::DeployDefault, true) => "deploy_default",
        }
    }

    /// How long (controller periods) a window waits for late presses after it ends.
    pub fn set_grace_ticks(&mut self, ticks: u64) {
        self.grace_ticks = ticks;
    }

    pub fn set_mode(&mut self, mode: Mode) -> Vec<Event> {
        self.cfg.mode = mode;
        vec![Event::State]
    }

    /// Start the next trial, or go on after a pause.
    pub fn start(&mut self) -> Vec<Event> {
        if self.activity == Activity::Idle {
            return self.begin_trial(Vec::new());
        }
        self.running = true;
        self.pause_reason = None;
        vec![Event::State]
    }

    /// Pause; `reason` is shown. A pause for lost attention (`voids` = true) takes the label
    /// from the window it cuts into: nobody was watching the rest of it.
    pub fn pause(&mut self, reason: &str, voids: bool) -> Vec<Event> {
        if !self.running() {
            return Vec::new();
        }
        self.running = false;
        self.pause_reason = Some(reason.to_string());
        if voids {
            self.windows.void_open();
        }
        vec![Event::State]
    }

    /// Abandon the current trial (if any) and start the next one.
    pub fn next_trial(&mut self) -> Vec<Event> {
        let events = self.abort();
        self.begin_trial(events)
    }

    /// Abandon what is running and deploy: the learned policy, then Default.
    pub fn deploy(&mut self) -> Vec<Event> {
        let mut events = self.abort();
        let seed = derive(self.cfg.seed, &[label("deploy")]);
        self.start_drive(seed, "deploy-learned");
        self.activity = Activity::DeployLearned;
        self.running = true;
        self.pause_reason = None;
        self.deploy_learned = None;
        self.choose_theta();
        events.push(Event::State);
        events
    }

    /// A press for the window holding `tick`.
    pub fn feedback(&mut self, tick: u64, value: Judgement, _source: Source) -> Result<Ack, String> {
        if self.activity != Activity::Teaching {
            return Err(format!("feedback is taken while a trial is taught; the session is {}", self.state_name()));
        }
        if self.cfg.mode == Mode::NegativeOnly && value == Judgement::Good {
            return Err("negative-only mode: silence already means good, only `bad` is pressed".into());
        }
        if tick > self.tick {
            return Err(format!("tick {tick} has not been shown yet (the latest is {})", self.tick));
        }
        // A frame's tick counts the controller periods simulated: the page showing tick T shows
        // the moment period T − 1 ended, which belongs to the window with start < T ≤ end.
        self.windows.press(tick, value)
    }

    /// One controller period (50 ms of simulated time), if running.
    pub fn step(&mut self) -> Vec<Event> {
        let mut events = Vec::new();
        if !self.running() {
            return events;
        }
        if self.drive.is_none() {
            return events;
        }
        if self.drive_ticks.is_multiple_of(PARAM_PERIOD_TICKS) && self.drive_ticks > 0 {
            self.choose_theta();
        }
        if self.activity == Activity::Teaching && self.drive_ticks.is_multiple_of(WINDOW_TICKS) {
            self.open_window();
        }
        let drive = self.drive.as_mut().expect("checked above");
        let done = drive.run_ticks(&mut self.sim, &mut self.nav, 1);
        self.tick += 1;
        self.drive_ticks += 1;
        self.windows.extend(self.tick, self.drive_ticks.is_multiple_of(WINDOW_TICKS));
        self.commit_windows(done, &mut events);
        if done {
            self.end_drive(false, &mut events);
        }
        events
    }

    /// P(good) the model predicts for every library set in the current situation, and for the
    /// θ in force.
    pub fn predictions(&self) -> (Vec<f32>, f32) {
        let Some(x) = self.features() else { return (vec![f32::NAN; self.cfg.library.len()], f32::NAN) };
        let policy = self.learner.policy();
        let per_set = self.predict_sets(&policy, &x);
        let active = match self.current.action {
            Action::Set(k) => per_set.get(k as usize).copied().unwrap_or(f32::NAN),
            Action::Theta(a) => self.predict(&policy, &x, Action::Theta(a)),
        };
        (per_set, active)
    }

    /// The last bad label: its window, set, and the model's P(good) for it then and now.
    pub fn last_label(&self) -> Option<LastLabelView> {
        let l = self.last_label.as_ref()?;
        let now = self.predict(&self.learner.policy(), &l.features, l.action);
        Some(LastLabelView {
            window: l.window,
            set_name: l.set_name.clone(),
            value: l.value,
            predicted_then: l.predicted_then,
            predicted_now: now,
        })
    }

    /// What the page draws now.
    pub fn frame(&self) -> Frame {
        let (predictions, active_prediction) = self.predictions();
        let status = self.learner.status();
        let (pose, velocity, laser) = match &self.drive {
            Some(d) => {
                let o = d.latest();
                let lp = o.scan.laser_pose;
                let cfg = &self.cfg.sim.laser;
                let laser = o
                    .scan
                    .ranges
                    .iter()
                    .enumerate()
                    .step_by(3)
                    .filter(|(_, r)| r.is_finite() && (**r as f64) < cfg.range_max)
                    .map(|(i, r)| {
                        let a = lp.yaw + cfg.beam_angle(i);
                        round2([lp.x + *r as f64 * a.cos(), lp.y + *r as f64 * a.sin()])
                    })
                    .collect();
                ([o.pose.x, o.pose.y, o.pose.yaw], [o.velocity.v, o.velocity.w], laser)
            }
            None => {
                let s = self.cfg.world.protocol.start;
                ([s.x, s.y, s.yaw], [0.0, 0.0], Vec::new())
            }
        };
        let plan = match &self.drive {
            Some(_) => {
                let p = self.nav.move_base.latest_plan();
                let stride = (p.len() / 150).max(1);
                p.iter().step_by(stride).map(|q| round2(self.nav.to_world([q[0], q[1]]))).collect()
            }
            None => Vec::new(),
        };
        Frame {
            tick: self.tick,
            time: self.drive.as_ref().map_or(0.0, |d| d.latest().time),
            traversal_s: if self.drive.is_some() { self.sim.elapsed() } else { 0.0 },
            trial: self.trial,
            state: self.state_name(),
            reason: self.pause_reason.clone(),
            mode: self.cfg.mode,
            pose,
            velocity,
            laser,
            plan,
            set: self.current.set,
            set_name: self.current.theta.name.clone(),
            theta: self.current.theta.values,
            exploring: self.current.exploring && self.activity == Activity::Teaching,
            predictions,
            active_prediction,
            samples: status.samples,
            updates: status.updates,
            loss: status.loss,
            good: self.totals.0,
            bad: self.totals.1,
            last_label: self.last_label(),
        }
    }

    fn begin_trial(&mut self, mut events: Vec<Event>) -> Vec<Event> {
        self.trial += 1;
        let seed = derive(self.cfg.seed, &[label("trial"), self.trial]);
        self.start_drive(seed, "teach");
        self.activity = Activity::Teaching;
        self.running = true;
        self.pause_reason = None;
        self.trial_counts = (0, 0);
        self.choose_theta();
        events.push(Event::State);
        events
    }

    fn start_drive(&mut self, seed: u64, method: &str) {
        self.drive = Some(Drive::start(&self.cfg.world, &mut self.sim, &mut self.nav, seed, method, false));
        self.drive_ticks = 0;
        self.windows.clear();
    }

    /// Ends a trial or deployment in progress as aborted.
    fn abort(&mut self) -> Vec<Event> {
        let mut events = Vec::new();
        if self.drive.is_some() && self.activity != Activity::Idle {
            self.commit_windows(true, &mut events);
            self.end_drive(true, &mut events);
        }
        events
    }

    fn features(&self) -> Option<Vec<f32>> {
        let d = self.drive.as_ref()?;
        let mut x = vec![0.0f32; OBS_DIM];
        self.cfg.normalization.observe(&d.observation(&self.nav), &mut x);
        Some(x)
    }

    fn p_good(&self, expected: f32) -> f32 {
        let (bad, good) = (self.cfg.scale.level_value(0, 2), self.cfg.scale.level_value(1, 2));
        ((expected - bad) / (good - bad)).clamp(0.0, 1.0)
    }

    fn predict_sets(&self, policy: &Policy, x: &[f32]) -> Vec<f32> {
        match policy {
            Policy::Discrete(d) => {
                d.expected_feedback(x).map(|v| v.iter().map(|&e| self.p_good(e)).collect()).unwrap_or_default()
            }
            _ => self.cfg.library.iter().map(|s| self.predict(policy, x, Action::Theta(clipped_box(s)))).collect(),
        }
    }

    fn predict(&self, policy: &Policy, x: &[f32], action: Action) -> f32 {
        let e = match (policy, action) {
            (Policy::Discrete(d), Action::Set(k)) => {
                d.expected_feedback(x).ok().and_then(|v| v.get(k as usize).copied())
            }
            (Policy::Continuous(c), Action::Theta(a)) => c.expected_feedback(x, &a).ok().map(|v| v[0]),
            _ => None,
        };
        e.map_or(f32::NAN, |e| self.p_good(e))
    }

    /// θ for the next 1 s period.
    fn choose_theta(&mut self) {
        let Some(x) = self.features() else { return };
        let current = match self.activity {
            Activity::DeployDefault => Pick {
                theta: ParamSet::default_dwa(),
                set: None,
                action: Action::Theta(clipped_box(&ParamSet::default_dwa())),
                exploring: false,
            },
            _ => {
                let policy = self.learner.policy();
                let teaching = self.activity == Activity::Teaching;
                pick(&policy, &x, &self.cfg.library, self.cfg.explore_rate, teaching, &mut self.rng)
            }
        };
        if self.nav.set_params(&current.theta).is_ok() {
            self.current = current;
        }
    }

    fn open_window(&mut self) {
        let Some(d) = self.drive.as_ref() else { return };
        let o = d.observation(&self.nav);
        let obs = self.cfg.normalization.compact(o.ranges, o.local_goal_direction);
        let features = self.cfg.normalization.features(&obs);
        self.windows.open(self.trial, self.tick, o.time, obs, features, &self.current);
    }

    /// Labels the windows whose grace has passed (all of them when `all`).
    fn commit_windows(&mut self, all: bool, events: &mut Vec<Event>) {
        for w in self.windows.due(self.tick, self.grace_ticks, all) {
            let (features, action, set_name, index) = (w.features.clone(), w.action, w.set_name.clone(), w.index);
            let l = crate::windows::label(w, self.cfg.mode, &self.cfg.scale, &self.cfg.world.name);
            match l.value {
                Some(Judgement::Good) => {
                    self.totals.0 += 1;
                    self.trial_counts.0 += 1;
                }
                Some(v @ Judgement::Bad) => {
                    self.totals.1 += 1;
                    self.trial_counts.1 += 1;
                    let then = self.predict(&self.learner.policy(), &features, action);
                    self.last_label =
                        Some(LastLabel { window: index, features, action, set_name, value: v, predicted_then: then });
                }
                None => {}
            }
            if let Some(sample) = l.sample {
                self.learner.push(sample);
            }
            events.push(Event::Label(l.made));
            events.push(Event::Sample(Box::new(l.logged)));
        }
    }

    fn end_drive(&mut self, aborted: bool, events: &mut Vec<Event>) {
        // The ended drive stays in place, so the page keeps showing where it ended.
        let Some(drive) = self.drive.clone() else { return };
        let record = drive.finish(&self.sim, &self.nav).record;
        let outcome = Outcome::of(&record, aborted);
        match self.activity {
            Activity::Teaching => {
                let t = TrialResult { trial: self.trial, outcome, good: self.trial_counts.0, bad: self.trial_counts.1 };
                self.trials.push(t.clone());
                events.push(Event::Trial(t));
                self.activity = Activity::Idle;
                self.running = false;
            }
            Activity::DeployLearned if !aborted => {
                self.deploy_learned = Some(outcome);
                let seed = derive(self.cfg.seed, &[label("deploy")]);
                self.start_drive(seed, "deploy-default");
                self.activity = Activity::DeployDefault;
                self.choose_theta();
            }
            Activity::DeployDefault if !aborted => {
                let learned = self.deploy_learned.take().expect("the learned drive came first");
                let d = DeployResult {
                    seed: derive(self.cfg.seed, &[label("deploy")]),
                    learned,
                    default: outcome,
                    samples: self.learner.status().samples,
                };
                self.deploys.push(d.clone());
                events.push(Event::Deploy(d));
                self.activity = Activity::Idle;
                self.running = false;
            }
            _ => {
                self.activity = Activity::Idle;
                self.running = false;
            }
        }
        self.pause_reason = None;
        events.push(Event::State);
    }
}

/// A set's box coordinates, clipped to the box (θ1 lies outside it in places).
fn clipped_box(s: &ParamSet) -> [f32; DIM] {
    box_from_theta(s).map(|v| v.clamp(-1.0, 1.0))
}

fn round2(p: [f64; 2]) -> [f32; 2] {
    [((p[0] * 1000.0).round() / 1000.0) as f32, ((p[1] * 1000.0).round() / 1000.0) as f32]
}

/// The last bad label as the page shows it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LastLabelView {
    pub window: u64,
    pub set_name: String,
    pub value: Judgement,
    /// The model's P(good) for that moment when the label was made, and now.
    pub predicted_then: f32,
    pub predicted_now: f32,
}

/// One frame of the live view.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Frame {
    pub tick: u64,
    /// Simulated time of the drive, s.
    pub time: f64,
    /// BARN's traversal clock, s.
    pub traversal_s: f64,
    pub trial: u64,
    pub state: &'static str,
    pub reason: Option<String>,
    pub mode: Mode,
    /// x, y (m), yaw (rad), world frame.
    pub pose: [f64; 3],
    /// v (m/s), w (rad/s).
    pub velocity: [f64; 2],
    /// Laser returns (every third beam), world frame, m.
    pub laser: Vec<[f32; 2]>,
    /// The global plan being followed, world frame, m.
    pub plan: Vec<[f32; 2]>,
    pub set: Option<usize>,
    pub set_name: String,
    pub theta: [f64; DIM],
    pub exploring: bool,
    /// P(good) per library set in this situation.
    pub predictions: Vec<f32>,
    pub active_prediction: f32,
    pub samples: usize,
    pub updates: u64,
    pub loss: f32,
    pub good: u64,
    pub bad: u64,
    pub last_label: Option<LastLabelView>,
}
