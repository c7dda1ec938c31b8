//! The WebSocket protocol between the teaching page and the server: JSON text messages tagged
//! by `type`. Every client message carries a `seq` larger than the one before it on the same
//! connection; anything else (not JSON, an unknown type or field, too large, out of order) gets
//! an `error` reply naming the problem, and the connection stays open.
//!
//! Client → server:
//! ```json
//! {"type":"feedback","seq":7,"tick":1234,"value":"bad","source":"key"}
//! {"type":"control","seq":8,"action":"start"}      // start | pause | next_trial | save | deploy
//! {"type":"speed","seq":9,"value":2.0}             // 0.25 ..= 4
//! {"type":"mode","seq":10,"value":"explicit"}      // negative-only | explicit
//! {"type":"attention","seq":11,"visible":true,"focused":true,"gamepad":"none"}  // the heartbeat, ≥ 2 Hz
//! ```
//! Server → client: `hello`, `frame`, `ack`, `label`, `trial`, `deploy`, `state`, `saved`,
//! `error` (see [`crate::session::Event`] and [`crate::server`]).

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// The largest client message accepted, bytes. The page's messages are under 200 bytes.
pub const MAX_MESSAGE_BYTES: usize = 4096;

/// Playback speeds the session accepts (× real time).
pub const SPEED_RANGE: (f64, f64) = (0.25, 4.0);

/// How feedback is given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    /// The paper's physical study: a label every 0.5 s; no press means good, a press means bad.
    #[serde(rename = "negative-only")]
    NegativeOnly,
    /// Good and bad are both pressed; a half-second with no press gets no label.
    #[serde(rename = "explicit")]
    Explicit,
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Mode::NegativeOnly => "negative-only",
            Mode::Explicit => "explicit",
        })
    }
}

impl FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Mode, String> {
        match s {
            "negative-only" => Ok(Mode::NegativeOnly),
            "explicit" => Ok(Mode::Explicit),
            _ => Err(format!("mode `{s}`: expected negative-only or explicit")),
        }
    }
}

/// A person's judgement of the last moments of driving.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Judgement {
    Good,
    Bad,
}

/// Which input gave the feedback (logged; all count the same).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Source {
    Key,
    Button,
    Gamepad,
}

/// The page's controls.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Control {
    /// Start the next trial, or resume after a pause.
    Start,
    Pause,
    /// Abandon the current trial (logged as aborted) and start the next.
    NextTrial,
    /// Checkpoint the model now.
    Save,
    /// Drive the learned policy without exploration, then Default, in the same world and seed.
    Deploy,
}

/// The state of the gamepad the teacher uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GamepadState {
    /// No gamepad has been used.
    None,
    Connected,
    /// The gamepad in use went away.
    Disconnected,
}

/// A message from the page.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ClientMessage {
    Feedback { seq: u64, tick: u64, value: Judgement, source: Source },
    Control { seq: u64, action: Control },
    Speed { seq: u64, value: f64 },
    Mode { seq: u64, value: Mode },
    Attention { seq: u64, visible: bool, focused: bool, gamepad: GamepadState },
}

impl ClientMessage {
    pub fn seq(&self) -> u64 {
        match self {
            ClientMessage::Feedback { seq, .. }
            | ClientMessage::Control { seq, .. }
            | ClientMessage::Speed { seq, .. }
            | ClientMessage::Mode { seq, .. }
            | ClientMessage::Attention { seq, .. } => *seq,
        }
    }
}

/// Why a client message was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtocolError {
    #[error("message of {0} bytes; at most {MAX_MESSAGE_BYTES} are accepted")]
    TooLarge(usize),
    #[error("binary messages are not part of the protocol; send JSON text")]
    Binary,
    #[error("not a valid message: {0}")]
    Malformed(String),
    #[error("seq {seq} is not after the previous message's seq {last} (out of order)")]
    OutOfOrder { seq: u64, last: u64 },
    #[error("speed {0} is outside {lo}..={hi}", lo = SPEED_RANGE.0, hi = SPEED_RANGE.1)]
    Speed(f64),
}

/// Parses one text message and checks its ordering against the connection's last `seq`.
pub fn parse(text: &str, last_seq: Option<u64>) -> Result<ClientMessage, ProtocolError> {
    if text.len() > MAX_MESSAGE_BYTES {
        return Err(ProtocolError::TooLarge(text.len()));
    }
    let msg: ClientMessage = serde_json::from_str(text).map_err(|e| ProtocolError::Malformed(e.to_string()))?;
    if let Some(last) = last_seq
        && msg.seq() <= last
    {
        return Err(ProtocolError::OutOfOrder { seq: msg.seq(), last });
    }
    if let ClientMessage::Speed { value, .. } = msg
        && !(value.is_finite() && (SPEED_RANGE.0..=SPEED_RANGE.1).contains(&value))
    {
        return Err(ProtocolError::Speed(value));
    }
    Ok(msg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_parse_and_bad_ones_are_named() {
        let m = parse(r#"{"type":"feedback","seq":3,"tick":40,"value":"bad","source":"gamepad"}"#, Some(2)).unwrap();
        assert_eq!(m, ClientMessage::Feedback { seq: 3, tick: 40, value: Judgement::Bad, source: Source::Gamepad });
        assert_eq!(
            parse(r#"{"type":"control","seq":1,"action":"next_trial"}"#, None).unwrap(),
            ClientMessage::Control { seq: 1, action: Control::NextTrial }
        );
        assert!(matches!(parse("{", None), Err(ProtocolError::Malformed(_))));
        assert!(matches!(parse(r#"{"type":"dance","seq":1}"#, None), Err(ProtocolError::Malformed(_))));
        let extra = parse(r#"{"type":"control","seq":1,"action":"start","x":1}"#, None).unwrap_err();
        assert!(extra.to_string().contains("unknown field `x`"), "{extra}");
        assert_eq!(
            parse(r#"{"type":"control","seq":2,"action":"start"}"#, Some(2)),
            Err(ProtocolError::OutOfOrder { seq: 2, last: 2 })
        );
        assert_eq!(parse(r#"{"type":"speed","seq":1,"value":8}"#, None), Err(ProtocolError::Speed(8.0)));
        assert!(matches!(parse(&" ".repeat(MAX_MESSAGE_BYTES + 1), None), Err(ProtocolError::TooLarge(_))));
    }
}
