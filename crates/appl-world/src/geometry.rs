//! Plain 2-D geometry in the Gazebo world frame (metres, radians).

use serde::{Deserialize, Serialize};

/// A planar pose: position in metres, heading `yaw` in radians (counter-clockwise from +x).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Pose2 {
    pub const fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// True when every component is a finite number.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.yaw.is_finite()
    }

    /// Maps a point given in this pose's frame into the world frame.
    #[inline]
    pub fn transform(&self, local: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [self.x + c * local[0] - s * local[1], self.y + s * local[0] + c * local[1]]
    }

    /// Composes `self ∘ other`: `other` is expressed in this pose's frame.
    pub fn compose(&self, other: &Pose2) -> Pose2 {
        let [x, y] = self.transform([other.x, other.y]);
        Pose2::new(x, y, wrap_angle(self.yaw + other.yaw))
    }
}

/// An upright cylinder seen from above: centre and radius in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Circle {
    pub x: f64,
    pub y: f64,
    pub r: f64,
}

/// An axis-aligned rectangle `[min_x, max_x] × [min_y, max_y]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aabb {
    pub min_x: f64,
    pub min_y: f64,
    pub max_x: f64,
    pub max_y: f64,
}

impl Aabb {
    pub fn contains(&self, p: [f64; 2]) -> bool {
        p[0] >= self.min_x && p[0] <= self.max_x && p[1] >= self.min_y && p[1] <= self.max_y
    }
}

/// Wraps an angle into (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut w = a % two_pi;
    if w <= -std::f64::consts::PI {
        w += two_pi;
    } else if w > std::f64::consts::PI {
        w -= two_pi;
    }
    w
}

/// Distance along the unit-direction ray `o + t·d` (t ≥ `t_min`) to the first point of circle `c`.
///
/// Returns the entry parameter of the ray into the disc, or `t_min` itself when the ray's start lies
/// inside the disc (the beam is blocked right at its origin). `None` when the ray misses.
#[inline]
pub fn ray_circle(o: [f64; 2], d: [f64; 2], c: &Circle, t_min: f64) -> Option<f64> {
    // |o + t d − c|² = r²  with |d| = 1  →  t² + 2 b t + k = 0
    let fx = o[0] - c.x;
    let fy = o[1] - c.y;
    let b = fx * d[0] + fy * d[1];
    let k = fx * fx + fy * fy - c.r * c.r;
    let disc = b * b - k;
    if disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    let t_enter = -b - sq;
    let t_exit = -b + sq;
    if t_exit < t_min {
        return None;
    }
    Some(t_enter.max(t_min))
}

/// Squared distance from point `p` to the closed segment `a`–`b`.
pub fn point_segment_dist2(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len2 > 0.0 { ((ap[0] * ab[0] + ap[1] * ab[1]) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let dx = ap[0] - t * ab[0];
    let dy = ap[1] - t * ab[1];
    dx * dx + dy * dy
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_hits_circle_at_hand_computed_distance() {
        let c = Circle { x: 3.0, y: 0.0, r: 0.5 };
        assert_eq!(ray_circle([0.0, 0.0], [1.0, 0.0], &c, 0.0), Some(2.5));
        // Tangent ray grazes at exactly x = 3.
        let t = ray_circle([0.0, 0.5], [1.0, 0.0], &c, 0.0).unwrap();
        assert!((t - 3.0).abs() < 1e-12);
        assert_eq!(ray_circle([0.0, 0.51], [1.0, 0.0], &c, 0.0), None);
        // Behind the origin.
        assert_eq!(ray_circle([0.0, 0.0], [-1.0, 0.0], &c, 0.0), None);
        // A circle of radius 1 centred on the 45° diagonal, √32 from the origin.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let c = Circle { x: 4.0, y: 4.0, r: 1.0 };
        let t = ray_circle([0.0, 0.0], [s, s], &c, 0.0).unwrap();
        assert!((t - (32f64.sqrt() - 1.0)).abs() < 1e-12);
    }

    #[test]
    fn ray_starting_inside_circle_is_blocked_at_t_min() {
        let c = Circle { x: 0.0, y: 0.0, r: 1.0 };
        assert_eq!(ray_circle([0.0, 0.0], [1.0, 0.0], &c, 0.1), Some(0.1));
    }

    #[test]
    fn wrap_angle_range() {
        use std::f64::consts::PI;
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(0.1 + 4.0 * PI) - 0.1).abs() < 1e-9);
    }

    #[test]
    fn pose_transform_rotates_then_translates() {
        let p = Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2);
        let q = p.transform([1.0, 0.0]);
        assert!((q[0] - 1.0).abs() < 1e-12 && (q[1] - 3.0).abs() < 1e-12);
    }
}
