//! The teaching server driven through its WebSocket, as the page drives it.

use appl_learn::checkpoint::{MethodHyper, ModelCard, current_ranges};
use appl_learn::feedback::{FeedbackScale, Levels};
use appl_learn::observation::Normalization;
use appl_learn::policy::Method;
use appl_learn::train::{Hyper, Progress};
use appl_nav::move_base::NavConfig;
use appl_nav::params::ParamSet;
use appl_sim::SimConfig;
use appl_teach::learner::InlineLearner;
use appl_teach::log::{Header, LOG_VERSION, SessionLog};
use appl_teach::protocol::{MAX_MESSAGE_BYTES, Mode};
use appl_teach::server::{self, ServeOptions};
use appl_teach::session::{Resume, SessionConfig, TeachSession};
use appl_world::World;
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

type Ws = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

fn hyper() -> Hyper {
    Hyper {
        batch_size: 16,
        updates_per_sample: 2.0,
        warmup_samples: 4,
        ..Hyper::paper(Method::Discrete, Levels::Discrete(2))
    }
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("appl-teach-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A server on a free port with a fresh session in `dir`; returns its address.
async fn start_server(dir: &Path, speed: f64) -> String {
    let world = World::barn(266).unwrap();
    let library = ParamSet::library_all();
    let h = hyper();
    let header = Header {
        kind: "session".into(),
        version: LOG_VERSION,
        world: world.name.clone(),
        method: Method::Discrete,
        mode: Mode::NegativeOnly,
        explore_rate: 0.3,
        seed: 1,
        scale: FeedbackScale::default(),
        library: library.clone(),
        physics: appl_sim::Physics::Jackal,
    };
    let log = SessionLog::create(dir, &header).unwrap();
    let cfg = SessionConfig {
        world,
        mode: Mode::NegativeOnly,
        method: Method::Discrete,
        library: library.clone(),
        explore_rate: 0.3,
        normalization: Normalization::default(),
        scale: FeedbackScale::default(),
        sim: SimConfig::noiseless(),
        nav: NavConfig::default(),
        seed: 1,
    };
    let learner = InlineLearner::new(h.learner(library.len(), 1).unwrap(), h.clone(), 1);
    let session = TeachSession::new(cfg, Box::new(learner), Resume::default()).unwrap();
    let card = ModelCard {
        format: String::new(),
        name: "apple-disc-teach".into(),
        method: Method::Discrete,
        library,
        param_ranges: current_ranges(),
        hyper: MethodHyper::Apple(h),
        seed: 1,
        threads: 1,
        budget: 0,
        worlds: "barn:266".into(),
        tier: appl_nav::move_base::Tier::Faithful,
        physics: appl_sim::Physics::Jackal,
        progress: Progress::default(),
        wall_s: 0.0,
        code_version: "test".into(),
        weights: String::new(),
        weights_bytes: 0,
        weights_fnv1a: String::new(),
        resume: None,
    };
    let app = server::spawn_session(session, log, ServeOptions { dir: dir.to_path_buf(), speed, card });
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(server::serve(listener, app));
    format!("127.0.0.1:{}", addr.port())
}

/// A page: sends its heartbeat while it waits for messages.
struct Client {
    ws: Ws,
    seq: u64,
    beat: Instant,
    beating: bool,
}

impl Client {
    async fn connect(addr: &str) -> Client {
        let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/ws")).await.expect("connects");
        Client { ws, seq: 0, beat: Instant::now() - Duration::from_secs(1), beating: true }
    }

    async fn send(&mut self, mut msg: Value) -> u64 {
        self.seq += 1;
        msg["seq"] = json!(self.seq);
        self.ws.send(Message::Text(msg.to_string().into())).await.unwrap();
        self.seq
    }

    async fn raw(&mut self, m: Message) {
        self.ws.send(m).await.unwrap();
    }

    async fn attention(&mut self, visible: bool) {
        self.send(json!({"type": "attention", "visible": visible, "focused": true, "gamepad": "none"})).await;
    }

    /// The next message satisfying `want` (others are skipped), within 20 s.
    async fn until(&mut self, what: &str, want: impl Fn(&Value) -> bool) -> Value {
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if self.beating && self.beat.elapsed() > Duration::from_millis(250) {
                self.beat = Instant::now();
                self.attention(true).await;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            assert!(!left.is_zero(), "timed out waiting for {what}");
            let next = tokio::time::timeout(left.min(Duration::from_millis(100)), self.ws.next()).await;
            if let Ok(Some(Ok(Message::Text(t)))) = next {
                let v: Value = serde_json::from_str(&t).unwrap();
                if want(&v) {
                    return v;
                }
            }
        }
    }

    async fn of_type(&mut self, ty: &str) -> Value {
        self.until(ty, |v| v["type"] == ty).await
    }
}

fn log_lines(dir: &Path) -> Vec<Value> {
    std::fs::read_to_string(dir.join("session.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_tab_gets_a_read_only_view_and_takes_over_when_the_teacher_leaves() {
    let dir = temp_dir("tabs");
    let addr = start_server(&dir, 1.0).await;
    let mut a = Client::connect(&addr).await;
    assert_eq!(a.of_type("hello").await["role"], "teacher");
    let mut b = Client::connect(&addr).await;
    let hello = b.of_type("hello").await;
    assert_eq!(hello["role"], "viewer");
    assert!(hello["message"].as_str().unwrap().contains("another tab is teaching"));
    b.send(json!({"type": "control", "action": "start"})).await;
    let e = b.of_type("error").await;
    assert!(e["message"].as_str().unwrap().contains("read-only"), "{e}");
    drop(a);
    assert_eq!(b.of_type("hello").await["role"], "teacher");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_oversized_binary_and_out_of_order_messages_get_errors_and_the_server_keeps_running() {
    let dir = temp_dir("bad-messages");
    let addr = start_server(&dir, 1.0).await;
    let mut c = Client::connect(&addr).await;
    c.of_type("hello").await;
    c.seq = 101;
    c.send(json!({"type": "speed", "value": 1.0})).await; // a valid message with seq 102
    c.until("the speed", |v| v["type"] == "state").await;
    let cases: Vec<(Message, &str)> = vec![
        (Message::Text("{not json".into()), "not a valid message"),
        (Message::Text(r#"{"type":"warp","seq":200}"#.into()), "unknown variant `warp`"),
        (
            Message::Text(r#"{"type":"feedback","seq":201,"tick":1,"value":"meh","source":"key"}"#.into()),
            "unknown variant `meh`",
        ),
        (Message::Text(r#"{"type":"speed","seq":202,"value":100}"#.into()), "speed 100"),
        (
            Message::Text(
                format!(r#"{{"type":"control","seq":203,"action":"start","pad":"{}"}}"#, "x".repeat(MAX_MESSAGE_BYTES))
                    .into(),
            ),
            "at most 4096",
        ),
        (Message::Binary(vec![1, 2, 3].into()), "binary messages"),
        (Message::Text(r#"{"type":"control","seq":102,"action":"start"}"#.into()), "out of order"),
        (
            Message::Text(r#"{"type":"feedback","seq":204,"tick":0,"value":"bad","source":"key"}"#.into()),
            "while a trial is taught",
        ),
    ];
    c.beating = false;
    for (msg, expect) in cases {
        c.raw(msg).await;
        let e = c.of_type("error").await;
        assert!(e["message"].as_str().unwrap().contains(expect), "expected `{expect}` in {e}");
    }
    c.beating = true;
    // Still serving: a valid start begins trial 1.
    c.seq = 300;
    c.send(json!({"type": "control", "action": "start"})).await;
    c.until("teaching", |v| v["type"] == "state" && v["state"] == "teaching").await;
    c.until("a moving frame", |v| v["type"] == "frame" && v["tick"].as_u64().unwrap() > 5).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn feedback_lands_on_the_tick_it_was_given_for() {
    let dir = temp_dir("ticks");
    let addr = start_server(&dir, 4.0).await;
    let mut c = Client::connect(&addr).await;
    c.of_type("hello").await;
    c.send(json!({"type": "control", "action": "start"})).await;
    let f = c.until("tick ≥ 40", |v| v["type"] == "frame" && v["tick"].as_u64().unwrap() >= 40).await;
    let shown = f["tick"].as_u64().unwrap();
    let set = f["set"].clone();
    let seq = c.send(json!({"type": "feedback", "tick": shown, "value": "bad", "source": "key"})).await;
    let ack = c.until("the ack", |v| v["type"] == "ack" || v["type"] == "error").await;
    assert_eq!(ack["type"], "ack", "{ack}");
    assert_eq!(
        (ack["seq"].as_u64(), ack["tick"].as_u64(), ack["counted"].as_bool()),
        (Some(seq), Some(shown), Some(true))
    );
    let window = ack["window"].as_u64().unwrap();
    let label = c.until("its label", |v| v["type"] == "label" && v["window"] == window).await;
    assert_eq!(label["value"], "bad");
    let (start, end) = (label["tick_start"].as_u64().unwrap(), label["tick_end"].as_u64().unwrap());
    assert!(start < shown && shown <= end && end - start == 10, "frame tick {shown} ends a period of [{start}, {end})");
    assert_eq!(label["set"], set, "the label is for the set driving at that tick");
    // The windows around it, with no press, are good.
    let next = c.until("the next label", |v| v["type"] == "label" && v["window"] == window + 1).await;
    assert_eq!(next["value"], "good");
    // A tick not yet shown and a tick long labelled are refused.
    c.send(json!({"type": "feedback", "tick": 1_000_000, "value": "bad", "source": "key"})).await;
    assert!(c.of_type("error").await["message"].as_str().unwrap().contains("has not been shown yet"));
    c.send(json!({"type": "feedback", "tick": 1, "value": "bad", "source": "key"})).await;
    assert!(c.of_type("error").await["message"].as_str().unwrap().contains("too late"));
    // negative-only takes no `good`.
    c.send(json!({"type": "feedback", "tick": shown, "value": "good", "source": "key"})).await;
    assert!(c.of_type("error").await["message"].as_str().unwrap().contains("negative-only"));

    // The log: the press, the label, and the training sample (bad = level 0 = 0.5 m/s) in order.
    let lines = log_lines(&dir);
    assert_eq!(lines[0]["kind"], "session");
    let press = lines.iter().position(|l| l["kind"] == "feedback" && l["tick"] == shown).expect("the press is logged");
    assert_eq!(lines[press]["window"], window);
    let lab = lines.iter().position(|l| l["kind"] == "label" && l["window"] == window).expect("the label is logged");
    assert!(press < lab && lines[lab]["value"] == "bad");
    assert_eq!(lines[lab + 1]["kind"], "sample");
    assert_eq!(lines[lab + 1]["feedback"], 0.5);
    assert_eq!(lines[lab + 1]["action"]["set"], set);
    assert_eq!(lines[lab + 1]["obs"]["ranges_mm"].as_array().unwrap().len(), 720);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_hidden_page_or_a_stopped_heartbeat_pauses_the_robot_and_makes_no_labels() {
    let dir = temp_dir("attention");
    let addr = start_server(&dir, 2.0).await;
    let mut c = Client::connect(&addr).await;
    c.of_type("hello").await;
    c.send(json!({"type": "control", "action": "start"})).await;
    c.until("tick ≥ 25", |v| v["type"] == "frame" && v["tick"].as_u64().unwrap() >= 25).await;
    c.beating = false;
    c.attention(false).await;
    let s = c.until("a pause", |v| v["type"] == "state" && v["state"] == "paused").await;
    assert_eq!(s["reason"], "the page is hidden");
    let paused_at = c.of_type("frame").await["tick"].as_u64().unwrap();
    // While hidden nothing moves, and Start is refused with the reason.
    c.send(json!({"type": "control", "action": "start"})).await;
    assert!(c.of_type("error").await["message"].as_str().unwrap().contains("cannot go on while the page is hidden"));
    tokio::time::sleep(Duration::from_millis(400)).await;
    let lines = log_lines(&dir);
    let max_tick = lines.iter().filter_map(|l| l["tick_end"].as_u64()).max().unwrap_or(0);
    assert!(max_tick <= paused_at + 1, "no window past the pause was labelled");
    // Visible again, the teacher resumes; the window the pause cut into gets no label.
    c.beating = true;
    c.attention(true).await;
    c.send(json!({"type": "control", "action": "start"})).await;
    c.until("teaching", |v| v["type"] == "state" && v["state"] == "teaching").await;
    let after = c
        .until("the first label past the pause", |v| {
            v["type"] == "label" && v["tick_end"].as_u64().unwrap() > paused_at
        })
        .await;
    // Unless the pause fell on a window boundary, that label is the cut window's, and it is void;
    // a window wholly after the pause is labelled as usual (silence is good).
    let cut = after["tick_start"].as_u64().unwrap() < paused_at;
    let expected = if cut { Value::Null } else { json!("good") };
    assert_eq!(after["value"], expected, "the window cut by the pause is not labelled, the rest are: {after}");
    // Heartbeat stops (the tab froze): paused within the timeout.
    c.beating = false;
    let s = c.until("a heartbeat pause", |v| v["type"] == "state" && v["state"] == "paused").await;
    assert_eq!(s["reason"], "the page stopped sending its heartbeat");
    assert!(log_lines(&dir).iter().any(|l| l["kind"] == "event" && l["what"] == "pause"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn losing_focus_or_the_gamepad_pauses_too_and_explicit_mode_does_not_pause() {
    let dir = temp_dir("focus");
    let addr = start_server(&dir, 2.0).await;
    let mut c = Client::connect(&addr).await;
    c.of_type("hello").await;
    for (focused, gamepad, reason) in
        [(false, "none", "the page lost focus"), (true, "disconnected", "the gamepad disconnected")]
    {
        c.beating = true;
        c.attention(true).await;
        c.send(json!({"type": "control", "action": "start"})).await;
        c.until("teaching", |v| v["type"] == "state" && v["state"] == "teaching").await;
        c.beating = false;
        c.send(json!({"type": "attention", "visible": true, "focused": focused, "gamepad": gamepad})).await;
        let s = c.until("a pause", |v| v["type"] == "state" && v["state"] == "paused").await;
        assert_eq!(s["reason"], reason);
    }
    // Explicit mode: silence is no label, so nobody watching does not pause the robot.
    c.beating = true;
    c.send(json!({"type": "mode", "value": "explicit"})).await;
    c.attention(true).await;
    c.send(json!({"type": "control", "action": "start"})).await;
    c.until("teaching", |v| v["type"] == "state" && v["state"] == "teaching").await;
    c.beating = false;
    c.send(json!({"type": "attention", "visible": false, "focused": false, "gamepad": "none"})).await;
    let f = c.of_type("frame").await["tick"].as_u64().unwrap();
    // 3 s of wall time at 2×: past the heartbeat timeout as well.
    c.until("frames go on", |v| v["type"] == "frame" && v["tick"].as_u64().unwrap() > f + 120).await;
}
