//! `appl train --from-rosbag BAG`: a `rosbag record` of a robot teaching run, turned into the
//! samples the live `appl ros teach` session would have logged from the same messages
//! (`appl_ros::bag`), written as a sample log beside the model (`rosbag-samples.jsonl`, the
//! session log's lines) and trained on as `--from-samples` trains.

use crate::train::TrainArgs;
use anyhow::{Context, Result, bail};
use appl_nav::params::ParamSet;
use appl_ros::bag::{BagOptions, Replay};
use appl_ros::teach::Output;
use appl_teach::session::Event;
use std::path::Path;

/// The sample log written beside the model.
pub const SAMPLES_FILE: &str = "rosbag-samples.jsonl";

pub fn train_from_rosbag(args: &TrainArgs, bag: &Path) -> Result<()> {
    let config = super::load_config(args.config.as_deref())?;
    let (method, mode, library, mut hyper) =
        crate::commands::teaching_choices(&args.method, args.mode.as_deref(), &args.learner)?;
    crate::train::apply_bins(args, &mut hyper)?;
    let params = args.params.as_deref().unwrap_or("default");
    let fallback = ParamSet::parse(params).with_context(|| format!("--params {params}"))?;
    let stem = bag.file_stem().and_then(|s| s.to_str()).unwrap_or("bag");
    let out = args.out.clone().unwrap_or_else(|| crate::default_results_dir().join(format!("rosbag-{stem}")));
    if out.join("model.json").exists() {
        bail!("{} already holds a model; choose another --out", out.display());
    }
    let options = BagOptions {
        config,
        mode,
        method,
        library: library.clone(),
        fallback,
        normalization: hyper.normalization,
        scale: hyper.scale.clone(),
    };
    let replay = appl_ros::bag::read(bag, &options)?;
    for note in &replay.notes {
        println!("note: {note}");
    }
    let (good, bad) = label_counts(&replay);
    if replay.labelled == 0 {
        bail!(
            "{}: no half-second was labelled ({} Joy messages on {}; the joystick must publish steadily for teaching to run — see the notes above)",
            bag.display(),
            replay.messages.get(&options.config.joystick.topic).copied().unwrap_or(0),
            options.config.joystick.topic
        );
    }
    let samples = out.join(SAMPLES_FILE);
    let bag_name = std::fs::canonicalize(bag).unwrap_or_else(|_| bag.to_path_buf());
    crate::files::write_atomic(&samples, log_text(&replay, &bag_name, &options).as_bytes())?;
    println!(
        "{}: {:.1} s, {} labelled half-seconds ({good} good, {bad} bad; {} mode) → {}",
        bag.display(),
        replay.duration_s,
        replay.labelled,
        mode,
        samples.display()
    );
    let source = format!("rosbag:{} ({} samples)", bag_name.display(), replay.labelled);
    crate::train::train_offline(args, hyper, library, &samples, &out, &source)
}

/// Good and bad labels among the samples kept.
fn label_counts(replay: &Replay) -> (usize, usize) {
    let mut counts = (0, 0);
    let mut pending: Option<Option<appl_teach::protocol::Judgement>> = None;
    for o in &replay.outputs {
        match o {
            Output::Session(Event::Label(l)) => pending = Some(l.value),
            Output::Session(Event::Sample(s)) if s.feedback.is_some() => match pending.take().flatten() {
                Some(appl_teach::protocol::Judgement::Good) => counts.0 += 1,
                Some(appl_teach::protocol::Judgement::Bad) => counts.1 += 1,
                None => {}
            },
            _ => {}
        }
    }
    counts
}

/// The sample log: a `rosbag` line saying where it came from, then the session log's lines
/// (`label`, `sample`, `feedback`, `event`, `trial`) in the order the replay made them.
fn log_text(replay: &Replay, bag: &Path, options: &BagOptions) -> String {
    let tagged = |mut v: serde_json::Value, kind: &str| {
        v["kind"] = kind.into();
        v
    };
    let mut lines = vec![serde_json::json!({
        "kind": "rosbag",
        "bag": bag.display().to_string(),
        "method": options.method.to_string(),
        "mode": options.mode.to_string(),
        "duration_s": replay.duration_s,
        "messages": replay.messages,
        "labelled": replay.labelled,
        "outside_library": replay.outside_library,
        "fallback_theta": options.fallback.describe(),
        "notes": replay.notes,
        "code_version": crate::code_version(),
    })];
    let mut presses = 0u64;
    for o in &replay.outputs {
        let line = match o {
            Output::Session(Event::Label(l)) => tagged(serde_json::to_value(l).expect("labels serialise"), "label"),
            Output::Session(Event::Sample(s)) => serde_json::to_value(&**s).expect("samples serialise"),
            Output::Session(Event::Trial(t)) => tagged(serde_json::to_value(t).expect("trials serialise"), "trial"),
            Output::Feedback { tick, window, value, counted, trial } => {
                presses += 1;
                serde_json::json!({
                    "kind": "feedback", "seq": presses, "tick": tick, "window": window, "value": value,
                    "source": "rosbag", "counted": counted, "trial": trial,
                })
            }
            Output::Pause { tick, reason } => {
                serde_json::json!({"kind": "event", "what": "pause", "reason": reason, "tick": tick})
            }
            Output::GoOn { tick, reason } => {
                serde_json::json!({"kind": "event", "what": "go_on", "reason": reason, "tick": tick})
            }
            _ => continue,
        };
        lines.push(line);
    }
    let mut text = String::new();
    for l in lines {
        text.push_str(&l.to_string());
        text.push('\n');
    }
    text
}
