//! Teaching on the robot (`appl ros teach`): the browser session's rules with the real Jackal
//! in place of the simulator and a joystick (sensor_msgs/Joy) in place of the page. Pure: the
//! transport calls [`RobotTeach::step`] every [`TICK_S`] of wall time with the robot's current
//! observation and the Joy messages that arrived during the period, sends the θ it asks for
//! through dynamic_reconfigure and writes the [`Output`]s to the session log.
//!
//! The windows, labels and θ picks are appl-teach's own ([`appl_teach::windows`]): a window
//! every 0.5 s (2 Hz), θ re-picked every second with 30 % exploration; negative-only mode —
//! silence is good, a `bad` press makes the half-second bad; explicit mode — the last press
//! decides, silence gives no label.
//!
//! Silence is not praise: joy_node publishes continuously (its `autorepeat_rate`), so a
//! joystick that has said nothing for `timeout_s` — unplugged, out of range, its node dead, or
//! publishing messages that cannot be read — is not a teacher who is content. Teaching then
//! pauses: θ stays as it is (zero change), the half-second in progress gets no label, no new
//! window opens, and one `pause` event is logged; it goes on, with a `go_on` event, once Joy
//! messages come again. Teaching starts paused, until the joystick is first heard.

use crate::config::Joystick;
use crate::decide::Observed;
use appl_learn::feedback::FeedbackScale;
use appl_learn::observation::{Normalization, OBS_DIM};
use appl_nav::navigator::PARAM_PERIOD_TICKS;
use appl_nav::params::ParamSet;
use appl_teach::learner::Learn;
use appl_teach::protocol::{Judgement, Mode};
use appl_teach::session::{Event, Outcome, Resume, TrialResult, WINDOW_TICKS};
use appl_teach::windows::{self, Pick, Windows};
use appl_world::seed::{StreamRng, label, stream};

/// The period the session is stepped at, s (the simulator's controller period, so that the
/// browser's tick arithmetic applies: 10 ticks a window, 20 a θ period).
pub const TICK_S: f64 = 0.05;
/// A window's label waits this long for late presses, in ticks (1 s, as the browser at 1×).
pub const GRACE_TICKS: u64 = appl_teach::session::GRACE_TICKS;
pub use appl_teach::windows::ROBOT_WORLD;

/// What one Joy message asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JoyPress {
    Feedback(Judgement),
    NextTrial,
}

/// Why a Joy message cannot be read.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum JoyError {
    #[error(
        "the Joy message has {got} buttons, but joystick.{action} is button {button} (set the [joystick] buttons in --config to the pad's layout)"
    )]
    TooFewButtons { got: usize, action: &'static str, button: usize },
}

/// Turns Joy messages into presses: a press is a mapped button going down (joy_node repeats
/// the state of held buttons; only the edge counts).
#[derive(Clone, Debug)]
pub struct JoyReader {
    mapping: [(&'static str, usize, JoyPress); 3],
    down: [bool; 3],
}

impl JoyReader {
    pub fn new(joy: &Joystick) -> JoyReader {
        JoyReader {
            mapping: [
                ("good", joy.good, JoyPress::Feedback(Judgement::Good)),
                ("bad", joy.bad, JoyPress::Feedback(Judgement::Bad)),
                ("next_trial", joy.next_trial, JoyPress::NextTrial),
            ],
            down: [false; 3],
        }
    }

    /// The presses in a message's `buttons`; a message too short for the mapping is an error
    /// and changes nothing.
    pub fn read(&mut self, buttons: &[i32]) -> Result<Vec<JoyPress>, JoyError> {
        for (action, button, _) in self.mapping {
            if button >= buttons.len() {
                return Err(JoyError::TooFewButtons { got: buttons.len(), action, button });
            }
        }
        let mut presses = Vec::new();
        for (k, (_, button, press)) in self.mapping.iter().enumerate() {
            let now = buttons[*button] != 0;
            if now && !self.down[k] {
                presses.push(*press);
            }
            self.down[k] = now;
        }
        Ok(presses)
    }
}

/// Everything a robot session is made of.
#[derive(Clone, Debug)]
pub struct RobotTeachConfig {
    pub mode: Mode,
    pub library: Vec<ParamSet>,
    /// Share of the 1 s picks made at random (the paper: 0.3).
    pub explore_rate: f64,
    pub normalization: Normalization,
    pub scale: FeedbackScale,
    pub joystick: Joystick,
    pub seed: u64,
}

/// What a step produced, for the transport to apply, log and print.
#[derive(Clone, Debug, PartialEq)]
pub enum Output {
    /// Send this θ to the planner and costmaps (then report a failure with
    /// [`RobotTeach::apply_failed`]).
    Apply(ParamSet),
    /// A label, sample or trial line, as the browser session logs them.
    Session(Event),
    /// A counted or refused press: the log's `feedback` line (refused presses are only printed).
    Feedback { tick: u64, window: u64, value: Judgement, counted: bool, trial: u64 },
    /// Teaching paused (an `event` line with `what: pause`).
    Pause { tick: u64, reason: String },
    /// Teaching goes on (an `event` line with `what: go_on`).
    GoOn { tick: u64, reason: String },
    /// A line for the person (printed, not logged): a refused press, an unreadable Joy message.
    Note(String),
}

/// A teaching session on the robot.
pub struct RobotTeach {
    cfg: RobotTeachConfig,
    /// None when replaying a recording ([`RobotTeach::replay`]): θ comes from the recording
    /// and the labels are only reported.
    learner: Option<Box<dyn Learn>>,
    reader: JoyReader,
    rng: StreamRng,
    windows: Windows,
    /// Ticks since the session began (a resumed session goes on from its log).
    tick: u64,
    trial: u64,
    trial_start_tick: u64,
    /// Ticks since picking last (re)started: θ at multiples of 20, windows at multiples of 10.
    phase: u64,
    running: bool,
    current: Pick,
    /// The last θ sent did not reach the robot: no window opens until one does.
    unapplied: bool,
    last_joy_tick: Option<u64>,
    joy_failing: bool,
    timeout_ticks: u64,
    trial_counts: (u64, u64),
    totals: (u64, u64),
    trials: Vec<TrialResult>,
    path_length_m: f64,
    last_position: Option<[f64; 2]>,
}

impl RobotTeach {
    pub fn new(cfg: RobotTeachConfig, learner: Box<dyn Learn>, resume: Resume) -> Result<RobotTeach, String> {
        Self::build(cfg, Some(learner), resume)
    }

    /// A session replaying a recording (`appl train --from-rosbag`): the same windows, labels,
    /// pauses and trials, with θ supplied at each step ([`RobotTeach::step_recorded`]) instead
    /// of picked, and no learner (the labelled samples come out as `sample` lines).
    pub fn replay(cfg: RobotTeachConfig) -> Result<RobotTeach, String> {
        Self::build(cfg, None, Resume::default())
    }

    fn build(cfg: RobotTeachConfig, learner: Option<Box<dyn Learn>>, resume: Resume) -> Result<RobotTeach, String> {
        if cfg.library.is_empty() {
            return Err("the library is empty".into());
        }
        if !(0.0..=1.0).contains(&cfg.explore_rate) {
            return Err(format!("explore_rate is {}, expected a number in [0, 1]", cfg.explore_rate));
        }
        let rng = stream(cfg.seed, &[label("teach-explore"), resume.trials.len() as u64]);
        let timeout_ticks = (cfg.joystick.timeout_s / TICK_S).ceil().max(1.0) as u64;
        Ok(RobotTeach {
            reader: JoyReader::new(&cfg.joystick),
            current: Pick::first(&cfg.library),
            learner,
            rng,
            windows: Windows::new(resume.next_window),
            tick: resume.tick,
            trial: resume.trials.iter().map(|t| t.trial).max().unwrap_or(0) + 1,
            trial_start_tick: resume.tick,
            phase: 0,
            running: false,
            unapplied: false,
            last_joy_tick: None,
            joy_failing: false,
            timeout_ticks,
            trial_counts: (0, 0),
            totals: (resume.good, resume.bad),
            trials: resume.trials,
            path_length_m: 0.0,
            last_position: None,
            cfg,
        })
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }
    pub fn trial(&self) -> u64 {
        self.trial
    }
    pub fn running(&self) -> bool {
        self.running
    }
    pub fn mode(&self) -> Mode {
        self.cfg.mode
    }
    /// Labels made so far: (good, bad).
    pub fn label_totals(&self) -> (u64, u64) {
        self.totals
    }
    pub fn trials(&self) -> &[TrialResult] {
        &self.trials
    }
    /// The θ in force (as last sent).
    pub fn theta(&self) -> &ParamSet {
        &self.current.theta
    }
    /// The last pick (θ, its library index, whether it was exploring), as last sent.
    pub fn pick(&self) -> &Pick {
        &self.current
    }
    /// Ticks since the trial in progress began.
    pub fn trial_ticks(&self) -> u64 {
        self.tick - self.trial_start_tick
    }
    /// The learner (None when replaying a recording).
    pub fn learner(&mut self) -> Option<&mut (dyn Learn + 'static)> {
        self.learner.as_deref_mut()
    }

    /// One period of [`TICK_S`] has passed: `joys` are the `buttons` of the Joy messages that
    /// arrived during it, in order; `observed` is what the robot's inputs say now (or why they
    /// cannot be used: then θ stays and no window opens).
    pub fn step(&mut self, observed: Result<&Observed, String>, joys: &[&[i32]]) -> Vec<Output> {
        self.step_with(observed, joys, None)
    }

    /// [`RobotTeach::step`] for a recording: `recorded` is the θ that was in force on the robot
    /// for this step's half-second. Each window opens with it (a recording's half-seconds are
    /// not aligned with the decisions that were made live, so each window takes the θ it was
    /// driven with rather than the one of the last 1 Hz boundary); nothing is picked or applied.
    pub fn step_recorded(
        &mut self,
        observed: Result<&Observed, String>,
        joys: &[&[i32]],
        recorded: &Pick,
    ) -> Vec<Output> {
        self.step_with(observed, joys, Some(recorded))
    }

    fn step_with(
        &mut self,
        observed: Result<&Observed, String>,
        joys: &[&[i32]],
        recorded: Option<&Pick>,
    ) -> Vec<Output> {
        let mut out = Vec::new();
        self.tick += 1;
        if self.running {
            self.phase += 1;
            self.windows.extend(self.tick, self.phase.is_multiple_of(WINDOW_TICKS));
        }
        if let Ok(o) = observed {
            let p = [o.pose[0], o.pose[1]];
            if let Some(q) = self.last_position {
                self.path_length_m += ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
            }
            self.last_position = Some(p);
        }
        let mut next_trial = false;
        for buttons in joys {
            match self.reader.read(buttons) {
                Ok(presses) => {
                    self.last_joy_tick = Some(self.tick);
                    if self.joy_failing {
                        self.joy_failing = false;
                        out.push(Output::Note("the Joy messages can be read again".into()));
                    }
                    for p in presses {
                        match p {
                            JoyPress::Feedback(value) => out.extend(self.press(value)),
                            JoyPress::NextTrial => next_trial = true,
                        }
                    }
                }
                Err(e) => {
                    if !self.joy_failing {
                        out.push(Output::Note(format!(
                            "{e}; the message is ignored (and does not count as the joystick being there)"
                        )));
                    }
                    self.joy_failing = true;
                }
            }
        }
        self.commit(false, &mut out);
        if next_trial {
            out.extend(self.next_trial());
        }
        let fresh = self.last_joy_tick.is_some_and(|t| self.tick - t <= self.timeout_ticks);
        if self.running && !fresh {
            self.running = false;
            // Nobody is known to have watched since the last message: those windows get no label.
            self.windows.void_after(self.last_joy_tick.unwrap_or(0));
            self.windows.close_open();
            let reason = format!(
                "the joystick stopped publishing (no readable sensor_msgs/Joy on {} for {} s)",
                self.cfg.joystick.topic, self.cfg.joystick.timeout_s
            );
            out.push(Output::Pause { tick: self.tick, reason });
        } else if !self.running && fresh {
            self.running = true;
            self.phase = 0;
            out.push(Output::GoOn { tick: self.tick, reason: "the joystick is publishing".into() });
        }
        if self.running {
            // Without an observation θ stays; the windows of this period record it as in force.
            if let Some(pick) = recorded {
                if self.phase.is_multiple_of(WINDOW_TICKS) && observed.is_ok() {
                    self.current = pick.clone();
                }
            } else if self.phase.is_multiple_of(PARAM_PERIOD_TICKS)
                && let Ok(o) = observed
                && let Some(learner) = &self.learner
            {
                let x = self.features(o);
                let policy = learner.policy();
                let pick = windows::pick(&policy, &x, &self.cfg.library, self.cfg.explore_rate, true, &mut self.rng);
                self.unapplied = false;
                out.push(Output::Apply(pick.theta.clone()));
                self.current = pick;
            }
            if self.phase.is_multiple_of(WINDOW_TICKS)
                && !self.unapplied
                && let Ok(o) = observed
            {
                let obs = self.cfg.normalization.compact(&o.ranges, o.g);
                let features = self.cfg.normalization.features(&obs);
                self.windows.open(self.trial, self.tick, o.time, obs, features, &self.current);
            }
        }
        out
    }

    /// The θ last asked for did not reach the robot: the window opened with it gets no label,
    /// and none opens until a θ is applied.
    pub fn apply_failed(&mut self) {
        self.unapplied = true;
        self.windows.void_open();
    }

    /// Ends the trial (labelling what is left) and starts the next.
    pub fn next_trial(&mut self) -> Vec<Output> {
        let mut out = self.end_trial();
        self.trial += 1;
        self.trial_start_tick = self.tick;
        self.path_length_m = 0.0;
        self.last_position = None;
        self.phase = 0;
        out.push(Output::Note(format!("trial {} begins", self.trial)));
        out
    }

    /// Ends the session: the trial in progress is labelled and logged.
    pub fn finish(&mut self) -> Vec<Output> {
        self.end_trial()
    }

    fn end_trial(&mut self) -> Vec<Output> {
        let mut out = Vec::new();
        self.windows.close_open();
        // What the joystick was not heard through is not praise, at the end either.
        self.windows.void_after(self.last_joy_tick.unwrap_or(0));
        self.commit(true, &mut out);
        let t = TrialResult {
            trial: self.trial,
            // The bridge does not see whether the robot got to its goal.
            outcome: Outcome {
                outcome: "ended".into(),
                time_s: (self.tick - self.trial_start_tick) as f64 * TICK_S,
                path_length_m: self.path_length_m,
            },
            good: self.trial_counts.0,
            bad: self.trial_counts.1,
        };
        self.trial_counts = (0, 0);
        self.trials.push(t.clone());
        out.push(Output::Session(Event::Trial(t)));
        out
    }

    fn press(&mut self, value: Judgement) -> Option<Output> {
        if self.cfg.mode == Mode::NegativeOnly && value == Judgement::Good {
            return Some(Output::Note(
                "`good` pressed in negative-only mode: silence already means good, only `bad` is pressed".into(),
            ));
        }
        if !self.running {
            return Some(Output::Note(format!("{value:?} press ignored: teaching is paused").to_lowercase()));
        }
        match self.windows.press(self.tick, value) {
            Ok(ack) => Some(Output::Feedback {
                tick: ack.tick,
                window: ack.window,
                value,
                counted: ack.counted,
                trial: self.trial,
            }),
            Err(_) => Some(Output::Note(format!(
                "{} press ignored: no half-second is being judged (the robot's inputs are not usable)",
                match value {
                    Judgement::Good => "good",
                    Judgement::Bad => "bad",
                }
            ))),
        }
    }

    fn features(&self, o: &Observed) -> Vec<f32> {
        let mut x = vec![0.0f32; OBS_DIM];
        self.cfg.normalization.observe(&o.nav(), &mut x);
        x
    }

    /// Labels the windows whose grace has passed — with the joystick heard at or after their
    /// end, so that silence from a joystick that has gone is never taken for praise — or all of
    /// them when `all`.
    fn commit(&mut self, all: bool, out: &mut Vec<Output>) {
        let heard_until = self.last_joy_tick.map_or(0, |t| t + GRACE_TICKS);
        for w in self.windows.due(self.tick.min(heard_until), GRACE_TICKS, all) {
            let l = windows::label(w, self.cfg.mode, &self.cfg.scale, ROBOT_WORLD);
            match l.value {
                Some(Judgement::Good) => {
                    self.totals.0 += 1;
                    self.trial_counts.0 += 1;
                }
                Some(Judgement::Bad) => {
                    self.totals.1 += 1;
                    self.trial_counts.1 += 1;
                }
                None => {}
            }
            if let (Some(s), Some(learner)) = (l.sample, self.learner.as_mut()) {
                learner.push(s);
            }
            out.push(Output::Session(Event::Label(l.made)));
            out.push(Output::Session(Event::Sample(Box::new(l.logged))));
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use appl_learn::feedback::Levels;
    use appl_learn::policy::Method;
    use appl_learn::train::Hyper;
    use appl_sim::Twist;
    use appl_teach::learner::InlineLearner;
    use appl_teach::session::LabelMade;

    /// A robot session with a small inline learner (the dashboard's tests share it).
    pub(crate) fn session(mode: Mode) -> RobotTeach {
        let h = Hyper {
            batch_size: 16,
            updates_per_sample: 1.0,
            warmup_samples: 4,
            ..Hyper::paper(Method::Discrete, Levels::Discrete(2))
        };
        let library = ParamSet::library_all();
        let learner = InlineLearner::new(h.learner(library.len(), 3).unwrap(), h.clone(), 3);
        let cfg = RobotTeachConfig {
            mode,
            library,
            explore_rate: 0.3,
            normalization: Normalization::default(),
            scale: FeedbackScale::default(),
            joystick: Joystick::default(),
            seed: 3,
        };
        RobotTeach::new(cfg, Box::new(learner), Resume::default()).unwrap()
    }

    fn observed(t: u64) -> Observed {
        Observed {
            ranges: vec![2.0; 720],
            g: 0.1,
            pose: [t as f64 * 0.01, 0.0, 0.0],
            velocity: Twist::new(0.2, 0.0),
            time: t as f64 * TICK_S,
        }
    }

    pub(crate) const IDLE: &[i32] = &[0; 11];
    pub(crate) const BAD: &[i32] = &[0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0];
    const GOOD: &[i32] = &[1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];
    const START: &[i32] = &[0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0];

    /// Runs `n` ticks; `joy(tick)` gives the message of that period (None: silence).
    fn run(s: &mut RobotTeach, n: u64, joy: impl Fn(u64) -> Option<&'static [i32]>) -> Vec<Output> {
        let mut out = Vec::new();
        for _ in 0..n {
            let t = s.tick() + 1;
            let o = observed(t);
            let msgs: Vec<&[i32]> = joy(t).into_iter().collect();
            out.extend(s.step(Ok(&o), &msgs));
        }
        out
    }

    fn labels(out: &[Output]) -> Vec<LabelMade> {
        out.iter()
            .filter_map(|o| if let Output::Session(Event::Label(l)) = o { Some(l.clone()) } else { None })
            .collect()
    }

    fn count(out: &[Output], f: impl Fn(&Output) -> bool) -> usize {
        out.iter().filter(|o| f(o)).count()
    }

    #[test]
    fn presses_are_button_edges_and_short_messages_are_errors() {
        let mut r = JoyReader::new(&Joystick::default());
        assert_eq!(r.read(IDLE).unwrap(), vec![]);
        assert_eq!(r.read(BAD).unwrap(), vec![JoyPress::Feedback(Judgement::Bad)]);
        assert_eq!(r.read(BAD).unwrap(), vec![], "a held button is one press");
        assert_eq!(r.read(IDLE).unwrap(), vec![]);
        assert_eq!(r.read(START).unwrap(), vec![JoyPress::NextTrial]);
        let e = r.read(&[0, 1]).unwrap_err();
        assert_eq!(e, JoyError::TooFewButtons { got: 2, action: "next_trial", button: 7 });
        assert!(e.to_string().contains("has 2 buttons"), "{e}");
        assert_eq!(r.read(&[]).unwrap_err(), JoyError::TooFewButtons { got: 0, action: "good", button: 0 });
    }

    #[test]
    fn negative_only_silence_is_good_and_bad_presses_label_their_half_second() {
        let mut s = session(Mode::NegativeOnly);
        // The joystick talks every tick; B goes down at ticks 35 and 75 (and up after).
        let out = run(&mut s, 200, |t| Some(if t == 35 || t == 75 { BAD } else { IDLE }));
        assert_eq!(count(&out, |o| matches!(o, Output::GoOn { .. })), 1);
        assert_eq!(count(&out, |o| matches!(o, Output::Pause { .. })), 0);
        // θ every second (20 ticks), starting when the joystick was first heard.
        let applied = count(&out, |o| matches!(o, Output::Apply(_)));
        assert_eq!(applied, 10, "{out:?}");
        let labels = labels(&out);
        // Windows of 10 ticks from tick 1; those whose grace has passed are labelled.
        assert!(labels.len() >= 16, "{}", labels.len());
        assert!(labels.iter().all(|l| l.tick_end - l.tick_start == 10));
        let bad: Vec<u64> = labels.iter().filter(|l| l.value == Some(Judgement::Bad)).map(|l| l.tick_start).collect();
        assert_eq!(bad, vec![31, 71], "the windows holding ticks 35 and 75");
        assert!(labels.iter().filter(|l| !bad.contains(&l.tick_start)).all(|l| l.value == Some(Judgement::Good)));
        let feedback = count(&out, |o| matches!(o, Output::Feedback { counted: true, value: Judgement::Bad, .. }));
        assert_eq!(feedback, 2);
        assert_eq!(s.label_totals().1, 2);
        // Each label comes with its sample line.
        assert_eq!(count(&out, |o| matches!(o, Output::Session(Event::Sample(_)))), labels.len());
        // A good press is refused in this mode, with a note.
        let out = run(&mut s, 2, |_| Some(GOOD));
        assert!(out.iter().any(|o| matches!(o, Output::Note(n) if n.contains("negative-only"))));
    }

    #[test]
    fn a_silent_joystick_pauses_with_no_theta_change_no_labels_and_one_log_entry() {
        let mut s = session(Mode::NegativeOnly);
        let out = run(&mut s, 100, |_| Some(IDLE));
        assert!(s.running());
        let before = labels(&out).len();
        assert!(before > 0);
        // Silence from tick 101: after the 1.5 s timeout (30 ticks) it pauses.
        let out = run(&mut s, 200, |_| None);
        let pauses: Vec<u64> =
            out.iter().filter_map(|o| if let Output::Pause { tick, .. } = o { Some(*tick) } else { None }).collect();
        assert_eq!(pauses, vec![131], "{out:?}");
        assert!(!s.running());
        let pause_at = out.iter().position(|o| matches!(o, Output::Pause { .. })).unwrap();
        assert!(!out[pause_at..].iter().any(|o| matches!(o, Output::Apply(_))), "θ changed while paused");
        // Only windows the joystick was heard through are labelled in the silence (good).
        let silent = labels(&out);
        assert!(!silent.is_empty());
        assert!(silent.iter().all(|l| l.tick_end <= 100 && l.value == Some(Judgement::Good)), "{silent:?}");
        // When it talks again, teaching goes on; the windows of the silence get no label, and
        // none started while paused.
        let out = run(&mut s, 60, |_| Some(IDLE));
        assert_eq!(count(&out, |o| matches!(o, Output::GoOn { .. })), 1);
        assert!(count(&out, |o| matches!(o, Output::Apply(_))) >= 2);
        let back = labels(&out);
        let of_silence: Vec<&LabelMade> = back.iter().filter(|l| l.tick_end > 100 && l.tick_start < 300).collect();
        assert_eq!(of_silence.iter().map(|l| l.tick_start).collect::<Vec<_>>(), vec![91, 101, 111, 121]);
        assert!(of_silence.iter().all(|l| l.value.is_none()));
        assert!(back.iter().any(|l| l.tick_start > 300 && l.value == Some(Judgement::Good)));
    }

    #[test]
    fn unreadable_joy_messages_get_one_note_and_count_as_silence() {
        let mut s = session(Mode::NegativeOnly);
        run(&mut s, 40, |_| Some(IDLE));
        let out = run(&mut s, 100, |_| Some(&[0, 1]));
        assert_eq!(count(&out, |o| matches!(o, Output::Note(n) if n.contains("has 2 buttons"))), 1, "{out:?}");
        assert_eq!(count(&out, |o| matches!(o, Output::Pause { .. })), 1);
        let out = run(&mut s, 5, |_| Some(IDLE));
        assert_eq!(count(&out, |o| matches!(o, Output::Note(n) if n.contains("read again"))), 1);
        assert_eq!(count(&out, |o| matches!(o, Output::GoOn { .. })), 1);
    }

    #[test]
    fn explicit_mode_silence_gives_no_label_and_the_last_press_decides() {
        let mut s = session(Mode::Explicit);
        let out = run(&mut s, 100, |t| {
            Some(match t {
                25 => GOOD,
                33 => BAD,
                35 => GOOD,
                _ => IDLE,
            })
        });
        let labels = labels(&out);
        let valued: Vec<(u64, Option<Judgement>)> =
            labels.iter().filter(|l| l.value.is_some()).map(|l| (l.tick_start, l.value)).collect();
        assert_eq!(valued, vec![(21, Some(Judgement::Good)), (31, Some(Judgement::Good))]);
        assert!(labels.len() > 3);
    }

    #[test]
    fn bad_inputs_keep_theta_and_open_no_window_and_trials_end_on_start() {
        let mut s = session(Mode::NegativeOnly);
        run(&mut s, 30, |_| Some(IDLE));
        let mut out = Vec::new();
        for _ in 0..60 {
            out.extend(s.step(Err("no scan received yet".into()), &[IDLE]));
        }
        assert!(!out.iter().any(|o| matches!(o, Output::Apply(_))));
        assert!(labels(&out).iter().all(|l| l.tick_start <= 30));
        // A failed θ voids the window opened with it.
        let out = run(&mut s, 11, |_| Some(IDLE));
        assert!(out.iter().any(|o| matches!(o, Output::Apply(_))));
        s.apply_failed();
        let out = run(&mut s, 40, |t| Some(if t == 102 { START } else { IDLE }));
        let trials: Vec<&TrialResult> =
            out.iter().filter_map(|o| if let Output::Session(Event::Trial(t)) = o { Some(t) } else { None }).collect();
        assert_eq!(trials.len(), 1);
        assert_eq!((trials[0].trial, trials[0].outcome.outcome.as_str()), (1, "ended"));
        assert!((trials[0].outcome.time_s - 5.1).abs() < 1e-9, "{}", trials[0].outcome.time_s);
        assert!(trials[0].outcome.path_length_m > 0.0);
        assert_eq!(s.trial(), 2);
        let fin = s.finish();
        assert!(matches!(fin.last(), Some(Output::Session(Event::Trial(t))) if t.trial == 2));
        // The window opened with the θ that failed (at tick 101) has no label; the one before does.
        let all: Vec<LabelMade> = labels(&out).into_iter().chain(labels(&fin)).collect();
        let value_at = |t: u64| all.iter().find(|l| l.tick_start == t).map(|l| l.value);
        assert_eq!(value_at(101), Some(None));
        assert_eq!(value_at(91), Some(Some(Judgement::Good)));
    }
}
