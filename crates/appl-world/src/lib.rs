//! # appl-world
//!
//! The bottom layer of appl: navigation worlds as exact metric geometry.
//!
//! - [`barn`]: the 300 BARN worlds (embedded), the Challenge protocol and the 250/50 split;
//! - [`world`]: a world as cylinders + path + protocol, built exactly like BARN's Gazebo files;
//! - [`generator`]: new worlds from BARN's own cellular-automaton recipe;
//! - [`metrics`]: BARN's five difficulty metrics;
//! - [`spec`]: world specs (`barn:17`, `barn:test`, `ca:3..9`, a file) → worlds;
//! - [`index`]: the spatial index behind every ray cast and collision query.
//!
//! Pure computation: nothing here prints or reads the clock; file reading lives in [`npy`] and
//! [`spec`].

pub mod barn;
pub mod generator;
pub mod geometry;
pub mod grid;
pub mod index;
pub mod metrics;
pub mod npy;
pub mod seed;
pub mod spec;
pub mod world;

pub use geometry::{Aabb, Circle, Pose2};
pub use grid::{Cell, Grid};
pub use index::{CircleIndex, Fan};
pub use world::World;
