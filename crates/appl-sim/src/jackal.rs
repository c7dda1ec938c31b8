//! The ClearPath Jackal: collision footprint from its URDF and the velocity tracking of its
//! `diff_drive_controller`.

use appl_world::{Aabb, Circle, Pose2};
use serde::{Deserialize, Serialize};

/// A body-frame velocity command or state: `v` forward m/s, `w` yaw rate rad/s.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    pub v: f64,
    pub w: f64,
}

impl Twist {
    pub const ZERO: Twist = Twist { v: 0.0, w: 0.0 };
    pub const fn new(v: f64, w: f64) -> Self {
        Self { v, w }
    }
    pub fn is_finite(&self) -> bool {
        self.v.is_finite() && self.w.is_finite()
    }
}

/// An axis-aligned box in the robot frame (`base_link`), metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BodyBox {
    pub center: [f64; 2],
    pub half: [f64; 2],
}

/// Physical description of the robot. Defaults are the Jackal's (jackal_description URDF and
/// jackal_control `control.yaml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JackalConfig {
    /// Chassis collision box length (x) and width (y), m. URDF: 0.42 × 0.31.
    pub chassis_size: [f64; 2],
    /// Wheel radius, m. URDF: 0.098.
    pub wheel_radius: f64,
    /// Wheel collision cylinder length (its width seen from above), m. URDF: 0.04.
    pub wheel_width: f64,
    /// Distance between front and rear axles, m. URDF: 0.262.
    pub wheelbase: f64,
    /// Distance between left and right wheel centres, m. URDF: 2 × 0.187795.
    pub track: f64,
    /// `linear.x.max_velocity`, m/s. control.yaml: 2.0.
    pub max_linear_velocity: f64,
    /// `angular.z.max_velocity`, rad/s. control.yaml: 4.0.
    pub max_angular_velocity: f64,
    /// `linear.x.max_acceleration`, m/s². control.yaml: 20.0.
    pub max_linear_acceleration: f64,
    /// `angular.z.max_acceleration`, rad/s². control.yaml: 25.0.
    pub max_angular_acceleration: f64,
    /// A command older than this many seconds is replaced by a stop (`cmd_vel_timeout`). 0.25.
    pub cmd_vel_timeout: f64,
}

impl Default for JackalConfig {
    fn default() -> Self {
        Self {
            chassis_size: [0.42, 0.31],
            wheel_radius: 0.098,
            wheel_width: 0.04,
            wheelbase: 0.262,
            track: 0.37559,
            max_linear_velocity: 2.0,
            max_angular_velocity: 4.0,
            max_linear_acceleration: 20.0,
            max_angular_acceleration: 25.0,
            cmd_vel_timeout: 0.25,
        }
    }
}

impl JackalConfig {
    /// The collision footprint seen from above: the chassis box and the four wheel cylinders
    /// (each a `2·radius × width` rectangle), in `base_link`.
    pub fn footprint(&self) -> Footprint {
        let mut boxes =
            vec![BodyBox { center: [0.0, 0.0], half: [self.chassis_size[0] / 2.0, self.chassis_size[1] / 2.0] }];
        for sx in [1.0, -1.0] {
            for sy in [1.0, -1.0] {
                boxes.push(BodyBox {
                    center: [sx * self.wheelbase / 2.0, sy * self.track / 2.0],
                    half: [self.wheel_radius, self.wheel_width / 2.0],
                });
            }
        }
        Footprint::new(boxes)
    }
}

/// A union of boxes in the robot frame, with exact circle-overlap tests.
#[derive(Clone, Debug, PartialEq)]
pub struct Footprint {
    boxes: Vec<BodyBox>,
    /// Radius of the smallest origin-centred circle containing the footprint.
    circumscribed: f64,
}

impl Footprint {
    pub fn new(boxes: Vec<BodyBox>) -> Self {
        let circumscribed = boxes
            .iter()
            .map(|b| (b.center[0].abs() + b.half[0]).hypot(b.center[1].abs() + b.half[1]))
            .fold(0.0, f64::max);
        Self { boxes, circumscribed }
    }

    pub fn boxes(&self) -> &[BodyBox] {
        &self.boxes
    }

    pub fn circumscribed_radius(&self) -> f64 {
        self.circumscribed
    }

    /// Smallest distance from the footprint (placed at `pose`) to the circle's boundary;
    /// ≤ 0 means the two touch or overlap.
    pub fn clearance_to(&self, pose: &Pose2, c: &Circle) -> f64 {
        // Circle centre in the robot frame.
        let (s, co) = pose.yaw.sin_cos();
        let dx = c.x - pose.x;
        let dy = c.y - pose.y;
        let lx = co * dx + s * dy;
        let ly = -s * dx + co * dy;
        let mut best = f64::INFINITY;
        for b in &self.boxes {
            let qx = ((lx - b.center[0]).abs() - b.half[0]).max(0.0);
            let qy = ((ly - b.center[1]).abs() - b.half[1]).max(0.0);
            best = best.min(qx.hypot(qy));
        }
        best - c.r
    }

    /// True when the footprint at `pose` touches or overlaps any indexed circle.
    pub fn collides(&self, pose: &Pose2, index: &appl_world::CircleIndex) -> bool {
        let r = self.circumscribed;
        let query = Aabb { min_x: pose.x - r, min_y: pose.y - r, max_x: pose.x + r, max_y: pose.y + r };
        index.any_near(query, |c| {
            let reach = self.circumscribed + c.r;
            let (dx, dy) = (c.x - pose.x, c.y - pose.y);
            dx * dx + dy * dy <= reach * reach && self.clearance_to(pose, c) <= 0.0
        })
    }
}

/// The `diff_drive_controller` speed limiter: clamps velocity, then the change per period.
#[inline]
pub fn limit(current: f64, target: f64, max_vel: f64, max_acc: f64, dt: f64) -> f64 {
    let target = target.clamp(-max_vel, max_vel);
    let dv = max_acc * dt;
    target.clamp(current - dv, current + dv)
}

/// Exact unicycle motion for `dt` seconds at constant `twist`.
#[inline]
pub fn integrate(pose: &Pose2, twist: Twist, dt: f64) -> Pose2 {
    let th = pose.yaw;
    let dth = twist.w * dt;
    let (dx, dy) = if dth.abs() < 1e-9 {
        let (s, c) = (th + 0.5 * dth).sin_cos();
        (twist.v * dt * c, twist.v * dt * s)
    } else {
        let r = twist.v / twist.w;
        (r * ((th + dth).sin() - th.sin()), -r * ((th + dth).cos() - th.cos()))
    };
    Pose2::new(pose.x + dx, pose.y + dy, appl_world::geometry::wrap_angle(th + dth))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprint_extent_includes_wheels() {
        let f = JackalConfig::default().footprint();
        // Wheels stick out to x = 0.131 + 0.098 = 0.229 and y = 0.187795 + 0.02.
        let ext_x = f.boxes().iter().map(|b| b.center[0] + b.half[0]).fold(0.0, f64::max);
        let ext_y = f.boxes().iter().map(|b| b.center[1] + b.half[1]).fold(0.0, f64::max);
        assert!((ext_x - 0.229).abs() < 1e-12 && (ext_y - 0.207795).abs() < 1e-12);
    }

    #[test]
    fn clearance_at_exact_contact_is_zero() {
        let f = JackalConfig::default().footprint();
        let pose = Pose2::new(0.0, 0.0, 0.0);
        // Chassis front face at x = 0.21 on the centre line; a 0.075 cylinder touching it.
        let c = Circle { x: 0.21 + 0.075, y: 0.0, r: 0.075 };
        assert!(f.clearance_to(&pose, &c).abs() < 1e-12);
        let c = Circle { x: 0.21 + 0.075 + 1e-6, y: 0.0, r: 0.075 };
        assert!(f.clearance_to(&pose, &c) > 0.0);
        // Rotated by 90°: the front face now points along +y.
        let pose = Pose2::new(1.0, 1.0, std::f64::consts::FRAC_PI_2);
        let c = Circle { x: 1.0, y: 1.0 + 0.285, r: 0.075 };
        assert!(f.clearance_to(&pose, &c).abs() < 1e-9);
    }

    #[test]
    fn limiter_clamps_velocity_and_acceleration() {
        assert_eq!(limit(0.0, 5.0, 2.0, 20.0, 0.01), 0.2);
        assert_eq!(limit(1.9, 5.0, 2.0, 20.0, 0.1), 2.0);
        assert_eq!(limit(1.0, -1.0, 2.0, 20.0, 0.05), 0.0);
    }

    #[test]
    fn integrate_quarter_circle() {
        // v = 1, w = 1 for π/2 s: a quarter circle of radius 1 from the origin facing +x.
        let p = integrate(&Pose2::new(0.0, 0.0, 0.0), Twist::new(1.0, 1.0), std::f64::consts::FRAC_PI_2);
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y - 1.0).abs() < 1e-12);
        assert!((p.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let p = integrate(&Pose2::new(0.0, 0.0, 0.3), Twist::new(2.0, 0.0), 0.5);
        assert!((p.x - 0.3f64.cos()).abs() < 1e-12 && (p.y - 0.3f64.sin()).abs() < 1e-12);
    }
}
