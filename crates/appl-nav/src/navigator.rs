//! The planner G(x; θ) as the learners see it, and the episode loop that couples it to the
//! simulator.

use crate::layers::LaserPoints;
use crate::local_goal::local_goal_direction;
use crate::move_base::{GoalStatus, MoveBase, NavConfig, Sensing};
use crate::params::{ParamError, ParamSet};
use crate::trajectory::Vel;
use appl_sim::{EpisodeRecord, LaserConfig, Observation, Sim, Trace, TraceSample, Twist};
use appl_world::{Pose2, World};

/// What a parameter policy observes: the laser scan and the local goal direction.
#[derive(Clone, Debug, PartialEq)]
pub struct NavObservation<'a> {
    pub ranges: &'a [f32],
    /// Local goal direction g, rad, robot frame (spec §7).
    pub local_goal_direction: f64,
    /// Simulated time, s.
    pub time: f64,
    /// The robot's own velocity estimate (v m/s, w rad/s).
    pub velocity: Twist,
}

/// The phases of one controller period, reported to [`Navigator::step_with`]'s hook as each
/// one ends (a benchmark reads its clock there; the library itself never does).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    ScanProjection,
    LocalCostmap,
    GlobalCostmap,
    GlobalPlanner,
    Controller,
}

/// A classical planner whose parameters can be switched while it drives.
pub trait Planner {
    /// Starts a navigation task: the robot is where `obs.odom` says, the goal is the world's.
    fn reset(&mut self, world: &World, obs: &Observation);
    /// dynamic_reconfigure: adopt θ.
    fn set_params(&mut self, params: &ParamSet) -> Result<(), ParamError>;
    fn params(&self) -> &ParamSet;
    /// One 50 ms controller period; the command published, if any.
    fn step(&mut self, obs: &Observation) -> Option<Twist>;
    /// The local goal direction for the current plan.
    fn local_goal_direction(&self, obs: &Observation) -> f64;
}

/// move_base + navfn + TrajectoryPlannerROS in the robot's `odom` frame: it reads only the
/// scan and the odometry estimate (`Observation::odom`), never the true pose.
pub struct Navigator {
    pub move_base: MoveBase,
    laser: LaserConfig,
    beam_angles: Vec<f64>,
    odom_origin: Pose2,
    goal_world: [f64; 2],
    points: LaserPoints,
}

impl Navigator {
    pub fn new(cfg: NavConfig, params: &ParamSet, laser: &LaserConfig) -> Result<Navigator, ParamError> {
        Ok(Navigator {
            move_base: MoveBase::new(cfg, params)?,
            beam_angles: (0..laser.beams).map(|i| laser.beam_angle(i)).collect(),
            laser: laser.clone(),
            odom_origin: Pose2::new(0.0, 0.0, 0.0),
            goal_world: [0.0, 0.0],
            points: LaserPoints::default(),
        })
    }

    /// World pose → odom pose (where the estimate is exact; for drawings and tests).
    pub fn to_odom(&self, p: &Pose2) -> [f64; 3] {
        let q = appl_sim::odometry::world_to_frame(&self.odom_origin, p);
        [q.x, q.y, q.yaw]
    }

    /// Odom point → world point (for drawings).
    pub fn to_world(&self, p: [f64; 2]) -> [f64; 2] {
        self.odom_origin.transform(p)
    }

    fn project_scan(&mut self, obs: &Observation) {
        // tf's laser pose for the scan's stamp: where the robot believed it was then.
        let l = obs.odom.laser_pose;
        let lp = [l.x, l.y, l.yaw];
        self.points.origin = [lp[0], lp[1]];
        self.points.points.clear();
        let (lo, hi) = (self.laser.range_min as f32, self.laser.range_max as f32);
        for (r, a) in obs.scan.ranges.iter().zip(&self.beam_angles) {
            // laser_geometry keeps finite returns inside the scan's range window.
            if r.is_finite() && *r >= lo && *r < hi {
                let (s, c) = (lp[2] + a).sin_cos();
                let r = *r as f64;
                self.points.points.push([lp[0] + r * c, lp[1] + r * s]);
            }
        }
    }

    /// The goal status of move_base.
    pub fn goal_status(&self) -> GoalStatus {
        self.move_base.goal_status()
    }

    /// [`Planner::step`], calling `hook` at the end of each phase.
    pub fn step_with(&mut self, obs: &Observation, hook: &mut dyn FnMut(Phase)) -> Option<Twist> {
        self.project_scan(obs);
        hook(Phase::ScanProjection);
        let o = &obs.odom;
        let sensing = Sensing {
            pose: [o.pose.x, o.pose.y, o.pose.yaw],
            vel: Vel { x: o.twist.vx, y: o.twist.vy, th: o.twist.w },
            scan: &self.points,
        };
        let mb = &mut self.move_base;
        mb.update_local_costmap(&sensing);
        hook(Phase::LocalCostmap);
        mb.update_global_costmap(&sensing);
        hook(Phase::GlobalCostmap);
        mb.planner_phase(&sensing);
        hook(Phase::GlobalPlanner);
        let cmd = mb.control_phase(&sensing);
        hook(Phase::Controller);
        cmd.map(|t| Twist::new(t.v, t.w))
    }
}

impl Planner for Navigator {
    fn reset(&mut self, world: &World, obs: &Observation) {
        let params = self.move_base.params().clone();
        let cfg = self.move_base.config().clone();
        self.move_base = MoveBase::new(cfg, &params).expect("parameters were validated before");
        self.odom_origin = obs.odom.origin;
        self.goal_world = world.protocol.goal;
        let g = self.to_odom(&Pose2::new(world.protocol.goal[0], world.protocol.goal[1], 0.0));
        // BARN's run.py sends the goal with identity orientation in the world frame.
        self.move_base.set_goal([g[0], g[1], g[2]]);
    }

    fn set_params(&mut self, params: &ParamSet) -> Result<(), ParamError> {
        self.move_base.set_params(params)
    }

    fn params(&self) -> &ParamSet {
        self.move_base.params()
    }

    fn step(&mut self, obs: &Observation) -> Option<Twist> {
        self.step_with(obs, &mut |_| {})
    }

    fn local_goal_direction(&self, obs: &Observation) -> f64 {
        let p = obs.odom.pose;
        let pose = [p.x, p.y, p.yaw];
        let g = self.to_odom(&Pose2::new(self.goal_world[0], self.goal_world[1], 0.0));
        local_goal_direction(self.move_base.latest_plan(), pose, [g[0], g[1]])
    }
}

fn sample(obs: &Observation, params: &ParamSet) -> TraceSample {
    TraceSample { theta: Some(params.values.to_vec()), ..TraceSample::from_observation(obs, Some(params.name.clone())) }
}

/// How often a parameter policy is asked for θ: every 20 controller periods (1 Hz).
pub const PARAM_PERIOD_TICKS: u64 = 20;

/// The outcome of one episode.
#[derive(Clone, Debug)]
pub struct EpisodeOutcome {
    pub record: EpisodeRecord,
    pub trace: Option<Trace>,
    /// Controller periods simulated.
    pub ticks: u64,
}

/// An episode in progress, advanced one parameter period (1 s) at a time so that a policy can
/// be asked for θ between periods. The simulator and planner are passed to every call rather
/// than held, so a learner can keep many of these alive across its collection rounds.
#[derive(Clone, Debug)]
pub struct Drive {
    obs: Observation,
    ticks: u64,
    trace: Option<Trace>,
}

impl Drive {
    /// Resets `sim` and `planner` for `world` and starts the clock.
    pub fn start(
        world: &World,
        sim: &mut Sim,
        planner: &mut dyn Planner,
        seed: u64,
        method: &str,
        record_trace: bool,
    ) -> Drive {
        let obs = sim.reset(world, seed);
        planner.reset(world, &obs);
        let trace = record_trace.then(|| Trace {
            world: world.name.clone(),
            seed,
            method: method.to_string(),
            ..Trace::default()
        });
        Drive { obs, ticks: 0, trace }
    }

    /// What the parameter policy sees now.
    pub fn observation<'s>(&'s self, planner: &dyn Planner) -> NavObservation<'s> {
        NavObservation {
            ranges: &self.obs.scan.ranges,
            local_goal_direction: planner.local_goal_direction(&self.obs),
            time: self.obs.time,
            velocity: Twist::new(self.obs.odom.twist.vx, self.obs.odom.twist.w),
        }
    }

    /// The latest observation of the simulator (pose, velocity, scan).
    pub fn latest(&self) -> &Observation {
        &self.obs
    }

    /// Controller periods simulated so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Runs [`PARAM_PERIOD_TICKS`] controller periods, or fewer if the episode ends first.
    /// Returns whether the episode has ended.
    pub fn run_period(&mut self, sim: &mut Sim, planner: &mut dyn Planner) -> bool {
        self.run_ticks(sim, planner, PARAM_PERIOD_TICKS)
    }

    /// Runs `ticks` controller periods, or fewer if the episode ends first. Returns whether the
    /// episode has ended.
    pub fn run_ticks(&mut self, sim: &mut Sim, planner: &mut dyn Planner, ticks: u64) -> bool {
        for _ in 0..ticks {
            if sim.status().is_done() {
                break;
            }
            if let Some(t) = self.trace.as_mut() {
                t.samples.push(sample(&self.obs, planner.params()));
            }
            let cmd = planner.step(&self.obs);
            self.obs = sim.step(cmd).observation;
            self.ticks += 1;
        }
        sim.status().is_done()
    }

    /// The episode's record (and trace), once [`Drive::run_period`] has reported the end.
    pub fn finish(mut self, sim: &Sim, planner: &dyn Planner) -> EpisodeOutcome {
        let record = sim.record();
        if let Some(t) = self.trace.as_mut() {
            t.samples.push(sample(&self.obs, planner.params()));
            t.record = Some(record.clone());
        }
        EpisodeOutcome { record, trace: self.trace, ticks: self.ticks }
    }
}

/// Drives one episode: reset, then per tick `planner.step` → `sim.step`, asking `choose` for θ
/// at 1 Hz (from t = 0). `choose` returning `None` keeps the current θ.
pub fn run_episode(
    world: &World,
    sim: &mut Sim,
    planner: &mut dyn Planner,
    seed: u64,
    method: &str,
    record_trace: bool,
    choose: &mut dyn FnMut(&NavObservation) -> Option<ParamSet>,
) -> Result<EpisodeOutcome, ParamError> {
    let mut drive = Drive::start(world, sim, planner, seed, method, record_trace);
    while !sim.status().is_done() {
        if let Some(theta) = choose(&drive.observation(planner)) {
            planner.set_params(&theta)?;
        }
        drive.run_period(sim, planner);
    }
    Ok(drive.finish(sim, planner))
}
