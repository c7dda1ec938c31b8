//! APPLE (Wang, Xiao, Warnell, Stone, RA-L 2021): learning a planner's parameter policy from
//! evaluative feedback. Pure computation: no files, sockets or clocks (checkpoints are the one
//! module that writes, and it does so atomically).

pub mod checkpoint;
pub mod continuous;
pub mod dataset;
pub mod discrete;
pub mod feedback;
pub mod head;
pub mod nets;
pub mod observation;
pub mod optim;
pub mod policy;
pub mod record;
pub mod train;

pub use policy::{Explore, Learner, Method, Policy};
