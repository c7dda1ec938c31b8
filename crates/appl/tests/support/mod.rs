//! What the reliability tests share: the real `appl teach` started on a free port, a teaching
//! tab that keeps its heartbeat, and the server's memory as the kernel counts it.

#![allow(dead_code)]

pub mod ws;

use serde_json::{Value, json};
use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use ws::Ws;

/// The tiny study the reproduce tests run (after `reproduce --out DIR`): every stage of the
/// pipeline at budgets small enough for a test, 7 methods × barn:250 × 2 runs.
pub const TINY_STUDY: &[&str] = &[
    "--levels",
    "2,inf",
    "--apple-budget",
    "60",
    "--appli-budget",
    "600",
    "--applr-budget",
    "60",
    "--worlds",
    "barn:250",
    "--runs",
    "2",
    "--threads",
    "2",
];

pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("appl-rel-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A running `appl teach`; killed (SIGKILL) when dropped.
pub struct Server {
    pub child: Child,
    pub addr: String,
    pub stderr: PathBuf,
}

impl Server {
    /// `appl teach --port 0 ARGS…`, its stderr into `stderr`; waits for the address it prints.
    pub fn start(args: &[&str], stderr: &Path) -> Server {
        let err = std::fs::File::create(stderr).unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_appl"))
            .arg("teach")
            .args(["--port", "0"])
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(err)
            .spawn()
            .expect("appl teach starts");
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let addr = loop {
            let Some(Ok(line)) = lines.next() else {
                let _ = child.kill();
                panic!("appl teach ended before listening: {}", std::fs::read_to_string(stderr).unwrap_or_default());
            };
            if let Some(rest) = line.strip_prefix("open http://") {
                break rest.split('/').next().unwrap().to_string();
            }
        };
        // Keep draining stdout so the server never blocks on a full pipe.
        std::thread::spawn(move || for _ in lines {});
        Server { child, addr, stderr: stderr.to_path_buf() }
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    pub fn stderr_text(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// Still running?
    pub fn alive(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A field of `/proc/PID/status` in KiB (`VmRSS`, `VmHWM`).
pub fn proc_kib(pid: u32, field: &str) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// A frame as the teacher's tab saw it.
#[derive(Clone, Debug)]
pub struct Seen {
    pub at: Instant,
    pub tick: u64,
    pub trial: u64,
    pub state: String,
}

/// A press and what came back for it.
#[derive(Clone, Debug)]
pub struct Press {
    pub seq: u64,
    pub tick: u64,
    pub sent: Instant,
    pub reply: Option<(Instant, Value)>,
}

/// The teaching tab: sends its attention heartbeat every 250 ms while it reads, and records
/// frames, acks, labels and errors.
pub struct Teacher {
    pub ws: Ws,
    pub seq: u64,
    beat: Instant,
    pub frames: Vec<Seen>,
    pub presses: Vec<Press>,
    pub labels: HashMap<u64, Value>,
    pub errors: Vec<Value>,
    pub state: String,
    pub role: String,
    /// When each `trial` message (a trial's end) arrived.
    pub trial_ends: Vec<Instant>,
}

impl Teacher {
    pub fn connect(addr: &str) -> Teacher {
        let ws = Ws::connect(addr).expect("the teacher connects");
        let mut t = Teacher {
            ws,
            seq: 0,
            beat: Instant::now() - Duration::from_secs(1),
            frames: Vec::new(),
            presses: Vec::new(),
            labels: HashMap::new(),
            errors: Vec::new(),
            state: String::new(),
            role: String::new(),
            trial_ends: Vec::new(),
        };
        t.until("hello", Duration::from_secs(20), |v| v["type"] == "hello");
        t
    }

    pub fn send(&mut self, mut msg: Value) -> u64 {
        self.seq += 1;
        msg["seq"] = json!(self.seq);
        self.ws.send_text(&msg.to_string()).expect("the teacher sends");
        self.seq
    }

    pub fn control(&mut self, action: &str) -> u64 {
        self.send(json!({"type": "control", "action": action}))
    }

    /// Presses `bad` for the latest frame shown.
    pub fn press_bad(&mut self) -> Option<u64> {
        let tick = self.frames.last()?.tick;
        let seq = self.send(json!({"type": "feedback", "tick": tick, "value": "bad", "source": "key"}));
        self.presses.push(Press { seq, tick, sent: Instant::now(), reply: None });
        Some(seq)
    }

    pub fn last_tick(&self) -> u64 {
        self.frames.last().map_or(0, |f| f.tick)
    }

    fn heartbeat(&mut self) {
        if self.beat.elapsed() >= Duration::from_millis(250) {
            self.beat = Instant::now();
            self.send(json!({"type": "attention", "visible": true, "focused": true, "gamepad": "none"}));
        }
    }

    fn record(&mut self, v: &Value) {
        let now = Instant::now();
        match v["type"].as_str().unwrap_or("") {
            "hello" => self.role = v["role"].as_str().unwrap_or("").to_string(),
            "frame" => {
                let state = v["state"].as_str().unwrap_or("").to_string();
                self.frames.push(Seen {
                    at: now,
                    tick: v["tick"].as_u64().unwrap(),
                    trial: v["trial"].as_u64().unwrap_or(0),
                    state: state.clone(),
                });
                self.state = state;
            }
            "state" => self.state = v["state"].as_str().unwrap_or("").to_string(),
            "trial" => self.trial_ends.push(now),
            "label" => {
                self.labels.insert(v["window"].as_u64().unwrap(), v.clone());
            }
            "ack" | "error" => {
                if let Some(seq) = v["seq"].as_u64()
                    && let Some(p) = self.presses.iter_mut().find(|p| p.seq == seq)
                {
                    p.reply = Some((now, v.clone()));
                }
                if v["type"] == "error" {
                    self.errors.push(v.clone());
                }
            }
            _ => {}
        }
    }

    /// Reads for `d`, keeping the heartbeat; calls `each` after every message or 50 ms.
    pub fn pump(&mut self, d: Duration, mut each: impl FnMut(&mut Teacher)) {
        let end = Instant::now() + d;
        while Instant::now() < end {
            self.heartbeat();
            if let Some(t) = self.ws.recv_text(Duration::from_millis(50)).expect("the teacher's socket stays open") {
                let v: Value = serde_json::from_str(&t).expect("server messages are JSON");
                self.record(&v);
            }
            each(self);
        }
    }

    /// The first message satisfying `want` within `timeout`.
    pub fn until(&mut self, what: &str, timeout: Duration, want: impl Fn(&Value) -> bool) -> Value {
        let end = Instant::now() + timeout;
        loop {
            assert!(Instant::now() < end, "timed out waiting for {what}");
            self.heartbeat();
            if let Some(t) = self.ws.recv_text(Duration::from_millis(50)).expect("the teacher's socket stays open") {
                let v: Value = serde_json::from_str(&t).expect("server messages are JSON");
                self.record(&v);
                if want(&v) {
                    return v;
                }
            }
        }
    }
}
