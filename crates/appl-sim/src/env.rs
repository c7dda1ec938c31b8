//! The simulator with a Gymnasium-like API: `reset(world, seed)` → observation,
//! `step(command)` → observation + status.

use crate::episode::EpisodeRecord;
use crate::jackal::{Footprint, JackalConfig, Twist, limit};
use crate::laser::{Laser, LaserConfig, Scan};
use crate::odometry::{self, EkfConfig, EkfProfile, Gyro, OdometryModel, PlanarEkf, WheelOdometry, world_to_frame};
use crate::skid_steer::{BodyTwist, SkidSteerConfig, Slip, integrate_body};
use appl_world::barn::Protocol;
use appl_world::seed::{StreamRng, label, stream};
use appl_world::{CircleIndex, Pose2, World};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Run-to-run spread of the drive, standing in for Gazebo's physics jitter and wheel slip.
///
/// The executed velocity is `v·(1 + n_v)`, `w·(1 + n_w)`, where `n_v`, `n_w` are independent
/// Ornstein–Uhlenbeck processes with the given stationary standard deviations and correlation time;
/// the skid-steer drive also moves its pivot by a third such process `n_x` (m). Wheel odometry
/// (the observation's velocity) does not see this slip. No source gives these magnitudes: they
/// are our choice (docs/design/jackal-physics.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActuationNoise {
    /// Stationary std of the relative linear-velocity error (0.02 = 2 %).
    pub linear_rel_stddev: f64,
    /// Stationary std of the relative angular-velocity error.
    pub angular_rel_stddev: f64,
    /// Correlation time of the processes, s.
    pub correlation_time: f64,
    /// Stationary std of the skid-steer pivot's offset from `SkidSteerConfig::icr_offset`, m.
    pub icr_offset_stddev: f64,
}

impl Default for ActuationNoise {
    fn default() -> Self {
        Self { linear_rel_stddev: 0.02, angular_rel_stddev: 0.03, correlation_time: 0.5, icr_offset_stddev: 0.01 }
    }
}

/// How the body moves under the controller's wheel commands.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DriveModel {
    /// An ideal unicycle: the body follows the (slipped) command exactly and never slides.
    Unicycle,
    /// The Jackal's four-wheel skid steering ([`crate::skid_steer`]).
    #[default]
    SkidSteer,
}

/// The two physics presets the command line offers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Physics {
    /// Unicycle drive, the stack reads the true pose: the simulator of earlier versions, kept to
    /// compare with (every result before issue 22 was measured with it).
    Ideal,
    /// Skid-steer drive, the stack reads robot_localization's estimate: the Jackal as it drives.
    #[default]
    Jackal,
}

impl Physics {
    pub fn name(self) -> &'static str {
        match self {
            Physics::Ideal => "ideal",
            Physics::Jackal => "jackal",
        }
    }
}

impl std::fmt::Display for Physics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Everything that defines a simulated run besides the world and the seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    pub robot: JackalConfig,
    pub laser: LaserConfig,
    pub actuation_noise: ActuationNoise,
    pub drive: DriveModel,
    pub skid_steer: SkidSteerConfig,
    /// Where the navigation stack's pose and twist come from.
    pub odometry: OdometryModel,
    pub ekf: EkfConfig,
    /// Physics integration step, s. Must divide `control_period` and the laser period.
    pub physics_dt: f64,
    /// Duration of one `step()`, s: the move_base controller period (20 Hz).
    pub control_period: f64,
    /// BARN starts the clock once the robot has moved this far from its start, m.
    pub motion_start_distance: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            robot: JackalConfig::default(),
            laser: LaserConfig::default(),
            actuation_noise: ActuationNoise::default(),
            drive: DriveModel::SkidSteer,
            skid_steer: SkidSteerConfig::default(),
            odometry: OdometryModel::Ekf,
            ekf: EkfConfig::default(),
            physics_dt: 0.005,
            control_period: 0.05,
            motion_start_distance: 0.1,
        }
    }
}

impl SimConfig {
    /// The default configuration with every noise source switched off (laser, slip, gyro).
    pub fn noiseless() -> Self {
        Self::default().without_noise()
    }

    /// The configuration of a physics preset, noise on.
    pub fn with_physics(physics: Physics) -> Self {
        let mut cfg = Self::default();
        cfg.set_physics(physics);
        cfg
    }

    /// Switches the drive and odometry models to `physics`'s.
    pub fn set_physics(&mut self, physics: Physics) {
        (self.drive, self.odometry) = match physics {
            Physics::Ideal => (DriveModel::Unicycle, OdometryModel::Truth),
            Physics::Jackal => (DriveModel::SkidSteer, OdometryModel::Ekf),
        };
    }

    /// The preset these models are, if they are one.
    pub fn physics(&self) -> Option<Physics> {
        match (self.drive, self.odometry) {
            (DriveModel::Unicycle, OdometryModel::Truth) => Some(Physics::Ideal),
            (DriveModel::SkidSteer, OdometryModel::Ekf) => Some(Physics::Jackal),
            _ => None,
        }
    }

    /// This configuration with every noise source switched off.
    pub fn without_noise(mut self) -> Self {
        self.laser.noise_stddev = 0.0;
        self.actuation_noise.linear_rel_stddev = 0.0;
        self.actuation_noise.angular_rel_stddev = 0.0;
        self.actuation_noise.icr_offset_stddev = 0.0;
        self.ekf.gyro_noise_stddev = 0.0;
        self.ekf.gyro_drift_stddev = 0.0;
        self
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err(ConfigError::new(field, v, "a finite number > 0")) }
        };
        let non_negative = |field: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(ConfigError::new(field, v, "a finite number ≥ 0")) }
        };
        let r = &self.robot;
        positive("robot.chassis_size[0]", r.chassis_size[0])?;
        positive("robot.chassis_size[1]", r.chassis_size[1])?;
        positive("robot.wheel_radius", r.wheel_radius)?;
        positive("robot.wheel_width", r.wheel_width)?;
        non_negative("robot.wheelbase", r.wheelbase)?;
        non_negative("robot.track", r.track)?;
        positive("robot.max_linear_velocity", r.max_linear_velocity)?;
        positive("robot.max_angular_velocity", r.max_angular_velocity)?;
        positive("robot.max_linear_acceleration", r.max_linear_acceleration)?;
        positive("robot.max_angular_acceleration", r.max_angular_acceleration)?;
        positive("robot.cmd_vel_timeout", r.cmd_vel_timeout)?;
        let l = &self.laser;
        if l.beams == 0 || l.beams > 100_000 {
            return Err(ConfigError::new("laser.beams", l.beams as f64, "1..=100000"));
        }
        if !(l.min_angle.is_finite() && l.max_angle.is_finite() && l.min_angle <= l.max_angle) {
            return Err(ConfigError::new("laser.max_angle", l.max_angle, "finite and ≥ laser.min_angle"));
        }
        non_negative("laser.range_min", l.range_min)?;
        if !(l.range_max.is_finite() && l.range_max > l.range_min) {
            return Err(ConfigError::new("laser.range_max", l.range_max, "finite and > laser.range_min"));
        }
        positive("laser.rate_hz", l.rate_hz)?;
        non_negative("laser.noise_stddev", l.noise_stddev)?;
        if !l.mount.is_finite() {
            return Err(ConfigError::new("laser.mount", f64::NAN, "a finite pose"));
        }
        let n = &self.actuation_noise;
        non_negative("actuation_noise.linear_rel_stddev", n.linear_rel_stddev)?;
        non_negative("actuation_noise.angular_rel_stddev", n.angular_rel_stddev)?;
        positive("actuation_noise.correlation_time", n.correlation_time)?;
        non_negative("actuation_noise.icr_offset_stddev", n.icr_offset_stddev)?;
        let k = &self.skid_steer;
        positive("skid_steer.wheel_separation_multiplier", k.wheel_separation_multiplier)?;
        if !(k.icr_expansion.is_finite() && k.icr_expansion >= 1.0) {
            return Err(ConfigError::new(
                "skid_steer.icr_expansion",
                k.icr_expansion,
                "a finite number ≥ 1 (the treads' ICRs lie outside the track)",
            ));
        }
        if (self.drive == DriveModel::SkidSteer || self.odometry == OdometryModel::Ekf) && r.track <= 0.0 {
            return Err(ConfigError::new("robot.track", r.track, "a number > 0 for skid steering and wheel odometry"));
        }
        if !k.icr_offset.is_finite() {
            return Err(ConfigError::new("skid_steer.icr_offset", k.icr_offset, "a finite number"));
        }
        positive("skid_steer.traction_mu", k.traction_mu)?;
        positive("skid_steer.max_yaw_acceleration", k.max_yaw_acceleration)?;
        let e = &self.ekf;
        positive("ekf.rate_hz", e.rate_hz)?;
        for (field, v) in [
            ("ekf.odom_twist_variance[0]", e.odom_twist_variance[0]),
            ("ekf.odom_twist_variance[1]", e.odom_twist_variance[1]),
            ("ekf.odom_twist_variance[2]", e.odom_twist_variance[2]),
            ("ekf.imu_rate_variance", e.imu_rate_variance),
            ("ekf.gyro_noise_stddev", e.gyro_noise_stddev),
            ("ekf.gyro_drift_stddev", e.gyro_drift_stddev),
            ("ekf.gyro_drift_frequency", e.gyro_drift_frequency),
        ] {
            non_negative(field, v)?;
        }
        const PROCESS: [&str; 8] = [
            "ekf.process_noise[0]",
            "ekf.process_noise[1]",
            "ekf.process_noise[2]",
            "ekf.process_noise[3]",
            "ekf.process_noise[4]",
            "ekf.process_noise[5]",
            "ekf.process_noise[6]",
            "ekf.process_noise[7]",
        ];
        for (field, v) in PROCESS.into_iter().zip(e.process_noise) {
            non_negative(field, v)?;
        }
        positive("physics_dt", self.physics_dt)?;
        positive("control_period", self.control_period)?;
        non_negative("motion_start_distance", self.motion_start_distance)?;
        if whole_multiple(self.control_period, self.physics_dt).is_none() {
            return Err(ConfigError::new("control_period", self.control_period, "a whole multiple of physics_dt"));
        }
        if whole_multiple(1.0 / e.rate_hz, self.physics_dt).is_none() {
            return Err(ConfigError::new("ekf.rate_hz", e.rate_hz, "a period that is a whole multiple of physics_dt"));
        }
        if whole_multiple(1.0 / l.rate_hz, self.physics_dt).is_none() {
            return Err(ConfigError::new(
                "laser.rate_hz",
                l.rate_hz,
                "a period that is a whole multiple of physics_dt",
            ));
        }
        Ok(())
    }
}

/// `a / b` when it is a whole number ≥ 1 (to 1e-6 relative), else `None`.
fn whole_multiple(a: f64, b: f64) -> Option<u64> {
    let k = (a / b).round();
    (k >= 1.0 && ((a / b) - k).abs() < 1e-6 * k).then_some(k as u64)
}

/// A configuration field with a bad value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid simulator config: `{field}` is {value}, expected {expected}")]
pub struct ConfigError {
    pub field: &'static str,
    pub value: f64,
    pub expected: &'static str,
}

impl ConfigError {
    fn new(field: &'static str, value: f64, expected: &'static str) -> Self {
        Self { field, value, expected }
    }
}

/// Where an episode stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Running,
    /// Within the protocol's success radius of the goal.
    Success,
    /// The footprint touched a cylinder; the first contact ends the episode.
    Collision,
    /// The time limit ran out.
    Timeout,
}

impl Status {
    pub fn is_done(self) -> bool {
        self != Status::Running
    }
}

/// What the robot believes about where it is: the `odom` frame and the pose and twist in it that
/// move_base reads (`odometry/filtered`, or the truth with [`OdometryModel::Truth`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// The `odom` frame's pose in the world: where the estimate started, with its axes.
    pub origin: Pose2,
    /// `base_link` in `odom`.
    pub pose: Pose2,
    /// Body-frame velocity.
    pub twist: BodyTwist,
    /// The laser in `odom` when the latest scan was taken (the transform tf gives for its stamp).
    pub laser_pose: Pose2,
}

/// What the simulator shows after a step: the truth (for metrics and drawing) and what the
/// robot's software gets to see (the scan and [`Odometry`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Simulated time since `reset`, s.
    pub time: f64,
    /// Pose of `base_link` in the world frame (ground truth).
    pub pose: Pose2,
    /// Velocity as wheel odometry reports it (the controller's tracked velocity).
    pub velocity: Twist,
    /// The robot's own estimate, which the navigation stack reads.
    pub odom: Odometry,
    /// The most recent laser scan.
    pub scan: Scan,
}

/// The result of one `step`.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    pub observation: Observation,
    pub status: Status,
}

/// The simulator. One instance runs one episode at a time; it owns its random streams.
pub struct Sim {
    cfg: SimConfig,
    laser: Laser,
    footprint: Footprint,
    substeps_per_step: u64,
    substeps_per_scan: u64,
    substeps_per_odometry: u64,
    // Episode state (set by `reset`).
    world_name: String,
    index: CircleIndex,
    protocol: Protocol,
    optimal_time: f64,
    seed: u64,
    substep: u64,
    pose: Pose2,
    velocity: Twist,
    command: Twist,
    command_substep: u64,
    slip: [f64; 3],
    /// The skid-steer body's own velocity (the unicycle's is the slipped command).
    body: BodyTwist,
    drive_rng: StreamRng,
    laser_rng: StreamRng,
    robot_belief: Belief,
    motion_start_substep: Option<u64>,
    odometer: f64,
    status: Status,
    scan: Scan,
}

impl Sim {
    /// Validates the configuration and builds an idle simulator (call [`Sim::reset`] next).
    pub fn new(cfg: SimConfig) -> Result<Sim, ConfigError> {
        cfg.validate()?;
        let substeps_per_step = whole_multiple(cfg.control_period, cfg.physics_dt).expect("validated");
        let substeps_per_scan = whole_multiple(1.0 / cfg.laser.rate_hz, cfg.physics_dt).expect("validated");
        Ok(Sim {
            laser: Laser::new(cfg.laser.clone()),
            footprint: cfg.robot.footprint(),
            substeps_per_step,
            substeps_per_scan,
            substeps_per_odometry: whole_multiple(1.0 / cfg.ekf.rate_hz, cfg.physics_dt).expect("validated"),
            world_name: String::new(),
            index: CircleIndex::new(&[], 1.0),
            protocol: Protocol::default(),
            optimal_time: 0.0,
            seed: 0,
            substep: 0,
            pose: Protocol::default().start,
            velocity: Twist::ZERO,
            command: Twist::ZERO,
            command_substep: 0,
            slip: [0.0; 3],
            body: BodyTwist::ZERO,
            drive_rng: stream(0, &[]),
            laser_rng: stream(0, &[]),
            robot_belief: Belief::new(&cfg),
            motion_start_substep: None,
            odometer: 0.0,
            status: Status::Running,
            scan: Scan { stamp: 0.0, laser_pose: Pose2::new(0.0, 0.0, 0.0), ranges: Vec::new() },
            cfg,
        })
    }

    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }
    pub fn laser(&self) -> &Laser {
        &self.laser
    }
    pub fn footprint(&self) -> &Footprint {
        &self.footprint
    }
    pub fn index(&self) -> &CircleIndex {
        &self.index
    }
    pub fn status(&self) -> Status {
        self.status
    }
    pub fn pose(&self) -> Pose2 {
        self.pose
    }
    /// Simulated time since reset, s (an integer substep count times `physics_dt`: no drift).
    pub fn time(&self) -> f64 {
        self.substep as f64 * self.cfg.physics_dt
    }

    /// Starts an episode in `world` at the protocol's start pose. The run is a deterministic
    /// function of `(world, config, seed)`.
    pub fn reset(&mut self, world: &World, seed: u64) -> Observation {
        self.world_name = world.name.clone();
        self.index = world.index();
        self.protocol = world.protocol;
        self.optimal_time = world.optimal_time();
        self.seed = seed;
        self.substep = 0;
        self.pose = world.protocol.start;
        self.velocity = Twist::ZERO;
        self.command = Twist::ZERO;
        self.command_substep = 0;
        self.drive_rng = stream(seed, &[label("sim.drive")]);
        self.laser_rng = stream(seed, &[label("sim.laser")]);
        // Start the slip processes in their stationary distribution.
        let n = &self.cfg.actuation_noise;
        let (z0, z1): (f64, f64) =
            (StandardNormal.sample(&mut self.drive_rng), StandardNormal.sample(&mut self.drive_rng));
        self.slip = [n.linear_rel_stddev * z0, n.angular_rel_stddev * z1, 0.0];
        if self.cfg.drive == DriveModel::SkidSteer {
            let z2: f64 = StandardNormal.sample(&mut self.drive_rng);
            self.slip[2] = n.icr_offset_stddev * z2;
        }
        self.body = BodyTwist::ZERO;
        self.motion_start_substep = None;
        self.odometer = 0.0;
        self.status =
            if self.footprint.collides(&self.pose, &self.index) { Status::Collision } else { Status::Running };
        self.robot_belief = Belief::new(&self.cfg);
        self.robot_belief.start(&self.cfg, self.pose, seed);
        self.take_scan(self.pose);
        self.observation()
    }

    /// The `diff_drive_controller`'s own odometry pose (wheels only; robot_localization fuses its
    /// twist, not this pose). Always at the origin with [`OdometryModel::Truth`].
    pub fn wheel_odometry(&self) -> Pose2 {
        self.robot_belief.wheels.pose
    }

    /// The body's true velocity in its own frame.
    pub fn body_twist(&self) -> BodyTwist {
        match self.cfg.drive {
            DriveModel::SkidSteer => self.body,
            DriveModel::Unicycle => BodyTwist {
                vx: self.velocity.v * (1.0 + self.slip[0]),
                vy: 0.0,
                w: self.velocity.w * (1.0 + self.slip[1]),
            },
        }
    }

    /// What the robot believes now (the observation's `odom`).
    pub fn odometry(&self) -> Odometry {
        self.robot_belief.published(&self.cfg, self.pose, self.velocity, &self.scan)
    }

    fn take_scan(&mut self, robot_pose: Pose2) {
        let laser_pose = robot_pose.compose(&self.cfg.laser.mount);
        self.scan = self.laser.scan(&self.index, &laser_pose, self.time(), &mut self.laser_rng);
    }

    /// The current observation.
    pub fn observation(&self) -> Observation {
        Observation {
            time: self.time(),
            pose: self.pose,
            velocity: self.velocity,
            odom: self.odometry(),
            scan: self.scan.clone(),
        }
    }

    /// Advances one control period. `command` is what was published on `cmd_vel` this period
    /// (`None`: nothing, so the last command keeps ageing toward the 0.25 s timeout). Like
    /// `diff_drive_controller`, a command with a non-finite component is ignored. After the episode
    /// has ended, the state no longer changes.
    pub fn step(&mut self, command: impl Into<Option<Twist>>) -> Step {
        if self.status.is_done() {
            return Step { observation: self.observation(), status: self.status };
        }
        if let Some(command) = command.into().filter(Twist::is_finite) {
            self.command = command;
            self.command_substep = self.substep;
        }
        let dt = self.cfg.physics_dt;
        let robot = self.cfg.robot.clone();
        let noise = self.cfg.actuation_noise.clone();
        let decay = (-dt / noise.correlation_time).exp();
        let innovation = (1.0 - decay * decay).sqrt();
        let timeout_substeps = (robot.cmd_vel_timeout / dt).round() as u64;
        let mut scan_pose = None;
        for _ in 0..self.substeps_per_step {
            let target =
                if self.substep - self.command_substep > timeout_substeps { Twist::ZERO } else { self.command };
            self.velocity = Twist::new(
                limit(self.velocity.v, target.v, robot.max_linear_velocity, robot.max_linear_acceleration, dt),
                limit(self.velocity.w, target.w, robot.max_angular_velocity, robot.max_angular_acceleration, dt),
            );
            let (z0, z1): (f64, f64) =
                (StandardNormal.sample(&mut self.drive_rng), StandardNormal.sample(&mut self.drive_rng));
            self.slip[0] = decay * self.slip[0] + noise.linear_rel_stddev * innovation * z0;
            self.slip[1] = decay * self.slip[1] + noise.angular_rel_stddev * innovation * z1;
            let motion = match self.cfg.drive {
                DriveModel::Unicycle => BodyTwist {
                    vx: self.velocity.v * (1.0 + self.slip[0]),
                    vy: 0.0,
                    w: self.velocity.w * (1.0 + self.slip[1]),
                },
                DriveModel::SkidSteer => {
                    let z2: f64 = StandardNormal.sample(&mut self.drive_rng);
                    self.slip[2] = decay * self.slip[2] + noise.icr_offset_stddev * innovation * z2;
                    let slip = Slip { linear: self.slip[0], angular: self.slip[1], icr_offset: self.slip[2] };
                    self.body =
                        self.cfg.skid_steer.body_velocity(self.body, self.velocity.v, self.velocity.w, slip, dt);
                    self.body
                }
            };
            let next = integrate_body(&self.pose, motion, dt);
            let next = if self.footprint.collides(&next, &self.index) {
                self.status = Status::Collision;
                self.first_contact(motion, dt)
            } else {
                next
            };
            self.odometer += (next.x - self.pose.x).hypot(next.y - self.pose.y);
            self.pose = next;
            self.substep += 1;
            self.robot_belief.substep(&self.cfg, self.velocity, motion.w, dt);
            if self.substep.is_multiple_of(self.substeps_per_odometry) {
                self.robot_belief.cycle(&self.cfg, self.pose);
            }
            if self.substep.is_multiple_of(self.substeps_per_scan) {
                scan_pose = Some(self.pose);
                self.robot_belief.scan_taken(&self.cfg);
            }
            if self.status.is_done() {
                break;
            }
            self.update_protocol_status();
            if self.status.is_done() {
                break;
            }
        }
        if let Some(p) = scan_pose {
            // Only the newest scan of the period is observable; older ones are never computed.
            let saved = self.substep;
            self.take_scan(p);
            self.substep = saved;
        }
        Step { observation: self.observation(), status: self.status }
    }

    /// The pose of first contact within one physics step from the current pose (bisection on the
    /// fraction of the step, 1e-4 of `dt` precision).
    fn first_contact(&self, motion: BodyTwist, dt: f64) -> Pose2 {
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..14 {
            let mid = 0.5 * (lo + hi);
            if self.footprint.collides(&integrate_body(&self.pose, motion, mid * dt), &self.index) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        integrate_body(&self.pose, motion, hi * dt)
    }

    fn update_protocol_status(&mut self) {
        let p = &self.protocol;
        let start = p.start;
        if self.motion_start_substep.is_none()
            && (self.pose.x - start.x).hypot(self.pose.y - start.y) >= self.cfg.motion_start_distance
        {
            self.motion_start_substep = Some(self.substep);
        }
        if (self.pose.x - p.goal[0]).hypot(self.pose.y - p.goal[1]) < p.success_radius {
            self.status = Status::Success;
        } else if self.elapsed() >= p.time_limit {
            self.status = Status::Timeout;
        }
    }

    /// BARN's traversal time: seconds since the robot first moved `motion_start_distance` from
    /// its start (since reset if it never did).
    pub fn elapsed(&self) -> f64 {
        let from = self.motion_start_substep.unwrap_or(0);
        (self.substep - from) as f64 * self.cfg.physics_dt
    }

    /// The episode so far in BARN's terms.
    pub fn record(&self) -> EpisodeRecord {
        EpisodeRecord::new(&self.world_name, self.seed, self.status, self.elapsed(), self.odometer, self.optimal_time)
    }
}

/// The robot's side of the simulation: wheel odometry, the gyro and the EKF, advanced with the
/// physics and read only through [`Odometry`]. With [`OdometryModel::Truth`] it holds nothing
/// but the start pose and the truth is published in its frame.
#[derive(Clone, Debug)]
struct Belief {
    origin: Pose2,
    wheels: WheelOdometry,
    /// Rim distances rolled since the last odometry cycle (left, right), m.
    rims: [f64; 2],
    /// The controller's velocity over the last two substeps: its odometry reports their mean
    /// (the rolling window of 10 one-millisecond cycles in Gazebo is two of our 5 ms substeps).
    window: [Twist; 2],
    /// The body's true yaw rate for the gyro.
    true_rate: f64,
    gyro: Gyro,
    ekf: PlanarEkf,
    imu_rng: StreamRng,
    /// The laser's pose in `odom` at the latest scan.
    laser_pose: Pose2,
    /// Time since the last filter cycle, s (noetic predicts the published state over it).
    since_cycle: f64,
}

/// Filter cycles at rest before the episode starts: robot_localization has been running for a
/// while when BARN's `run.py` sends the goal, so its first, half-initialised output (the first
/// message sets only the components it measures; the IMU's yaw then lands halfway between 0
/// and the truth) is never what move_base starts from. One second's worth.
const WARM_UP_CYCLES: usize = 50;

impl Belief {
    fn new(cfg: &SimConfig) -> Self {
        Self {
            origin: Pose2::new(0.0, 0.0, 0.0),
            wheels: WheelOdometry::new(cfg.skid_steer.wheel_separation_multiplier * cfg.robot.track),
            rims: [0.0; 2],
            window: [Twist::ZERO; 2],
            true_rate: 0.0,
            gyro: Gyro::default(),
            ekf: PlanarEkf::new(cfg.ekf.process_noise),
            imu_rng: stream(0, &[]),
            laser_pose: Pose2::new(0.0, 0.0, 0.0),
            since_cycle: 0.0,
        }
    }

    fn start(&mut self, cfg: &SimConfig, pose: Pose2, seed: u64) {
        self.origin = match (cfg.odometry, cfg.ekf.profile) {
            // The IMU's absolute yaw is the world's: odom keeps the world's axes.
            (OdometryModel::Ekf, EkfProfile::Melodic) => Pose2::new(pose.x, pose.y, 0.0),
            _ => pose,
        };
        if cfg.odometry == OdometryModel::Ekf {
            self.imu_rng = stream(seed, &[label("sim.imu")]);
            for _ in 0..WARM_UP_CYCLES {
                self.cycle(cfg, pose);
            }
            // The wheels have not turned: the episode's odometry starts at the odom origin.
            self.wheels = WheelOdometry::new(cfg.skid_steer.wheel_separation_multiplier * cfg.robot.track);
            self.scan_taken(cfg);
        }
    }

    /// One physics substep: the rims roll with the controller's velocity (the wheels track it
    /// exactly, as Gazebo's velocity joints with unbounded torque do).
    fn substep(&mut self, cfg: &SimConfig, wheel: Twist, true_rate: f64, dt: f64) {
        if cfg.odometry == OdometryModel::Truth {
            return;
        }
        let half = 0.5 * wheel.w * cfg.skid_steer.wheel_separation_multiplier * cfg.robot.track;
        self.rims[0] += (wheel.v - half) * dt;
        self.rims[1] += (wheel.v + half) * dt;
        self.window = [self.window[1], wheel];
        self.true_rate = true_rate;
        self.since_cycle += dt;
    }

    /// One 50 Hz cycle: the wheel odometry and IMU messages, each fused as robot_localization
    /// does (predict to the stamp, correct).
    fn cycle(&mut self, cfg: &SimConfig, truth: Pose2) {
        if cfg.odometry == OdometryModel::Truth {
            return;
        }
        let e = &cfg.ekf;
        let period = 1.0 / e.rate_hz;
        self.since_cycle = 0.0;
        self.wheels.advance(self.rims[0], self.rims[1]);
        self.rims = [0.0; 2];
        let v = 0.5 * (self.window[0].v + self.window[1].v);
        let w = 0.5 * (self.window[0].w + self.window[1].w);
        self.ekf.predict(period);
        self.ekf.correct([odometry::VX, odometry::VY, odometry::VYAW], [v, 0.0, w], e.odom_twist_variance);
        let (z0, z1): (f64, f64) = (StandardNormal.sample(&mut self.imu_rng), StandardNormal.sample(&mut self.imu_rng));
        let rate = self.gyro.read(e, self.true_rate, period, z0, z1);
        match e.profile {
            // hector's yaw model is never configured on the Jackal: the true yaw, variance 0.
            EkfProfile::Melodic => self.ekf.correct(
                [odometry::YAW, odometry::VYAW],
                [world_to_frame(&self.origin, &truth).yaw, rate],
                [0.0, e.imu_rate_variance],
            ),
            EkfProfile::Noetic => self.ekf.correct([odometry::VYAW], [rate], [e.imu_rate_variance]),
        }
    }

    fn scan_taken(&mut self, cfg: &SimConfig) {
        if cfg.odometry == OdometryModel::Ekf {
            self.laser_pose = self.ekf.pose().compose(&cfg.laser.mount);
        }
    }

    fn published(&self, cfg: &SimConfig, truth: Pose2, wheel: Twist, scan: &Scan) -> Odometry {
        match cfg.odometry {
            OdometryModel::Truth => Odometry {
                origin: self.origin,
                pose: world_to_frame(&self.origin, &truth),
                twist: BodyTwist { vx: wheel.v, vy: 0.0, w: wheel.w },
                laser_pose: world_to_frame(&self.origin, &scan.laser_pose),
            },
            OdometryModel::Ekf => {
                // Melodic publishes the last cycle's state; noetic (`predict_to_current_time`)
                // predicts it to now.
                let predicted;
                let ekf = if cfg.ekf.profile == EkfProfile::Noetic && self.since_cycle > 0.0 {
                    let mut e = self.ekf.clone();
                    e.predict(self.since_cycle);
                    predicted = e;
                    &predicted
                } else {
                    &self.ekf
                };
                let s = ekf.state();
                Odometry {
                    origin: self.origin,
                    pose: ekf.pose(),
                    twist: BodyTwist { vx: s[odometry::VX], vy: s[odometry::VY], w: s[odometry::VYAW] },
                    laser_pose: self.laser_pose,
                }
            }
        }
    }
}
