//! The session log, `DIR/session.jsonl`: one JSON object per line, appended as things happen,
//! so a crash loses at most the line being written. The first line describes the session;
//! `sample` lines are the format `appl train --from-samples` reads (see `appl_learn::record`).
//!
//! ```text
//! {"kind":"session","version":1,"world":"barn:250","method":"apple-disc","mode":"negative-only",…}
//! {"kind":"feedback","seq":12,"tick":311,"window":30,"value":"bad","source":"key","counted":true,…}
//! {"kind":"label","window":30,"trial":1,"tick_start":300,"tick_end":310,"set":3,"value":"bad",…}
//! {"kind":"sample","episode":1,"time":15.0,"world":"barn:250","obs":{…},"action":{"set":3},"feedback":0.5}
//! {"kind":"trial","trial":1,"outcome":"success","time_s":31.2,"path_length_m":10.1,"good":58,"bad":6}
//! {"kind":"deploy","seed":…,"learned":{…},"default":{…},"samples":640}
//! {"kind":"event","what":"pause","reason":"the page is hidden","tick":900}
//! ```

use crate::protocol::Mode;
use crate::session::{DeployResult, Event, Resume, TrialResult};
use appl_learn::dataset::Sample;
use appl_learn::feedback::FeedbackScale;
use appl_learn::policy::Method;
use appl_learn::record::for_each_sample;
use appl_nav::params::ParamSet;
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The log's file name inside a session directory.
pub const LOG_FILE: &str = "session.jsonl";
pub const LOG_VERSION: u32 = 1;

/// The first line of a log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub kind: String,
    pub version: u32,
    pub world: String,
    pub method: Method,
    pub mode: Mode,
    pub explore_rate: f64,
    pub seed: u64,
    pub scale: FeedbackScale,
    pub library: Vec<ParamSet>,
    /// The simulator's physics the session drives with (logs from before it was recorded: ideal).
    #[serde(default = "ideal_physics")]
    pub physics: appl_sim::Physics,
}

fn ideal_physics() -> appl_sim::Physics {
    appl_sim::Physics::Ideal
}

/// Why a log cannot be used; names the file and line.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{file}: {error}")]
    Io { file: PathBuf, error: std::io::Error },
    #[error("{file}: line {line}: {message}")]
    Line { file: PathBuf, line: usize, message: String },
}

/// Appends lines to a session log.
pub struct SessionLog {
    file: File,
    path: PathBuf,
    /// Bytes of whole lines written: a failed append is cut back to it.
    len: u64,
}

impl SessionLog {
    /// A new log in `dir` (which must not hold one), starting with `header`.
    pub fn create(dir: &Path, header: &Header) -> Result<SessionLog, LogError> {
        let path = dir.join(LOG_FILE);
        let io = |error| LogError::Io { file: path.clone(), error };
        std::fs::create_dir_all(dir).map_err(io)?;
        let file = OpenOptions::new().write(true).create_new(true).open(&path).map_err(io)?;
        let mut log = SessionLog { file, path, len: 0 };
        log.append(header)?;
        Ok(log)
    }

    /// Opens an existing log for appending (after [`read`] has checked it).
    pub fn reopen(dir: &Path) -> Result<SessionLog, LogError> {
        let path = dir.join(LOG_FILE);
        let io = |error| LogError::Io { file: path.clone(), error };
        let file = OpenOptions::new().append(true).open(&path).map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        Ok(SessionLog { file, path, len })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// One line, written with a single `write` so a crash leaves at most a partial last line.
    /// A write that fails (a full disk) is cut back off the file, so the lines appended after
    /// it, once there is room again, still follow whole lines.
    pub fn append(&mut self, value: &impl Serialize) -> Result<(), LogError> {
        let mut line = serde_json::to_vec(value).expect("log lines serialise");
        line.push(b'\n');
        match self.file.write_all(&line) {
            Ok(()) => {
                self.len += line.len() as u64;
                Ok(())
            }
            Err(error) => {
                let _ = self.file.set_len(self.len);
                let _ = self.file.seek(SeekFrom::Start(self.len));
                Err(LogError::Io { file: self.path.clone(), error })
            }
        }
    }

    /// The log line of a session event (labels, samples, trials, deployments; state changes
    /// are not logged).
    pub fn record(&mut self, event: &Event) -> Result<(), LogError> {
        let tagged = |v: serde_json::Value, kind: &str| {
            let mut v = v;
            v["kind"] = kind.into();
            v
        };
        match event {
            Event::Label(l) => self.append(&tagged(serde_json::to_value(l).expect("labels serialise"), "label")),
            Event::Sample(s) => self.append(&**s),
            Event::Trial(t) => self.append(&tagged(serde_json::to_value(t).expect("trials serialise"), "trial")),
            Event::Deploy(d) => self.append(&tagged(serde_json::to_value(d).expect("deploys serialise"), "deploy")),
            Event::State => Ok(()),
        }
    }

    /// Forces what was appended to disk (at trial ends and saves).
    pub fn sync(&mut self) -> Result<(), LogError> {
        self.file.sync_data().map_err(|error| LogError::Io { file: self.path.clone(), error })
    }
}

/// What a log holds, for `--resume`.
pub struct Recovered {
    pub header: Header,
    pub samples: Vec<Sample>,
    pub resume: Resume,
    /// A partial last line (from a crash) that was cut off, in bytes.
    pub dropped_tail: usize,
}

/// Reads a session directory's log. A partial last line (a crash mid-write) is cut off the file,
/// so appending goes on from a whole line; any other bad line is an error.
pub fn read(dir: &Path) -> Result<Recovered, LogError> {
    let path = dir.join(LOG_FILE);
    let io = |error| LogError::Io { file: path.clone(), error };
    let bytes = std::fs::read(&path).map_err(io)?;
    let whole = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let dropped_tail = bytes.len() - whole;
    let text = std::str::from_utf8(&bytes[..whole]).map_err(|e| LogError::Line {
        file: path.clone(),
        line: 0,
        message: format!("not UTF-8: {e}"),
    })?;
    let line_err = |line: usize, message: String| LogError::Line { file: path.clone(), line, message };
    let first = text.lines().next().ok_or_else(|| line_err(1, "the log is empty".into()))?;
    let header: Header = serde_json::from_str(first).map_err(|e| line_err(1, format!("not a session header: {e}")))?;
    if header.kind != "session" || header.version != LOG_VERSION {
        return Err(line_err(1, format!("expected a version {LOG_VERSION} session header")));
    }
    let mut resume = Resume::default();
    for (i, line) in text.lines().enumerate().skip(1) {
        let v: serde_json::Value = serde_json::from_str(line).map_err(|e| line_err(i + 1, format!("not JSON: {e}")))?;
        let field = |k: &str| v.get(k).and_then(|x| x.as_u64());
        match v.get("kind").and_then(|k| k.as_str()) {
            Some("label") => {
                resume.tick = resume.tick.max(field("tick_end").unwrap_or(0));
                resume.next_window = resume.next_window.max(field("window").map_or(0, |w| w + 1));
                match v.get("value").and_then(|x| x.as_str()) {
                    Some("good") => resume.good += 1,
                    Some("bad") => resume.bad += 1,
                    _ => {}
                }
            }
            Some("trial") => resume
                .trials
                .push(serde_json::from_value::<TrialResult>(v).map_err(|e| line_err(i + 1, format!("trial: {e}")))?),
            Some("deploy") => resume
                .deploys
                .push(serde_json::from_value::<DeployResult>(v).map_err(|e| line_err(i + 1, format!("deploy: {e}")))?),
            Some("feedback") | Some("event") => {
                resume.tick = resume.tick.max(field("tick").unwrap_or(0));
            }
            _ => {}
        }
    }
    let sets = (header.method == Method::Discrete).then_some(header.library.len());
    let mut samples = Vec::new();
    let scale = &header.scale;
    for_each_sample(text, sets, |e| scale.level_of(e, 2) as u16, |s| samples.push(s))
        .map_err(|e| line_err(e.line, e.message))?;
    if dropped_tail > 0 {
        let f = OpenOptions::new().write(true).open(&path).map_err(io)?;
        f.set_len(whole as u64).map_err(io)?;
        f.sync_all().map_err(io)?;
    }
    // A new trial starts on the tick after the last one recorded.
    resume.tick += 1;
    Ok(Recovered { header, samples, resume, dropped_tail })
}
