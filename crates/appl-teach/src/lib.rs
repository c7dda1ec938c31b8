//! Teaching APPLE live. A person watches the simulated Jackal in a browser and says "bad job"
//! (or "good job"); each half-second becomes a labelled sample (x, θ, e) and the feedback
//! predictor learns online, as in the paper's physical study.
//!
//! - [`session`]: the teaching session itself — trials, θ picks with exploration, windows,
//!   labels, deployment — pure state advanced one controller period at a time;
//! - [`learner`]: online learning on a background thread (or inline);
//! - [`protocol`]: the page ↔ server messages and their checks;
//! - [`log`]: the append-only session log and its recovery for `--resume`;
//! - [`windows`]: the half-second feedback windows, their labels and the θ picks, free of the
//!   simulator so that the robot session (`appl ros teach`) shares them;
//! - [`server`]: axum + WebSocket, the real-time clock, the teacher lock, attention pauses, and
//!   the same fan-out for the robot dashboard;
//! - [`dashboard`]: what the robot dashboard (`appl ros teach --dashboard`) shows, frame by frame.

pub mod dashboard;
pub mod learner;
pub mod log;
pub mod protocol;
pub mod server;
pub mod session;
pub mod windows;
