//! Episodes as every command drives them: the seed of a (world, run), what picks θ, one
//! episode's line and the summary of many. They live in the `appl-episodes` crate, which the
//! Python package (`crates/appl-py`) drives too.

pub use appl_episodes::*;
