//! # appl-ros
//!
//! APPLE on a ROS 1 robot. The core is pure (no I/O, no ROS types): resampling a laser scan to
//! the simulator's 720 beams over 270° ([`scan`]), the local goal direction from a plan and an
//! odometry pose ([`observe`]), the 1 Hz decision with any APPLE, APPLI or APPLR model
//! ([`decide`]), the θ → dynamic_reconfigure mapping and the servers' semantics
//! ([`reconfigure`]), the topic and service names ([`config`]), and teaching on the robot with
//! a joystick: the feedback windows, the joystick-silence pause and the Joy button mapping
//! ([`teach`]), and what its browser dashboard shows ([`dashboard`]). The ROS 1 transport
//! (roslibrust's native client and the generated message types) is behind the `ros` feature,
//! so that another transport (ROS 2 / Nav2) can reuse the core; so is reading a `rosbag record`
//! of a teaching run back as the session's samples (`bag`, `appl train --from-rosbag`).

#[cfg(feature = "ros")]
pub mod bag;
pub mod config;
pub mod dashboard;
pub mod decide;
#[cfg(feature = "ros")]
pub mod msggen;
#[cfg(feature = "ros")]
pub mod msgs;
pub mod observe;
pub mod reconfigure;
#[cfg(feature = "ros")]
pub mod ros1;
pub mod scan;
pub mod teach;
