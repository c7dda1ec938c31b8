//! APPLE (Wang, Xiao, Warnell, Stone, RA-L 2021): learning a planner's parameter policy from
//! evaluative feedback. Pure computation: no files, sockets or clocks (checkpoints and their
//! append-only chunks are the modules that write, and they do so atomically).
//!
//! - [`nn`]: the networks and their arithmetic (MLPs, hand-written passes, Adam, ln Γ / ψ);
//! - [`apple`]: the paper's learners, discrete and continuous, and the feedback predictor's head;
//! - [`baselines`]: APPLI (contexts from interventions) and APPLR (TD3 in parameter space);
//! - beside them what all methods share: observations, feedback levels, datasets, the training
//!   loop, policies, recording, hyperparameter overrides and checkpoints.

pub mod apple;
pub mod baselines;
pub mod checkpoint;
pub mod chunks;
pub mod dataset;
pub mod feedback;
pub mod nn;
pub mod observation;
pub mod overrides;
pub mod policy;
pub mod record;
pub mod train;

pub use policy::{Explore, Learner, Method, Policy};
