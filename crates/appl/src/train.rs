//! `appl train`: APPLE's online training on the BARN training worlds, with a progress bar, a
//! learning curve (CSV + PNG) and checkpoints in the output directory. The baselines APPLI and
//! APPLR train through the same command (`crate::baselines`).

use anyhow::{Context, Result, bail};
use appl_learn::checkpoint::{self, MethodHyper, Model, ModelCard};
use appl_learn::chunks::{ChunkRecord, ChunkWriter};
use appl_learn::feedback::{BinScheme, BinsChoice, Levels};
use appl_learn::policy::{LearnerState, Method};
use appl_learn::train::{
    EveryRound, Hyper, Progress, Round, RoundState, RoundStats, Start, TrainSpec, train as train_loop,
};
use appl_nav::params::ParamSet;
use appl_world::spec::WorldSpec;
use clap::Args;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

#[derive(Args)]
pub struct TrainArgs {
    /// apple-disc (library + DQN-like head, ε-greedy), apple-cont (actor–critic over the box),
    /// or the baselines appli (context classifier over the library) and applr (TD3 in θ space).
    #[arg(long, default_value = "apple-disc")]
    pub method: String,
    /// Feedback levels: 2, 3, 5, 10, … or inf (continuous feedback). APPLE only.
    #[arg(long, default_value = "3")]
    pub levels: String,
    /// How the feedback levels divide the oracle's values (APPLE, discrete levels): `equal` (L
    /// equal bins over [0, 2] m/s, the default), `equal-top` (L equal bins over [0, v_top], the
    /// largest max_vel_x the method can choose), `quantile` (an equal share of the oracle's
    /// values per level, fitted once on Default and library driving in --world and saved in the
    /// card) or the edges themselves (`0,0.3,0.6,2`: L + 1 increasing numbers, m/s). Overrides
    /// `[scale]` in --hyper.
    #[arg(long)]
    pub bins: Option<String>,
    /// The training budget: feedback signals for APPLE (default 20000; the paper: 2500000),
    /// labelled context scans for APPLI (default 15000), environment steps of 1 s for APPLR
    /// (default 20000).
    #[arg(long, visible_alias = "budget")]
    pub feedback: Option<u64>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output directory (model.json, model.safetensors, curve.csv, curve.png).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Training worlds.
    #[arg(long, default_value = "barn:train")]
    pub world: String,
    #[command(flatten)]
    pub learner: crate::commands::LearnerFiles,
    /// Collector threads (default: all cores); a run is deterministic for a seed and this count.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Continue from the checkpoint in --out up to --feedback signals.
    #[arg(long)]
    pub resume: bool,
    /// Save a checkpoint every this many feedback signals (default: a tenth of the budget).
    #[arg(long)]
    pub checkpoint_every: Option<u64>,
    #[command(flatten)]
    pub stack: crate::commands::StackArgs,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Train offline from a recorded sample log (JSON lines, the teaching session's format)
    /// instead of driving: no simulator, no oracle.
    #[arg(long, conflicts_with = "resume")]
    pub from_samples: Option<PathBuf>,
    /// Retrain offline from a teaching session directory (`appl teach`): its log's samples, with
    /// the session's method, library and 2 feedback levels. Default --out: DIR/offline.
    #[arg(long, conflicts_with_all = ["resume", "from_samples"])]
    pub from_session: Option<PathBuf>,
    /// Train offline from a `rosbag record` of a robot run with a teacher's joystick (the
    /// topics `appl ros teach` reads, the joystick and the servers' `parameter_updates`): the
    /// samples the live session would have made, written to DIR/rosbag-samples.jsonl and trained
    /// on as --from-samples does. Needs the `ros` feature. Default --out: appl-results/rosbag-NAME.
    #[arg(long, conflicts_with_all = ["resume", "from_samples", "from_session"])]
    pub from_rosbag: Option<PathBuf>,
    /// --from-rosbag: topic, service and joystick names (TOML, as `appl ros … --config`); the
    /// Jackal's and an Xbox pad's by default.
    #[arg(long, requires = "from_rosbag")]
    pub config: Option<PathBuf>,
    /// --from-rosbag: the mode the teacher pressed in — negative-only (the default: every
    /// 0.5 s, no press = good, B = bad) or explicit (A = good, B = bad, silence = no label).
    #[arg(long, requires = "from_rosbag")]
    pub mode: Option<String>,
    /// --from-rosbag: θ where the bag has no dynamic_reconfigure update (as `appl run --params`;
    /// default: `default`, θ1).
    #[arg(long, requires = "from_rosbag")]
    pub params: Option<String>,
    /// Network updates for --from-samples / --from-session / --from-rosbag (default:
    /// updates_per_sample × samples, at least 1000).
    #[arg(long)]
    pub updates: Option<u64>,
}

/// Reads a library file.
pub fn load_library(path: &Path) -> Result<Vec<ParamSet>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    appl_nav::params::parse_library(&text, appl_nav::params::LibraryFormat::of_path(path))
        .with_context(|| format!("library {}", path.display()))
}

/// `base` with the fields of a TOML file replaced (nested tables merge field by field); an
/// unknown field is an error naming its dotted path.
pub fn load_hyper<T: serde::Serialize + serde::de::DeserializeOwned>(
    base: T,
    path: &Path,
    validate: impl Fn(&T) -> std::result::Result<(), String>,
) -> Result<T> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let hyper =
        appl_learn::overrides::apply(&base, &text).with_context(|| format!("hyperparameters {}", path.display()))?;
    validate(&hyper).map_err(|m| anyhow::anyhow!("hyperparameters {}: {m}", path.display()))?;
    Ok(hyper)
}

/// The learning-curve columns.
const CURVE_HEADER: &str = "feedback,periods,episodes,updates,wall_s,epsilon,alpha,entropy,loss,mean_feedback,episodes_ended,success_rate,mean_time_s,dataset_len";

fn curve_row(s: &RoundStats, wall_s: f64) -> String {
    let p = &s.progress;
    format!(
        "{},{},{},{},{:.2},{:.4},{:.5},{:.4},{:.5},{:.4},{},{:.4},{:.3},{}",
        p.feedback,
        p.periods,
        p.episodes,
        p.updates,
        wall_s,
        s.epsilon,
        s.alpha,
        s.entropy,
        s.loss,
        s.mean_feedback,
        s.episodes_ended,
        s.success_rate,
        s.mean_time_s,
        s.dataset_len
    )
}

/// The APPLE learning curve's chart.
fn curve_chart(title: &str, rows: &[String], method: Method) -> appl_render::Chart {
    use crate::curve::{column, smooth};
    use appl_render::{Chart, Panel};
    let col = |i: usize| column(rows, 0, i);
    let explore = match method {
        Method::Discrete => Panel { y_label: "ε".into(), series: vec![("ε".into(), col(5))] },
        _ => Panel { y_label: "α (temperature)".into(), series: vec![("α".into(), col(6))] },
    };
    Chart {
        title: title.into(),
        x_label: "feedback signals".into(),
        columns: 2,
        panels: vec![
            Panel {
                y_label: "mean feedback e (m/s)".into(),
                series: vec![("per round (smoothed)".into(), smooth(col(9)))],
            },
            Panel { y_label: "F_φ loss".into(), series: vec![("smoothed".into(), smooth(col(8)))] },
            Panel { y_label: "episode success rate".into(), series: vec![("smoothed".into(), smooth(col(11)))] },
            explore,
        ],
    }
}

/// The model's display name: `apple-disc-l3`, `apple-cont-linf`.
pub fn model_name(method: Method, levels: Levels) -> String {
    format!("{method}-l{levels}")
}

/// Writes the checkpoint (and whatever goes with it) every `--checkpoint-every` units of
/// progress (default: a tenth of the budget) and when the budget is reached.
pub struct Saver {
    card_file: PathBuf,
    card: ModelCard,
    every: u64,
    budget: u64,
    last_saved: u64,
    /// The first failed save; training stops there.
    error: Option<anyhow::Error>,
}

impl Saver {
    pub fn new(args: &TrainArgs, card_file: &Path, card: &ModelCard, budget: u64, done: u64) -> Saver {
        let every = args.checkpoint_every.unwrap_or((budget / 10).max(1000));
        Saver { card_file: card_file.to_path_buf(), card: card.clone(), every, budget, last_saved: done, error: None }
    }

    /// Saves the model (`vars`, the card's counters set to `progress`) with what an exact resume
    /// needs if a save is due, then runs `also`; a failure is kept for [`Saver::finish`] and
    /// stops training. `new_records` (a round's samples or transitions) join the open chunk
    /// every round; a save seals the chunk and names it, with the learner's and the loop's state
    /// that `state` gives.
    #[allow(clippy::too_many_arguments)]
    pub fn save_resumable_if_due<T: ChunkRecord>(
        &mut self,
        progress: &Progress,
        wall_s: f64,
        vars: &appl_learn::nn::nets::Vars,
        new_records: &[T],
        chunks: &mut RecordChunks<T>,
        state: impl FnOnce() -> Result<(LearnerState, serde_json::Value)>,
        also: impl FnOnce() -> Result<()>,
    ) -> ControlFlow<()> {
        let step = || -> Result<()> {
            chunks.append(&self.card_file, new_records)?;
            if progress.feedback - self.last_saved < self.every && progress.feedback < self.budget {
                return Ok(());
            }
            self.last_saved = progress.feedback;
            let sealed = chunks.seal()?;
            let mut c = self.card.clone();
            c.progress = progress.clone();
            c.wall_s = wall_s;
            let (learner, round) = state()?;
            checkpoint::save_resumable(&self.card_file, &c, vars, &learner, progress.rounds, sealed, round)?;
            also()
        };
        match step() {
            Ok(()) => ControlFlow::Continue(()),
            Err(e) => {
                self.error = Some(e);
                ControlFlow::Break(())
            }
        }
    }

    /// The save error that stopped training, if any.
    pub fn finish(self) -> Result<()> {
        self.error.map_or(Ok(()), |e| Err(e.context("saving the checkpoint")))
    }
}

/// The training loop's state a card's `resume` holds, for a run on `threads` threads
/// (`collectors` counts the state's collectors: one per thread it was trained with).
pub fn exact_round<S: serde::de::DeserializeOwned>(
    card_file: &Path,
    resume: &checkpoint::ResumeCard,
    threads: usize,
    collectors: impl Fn(&S) -> usize,
) -> Result<S> {
    let state: S = serde_json::from_value(resume.round.clone())
        .with_context(|| format!("--resume: {}: resume.round", card_file.display()))?;
    let n = collectors(&state);
    if n != threads {
        bail!(
            "--resume: {} was trained with --threads {n} (its weights depend on the thread count), this run would use {threads}; pass --threads {n}",
            card_file.display()
        );
    }
    Ok(state)
}

/// Where `appl train` starts an APPLE run.
#[allow(clippy::large_enum_variant)] // one per run, never moved in a loop
enum Resume {
    Fresh,
    /// A card from before exact resume: its counters (and weights) only.
    Counters(Progress),
    Exact {
        state: RoundState,
        files: checkpoint::ResumeFiles<appl_learn::dataset::Sample>,
        chunks: Vec<checkpoint::FileRef>,
    },
}

/// A run's dataset (or replay buffer) as checkpoint chunks: those sealed (named by the card)
/// and the one being written.
pub struct RecordChunks<T> {
    stream: &'static str,
    sealed: Vec<checkpoint::FileRef>,
    open: Option<ChunkWriter<T>>,
}

impl<T: ChunkRecord> RecordChunks<T> {
    /// The chunks of `stream` a checkpoint names (none for a fresh run).
    pub fn new(stream: &'static str, sealed: Vec<checkpoint::FileRef>) -> RecordChunks<T> {
        RecordChunks { stream, sealed, open: None }
    }

    fn append(&mut self, card_file: &Path, records: &[T]) -> Result<()> {
        if records.is_empty() {
            return Ok(());
        }
        if self.open.is_none() {
            self.open = Some(ChunkWriter::create(card_file, self.stream, self.sealed.len() + 1)?);
        }
        self.open.as_mut().expect("opened above").append(records)?;
        Ok(())
    }

    /// Seals the open chunk (if any); every chunk a card should name.
    fn seal(&mut self) -> Result<&[checkpoint::FileRef]> {
        if let Some(w) = self.open.take() {
            self.sealed.push(w.seal()?);
        }
        Ok(&self.sealed)
    }
}

/// `--threads` or all cores.
pub fn thread_count(args: &TrainArgs) -> Result<usize> {
    let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if threads == 0 {
        bail!("--threads must be at least 1");
    }
    Ok(threads)
}

/// The budget (`--feedback`/`--budget` or the method's default).
pub fn budget(args: &TrainArgs, default: u64) -> Result<u64> {
    let b = args.feedback.unwrap_or(default);
    if b == 0 {
        bail!("--feedback (the budget) must be at least 1");
    }
    Ok(b)
}

/// The progress bar of a training stage (hidden with `--quiet`).
pub fn progress_bar(quiet: bool, len: u64, unit: &str) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::new(len);
    b.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{elapsed_precise}} [{{bar:30}}] {{pos}}/{{len}} {unit} ({{per_sec}}, eta {{eta}}) {{msg}}"
        ))
        .expect("a valid template")
        .progress_chars("=> "),
    );
    b
}

pub fn train(args: &TrainArgs) -> Result<()> {
    if let Some(dir) = &args.from_session {
        return train_from_session(args, dir);
    }
    if let Some(bag) = &args.from_rosbag {
        return from_rosbag(args, bag);
    }
    if args.updates.is_some() && args.from_samples.is_none() {
        bail!("--updates is for --from-samples, --from-session and --from-rosbag");
    }
    let method: Method = args.method.parse().map_err(anyhow::Error::msg).context("--method")?;
    if args.bins.is_some() && matches!(method, Method::Appli | Method::Applr) {
        bail!("--bins is for APPLE's feedback levels, not {method}");
    }
    match method {
        Method::Appli => return crate::baselines::train_appli(args),
        Method::Applr => return crate::baselines::train_applr(args),
        Method::Discrete | Method::Continuous => {}
    }
    let levels: Levels = args.levels.parse().map_err(anyhow::Error::msg).context("--levels")?;
    let out = args.out.clone().unwrap_or_else(|| crate::default_results_dir().join(model_name(method, levels)));
    let card_file = out.join("model.json");
    let threads = thread_count(args)?;
    let budget = budget(args, 20_000)?;
    if let Some(log) = &args.from_samples {
        let (library, hyper) = library_and_hyper(args, method, levels)?;
        return train_offline(args, hyper, library, log, &out, &format!("samples:{}", log.display()));
    }
    let worlds = args.world.parse::<WorldSpec>()?.load()?;
    let nav = args.stack.nav()?;
    let (mut learner, mut card, resume) = if args.resume {
        let (_, saved) =
            checkpoint::read_card(&card_file).with_context(|| format!("--resume from {}", out.display()))?;
        let saved_levels = saved.hyper.apple().map(|h| h.levels);
        if !(matches!(saved.method, Method::Discrete | Method::Continuous)
            && saved.method == method
            && saved_levels == Some(levels))
        {
            bail!(
                "--resume: {} holds {} ({}), not {} with {} levels",
                card_file.display(),
                saved.name,
                saved.method,
                method,
                levels
            );
        }
        same_tier(&saved, nav.tier)?;
        same_physics(&saved, args.stack.physics)?;
        same_bins(args.bins.as_deref(), &saved).context("--resume")?;
        let resume = match &saved.resume {
            Some(r) => {
                let state: RoundState = exact_round(&card_file, r, threads, |s: &RoundState| s.collectors.len())?;
                let files = checkpoint::read_resume(&card_file, r).context("--resume")?;
                Resume::Exact { state, files, chunks: r.chunks.clone() }
            }
            None => Resume::Counters(saved.progress.clone()),
        };
        let learner = match &resume {
            Resume::Exact { files, .. } => {
                let hyper = saved.hyper.apple().expect("an APPLE card");
                let mut learner = hyper.learner(saved.library.len(), saved.seed)?;
                learner
                    .restore(&files.learner)
                    .map_err(|m| anyhow::anyhow!("--resume: {}: {m}", card_file.display()))?;
                learner
            }
            _ => {
                // A card from before exact resume: go on from its weights and counters.
                let loaded =
                    checkpoint::load(&card_file).with_context(|| format!("--resume from {}", out.display()))?;
                let Model::Apple(learner) = loaded.model else { unreachable!("checked: an APPLE card") };
                learner
            }
        };
        (learner, saved, resume)
    } else {
        if card_file.exists() {
            bail!("{} already holds a model: pass --resume to continue it, or choose another --out", out.display());
        }
        let (library, hyper) = library_and_hyper(args, method, levels)?;
        let hyper = resolve_bins(args, hyper, &library)?;
        let learner = hyper.learner(library.len(), args.seed)?;
        let card =
            new_card(args, model_name(method, levels), method, MethodHyper::Apple(hyper), library, threads, nav.tier);
        (learner, card, Resume::Fresh)
    };
    let progress = match &resume {
        Resume::Fresh => Progress::default(),
        Resume::Counters(p) => p.clone(),
        Resume::Exact { state, .. } => state.progress.clone(),
    };
    if let Resume::Counters(_) = resume {
        eprintln!(
            "note: {} predates exact resume: training goes on from its weights and counters, with new episodes and an empty dataset",
            card_file.display()
        );
    }
    let curve_file = out.join("curve.csv");
    let title = format!("{} on {} (seed {})", card.name, card.worlds, card.seed);
    let hyper = card.hyper.apple().expect("an APPLE card").clone();
    if card.progress.feedback >= budget {
        let rows: Vec<String> = std::fs::read_to_string(&curve_file)
            .map(|t| t.lines().skip(1).map(String::from).collect())
            .unwrap_or_default();
        if !rows.is_empty() {
            crate::curve::draw(&out, &curve_chart(&title, &rows, method))?;
        }
        println!(
            "{} already has {} feedback signals (≥ --feedback {}); learning curve redrawn, nothing to train",
            out.display(),
            progress.feedback,
            budget
        );
        return Ok(());
    }
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    card.budget = budget;
    card.threads = threads;
    let spec = TrainSpec {
        hyper,
        library: card.library.clone(),
        worlds: Arc::new(worlds),
        sim: args.stack.sim(),
        nav,
        budget,
        seed: card.seed,
        threads,
    };
    let mut rows: Vec<String> = if args.resume {
        std::fs::read_to_string(&curve_file).map(|t| t.lines().skip(1).map(String::from).collect()).unwrap_or_default()
    } else {
        Vec::new()
    };
    let bar = progress_bar(args.quiet, budget, "feedback");
    bar.set_position(progress.feedback);
    let start = Instant::now();
    let wall_before = card.wall_s;
    let mut saver = Saver::new(args, &card_file, &card, budget, progress.feedback);
    let mut samples;
    let (train_start, mut chunks) = match resume {
        Resume::Fresh => (Start::Fresh, RecordChunks::new("dataset", Vec::new())),
        Resume::Counters(p) => (Start::Counters(p), RecordChunks::new("dataset", Vec::new())),
        Resume::Exact { state, files, chunks } => {
            samples = files.records;
            (Start::Exact { state, samples: &mut samples }, RecordChunks::new("dataset", chunks))
        }
    };
    // Samples per feedback level over this invocation (discrete feedback only).
    let mut level_totals: Vec<u64> = Vec::new();
    let mut observer = EveryRound(|round: &Round<'_>| -> ControlFlow<()> {
        let s = round.stats;
        let wall = wall_before + start.elapsed().as_secs_f64();
        rows.push(curve_row(s, wall));
        level_totals.resize(s.level_counts.len(), 0);
        for (t, n) in level_totals.iter_mut().zip(&s.level_counts) {
            *t += n;
        }
        bar.set_position(s.progress.feedback);
        let explore = match method {
            Method::Discrete => format!("ε {:.3}", s.epsilon),
            _ => format!("α {:.4}", s.alpha),
        };
        bar.set_message(format!(
            "{explore}  e {:.3}  loss {:.4}  success {:.0}%{}",
            s.mean_feedback,
            s.loss,
            100.0 * s.success_rate,
            level_shares(&level_totals).map_or(String::new(), |l| format!("  levels {l}"))
        ));
        let state = || Ok((round.learner_state()?, serde_json::to_value(round.state)?));
        saver.save_resumable_if_due(
            &s.progress,
            wall,
            round.learner.vars(),
            round.new_samples,
            &mut chunks,
            state,
            || crate::curve::write(&out, CURVE_HEADER, &rows, &curve_chart(&title, &rows, method)),
        )
    });
    let progress = train_loop(&spec, &mut learner, train_start, &mut observer)?;
    bar.finish();
    saver.finish()?;
    let wall = start.elapsed().as_secs_f64();
    println!(
        "{}: {} feedback signals, {} episodes ({:.1}% success), {} updates in {:.1} s ({:.1} feedback/s); model in {}",
        card.name,
        progress.feedback,
        progress.episodes,
        100.0 * progress.successes as f64 / progress.episodes.max(1) as f64,
        progress.updates,
        wall,
        (progress.feedback as f64) / wall.max(1e-9),
        card_file.display()
    );
    if let Some(l) = level_shares(&level_totals) {
        println!("feedback levels (lowest first, share of this run's samples): {l}");
        println!("feedback bins: {}", spec.hyper.scale.describe(spec.hyper.levels));
    }
    Ok(())
}

/// "71 / 22 / 7 %": the share of samples at each feedback level, or None without levels.
fn level_shares(counts: &[u64]) -> Option<String> {
    let total: u64 = counts.iter().sum();
    (!counts.is_empty() && total > 0).then(|| {
        let shares: Vec<String> = counts.iter().map(|&n| format!("{:.0}", 100.0 * n as f64 / total as f64)).collect();
        format!("{} %", shares.join(" / "))
    })
}

/// The library (`--library` or θ1…θ7) and hyperparameters (paper defaults, `--hyper` overrides).
fn library_and_hyper(args: &TrainArgs, method: Method, levels: Levels) -> Result<(Vec<ParamSet>, Hyper)> {
    let library = args.learner.library()?;
    let mut hyper = Hyper::paper(method, levels);
    if let Some(p) = &args.learner.hyper {
        hyper = load_hyper(hyper, p, Hyper::validate)?;
        if hyper.method != method || hyper.levels != levels {
            bail!("--hyper {}: method and levels come from --method and --levels", p.display());
        }
    }
    apply_bins(args, &mut hyper)?;
    Ok((library, hyper))
}

/// `--bins` applied to `hyper.scale` (a scheme's name, or explicit edges), then checked.
pub(crate) fn apply_bins(args: &TrainArgs, hyper: &mut Hyper) -> Result<()> {
    let Some(text) = &args.bins else { return Ok(()) };
    let choice: BinsChoice = text.parse().map_err(anyhow::Error::msg).context("--bins")?;
    let scale = &mut hyper.scale;
    (scale.edges, scale.values) = (Vec::new(), Vec::new());
    match choice {
        BinsChoice::Scheme(s) => scale.scheme = s,
        BinsChoice::Edges(e) => (scale.scheme, scale.edges) = (BinScheme::Edges, e),
    }
    hyper.validate().map_err(anyhow::Error::msg).with_context(|| format!("--bins {text}"))
}

/// A model continued or reused under `--bins` must have been trained with those bins.
pub fn same_bins(bins: Option<&str>, card: &ModelCard) -> Result<()> {
    let (Some(text), Some(h)) = (bins, card.hyper.apple()) else { return Ok(()) };
    let same = match text.parse::<BinsChoice>().map_err(anyhow::Error::msg).context("--bins")? {
        BinsChoice::Scheme(s) => h.scale.scheme == s,
        BinsChoice::Edges(e) => h.scale.scheme == BinScheme::Edges && h.scale.edges == e,
    };
    if !same {
        bail!(
            "{} was trained with {} bins ({}), not --bins {text}; leave --bins out to continue it, or train a new model with another --out",
            card.name,
            h.scale.scheme,
            h.scale.describe(h.levels)
        );
    }
    Ok(())
}

/// `hyper` with its feedback bins resolved for a run with `library` (equal edges filled in,
/// equal-top's v_top, quantile bins fitted on Default and library driving in `--world`, with
/// `--seed`, `--threads` and the stack flags; once per process for the same inputs).
fn resolve_bins(args: &TrainArgs, hyper: Hyper, library: &[ParamSet]) -> Result<Hyper> {
    use appl_learn::train::{TrainError, bin_sample, bin_sets};
    static FITTED: std::sync::Mutex<Vec<(String, Vec<f32>)>> = std::sync::Mutex::new(Vec::new());
    let sample = || -> std::result::Result<Vec<f32>, TrainError> {
        let config = |e: anyhow::Error| TrainError::Config(format!("{e:#}"));
        let (sim, nav) = (args.stack.sim(), args.stack.nav().map_err(config)?);
        let periods = hyper.scale.fit_periods as usize;
        let key = format!("{} {} {periods} {library:?} {sim:?} {nav:?}", args.seed, args.world);
        if let Some((_, v)) = FITTED.lock().expect("not poisoned").iter().find(|(k, _)| *k == key) {
            return Ok(v.clone());
        }
        let worlds =
            args.world.parse::<WorldSpec>().map_err(|e| config(e.into()))?.load().map_err(|e| config(e.into()))?;
        let sets = bin_sets(library).len();
        if !args.quiet {
            println!(
                "fitting quantile bins: Default and the library ({sets} sets) drive {periods} periods each in {}",
                args.world
            );
        }
        let threads = thread_count(args).map_err(config)?;
        let seed = appl_world::seed::derive(args.seed, &[appl_world::seed::label("bins")]);
        let values = bin_sample(library, &worlds, &sim, &nav, periods, seed, threads)?;
        FITTED.lock().expect("not poisoned").push((key, values.clone()));
        Ok(values)
    };
    hyper.resolve_bins(library, sample).map_err(|e| anyhow::anyhow!("feedback bins: {e}"))
}

/// A fresh card for a run of `args` (training worlds `--world`).
/// `--resume` continues a model in the tier it was trained in: its card names one tier.
pub fn same_tier(card: &appl_learn::checkpoint::ModelCard, tier: appl_nav::move_base::Tier) -> Result<()> {
    if card.tier != tier {
        bail!(
            "--resume: {} was trained in the {} tier, this run would use the {} one; pass --tier {} to continue it, or train a new model with another --out",
            card.name,
            card.tier.name(),
            tier.name(),
            card.tier.name()
        );
    }
    Ok(())
}

/// `--resume` continues a model in the physics it was trained in.
pub fn same_physics(card: &appl_learn::checkpoint::ModelCard, physics: crate::commands::PhysicsArg) -> Result<()> {
    let physics = appl_sim::Physics::from(physics);
    if card.physics != physics {
        bail!(
            "--resume: {} was trained with --physics {}, this run would use --physics {physics}; pass --physics {} to continue it, or train a new model with another --out",
            card.name,
            card.physics,
            card.physics
        );
    }
    Ok(())
}

pub fn new_card(
    args: &TrainArgs,
    name: String,
    method: Method,
    hyper: MethodHyper,
    library: Vec<ParamSet>,
    threads: usize,
    tier: appl_nav::move_base::Tier,
) -> ModelCard {
    ModelCard {
        seed: args.seed,
        threads,
        budget: args.feedback.unwrap_or(0),
        worlds: args.world.clone(),
        tier,
        physics: args.stack.physics.into(),
        ..ModelCard::new(name, method, library, hyper, crate::code_version())
    }
}

#[cfg(feature = "ros")]
fn from_rosbag(args: &TrainArgs, bag: &Path) -> Result<()> {
    crate::ros::train_from_rosbag(args, bag)
}

#[cfg(not(feature = "ros"))]
fn from_rosbag(_: &TrainArgs, bag: &Path) -> Result<()> {
    bail!(
        "--from-rosbag {}: this appl was built without the `ros` feature (cargo build --release -p appl --features ros)",
        bag.display()
    )
}

/// `--from-session DIR`: `--from-samples DIR/session.jsonl` with the session's own method,
/// library and teaching hyperparameters.
fn train_from_session(args: &TrainArgs, dir: &Path) -> Result<()> {
    let log_file = dir.join(appl_teach::log::LOG_FILE);
    let text = std::fs::read_to_string(&log_file).with_context(|| format!("cannot read {}", log_file.display()))?;
    let first = text.lines().next().unwrap_or("");
    let header: appl_teach::log::Header = serde_json::from_str(first)
        .with_context(|| format!("{}: line 1 is not a session header", log_file.display()))?;
    crate::commands::same_session_physics(&header, args.stack.physics, dir)?;
    let mut hyper = appl_teach::learner::teach_hyper(header.method);
    hyper.scale = header.scale;
    if let Some(p) = &args.learner.hyper {
        hyper = load_hyper(hyper, p, Hyper::validate)?;
    }
    apply_bins(args, &mut hyper)?;
    let out = args.out.clone().unwrap_or_else(|| dir.join("offline"));
    train_offline(args, hyper, header.library, &log_file, &out, &format!("session:{}", dir.display()))
}

/// `--from-samples`: fit the model to a recorded log.
pub(crate) fn train_offline(
    args: &TrainArgs,
    hyper: Hyper,
    library: Vec<ParamSet>,
    log: &Path,
    out: &Path,
    source: &str,
) -> Result<()> {
    let card_file = out.join("model.json");
    if card_file.exists() {
        bail!("{} already holds a model; choose another --out", out.display());
    }
    let (method, levels) = (hyper.method, hyper.levels);
    let text = std::fs::read_to_string(log).with_context(|| format!("cannot read {}", log.display()))?;
    let sets = (method == Method::Discrete).then_some(library.len());
    let lines = text.lines().count();
    let mut dataset = appl_learn::dataset::Dataset::new(appl_learn::observation::BEAMS, lines.max(1));
    let hyper = resolve_bins(args, hyper, &library)?;
    let (scale, count) = (hyper.scale.clone(), levels.count());
    let summary = appl_learn::record::read_samples(
        &text,
        sets,
        |e| count.map_or(0, |l| scale.level_of(e, l) as u16),
        &mut dataset,
    )
    .with_context(|| format!("sample log {}", log.display()))?;
    if summary.samples == 0 {
        bail!("sample log {}: no samples with feedback", log.display());
    }
    let updates = args.updates.unwrap_or(((hyper.updates_per_sample * summary.samples as f64) as u64).max(1000));
    let mut learner = hyper.learner(library.len(), args.seed)?;
    let start = Instant::now();
    let stats = appl_learn::train::fit(&hyper, &mut learner, &dataset, updates, args.seed)?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let tier = args.stack.nav()?.tier;
    let mut card = new_card(args, model_name(method, levels), method, MethodHyper::Apple(hyper), library, 1, tier);
    card.worlds = source.to_string();
    card.progress = Progress { feedback: summary.samples as u64, updates, ..Progress::default() };
    card.budget = summary.samples as u64;
    card.wall_s = start.elapsed().as_secs_f64();
    checkpoint::save(&card_file, &card, learner.vars())?;
    println!(
        "{}: {} samples ({} silent, {} other lines skipped), {} updates, final loss {:.4}; model in {}",
        card.name,
        summary.samples,
        summary.silent,
        summary.other_lines,
        updates,
        stats.loss,
        card_file.display()
    );
    Ok(())
}
