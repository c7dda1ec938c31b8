//! Reading committed result files: `appl run --json` lines, model cards, APPLI's context report,
//! the study's summary, BARN's own result lines. Every error names the file, line and field.

use super::FiguresError;
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// One run line of `appl run --json` (or of `appl reproduce`'s `runs.jsonl`).
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    pub world: String,
    pub method: String,
    pub run: u64,
    pub seed: u64,
    pub success: bool,
    pub collided: bool,
    pub timeout: bool,
    /// Traversal time, s.
    pub time_s: f64,
    /// BARN score.
    pub nav_metric: f64,
    pub recoveries: u64,
    /// Global path switches (absent in runs written before they were counted).
    pub plan_switches: Option<u64>,
    /// The simulator's physics (`ideal` for runs written before it was recorded).
    pub physics: String,
    /// What a failed run was doing at its end (`appl_sim::FailureKind`; absent before it was
    /// recorded, and for successes).
    pub failure: Option<String>,
}

/// The runs of one file, as read.
#[derive(Clone, Debug)]
pub struct RunFile {
    /// The file as the user named it (results directory joined with its name).
    pub path: String,
    pub runs: Vec<Run>,
}

pub(crate) fn read_text(root: &Path, name: &str) -> Result<(String, String), FiguresError> {
    let path = root.join(name);
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(&path).map_err(|source| FiguresError::Read { path: shown.clone(), source })?;
    Ok((shown, text))
}

pub(crate) fn read_json(root: &Path, name: &str) -> Result<Json, FiguresError> {
    let (path, text) = read_text(root, name)?;
    let value =
        serde_json::from_str(&text).map_err(|e| FiguresError::Data { path: path.clone(), message: e.to_string() })?;
    Ok(Json { path, value })
}

/// A JSON document with the file it came from, for errors that name the field.
pub(crate) struct Json {
    pub path: String,
    pub value: Value,
}

impl Json {
    fn field(&self, dotted: &str) -> Result<&Value, FiguresError> {
        dotted.split('.').try_fold(&self.value, |v, key| v.get(key)).ok_or_else(|| self.bad(dotted, "missing"))
    }
    fn bad(&self, field: &str, message: &str) -> FiguresError {
        FiguresError::Field { path: self.path.clone(), field: field.to_string(), message: message.to_string() }
    }
    pub fn f64(&self, dotted: &str) -> Result<f64, FiguresError> {
        self.field(dotted)?.as_f64().filter(|x| x.is_finite()).ok_or_else(|| self.bad(dotted, "not a finite number"))
    }
    pub fn u64(&self, dotted: &str) -> Result<u64, FiguresError> {
        self.field(dotted)?.as_u64().ok_or_else(|| self.bad(dotted, "not a whole number ≥ 0"))
    }
    pub fn str(&self, dotted: &str) -> Result<&str, FiguresError> {
        self.field(dotted)?.as_str().ok_or_else(|| self.bad(dotted, "not a string"))
    }
    pub fn strings(&self, dotted: &str) -> Result<Vec<String>, FiguresError> {
        let list = self.field(dotted)?.as_array().ok_or_else(|| self.bad(dotted, "not a list"))?;
        list.iter()
            .map(|v| v.as_str().map(str::to_string).ok_or_else(|| self.bad(dotted, "not a list of strings")))
            .collect()
    }
    pub fn f64s(&self, dotted: &str) -> Result<Vec<f64>, FiguresError> {
        let list = self.field(dotted)?.as_array().ok_or_else(|| self.bad(dotted, "not a list"))?;
        list.iter()
            .map(|v| {
                v.as_f64().filter(|x| x.is_finite()).ok_or_else(|| self.bad(dotted, "not a list of finite numbers"))
            })
            .collect()
    }
}

/// Parses `appl run --json` lines; the summary line is skipped, blank lines too.
pub fn parse_runs(path: &str, text: &str) -> Result<RunFile, FiguresError> {
    let mut runs = Vec::new();
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let at = |message: String| FiguresError::Line { path: path.to_string(), line: i + 1, message };
        // A Value, not a struct: early files repeat the `world` key, which derive(Deserialize) refuses.
        let v: Value = serde_json::from_str(line).map_err(|e| at(e.to_string()))?;
        if v.get("summary").is_some() {
            continue;
        }
        let text_field = |k: &str| v[k].as_str().map(str::to_string).ok_or_else(|| at(format!("no `{k}` string")));
        let bool_field = |k: &str| v[k].as_bool().ok_or_else(|| at(format!("no `{k}` boolean")));
        let count_field = |k: &str| v[k].as_u64().ok_or_else(|| at(format!("no `{k}` whole number")));
        let real_field =
            |k: &str| v[k].as_f64().filter(|x| x.is_finite()).ok_or_else(|| at(format!("no finite `{k}` number")));
        let run = Run {
            world: text_field("world")?,
            method: text_field("method")?,
            run: count_field("run")?,
            seed: count_field("seed")?,
            success: bool_field("success")?,
            collided: bool_field("collided")?,
            timeout: bool_field("timeout")?,
            time_s: real_field("time_s")?,
            nav_metric: real_field("nav_metric")?,
            recoveries: count_field("recoveries")?,
            plan_switches: match v.get("plan_switches") {
                None => None,
                Some(s) => Some(s.as_u64().ok_or_else(|| at("`plan_switches` is not a whole number".into()))?),
            },
            physics: match v.get("physics") {
                None => "ideal".into(),
                Some(p) => p.as_str().ok_or_else(|| at("`physics` is not a string".into()))?.to_string(),
            },
            failure: match v.get("failure") {
                None | Some(Value::Null) => None,
                Some(k) => Some(k.as_str().ok_or_else(|| at("`failure` is not a string".into()))?.to_string()),
            },
        };
        runs.push(run);
    }
    if runs.is_empty() {
        return Err(FiguresError::Data { path: path.to_string(), message: "no runs".into() });
    }
    Ok(RunFile { path: path.to_string(), runs })
}

pub(crate) fn read_runs(root: &Path, name: &str) -> Result<RunFile, FiguresError> {
    let (path, text) = read_text(root, name)?;
    parse_runs(&path, &text)
}

/// Every `*.jsonl` piece of a pass in `dir` (as `run-pieces.sh` writes them) as one file named
/// `dir/*.jsonl`; each (world, run) at most once.
pub(crate) fn read_pieces(root: &Path, dir: &str) -> Result<RunFile, FiguresError> {
    let shown = root.join(dir).join("*.jsonl").display().to_string();
    let entries = std::fs::read_dir(root.join(dir))
        .map_err(|source| FiguresError::Read { path: root.join(dir).display().to_string(), source })?;
    let mut names = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|source| FiguresError::Read { path: shown.clone(), source })?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.ends_with(".jsonl") {
            names.push(name);
        }
    }
    names.sort();
    let mut runs = Vec::new();
    for name in &names {
        runs.extend(read_runs(root, &format!("{dir}/{name}"))?.runs);
    }
    if runs.is_empty() {
        return Err(FiguresError::Data { path: shown, message: "no pieces".into() });
    }
    let mut seen = BTreeSet::new();
    if let Some(r) = runs.iter().find(|r| !seen.insert((r.world.clone(), r.run))) {
        return Err(FiguresError::Data { path: shown, message: format!("{} run {} is in two pieces", r.world, r.run) });
    }
    Ok(RunFile { path: shown, runs })
}

impl RunFile {
    fn data_error(&self, message: String) -> FiguresError {
        FiguresError::Data { path: self.path.clone(), message }
    }

    /// The single method the file holds, required to be `expected`.
    pub fn require_method(&self, expected: &str) -> Result<(), FiguresError> {
        match self.runs.iter().find(|r| r.method != expected) {
            Some(r) => Err(self.data_error(format!(
                "holds runs of `{}` (e.g. {} run {}), expected only `{expected}`",
                r.method, r.world, r.run
            ))),
            None => Ok(()),
        }
    }

    pub fn worlds(&self) -> BTreeSet<&str> {
        self.runs.iter().map(|r| r.world.as_str()).collect()
    }

    /// The physics every run was driven with, required to be one.
    pub fn physics(&self) -> Result<String, FiguresError> {
        let all: BTreeSet<&str> = self.runs.iter().map(|r| r.physics.as_str()).collect();
        match all.len() {
            1 => Ok(all.first().expect("one physics").to_string()),
            _ => Err(self.data_error(format!("runs of different physics: {all:?}"))),
        }
    }

    /// Runs per world, required to be the same in every world.
    pub fn runs_per_world(&self) -> Result<usize, FiguresError> {
        let mut per_world: BTreeMap<&str, usize> = BTreeMap::new();
        for r in &self.runs {
            *per_world.entry(&r.world).or_default() += 1;
        }
        let counts: BTreeSet<usize> = per_world.values().copied().collect();
        match counts.len() {
            1 => Ok(*counts.first().expect("one count")),
            _ => Err(self.data_error(format!("worlds have different numbers of runs: {counts:?}"))),
        }
    }

    /// Each run of `self` paired with `other`'s run of the same world and index, which must
    /// exist and have the same seed (the study's "same per-(world, run) seeds").
    pub fn paired_with<'a>(&'a self, other: &'a RunFile) -> Result<Vec<(&'a Run, &'a Run)>, FiguresError> {
        let index: BTreeMap<(&str, u64), &Run> = other.runs.iter().map(|r| ((r.world.as_str(), r.run), r)).collect();
        self.runs
            .iter()
            .map(|a| {
                let b = index.get(&(a.world.as_str(), a.run)).ok_or_else(|| {
                    self.data_error(format!("{} run {} has no counterpart in {}", a.world, a.run, other.path))
                })?;
                if a.seed != b.seed {
                    return Err(self.data_error(format!(
                        "{} run {} has seed {}, {} has seed {} for it",
                        a.world, a.run, a.seed, other.path, b.seed
                    )));
                }
                Ok((a, *b))
            })
            .collect()
    }
}

/// Checks BARN's own result lines (`world success collided timeout time nav_metric`, one per run
/// in file order) against the JSON lines they were written with.
pub(crate) fn check_barn_lines(root: &Path, name: &str, runs: &RunFile) -> Result<(), FiguresError> {
    let (path, text) = read_text(root, name)?;
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    if lines.len() != runs.runs.len() {
        return Err(FiguresError::Data {
            path,
            message: format!("{} lines, {} has {} runs", lines.len(), runs.path, runs.runs.len()),
        });
    }
    for (i, (line, r)) in lines.iter().zip(&runs.runs).enumerate() {
        let index = r.world.strip_prefix("barn:").unwrap_or(&r.world);
        let b = |x: bool| if x { "1" } else { "0" };
        let expected =
            format!("{index} {} {} {} {:.4} {:.4}", b(r.success), b(r.collided), b(r.timeout), r.time_s, r.nav_metric);
        if line.split_whitespace().collect::<Vec<_>>() != expected.split_whitespace().collect::<Vec<_>>() {
            return Err(FiguresError::Line {
                path: path.clone(),
                line: i + 1,
                message: format!("`{line}`, but {} run {} in {} gives `{expected}`", r.world, r.run, runs.path),
            });
        }
    }
    Ok(())
}
