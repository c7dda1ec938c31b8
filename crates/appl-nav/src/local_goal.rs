//! APPLE's local goal direction g (spec §7): the mean unit tangent of the first 0.5 m of the
//! newest global plan, as an angle in the robot frame.

use crate::navfn::PlanPose;
use appl_world::geometry::wrap_angle;

/// Arc length of plan the direction averages over, m.
pub const HORIZON: f64 = 0.5;

/// The direction, rad in (−π, π], relative to the robot heading. Falls back to the bearing of
/// `goal` when the plan has fewer than two distinct points or its tangents cancel.
pub fn local_goal_direction(plan: &[PlanPose], robot: [f64; 3], goal: [f64; 2]) -> f64 {
    let (s, c) = robot[2].sin_cos();
    let to_robot = |p: [f64; 2]| {
        let (dx, dy) = (p[0] - robot[0], p[1] - robot[1]);
        [c * dx + s * dy, -s * dx + c * dy]
    };
    let mut pts: Vec<[f64; 2]> = Vec::with_capacity(16);
    let mut arc = 0.0;
    for p in plan {
        let q = to_robot([p[0], p[1]]);
        if let Some(&last) = pts.last() {
            if q == last {
                continue;
            }
            let seg = (q[0] - last[0]).hypot(q[1] - last[1]);
            if arc + seg > HORIZON && pts.len() >= 2 {
                break; // K = last index with s_K ≤ 0.5 m (always at least the first segment)
            }
            arc += seg;
        }
        pts.push(q);
    }
    let fallback = || {
        let g = to_robot(goal);
        wrap_angle(g[1].atan2(g[0]))
    };
    if pts.len() < 2 {
        return fallback();
    }
    let (mut tx, mut ty) = (0.0, 0.0);
    for w in pts.windows(2) {
        let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
        let n = dx.hypot(dy);
        tx += dx / n;
        ty += dy / n;
    }
    let k = (pts.len() - 1) as f64;
    let (tx, ty) = (tx / k, ty / k);
    if tx.hypot(ty) < 1e-9 {
        return fallback();
    }
    wrap_angle(ty.atan2(tx))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_plan_ahead_to_the_right_and_to_the_left() {
        let plan: Vec<PlanPose> = (0..20).map(|i| [i as f64 * 0.025, 0.0, 0.0]).collect();
        assert!(local_goal_direction(&plan, [0.0, 0.0, 0.0], [5.0, 0.0]).abs() < 1e-12);
        // Robot facing +y: a plan along +x is 90° to its right.
        let g = local_goal_direction(&plan, [0.0, 0.0, std::f64::consts::FRAC_PI_2], [5.0, 0.0]);
        assert!((g + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // Robot facing −y: the same plan is 90° to its left.
        let g = local_goal_direction(&plan, [0.0, 0.0, -std::f64::consts::FRAC_PI_2], [5.0, 0.0]);
        assert!((g - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn only_the_first_half_metre_counts() {
        // 0.5 m straight along +x, then a sharp turn to +y.
        let mut plan: Vec<PlanPose> = (0..=20).map(|i| [i as f64 * 0.025, 0.0, 0.0]).collect();
        plan.extend((1..20).map(|i| [0.5, i as f64 * 0.025, 0.0]));
        assert!(local_goal_direction(&plan, [0.0, 0.0, 0.0], [0.5, 1.0]).abs() < 1e-12);
        // An L within the horizon averages to 45°.
        let l: Vec<PlanPose> = vec![[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.2, 0.2, 0.0]];
        let g = local_goal_direction(&l, [0.0, 0.0, 0.0], [9.0, 9.0]);
        assert!((g - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
    }

    #[test]
    fn degenerate_plans_fall_back_to_the_goal_bearing() {
        let g = local_goal_direction(&[[1.0, 1.0, 0.0], [1.0, 1.0, 0.0]], [0.0, 0.0, 0.0], [0.0, 3.0]);
        assert!((g - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((local_goal_direction(&[], [0.0, 0.0, 0.0], [-1.0, 0.0]) - std::f64::consts::PI).abs() < 1e-12);
    }
}
