//! The 1 Hz decision: the latest scan, plan and odometry → x → θ from a model loaded as
//! `appl run --policy DIR` loads it ([`appl_episodes::Chooser::load_policy`]). Any bad input is
//! a typed error and leaves the last good θ as it was.

use crate::observe::{self, ObserveError, OdomInput, PlanInput};
use crate::scan::{self, ScanError, ScanInput};
use appl_learn::policy::Deployed;
use appl_nav::navigator::NavObservation;
use appl_nav::params::{ParamError, ParamSet};
use appl_sim::{LaserConfig, Twist};
use appl_world::seed::StreamRng;

/// The latest message of each topic and how old it is (s, by the receiver's clock).
#[derive(Clone, Debug)]
pub struct Inputs<'a> {
    pub scan: Option<(ScanInput<'a>, f64)>,
    pub plan: Option<(PlanInput<'a>, f64)>,
    pub odom: Option<(OdomInput<'a>, f64)>,
    /// Seconds since the node started (the observation's time).
    pub time: f64,
}

/// Why no θ was decided this period.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DecideError {
    #[error("no {0} received yet")]
    Missing(&'static str),
    #[error("the last {topic} is {age_s:.1} s old (stale after {limit_s} s)")]
    Stale { topic: &'static str, age_s: f64, limit_s: f64 },
    #[error("bad scan: {0}")]
    Scan(#[from] ScanError),
    #[error("bad plan or odometry: {0}")]
    Observe(#[from] ObserveError),
    #[error("the model failed: {0}")]
    Policy(String),
    #[error("the model chose an invalid θ: {0}")]
    Theta(#[from] ParamError),
}

impl DecideError {
    /// A short name for the kind of failure, so a caller can log each kind once.
    pub fn kind(&self) -> &'static str {
        match self {
            DecideError::Missing(t) => t,
            DecideError::Stale { topic, .. } => topic,
            DecideError::Scan(ScanError::NotANumber { .. }) => "scan-nan",
            DecideError::Scan(ScanError::WrongSize { .. }) => "scan-size",
            DecideError::Scan(_) => "scan",
            DecideError::Observe(ObserveError::EmptyPlan) => "plan-empty",
            DecideError::Observe(_) => "plan-odom",
            DecideError::Policy(_) => "policy",
            DecideError::Theta(_) => "theta",
        }
    }
}

/// A deployed model with the state the 1 Hz loop needs.
pub struct Decider {
    deployed: Deployed,
    rng: StreamRng,
    target: Vec<f64>,
    stale_after_s: f64,
    last_good: ParamSet,
}

impl Decider {
    /// `seed` feeds continuous APPLE's sampling (`--deploy sample`); `laser` is the geometry the
    /// model was trained with.
    pub fn new(deployed: Deployed, seed: u64, laser: &LaserConfig, stale_after_s: f64) -> Decider {
        let last_good = deployed.library[0].clone();
        Decider {
            deployed,
            rng: appl_episodes::deploy_rng(seed),
            target: scan::target_angles(laser),
            stale_after_s,
            last_good,
        }
    }

    /// The model's name.
    pub fn name(&self) -> &str {
        &self.deployed.name
    }

    /// The θ in force: the last one decided, or the model's first library entry before that.
    pub fn last_good(&self) -> &ParamSet {
        &self.last_good
    }

    /// One decision. On success θ becomes the last good one.
    pub fn decide(&mut self, inputs: &Inputs) -> Result<ParamSet, DecideError> {
        let observed = observe(inputs, &self.target, self.stale_after_s)?;
        let theta =
            self.deployed.decide(&observed.nav(), &mut self.rng).map_err(|e| DecideError::Policy(e.to_string()))?;
        theta.validate()?;
        self.last_good = theta.clone();
        Ok(theta)
    }
}

/// What the robot's inputs say now, as the simulator would have observed it.
#[derive(Clone, Debug, PartialEq)]
pub struct Observed {
    /// The scan resampled onto the model's beams.
    pub ranges: Vec<f32>,
    /// Local goal direction g, rad.
    pub g: f64,
    /// Odometry pose (x, y, yaw) in the plan's frame.
    pub pose: [f64; 3],
    pub velocity: Twist,
    /// Seconds since the node started.
    pub time: f64,
}

impl Observed {
    /// The observation a model decides from.
    pub fn nav(&self) -> NavObservation<'_> {
        observe::nav_observation(&self.ranges, self.g, self.velocity, self.time)
    }
}

/// The latest scan, plan and odometry checked (present, fresh, well-formed) and turned into
/// an observation on the beams `target`; the first thing wrong is the error.
pub fn observe(inputs: &Inputs, target: &[f64], stale_after_s: f64) -> Result<Observed, DecideError> {
    let fresh = |topic: &'static str, age_s: f64| {
        if age_s > stale_after_s { Err(DecideError::Stale { topic, age_s, limit_s: stale_after_s }) } else { Ok(()) }
    };
    let (scan_msg, age) = inputs.scan.as_ref().ok_or(DecideError::Missing("scan"))?;
    fresh("scan", *age)?;
    let (plan, age) = inputs.plan.as_ref().ok_or(DecideError::Missing("plan"))?;
    fresh("plan", *age)?;
    let (odom, age) = inputs.odom.as_ref().ok_or(DecideError::Missing("odometry"))?;
    fresh("odometry", *age)?;
    let ranges = scan::resample(scan_msg, target)?;
    let g = observe::local_goal_direction(plan, odom)?;
    let (pose, velocity) = observe::odom_state(odom)?;
    Ok(Observed { ranges, g, pose, velocity, time: inputs.time })
}
