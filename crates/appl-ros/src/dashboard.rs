//! What the robot dashboard (`appl ros teach --dashboard ADDR`) shows, built without I/O: the
//! transport feeds [`DashboardState`] the [`Output`]s of [`RobotTeach::step`], the θ calls that
//! succeeded or failed and the saves, and asks it for a [`RobotFrame`] of the session and of
//! what the robot sees ([`RobotView`]) now and then. The frames go to
//! [`appl_teach::server::spawn_dashboard`], which fans them out to the browser tabs.

use crate::decide::Observed;
use crate::teach::{Output, RobotTeach, TICK_S};
use appl_teach::dashboard::{
    AppliedView, LabelCounts, LearnerView, MAX_PLAN_POINTS, PressView, RobotFrame, SaveView, SavesView, range_mm, thin,
};
use appl_teach::session::Event;
use std::collections::VecDeque;

pub use appl_teach::dashboard::RECENT_PRESSES;

/// What the robot sees now: its observation (or why there is none) and the plan it follows.
#[derive(Clone, Copy, Debug)]
pub struct RobotView<'a> {
    pub observed: Result<&'a Observed, &'a str>,
    /// The received plan's points (x, y) in its frame, whatever its age.
    pub plan: &'a [[f64; 2]],
}

/// The dashboard's memory of the session: what the frames say beyond the session's own state.
#[derive(Clone, Debug)]
pub struct DashboardState {
    reason: Option<String>,
    applied: Option<AppliedView>,
    apply_error: Option<String>,
    unlabelled: u64,
    presses: VecDeque<PressView>,
    saves: SavesView,
    stopped: bool,
}

impl DashboardState {
    /// Before the joystick on `joy_topic` has been heard: teaching waits for it.
    pub fn new(joy_topic: &str) -> DashboardState {
        DashboardState {
            reason: Some(format!("waiting for the joystick (no sensor_msgs/Joy on {joy_topic} yet)")),
            applied: None,
            apply_error: None,
            unlabelled: 0,
            presses: VecDeque::new(),
            saves: SavesView::default(),
            stopped: false,
        }
    }

    /// An output of [`RobotTeach::step`] (or `finish`), at `time` (s since the node started).
    pub fn observe(&mut self, output: &Output, time: f64) {
        match output {
            Output::Pause { reason, .. } => self.reason = Some(reason.clone()),
            Output::GoOn { .. } => self.reason = None,
            Output::Feedback { tick, window, value, counted, .. } => {
                if self.presses.len() == RECENT_PRESSES {
                    self.presses.pop_front();
                }
                self.presses.push_back(PressView {
                    time,
                    tick: *tick,
                    window: *window,
                    value: *value,
                    counted: *counted,
                });
            }
            Output::Session(Event::Label(l)) if l.value.is_none() => self.unlabelled += 1,
            _ => {}
        }
    }

    /// Every Reconfigure call for the session's current pick succeeded at `time`.
    pub fn applied(&mut self, session: &RobotTeach, time: f64) {
        let pick = session.pick();
        self.applied = Some(AppliedView {
            set: pick.set,
            set_name: pick.theta.name.clone(),
            theta: pick.theta.values,
            exploring: pick.exploring,
            at: time,
        });
        self.apply_error = None;
    }

    /// Some Reconfigure call failed: the θ in force is not known to have changed.
    pub fn apply_failed(&mut self, error: String) {
        self.apply_error = Some(error);
    }

    /// The model was saved to `path` (or not: `error`).
    pub fn saved(&mut self, time: f64, path: String, error: Option<String>) -> SaveView {
        if error.is_none() {
            self.saves.count += 1;
        }
        let save = SaveView { time, path, error };
        self.saves.last = Some(save.clone());
        save
    }

    /// The session has ended (Ctrl-C or `--periods`).
    pub fn stopped(&mut self) {
        self.stopped = true;
    }

    /// The frame of `session` with the robot as `view` shows it, at `time`.
    pub fn frame(&self, session: &mut RobotTeach, view: RobotView, time: f64) -> RobotFrame {
        let (state, reason) = if self.stopped {
            ("stopped", Some("the session has ended; everything is saved".to_string()))
        } else if session.running() {
            ("teaching", None)
        } else {
            ("paused", self.reason.clone())
        };
        let (inputs, pose, velocity, scan, goal_direction) = match view.observed {
            Ok(o) => (
                None,
                Some(o.pose),
                Some([o.velocity.v, o.velocity.w]),
                o.ranges.iter().map(|r| range_mm(*r)).collect(),
                Some(o.g),
            ),
            Err(e) => (Some(e.to_string()), None, None, Vec::new(), None),
        };
        let plan: Vec<[f32; 2]> = thin(view.plan, MAX_PLAN_POINTS).iter().map(|p| [p[0] as f32, p[1] as f32]).collect();
        let (good, bad) = session.label_totals();
        let status = session.learner().map(|l| l.status()).unwrap_or_default();
        RobotFrame {
            tick: session.tick(),
            time,
            trial: session.trial(),
            trial_s: session.trial_ticks() as f64 * TICK_S,
            state,
            reason,
            mode: session.mode(),
            inputs,
            pose,
            velocity,
            scan,
            plan,
            goal_direction,
            applied: self.applied.clone(),
            apply_error: self.apply_error.clone(),
            labels: LabelCounts { good, bad, unlabelled: self.unlabelled },
            presses: self.presses.iter().cloned().collect(),
            learner: LearnerView {
                samples: status.samples,
                updates: status.updates,
                loss: status.loss.is_finite().then_some(status.loss),
            },
            trials: session.trials().len(),
            saves: self.saves.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teach::tests::{BAD, IDLE};
    use appl_sim::Twist;
    use appl_teach::protocol::{Judgement, Mode};

    fn session() -> RobotTeach {
        crate::teach::tests::session(Mode::NegativeOnly)
    }

    fn observed(t: u64) -> Observed {
        let mut ranges = vec![2.345_678_f32; 720];
        ranges[0] = f32::INFINITY;
        Observed {
            ranges,
            g: 0.25,
            pose: [t as f64 * 0.01, -1.0, 0.5],
            velocity: Twist::new(0.3, -0.1),
            time: t as f64 * TICK_S,
        }
    }

    /// The transport's part, without ROS: steps the session, tells the dashboard what came
    /// out (every θ applied), and returns the last frame.
    fn run(
        s: &mut RobotTeach,
        d: &mut DashboardState,
        n: u64,
        joy: impl Fn(u64) -> Option<&'static [i32]>,
    ) -> RobotFrame {
        let plan: Vec<[f64; 2]> = (0..500).map(|i| [i as f64 * 0.01, 0.0]).collect();
        let mut last = None;
        for _ in 0..n {
            let t = s.tick() + 1;
            let o = observed(t);
            let msgs: Vec<&[i32]> = joy(t).into_iter().collect();
            let time = t as f64 * TICK_S;
            for out in s.step(Ok(&o), &msgs) {
                d.observe(&out, time);
                if matches!(out, Output::Apply(_)) {
                    d.applied(s, time);
                }
            }
            last = Some(d.frame(s, RobotView { observed: Ok(&o), plan: &plan }, time));
        }
        last.unwrap()
    }

    #[test]
    fn before_the_joystick_is_heard_the_frame_shows_the_robot_and_waits() {
        let mut s = session();
        let mut d = DashboardState::new("/bluetooth_teleop/joy");
        let f = run(&mut s, &mut d, 5, |_| None);
        assert_eq!(f.state, "paused");
        assert_eq!(
            f.reason.as_deref(),
            Some("waiting for the joystick (no sensor_msgs/Joy on /bluetooth_teleop/joy yet)")
        );
        assert_eq!(f.applied, None, "nothing applied before teaching starts");
        assert_eq!(f.scan.len(), 720);
        assert_eq!(f.scan[1], 2.346, "to the millimetre");
        assert_eq!(f.scan[0], f32::INFINITY);
        assert_eq!(f.pose, Some([0.05, -1.0, 0.5]));
        assert_eq!(f.velocity, Some([0.3, -0.1]));
        assert_eq!(f.goal_direction, Some(0.25));
        assert_eq!(f.plan.len(), MAX_PLAN_POINTS);
        assert_eq!((f.plan[0], *f.plan.last().unwrap()), ([0.0, 0.0], [4.99, 0.0]));
        assert_eq!(f.labels, LabelCounts::default());
        assert_eq!((f.tick, f.trial, f.mode), (5, 1, Mode::NegativeOnly));
        // As the page gets it: no return is null, the type is not the frame's business.
        let json = serde_json::to_value(&f).unwrap();
        assert!(json["scan"][0].is_null());
        assert_eq!(json["scan"].as_array().unwrap().len(), 720);
        assert_eq!(json["state"], "paused");
    }

    #[test]
    fn teaching_frames_count_labels_list_presses_and_show_the_theta_applied() {
        let mut s = session();
        let mut d = DashboardState::new("/joy");
        let f = run(&mut s, &mut d, 100, |t| Some(if t == 35 { BAD } else { IDLE }));
        assert_eq!((f.state, f.reason.as_deref()), ("teaching", None));
        let applied = f.applied.clone().expect("θ applied");
        assert_eq!(applied.theta, s.theta().values);
        assert_eq!(applied.set_name, s.theta().name);
        assert_eq!((applied.set, applied.exploring), (s.pick().set, s.pick().exploring));
        assert!(applied.at > 0.0 && applied.at <= f.time);
        let (good, bad) = s.label_totals();
        assert_eq!((f.labels.good, f.labels.bad, f.labels.unlabelled), (good, bad, 0));
        assert_eq!(bad, 1);
        assert!(good >= 6, "{good}");
        assert_eq!(f.presses.len(), 1);
        assert_eq!((f.presses[0].tick, f.presses[0].value, f.presses[0].counted), (35, Judgement::Bad, true));
        assert_eq!(f.learner.samples as u64, good + bad);
        assert!(f.learner.updates > 0, "the inline learner has learned");
        assert!(f.learner.loss.is_some_and(f32::is_finite));
        // More presses than a frame lists: the newest are kept, oldest first.
        let f = run(&mut s, &mut d, 300, |t| Some(if t % 20 == 5 { BAD } else { IDLE }));
        assert_eq!(f.presses.len(), RECENT_PRESSES);
        assert!(f.presses.windows(2).all(|w| w[0].tick < w[1].tick));
        assert_eq!(f.presses.last().unwrap().tick, 385);
        assert_eq!(f.labels.bad, s.label_totals().1);
        assert!(f.labels.bad > 10);
    }

    #[test]
    fn a_silent_joystick_shows_paused_with_the_reason_and_the_unlabelled_windows() {
        let mut s = session();
        let mut d = DashboardState::new("/joy");
        run(&mut s, &mut d, 100, |_| Some(IDLE));
        // Silent from tick 101: paused at 131 (1.5 s).
        let at_pause = run(&mut s, &mut d, 31, |_| None);
        assert_eq!(at_pause.state, "paused");
        let f = run(&mut s, &mut d, 29, |_| None);
        assert_eq!(f.state, "paused");
        assert!(f.reason.as_deref().unwrap().contains("the joystick stopped publishing"), "{:?}", f.reason);
        assert!(f.applied.is_some());
        assert_eq!(f.applied, at_pause.applied, "θ stays while paused");
        assert_eq!(f.scan.len(), 720, "the robot is still shown");
        let f = run(&mut s, &mut d, 60, |_| Some(IDLE));
        assert_eq!((f.state, f.reason), ("teaching", None));
        assert_eq!(f.labels.unlabelled, 4, "the half-seconds the joystick was not heard through");
    }

    #[test]
    fn no_observation_no_scan_and_the_reason_and_saves_and_the_end() {
        let mut s = session();
        let mut d = DashboardState::new("/joy");
        run(&mut s, &mut d, 30, |_| Some(IDLE));
        let f = d.frame(&mut s, RobotView { observed: Err("no scan received yet"), plan: &[] }, 2.0);
        assert_eq!(f.inputs.as_deref(), Some("no scan received yet"));
        assert!(f.scan.is_empty() && f.pose.is_none() && f.velocity.is_none() && f.goal_direction.is_none());
        assert!(f.plan.is_empty());
        d.apply_failed("/move_base/TrajectoryPlannerROS/set_parameters: timed out".into());
        let saved = d.saved(3.0, "dir/model.json".into(), None);
        assert_eq!(saved, SaveView { time: 3.0, path: "dir/model.json".into(), error: None });
        d.saved(4.0, "dir/model.json".into(), Some("disk full".into()));
        d.stopped();
        let f = d.frame(&mut s, RobotView { observed: Err("no scan received yet"), plan: &[] }, 5.0);
        assert_eq!(f.saves.count, 1, "a failed save does not count");
        assert_eq!(f.saves.last.unwrap().error.as_deref(), Some("disk full"));
        assert!(f.apply_error.unwrap().contains("timed out"));
        assert_eq!(f.state, "stopped");
    }
}
