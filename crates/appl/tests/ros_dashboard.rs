//! `appl ros teach --dashboard` against real ROS 1 (issue 17): a roscore of the test's own,
//! `appl ros sim`, `appl ros teach --dashboard 127.0.0.1:0` and a scripted rospy joystick; a
//! WebSocket client reads the dashboard as the page does and checks, live, that
//! - the hello is the robot mode's (read-only, θ's names, the joystick);
//! - frames come at about 10 Hz with the scan on the models' 720 beams, the pose, the plan and g,
//!   before the joystick is heard (paused, waiting for it), while teaching and while paused;
//! - the θ a frame shows as applied is what the sim's dynamic_reconfigure servers hold (asked
//!   with the stock Python client) and every θ shown was one the sim applied;
//! - the labelled-window counts rise while the joystick talks, bad ones after B presses, and
//!   the presses are listed; the counts are the session log's;
//! - the joystick falling silent shows `paused` with the reason, and the frames go on;
//! - anything a tab sends is refused as read-only, and a tab that never reads stalls nothing;
//! - Ctrl-C shows `stopped` and the model's save.
//!
//! Then, where headless Chromium and playwright-core are installed (as for `tests/browser.rs`),
//! `e2e/dashboard.mjs` loads the page and checks that the scan is drawn and no teaching control
//! is offered.
//!
//! Needs what `tests/ros.rs` needs (Debian's ros-core, python3-rospy,
//! python3-dynamic-reconfigure, the message packages) and `--features ros`; without ROS it says
//! why and passes, except under `APPL_REQUIRE_ROS=1`, where it fails (and without the browser
//! under `APPL_REQUIRE_BROWSER=1`).
#![cfg(feature = "ros")]

#[allow(dead_code)]
#[path = "support/ws.rs"]
mod ws;

#[path = "support/browser.rs"]
mod browser_support;
#[allow(dead_code)]
#[path = "support/ros.rs"]
mod ros_support;

use ros_support::{Master, Proc, missing, python3};
use serde_json::{Value, json};
use std::time::{Duration, Instant};
use ws::Ws;

fn appl() -> &'static str {
    env!("CARGO_BIN_EXE_appl")
}

/// A dashboard tab: keeps every message it reads.
struct Tab {
    ws: Ws,
    seq: u64,
    hello: Value,
    frames: Vec<(Instant, Value)>,
    labels: Vec<Value>,
    errors: Vec<Value>,
    saved: Vec<Value>,
    closed: bool,
}

impl Tab {
    fn connect(addr: &str) -> Tab {
        let ws = Ws::connect(addr).expect("the tab connects");
        let mut t = Tab {
            ws,
            seq: 0,
            hello: Value::Null,
            frames: Vec::new(),
            labels: Vec::new(),
            errors: Vec::new(),
            saved: Vec::new(),
            closed: false,
        };
        t.until("the hello", Duration::from_secs(10), |t| !t.hello.is_null());
        t
    }

    fn send(&mut self, mut msg: Value) -> u64 {
        self.seq += 1;
        msg["seq"] = json!(self.seq);
        self.ws.send_text(&msg.to_string()).expect("the tab sends");
        self.seq
    }

    /// Reads for at most `d`.
    fn read_for(&mut self, d: Duration) {
        let end = Instant::now() + d;
        while !self.closed {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return;
            }
            match self.ws.recv_text(left) {
                Ok(Some(text)) => {
                    let v: Value = serde_json::from_str(&text).expect("the server sends JSON");
                    match v["type"].as_str().unwrap_or("") {
                        "hello" => self.hello = v,
                        "frame" => self.frames.push((Instant::now(), v)),
                        "label" => self.labels.push(v),
                        "error" => self.errors.push(v),
                        "saved" => self.saved.push(v),
                        _ => {}
                    }
                }
                Ok(None) => return,
                Err(_) => self.closed = true,
            }
        }
    }

    /// Reads until `done`, failing after `limit`.
    fn until(&mut self, what: &str, limit: Duration, done: impl Fn(&Tab) -> bool) {
        let start = Instant::now();
        while !done(self) {
            assert!(!self.closed, "the dashboard closed before {what}");
            assert!(start.elapsed() < limit, "no {what} within {limit:?}; last frame {:?}", self.last());
            self.read_for(Duration::from_millis(100));
        }
    }

    fn last(&self) -> Option<&Value> {
        self.frames.last().map(|(_, f)| f)
    }
}

/// A joystick as joy_node publishes it (20 Hz, an Xbox pad's 11 buttons): B held for 0.2 s at
/// 2, 5 and 8 s, then the publisher ends (silence: the joystick gone).
const JOY: &str = r#"
import time
import rospy
from sensor_msgs.msg import Joy
rospy.init_node("appl_test_joy", anonymous=True)
pub = rospy.Publisher("/bluetooth_teleop/joy", Joy, queue_size=10)
deadline = time.time() + 30
while pub.get_num_connections() == 0 and time.time() < deadline:
    time.sleep(0.1)
idle = [0] * 11
bad = list(idle); bad[1] = 1
print("TALKING", flush=True)
start = time.time()
while time.time() - start < 11.0 and not rospy.is_shutdown():
    t = time.time() - start
    m = Joy()
    m.header.stamp = rospy.Time.now()
    m.axes = [0.0] * 8
    m.buttons = bad if any(p <= t < p + 0.2 for p in (2.0, 5.0, 8.0)) else idle
    pub.publish(m)
    time.sleep(0.05)
print("DONE", flush=True)
"#;

/// What the sim's reconfigure servers hold now, as the stock client reads it.
const READ_BACK: &str = r#"
import json
import rospy
from dynamic_reconfigure.client import Client
rospy.init_node("appl_dash_check", anonymous=True)
p = Client("/move_base/TrajectoryPlannerROS", timeout=30).get_configuration(timeout=30)
r = Client("/move_base/local_costmap/inflater_layer", timeout=30).get_configuration(timeout=30)
g = Client("/move_base/global_costmap/inflater_layer", timeout=30).get_configuration(timeout=30)
keys = ["max_vel_x", "max_vel_theta", "vx_samples", "vtheta_samples", "occdist_scale", "path_distance_bias", "goal_distance_bias"]
out = {k: p[k] for k in keys}
out["inflation_radius"] = r["inflation_radius"]
out["global_inflation_radius"] = g["inflation_radius"]
print("RESULT " + json.dumps(out), flush=True)
"#;

/// `name=value,…` of the sim's `θ now …` lines.
fn sim_thetas(sim: &Proc) -> Vec<Vec<(String, f64)>> {
    sim.lines()
        .iter()
        .filter_map(|l| l.strip_prefix("θ now "))
        .map(|rest| {
            rest.split(',')
                .filter_map(|kv| kv.split_once('='))
                .map(|(k, v)| (k.to_string(), v.parse::<f64>().unwrap()))
                .collect()
        })
        .collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * (1.0 + a.abs().max(b.abs()))
}

fn theta_of(frame: &Value) -> Option<Vec<f64>> {
    let t = frame["applied"]["theta"].as_array()?;
    Some(t.iter().map(|v| v.as_f64().unwrap()).collect())
}

fn count(frame: &Value, level: &str) -> u64 {
    frame["labels"][level].as_u64().unwrap()
}

#[test]
fn the_dashboard_shows_the_robot_session_live_read_only_and_never_stalls_the_robot() {
    if let Some(why) = missing() {
        assert!(std::env::var_os("APPL_REQUIRE_ROS").is_none(), "APPL_REQUIRE_ROS is set but {why}");
        eprintln!("skipping the ROS test: {why}");
        return;
    }
    let master = Master::start("ros-dash");
    let mut sim =
        master.spawn_named("appl ros sim", appl(), &["ros", "sim", "--world", "barn:42", "--seed", "0", "--linger"]);
    sim.wait_for("the sim's ready line", Duration::from_secs(60), |l| l.starts_with("ready:"));
    let session = master.dir.join("dash-session");
    let mut teach = master.spawn_named(
        "appl ros teach",
        appl(),
        &["ros", "teach", "--out", session.to_str().unwrap(), "--seed", "4", "--dashboard", "127.0.0.1:0"],
    );
    let line = teach.wait_for("the dashboard's address", Duration::from_secs(60), |l| l.starts_with("dashboard: "));
    let addr = line.strip_prefix("dashboard: http://").unwrap().split('/').next().unwrap().to_string();
    teach.wait_for("teach's ready line", Duration::from_secs(60), |l| l.starts_with("ready:"));
    let all = |teach: &Proc, sim: &Proc| format!("{}\n{}", teach.text(), sim.text());

    // A tab that never reads a byte: its queue fills and it loses frames; nobody else notices.
    let stalled = Ws::connect(&addr).expect("the stalled tab connects");
    stalled.stream.set_read_timeout(None).unwrap();

    let mut tab = Tab::connect(&addr);
    let s = &tab.hello["session"];
    assert_eq!(tab.hello["role"], "dashboard", "{}", tab.hello);
    assert_eq!(s["robot"], true);
    assert_eq!(s["world"], "robot");
    assert_eq!(s["node"], "/appl_teach");
    assert_eq!(s["mode"], "negative-only");
    assert_eq!(s["joystick"]["topic"], "/bluetooth_teleop/joy");
    assert_eq!(s["scan"]["beams"], 720);
    let params: Vec<String> = s["params"].as_array().unwrap().iter().map(|p| p.as_str().unwrap().to_string()).collect();
    assert_eq!(params.len(), 8);
    assert_eq!(params[0], "max_vel_x");
    assert!(tab.hello["message"].as_str().unwrap().contains("Read-only"));

    // Before the joystick is heard: the robot is shown, teaching waits for it.
    tab.until("a frame with the scan", Duration::from_secs(20), |t| {
        t.last().is_some_and(|f| f["scan"].as_array().is_some_and(|s| s.len() == 720))
    });
    let f = tab.last().unwrap().clone();
    assert_eq!(f["state"], "paused", "{f}");
    assert!(f["reason"].as_str().unwrap().contains("waiting for the joystick"), "{f}");
    assert!(f["applied"].is_null(), "no θ before teaching starts: {f}");
    assert!(f["pose"].as_array().is_some_and(|p| p.len() == 3), "{f}");
    assert!(f["plan"].as_array().unwrap().len() >= 2, "{f}");
    assert!(f["goal_direction"].is_f64(), "{f}");
    let returns = f["scan"].as_array().unwrap().iter().filter(|r| r.is_f64()).count();
    assert!(returns > 100, "barn:42 has obstacles in view: {returns} returns");

    // Read-only: a control is refused with the reason; the page's heartbeat is ignored.
    let seq = tab.send(json!({"type": "attention", "visible": true, "focused": true, "gamepad": "none"}));
    let control = tab.send(json!({"type": "control", "action": "start"}));
    tab.until("the refusal", Duration::from_secs(5), |t| !t.errors.is_empty());
    tab.read_for(Duration::from_millis(300));
    assert_eq!(tab.errors.len(), 1, "{:?}", tab.errors);
    assert_eq!(tab.errors[0]["seq"], control, "{:?} (the heartbeat was seq {seq})", tab.errors);
    assert!(tab.errors[0]["message"].as_str().unwrap().contains("read-only dashboard"), "{:?}", tab.errors);

    // The joystick talks for 11 s with three B presses, then goes.
    let joy = master.spawn_named("rospy Joy publisher", python3(), &["-c", JOY]);
    tab.until("teaching", Duration::from_secs(40), |t| t.last().is_some_and(|f| f["state"] == "teaching"));
    let teaching_from = tab.frames.len() - 1;
    let start = Instant::now();
    while joy.find(|l| l == "DONE").is_none() {
        assert!(start.elapsed() < Duration::from_secs(60), "the joystick script did not end\n{}", joy.text());
        tab.read_for(Duration::from_millis(200));
    }
    tab.until("the pause", Duration::from_secs(15), |t| {
        t.last().is_some_and(|f| {
            f["state"] == "paused" && f["reason"].as_str().is_some_and(|r| r.contains("stopped publishing"))
        })
    });
    let paused_at = tab.frames.len() - 1;
    // Frames go on while paused.
    tab.read_for(Duration::from_secs(2));
    let paused = tab.last().unwrap().clone();
    assert_eq!(paused["state"], "paused", "{paused}\n{}", all(&teach, &sim));
    assert!(paused["tick"].as_u64() > tab.frames[paused_at].1["tick"].as_u64());
    assert_eq!(paused["scan"].as_array().unwrap().len(), 720);

    let teaching: Vec<&Value> =
        tab.frames[teaching_from..paused_at].iter().map(|(_, f)| f).filter(|f| f["state"] == "teaching").collect();
    assert!(teaching.len() > 50, "{} teaching frames", teaching.len());
    // The counts rise while the joystick talks: silence is good, the presses are bad.
    let (first, last) = (teaching[0], *teaching.last().unwrap());
    assert!(
        count(last, "good") >= count(first, "good") + 10,
        "good {} → {}",
        count(first, "good"),
        count(last, "good")
    );
    assert!(count(&paused, "bad") >= 2, "{paused}\n{}", all(&teach, &sim));
    assert!(teaching.windows(2).all(|w| count(w[1], "good") >= count(w[0], "good")));
    let presses = paused["presses"].as_array().unwrap();
    assert!(presses.iter().filter(|p| p["value"] == "bad").count() >= 2, "{paused}");
    assert!(tab.labels.iter().filter(|l| l["value"] == "good").count() >= 10, "label messages: {}", tab.labels.len());
    assert!(paused["learner"]["samples"].as_u64().unwrap() >= 10, "{paused}");
    // Frames come about 10 times a second, also with a tab that reads nothing.
    let times: Vec<f64> = tab.frames.iter().map(|(_, f)| f["time"].as_f64().unwrap()).collect();
    let span = times.last().unwrap() - times[0];
    assert!(times.len() as f64 >= 7.0 * span, "{} frames in {span:.1} s", times.len());
    let gap = times.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(gap < 1.0, "a gap of {gap:.2} s between frames\n{}", all(&teach, &sim));

    // The θ shown is what the robot's servers hold (it stays while paused) ...
    let shown = theta_of(&paused).expect("a θ was applied while teaching");
    assert!(paused["applied"]["at"].as_f64().unwrap() > 0.0);
    let mut check = master.spawn_named("dynamic_reconfigure client", python3(), &["-c", READ_BACK]);
    let line = check.wait_for("the servers' values", Duration::from_secs(60), |l| l.starts_with("RESULT "));
    let held: Value = serde_json::from_str(line.strip_prefix("RESULT ").unwrap()).unwrap();
    for (name, value) in params.iter().zip(&shown) {
        let on_robot = held[name.as_str()].as_f64().unwrap();
        assert!(close(on_robot, *value), "{name}: the dashboard shows {value}, the robot holds {on_robot}\n{held}");
    }
    assert!(close(held["global_inflation_radius"].as_f64().unwrap(), shown[7]), "{held}");
    // ... and every θ it showed was one the sim applied.
    let applied_on_sim = sim_thetas(&sim);
    let mut distinct: Vec<Vec<f64>> = tab.frames.iter().filter_map(|(_, f)| theta_of(f)).collect();
    distinct.dedup();
    assert!(!distinct.is_empty());
    for theta in &distinct {
        let found = applied_on_sim
            .iter()
            .any(|line| params.iter().zip(theta).all(|(n, v)| line.iter().any(|(k, x)| k == n && close(*x, *v))));
        assert!(found, "θ {theta:?} shown but the sim never held it\n{}", sim.text());
    }

    // In a real browser, where there is one: the scan is drawn and no teaching control is offered.
    browser_check(&addr);

    // Ctrl-C: the trial is logged, the model saved, and the tabs see both.
    teach.interrupt();
    tab.until("the stopped frame and the save", Duration::from_secs(60), |t| {
        !t.saved.is_empty() && t.last().is_some_and(|f| f["state"] == "stopped")
    });
    let stopped = tab.last().unwrap().clone();
    assert!(tab.saved[0]["path"].as_str().unwrap().ends_with("model.json"), "{:?}", tab.saved);
    assert!(tab.saved[0]["error"].is_null(), "{:?}", tab.saved);
    assert_eq!(stopped["saves"]["count"], 1, "{stopped}");
    assert_eq!(stopped["trials"], 1, "{stopped}");
    teach.wait_for("teach's last line", Duration::from_secs(30), |l| l.contains(" stopped: "));
    let status = teach.child.wait().unwrap();
    assert!(status.success(), "{status}\n{}", all(&teach, &sim));
    // The counts are the log's.
    let log: Vec<Value> = std::fs::read_to_string(session.join("session.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let labelled = |v: &str| log.iter().filter(|l| l["kind"] == "label" && l["value"] == v).count() as u64;
    assert_eq!((count(&stopped, "good"), count(&stopped, "bad")), (labelled("good"), labelled("bad")), "{stopped}");
    let unlabelled = log.iter().filter(|l| l["kind"] == "label" && l["value"].is_null()).count() as u64;
    assert_eq!(count(&stopped, "unlabelled"), unlabelled);
    let text = all(&teach, &sim);
    assert!(!text.contains("panicked"), "{text}");
    drop(stalled);
}

/// `node e2e/dashboard.mjs URL` in Debian's headless Chromium, if it is installed.
fn browser_check(addr: &str) {
    browser_support::run_e2e("dashboard.mjs", &[&format!("http://{addr}/")], &[], "e2e: dashboard passed");
}
