//! The robot dashboard: the teaching page in a read-only robot mode, for `appl ros teach
//! --dashboard ADDR`. The robot loop fills these messages (what the robot sees and does, how
//! teaching stands, what the learner has done) and hands them to [`crate::server::spawn_dashboard`],
//! whose thread fans them out to the tabs as the teaching server does: bounded queues, a tab
//! that does not read loses messages, and the robot loop never waits.
//!
//! Server → page, on the same WebSocket (`/ws`) and in the same JSON shapes as the browser
//! session where they fit:
//! - `hello` with `role: "dashboard"` and `session` = [`RobotInfo`] (`robot: true`);
//! - `frame` = [`RobotFrame`] (≤ [`FRAME_HZ`] a second, also while teaching is paused);
//! - `label` and `trial` as the browser session sends them; `saved` with the path (and `error`
//!   when a save failed).
//!
//! The page sends nothing in this mode; anything it (or any client) sends gets an `error` reply
//! saying the dashboard is read-only.

use crate::protocol::{Judgement, Mode};
use crate::session::TrialResult;
use appl_learn::policy::Method;
use appl_nav::params::{DIM, ParamSet};
use serde::Serialize;

/// Frames sent per second at most (the robot loop runs at 20 Hz).
pub const FRAME_HZ: f64 = 10.0;
/// Presses a frame lists (the newest).
pub const RECENT_PRESSES: usize = 8;

/// What every tab is told once (`hello.session`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RobotInfo {
    /// Always true: the page switches to its robot mode on it.
    pub robot: bool,
    /// [`crate::windows::ROBOT_WORLD`].
    pub world: String,
    /// The ROS node, e.g. `/appl_teach`.
    pub node: String,
    pub method: Method,
    pub mode: Mode,
    pub explore_rate: f64,
    /// The session directory and its log.
    pub dir: String,
    pub log: String,
    /// θ's parameter names, in the order of [`AppliedView::theta`].
    pub params: Vec<&'static str>,
    pub library: Vec<ParamSet>,
    /// The Jackal's footprint in base_link: boxes (centre x, centre y, half x, half y), m.
    pub footprint: Vec<[f64; 4]>,
    /// The beams of [`RobotFrame::scan`] (the models' layout).
    pub scan: ScanLayout,
    pub topics: Topics,
    pub joystick: JoystickInfo,
    pub frame_hz: f64,
    /// The trials so far (the resumed session's and this run's, updated by `trial` messages).
    pub trials: Vec<TrialResult>,
    /// Always empty: a robot session does not deploy from the page.
    pub deploys: Vec<serde_json::Value>,
}

/// Where beam `i` of a scan points: `angle_min + i·(angle_max − angle_min)/(beams − 1)` in the
/// laser frame, mounted at `mount` (x, y, yaw) in base_link.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ScanLayout {
    pub beams: usize,
    pub angle_min: f64,
    pub angle_max: f64,
    /// The laser's own limit, m.
    pub range_max: f64,
    /// What the networks see of it, m (nearer returns matter; the page draws up to this).
    pub clip: f64,
    pub mount: [f64; 3],
}

/// The topics the node reads.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Topics {
    pub scan: String,
    pub plan: String,
    pub odometry: String,
}

/// The teacher's joystick.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct JoystickInfo {
    pub topic: String,
    pub good: usize,
    pub bad: usize,
    pub next_trial: usize,
    pub timeout_s: f64,
}

/// One moment of the robot session.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RobotFrame {
    /// The session's tick (20 Hz; a resumed session goes on from its log).
    pub tick: u64,
    /// Seconds since the node started.
    pub time: f64,
    pub trial: u64,
    /// Seconds into the trial.
    pub trial_s: f64,
    /// `teaching`, `paused` or `stopped`.
    pub state: &'static str,
    /// Why teaching is paused (or stopped).
    pub reason: Option<String>,
    pub mode: Mode,
    /// Why the robot's inputs cannot be used now (θ stays, no window opens), if they cannot.
    pub inputs: Option<String>,
    /// Odometry pose (x, y, yaw) in the plan's frame, when there is an observation.
    pub pose: Option<[f64; 3]>,
    /// v (m/s), ω (rad/s).
    pub velocity: Option<[f64; 2]>,
    /// The scan on the models' beams ([`RobotInfo::scan`]), m to the millimetre; null = no
    /// return; empty when there is no observation.
    pub scan: Vec<f32>,
    /// The plan the local planner follows, in the odometry frame (at most [`MAX_PLAN_POINTS`]).
    pub plan: Vec<[f32; 2]>,
    /// The local goal direction g in the robot frame, rad.
    pub goal_direction: Option<f64>,
    /// The θ in force: the last one every Reconfigure call accepted (null before the first).
    pub applied: Option<AppliedView>,
    /// The last θ sent did not reach every server (its half-second gets no label).
    pub apply_error: Option<String>,
    pub labels: LabelCounts,
    /// The newest presses, oldest first.
    pub presses: Vec<PressView>,
    pub learner: LearnerView,
    /// Trials ended so far (this run's and a resumed session's).
    pub trials: usize,
    pub saves: SavesView,
}

/// At most this many plan points go in a frame (evenly thinned, the last kept).
pub const MAX_PLAN_POINTS: usize = 200;

/// The θ applied.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AppliedView {
    /// Library index (discrete APPLE), or null.
    pub set: Option<usize>,
    pub set_name: String,
    pub theta: [f64; DIM],
    /// A random exploration pick.
    pub exploring: bool,
    /// When it was applied, s since the node started.
    pub at: f64,
}

/// Labelled windows by feedback level, and those that got none.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct LabelCounts {
    pub good: u64,
    pub bad: u64,
    /// Half-seconds that got no label (explicit-mode silence, the joystick unheard, a failed θ).
    pub unlabelled: u64,
}

/// A press of the teacher's joystick.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PressView {
    /// s since the node started.
    pub time: f64,
    pub tick: u64,
    pub window: u64,
    pub value: Judgement,
    /// False when the window it fell in was cut short.
    pub counted: bool,
}

/// The online learner.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LearnerView {
    pub samples: usize,
    pub updates: u64,
    /// Mean loss of the last updates; null before the first.
    pub loss: Option<f32>,
}

/// The model's checkpoints in this run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SavesView {
    /// Successful saves.
    pub count: u64,
    pub last: Option<SaveView>,
}

/// One save, or a failed one.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SaveView {
    pub time: f64,
    pub path: String,
    pub error: Option<String>,
}

/// What the robot loop publishes.
#[derive(Clone, Debug)]
pub enum Update {
    Frame(Box<RobotFrame>),
    Label(crate::session::LabelMade),
    Trial(TrialResult),
    Saved(SaveView),
}

/// `points` thinned evenly to at most `max`, keeping the first and the last.
pub fn thin<T: Copy>(points: &[T], max: usize) -> Vec<T> {
    if points.len() <= max {
        return points.to_vec();
    }
    if max < 2 {
        return points.last().into_iter().take(max).copied().collect();
    }
    let step = (points.len() - 1) as f64 / (max - 1) as f64;
    (0..max).map(|i| points[((i as f64 * step).round() as usize).min(points.len() - 1)]).collect()
}

/// A range as a frame carries it: to the millimetre, ∞ (no return) as is (null in JSON).
pub fn range_mm(r: f32) -> f32 {
    if r.is_finite() { (r * 1000.0).round() / 1000.0 } else { f32::INFINITY }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_keeps_the_ends_and_the_bound() {
        let v: Vec<u32> = (0..1000).collect();
        let t = thin(&v, MAX_PLAN_POINTS);
        assert_eq!(t.len(), MAX_PLAN_POINTS);
        assert_eq!((t[0], *t.last().unwrap()), (0, 999));
        assert!(t.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(thin(&v[..5], 200), vec![0, 1, 2, 3, 4]);
        assert_eq!(thin::<u32>(&[], 200), Vec::<u32>::new());
    }

    #[test]
    fn ranges_go_to_the_millimetre_and_no_return_is_null() {
        assert_eq!(range_mm(2.34567), 2.346);
        let json = serde_json::to_string(&[range_mm(1.0), range_mm(f32::INFINITY), range_mm(f32::NAN)]).unwrap();
        assert_eq!(json, "[1.0,null,null]");
    }
}
