//! `appl ros sim` and `appl ros deploy` against real ROS 1 (issue 17). Each test starts its own
//! roscore on a free loopback port (ROS_MASTER_URI=http://127.0.0.1:PORT, ROS_IP=127.0.0.1) and
//! stops it at the end:
//! - deploy against sim drives an episode to the goal, the sim's planner reconfigured about
//!   every second;
//! - the stock Python `dynamic_reconfigure.client.Client` reconfigures the sim and reads the
//!   values back (clamped as ROS clamps, integers truncated, unknown names refused);
//! - a rospy script's NaN scan, wrong-size scan and empty plan each give deploy one log line,
//!   θ stays as it was, and nothing panics;
//! - `appl ros teach` against the sim with a scripted rospy joystick: B presses become bad
//!   labels, silence good ones, the session log has the browser session's kinds of line, the
//!   joystick falling silent pauses it (one log entry, no θ change, no labels), messages with
//!   too few buttons get one line, and the session's model deploys with `appl run --policy`,
//!   trains with `appl train --from-session` and resumes with `appl ros teach --resume`.
//!
//! Needs Debian's ros-core, python3-rospy, python3-dynamic-reconfigure and the message packages,
//! and the binary built with `--features ros`. Without ROS it says why and passes — except under
//! `APPL_REQUIRE_ROS=1` (set by `.ci/run`, which installs them), where it fails.
#![cfg(feature = "ros")]

#[allow(dead_code)]
#[path = "support/ros.rs"]
mod ros_support;

use ros_support::{Master, Proc, missing, python3};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The tests share 2 cores and each runs a real-time simulator: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn appl() -> &'static str {
    env!("CARGO_BIN_EXE_appl")
}

/// Runs `body` unless ROS is missing; then says why (or fails under APPL_REQUIRE_ROS=1).
fn with_ros(body: impl FnOnce(&Master)) {
    if let Some(why) = missing() {
        assert!(std::env::var_os("APPL_REQUIRE_ROS").is_none(), "APPL_REQUIRE_ROS is set but {why}");
        eprintln!("skipping the ROS test: {why}");
        return;
    }
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let master = Master::start("ros");
    body(&master);
}

fn sim(master: &Master, extra: &[&str]) -> Proc {
    let mut args = vec!["ros", "sim", "--world", "barn:42", "--seed", "0"];
    args.extend(extra);
    let mut p = master.spawn(appl(), &args);
    p.name = "appl ros sim".into();
    p.wait_for("the sim's ready line", Duration::from_secs(60), |l| l.starts_with("ready:"));
    p
}

fn deploy(master: &Master, model: &Path, extra: &[&str]) -> Proc {
    let mut args = vec!["ros", "deploy", "--policy", model.to_str().unwrap()];
    args.extend(extra);
    let mut p = master.spawn(appl(), &args);
    p.name = "appl ros deploy".into();
    p.wait_for("deploy's ready line", Duration::from_secs(60), |l| l.starts_with("ready:"));
    p
}

/// A small discrete APPLE model (what `appl run --policy` takes).
fn model(dir: &Path) -> PathBuf {
    let out = dir.join("model");
    let o = Command::new(appl())
        .args(["train", "--feedback", "20", "--world", "barn:0", "--out", out.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    assert!(o.status.success(), "training failed: {}", String::from_utf8_lossy(&o.stderr));
    out
}

/// Sim times of the reconfigure requests the sim logged for `namespace`.
fn reconfigure_times(sim: &Proc, namespace: &str) -> Vec<f64> {
    sim.lines()
        .iter()
        .filter_map(|l| {
            let rest = l.strip_prefix("reconfigure t=")?;
            let (t, what) = rest.split_once(' ')?;
            what.starts_with(&format!("{namespace}:")).then(|| t.parse().ok())?
        })
        .collect()
}

#[test]
fn deploy_drives_the_sim_to_the_goal_reconfiguring_it_every_second() {
    with_ros(|master| {
        let model = model(&master.dir);
        let mut sim = sim(master, &[]);
        let mut deploy = deploy(master, &model, &[]);
        let end = sim.wait_for("the episode's end", Duration::from_secs(150), |l| l.starts_with("end "));
        let end: serde_json::Value = serde_json::from_str(end.strip_prefix("end ").unwrap()).unwrap();
        assert!(deploy.alive(), "deploy exited\n{}", deploy.text());
        deploy.stop();
        let all = format!("{}\n{}", sim.text(), deploy.text());
        assert_eq!(end["status"], "success", "{all}");
        let time_s = end["time_s"].as_f64().unwrap();
        let planner = reconfigure_times(&sim, "/move_base/TrajectoryPlannerROS");
        assert_eq!(end["planner_reconfigures"].as_u64().unwrap() as usize, planner.len(), "{all}");
        // Deploy decides once a (wall) second and the sim runs at 1× real time.
        assert!(planner.len() as f64 >= 0.7 * time_s, "{} planner reconfigures in {time_s} s\n{all}", planner.len());
        assert!(planner[0] < 5.0, "the first θ came at t={} s\n{all}", planner[0]);
        let gaps: Vec<f64> = planner.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(gaps.iter().all(|&g| g < 2.5), "gaps between θs: {gaps:?}\n{all}");
        for inflater in ["/move_base/global_costmap/inflater_layer", "/move_base/local_costmap/inflater_layer"] {
            let n = reconfigure_times(&sim, inflater).len();
            assert!(n + 1 >= planner.len(), "{inflater}: {n} requests for {} planner ones\n{all}", planner.len());
        }
        assert!(deploy.lines().iter().filter(|l| l.contains(" applied θ ")).count() >= planner.len() - 1, "{all}");
        assert!(!all.contains("panicked"), "{all}");
    });
}

const CLIENT: &str = r#"
import json, sys, time
import rospy
from dynamic_reconfigure.client import Client, DynamicReconfigureParameterException
rospy.init_node("appl_test_client", anonymous=True)
planner = Client("/move_base/TrajectoryPlannerROS", timeout=30)
start = planner.get_configuration(timeout=30)
applied = planner.update_configuration({"max_vel_x": 1.2, "vx_samples": 9.7, "max_vel_theta": 25.0, "path_distance_bias": 0.5})
deadline = time.time() + 10
while planner.get_configuration()["max_vel_x"] != 1.2 and time.time() < deadline:
    time.sleep(0.1)
back = dict(planner.get_configuration())
inflater = Client("/move_base/local_costmap/inflater_layer", timeout=30)
radius = inflater.update_configuration({"inflation_radius": 0.45})["inflation_radius"]
try:
    planner.update_configuration({"no_such_parameter": 1.0})
    unknown = "accepted"
except DynamicReconfigureParameterException:
    unknown = "refused"
keys = ["max_vel_x", "vx_samples", "max_vel_theta", "min_vel_theta", "path_distance_bias", "vtheta_samples"]
print("RESULT " + json.dumps({
    "start": {k: start[k] for k in keys},
    "applied": {k: applied[k] for k in keys},
    "back": {k: back[k] for k in keys},
    "radius": radius,
    "unknown": unknown,
    "descriptions": sorted(p["name"] for p in planner.get_parameter_descriptions()),
}))
"#;

#[test]
fn the_stock_dynamic_reconfigure_client_reconfigures_the_sim_and_reads_it_back() {
    with_ros(|master| {
        let mut sim = sim(master, &["--linger"]);
        let mut client = master.spawn(python3(), &["-c", CLIENT]);
        client.name = "dynamic_reconfigure client".into();
        let line = client.wait_for("the client's result", Duration::from_secs(90), |l| l.starts_with("RESULT "));
        let all = format!("{}\n{}", sim.text(), client.text());
        let r: serde_json::Value = serde_json::from_str(line.strip_prefix("RESULT ").unwrap()).unwrap();
        // The sim starts at θ1, the Jackal's values.
        assert_eq!(
            r["start"],
            serde_json::json!({"max_vel_x": 0.5, "vx_samples": 6, "max_vel_theta": 1.57, "min_vel_theta": -1.57, "path_distance_bias": 0.75, "vtheta_samples": 20}),
            "{all}"
        );
        // ROS's answer: the applied configuration, clamped to the description, ints cast by the client.
        let applied = serde_json::json!({"max_vel_x": 1.2, "vx_samples": 9, "max_vel_theta": 20.0, "min_vel_theta": -1.57, "path_distance_bias": 0.5, "vtheta_samples": 20});
        assert_eq!(r["applied"], applied, "{all}");
        assert_eq!(r["back"], applied, "{all}");
        assert_eq!(r["radius"], 0.45, "{all}");
        assert_eq!(r["unknown"], "refused", "{all}");
        assert_eq!(
            r["descriptions"],
            serde_json::json!([
                "goal_distance_bias",
                "max_vel_theta",
                "max_vel_x",
                "min_vel_theta",
                "occdist_scale",
                "path_distance_bias",
                "vtheta_samples",
                "vx_samples"
            ]),
            "{all}"
        );
        // The stack runs with what the servers hold.
        sim.wait_for("the planner's new θ", Duration::from_secs(10), |l| {
            l.starts_with("θ now max_vel_x=1.2,max_vel_theta=20,vx_samples=9,")
        });
        sim.wait_for("the local inflater's radius", Duration::from_secs(10), |l| {
            l.starts_with("θ now ") && l.ends_with("inflation_radius=0.45")
        });
        assert!(!all.contains("panicked"), "{all}");
    });
}

const BAD_INPUT: &str = r#"
import math, sys, time
import rospy
from sensor_msgs.msg import LaserScan
from nav_msgs.msg import Path, Odometry
from geometry_msgs.msg import PoseStamped
rospy.init_node("appl_bad_input", anonymous=True)
scan_pub = rospy.Publisher("/bad/scan", LaserScan, queue_size=1)
plan_pub = rospy.Publisher("/bad/plan", Path, queue_size=1)
odom_pub = rospy.Publisher("/bad/odom", Odometry, queue_size=1)
def scan(ranges):
    s = LaserScan()
    s.header.frame_id = "front_laser"
    s.angle_min, s.angle_max = -2.35619, 2.35619
    s.angle_increment = 4.71238 / 719
    s.range_min, s.range_max = 0.1, 30.0
    s.ranges = ranges
    return s
def plan(n):
    p = Path()
    p.header.frame_id = "odom"
    for i in range(n):
        q = PoseStamped()
        q.header.frame_id = "odom"
        q.pose.position.x = 0.025 * i
        q.pose.orientation.w = 1.0
        p.poses.append(q)
    return p
odom = Odometry()
odom.header.frame_id = "odom"
odom.pose.pose.orientation.w = 1.0
good = [2.0] * 720
nan = list(good); nan[3] = float("nan")
phases = [("good", scan(good), plan(80)), ("nan", scan(nan), plan(80)), ("size", scan([2.0] * 100), plan(80)),
          ("empty", scan(good), plan(0)), ("good again", scan(good), plan(80))]
for name, s, p in phases:
    print("PHASE " + name, flush=True)
    end = time.time() + 4.0
    while time.time() < end and not rospy.is_shutdown():
        scan_pub.publish(s); plan_pub.publish(p); odom_pub.publish(odom)
        time.sleep(0.1)
print("DONE", flush=True)
"#;

#[test]
fn bad_input_gets_one_log_line_keeps_theta_and_panics_nothing() {
    with_ros(|master| {
        let model = model(&master.dir);
        let _sim = sim(master, &["--linger"]);
        let config = master.dir.join("bad.toml");
        std::fs::write(&config, "[topics]\nscan = \"/bad/scan\"\nplan = \"/bad/plan\"\nodometry = \"/bad/odom\"\n")
            .unwrap();
        let mut deploy = deploy(master, &model, &["--config", config.to_str().unwrap()]);
        let mut script = master.spawn(python3(), &["-c", BAD_INPUT]);
        script.name = "rospy publisher".into();
        script.wait_for("the script's end", Duration::from_secs(60), |l| l == "DONE");
        // One more decision on the good input of the last phase has had time to happen.
        std::thread::sleep(Duration::from_millis(1500));
        assert!(deploy.alive(), "deploy exited\n{}", deploy.text());
        let lines = deploy.lines();
        let all = format!("{}\n{}", deploy.text(), script.text());
        let count = |needle: &str| lines.iter().filter(|l| l.contains(needle)).count();
        assert_eq!(count("is NaN"), 1, "{all}");
        assert_eq!(count("ranges, but angle_min"), 1, "{all}");
        assert_eq!(count("the plan is empty"), 1, "{all}");
        let first_bad = lines.iter().position(|l| l.contains("is NaN")).unwrap();
        let recovered = lines
            .iter()
            .position(|l| l.contains("recovered from:") && l.contains("plan-empty"))
            .unwrap_or_else(|| panic!("no recovery after the bad input\n{all}"));
        assert!(lines[..first_bad].iter().any(|l| l.contains(" applied θ ")), "no θ before the bad input\n{all}");
        assert!(
            !lines[first_bad..recovered].iter().any(|l| l.contains(" applied θ ")),
            "θ was changed during bad input\n{all}"
        );
        assert!(
            lines[first_bad..recovered].iter().all(|l| !l.contains("no decision") || l.contains("keeping θ")),
            "{all}"
        );
        assert!(lines[recovered..].iter().any(|l| l.contains(" applied θ ")), "no θ after recovering\n{all}");
        assert!(!all.contains("panicked"), "{all}");
    });
}

/// Good input on the test's topics while the node serving the Reconfigure services dies and
/// comes back, then the scan stops while the plan and odometry go on.
const DEAD_AND_STALE: &str = r#"
import time
import rospy
from sensor_msgs.msg import LaserScan
from nav_msgs.msg import Path, Odometry
from geometry_msgs.msg import PoseStamped
rospy.init_node("appl_dead_and_stale", anonymous=True)
scan_pub = rospy.Publisher("/bad/scan", LaserScan, queue_size=1)
plan_pub = rospy.Publisher("/bad/plan", Path, queue_size=1)
odom_pub = rospy.Publisher("/bad/odom", Odometry, queue_size=1)
s = LaserScan()
s.header.frame_id = "front_laser"
s.angle_min, s.angle_max = -2.35619, 2.35619
s.angle_increment = 4.71238 / 719
s.range_min, s.range_max = 0.1, 30.0
s.ranges = [2.0] * 720
p = Path()
p.header.frame_id = "odom"
for i in range(80):
    q = PoseStamped()
    q.header.frame_id = "odom"
    q.pose.position.x = 0.025 * i
    q.pose.orientation.w = 1.0
    p.poses.append(q)
odom = Odometry()
odom.header.frame_id = "odom"
odom.pose.pose.orientation.w = 1.0
for name, seconds, with_scan in [("good", 5.0, True), ("dead", 5.0, True), ("revived", 8.0, True),
                                 ("stale", 5.0, False), ("back", 4.0, True)]:
    print("PHASE " + name, flush=True)
    end = time.time() + seconds
    while time.time() < end and not rospy.is_shutdown():
        if with_scan:
            scan_pub.publish(s)
        plan_pub.publish(p); odom_pub.publish(odom)
        time.sleep(0.1)
print("DONE", flush=True)
"#;

#[test]
fn a_dead_reconfigure_service_and_a_stale_topic_get_one_line_each_and_deploy_recovers() {
    with_ros(|master| {
        let model = model(&master.dir);
        let mut sim1 = sim(master, &["--linger"]);
        let config = master.dir.join("dead.toml");
        std::fs::write(&config, "[topics]\nscan = \"/bad/scan\"\nplan = \"/bad/plan\"\nodometry = \"/bad/odom\"\n")
            .unwrap();
        let mut deploy = deploy(master, &model, &["--config", config.to_str().unwrap()]);
        let mut script = master.spawn(python3(), &["-c", DEAD_AND_STALE]);
        script.name = "rospy publisher".into();
        script.wait_for("the dead phase", Duration::from_secs(60), |l| l == "PHASE dead");
        // The node serving all three Reconfigure services crashes (no unregistering).
        let _ = sim1.child.kill();
        let _ = sim1.child.wait();
        script.wait_for("the revived phase", Duration::from_secs(30), |l| l == "PHASE revived");
        let sim2 = sim(master, &["--linger"]);
        script.wait_for("the script's end", Duration::from_secs(60), |l| l == "DONE");
        std::thread::sleep(Duration::from_millis(1500));
        assert!(deploy.alive(), "deploy exited\n{}", deploy.text());
        let lines = deploy.lines();
        let all = format!("{}\n{}\n{}", deploy.text(), script.text(), sim2.text());
        assert!(!all.contains("panicked"), "{all}");
        let position = |from: usize, what: &str, f: &dyn Fn(&str) -> bool| {
            from + lines[from..].iter().position(|l| f(l)).unwrap_or_else(|| panic!("no {what}\n{all}"))
        };
        // Each dead service: one line, however many periods it stays dead.
        let services = [
            "/move_base/TrajectoryPlannerROS/set_parameters",
            "/move_base/local_costmap/inflater_layer/set_parameters",
            "/move_base/global_costmap/inflater_layer/set_parameters",
        ];
        let first_dead = position(0, "line about a dead service", &|l| services.iter().any(|s| l.contains(s)));
        for s in services {
            let n = lines.iter().filter(|l| l.contains(s) && !l.contains("recovered from")).count();
            assert_eq!(n, 1, "{s}: {n} lines\n{all}");
        }
        assert!(lines[..first_dead].iter().any(|l| l.contains(" applied θ ")), "no θ before the crash\n{all}");
        let revived = position(first_dead, "recovery from the dead services", &|l| {
            l.contains("recovered from:") && services.iter().all(|s| l.contains(s))
        });
        assert!(
            !lines[first_dead..revived].iter().any(|l| l.contains(" applied θ ")),
            "θ counted as applied while its services were dead\n{all}"
        );
        // The restarted servers got θ again.
        assert!(lines[revived..].iter().any(|l| l.contains(" applied θ ")), "no θ after the restart\n{all}");
        assert!(!reconfigure_times(&sim2, "/move_base/TrajectoryPlannerROS").is_empty(), "{all}");
        // The scan going stale: one line, θ kept, and recovery when it comes back.
        let stale = position(revived, "line about the stale scan", &|l| l.contains("the last scan is"));
        assert!(lines[stale].contains("keeping θ"), "{all}");
        assert_eq!(lines.iter().filter(|l| l.contains("the last scan is")).count(), 1, "{all}");
        let back =
            position(stale, "recovery from the stale scan", &|l| l.contains("recovered from:") && l.contains("scan"));
        assert!(!lines[stale..back].iter().any(|l| l.contains(" applied θ ")), "θ changed on a stale scan\n{all}");
        assert!(lines[back..].iter().any(|l| l.contains(" applied θ ")), "no θ after the scan came back\n{all}");
    });
}

/// A teacher's joystick, as joy_node publishes it (20 Hz, an Xbox pad's 11 buttons): B pressed
/// for 0.2 s four times, then messages with too few buttons for 1 s and silence for 3 s (the
/// joystick gone), then idle messages again.
const JOY: &str = r#"
import time
import rospy
from sensor_msgs.msg import Joy
rospy.init_node("appl_test_joy", anonymous=True)
pub = rospy.Publisher("/bluetooth_teleop/joy", Joy, queue_size=10)
deadline = time.time() + 30
while pub.get_num_connections() == 0 and time.time() < deadline:
    time.sleep(0.1)
def send(buttons):
    m = Joy()
    m.header.stamp = rospy.Time.now()
    m.axes = [0.0] * 8
    m.buttons = buttons
    pub.publish(m)
def phase(name, seconds, buttons_at):
    print("PHASE " + name, flush=True)
    start = time.time()
    while time.time() - start < seconds and not rospy.is_shutdown():
        b = buttons_at(time.time() - start)
        if b is not None:
            send(b)
        time.sleep(0.05)
idle = [0] * 11
bad = list(idle); bad[1] = 1
phase("talking", 12.0, lambda t: bad if any(p <= t < p + 0.2 for p in (2.0, 5.0, 8.0, 10.0)) else idle)
phase("short", 1.0, lambda t: [0, 0])
phase("silent", 3.0, lambda t: None)
phase("back", 4.0, lambda t: idle)
print("DONE", flush=True)
"#;

fn log_lines(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("session.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn teach_on_the_robot_labels_joystick_presses_pauses_when_it_falls_silent_and_makes_a_model_that_deploys() {
    with_ros(|master| {
        let _sim = sim(master, &["--linger"]);
        let session = master.dir.join("robot-session");
        let mut teach = master.spawn(appl(), &["ros", "teach", "--out", session.to_str().unwrap(), "--seed", "4"]);
        teach.name = "appl ros teach".into();
        teach.wait_for("teach's ready line", Duration::from_secs(60), |l| l.starts_with("ready:"));
        let mut joy = master.spawn(python3(), &["-c", JOY]);
        joy.name = "rospy Joy publisher".into();
        joy.wait_for("the script's end", Duration::from_secs(90), |l| l == "DONE");
        // Stopped well before the joystick's silence would pause it again.
        std::thread::sleep(Duration::from_millis(300));
        assert!(teach.alive(), "teach exited\n{}", teach.text());
        // Ctrl-C: the trial is labelled and logged, the model saved.
        let _ = Command::new("kill").args(["-INT", &teach.child.id().to_string()]).status();
        teach.wait_for("teach's last line", Duration::from_secs(60), |l| l.contains(" stopped: "));
        let status = teach.child.wait().unwrap();
        let out = teach.lines();
        let all = format!("{}\n{}", teach.text(), joy.text());
        assert!(status.success(), "{status}\n{all}");
        let count = |needle: &str| out.iter().filter(|l| l.contains(needle)).count();
        assert_eq!(count(" paused: the joystick stopped publishing"), 1, "{all}");
        assert_eq!(count("has 2 buttons"), 1, "the short Joy messages: one line\n{all}");
        assert!(count(" bad press for window ") >= 3, "{all}");
        // No θ change while paused.
        let paused = out.iter().position(|l| l.contains(" paused: ")).unwrap();
        let back = paused + out[paused..].iter().position(|l| l.contains(" teaching: ")).expect("teaching went on");
        assert!(!out[paused..back].iter().any(|l| l.contains(" applied θ ")), "θ changed while paused\n{all}");
        assert!(out[back..].iter().any(|l| l.contains(" applied θ ")), "no θ after the pause\n{all}");
        assert!(!all.contains("panicked"), "{all}");

        // The log: the browser session's kinds of line, with the same fields.
        let lines = log_lines(&session);
        let kind = |v: &serde_json::Value| v["kind"].as_str().unwrap().to_string();
        let kinds: std::collections::BTreeSet<String> = lines.iter().map(kind).collect();
        let expected: std::collections::BTreeSet<String> =
            ["session", "feedback", "label", "sample", "trial", "event"].map(String::from).into();
        assert_eq!(kinds, expected, "{all}");
        let of = |k: &str| lines.iter().filter(|v| kind(v) == k).cloned().collect::<Vec<_>>();
        let keys = |v: &serde_json::Value| {
            let mut k = v.as_object().unwrap().keys().cloned().collect::<Vec<_>>();
            k.sort();
            k
        };
        let labels = of("label");
        assert_eq!(
            keys(&labels[0]),
            ["exploring", "kind", "presses", "set", "set_name", "tick_end", "tick_start", "trial", "value", "window"],
        );
        assert_eq!(
            keys(&of("feedback")[0]),
            ["counted", "kind", "seq", "source", "tick", "trial", "value", "wall_s", "window"]
        );
        assert_eq!(of("sample").len(), labels.len());
        let value = |v: &serde_json::Value| v["value"].as_str().map(String::from);
        let bad = labels.iter().filter(|l| value(l).as_deref() == Some("bad")).count();
        let good = labels.iter().filter(|l| value(l).as_deref() == Some("good")).count();
        assert!(bad >= 3 && good >= 20, "{bad} bad, {good} good labels\n{all}");
        let trials = of("trial");
        assert_eq!(trials.len(), 1, "{all}");
        assert_eq!((trials[0]["good"].as_u64(), trials[0]["bad"].as_u64()), (Some(good as u64), Some(bad as u64)));
        // The pause: logged once; no window starts while paused, and the half-seconds the
        // joystick was not heard through (up to 1.5 s before the pause) get no label.
        let events = of("event");
        let pauses: Vec<&serde_json::Value> = events.iter().filter(|e| e["what"] == "pause").collect();
        assert_eq!(pauses.len(), 1, "{all}");
        let pause_tick = pauses[0]["tick"].as_u64().unwrap();
        let go_on: Vec<u64> =
            events.iter().filter(|e| e["what"] == "go_on").map(|e| e["tick"].as_u64().unwrap()).collect();
        assert_eq!(go_on.len(), 2, "the start and after the pause\n{all}");
        let tick = |l: &serde_json::Value, k: &str| l[k].as_u64().unwrap();
        assert!(!labels.iter().any(|l| (pause_tick..go_on[1]).contains(&tick(l, "tick_start"))), "{all}");
        let silent: Vec<&serde_json::Value> = labels
            .iter()
            .filter(|l| tick(l, "tick_end") + 30 > pause_tick && tick(l, "tick_start") < pause_tick)
            .collect();
        assert!(!silent.is_empty() && silent.iter().all(|l| l["value"].is_null()), "{silent:?}\n{all}");
        assert!(
            labels.iter().any(|l| tick(l, "tick_start") >= go_on[1] && value(l).as_deref() == Some("good")),
            "no labels after the pause\n{all}"
        );

        // The model deploys in the simulator, trains offline from the log, and the session resumes.
        let run = Command::new(appl())
            .args(["run", "--world", "barn:42", "--policy", session.to_str().unwrap(), "--json"])
            .output()
            .unwrap();
        assert!(run.status.success(), "appl run --policy: {}", String::from_utf8_lossy(&run.stderr));
        let offline = session.join("offline");
        let train = Command::new(appl())
            .args(["train", "--from-session", session.to_str().unwrap(), "--updates", "20"])
            .output()
            .unwrap();
        assert!(train.status.success(), "appl train --from-session: {}", String::from_utf8_lossy(&train.stderr));
        assert!(offline.join("model.json").is_file());
        // The browser's teach cannot continue a robot session: it says which command can, and
        // leaves the log as it was.
        let before = std::fs::read(session.join("session.jsonl")).unwrap();
        let browser = Command::new(appl()).args(["teach", "--resume", session.to_str().unwrap()]).output().unwrap();
        let err = String::from_utf8_lossy(&browser.stderr);
        assert!(!browser.status.success() && err.contains("appl ros teach --resume"), "appl teach --resume: {err}");
        assert_eq!(std::fs::read(session.join("session.jsonl")).unwrap(), before, "appl teach --resume wrote the log");
        let mut resumed =
            master.spawn(appl(), &["ros", "teach", "--resume", session.to_str().unwrap(), "--periods", "2"]);
        resumed.name = "appl ros teach --resume".into();
        resumed.wait_for("the resumed session's end", Duration::from_secs(60), |l| l.contains(" stopped: "));
        assert!(resumed.child.wait().unwrap().success(), "{}", resumed.text());
        assert!(resumed.lines().iter().any(|l| l.starts_with(&format!("resuming {}: 1 trials", session.display()))));
        let lines = log_lines(&session);
        assert!(lines.iter().any(|v| v["kind"] == "event" && v["what"] == "resume"));
        let trials: Vec<u64> =
            lines.iter().filter(|v| v["kind"] == "trial").map(|v| v["trial"].as_u64().unwrap()).collect();
        assert_eq!(trials, vec![1, 2]);
    });
}

/// Whether a node whose name contains `who` subscribes to `topic` on this master.
fn subscribed(master: &Master, topic: &str, who: &str) -> bool {
    master.python(&format!(
        "import rosgraph, sys; subs = dict(rosgraph.Master('/t').getSystemState()[1]); sys.exit(0 if any('{who}' in n for n in subs.get('{topic}', [])) else 1)"
    ))
}

fn wait_until(what: &str, limit: Duration, mut ok: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ok() {
        assert!(start.elapsed() < limit, "no {what} within {limit:?}");
        std::thread::sleep(Duration::from_millis(300));
    }
}

/// The topics `appl ros teach` reads and the servers' updates, as a person would record them.
const RECORDED: [&str; 7] = [
    "/front/scan",
    "/odometry/filtered",
    "/move_base/TrajectoryPlannerROS/global_plan",
    "/bluetooth_teleop/joy",
    "/move_base/TrajectoryPlannerROS/parameter_updates",
    "/move_base/local_costmap/inflater_layer/parameter_updates",
    "/move_base/global_costmap/inflater_layer/parameter_updates",
];

#[test]
fn a_rosbag_of_a_teaching_run_trains_a_model_with_the_live_sessions_labels() {
    with_ros(|master| {
        if Command::new("rosbag").arg("help").stdout(Stdio::null()).stderr(Stdio::null()).status().is_err() {
            assert!(std::env::var_os("APPL_REQUIRE_ROS").is_none(), "APPL_REQUIRE_ROS is set but rosbag is missing");
            eprintln!("skipping the rosbag test: rosbag is not installed (Debian: apt-get install rosbag)");
            return;
        }
        let _sim = sim(master, &["--linger"]);
        let bag = master.dir.join("run.bag");
        let mut args = vec!["record", "--lz4", "-O", bag.to_str().unwrap(), "__name:=appl_test_record"];
        args.extend(RECORDED);
        let mut record = master.spawn("rosbag", &args);
        record.name = "rosbag record".into();
        let session = master.dir.join("live-session");
        let mut teach = master.spawn(appl(), &["ros", "teach", "--out", session.to_str().unwrap(), "--seed", "4"]);
        teach.name = "appl ros teach".into();
        teach.wait_for("teach's ready line", Duration::from_secs(60), |l| l.starts_with("ready:"));
        for topic in RECORDED {
            wait_until(&format!("rosbag record on {topic}"), Duration::from_secs(30), || {
                subscribed(master, topic, "appl_test_record")
            });
        }
        let mut joy = master.spawn(python3(), &["-c", JOY]);
        joy.name = "rospy Joy publisher".into();
        joy.wait_for("the script's end", Duration::from_secs(90), |l| l == "DONE");
        std::thread::sleep(Duration::from_millis(300));
        let _ = Command::new("kill").args(["-INT", &teach.child.id().to_string()]).status();
        teach.wait_for("teach's last line", Duration::from_secs(60), |l| l.contains(" stopped: "));
        assert!(teach.child.wait().unwrap().success(), "{}", teach.text());
        // Ctrl-C: rosbag closes the bag (writes its index) and renames it from .active — which
        // takes rosbag (Python) more than the 5 s `stop` gives before SIGKILL on a loaded machine.
        record.interrupt();
        wait_until("rosbag record to close the bag", Duration::from_secs(60), || !record.alive());
        record.stop();
        assert!(bag.is_file(), "no bag\n{}", record.text());
        let all = format!("{}\n{}\n{}", teach.text(), joy.text(), record.text());

        let out = master.dir.join("from-bag");
        let train = Command::new(appl())
            .args(["train", "--from-rosbag", bag.to_str().unwrap(), "--out", out.to_str().unwrap(), "--updates", "20"])
            .output()
            .unwrap();
        let train_out = format!("{}{}", String::from_utf8_lossy(&train.stdout), String::from_utf8_lossy(&train.stderr));
        assert!(train.status.success(), "appl train --from-rosbag: {train_out}\n{all}");
        assert!(!train_out.contains("--params"), "θ fell back on --params: {train_out}");

        // The bag's labels are the live session's: the same B presses, the same pause, and the
        // good half-seconds up to where the two clocks cut the run into windows (the replay's
        // start at the bag's first message, the live session's at its node's start).
        let of =
            |lines: &[serde_json::Value], k: &str| lines.iter().filter(|v| v["kind"] == k).cloned().collect::<Vec<_>>();
        let bag_lines: Vec<serde_json::Value> = std::fs::read_to_string(out.join("rosbag-samples.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let live_lines = log_lines(&session);
        let (bag_labels, live_labels) = (of(&bag_lines, "label"), of(&live_lines, "label"));
        let count =
            |labels: &[serde_json::Value], v: Option<&str>| labels.iter().filter(|l| l["value"].as_str() == v).count();
        let summary = format!(
            "bag: {} good, {} bad, {} none; live: {} good, {} bad, {} none\n{train_out}\n{all}",
            count(&bag_labels, Some("good")),
            count(&bag_labels, Some("bad")),
            count(&bag_labels, None),
            count(&live_labels, Some("good")),
            count(&live_labels, Some("bad")),
            count(&live_labels, None)
        );
        eprintln!("{}", summary.lines().next().unwrap());
        assert!(count(&live_labels, Some("bad")) >= 3, "{summary}");
        assert_eq!(count(&bag_labels, Some("bad")), count(&live_labels, Some("bad")), "{summary}");
        let (bag_good, live_good) = (count(&bag_labels, Some("good")), count(&live_labels, Some("good")));
        assert!(bag_good >= 20 && bag_good.abs_diff(live_good) <= 3, "{summary}");
        assert!(count(&bag_labels, None) >= 1 && count(&live_labels, None) >= 1, "{summary}");
        let pauses = |lines: &[serde_json::Value]| {
            // Pauses that teaching came back from (the bag goes on recording after the joystick
            // script ends, so its replay also pauses at the very end).
            let events = of(lines, "event");
            let ticks = |what: &str| {
                events.iter().filter(|e| e["what"] == what).map(|e| e["tick"].as_u64().unwrap()).collect::<Vec<_>>()
            };
            let go_on = ticks("go_on");
            ticks("pause").into_iter().filter(|p| go_on.iter().any(|g| g > p)).count()
        };
        assert_eq!((pauses(&bag_lines), pauses(&live_lines)), (1, 1), "{summary}");
        // θ comes from the recorded dynamic_reconfigure updates: the library sets the live
        // session applied, not one θ throughout.
        let names = |labels: &[serde_json::Value]| {
            labels
                .iter()
                .map(|l| l["set_name"].as_str().unwrap().to_string())
                .collect::<std::collections::BTreeSet<_>>()
        };
        let (bag_sets, live_sets) = (names(&bag_labels), names(&live_labels));
        assert!(
            bag_sets.len() >= 2 && bag_sets.is_subset(&live_sets),
            "bag {bag_sets:?}, live {live_sets:?}\n{summary}"
        );
        assert!(bag_labels.iter().all(|l| l["set"].is_u64()), "{summary}");
        assert_eq!(of(&bag_lines, "sample").len(), bag_labels.len());

        // The card says where the data came from; the model drives in the simulator.
        let card: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("model.json")).unwrap()).unwrap();
        let labelled = (bag_good + count(&bag_labels, Some("bad"))) as u64;
        let source = card["worlds"].as_str().unwrap();
        assert!(source.starts_with("rosbag:") && source.contains("run.bag"), "{source}");
        assert!(source.ends_with(&format!("({labelled} samples)")), "{source}");
        assert_eq!(card["progress"]["feedback"].as_u64(), Some(labelled));
        let run = Command::new(appl())
            .args(["run", "--policy", out.to_str().unwrap(), "--world", "barn:0", "--runs", "1", "--json"])
            .output()
            .unwrap();
        assert!(run.status.success(), "appl run --policy: {}", String::from_utf8_lossy(&run.stderr));
        let stdout = String::from_utf8_lossy(&run.stdout);
        let line: serde_json::Value = serde_json::from_str(stdout.lines().next().unwrap()).unwrap();
        assert_eq!(
            (line["world"].as_str(), line["method"].as_str()),
            (Some("barn:0"), card["name"].as_str()),
            "{stdout}"
        );
        assert!(line["time_s"].as_f64().unwrap() > 0.0, "{stdout}");

        // Bad input is one error naming the file, never a panic.
        let cut = master.dir.join("cut.bag");
        let bytes = std::fs::read(&bag).unwrap();
        std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let o = Command::new(appl())
            .args(["train", "--from-rosbag", cut.to_str().unwrap(), "--out", master.dir.join("cut").to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains("cut.bag") && err.contains("truncated"), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    });
}
