//! `appl teach`: a person teaches the planner live in the browser (crates/appl-teach).

use anyhow::{Context, Result, bail};
use appl_learn::checkpoint::ModelCard;
use appl_teach::learner::{BackgroundLearner, Learn, teach_hyper};
use appl_teach::log::{self, Header, LOG_VERSION, SessionLog};
use appl_teach::server::{self, ServeOptions};
use appl_teach::session::{Resume, SessionConfig, TeachSession};
use clap::Args;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct TeachArgs {
    /// The world to teach in (one world spec). Default: a BARN test world where Default DWA is
    /// slow and times out 3 runs in 10, while faster sets can get through in seconds.
    #[arg(long, default_value = "barn:252")]
    pub world: String,
    /// Port on the address given by --bind (0: any free port).
    #[arg(long, default_value_t = 7878)]
    pub port: u16,
    /// Address to listen on. Anything but loopback lets other machines drive the robot and is
    /// warned about.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: IpAddr,
    /// negative-only (the paper: every 0.5 s, no press = good, a press = bad) or explicit
    /// (good and bad both pressed, silence = no label). Default: negative-only, or the resumed
    /// session's mode.
    #[arg(long)]
    pub mode: Option<String>,
    /// apple-disc (the paper's physical study) or apple-cont.
    #[arg(long, default_value = "apple-disc")]
    pub method: String,
    /// Share of the 1 s parameter picks made at random while teaching.
    #[arg(long, default_value_t = 0.3)]
    pub explore: f64,
    /// Playback speed at the start (0.25–4 × real time; the page changes it).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Session directory (session.jsonl, model.json); default appl-results/teach/session-N.
    #[arg(long, conflicts_with = "resume")]
    pub out: Option<PathBuf>,
    /// Continue the session in DIR: its log's samples, counters and model.
    #[arg(long)]
    pub resume: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub learner: crate::commands::LearnerFiles,
    #[command(flatten)]
    pub stack: crate::commands::StackArgs,
}

pub fn teach(args: &TeachArgs) -> Result<()> {
    if !(appl_teach::protocol::SPEED_RANGE.0..=appl_teach::protocol::SPEED_RANGE.1).contains(&args.speed) {
        bail!("--speed {} is outside 0.25..=4", args.speed);
    }
    if !(0.0..=1.0).contains(&args.explore) {
        bail!("--explore {} is outside [0, 1]", args.explore);
    }
    let nav = args.stack.nav()?;
    let tier = nav.tier;
    let (dir, header, learner, resume, log) = match &args.resume {
        Some(dir) => resume_session(args, dir)?,
        None => new_session(args)?,
    };
    let world = header.world.parse::<appl_world::spec::WorldSpec>()?.load()?;
    let [world] =
        <[_; 1]>::try_from(world).map_err(|w| anyhow::anyhow!("--world names {} worlds, teach takes one", w.len()))?;
    let hyper = teach_hyper(header.method);
    let cfg = SessionConfig {
        world,
        mode: header.mode,
        method: header.method,
        library: header.library.clone(),
        explore_rate: header.explore_rate,
        normalization: hyper.normalization,
        scale: header.scale.clone(),
        sim: args.stack.sim(),
        nav,
        seed: header.seed,
    };
    let card = ModelCard { tier, physics: args.stack.physics.into(), ..crate::commands::session_card(&header, hyper) };
    let session = TeachSession::new(cfg, learner, resume).map_err(anyhow::Error::msg)?;
    let app = server::spawn_session(session, log, ServeOptions { dir: dir.clone(), speed: args.speed, card });
    if !args.bind.is_loopback() {
        eprintln!(
            "warning: listening on {} — anyone who can reach this machine can watch and teach the robot",
            args.bind
        );
    }
    server::serve_blocking(SocketAddr::new(args.bind, args.port), app, |addr| {
        let host = if addr.ip().is_unspecified() { IpAddr::V4(Ipv4Addr::LOCALHOST) } else { addr.ip() };
        println!("teaching {} ({}, {} mode) — session in {}", header.world, header.method, header.mode, dir.display());
        println!(
            "open http://{}/ in a browser (Ctrl-C to stop; everything is already saved)",
            SocketAddr::new(host, addr.port())
        );
    })
    .with_context(|| format!("cannot listen on {}:{}", args.bind, args.port))
}

type Prepared = (PathBuf, Header, Box<dyn Learn>, Resume, SessionLog);

fn new_session(args: &TeachArgs) -> Result<Prepared> {
    let (method, mode, library, hyper) =
        crate::commands::teaching_choices(&args.method, args.mode.as_deref(), &args.learner)?;
    // One world; checked before anything is written.
    let worlds = args.world.parse::<appl_world::spec::WorldSpec>()?.load()?;
    if worlds.len() != 1 {
        bail!("--world {} names {} worlds, teach takes one", args.world, worlds.len());
    }
    let dir = match &args.out {
        Some(d) => {
            if d.join(log::LOG_FILE).exists() {
                bail!("{} already holds a session: pass --resume {} to continue it", d.display(), d.display());
            }
            d.clone()
        }
        None => next_session_dir(&crate::default_results_dir().join("teach")),
    };
    let header = Header {
        kind: "session".into(),
        version: LOG_VERSION,
        world: worlds[0].name.clone(),
        method,
        mode,
        explore_rate: args.explore,
        seed: args.seed,
        scale: hyper.scale.clone(),
        library,
        physics: args.stack.physics.into(),
    };
    let learner = hyper.learner(header.library.len(), args.seed)?;
    let log = SessionLog::create(&dir, &header)?;
    Ok((dir, header, Box::new(BackgroundLearner::new(learner, hyper, args.seed)), Resume::default(), log))
}

fn resume_session(args: &TeachArgs, dir: &Path) -> Result<Prepared> {
    let recovered = log::read(dir).with_context(|| format!("--resume {}", dir.display()))?;
    if recovered.dropped_tail > 0 {
        eprintln!(
            "note: the last line of {} was cut short ({} bytes, a crash mid-write) and was removed",
            dir.join(log::LOG_FILE).display(),
            recovered.dropped_tail
        );
    }
    let mut header = recovered.header;
    // Before anything is written to the log: a session this command cannot continue is refused
    // as it was found.
    if header.world == appl_teach::windows::ROBOT_WORLD {
        bail!(
            "--resume {}: this session was taught on a robot (`appl ros teach`); continue it with `appl ros teach --resume {}`",
            dir.display(),
            dir.display()
        );
    }
    header
        .world
        .parse::<appl_world::spec::WorldSpec>()?
        .load()
        .with_context(|| format!("--resume {}", dir.display()))?;
    crate::commands::same_session_physics(&header, args.stack.physics, dir)?;
    if let Some(m) = &args.mode {
        header.mode = m.parse().map_err(anyhow::Error::msg).context("--mode")?;
    }
    let (learner, note) = appl_teach::learner::restore(dir, &header, recovered.samples, teach_hyper(header.method))
        .with_context(|| format!("--resume {}", dir.display()))?;
    if let Some(note) = note {
        eprintln!("note: {note}");
    }
    let learner: Box<dyn Learn> = Box::new(learner);
    let mut log = SessionLog::reopen(dir)?;
    log.append(
        &serde_json::json!({"kind": "event", "what": "resume", "tick": recovered.resume.tick, "mode": header.mode}),
    )?;
    println!(
        "resuming {}: {} trials, {} labels ({} bad)",
        dir.display(),
        recovered.resume.trials.len(),
        recovered.resume.good + recovered.resume.bad,
        recovered.resume.bad
    );
    Ok((dir.to_path_buf(), header, learner, recovered.resume, log))
}

/// `base/session-N` for the first N not taken.
fn next_session_dir(base: &Path) -> PathBuf {
    (1..).map(|n| base.join(format!("session-{n}"))).find(|d| !d.exists()).expect("some number is free")
}
