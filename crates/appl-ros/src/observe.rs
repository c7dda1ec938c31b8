//! The learners' observation x from ROS inputs: the resampled scan ([`crate::scan`]) and the
//! local goal direction g, computed by the simulator's own function
//! ([`appl_nav::local_goal::local_goal_direction`]) from the plan the local planner follows
//! (nav_msgs/Path) and the robot's pose (nav_msgs/Odometry). Both must be in the same frame
//! (`odom` on the Jackal): the bridge does no tf lookups. When the plan has no direction of its
//! own (fewer than two distinct points) g falls back to the bearing of its last pose, where the
//! simulator uses the goal.

use appl_nav::navfn::PlanPose;
use appl_nav::navigator::NavObservation;
use appl_sim::Twist;

/// A pose from a ROS message: position and orientation quaternion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RosPose {
    pub x: f64,
    pub y: f64,
    /// Quaternion (x, y, z, w).
    pub q: [f64; 4],
}

/// The fields of nav_msgs/Odometry that matter here.
#[derive(Clone, Debug, PartialEq)]
pub struct OdomInput<'a> {
    pub frame_id: &'a str,
    pub pose: RosPose,
    /// Forward velocity (m/s) and turn rate (rad/s), from the twist.
    pub v: f64,
    pub w: f64,
}

/// The fields of nav_msgs/Path that matter here.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanInput<'a> {
    pub frame_id: &'a str,
    pub poses: &'a [RosPose],
}

/// Why a plan or an odometry message cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ObserveError {
    #[error("the plan is empty")]
    EmptyPlan,
    #[error("plan pose {index} is not finite")]
    PlanNotFinite { index: usize },
    #[error("odometry {0} is not finite")]
    OdomNotFinite(&'static str),
    #[error("{what} orientation is not a rotation (quaternion of norm {norm})")]
    BadQuaternion { what: &'static str, norm: f64 },
    #[error(
        "the plan is in frame `{plan}` but odometry in `{odom}` (the bridge does no tf: both must be the same, e.g. odom)"
    )]
    FrameMismatch { plan: String, odom: String },
}

/// Yaw (rad) of a unit quaternion; a zero or non-finite one is an error.
pub fn yaw(q: [f64; 4], what: &'static str) -> Result<f64, ObserveError> {
    let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    if !norm.is_finite() || norm < 1e-6 {
        return Err(ObserveError::BadQuaternion { what, norm });
    }
    let [x, y, z, w] = q.map(|c| c / norm);
    Ok((2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)))
}

/// The quaternion of a rotation by `yaw` about z.
pub fn quaternion(yaw: f64) -> [f64; 4] {
    let (s, c) = (yaw / 2.0).sin_cos();
    [0.0, 0.0, s, c]
}

fn same_frame(a: &str, b: &str) -> bool {
    a.trim_start_matches('/') == b.trim_start_matches('/')
}

/// The robot pose (x, y, yaw) and velocity from odometry.
pub fn odom_state(odom: &OdomInput) -> Result<([f64; 3], Twist), ObserveError> {
    let p = odom.pose;
    if !(p.x.is_finite() && p.y.is_finite()) {
        return Err(ObserveError::OdomNotFinite("position"));
    }
    if !(odom.v.is_finite() && odom.w.is_finite()) {
        return Err(ObserveError::OdomNotFinite("twist"));
    }
    Ok(([p.x, p.y, yaw(p.q, "odometry")?], Twist::new(odom.v, odom.w)))
}

/// The plan as the simulator holds one (x, y, yaw per pose).
pub fn plan_poses(plan: &PlanInput) -> Result<Vec<PlanPose>, ObserveError> {
    if plan.poses.is_empty() {
        return Err(ObserveError::EmptyPlan);
    }
    plan.poses
        .iter()
        .enumerate()
        .map(|(index, p)| {
            if !(p.x.is_finite() && p.y.is_finite()) {
                return Err(ObserveError::PlanNotFinite { index });
            }
            // Plan poses between the ends carry no meaningful orientation (navfn leaves them
            // at identity, some planners all zeros): only the position is used.
            let yaw = yaw(p.q, "plan pose").unwrap_or(0.0);
            Ok([p.x, p.y, yaw])
        })
        .collect()
}

/// g for `plan` seen from the odometry pose.
pub fn local_goal_direction(plan: &PlanInput, odom: &OdomInput) -> Result<f64, ObserveError> {
    if !same_frame(plan.frame_id, odom.frame_id) {
        return Err(ObserveError::FrameMismatch { plan: plan.frame_id.into(), odom: odom.frame_id.into() });
    }
    let poses = plan_poses(plan)?;
    let (pose, _) = odom_state(odom)?;
    let last = poses[poses.len() - 1];
    Ok(appl_nav::local_goal::local_goal_direction(&poses, pose, [last[0], last[1]]))
}

/// What the model is shown: the resampled ranges and g, with the odometry velocity and time.
pub fn nav_observation<'a>(ranges: &'a [f32], g: f64, velocity: Twist, time: f64) -> NavObservation<'a> {
    NavObservation { ranges, local_goal_direction: g, time, velocity }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64, y: f64, yaw: f64) -> RosPose {
        RosPose { x, y, q: quaternion(yaw) }
    }

    #[test]
    fn quaternions_round_trip_yaw() {
        for yaw_in in [-3.0, -1.0, 0.0, 0.4, 2.9] {
            assert!((yaw(quaternion(yaw_in), "t").unwrap() - yaw_in).abs() < 1e-12);
        }
        assert!(matches!(yaw([0.0; 4], "t"), Err(ObserveError::BadQuaternion { .. })));
    }

    #[test]
    fn g_is_the_simulators_function_of_the_plan_and_pose() {
        let poses: Vec<RosPose> = (0..40).map(|i| pose(1.0 + i as f64 * 0.025, 2.0 + i as f64 * 0.025, 0.0)).collect();
        let plan = PlanInput { frame_id: "odom", poses: &poses };
        let odom = OdomInput { frame_id: "/odom", pose: pose(1.0, 2.0, 0.3), v: 0.2, w: 0.0 };
        let g = local_goal_direction(&plan, &odom).unwrap();
        let sim_plan: Vec<PlanPose> = poses.iter().map(|p| [p.x, p.y, 0.0]).collect();
        let expected = appl_nav::local_goal::local_goal_direction(&sim_plan, [1.0, 2.0, 0.3], [1.975, 2.975]);
        // Equal up to the pose's trip through a quaternion.
        assert!((g - expected).abs() < 1e-12, "{g} vs {expected}");
        assert!((g - (std::f64::consts::FRAC_PI_4 - 0.3)).abs() < 1e-9);
    }

    #[test]
    fn bad_plans_and_odometry_are_typed_errors() {
        let odom = OdomInput { frame_id: "odom", pose: pose(0.0, 0.0, 0.0), v: 0.0, w: 0.0 };
        let empty = PlanInput { frame_id: "odom", poses: &[] };
        assert_eq!(local_goal_direction(&empty, &odom), Err(ObserveError::EmptyPlan));
        let poses = [pose(0.0, 0.0, 0.0), pose(f64::NAN, 0.0, 0.0)];
        let nan = PlanInput { frame_id: "odom", poses: &poses };
        assert_eq!(local_goal_direction(&nan, &odom), Err(ObserveError::PlanNotFinite { index: 1 }));
        let map = PlanInput { frame_id: "map", poses: &poses[..1] };
        assert!(matches!(local_goal_direction(&map, &odom), Err(ObserveError::FrameMismatch { .. })));
        let ok = PlanInput { frame_id: "odom", poses: &poses[..1] };
        let spinning = OdomInput { w: f64::INFINITY, ..odom.clone() };
        assert_eq!(local_goal_direction(&ok, &spinning), Err(ObserveError::OdomNotFinite("twist")));
        let no_rotation = OdomInput { pose: RosPose { x: 0.0, y: 0.0, q: [0.0; 4] }, ..odom };
        assert!(matches!(local_goal_direction(&ok, &no_rotation), Err(ObserveError::BadQuaternion { .. })));
    }
}
