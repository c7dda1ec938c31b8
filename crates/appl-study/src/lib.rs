//! The statistics of the paper's simulated study: per test world, a two-sided Welch t-test on
//! traversal times (failures count with the time limit), and the share of worlds where a method
//! is significantly better or worse than a baseline; and the README's published figures, re-derived
//! from the committed result files.

pub mod claims;
pub mod compare;
pub mod fidelity;
pub mod figures;
pub mod stats;
