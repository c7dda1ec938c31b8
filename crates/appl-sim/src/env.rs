//! The simulator with a Gymnasium-like API: `reset(world, seed)` → observation,
//! `step(command)` → observation + status.

use crate::episode::EpisodeRecord;
use crate::jackal::{Footprint, JackalConfig, Twist, integrate, limit};
use crate::laser::{Laser, LaserConfig, Scan};
use appl_world::barn::Protocol;
use appl_world::seed::{StreamRng, label, stream};
use appl_world::{CircleIndex, Pose2, World};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Run-to-run spread of the drive, standing in for Gazebo's physics jitter and wheel slip.
///
/// The executed velocity is `v·(1 + n_v)`, `w·(1 + n_w)`, where `n_v`, `n_w` are independent
/// Ornstein–Uhlenbeck processes with the given stationary standard deviations and correlation time.
/// Wheel odometry (the observation's velocity) does not see this slip.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActuationNoise {
    /// Stationary std of the relative linear-velocity error (0.02 = 2 %).
    pub linear_rel_stddev: f64,
    /// Stationary std of the relative angular-velocity error.
    pub angular_rel_stddev: f64,
    /// Correlation time of both processes, s.
    pub correlation_time: f64,
}

impl Default for ActuationNoise {
    fn default() -> Self {
        Self { linear_rel_stddev: 0.02, angular_rel_stddev: 0.03, correlation_time: 0.5 }
    }
}

/// Everything that defines a simulated run besides the world and the seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    pub robot: JackalConfig,
    pub laser: LaserConfig,
    pub actuation_noise: ActuationNoise,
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
            physics_dt: 0.005,
            control_period: 0.05,
            motion_start_distance: 0.1,
        }
    }
}

impl SimConfig {
    /// The default configuration with laser and actuation noise switched off.
    pub fn noiseless() -> Self {
        let mut cfg = Self::default();
        cfg.laser.noise_stddev = 0.0;
        cfg.actuation_noise.linear_rel_stddev = 0.0;
        cfg.actuation_noise.angular_rel_stddev = 0.0;
        cfg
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
        positive("physics_dt", self.physics_dt)?;
        positive("control_period", self.control_period)?;
        non_negative("motion_start_distance", self.motion_start_distance)?;
        if whole_multiple(self.control_period, self.physics_dt).is_none() {
            return Err(ConfigError::new("control_period", self.control_period, "a whole multiple of physics_dt"));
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

/// What the robot's software gets to see after a step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Simulated time since `reset`, s.
    pub time: f64,
    /// Pose of `base_link` in the world frame (ground truth, as BARN's odometry frame).
    pub pose: Pose2,
    /// Velocity as wheel odometry reports it (the controller's tracked velocity).
    pub velocity: Twist,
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
    slip: [f64; 2],
    drive_rng: StreamRng,
    laser_rng: StreamRng,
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
            slip: [0.0; 2],
            drive_rng: stream(0, &[]),
            laser_rng: stream(0, &[]),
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
        self.slip = [n.linear_rel_stddev * z0, n.angular_rel_stddev * z1];
        self.motion_start_substep = None;
        self.odometer = 0.0;
        self.status =
            if self.footprint.collides(&self.pose, &self.index) { Status::Collision } else { Status::Running };
        self.take_scan(self.pose);
        self.observation()
    }

    fn take_scan(&mut self, robot_pose: Pose2) {
        let laser_pose = robot_pose.compose(&self.cfg.laser.mount);
        self.scan = self.laser.scan(&self.index, &laser_pose, self.time(), &mut self.laser_rng);
    }

    /// The current observation.
    pub fn observation(&self) -> Observation {
        Observation { time: self.time(), pose: self.pose, velocity: self.velocity, scan: self.scan.clone() }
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
            let executed = Twist::new(self.velocity.v * (1.0 + self.slip[0]), self.velocity.w * (1.0 + self.slip[1]));
            let next = integrate(&self.pose, executed, dt);
            let next = if self.footprint.collides(&next, &self.index) {
                self.status = Status::Collision;
                self.first_contact(executed, dt)
            } else {
                next
            };
            self.odometer += (next.x - self.pose.x).hypot(next.y - self.pose.y);
            self.pose = next;
            self.substep += 1;
            if self.substep.is_multiple_of(self.substeps_per_scan) {
                scan_pose = Some(self.pose);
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
    fn first_contact(&self, executed: Twist, dt: f64) -> Pose2 {
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..14 {
            let mid = 0.5 * (lo + hi);
            if self.footprint.collides(&integrate(&self.pose, executed, mid * dt), &self.index) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        integrate(&self.pose, executed, hi * dt)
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
