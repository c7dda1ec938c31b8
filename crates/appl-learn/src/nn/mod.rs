//! The networks and their arithmetic, free of any method: seeded MLPs on candle, their
//! hand-written forward and backward passes, Adam as one fused pass, loops compiled for the
//! processor's widest vector unit, and the special functions APPLI's loss needs.

pub(crate) mod dense;
pub mod nets;
pub mod optim;
pub(crate) mod simd;
pub mod special;
