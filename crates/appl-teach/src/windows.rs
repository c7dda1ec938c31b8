//! The feedback windows and the θ picks of a teaching session, with no simulator, clock or
//! transport: the browser session ([`crate::session`]) and the robot session (`appl ros teach`,
//! crates/appl-ros) both cut their drives into the same half-second windows, label them by the
//! same rules and pick θ the same way.
//!
//! A window is opened every [`crate::session::WINDOW_TICKS`] controller periods of a drive with
//! the observation and θ of its start; it grows tick by tick and closes after its tenth. A
//! press names a tick and counts for the window with `start < tick ≤ end`. A closed window is
//! labelled once its grace has passed (or when the drive ends): negative-only mode — bad if it
//! holds a `bad` press, good otherwise; explicit mode — the last press, or none. A window a
//! pause cut into (void) gets no label in either mode.

use crate::protocol::{Judgement, Mode};
use crate::session::{Ack, LabelMade};
use appl_learn::dataset::{Action, Sample};
use appl_learn::feedback::FeedbackScale;
use appl_learn::observation::CompactObservation;
use appl_learn::policy::{Explore, Policy};
use appl_learn::record::LoggedSample;
use appl_nav::params::{DIM, ParamSet};
use rand::Rng;
use std::collections::VecDeque;

/// The world name a robot session's log lines carry (`appl ros teach`): no world to simulate.
pub const ROBOT_WORLD: &str = "robot";

/// A half-second of a drive, collecting presses until it is labelled.
#[derive(Clone, Debug)]
pub struct Window {
    pub index: u64,
    pub trial: u64,
    pub start_tick: u64,
    /// Exclusive; grows while the window is open.
    pub end_tick: u64,
    pub closed: bool,
    pub void: bool,
    /// The drive's time at the window's start, s (logged with the sample).
    pub time: f64,
    pub obs: CompactObservation,
    pub features: Vec<f32>,
    pub set: Option<usize>,
    pub set_name: String,
    pub action: Action,
    pub exploring: bool,
    pub presses: Vec<Judgement>,
}

/// The θ in force and why.
#[derive(Clone, Debug)]
pub struct Pick {
    pub theta: ParamSet,
    /// Library index (discrete APPLE), or None for a continuous θ.
    pub set: Option<usize>,
    pub action: Action,
    pub exploring: bool,
}

impl Pick {
    /// The library's first set (θ1), before anything has been picked.
    pub fn first(library: &[ParamSet]) -> Pick {
        Pick { theta: library[0].clone(), set: Some(0), action: Action::Set(0), exploring: false }
    }
}

/// A teaching pick for features `x`: a uniformly random set (discrete) or box point
/// (continuous) with probability `explore_rate`, else the policy's own choice (its training
/// mode when `teaching`, its deployment choice otherwise). The three draws happen every call,
/// so the exploration stream is the same whatever the network says.
pub fn pick(
    policy: &Policy,
    x: &[f32],
    library: &[ParamSet],
    explore_rate: f64,
    teaching: bool,
    rng: &mut impl Rng,
) -> Pick {
    let explore = rng.random::<f64>() < explore_rate && teaching;
    let random_set = rng.random_range(0..library.len());
    let random_box: [f32; DIM] = std::array::from_fn(|_| rng.random_range(-1.0f32..=1.0));
    let mode = if teaching { Explore::Train { epsilon: 0.0 } } else { Explore::None };
    let action = match (policy, explore) {
        (Policy::Discrete(_), true) => Action::Set(random_set as u16),
        (_, true) => Action::Theta(random_box),
        (p, false) => p.act(x, mode, rng).unwrap_or(Action::Set(0)),
    };
    let (theta, action) = policy.apply(action, library);
    let set = match action {
        Action::Set(k) => Some(k as usize),
        Action::Theta(_) => None,
    };
    Pick { theta, set, action, exploring: explore }
}

/// The open and waiting windows of a drive.
#[derive(Clone, Debug, Default)]
pub struct Windows {
    queue: VecDeque<Window>,
    next: u64,
}

impl Windows {
    /// `next` is the index the next window gets (a resumed session goes on counting).
    pub fn new(next: u64) -> Windows {
        Windows { queue: VecDeque::new(), next }
    }

    /// The index the next window will get.
    pub fn next_index(&self) -> u64 {
        self.next
    }

    /// Opens a window at `tick` for what is observed and in force there.
    pub fn open(
        &mut self,
        trial: u64,
        tick: u64,
        time: f64,
        obs: CompactObservation,
        features: Vec<f32>,
        pick: &Pick,
    ) -> u64 {
        let index = self.next;
        self.queue.push_back(Window {
            index,
            trial,
            start_tick: tick,
            end_tick: tick,
            closed: false,
            void: false,
            time,
            obs,
            features,
            set: pick.set,
            set_name: pick.theta.name.clone(),
            action: pick.action,
            exploring: pick.exploring,
            presses: Vec::new(),
        });
        self.next += 1;
        index
    }

    /// The open window (if any) now ends at `tick`; `close` ends it for good.
    pub fn extend(&mut self, tick: u64, close: bool) {
        if let Some(w) = self.queue.back_mut().filter(|w| !w.closed) {
            w.end_tick = tick;
            if close {
                w.closed = true;
            }
        }
    }

    /// Closes the open window where it is (a drive stops mid-window).
    pub fn close_open(&mut self) {
        if let Some(w) = self.queue.back_mut() {
            w.closed = true;
        }
    }

    /// The window a pause cuts into gets no label.
    pub fn void_open(&mut self) {
        if let Some(w) = self.queue.back_mut().filter(|w| !w.closed) {
            w.void = true;
        }
    }

    /// Every window still waiting that goes on past `tick` gets no label (nobody is known to
    /// have been watching after it).
    pub fn void_after(&mut self, tick: u64) {
        for w in self.queue.iter_mut().filter(|w| w.end_tick > tick || !w.closed) {
            w.void = true;
        }
    }

    /// Whether a window is open (not yet closed).
    pub fn is_open(&self) -> bool {
        self.queue.back().is_some_and(|w| !w.closed)
    }

    pub fn clear(&mut self) {
        self.queue.clear();
    }

    /// A press for the window holding `tick` (`start < tick ≤ end`).
    pub fn press(&mut self, tick: u64, value: Judgement) -> Result<Ack, String> {
        let Some(w) = self.queue.iter_mut().find(|w| w.start_tick < tick && tick <= w.end_tick) else {
            return Err(format!("tick {tick} is too late: its half-second has already been labelled"));
        };
        w.presses.push(value);
        Ok(Ack { tick, window: w.index, value, counted: !w.void })
    }

    /// The windows due for their label at `tick`, oldest first: closed ones whose `grace` has
    /// passed, or all of them when `all` (the drive ended). Windows that never grew are dropped.
    pub fn due(&mut self, tick: u64, grace: u64, all: bool) -> Vec<Window> {
        let mut out = Vec::new();
        while let Some(w) = self.queue.front() {
            let due = w.closed && tick >= w.end_tick + grace;
            if !(due || all) {
                break;
            }
            let w = self.queue.pop_front().expect("a window");
            if w.end_tick != w.start_tick {
                out.push(w);
            }
        }
        out
    }
}

/// The label of a window's presses: see the module's rules.
pub fn judge(mode: Mode, presses: &[Judgement], void: bool) -> Option<Judgement> {
    if void {
        return None;
    }
    match mode {
        Mode::NegativeOnly => Some(if presses.contains(&Judgement::Bad) { Judgement::Bad } else { Judgement::Good }),
        Mode::Explicit => presses.last().copied(),
    }
}

/// A labelled window: what the log and the page show, and what the learner gets.
#[derive(Clone, Debug)]
pub struct Labelled {
    pub value: Option<Judgement>,
    pub made: LabelMade,
    /// The `sample` log line (feedback null when there is no label).
    pub logged: LoggedSample,
    /// The learner's sample, when there is a label.
    pub sample: Option<Sample>,
}

/// Labels `w` under `mode`; `scale`'s two halves stand for bad and good.
pub fn label(w: Window, mode: Mode, scale: &FeedbackScale, world: &str) -> Labelled {
    let value = judge(mode, &w.presses, w.void);
    let level = value.map(|v| if v == Judgement::Good { 1u16 } else { 0 });
    let feedback = level.map(|l| scale.level_value(l as usize, 2));
    let sample = match (level, feedback) {
        (Some(level), Some(value)) => Some(Sample { obs: w.obs.clone(), action: w.action, value, level }),
        _ => None,
    };
    let logged_sample = Sample { obs: w.obs, action: w.action, value: feedback.unwrap_or(0.0), level: 0 };
    let mut logged = LoggedSample::new(w.trial, w.time, world, &logged_sample);
    logged.feedback = feedback;
    let made = LabelMade {
        window: w.index,
        trial: w.trial,
        tick_start: w.start_tick,
        tick_end: w.end_tick,
        set: w.set,
        set_name: w.set_name,
        value,
        presses: w.presses.len(),
        exploring: w.exploring,
    };
    Labelled { value, made, logged, sample }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs() -> CompactObservation {
        CompactObservation { ranges_mm: vec![1000; 4], goal_direction: 0.1 }
    }

    fn windows_of(n: u64) -> Windows {
        let lib = vec![ParamSet::default_dwa()];
        let mut w = Windows::new(5);
        for k in 0..n {
            w.open(1, k * 10, k as f64 * 0.5, obs(), vec![0.0; 4], &Pick::first(&lib));
            for t in 1..=10 {
                w.extend(k * 10 + t, t == 10);
            }
        }
        w
    }

    #[test]
    fn presses_go_to_the_window_holding_their_tick_and_labels_wait_for_the_grace() {
        let mut w = windows_of(2);
        assert_eq!(w.press(10, Judgement::Bad).unwrap().window, 5);
        assert_eq!(w.press(11, Judgement::Bad).unwrap().window, 6);
        assert!(w.press(0, Judgement::Bad).is_err(), "tick 0 is in no window");
        assert!(w.due(29, 20, false).is_empty());
        let first = w.due(30, 20, false);
        assert_eq!(first.iter().map(|w| w.index).collect::<Vec<_>>(), vec![5]);
        assert!(w.press(10, Judgement::Bad).is_err(), "labelled already");
        assert_eq!(w.due(30, 20, true).len(), 1);
        assert_eq!(w.next_index(), 7);
    }

    #[test]
    fn negative_only_silence_is_good_explicit_silence_is_nothing_void_is_nothing() {
        use Judgement::*;
        assert_eq!(judge(Mode::NegativeOnly, &[], false), Some(Good));
        assert_eq!(judge(Mode::NegativeOnly, &[Bad], false), Some(Bad));
        assert_eq!(judge(Mode::NegativeOnly, &[], true), None);
        assert_eq!(judge(Mode::Explicit, &[], false), None);
        assert_eq!(judge(Mode::Explicit, &[Bad, Good], false), Some(Good));
        assert_eq!(judge(Mode::Explicit, &[Good], true), None);
        let mut w = windows_of(1);
        w.void_open();
        let w0 = w.due(0, 0, true).remove(0);
        assert!(!w0.void, "the window had closed before the pause");
        let mut w = windows_of(0);
        w.open(1, 0, 0.0, obs(), vec![0.0; 4], &Pick::first(&[ParamSet::default_dwa()]));
        w.extend(3, false);
        w.void_open();
        let l = label(w.due(3, 20, true).remove(0), Mode::NegativeOnly, &FeedbackScale::default(), "robot");
        assert_eq!((l.value, l.sample.is_none(), l.logged.feedback), (None, true, None));
    }

    #[test]
    fn void_after_takes_the_label_from_every_window_going_on_past_the_tick() {
        let mut w = windows_of(3);
        w.void_after(15);
        let due = w.due(100, 20, false);
        assert_eq!(
            due.iter().map(|w| (w.start_tick, w.void)).collect::<Vec<_>>(),
            vec![(0, false), (10, true), (20, true)]
        );
    }
}
