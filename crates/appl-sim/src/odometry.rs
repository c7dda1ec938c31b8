//! What the robot believes about its own motion: the `diff_drive_controller`'s wheel odometry, a
//! gyro, and robot_localization's EKF fusing them into `odometry/filtered` — the pose and twist
//! move_base reads. Configuration and sources: docs/design/jackal-physics.md, section 2.
//!
//! The EKF is robot_localization's omnidirectional constant-acceleration model restricted to the
//! plane: state (x, y, ψ, vx, vy, ω, ax, ay), velocities in the body frame. On flat ground the
//! full 15-state filter reduces to this one: z, roll, pitch and their rates are fused as zeros
//! with tiny variances, and the terms that would couple them into the plane are proportional to
//! those zeros.

use appl_world::Pose2;
use appl_world::geometry::wrap_angle;
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// Where the navigation stack's pose and twist come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OdometryModel {
    /// The true pose in the frame of the start pose (the idealised robot of earlier versions).
    Truth,
    /// Wheel odometry and a gyro fused by robot_localization's EKF, as on the Jackal.
    #[default]
    Ekf,
}

/// Which Jackal configuration of robot_localization.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EkfProfile {
    /// melodic-devel (BARN's container): the IMU's absolute yaw is fused; in Gazebo it is the
    /// true yaw, so the odom frame has the world's axes.
    #[default]
    Melodic,
    /// noetic-devel: yaw only from the integrated rates; the odom frame starts at the start pose.
    Noetic,
}

/// robot_localization and the sensors it fuses, as the Jackal's configs set them up.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EkfConfig {
    pub profile: EkfProfile,
    /// Filter, wheel-odometry and IMU rate, Hz (robot_localization.yaml, control.yaml: 50).
    pub rate_hz: f64,
    /// The wheel odometry's twist variances (vx, vy, ω) (control.yaml: 0.001, 0.001, 0.03).
    pub odom_twist_variance: [f64; 3],
    /// The IMU's published yaw-rate variance (hector_gazebo_ros_imu: 0.005² = 2.5e-5).
    pub imu_rate_variance: f64,
    /// Gyro white noise σ, rad/s (jackal.gazebo `rateGaussianNoise` 0.005).
    pub gyro_noise_stddev: f64,
    /// Gyro bias σ, rad/s (`rateDrift` 0.005), a first-order process …
    pub gyro_drift_stddev: f64,
    /// … of this frequency, Hz (hector's default 1/3600).
    pub gyro_drift_frequency: f64,
    /// robot_localization's default process noise for (x, y, ψ, vx, vy, ω, ax, ay).
    pub process_noise: [f64; 8],
}

impl Default for EkfConfig {
    fn default() -> Self {
        Self {
            profile: EkfProfile::Melodic,
            rate_hz: 50.0,
            odom_twist_variance: [0.001, 0.001, 0.03],
            imu_rate_variance: 2.5e-5,
            gyro_noise_stddev: 0.005,
            gyro_drift_stddev: 0.005,
            gyro_drift_frequency: 1.0 / 3600.0,
            process_noise: [0.05, 0.05, 0.06, 0.025, 0.025, 0.02, 0.01, 0.01],
        }
    }
}

/// The pose of `p` (world) in the frame whose world pose is `origin`.
#[inline]
pub fn world_to_frame(origin: &Pose2, p: &Pose2) -> Pose2 {
    let (s, c) = origin.yaw.sin_cos();
    let (dx, dy) = (p.x - origin.x, p.y - origin.y);
    Pose2::new(c * dx + s * dy, -s * dx + c * dy, wrap_angle(p.yaw - origin.yaw))
}

/// The `diff_drive_controller`'s odometry: the rim distances of each side turned into an exact
/// arc per cycle with the multiplied wheel separation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WheelOdometry {
    pub pose: Pose2,
    separation: f64,
}

impl WheelOdometry {
    pub fn new(separation: f64) -> Self {
        Self { pose: Pose2::new(0.0, 0.0, 0.0), separation }
    }

    /// Integrates one cycle in which the left and right rims rolled `ds_left`, `ds_right` metres.
    pub fn advance(&mut self, ds_left: f64, ds_right: f64) {
        let ds = 0.5 * (ds_left + ds_right);
        let dth = (ds_right - ds_left) / self.separation;
        let p = self.pose;
        let (dx, dy) = if dth.abs() < 1e-6 {
            // The controller's second-order Runge–Kutta step for nearly straight motion.
            let mid = p.yaw + 0.5 * dth;
            (ds * mid.cos(), ds * mid.sin())
        } else {
            let r = ds / dth;
            (r * ((p.yaw + dth).sin() - p.yaw.sin()), -r * ((p.yaw + dth).cos() - p.yaw.cos()))
        };
        self.pose = Pose2::new(p.x + dx, p.y + dy, wrap_angle(p.yaw + dth));
    }
}

const N: usize = 8;
/// State indices.
pub const X: usize = 0;
pub const Y: usize = 1;
pub const YAW: usize = 2;
pub const VX: usize = 3;
pub const VY: usize = 4;
pub const VYAW: usize = 5;
pub const AX: usize = 6;
pub const AY: usize = 7;
/// robot_localization raises every measurement variance to at least this.
const MIN_VARIANCE: f64 = 1e-9;

/// robot_localization's EKF in the plane (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct PlanarEkf {
    state: SVector<f64, N>,
    covariance: SMatrix<f64, N, N>,
    process_noise: SVector<f64, N>,
    initialised: bool,
}

impl PlanarEkf {
    /// A filter that has seen nothing; its covariance is robot_localization's initial 1e-9·I.
    pub fn new(process_noise: [f64; N]) -> Self {
        Self {
            state: SVector::zeros(),
            covariance: SMatrix::identity() * 1e-9,
            process_noise: SVector::from(process_noise),
            initialised: false,
        }
    }

    pub fn state(&self) -> &SVector<f64, N> {
        &self.state
    }
    pub fn covariance(&self) -> &SMatrix<f64, N, N> {
        &self.covariance
    }
    pub fn pose(&self) -> Pose2 {
        Pose2::new(self.state[X], self.state[Y], self.state[YAW])
    }

    /// Moves the estimate `dt` seconds on: `x ← f(x)`, `P ← J P Jᵀ + dt·Q`.
    pub fn predict(&mut self, dt: f64) {
        if !self.initialised || dt <= 0.0 {
            return;
        }
        let j = Self::jacobian(&self.state, dt);
        self.state = Self::transition(&self.state, dt);
        self.covariance = j * self.covariance * j.transpose() + SMatrix::from_diagonal(&(self.process_noise * dt));
    }

    /// The motion model f: constant body velocity and acceleration, turned into the world frame
    /// by the heading at the start of the step.
    pub fn transition(s: &SVector<f64, N>, dt: f64) -> SVector<f64, N> {
        let (sy, cy) = s[YAW].sin_cos();
        let (vx, vy, ax, ay) = (s[VX], s[VY], s[AX], s[AY]);
        let half = 0.5 * dt * dt;
        let mut next = *s;
        next[X] += (cy * vx - sy * vy) * dt + (cy * ax - sy * ay) * half;
        next[Y] += (sy * vx + cy * vy) * dt + (sy * ax + cy * ay) * half;
        next[YAW] = wrap_angle(s[YAW] + s[VYAW] * dt);
        next[VX] += ax * dt;
        next[VY] += ay * dt;
        next
    }

    /// ∂f/∂x at `s`.
    pub fn jacobian(s: &SVector<f64, N>, dt: f64) -> SMatrix<f64, N, N> {
        let (sy, cy) = s[YAW].sin_cos();
        let (vx, vy, ax, ay) = (s[VX], s[VY], s[AX], s[AY]);
        let half = 0.5 * dt * dt;
        let mut j = SMatrix::<f64, N, N>::identity();
        j[(X, YAW)] = (-sy * vx - cy * vy) * dt + (-sy * ax - cy * ay) * half;
        j[(X, VX)] = cy * dt;
        j[(X, VY)] = -sy * dt;
        j[(X, AX)] = cy * half;
        j[(X, AY)] = -sy * half;
        j[(Y, YAW)] = (cy * vx - sy * vy) * dt + (cy * ax - sy * ay) * half;
        j[(Y, VX)] = sy * dt;
        j[(Y, VY)] = cy * dt;
        j[(Y, AX)] = sy * half;
        j[(Y, AY)] = cy * half;
        j[(YAW, VYAW)] = dt;
        j[(VX, AX)] = dt;
        j[(VY, AY)] = dt;
        j
    }

    /// Fuses a measurement of the state components `index` (the first one sets them outright, as
    /// robot_localization's filter does with its first message; its variances are floored first,
    /// where robot_localization copies them raw — the same for every message the Jackal sends).
    pub fn correct<const M: usize>(&mut self, index: [usize; M], value: [f64; M], variance: [f64; M]) {
        let variance = variance.map(|v| v.max(MIN_VARIANCE));
        if !self.initialised {
            for k in 0..M {
                self.state[index[k]] = value[k];
                self.covariance[(index[k], index[k])] = variance[k];
            }
            self.initialised = true;
            return;
        }
        let mut h = SMatrix::<f64, M, N>::zeros();
        let mut innovation = SVector::<f64, M>::zeros();
        for k in 0..M {
            h[(k, index[k])] = 1.0;
            let d = value[k] - self.state[index[k]];
            innovation[k] = if index[k] == YAW { wrap_angle(d) } else { d };
        }
        let r = SMatrix::<f64, M, M>::from_diagonal(&SVector::from(variance));
        let ph = self.covariance * h.transpose();
        // H P Hᵀ + R is positive definite (R ≥ 1e-9 on the diagonal), so this never fails.
        let Some(s_inv) = (h * ph + r).try_inverse() else { return };
        let gain = ph * s_inv;
        self.state += gain * innovation;
        self.state[YAW] = wrap_angle(self.state[YAW]);
        let i_kh = SMatrix::<f64, N, N>::identity() - gain * h;
        self.covariance = i_kh * self.covariance * i_kh.transpose() + gain * r * gain.transpose();
    }
}

/// A gyro as hector_gazebo_ros_imu models it: the true rate plus a slowly drifting bias and white
/// noise.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Gyro {
    pub bias: f64,
}

impl Gyro {
    /// One reading `dt` after the last one; `z_noise`, `z_drift` are standard normal draws.
    pub fn read(&mut self, cfg: &EkfConfig, true_rate: f64, dt: f64, z_noise: f64, z_drift: f64) -> f64 {
        let f = cfg.gyro_drift_frequency;
        self.bias = (-dt * f).exp() * self.bias + dt * (2.0 * f).sqrt() * cfg.gyro_drift_stddev * z_drift;
        true_rate + self.bias + cfg.gyro_noise_stddev * z_noise
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_yaw_rate_variance_reaches_the_scalar_riccati_fixed_point() {
        // ω decouples from everything else: a random walk with q = 0.02·δ, measured twice per
        // cycle (wheel odometry 0.03, gyro 2.5e-5), i.e. once with their combined variance.
        let cfg = EkfConfig::default();
        let mut ekf = PlanarEkf::new(cfg.process_noise);
        let dt = 1.0 / cfg.rate_hz;
        for _ in 0..2000 {
            ekf.predict(dt);
            ekf.correct([VX, VY, VYAW], [0.3, 0.0, 0.4], cfg.odom_twist_variance);
            ekf.correct([VYAW], [0.4], [cfg.imu_rate_variance]);
        }
        let q = 0.02 * dt;
        let r = 1.0 / (1.0 / 0.03 + 1.0 / 2.5e-5);
        let prior = 0.5 * (q + (q * q + 4.0 * q * r).sqrt());
        let posterior = prior * r / (prior + r);
        let got = ekf.covariance()[(VYAW, VYAW)];
        assert!((got - posterior).abs() < 1e-12, "{got} vs {posterior}");
        assert!((prior - 4.236e-4).abs() < 1e-6 && (posterior - 2.359e-5).abs() < 1e-8);
    }

    #[test]
    fn exact_constant_twist_measurements_follow_the_arc() {
        let cfg = EkfConfig::default();
        let mut ekf = PlanarEkf::new(cfg.process_noise);
        let dt = 0.02;
        let (v, w) = (0.5, 0.8);
        ekf.correct([VX, VY, VYAW], [v, 0.0, w], cfg.odom_twist_variance);
        ekf.correct([YAW, VYAW], [0.0, w], [0.0, cfg.imu_rate_variance]);
        let mut truth = Pose2::new(0.0, 0.0, 0.0);
        let mut euler = [0.0f64; 2];
        for k in 1..=250 {
            // The model's own step: the displacement along the heading at the start of the cycle.
            euler[0] += v * dt * truth.yaw.cos();
            euler[1] += v * dt * truth.yaw.sin();
            truth = crate::jackal::integrate(&truth, crate::jackal::Twist::new(v, w), dt);
            ekf.predict(dt);
            ekf.correct([VX, VY, VYAW], [v, 0.0, w], cfg.odom_twist_variance);
            ekf.correct([YAW, VYAW], [truth.yaw, w], [0.0, cfg.imu_rate_variance]);
            let p = ekf.pose();
            assert!((p.x - euler[0]).abs() < 1e-9 && (p.y - euler[1]).abs() < 1e-9, "cycle {k}: {p:?} vs {euler:?}");
            assert!(wrap_angle(p.yaw - truth.yaw).abs() < 1e-9, "melodic yaw follows the IMU");
            // …whose chords each miss the arc's by half a cycle's turn.
            let bound = k as f64 * v * dt * (0.5 * w * dt);
            assert!((p.x - truth.x).hypot(p.y - truth.y) < bound, "cycle {k}: {p:?} vs {truth:?}");
        }
    }

    #[test]
    fn the_jacobian_is_the_motion_models_derivative() {
        let s = SVector::<f64, N>::from([0.3, -1.2, 2.1, 0.7, -0.05, 0.9, 0.4, -0.3]);
        let dt = 0.02;
        let j = PlanarEkf::jacobian(&s, dt);
        for col in 0..N {
            let h = 1e-6;
            let (mut up, mut down) = (s, s);
            up[col] += h;
            down[col] -= h;
            let d = (PlanarEkf::transition(&up, dt) - PlanarEkf::transition(&down, dt)) / (2.0 * h);
            for row in 0..N {
                assert!((d[row] - j[(row, col)]).abs() < 1e-8, "∂f{row}/∂x{col}: {} vs {}", d[row], j[(row, col)]);
            }
        }
    }

    #[test]
    fn the_first_measurement_sets_only_what_it_measures() {
        let mut ekf = PlanarEkf::new(EkfConfig::default().process_noise);
        ekf.correct([VX, VY, VYAW], [0.2, 0.0, -0.1], [0.001, 0.001, 0.03]);
        let s = ekf.state();
        assert_eq!(
            [s[X], s[Y], s[YAW], s[VX], s[VY], s[VYAW], s[AX], s[AY]],
            [0.0, 0.0, 0.0, 0.2, 0.0, -0.1, 0.0, 0.0]
        );
        assert_eq!(ekf.covariance()[(VX, VX)], 0.001);
        assert_eq!(ekf.covariance()[(X, X)], 1e-9);
    }

    #[test]
    fn wheel_odometry_integrates_exact_arcs() {
        let mut odo = WheelOdometry::new(0.5);
        // Spin on the spot: 0.25 m each way is a turn of 1 rad, no translation.
        odo.advance(-0.125, 0.125);
        assert_eq!((odo.pose.x, odo.pose.y), (0.0, 0.0));
        assert!((odo.pose.yaw - 0.5).abs() < 1e-15);
        let mut odo = WheelOdometry::new(0.5);
        for _ in 0..100 {
            odo.advance(0.0075, 0.0125);
        }
        // 0.01 m and 0.01 rad per cycle: 1 m of an arc of radius 1 m.
        let t = crate::jackal::integrate(&Pose2::new(0.0, 0.0, 0.0), crate::jackal::Twist::new(1.0, 1.0), 1.0);
        assert!((odo.pose.x - t.x).abs() < 1e-12 && (odo.pose.y - t.y).abs() < 1e-12);
    }
}
