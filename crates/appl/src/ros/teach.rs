//! `appl ros teach`: `appl teach` on the robot. The robot drives as move_base drives it (goals
//! are sent as usual); this node picks θ every second (30 % at random), applies it as
//! `appl ros deploy` does, and turns the teacher's joystick (sensor_msgs/Joy) into labels, one
//! per half-second, that the model learns from in the background. The rules are
//! `appl_ros::teach`'s (windows, modes, the joystick-silence pause); the session log and the
//! model are appl-teach's, so `appl train --from-session` and `appl run --policy` take a robot
//! session as they take a browser one. With `--dashboard ADDR` the teaching page is served
//! on ADDR in its read-only robot mode (`appl_ros::dashboard` builds the frames,
//! `appl_teach::server::spawn_dashboard` fans them out; the loop never waits for a tab).

use super::robot::{Failures, Robot};
use super::{load_config, log, runtime};
use anyhow::{Context, Result, bail};
use appl_learn::checkpoint::ModelCard;
use appl_learn::train::Hyper;
use appl_ros::config::RosConfig;
use appl_ros::dashboard::{DashboardState, RobotView};
use appl_ros::decide::{DecideError, Observed};
use appl_ros::msgs::sensor_msgs;
use appl_ros::teach::{Output, ROBOT_WORLD, RobotTeach, RobotTeachConfig, TICK_S};
use appl_teach::dashboard::{JoystickInfo, RobotInfo, ScanLayout, Topics, Update};
use appl_teach::learner::{BackgroundLearner, Learn, teach_hyper};
use appl_teach::log::{self, Header, LOG_VERSION, SessionLog};
use appl_teach::protocol::Judgement;
use appl_teach::session::{Event, Resume};
use clap::Args;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(Args)]
pub struct TeachArgs {
    /// Session directory (session.jsonl, model.json); default appl-results/ros-teach/session-N.
    #[arg(long, conflicts_with = "resume")]
    pub out: Option<PathBuf>,
    /// Continue the robot session in DIR: its log's samples, counters and model.
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// negative-only (the paper: every 0.5 s, no press = good, B = bad) or explicit (A = good,
    /// B = bad, silence = no label). Default: negative-only, or the resumed session's mode.
    #[arg(long)]
    pub mode: Option<String>,
    /// apple-disc (the paper's physical study) or apple-cont.
    #[arg(long, default_value = "apple-disc")]
    pub method: String,
    /// Share of the 1 s parameter picks made at random while teaching.
    #[arg(long, default_value_t = 0.3)]
    pub explore: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Topic and service names, the joystick's topic and buttons, timings (TOML, see
    /// `appl_ros::config`); the Jackal's and an Xbox pad's by default.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Stop after this many seconds (θ periods); default: until Ctrl-C. Either way the trial
    /// in progress is labelled and logged and the model saved.
    #[arg(long)]
    pub periods: Option<u64>,
    /// Serve a read-only dashboard of the session on ADDR (e.g. 127.0.0.1:8080; port 0 picks a
    /// free one): the teaching page showing the scan around the robot, the plan, the odometry
    /// trail, the θ applied, the teaching state, the labels, presses, learning and saves. Off
    /// by default.
    #[arg(long, value_name = "ADDR")]
    pub dashboard: Option<std::net::SocketAddr>,
    #[command(flatten)]
    pub learner: crate::commands::LearnerFiles,
}

/// The dashboard gets a frame every this many ticks (10 Hz).
const DASHBOARD_EVERY: u64 = (1.0 / (TICK_S * appl_teach::dashboard::FRAME_HZ)) as u64;

/// Set by SIGINT / SIGTERM: the loop finishes the trial, saves and exits.
static STOP: AtomicBool = AtomicBool::new(false);

#[cfg(unix)]
extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

fn catch_signals() {
    #[cfg(unix)]
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        libc::signal(libc::SIGINT, handler);
        libc::signal(libc::SIGTERM, handler);
    }
}

pub fn run(args: &TeachArgs) -> Result<()> {
    if !(0.0..=1.0).contains(&args.explore) {
        bail!("--explore {} is outside [0, 1]", args.explore);
    }
    let config = load_config(args.config.as_deref())?;
    let (dir, header, learner, resume, log) = match &args.resume {
        Some(dir) => resume_session(args, dir)?,
        None => new_session(args)?,
    };
    let hyper = teach_hyper(header.method);
    let cfg = RobotTeachConfig {
        mode: header.mode,
        library: header.library.clone(),
        explore_rate: header.explore_rate,
        normalization: hyper.normalization,
        scale: header.scale.clone(),
        joystick: config.joystick.clone(),
        seed: header.seed,
    };
    let info = args.dashboard.map(|_| dashboard_info(&config, &header, &dir, &log, &hyper, &resume));
    let card = card(&header, hyper);
    let session = RobotTeach::new(cfg, learner, resume).map_err(anyhow::Error::msg)?;
    catch_signals();
    runtime()?.block_on(async move {
        let dash = match (args.dashboard, info) {
            (Some(addr), Some(info)) => Some(Dash::serve(addr, info, &config.joystick.topic).await?),
            _ => None,
        };
        teach(args, &config, Teacher { session, log, dir, card, started: Instant::now(), dash }).await
    })
}

/// What every dashboard tab is told once.
fn dashboard_info(
    config: &RosConfig,
    header: &Header,
    dir: &Path,
    log: &SessionLog,
    hyper: &Hyper,
    resume: &Resume,
) -> RobotInfo {
    let laser = appl_sim::LaserConfig::default();
    let footprint = appl_sim::JackalConfig::default().footprint();
    RobotInfo {
        robot: true,
        world: ROBOT_WORLD.into(),
        node: format!("/{}", config.node("appl_teach")),
        method: header.method,
        mode: header.mode,
        explore_rate: header.explore_rate,
        dir: dir.display().to_string(),
        log: log.path().display().to_string(),
        params: appl_nav::params::PARAMS.iter().map(|p| p.name).collect(),
        library: header.library.clone(),
        footprint: footprint.boxes().iter().map(|b| [b.center[0], b.center[1], b.half[0], b.half[1]]).collect(),
        scan: ScanLayout {
            beams: laser.beams,
            angle_min: laser.min_angle,
            angle_max: laser.max_angle,
            range_max: laser.range_max,
            clip: hyper.normalization.range_clip_m as f64,
            mount: [laser.mount.x, laser.mount.y, laser.mount.yaw],
        },
        topics: Topics {
            scan: config.topics.scan.clone(),
            plan: config.topics.plan.clone(),
            odometry: config.topics.odometry.clone(),
        },
        joystick: JoystickInfo {
            topic: config.joystick.topic.clone(),
            good: config.joystick.good,
            bad: config.joystick.bad,
            next_trial: config.joystick.next_trial,
            timeout_s: config.joystick.timeout_s,
        },
        frame_hz: appl_teach::dashboard::FRAME_HZ,
        trials: resume.trials.clone(),
        deploys: Vec::new(),
    }
}

/// The dashboard: its state and the handle its frames go out through.
struct Dash {
    state: DashboardState,
    out: appl_teach::server::Dashboard,
}

impl Dash {
    /// Binds `addr` and serves the page on this runtime's workers.
    async fn serve(addr: std::net::SocketAddr, info: RobotInfo, joy_topic: &str) -> Result<Dash> {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .with_context(|| format!("--dashboard {addr}: cannot listen there"))?;
        let bound = listener.local_addr()?;
        if !bound.ip().is_loopback() {
            log(&format!(
                "warning: the dashboard listens on {} — anyone who can reach this machine can watch the session (read-only)",
                bound.ip()
            ));
        }
        let (out, app) = appl_teach::server::spawn_dashboard(info);
        tokio::spawn(async move {
            if let Err(e) = appl_teach::server::serve(listener, app).await {
                log(&format!("the dashboard stopped: {e}"));
            }
        });
        log(&format!("dashboard: http://{bound}/ (read-only)"));
        Ok(Dash { state: DashboardState::new(joy_topic), out })
    }

    fn frame(&mut self, session: &mut RobotTeach, robot: &Robot, observed: &Result<Observed, DecideError>, time: f64) {
        let plan = robot.plan_points();
        let error = observed.as_ref().err().map(|e| e.to_string());
        let view = RobotView { observed: observed.as_ref().map_err(|_| error.as_deref().unwrap_or("")), plan: &plan };
        let frame = self.state.frame(session, view, time);
        self.out.publish(Update::Frame(Box::new(frame)));
    }
}

fn card(header: &Header, hyper: Hyper) -> ModelCard {
    ModelCard { worlds: ROBOT_WORLD.into(), ..crate::commands::session_card(header, hyper) }
}

/// The session and where it is written.
struct Teacher {
    session: RobotTeach,
    log: SessionLog,
    dir: PathBuf,
    card: ModelCard,
    started: Instant,
    dash: Option<Dash>,
}

impl Teacher {
    fn append(&mut self, value: &serde_json::Value) {
        if let Err(e) = self.log.append(value) {
            log(&format!("the session log cannot be written: {e}"));
        }
    }

    fn save(&mut self) {
        let file = self.dir.join("model.json");
        let mut card = self.card.clone();
        card.wall_s = self.started.elapsed().as_secs_f64();
        card.progress.episodes = self.session.trials().len() as u64;
        let result = match self.session.learner().map(|l| l.save(&file, card)) {
            Some(r) => r,
            None => Err("the session has no learner".to_string()),
        };
        match &result {
            Ok(()) => log(&format!("saved {}", file.display())),
            Err(e) => log(&format!("saving the model: {e}")),
        }
        let _ = self.log.sync();
        if let Some(d) = &mut self.dash {
            let time = self.started.elapsed().as_secs_f64();
            let save = d.state.saved(time, file.display().to_string(), result.err());
            d.out.publish(Update::Saved(save));
        }
    }
}

type Prepared = (PathBuf, Header, Box<dyn Learn>, Resume, SessionLog);

fn new_session(args: &TeachArgs) -> Result<Prepared> {
    let (method, mode, library, hyper) =
        crate::commands::teaching_choices(&args.method, args.mode.as_deref(), &args.learner)?;
    let dir = match &args.out {
        Some(d) => {
            if d.join(log::LOG_FILE).exists() {
                bail!("{} already holds a session: pass --resume {} to continue it", d.display(), d.display());
            }
            d.clone()
        }
        None => {
            let base = crate::default_results_dir().join("ros-teach");
            (1..).map(|n| base.join(format!("session-{n}"))).find(|d| !d.exists()).expect("some number is free")
        }
    };
    let header = Header {
        kind: "session".into(),
        version: LOG_VERSION,
        world: ROBOT_WORLD.into(),
        method,
        mode,
        explore_rate: args.explore,
        seed: args.seed,
        scale: hyper.scale.clone(),
        library,
        // The robot is a Jackal: `appl train --from-session` and a resumed session take the
        // default --physics jackal.
        physics: appl_sim::Physics::Jackal,
    };
    let learner = hyper.learner(header.library.len(), args.seed)?;
    let log = SessionLog::create(&dir, &header)?;
    Ok((dir, header, Box::new(BackgroundLearner::new(learner, hyper, args.seed)), Resume::default(), log))
}

fn resume_session(args: &TeachArgs, dir: &Path) -> Result<Prepared> {
    let recovered = log::read(dir).with_context(|| format!("--resume {}", dir.display()))?;
    if recovered.dropped_tail > 0 {
        log(&format!(
            "note: the last line of {} was cut short ({} bytes, a crash mid-write) and was removed",
            dir.join(log::LOG_FILE).display(),
            recovered.dropped_tail
        ));
    }
    let mut header = recovered.header;
    if header.world != ROBOT_WORLD {
        bail!(
            "--resume {}: a browser session (world {}); continue it with `appl teach --resume {}`",
            dir.display(),
            header.world,
            dir.display()
        );
    }
    if let Some(m) = &args.mode {
        header.mode = m.parse().map_err(anyhow::Error::msg).context("--mode")?;
    }
    // As `appl teach --resume`: a checkpoint cut short (or none yet) is learned again from the log.
    let (learner, note) = appl_teach::learner::restore(dir, &header, recovered.samples, teach_hyper(header.method))
        .with_context(|| format!("--resume {}", dir.display()))?;
    if let Some(note) = note {
        log(&format!("note: {note}"));
    }
    let learner: Box<dyn Learn> = Box::new(learner);
    let mut log = SessionLog::reopen(dir)?;
    log.append(
        &serde_json::json!({"kind": "event", "what": "resume", "tick": recovered.resume.tick, "mode": header.mode}),
    )?;
    super::log(&format!(
        "resuming {}: {} trials, {} labels ({} bad)",
        dir.display(),
        recovered.resume.trials.len(),
        recovered.resume.good + recovered.resume.bad,
        recovered.resume.bad
    ));
    Ok((dir.to_path_buf(), header, learner, recovered.resume, log))
}

fn value_name(v: Option<Judgement>) -> &'static str {
    match v {
        Some(Judgement::Good) => "good",
        Some(Judgement::Bad) => "bad",
        None => "none",
    }
}

async fn teach(args: &TeachArgs, config: &RosConfig, mut t: Teacher) -> Result<()> {
    let node = config.node("appl_teach");
    let mut robot = Robot::connect(config, node).await?;
    let joy_topic = &config.joystick.topic;
    let mut joys = robot
        .nh
        .subscribe::<sensor_msgs::Joy>(joy_topic, 100)
        .await
        .with_context(|| format!("subscribing to {joy_topic}"))?;
    // Every message, not just the newest: a press may last less than a period.
    let (joy_tx, joy_rx) = std::sync::mpsc::channel::<Vec<i32>>();
    let (errors, topic) = (robot.errors(), joy_topic.clone());
    tokio::spawn(async move {
        let mut failing = false;
        while let Some(next) = joys.next().await {
            match next {
                Ok(msg) => {
                    failing = false;
                    if joy_tx.send(msg.buttons).is_err() {
                        return;
                    }
                }
                Err(e) => {
                    if !failing {
                        let _ = errors.send(format!("a message on {topic} could not be read: {e}"));
                    }
                    failing = true;
                }
            }
        }
    });
    log(&format!(
        "ready: /{node} teaching ({}, {} mode) — session in {}; joystick {} (good = button {}, bad = button {}, next trial = button {}); waiting for the joystick",
        t.card.method,
        t.session.mode(),
        t.dir.display(),
        joy_topic,
        config.joystick.good,
        config.joystick.bad,
        config.joystick.next_trial
    ));
    let mut interval = tokio::time::interval(Duration::from_secs_f64(TICK_S));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut failures = Failures::default();
    let mut ticks = 0u64;
    let limit = args.periods.map(|p| p * (1.0 / TICK_S).round() as u64);
    let mut presses = 0u64;
    while !STOP.load(Ordering::SeqCst) && limit.is_none_or(|n| ticks < n) {
        interval.tick().await;
        ticks += 1;
        let now = Instant::now();
        let time = robot.time(now);
        for e in robot.transport_errors() {
            log(&format!("t={time:.2} {e}"));
        }
        let observed = robot.observe(now);
        match &observed {
            Ok(_) => failures.clear(time),
            Err(e) => {
                failures.fail(e.kind(), format!("t={time:.2} no observation: {e}; θ stays, no half-second is judged"))
            }
        }
        let messages: Vec<Vec<i32>> = joy_rx.try_iter().collect();
        let refs: Vec<&[i32]> = messages.iter().map(Vec::as_slice).collect();
        let outputs = t.session.step(observed.as_ref().map_err(|e| e.to_string()), &refs);
        for o in outputs {
            if let Some(d) = &mut t.dash {
                d.state.observe(&o, time);
            }
            match o {
                Output::Apply(theta) => {
                    let failed = robot.apply(&theta).await?;
                    if failed.is_empty() {
                        failures.clear(time);
                        log(&format!("t={time:.2} applied θ {} {}", theta.name, theta.describe()));
                        if let Some(d) = &mut t.dash {
                            d.state.applied(&t.session, time);
                        }
                    } else {
                        t.session.apply_failed();
                        if let Some(d) = &mut t.dash {
                            let all: Vec<String> = failed.iter().map(|(s, e)| format!("{s}: {e}")).collect();
                            d.state.apply_failed(all.join("; "));
                        }
                        for (service, e) in failed {
                            failures.fail(&service, format!("t={time:.2} {e}; the half-second gets no label"));
                        }
                    }
                }
                Output::Feedback { tick, window, value, counted, trial } => {
                    presses += 1;
                    t.append(&serde_json::json!({
                        "kind": "feedback", "seq": presses, "tick": tick, "window": window, "value": value,
                        "source": "gamepad", "counted": counted, "trial": trial,
                        "wall_s": t.started.elapsed().as_secs_f64(),
                    }));
                    log(&format!("t={time:.2} {} press for window {window}", value_name(Some(value))));
                }
                Output::Pause { tick, reason } => {
                    t.append(&serde_json::json!({"kind": "event", "what": "pause", "reason": reason, "tick": tick}));
                    log(&format!("t={time:.2} paused: {reason}; θ stays, no labels"));
                }
                Output::GoOn { tick, reason } => {
                    t.append(&serde_json::json!({"kind": "event", "what": "go_on", "reason": reason, "tick": tick}));
                    log(&format!("t={time:.2} teaching: {reason}"));
                }
                Output::Note(n) => log(&format!("t={time:.2} {n}")),
                Output::Session(e) => record(&mut t, &e, time),
            }
        }
        if ticks.is_multiple_of(DASHBOARD_EVERY)
            && let Some(d) = &mut t.dash
        {
            d.frame(&mut t.session, &robot, &observed, time);
        }
    }
    let time = robot.time(Instant::now());
    for o in t.session.finish() {
        if let Some(d) = &mut t.dash {
            d.state.observe(&o, time);
        }
        if let Output::Session(e) = o {
            record(&mut t, &e, time);
        }
    }
    if let Some(d) = &mut t.dash {
        d.state.stopped();
        let observed = robot.observe(Instant::now());
        d.frame(&mut t.session, &robot, &observed, time);
        // The last frame and save reach the open tabs before the process ends.
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    let (good, bad) = t.session.label_totals();
    log(&format!("t={time:.2} stopped: {} labels ({bad} bad) in {}", good + bad, t.dir.display()));
    Ok(())
}

/// A label, sample or trial: logged as the browser session logs it; a finished trial is
/// checkpointed.
fn record(t: &mut Teacher, e: &Event, time: f64) {
    if let Err(err) = t.log.record(e) {
        log(&format!("the session log cannot be written: {err}"));
    }
    if let Some(d) = &t.dash {
        match e {
            Event::Label(l) => {
                d.out.publish(Update::Label(l.clone()));
            }
            Event::Trial(tr) => {
                d.out.publish(Update::Trial(tr.clone()));
            }
            _ => {}
        }
    }
    match e {
        Event::Label(l) => log(&format!(
            "t={time:.2} label window {} (trial {}): {} — θ {}{}",
            l.window,
            l.trial,
            value_name(l.value),
            l.set_name,
            if l.exploring { " (exploring)" } else { "" }
        )),
        Event::Trial(tr) => {
            log(&format!(
                "t={time:.2} trial {} ended: {:.1} s, {:.1} m, {} good, {} bad",
                tr.trial, tr.outcome.time_s, tr.outcome.path_length_m, tr.good, tr.bad
            ));
            t.save();
        }
        _ => {}
    }
}
