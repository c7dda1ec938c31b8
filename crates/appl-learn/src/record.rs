//! The sample log: one JSON object per line, as the teaching UI appends them and
//! `appl train --samples-out` writes them, so that a session can be retrained offline
//! (`appl train --from-samples`). Lines of other kinds (feedback events, notes) are skipped.
//!
//! ```json
//! {"kind":"sample","episode":0,"time":3.0,"world":"barn:17",
//!  "obs":{"ranges_mm":[…720 values…],"goal_direction":0.12},
//!  "action":{"set":3},            // or {"theta":[8 box coordinates in [-1, 1]]}
//!  "feedback":0.83}               // null: no feedback for this period (not used)
//! ```

use crate::dataset::{Action, Dataset, Sample};
use crate::observation::{BEAMS, CompactObservation};
use appl_nav::params::DIM;
use serde::{Deserialize, Serialize};

/// The action of a logged sample.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum LoggedAction {
    Set(u16),
    Theta(Vec<f32>),
}

/// One line of the log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoggedSample {
    pub kind: String,
    pub episode: u64,
    pub time: f64,
    pub world: String,
    pub obs: CompactObservation,
    pub action: LoggedAction,
    pub feedback: Option<f32>,
}

impl LoggedSample {
    pub fn new(episode: u64, time: f64, world: &str, sample: &Sample) -> LoggedSample {
        LoggedSample {
            kind: "sample".into(),
            episode,
            time,
            world: world.into(),
            obs: sample.obs.clone(),
            action: match sample.action {
                Action::Set(k) => LoggedAction::Set(k),
                Action::Theta(t) => LoggedAction::Theta(t.to_vec()),
            },
            feedback: Some(sample.value),
        }
    }
}

/// Why a log line cannot be used; names the line.
#[derive(Debug, thiserror::Error)]
#[error("line {line}: {message}")]
pub struct LogError {
    pub line: usize,
    pub message: String,
}

/// What reading a log found.
#[derive(Debug, Default, PartialEq)]
pub struct LogSummary {
    pub samples: usize,
    pub silent: usize,
    pub other_lines: usize,
}

/// Fills `dataset` from log text. `sets` = library size (discrete), `None` for continuous;
/// `level_of` maps a feedback value to its level.
pub fn read_samples(
    text: &str,
    sets: Option<usize>,
    level_of: impl Fn(f32) -> u16,
    dataset: &mut Dataset,
) -> Result<LogSummary, LogError> {
    for_each_sample(text, sets, level_of, |s| dataset.push(&s))
}

/// Checks every sample line of log text and hands each one with feedback to `take`.
pub fn for_each_sample(
    text: &str,
    sets: Option<usize>,
    level_of: impl Fn(f32) -> u16,
    mut take: impl FnMut(Sample),
) -> Result<LogSummary, LogError> {
    let mut summary = LogSummary::default();
    for (i, line) in text.lines().enumerate() {
        let err = |message: String| LogError { line: i + 1, message };
        if line.trim().is_empty() {
            continue;
        }
        let value: serde_json::Value = serde_json::from_str(line).map_err(|e| err(format!("not JSON: {e}")))?;
        if value.get("kind").and_then(|k| k.as_str()) != Some("sample") {
            summary.other_lines += 1;
            continue;
        }
        let s: LoggedSample = serde_json::from_value(value).map_err(|e| err(format!("not a sample: {e}")))?;
        if s.obs.ranges_mm.len() != BEAMS {
            return Err(err(format!("obs.ranges_mm has {} values, expected {BEAMS}", s.obs.ranges_mm.len())));
        }
        if !s.obs.goal_direction.is_finite() {
            return Err(err("obs.goal_direction is not finite".into()));
        }
        let action = match (&s.action, sets) {
            (LoggedAction::Set(k), Some(n)) if (*k as usize) < n => Action::Set(*k),
            (LoggedAction::Set(k), Some(n)) => return Err(err(format!("action.set is {k}, the library has {n} sets"))),
            (LoggedAction::Theta(t), None) if t.len() == DIM && t.iter().all(|v| v.is_finite() && v.abs() <= 1.0) => {
                Action::Theta(std::array::from_fn(|j| t[j]))
            }
            (LoggedAction::Theta(_), None) => {
                return Err(err(format!("action.theta must hold {DIM} finite box coordinates in [-1, 1]")));
            }
            (LoggedAction::Set(_), None) => return Err(err("action.set in a log for continuous APPLE".into())),
            (LoggedAction::Theta(_), Some(_)) => return Err(err("action.theta in a log for discrete APPLE".into())),
        };
        let Some(value) = s.feedback else {
            summary.silent += 1;
            continue;
        };
        if !value.is_finite() {
            return Err(err(format!("feedback is {value}, not a finite number")));
        }
        take(Sample { obs: s.obs, action, value, level: level_of(value) });
        summary.samples += 1;
    }
    Ok(summary)
}
