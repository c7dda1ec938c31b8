//! APPLE (Wang, Xiao, Warnell, Stone, RA-L 2021): learning a planner's parameter policy from
//! evaluative feedback. Pure computation: no files, sockets or clocks (checkpoints and their
//! append-only chunks are the modules that write, and they do so atomically).

pub mod appli;
pub mod appli_train;
pub mod applr;
pub mod checkpoint;
pub mod chunks;
pub mod context;
pub mod continuous;
pub mod dataset;
mod dense;
pub mod discrete;
pub mod feedback;
pub mod head;
pub mod nets;
pub mod observation;
pub mod optim;
pub mod overrides;
pub mod policy;
pub mod record;
mod simd;
pub mod special;
pub mod td3;
pub mod train;

pub use policy::{Explore, Learner, Method, Policy};
