//! The learned baselines the paper compares APPLE with: APPLI, which learns contexts from a
//! person's interventions ([`appli`]), and APPLR, reinforcement learning in parameter space
//! ([`applr`]).

pub mod appli;
pub mod applr;
