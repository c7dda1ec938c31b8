//! The teaching server: axum serves the page (embedded in the binary) and a WebSocket per tab;
//! one session thread owns the [`TeachSession`], runs its clock (real time × speed), writes the
//! log and sends frames to every tab.
//!
//! The first tab to connect teaches; later tabs get a read-only view (and the oldest of them
//! takes over when the teacher's tab closes). In negative-only mode silence counts as praise,
//! so the session pauses — and makes no labels — when the teacher's page is hidden or loses
//! focus, the gamepad in use disconnects, its heartbeat stops for [`HEARTBEAT_TIMEOUT`], or the
//! tab closes.

use crate::dashboard::{RobotFrame, RobotInfo, SaveView, Update};
use crate::log::SessionLog;
use crate::protocol::{self, ClientMessage, Control, GamepadState, Mode, ProtocolError};
use crate::session::{Event, Frame, TeachSession};
use appl_learn::checkpoint::ModelCard;
use axum::Router;
use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use futures_util::{SinkExt, StreamExt};
use serde::Serialize;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::time::{Duration, Instant};

/// The teacher's page sends its attention heartbeat every 250 ms; this long without one pauses.
pub const HEARTBEAT_TIMEOUT: Duration = Duration::from_millis(1500);
/// Frames sent per second at most (the page interpolates to its own frame rate).
const FRAME_HZ: f64 = 30.0;
/// Controller period of the simulation, s.
const TICK_S: f64 = 0.05;
/// Messages queued for a tab that does not read; beyond this, messages to it are dropped.
const QUEUE: usize = 512;
/// A tab's messages waiting for the session thread at most; beyond this its socket is not read
/// (TCP pushes back on the sender), so a flooding tab cannot grow the queue or starve the clock.
const IN_FLIGHT: usize = 64;
/// Commands the session thread handles before it looks at its clock again.
const COMMANDS_PER_TURN: usize = 256;
/// The robot loop's updates waiting for the dashboard thread at most; beyond this, updates
/// are dropped (the robot loop never waits for the dashboard).
const DASHBOARD_BACKLOG: usize = 64;
/// Labels a newly opened dashboard tab is sent, for its timeline.
const DASHBOARD_LABELS: usize = 240;

const INDEX_HTML: &str = include_str!("../assets/index.html");
const APP_JS: &str = include_str!("../assets/app.js");
const STYLE_CSS: &str = include_str!("../assets/style.css");

/// How the session thread runs.
#[derive(Clone, Debug)]
pub struct ServeOptions {
    /// The session directory (log and model).
    pub dir: PathBuf,
    /// Playback speed at the start (× real time).
    pub speed: f64,
    /// The model card saved with every checkpoint (progress is filled in).
    pub card: ModelCard,
}

/// A message the session thread sends to a tab (one allocation shared by every tab it goes to).
type Outgoing = Arc<str>;

enum Command {
    Connect {
        id: u64,
        tx: tokio::sync::mpsc::Sender<Outgoing>,
    },
    Disconnect {
        id: u64,
    },
    /// A text message; the permit is the tab's in-flight slot, freed once it has been handled.
    Text {
        id: u64,
        text: String,
        _permit: tokio::sync::OwnedSemaphorePermit,
    },
    Binary {
        id: u64,
    },
    /// A text message over [`protocol::MAX_MESSAGE_BYTES`], not passed on: its length.
    TooLarge {
        id: u64,
        bytes: usize,
    },
    /// From the robot loop, for the dashboard's tabs (see [`Dashboard::publish`]).
    Publish(Box<Update>),
}

/// What the web handlers share.
#[derive(Clone)]
pub struct App {
    commands: Sender<Command>,
    next_id: Arc<AtomicU64>,
}

/// Starts the session thread; returns the handle the web server routes to.
pub fn spawn_session(session: TeachSession, log: SessionLog, opts: ServeOptions) -> App {
    let (commands, rx) = channel();
    std::thread::Builder::new()
        .name("teach-session".into())
        .spawn(move || SessionThread::new(session, log, opts).run(&rx))
        .expect("spawning the session thread");
    App { commands, next_id: Arc::new(AtomicU64::new(1)) }
}

/// The routes: the page, its script and style, and `/ws`.
pub fn router(app: App) -> Router {
    Router::new()
        .route("/", get(|| async { asset("text/html; charset=utf-8", INDEX_HTML) }))
        .route("/app.js", get(|| async { asset("text/javascript; charset=utf-8", APP_JS) }))
        .route("/style.css", get(|| async { asset("text/css; charset=utf-8", STYLE_CSS) }))
        .route("/ws", get(ws_handler))
        .with_state(app)
}

/// Serves `app` on `listener` until the process ends.
pub async fn serve(listener: tokio::net::TcpListener, app: App) -> std::io::Result<()> {
    axum::serve(listener, router(app)).await
}

/// Builds a runtime, binds `addr`, calls `on_bound` with the bound address (port 0 picks one),
/// and serves until the process ends.
pub fn serve_blocking(
    addr: std::net::SocketAddr,
    app: App,
    on_bound: impl FnOnce(std::net::SocketAddr),
) -> std::io::Result<()> {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr).await?;
        on_bound(listener.local_addr()?);
        serve(listener, app).await
    })
}

fn asset(kind: &'static str, body: &'static str) -> Response {
    ([(header::CONTENT_TYPE, kind), (header::CACHE_CONTROL, "no-cache")], body).into_response()
}

async fn ws_handler(ws: WebSocketUpgrade, State(app): State<App>) -> Response {
    // Far above the protocol's own limit, so that an oversized message still reaches the
    // session and gets its error reply instead of closing the socket.
    ws.max_message_size(1 << 20).on_upgrade(move |socket| connection(socket, app))
}

async fn connection(socket: WebSocket, app: App) {
    let id = app.next_id.fetch_add(1, Ordering::Relaxed);
    let (mut sink, mut stream) = socket.split();
    let (tx, mut rx) = tokio::sync::mpsc::channel::<Outgoing>(QUEUE);
    let in_flight = Arc::new(tokio::sync::Semaphore::new(IN_FLIGHT));
    if app.commands.send(Command::Connect { id, tx }).is_err() {
        return;
    }
    let writer = tokio::spawn(async move {
        while let Some(text) = rx.recv().await {
            if sink.send(Message::Text((*text).into())).await.is_err() {
                break;
            }
        }
    });
    while let Some(Ok(msg)) = stream.next().await {
        let cmd = match msg {
            Message::Text(t) if t.len() > protocol::MAX_MESSAGE_BYTES => Command::TooLarge { id, bytes: t.len() },
            Message::Text(t) => {
                // Waits while this tab has IN_FLIGHT messages unhandled: the socket is not read.
                let Ok(permit) = in_flight.clone().acquire_owned().await else { break };
                Command::Text { id, text: t.to_string(), _permit: permit }
            }
            Message::Binary(_) => Command::Binary { id },
            Message::Close(_) => break,
            Message::Ping(_) | Message::Pong(_) => continue,
        };
        if app.commands.send(cmd).is_err() {
            break;
        }
    }
    let _ = app.commands.send(Command::Disconnect { id });
    writer.abort();
}

/// Messages to the page.
#[derive(Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum Out<'a> {
    Hello { role: &'static str, message: Option<&'a str>, session: &'a serde_json::Value },
    Frame(&'a Frame),
    Ack { seq: u64, tick: u64, window: u64, value: protocol::Judgement, counted: bool },
    Label(&'a crate::session::LabelMade),
    Trial(&'a crate::session::TrialResult),
    Deploy(&'a crate::session::DeployResult),
    State { state: &'static str, reason: Option<&'a str>, mode: Mode, speed: f64 },
    Saved { path: String },
    Error { seq: Option<u64>, message: String },
}

/// The robot dashboard's own messages (the others it sends are [`Out`]'s).
#[derive(Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum RobotOut<'a> {
    Frame(&'a RobotFrame),
    /// A save, or a failed one.
    Saved(&'a SaveView),
}

/// The grace of [`crate::session::GRACE_TICKS`] (at real time) at `speed`: the same wall time.
fn grace_ticks(speed: f64) -> u64 {
    (crate::session::GRACE_TICKS as f64 * speed).ceil() as u64
}

fn text(out: &Out) -> String {
    serde_json::to_string(out).expect("messages serialise")
}

struct Conn {
    id: u64,
    tx: tokio::sync::mpsc::Sender<Outgoing>,
    last_seq: Option<u64>,
}

/// The open tabs of a thread that serves them (the teaching session's, the robot dashboard's):
/// each has its bounded queue, and a tab whose queue is full loses what is sent to it, so
/// that the thread never waits for a tab.
#[derive(Default)]
struct Tabs {
    conns: Vec<Conn>,
}

impl Tabs {
    fn add(&mut self, id: u64, tx: tokio::sync::mpsc::Sender<Outgoing>) {
        self.conns.push(Conn { id, tx, last_seq: None });
    }

    fn remove(&mut self, id: u64) {
        self.conns.retain(|c| c.id != id);
    }

    /// The oldest open tab.
    fn oldest(&self) -> Option<u64> {
        self.conns.first().map(|c| c.id)
    }

    fn broadcast(&self, msg: &str) {
        self.broadcast_shared(&Arc::from(msg));
    }

    fn broadcast_shared(&self, shared: &Outgoing) {
        for c in &self.conns {
            let _ = c.tx.try_send(shared.clone());
        }
    }

    fn send_to(&self, id: u64, msg: &str) {
        self.send_shared(id, &Arc::from(msg));
    }

    fn send_shared(&self, id: u64, msg: &Outgoing) {
        if let Some(c) = self.conns.iter().find(|c| c.id == id) {
            let _ = c.tx.try_send(msg.clone());
        }
    }

    fn error(&self, id: u64, seq: Option<u64>, message: String) {
        self.send_to(id, &text(&Out::Error { seq, message }));
    }

    /// The tab's text message parsed and checked against its last `seq` (which it then
    /// becomes); None for a tab that has gone; a refused message has been answered.
    fn parse(&mut self, id: u64, text: &str) -> Option<ClientMessage> {
        let conn = self.conns.iter_mut().find(|c| c.id == id)?;
        match protocol::parse(text, conn.last_seq) {
            Ok(m) => {
                conn.last_seq = Some(m.seq());
                Some(m)
            }
            Err(e) => {
                self.error(id, None, e.to_string());
                None
            }
        }
    }
}

struct SessionThread {
    session: TeachSession,
    log: SessionLog,
    opts: ServeOptions,
    tabs: Tabs,
    teacher: Option<u64>,
    speed: f64,
    last_heartbeat: Option<Instant>,
    /// Why the teacher is not watching (negative-only mode pauses on it).
    inattention: Option<&'static str>,
    next_tick_at: Instant,
    last_frame_at: Instant,
    started: Instant,
    log_error: Option<String>,
}

impl SessionThread {
    fn new(mut session: TeachSession, log: SessionLog, opts: ServeOptions) -> SessionThread {
        let now = Instant::now();
        session.set_grace_ticks(grace_ticks(opts.speed));
        SessionThread {
            speed: opts.speed,
            session,
            log,
            opts,
            tabs: Tabs::default(),
            teacher: None,
            last_heartbeat: None,
            inattention: None,
            next_tick_at: now,
            last_frame_at: now,
            started: now,
            log_error: None,
        }
    }

    fn run(mut self, rx: &Receiver<Command>) {
        loop {
            let now = Instant::now();
            let wait = if self.session.running() {
                self.next_tick_at.saturating_duration_since(now).min(Duration::from_millis(50))
            } else {
                Duration::from_millis(50)
            };
            match rx.recv_timeout(wait) {
                Ok(cmd) => self.command(cmd),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return,
            }
            // A bounded turn: under a flood the clock still runs between batches.
            for _ in 0..COMMANDS_PER_TURN {
                let Ok(cmd) = rx.try_recv() else { break };
                self.command(cmd);
            }
            self.check_heartbeat();
            self.advance();
        }
    }

    /// Steps the simulation up to the wall clock × speed, then sends a frame if one is due.
    fn advance(&mut self) {
        if !self.session.running() {
            self.next_tick_at = Instant::now();
            return;
        }
        let period = Duration::from_secs_f64(TICK_S / self.speed);
        let mut stepped = 0;
        while Instant::now() >= self.next_tick_at && stepped < 16 && self.session.running() {
            let events = self.session.step();
            self.events(events);
            self.next_tick_at += period;
            stepped += 1;
        }
        // Behind by more than a quarter second (a slow machine): slow down, do not spiral.
        if Instant::now().saturating_duration_since(self.next_tick_at) > Duration::from_millis(250) {
            self.next_tick_at = Instant::now();
        }
        if stepped > 0 && self.last_frame_at.elapsed().as_secs_f64() >= 1.0 / FRAME_HZ {
            self.send_frame();
        }
    }

    fn send_frame(&mut self) {
        self.last_frame_at = Instant::now();
        let frame = self.session.frame();
        self.broadcast(&text(&Out::Frame(&frame)));
    }

    fn broadcast(&self, msg: &str) {
        self.tabs.broadcast(msg);
    }

    fn send_to(&self, id: u64, msg: &str) {
        self.tabs.send_to(id, msg);
    }

    fn error(&self, id: u64, seq: Option<u64>, message: String) {
        self.tabs.error(id, seq, message);
    }

    fn append(&mut self, value: &impl Serialize) {
        if let Err(e) = self.log.append(value) {
            self.log_failed(e);
        }
    }

    /// Shown on every page (once per distinct error); teaching goes on.
    fn log_failed(&mut self, e: crate::log::LogError) {
        let message = format!("the session log cannot be written: {e}");
        if self.log_error.as_deref() != Some(message.as_str()) {
            self.broadcast(&text(&Out::Error { seq: None, message: message.clone() }));
            self.log_error = Some(message);
        }
    }

    fn session_info(&self) -> serde_json::Value {
        let cfg = self.session.config();
        let w = &cfg.world;
        let footprint: Vec<[f64; 4]> = cfg
            .sim
            .robot
            .footprint()
            .boxes()
            .iter()
            .map(|b| [b.center[0], b.center[1], b.half[0], b.half[1]])
            .collect();
        let obstacles: Vec<[f64; 3]> = w.obstacles.iter().map(|c| [c.x, c.y, c.r]).collect();
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in
            w.obstacles.iter().map(|c| [c.x, c.y]).chain([[w.protocol.start.x, w.protocol.start.y], w.protocol.goal])
        {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        serde_json::json!({
            "world": w.name,
            "method": cfg.method,
            "mode": cfg.mode,
            "speed": self.speed,
            "explore_rate": cfg.explore_rate,
            "dir": self.opts.dir.display().to_string(),
            "log": self.log.path().display().to_string(),
            "obstacles": obstacles,
            "start": [w.protocol.start.x, w.protocol.start.y, w.protocol.start.yaw],
            "goal": w.protocol.goal,
            "success_radius": w.protocol.success_radius,
            "bounds": [lo[0] - 0.5, lo[1] - 0.5, hi[0] + 0.5, hi[1] + 0.5],
            "footprint": footprint,
            "library": cfg.library,
            "params": appl_nav::params::PARAMS.iter().map(|p| p.name).collect::<Vec<_>>(),
            "trials": self.session.trials(),
            "deploys": self.session.deploys(),
            "heartbeat_timeout_ms": HEARTBEAT_TIMEOUT.as_millis() as u64,
        })
    }

    fn hello(&self, id: u64) {
        let info = self.session_info();
        let (role, message) = if self.teacher == Some(id) {
            ("teacher", None)
        } else {
            ("viewer", Some("Read-only view: another tab is teaching this session. Close it to take over here."))
        };
        self.send_to(id, &text(&Out::Hello { role, message, session: &info }));
        self.send_to(id, &text(&Out::Frame(&self.session.frame())));
        self.send_to(id, &self.state_text());
    }

    fn state_text(&self) -> String {
        text(&Out::State {
            state: self.session.state_name(),
            reason: self.session.pause_reason(),
            mode: self.session.mode(),
            speed: self.speed,
        })
    }

    fn command(&mut self, cmd: Command) {
        match cmd {
            Command::Connect { id, tx } => {
                self.tabs.add(id, tx);
                if self.teacher.is_none() {
                    self.teacher = Some(id);
                    self.last_heartbeat = Some(Instant::now());
                    self.inattention = None;
                }
                self.hello(id);
            }
            Command::Disconnect { id } => {
                self.tabs.remove(id);
                if self.teacher == Some(id) {
                    self.teacher = None;
                    self.last_heartbeat = None;
                    self.pause_for("the teaching tab closed");
                    if let Some(next) = self.tabs.oldest() {
                        self.teacher = Some(next);
                        self.last_heartbeat = Some(Instant::now());
                        self.hello(next);
                    }
                }
            }
            Command::Binary { id } => self.error(id, None, ProtocolError::Binary.to_string()),
            Command::TooLarge { id, bytes } => self.error(id, None, ProtocolError::TooLarge(bytes).to_string()),
            // Only the robot dashboard's handle publishes.
            Command::Publish(_) => {}
            Command::Text { id, text, _permit } => {
                let Some(msg) = self.tabs.parse(id, &text) else { return };
                if self.teacher != Some(id) {
                    if !matches!(msg, ClientMessage::Attention { .. }) {
                        self.error(id, Some(msg.seq()), "read-only view: another tab is teaching".into());
                    }
                    return;
                }
                self.client(id, msg);
            }
        }
    }

    fn client(&mut self, id: u64, msg: ClientMessage) {
        let seq = msg.seq();
        match msg {
            ClientMessage::Attention { visible, focused, gamepad, .. } => {
                self.last_heartbeat = Some(Instant::now());
                self.inattention = if !visible {
                    Some("the page is hidden")
                } else if !focused {
                    Some("the page lost focus")
                } else if gamepad == GamepadState::Disconnected {
                    Some("the gamepad disconnected")
                } else {
                    None
                };
                if let Some(reason) = self.inattention {
                    self.pause_for(reason);
                }
            }
            ClientMessage::Feedback { tick, value, source, .. } => match self.session.feedback(tick, value, source) {
                Ok(ack) => {
                    self.append(&serde_json::json!({
                        "kind": "feedback", "seq": seq, "tick": tick, "window": ack.window, "value": value,
                        "source": source, "counted": ack.counted, "trial": self.session.trial(),
                        "wall_s": self.started.elapsed().as_secs_f64(),
                    }));
                    let out = Out::Ack { seq, tick, window: ack.window, value, counted: ack.counted };
                    self.send_to(id, &text(&out));
                }
                Err(m) => self.error(id, Some(seq), m),
            },
            ClientMessage::Speed { value, .. } => {
                self.speed = value;
                self.session.set_grace_ticks(grace_ticks(value));
                self.broadcast(&self.state_text());
            }
            ClientMessage::Mode { value, .. } => {
                let events = self.session.set_mode(value);
                self.append(
                    &serde_json::json!({"kind": "event", "what": "mode", "mode": value, "tick": self.session.tick()}),
                );
                self.events(events);
            }
            ClientMessage::Control { action, .. } => {
                let events = match action {
                    Control::Start | Control::NextTrial | Control::Deploy => {
                        if let (Some(reason), Mode::NegativeOnly) = (self.inattention, self.session.mode()) {
                            return self.error(id, Some(seq), format!("cannot go on while {reason}"));
                        }
                        self.next_tick_at = Instant::now();
                        match action {
                            Control::Start => self.session.start(),
                            Control::NextTrial => self.session.next_trial(),
                            _ => self.session.deploy(),
                        }
                    }
                    Control::Pause => self.session.pause("paused by the teacher", false),
                    Control::Save => {
                        match self.save() {
                            Ok(path) => self.send_to(id, &text(&Out::Saved { path })),
                            Err(m) => self.error(id, Some(seq), m),
                        }
                        return;
                    }
                };
                self.events(events);
            }
        }
    }

    /// Pauses a taught trial for lost attention (the window it cuts gets no label).
    fn pause_for(&mut self, reason: &str) {
        if self.session.mode() == Mode::NegativeOnly && self.session.activity() == crate::session::Activity::Teaching {
            let events = self.session.pause(reason, true);
            if !events.is_empty() {
                self.append(&serde_json::json!({"kind": "event", "what": "pause", "reason": reason, "tick": self.session.tick()}));
            }
            self.events(events);
        }
    }

    fn check_heartbeat(&mut self) {
        if let Some(t) = self.last_heartbeat
            && t.elapsed() > HEARTBEAT_TIMEOUT
            && self.session.running()
        {
            self.pause_for("the page stopped sending its heartbeat");
        }
    }

    fn save(&mut self) -> Result<String, String> {
        let file = self.opts.dir.join("model.json");
        let mut card = self.opts.card.clone();
        card.wall_s = self.started.elapsed().as_secs_f64();
        card.progress.episodes = self.session.trials().len() as u64;
        card.progress.successes =
            self.session.trials().iter().filter(|t| t.outcome.outcome == "success").count() as u64;
        self.session.learner().save(&file, card).map_err(|e| format!("saving the model: {e}"))?;
        let _ = self.log.sync();
        Ok(file.display().to_string())
    }

    fn events(&mut self, events: Vec<Event>) {
        for e in events {
            if let Err(err) = self.log.record(&e) {
                self.log_failed(err);
            }
            match &e {
                Event::Label(l) => self.broadcast(&text(&Out::Label(l))),
                Event::Sample(_) => {}
                Event::Trial(t) => {
                    self.broadcast(&text(&Out::Trial(t)));
                    // Every finished trial is checkpointed.
                    if let Err(m) = self.save() {
                        self.broadcast(&text(&Out::Error { seq: None, message: m }));
                    }
                }
                Event::Deploy(d) => self.broadcast(&text(&Out::Deploy(d))),
                Event::State => {
                    self.broadcast(&self.state_text());
                    self.send_frame();
                }
            }
        }
    }
}

/// The robot loop's side of the dashboard: publishing never blocks and never grows without
/// bound — while [`DASHBOARD_BACKLOG`] updates wait for the dashboard thread, more are dropped.
#[derive(Clone)]
pub struct Dashboard {
    commands: Sender<Command>,
    pending: Arc<AtomicUsize>,
    dropped: Arc<AtomicU64>,
}

impl Dashboard {
    /// Hands `update` to the dashboard thread; false when it was dropped (the thread is behind
    /// or gone).
    pub fn publish(&self, update: Update) -> bool {
        if self.pending.fetch_add(1, Ordering::AcqRel) >= DASHBOARD_BACKLOG {
            self.pending.fetch_sub(1, Ordering::AcqRel);
            self.dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        if self.commands.send(Command::Publish(Box::new(update))).is_err() {
            self.pending.fetch_sub(1, Ordering::AcqRel);
            self.dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        true
    }

    /// Updates dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// Starts the robot dashboard's thread: every tab gets `info`, the labels of late, the newest
/// frame, and then what the robot loop publishes; nothing a tab sends changes anything. Returns
/// the robot loop's handle and the handle the web server routes to ([`router`], [`serve`]).
pub fn spawn_dashboard(info: RobotInfo) -> (Dashboard, App) {
    let (commands, rx) = channel();
    let pending = Arc::new(AtomicUsize::new(0));
    let info = serde_json::to_value(&info).expect("the dashboard's info serialises");
    let mut hub = DashboardThread { tabs: Tabs::default(), info, frame: None, labels: VecDeque::new() };
    let counter = pending.clone();
    std::thread::Builder::new()
        .name("teach-dashboard".into())
        .spawn(move || {
            while let Ok(cmd) = rx.recv() {
                if matches!(cmd, Command::Publish(_)) {
                    counter.fetch_sub(1, Ordering::AcqRel);
                }
                hub.command(cmd);
            }
        })
        .expect("spawning the dashboard thread");
    let dashboard = Dashboard { commands: commands.clone(), pending, dropped: Arc::new(AtomicU64::new(0)) };
    (dashboard, App { commands, next_id: Arc::new(AtomicU64::new(1)) })
}

/// Shown on every dashboard tab.
const DASHBOARD_MESSAGE: &str =
    "Read-only dashboard of `appl ros teach`: the robot is taught from the joystick, nothing here changes it.";

struct DashboardThread {
    tabs: Tabs,
    /// `hello.session`; its `trials` grow with the `trial` updates.
    info: serde_json::Value,
    frame: Option<Outgoing>,
    labels: VecDeque<Outgoing>,
}

impl DashboardThread {
    fn command(&mut self, cmd: Command) {
        match cmd {
            Command::Connect { id, tx } => {
                self.tabs.add(id, tx);
                let hello = Out::Hello { role: "dashboard", message: Some(DASHBOARD_MESSAGE), session: &self.info };
                self.tabs.send_to(id, &text(&hello));
                for l in &self.labels {
                    self.tabs.send_shared(id, l);
                }
                if let Some(f) = &self.frame {
                    self.tabs.send_shared(id, f);
                }
            }
            Command::Disconnect { id } => self.tabs.remove(id),
            Command::Binary { id } => self.tabs.error(id, None, ProtocolError::Binary.to_string()),
            Command::TooLarge { id, bytes } => self.tabs.error(id, None, ProtocolError::TooLarge(bytes).to_string()),
            Command::Text { id, text, _permit } => {
                // The page's heartbeat asks nothing; anything else is refused.
                if let Some(msg) = self.tabs.parse(id, &text)
                    && !matches!(msg, ClientMessage::Attention { .. })
                {
                    self.tabs.error(
                        id,
                        Some(msg.seq()),
                        "read-only dashboard: the robot is taught from the joystick, not from this page".into(),
                    );
                }
            }
            Command::Publish(update) => self.publish(*update),
        }
    }

    fn publish(&mut self, update: Update) {
        let msg: Outgoing = Arc::from(match &update {
            Update::Frame(f) => serde_json::to_string(&RobotOut::Frame(f)).expect("frames serialise"),
            Update::Label(l) => text(&Out::Label(l)),
            Update::Trial(t) => text(&Out::Trial(t)),
            Update::Saved(s) => serde_json::to_string(&RobotOut::Saved(s)).expect("saves serialise"),
        });
        match update {
            Update::Frame(_) => self.frame = Some(msg.clone()),
            Update::Label(_) => {
                if self.labels.len() == DASHBOARD_LABELS {
                    self.labels.pop_front();
                }
                self.labels.push_back(msg.clone());
            }
            Update::Trial(t) => {
                if let Some(trials) = self.info.get_mut("trials").and_then(|v| v.as_array_mut()) {
                    trials.push(serde_json::to_value(&t).expect("a trial serialises"));
                }
            }
            Update::Saved(_) => {}
        }
        self.tabs.broadcast_shared(&msg);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dashboard::{
        JoystickInfo, LabelCounts, LearnerView, RobotFrame, RobotInfo, SaveView, SavesView, ScanLayout, Topics,
    };
    use crate::protocol::Mode;
    use appl_learn::policy::Method;

    fn info() -> RobotInfo {
        RobotInfo {
            robot: true,
            world: "robot".into(),
            node: "/appl_teach".into(),
            method: Method::Discrete,
            mode: Mode::NegativeOnly,
            explore_rate: 0.3,
            dir: "d".into(),
            log: "d/session.jsonl".into(),
            params: appl_nav::params::PARAMS.iter().map(|p| p.name).collect(),
            library: appl_nav::params::ParamSet::library_all(),
            footprint: vec![[0.0, 0.0, 0.21, 0.155]],
            scan: ScanLayout {
                beams: 720,
                angle_min: -2.35,
                angle_max: 2.35,
                range_max: 30.0,
                clip: 5.0,
                mount: [0.0; 3],
            },
            topics: Topics { scan: "/s".into(), plan: "/p".into(), odometry: "/o".into() },
            joystick: JoystickInfo { topic: "/joy".into(), good: 0, bad: 1, next_trial: 7, timeout_s: 1.5 },
            frame_hz: 10.0,
            trials: Vec::new(),
            deploys: Vec::new(),
        }
    }

    fn frame(tick: u64) -> RobotFrame {
        RobotFrame {
            tick,
            time: tick as f64 * 0.05,
            trial: 1,
            trial_s: 0.0,
            state: "paused",
            reason: Some("waiting".into()),
            mode: Mode::NegativeOnly,
            inputs: None,
            pose: Some([0.0; 3]),
            velocity: Some([0.0; 2]),
            scan: vec![1.0; 720],
            plan: Vec::new(),
            goal_direction: Some(0.0),
            applied: None,
            apply_error: None,
            labels: LabelCounts::default(),
            presses: Vec::new(),
            learner: LearnerView { samples: 0, updates: 0, loss: None },
            trials: 0,
            saves: SavesView::default(),
        }
    }

    fn recv(rx: &mut tokio::sync::mpsc::Receiver<Outgoing>) -> serde_json::Value {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            if let Ok(m) = rx.try_recv() {
                return serde_json::from_str(&m).unwrap();
            }
            assert!(Instant::now() < deadline, "nothing came");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn the_dashboard_fans_out_read_only_and_a_tab_that_does_not_read_loses_messages_not_the_robot() {
        let (dash, app) = spawn_dashboard(info());
        assert!(dash.publish(Update::Frame(Box::new(frame(1)))));
        // A tab that opens late gets the hello and the newest frame.
        let (tx, mut rx) = tokio::sync::mpsc::channel(QUEUE);
        app.commands.send(Command::Connect { id: 1, tx }).unwrap();
        let hello = recv(&mut rx);
        assert_eq!((hello["type"].as_str(), hello["role"].as_str()), (Some("hello"), Some("dashboard")));
        assert_eq!(hello["session"]["robot"], true);
        assert_eq!(hello["session"]["params"].as_array().unwrap().len(), 8);
        let f = recv(&mut rx);
        assert_eq!((f["type"].as_str(), f["tick"].as_u64()), (Some("frame"), Some(1)));
        assert_eq!(f["scan"].as_array().unwrap().len(), 720);
        // What a tab sends is refused (the heartbeat is not answered), malformed text named.
        let sem = Arc::new(tokio::sync::Semaphore::new(4));
        for text in [
            r#"{"type":"attention","seq":1,"visible":true,"focused":true,"gamepad":"none"}"#,
            r#"{"type":"control","seq":2,"action":"start"}"#,
            "{",
        ] {
            let _permit = sem.clone().try_acquire_owned().unwrap();
            app.commands.send(Command::Text { id: 1, text: text.into(), _permit }).unwrap();
        }
        let e = recv(&mut rx);
        assert_eq!((e["type"].as_str(), e["seq"].as_u64()), (Some("error"), Some(2)), "{e}");
        assert!(e["message"].as_str().unwrap().contains("read-only dashboard"));
        let e = recv(&mut rx);
        assert!(e["message"].as_str().unwrap().contains("not a valid message"), "{e}");
        // Labels, trials and saves go out in the browser session's shapes; a trial joins the
        // hello of later tabs.
        let label = crate::session::LabelMade {
            window: 3,
            trial: 1,
            tick_start: 21,
            tick_end: 31,
            set: Some(0),
            set_name: "default".into(),
            value: Some(crate::protocol::Judgement::Bad),
            presses: 1,
            exploring: false,
        };
        dash.publish(Update::Label(label));
        let trial = crate::session::TrialResult {
            trial: 1,
            outcome: crate::session::Outcome { outcome: "ended".into(), time_s: 3.0, path_length_m: 1.0 },
            good: 4,
            bad: 1,
        };
        dash.publish(Update::Trial(trial));
        dash.publish(Update::Saved(SaveView { time: 3.0, path: "d/model.json".into(), error: None }));
        let l = recv(&mut rx);
        assert_eq!(
            (l["type"].as_str(), l["value"].as_str(), l["window"].as_u64()),
            (Some("label"), Some("bad"), Some(3))
        );
        assert_eq!(recv(&mut rx)["type"], "trial");
        let s = recv(&mut rx);
        assert_eq!((s["type"].as_str(), s["path"].as_str()), (Some("saved"), Some("d/model.json")));
        let (tx2, mut rx2) = tokio::sync::mpsc::channel(QUEUE);
        app.commands.send(Command::Connect { id: 2, tx: tx2 }).unwrap();
        let hello = recv(&mut rx2);
        assert_eq!(hello["session"]["trials"].as_array().unwrap().len(), 1);
        assert_eq!(recv(&mut rx2)["type"], "label", "the timeline's labels come before the frame");
        assert_eq!(recv(&mut rx2)["type"], "frame");
        // Tab 1 stops reading: its queue fills, and publishing never waits; tab 2 reads on.
        let end = QUEUE as u64 * 3;
        let tick_of = |m: Outgoing| serde_json::from_str::<serde_json::Value>(&m).unwrap()["tick"].as_u64();
        let (mut slowest, mut dropped) = (Duration::ZERO, 0);
        let mut last = 0;
        for tick in 2..end {
            // Every frame reaches the dashboard's thread (a refused one is offered again), so
            // that the silent tab is offered them all.
            loop {
                let t0 = Instant::now();
                let accepted = dash.publish(Update::Frame(Box::new(frame(tick))));
                slowest = slowest.max(t0.elapsed());
                if accepted {
                    break;
                }
                dropped += 1;
                std::thread::sleep(Duration::from_millis(1));
            }
            while let Ok(m) = rx2.try_recv() {
                last = tick_of(m).unwrap_or(last);
            }
        }
        assert!(slowest < Duration::from_millis(50), "publishing waited {slowest:?}");
        assert_eq!(dash.dropped(), dropped);
        while !dash.publish(Update::Frame(Box::new(frame(end)))) {
            std::thread::sleep(Duration::from_millis(5));
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        while last < end {
            assert!(Instant::now() < deadline, "the reading tab did not get the last frame: {last}");
            if let Ok(m) = rx2.try_recv() {
                last = tick_of(m).unwrap_or(last);
            }
        }
        let mut queued = 0;
        while rx.try_recv().is_ok() {
            queued += 1;
        }
        assert_eq!(queued, QUEUE, "the silent tab's queue is full, and bounded");
    }
}
