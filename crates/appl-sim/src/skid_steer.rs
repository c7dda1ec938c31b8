//! How a skid-steer Jackal's body moves under its wheel commands: the instantaneous-centre-of-
//! rotation (ICR) model of Martínez et al. (IJRR 2005) and Mandow et al. (IROS 2007) with the
//! traction limit of the wheel–ground friction. Sources and the derivations of the defaults are
//! in docs/design/jackal-physics.md (sections 1 and 3).
//!
//! The `diff_drive_controller` turns (v, ω) into rim speeds `u = v ∓ ω·m·T/2` with the
//! *multiplied* separation `m·T`; the treads' own ICRs sit at `±χ·T/2`, so the body turns at
//! `ω_body = (u_R − u_L)/(χ·T) = (m/χ)·ω`, moves forward at `(u_R + u_L)/2 = v`, and slides
//! sideways by `v_y = −x_I·ω_body`, where `x_I` is how far ahead of `base_link` the body pivots.
//! Straight driving (u_L = u_R) never slides; a turn on the spot moves `base_link` on a circle of
//! radius |x_I| — what frees a spin that an ideal unicycle would hold forever.

use appl_world::Pose2;
use serde::{Deserialize, Serialize};

/// The ICR model's parameters. Defaults: Clearpath's `control.yaml` and our quasi-static friction
/// analysis of the URDF (docs/design/jackal-physics.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SkidSteerConfig {
    /// `wheel_separation_multiplier` of the Jackal's `diff_drive_controller` (control.yaml: 1.5).
    pub wheel_separation_multiplier: f64,
    /// χ ≥ 1: the treads' ICRs lie at ±χ·track/2. 1.5 = the multiplier, so the commanded yaw rate
    /// is achieved (Clearpath's reason for 1.5; four Coulomb contacts on the URDF geometry give 1.487).
    pub icr_expansion: f64,
    /// x_I, m: the body's pivot ahead of `base_link`. 0.033 from the URDF's centre of mass
    /// (x = 0.0108 m) under isotropic friction.
    pub icr_offset: f64,
    /// Wheel–ground friction coefficient: |dv/dt| ≤ μ·g. 0.5 (the wheels' `mu1`/`mu2` in the URDF,
    /// the smaller of the two surfaces in BARN's worlds).
    pub traction_mu: f64,
    /// Largest body yaw acceleration friction can give, rad/s². 37 (μ·M·g·√(a² + b²) / I_z).
    pub max_yaw_acceleration: f64,
}

/// Standard gravity, m/s².
pub const GRAVITY: f64 = 9.80665;

impl Default for SkidSteerConfig {
    fn default() -> Self {
        Self {
            wheel_separation_multiplier: 1.5,
            icr_expansion: 1.5,
            icr_offset: 0.033,
            traction_mu: 0.5,
            max_yaw_acceleration: 37.0,
        }
    }
}

/// The body's velocity in its own frame: forward `vx`, left `vy` (m/s), yaw rate `w` (rad/s).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BodyTwist {
    pub vx: f64,
    pub vy: f64,
    pub w: f64,
}

impl BodyTwist {
    pub const ZERO: BodyTwist = BodyTwist { vx: 0.0, vy: 0.0, w: 0.0 };
}

/// The per-substep random perturbations of the ICR model (all relative or in metres).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Slip {
    /// Relative longitudinal slip: the body runs at `(1 + linear)·v`.
    pub linear: f64,
    /// Relative yaw slip: the body turns at `(1 + angular)·(m/χ)·ω`.
    pub angular: f64,
    /// Added to x_I, m.
    pub icr_offset: f64,
}

impl SkidSteerConfig {
    /// The body's velocity one substep on: the treads pull it toward the motion they impose for
    /// the controller's limited command `(v, w)`, as fast as friction allows; the sideways slide
    /// follows the yaw rate the body actually has. The two traction limits act independently (a
    /// simplification: lateral scrub in a turn does not shrink the longitudinal budget, as a
    /// friction circle would).
    pub fn body_velocity(&self, body: BodyTwist, v: f64, w: f64, slip: Slip, dt: f64) -> BodyTwist {
        let w_target = self.wheel_separation_multiplier / self.icr_expansion * w * (1.0 + slip.angular);
        let v_target = v * (1.0 + slip.linear);
        let dv = self.traction_mu * GRAVITY * dt;
        let dw = self.max_yaw_acceleration * dt;
        let vx = body.vx + (v_target - body.vx).clamp(-dv, dv);
        let w = body.w + (w_target - body.w).clamp(-dw, dw);
        BodyTwist { vx, vy: -(self.icr_offset + slip.icr_offset) * w, w }
    }
}

/// Exact rigid-body motion for `dt` at a constant body twist (the SE(2) exponential). With
/// `vy = 0` it is [`crate::jackal::integrate`] itself, so a unicycle's path is unchanged to the bit.
#[inline]
pub fn integrate_body(pose: &Pose2, t: BodyTwist, dt: f64) -> Pose2 {
    if t.vy == 0.0 {
        return crate::jackal::integrate(pose, crate::jackal::Twist::new(t.vx, t.w), dt);
    }
    let dth = t.w * dt;
    // Displacement in the frame of the start pose.
    let (lx, ly) = if dth.abs() < 1e-9 {
        (t.vx * dt, t.vy * dt)
    } else {
        let (s, c) = dth.sin_cos();
        ((t.vx * s - t.vy * (1.0 - c)) / t.w, (t.vx * (1.0 - c) + t.vy * s) / t.w)
    };
    let [x, y] = pose.transform([lx, ly]);
    Pose2::new(x, y, appl_world::geometry::wrap_angle(pose.yaw + dth))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn a_turn_on_the_spot_circles_the_pivot() {
        let cfg = SkidSteerConfig::default();
        let mut t = BodyTwist::ZERO;
        for _ in 0..10 {
            t = cfg.body_velocity(t, 0.0, 1.0, Slip::default(), 0.005);
        }
        assert!((t.w - 1.0).abs() < 1e-15 && t.vx == 0.0 && (t.vy + 0.033).abs() < 1e-15, "{t:?}");
        let start = Pose2::new(2.0, 3.0, 0.4);
        let pivot = start.transform([cfg.icr_offset, 0.0]);
        let mut p = start;
        for k in 1..=1000 {
            p = integrate_body(&p, t, 0.005);
            let d = (p.x - pivot[0]).hypot(p.y - pivot[1]);
            assert!((d - 0.033).abs() < 1e-12, "step {k}: {d}");
        }
        // After 5 rad the chord from the start is 2·x_I·|sin(Δψ/2)|.
        let chord = (p.x - start.x).hypot(p.y - start.y);
        assert!((chord - 2.0 * 0.033 * (2.5f64).sin().abs()).abs() < 1e-12, "{chord}");
        // A whole turn comes back.
        let mut q = start;
        for _ in 0..1000 {
            q = integrate_body(&q, BodyTwist { vx: 0.0, vy: -0.033 * 2.0 * PI, w: 2.0 * PI }, 0.001);
        }
        assert!((q.x - start.x).abs() < 1e-12 && (q.y - start.y).abs() < 1e-12);
    }

    #[test]
    fn straight_driving_never_slides_and_the_unicycle_is_unchanged() {
        let cfg = SkidSteerConfig { icr_offset: 0.13, icr_expansion: 1.0, ..Default::default() };
        let t = cfg.body_velocity(BodyTwist { vx: 0.7, vy: 0.0, w: 0.0 }, 0.7, 0.0, Slip::default(), 0.005);
        assert_eq!(t, BodyTwist { vx: 0.7, vy: -0.0, w: 0.0 });
        assert!(t.vy == 0.0);
        let p = Pose2::new(1.0, -2.0, 1.1);
        let a = integrate_body(&p, BodyTwist { vx: 0.7, vy: 0.0, w: 0.3 }, 0.005);
        let b = crate::jackal::integrate(&p, crate::jackal::Twist::new(0.7, 0.3), 0.005);
        assert_eq!(a, b);
        // χ = 1 with m = 1.5 turns 1.5× faster than commanded.
        let mut t = BodyTwist::ZERO;
        for _ in 0..20 {
            t = cfg.body_velocity(t, 0.0, 1.0, Slip::default(), 0.005);
        }
        assert!((t.w - 1.5).abs() < 1e-15, "{t:?}");
    }

    #[test]
    fn with_a_slide_the_exponential_matches_fine_integration() {
        let t = BodyTwist { vx: 0.5, vy: -0.04, w: 1.3 };
        let start = Pose2::new(0.0, 0.0, -0.7);
        let exact = integrate_body(&start, t, 0.2);
        let (mut x, mut y, mut th) = (start.x, start.y, start.yaw);
        let n = 200_000;
        let h = 0.2 / n as f64;
        for _ in 0..n {
            let mid = th + 0.5 * t.w * h;
            x += (t.vx * mid.cos() - t.vy * mid.sin()) * h;
            y += (t.vx * mid.sin() + t.vy * mid.cos()) * h;
            th += t.w * h;
        }
        assert!((exact.x - x).abs() < 1e-9 && (exact.y - y).abs() < 1e-9, "{exact:?} vs ({x}, {y})");
    }

    #[test]
    fn traction_limits_the_body_not_the_wheels() {
        let cfg = SkidSteerConfig::default();
        let mut body = BodyTwist::ZERO;
        let mut steps = 0;
        while body.vx < 0.5 {
            body = cfg.body_velocity(body, 0.5, 0.0, Slip::default(), 0.005);
            steps += 1;
        }
        // 0.5 m/s at μg = 4.90 m/s² takes 0.102 s: 21 substeps of 5 ms.
        assert_eq!(steps, (0.5 / (0.5 * GRAVITY * 0.005)).ceil() as usize);
        assert_eq!(body.vx, 0.5);
    }
}
