//! # appl-nav
//!
//! The robot software APPLE tunes: ROS 1 move_base with navfn and base_local_planner's
//! TrajectoryPlanner in DWA mode, configured as on the BARN Jackal, reimplemented from
//! `shared/design/ros-navigation-spec.md` (section numbers in the docs refer to it).

pub mod costmap;
pub mod layers;
pub mod local_goal;
pub mod mapgrid;
pub mod move_base;
pub mod navfn;
pub mod navfn_window;
pub mod navigator;
pub mod params;
pub mod plan_switch;
pub mod trajectory;
