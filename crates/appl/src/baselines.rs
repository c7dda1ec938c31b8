//! `appl train --method appli|applr`: the paper's learned baselines, with the same output
//! directory layout as APPLE (model.json + model.safetensors, curve.csv/png/svg).

use crate::curve::{column, smooth};
use crate::files::write_atomic;
use crate::train::{
    RecordChunks, Saver, TrainArgs, budget, exact_round, new_card, progress_bar, same_physics, same_tier, thread_count,
};
use anyhow::{Context, Result, bail};
use appl_learn::baselines::appli::train::{AppliEpoch, AppliHyper, collect_contexts, fit_classifier};
use appl_learn::baselines::applr::{
    ApplrHyper, ApplrRound, ApplrSpec, ApplrStart, ApplrState, train_applr as applr_loop,
};
use appl_learn::checkpoint::{self, MethodHyper, Model, appli_class_sets};
use appl_learn::policy::Method;
use appl_learn::train::Progress;
use appl_nav::params::ParamSet;
use appl_render::{Chart, Panel};
use appl_world::spec::WorldSpec;
use std::ops::ControlFlow;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// A finished model in `dir`, if there is one for `method` with at least `budget`.
fn finished(card_file: &Path, method: Method, budget: u64) -> Result<Option<checkpoint::Loaded>> {
    if !card_file.exists() {
        return Ok(None);
    }
    let loaded = checkpoint::load(card_file).with_context(|| format!("--resume from {}", card_file.display()))?;
    if loaded.card.method != method {
        bail!("--resume: {} holds {} ({}), not {method}", card_file.display(), loaded.card.name, loaded.card.method);
    }
    Ok((loaded.card.progress.feedback >= budget).then_some(loaded))
}

/// curve.csv's header: the epoch's measurements, then the held-out accuracy of each context.
fn appli_header(classes: &[String]) -> String {
    let mut h = "epoch,loss,train_accuracy,holdout_accuracy,holdout_confidence,holdout_confident_share,holdout_confident_accuracy".to_string();
    for c in classes {
        h.push(',');
        h.push_str(c);
    }
    h
}

fn appli_row(e: &AppliEpoch) -> String {
    let mut row = format!(
        "{},{:.5},{:.4},{:.4},{:.4},{:.4},{:.4}",
        e.epoch,
        e.loss,
        e.train_accuracy,
        e.holdout_accuracy,
        e.holdout_confidence,
        e.holdout_confident_share,
        e.holdout_confident_accuracy,
    );
    for p in &e.holdout_per_class {
        row.push_str(&format!(",{p:.4}"));
    }
    row
}

/// APPLI: drive Default through the training worlds, label contexts, fit the classifier.
pub fn train_appli(args: &TrainArgs) -> Result<()> {
    let method = Method::Appli;
    let budget = budget(args, 15_000)?;
    let threads = thread_count(args)?;
    let out = args.out.clone().unwrap_or_else(|| crate::default_results_dir().join("appli"));
    let card_file = out.join("model.json");
    if args.from_samples.is_some() {
        bail!("--from-samples trains APPLE from recorded feedback; APPLI learns from labelled contexts");
    }
    if args.resume {
        if let Some(l) = finished(&card_file, method, budget)? {
            println!(
                "{} already holds {} trained on {} context scans; nothing to train",
                out.display(),
                l.card.name,
                l.card.progress.feedback
            );
            return Ok(());
        }
        if card_file.exists() {
            bail!(
                "--resume: APPLI trains in one pass (collect, then fit); {} holds a smaller run: choose another --out",
                out.display()
            );
        }
    } else if card_file.exists() {
        bail!("{} already holds a model: pass --resume to keep it, or choose another --out", out.display());
    }
    let library = args.learner.library()?;
    let hyper = args.learner.hyper(AppliHyper::default(), AppliHyper::validate)?;
    appli_class_sets(&library, hyper.context_rule.classes()).map_err(anyhow::Error::msg).context("--library")?;
    let classes = appl_learn::baselines::appli::class_names(hyper.context_rule.classes());
    let worlds = args.world.parse::<WorldSpec>()?.load()?;
    let nav = args.stack.nav()?;
    let sim = args.stack.sim();
    let start = Instant::now();

    let bar = progress_bar(args.quiet, budget as u64, "context scans");
    let (samples, collection) =
        collect_contexts(&hyper, &worlds, &sim, &nav, &library[0], budget as usize, args.seed, threads, &mut |c| {
            bar.set_position(c.labelled);
            bar.set_message(format!("{} episodes, per class {:?}", c.episodes, c.per_class));
            ControlFlow::Continue(())
        })?;
    bar.finish();
    let collect_s = start.elapsed().as_secs_f64();

    let mut classifier = hyper.classifier(args.seed)?;
    let bar = progress_bar(args.quiet, hyper.epochs as u64, "epochs");
    let mut rows = Vec::new();
    let epochs = fit_classifier(&hyper, &mut classifier, &samples, args.seed, &mut |e| {
        bar.set_position(e.epoch as u64);
        bar.set_message(format!(
            "loss {:.4}  train {:.1}%  held-out {:.1}%",
            e.loss,
            100.0 * e.train_accuracy,
            100.0 * e.holdout_accuracy
        ));
        rows.push(appli_row(e));
        ControlFlow::Continue(())
    })?;
    bar.finish();
    let last = epochs.last().expect("at least one epoch").clone();

    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut card =
        new_card(args, "appli".into(), method, MethodHyper::Appli(hyper.clone()), library, threads, nav.tier);
    card.budget = budget;
    card.progress = Progress {
        feedback: samples.len() as u64,
        periods: collection.looks,
        episodes: collection.episodes,
        updates: (last.train_scans.div_ceil(hyper.batch_size) * epochs.len()) as u64,
        rounds: epochs.len() as u64,
        ..Progress::default()
    };
    card.wall_s = start.elapsed().as_secs_f64();
    checkpoint::save(&card_file, &card, &classifier.vars)?;
    let report = serde_json::json!({
        "collection": collection,
        "collect_s": collect_s,
        "fit_s": card.wall_s - collect_s,
        "classes": classes,
        "final_epoch": last,
    });
    write_atomic(&out.join("contexts.json"), serde_json::to_string_pretty(&report)?.as_bytes())?;
    let chart = Chart {
        title: format!("appli on {} (seed {}): {} context scans", card.worlds, card.seed, samples.len()),
        x_label: "epoch".into(),
        columns: 2,
        panels: vec![
            Panel { y_label: "evidential loss".into(), series: vec![("train".into(), column(&rows, 0, 1))] },
            Panel {
                y_label: "accuracy".into(),
                series: vec![("train".into(), column(&rows, 0, 2)), ("held-out worlds".into(), column(&rows, 0, 3))],
            },
            Panel {
                y_label: "held-out confidence".into(),
                series: vec![
                    ("mean confidence".into(), column(&rows, 0, 4)),
                    ("share ≥ threshold".into(), column(&rows, 0, 5)),
                ],
            },
            Panel {
                y_label: "held-out accuracy per context".into(),
                series: classes.iter().enumerate().map(|(k, n)| (n.clone(), column(&rows, 0, 7 + k))).collect(),
            },
        ],
    };
    crate::curve::write(&out, &appli_header(&classes), &rows, &chart)?;
    println!(
        "appli: {} context scans from {} episodes (per class {:?}) in {:.1} s; {} epochs: train accuracy {:.1}%, held-out {:.1}% on {} scans ({:.1}% confident ≥ {}, {:.1}% right when confident); model in {}",
        samples.len(),
        collection.episodes,
        collection.per_class,
        collect_s,
        epochs.len(),
        100.0 * last.train_accuracy,
        100.0 * last.holdout_accuracy,
        last.holdout_scans,
        100.0 * last.holdout_confident_share,
        hyper.confidence_threshold,
        100.0 * last.holdout_confident_accuracy,
        card_file.display()
    );
    Ok(())
}

const APPLR_HEADER: &str = "steps,episodes,updates,wall_s,exploration,mean_reward,critic_loss,actor_loss,q_mean,episodes_ended,success_rate,mean_return,buffer_len";

fn applr_row(r: &ApplrRound, wall: f64) -> String {
    let p = &r.progress;
    format!(
        "{},{},{},{:.2},{:.4},{:.4},{:.5},{:.5},{:.4},{},{:.4},{:.3},{}",
        p.feedback,
        p.episodes,
        p.updates,
        wall,
        r.exploration,
        r.mean_reward,
        r.critic_loss,
        r.actor_loss,
        r.q_mean,
        r.episodes_ended,
        r.success_rate,
        r.mean_return,
        r.buffer_len
    )
}

fn applr_chart(title: &str, rows: &[String]) -> Chart {
    Chart {
        title: title.into(),
        x_label: "environment steps (1 s each)".into(),
        columns: 2,
        panels: vec![
            Panel {
                y_label: "mean reward per step".into(),
                series: vec![("smoothed".into(), smooth(column(rows, 0, 5)))],
            },
            Panel { y_label: "critic loss".into(), series: vec![("smoothed".into(), smooth(column(rows, 0, 6)))] },
            Panel {
                y_label: "episode success rate".into(),
                series: vec![("smoothed".into(), smooth(column(rows, 0, 10)))],
            },
            Panel { y_label: "mean Q₁(s, a)".into(), series: vec![("smoothed".into(), smooth(column(rows, 0, 8)))] },
        ],
    }
}

/// APPLR: TD3 by trial and error on the training worlds.
/// Where `appl train --method applr` starts.
#[allow(clippy::large_enum_variant)] // one per run, never moved in a loop
enum ApplrResume {
    Fresh,
    /// A card from before exact resume: its counters (and weights) only.
    Counters(Progress),
    Exact {
        state: ApplrState,
        files: checkpoint::ResumeFiles<appl_learn::baselines::applr::td3::Transition>,
        chunks: Vec<checkpoint::FileRef>,
    },
}

pub fn train_applr(args: &TrainArgs) -> Result<()> {
    let method = Method::Applr;
    let budget = budget(args, 20_000)?;
    let threads = thread_count(args)?;
    let out = args.out.clone().unwrap_or_else(|| crate::default_results_dir().join("applr"));
    let card_file = out.join("model.json");
    let curve_file = out.join("curve.csv");
    if args.from_samples.is_some() {
        bail!("--from-samples trains APPLE from recorded feedback; APPLR learns by trial and error");
    }
    let nav = args.stack.nav()?;
    let (mut agent, mut card, resume) = if args.resume {
        if let Some(l) = finished(&card_file, method, budget)? {
            println!(
                "{} already has {} environment steps (≥ {budget}); nothing to train",
                out.display(),
                l.card.progress.feedback
            );
            return Ok(());
        }
        let (_, saved) =
            checkpoint::read_card(&card_file).with_context(|| format!("--resume from {}", out.display()))?;
        if saved.method != method {
            bail!("--resume: {} holds {} ({}), not applr", card_file.display(), saved.name, saved.method);
        }
        same_tier(&saved, nav.tier)?;
        same_physics(&saved, args.stack.physics)?;
        let resume = match &saved.resume {
            Some(r) => {
                let state: ApplrState = exact_round(&card_file, r, threads, |s: &ApplrState| s.collectors.len())?;
                let files = checkpoint::read_resume(&card_file, r).context("--resume")?;
                ApplrResume::Exact { state, files, chunks: r.chunks.clone() }
            }
            None => ApplrResume::Counters(saved.progress.clone()),
        };
        let agent = match &resume {
            ApplrResume::Exact { files, .. } => {
                let MethodHyper::Applr(h) = &saved.hyper else { unreachable!("an APPLR card") };
                let mut agent = Box::new(h.agent(saved.seed)?);
                agent.restore(&files.learner).map_err(|m| anyhow::anyhow!("--resume: {}: {m}", card_file.display()))?;
                agent
            }
            _ => {
                // A card from before exact resume: go on from its weights and counters.
                let loaded =
                    checkpoint::load(&card_file).with_context(|| format!("--resume from {}", out.display()))?;
                let Model::Applr(agent) = loaded.model else { unreachable!("checked: an APPLR card") };
                eprintln!(
                    "note: {} predates exact resume: training goes on from its weights and counters, with new episodes and an empty replay buffer",
                    card_file.display()
                );
                agent
            }
        };
        (agent, saved, resume)
    } else {
        if card_file.exists() {
            bail!("{} already holds a model: pass --resume to continue it, or choose another --out", out.display());
        }
        let hyper = args.learner.hyper(ApplrHyper::default(), ApplrHyper::validate)?;
        let agent = Box::new(hyper.agent(args.seed)?);
        // APPLR acts on the box, not a library; the card keeps θ1 as its starting set.
        let card = new_card(
            args,
            "applr".into(),
            method,
            MethodHyper::Applr(hyper),
            vec![ParamSet::default_dwa()],
            threads,
            nav.tier,
        );
        (agent, card, ApplrResume::Fresh)
    };
    let progress = match &resume {
        ApplrResume::Fresh => Progress::default(),
        ApplrResume::Counters(p) => p.clone(),
        ApplrResume::Exact { state, .. } => state.progress.clone(),
    };
    let MethodHyper::Applr(hyper) = card.hyper.clone() else { unreachable!("an APPLR card") };
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    card.budget = budget;
    card.threads = threads;
    let spec = ApplrSpec {
        hyper,
        worlds: Arc::new(args.world.parse::<WorldSpec>()?.load()?),
        sim: args.stack.sim(),
        nav: nav.clone(),
        initial: card.library[0].clone(),
        budget,
        seed: card.seed,
        threads,
    };
    let mut rows: Vec<String> = if args.resume {
        std::fs::read_to_string(&curve_file).map(|t| t.lines().skip(1).map(String::from).collect()).unwrap_or_default()
    } else {
        Vec::new()
    };
    let title = format!("applr on {} (seed {})", card.worlds, card.seed);
    let bar = progress_bar(args.quiet, budget, "steps");
    bar.set_position(progress.feedback);
    let start = Instant::now();
    let wall_before = card.wall_s;
    let mut saver = Saver::new(args, &card_file, &card, budget, progress.feedback);
    let mut transitions;
    let (train_start, mut chunks) = match resume {
        ApplrResume::Fresh => (ApplrStart::Fresh, RecordChunks::new("replay", Vec::new())),
        ApplrResume::Counters(p) => (ApplrStart::Counters(p), RecordChunks::new("replay", Vec::new())),
        ApplrResume::Exact { state, files, chunks } => {
            transitions = files.records;
            (ApplrStart::Exact { state, transitions: &mut transitions }, RecordChunks::new("replay", chunks))
        }
    };
    let progress = applr_loop(&spec, &mut agent, train_start, &mut |view| {
        let (r, agent) = (view.round, view.agent);
        let wall = wall_before + start.elapsed().as_secs_f64();
        rows.push(applr_row(r, wall));
        bar.set_position(r.progress.feedback);
        bar.set_message(format!(
            "σ {:.3}  reward {:.3}  critic {:.4}  Q {:.2}  success {:.0}%",
            r.exploration,
            r.mean_reward,
            r.critic_loss,
            r.q_mean,
            100.0 * r.success_rate
        ));
        let state = || Ok((agent.state()?, serde_json::to_value(view.state)?));
        saver.save_resumable_if_due(&r.progress, wall, &agent.vars, view.new_transitions, &mut chunks, state, || {
            crate::curve::write(&out, APPLR_HEADER, &rows, &applr_chart(&title, &rows))
        })
    })?;
    bar.finish();
    saver.finish()?;
    let wall = start.elapsed().as_secs_f64();
    println!(
        "applr: {} environment steps, {} episodes ({:.1}% success), {} updates in {:.1} s ({:.1} steps/s); model in {}",
        progress.feedback,
        progress.episodes,
        100.0 * progress.successes as f64 / progress.episodes.max(1) as f64,
        progress.updates,
        wall,
        progress.feedback as f64 / wall.max(1e-9),
        card_file.display()
    );
    Ok(())
}
