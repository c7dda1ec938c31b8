//! move_base (spec §4): the planner thread, the 20 Hz control cycle, patience timeouts and the
//! recovery behaviours, run in the deterministic tick order of spec §8.
//!
//! One [`MoveBase::tick`] is one 50 ms controller period: update the costmaps that are due from the
//! newest scan, run navfn if the planner is due, run `executeCycle` (or the running recovery), and
//! return what was published on `cmd_vel` (possibly nothing).

use crate::costmap::{footprint_radii, pad_footprint};
use crate::layers::{CostmapConfig, LaserPoints, LayeredCostmap};
use crate::navfn::{NavFn, PlanPose};
use crate::params::ParamSet;
use crate::trajectory::{LocalPlanner, PlannerConfig, Vel, footprint_cost};
use appl_world::geometry::wrap_angle;
use serde::{Deserialize, Serialize};

/// Everything configurable about the stack. Defaults: the BARN Jackal (`jackal_helper` configs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavConfig {
    pub local_costmap: CostmapConfig,
    pub global_costmap: CostmapConfig,
    pub planner: PlannerConfig,
    /// Unpadded footprint polygon, m (Jackal: ±0.21 × ±0.165).
    pub footprint: Vec<[f64; 2]>,
    pub footprint_padding: f64,
    pub controller_frequency: f64,
    pub planner_frequency: f64,
    pub planner_patience: f64,
    pub controller_patience: f64,
    /// 0 disables the oscillation timeout (Jackal).
    pub oscillation_timeout: f64,
    pub oscillation_distance: f64,
    pub recovery_behavior_enabled: bool,
    pub clearing_rotation_allowed: bool,
    pub conservative_reset_dist: f64,
    /// move_base's own `circumscribed_radius` (aggressive reset uses 4× it).
    pub circumscribed_radius: f64,
    /// **[quirk]** The Jackal names its layer `obstacles_layer`, so the default clearing recoveries
    /// (which look for `obstacles`) clear nothing. `true` makes them clear the obstacle layer.
    pub clearing_recoveries_clear: bool,
    /// **[quirk]** A new plan clears TrajectoryPlannerROS's goal flag before move_base checks it
    /// (spec §4.4); `true` checks the goal first.
    pub goal_check_before_new_plan: bool,
    /// Ticks between a plan being computed and the controller receiving it (0 or 1).
    pub planner_latency_ticks: u32,
    /// rotate_recovery's own settings (read once from TrajectoryPlannerROS's namespace).
    pub rotate_recovery: RotateRecoveryConfig,
    /// Switch off the exact speed-ups (navfn plan reuse and incremental cost translation, lazy
    /// distance fields) to run the straightforward computation; results are identical (tested).
    pub reference_mode: bool,
    /// `faithful` (default): the stack exact to the spec. `fast`: departures that keep how the
    /// robot drives, accepted by `appl fidelity`'s statistical comparison (see [`Tier`]).
    pub tier: Tier,
}

/// Which navigation tier runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Tier {
    /// Exact to the spec and its equivalence tests: deployment and every evaluation.
    #[default]
    Faithful,
    /// For training: navfn plans on the window of the global costmap that holds what the robot
    /// has seen, the robot and the goal, plus [`FAST_TIER_NAVFN_MARGIN`]
    /// ([`crate::navfn_window`]), its wavefront focused toward the goal
    /// ([`FAST_TIER_NAVFN_FOCUS`]); rollouts check the footprint at every [`FAST_TIER_ROLLOUT_STRIDE`]-th step
    /// ([`crate::trajectory::TrajectoryPlanner::collision_stride`]).
    Fast,
}

/// The fast tier's margin around what navfn must cover, m.
pub const FAST_TIER_NAVFN_MARGIN: f64 = 1.0;

/// The fast tier orders navfn's wavefront by potential plus this fraction of a free cell's cost
/// per cell of straight-line distance to the goal ([`crate::navfn::NavFn::focus`]). 0.5 halves
/// the cell updates (35 545 → 18 626 per propagation, `appl bench --tier fast`); 0.95 saves more
/// (15 603) but moved Default's times on 22 % of the test worlds (θ1, 10 runs, per-world Welch
/// p < 0.05) where 0.5 moved them on 8 % and the unfocused fast tier on 6 %.
pub const FAST_TIER_NAVFN_FOCUS: f32 = 0.5;

/// The fast tier checks the footprint at every this many rollout steps (and the last): steps
/// are `sim_granularity` (0.017 m) apart, three to a 0.05 m cell, so the footprint's cells
/// barely change from one step to the next.
pub const FAST_TIER_ROLLOUT_STRIDE: usize = 2;

impl Tier {
    pub fn name(self) -> &'static str {
        match self {
            Tier::Faithful => "faithful",
            Tier::Fast => "fast",
        }
    }
}

/// rotate_recovery parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RotateRecoveryConfig {
    pub sim_granularity: f64,
    pub acc_lim_theta: f64,
    pub max_rotational_vel: f64,
    pub min_rotational_vel: f64,
    pub tolerance: f64,
}

impl Default for RotateRecoveryConfig {
    fn default() -> Self {
        Self {
            sim_granularity: 0.017,
            acc_lim_theta: 20.0,
            max_rotational_vel: 1.57,
            min_rotational_vel: 0.314,
            tolerance: 0.157,
        }
    }
}

impl Default for NavConfig {
    fn default() -> Self {
        Self {
            local_costmap: CostmapConfig::jackal_local(),
            global_costmap: CostmapConfig::jackal_global(),
            planner: PlannerConfig::default(),
            footprint: vec![[-0.21, -0.165], [-0.21, 0.165], [0.21, 0.165], [0.21, -0.165]],
            footprint_padding: 0.1,
            controller_frequency: 20.0,
            planner_frequency: 20.0,
            planner_patience: 5.0,
            controller_patience: 15.0,
            oscillation_timeout: 0.0,
            oscillation_distance: 0.5,
            recovery_behavior_enabled: true,
            clearing_rotation_allowed: true,
            conservative_reset_dist: 3.0,
            circumscribed_radius: 0.46,
            clearing_recoveries_clear: false,
            goal_check_before_new_plan: false,
            planner_latency_ticks: 0,
            rotate_recovery: RotateRecoveryConfig::default(),
            reference_mode: false,
            tier: Tier::Faithful,
        }
    }
}

/// move_base's state machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum State {
    Planning,
    Controlling,
    Clearing,
}

/// Why recoveries were triggered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Trigger {
    Planning,
    Controlling,
    Oscillation,
}

/// The goal's fate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalStatus {
    Active,
    Succeeded,
    /// No valid plan / control within patience after all recoveries.
    Aborted,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Recovery {
    ConservativeReset,
    Rotate,
    AggressiveReset,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct RotateState {
    start: f64,
    current: f64,
    got_180: bool,
}

/// What the robot software reads from the simulator each tick (the `odom` frame).
#[derive(Clone, Debug, PartialEq)]
pub struct Sensing<'a> {
    /// Robot pose in `odom` (x, y, yaw).
    pub pose: [f64; 3],
    /// Odometry velocity.
    pub vel: Vel,
    /// The newest scan, projected into `odom`.
    pub scan: &'a LaserPoints,
}

/// The navigation stack: both costmaps, navfn, TrajectoryPlannerROS and move_base.
pub struct MoveBase {
    cfg: NavConfig,
    pub local: LayeredCostmap,
    pub global: LayeredCostmap,
    navfn: NavFn,
    /// The fast tier's global planner (`None`: the faithful navfn).
    windowed: Option<crate::navfn_window::WindowedNavFn>,
    pub local_planner: LocalPlanner,
    goal: PlanPose,
    tick: u64,
    state: State,
    trigger: Trigger,
    recovery_index: usize,
    recoveries: Vec<Recovery>,
    run_planner: bool,
    planner_wake_tick: u64,
    new_plan: bool,
    /// The newest navfn plan and the tick it becomes visible to the controller.
    latest_plan: Vec<PlanPose>,
    latest_plan_ready_tick: u64,
    last_valid_plan: f64,
    last_valid_control: f64,
    last_oscillation_reset: f64,
    oscillation_pose: [f64; 2],
    rotate: Option<RotateState>,
    goal_status: GoalStatus,
    /// A zero velocity the planner thread published this tick (patience ran out).
    planner_published: Option<vel::Twist2>,
    params: ParamSet,
    /// Plans computed and failed, for statistics.
    pub plans_made: u64,
    pub plans_failed: u64,
    /// New plans that pass a known obstacle on the other side than the plan before them
    /// ([`crate::plan_switch`]); counted only, never acted on.
    pub plan_switches: u64,
    pub recoveries_run: u64,
}

impl MoveBase {
    /// Builds the stack with parameter set θ applied.
    pub fn new(cfg: NavConfig, params: &ParamSet) -> Result<MoveBase, crate::params::ParamError> {
        params.validate()?;
        let padded = pad_footprint(&cfg.footprint, cfg.footprint_padding);
        let (r_in, _) = footprint_radii(&padded);
        let local = LayeredCostmap::new(cfg.local_costmap.clone(), padded.clone(), r_in);
        let global = LayeredCostmap::new(cfg.global_costmap.clone(), padded.clone(), r_in);
        let mut local_planner = LocalPlanner::new(cfg.planner.clone(), padded, cfg.local_costmap.resolution);
        let mut navfn = NavFn::new();
        let windowed = (cfg.tier == Tier::Fast).then(|| {
            let margin = (FAST_TIER_NAVFN_MARGIN / cfg.global_costmap.resolution).ceil() as usize;
            crate::navfn_window::WindowedNavFn::new(margin, FAST_TIER_NAVFN_FOCUS)
        });
        if cfg.tier == Tier::Fast {
            local_planner.tp.collision_stride = FAST_TIER_ROLLOUT_STRIDE;
        }
        if cfg.reference_mode {
            navfn.reference = true;
            local_planner.tp.grid_evaluation = crate::mapgrid::Evaluation::Eager;
            local_planner.tp.use_clearance = false;
            local_planner.tp.use_outline_cache = false;
            local_planner.tp.bound_rollouts = false;
        }
        let mut recoveries = vec![Recovery::ConservativeReset];
        if cfg.clearing_rotation_allowed {
            recoveries.push(Recovery::Rotate);
        }
        recoveries.push(Recovery::AggressiveReset);
        if cfg.clearing_rotation_allowed {
            recoveries.push(Recovery::Rotate);
        }
        let mut mb = MoveBase {
            local,
            global,
            navfn,
            windowed,
            local_planner,
            goal: [0.0; 3],
            tick: 0,
            state: State::Planning,
            trigger: Trigger::Planning,
            recovery_index: 0,
            recoveries,
            run_planner: false,
            planner_wake_tick: 0,
            new_plan: false,
            latest_plan: vec![],
            latest_plan_ready_tick: 0,
            last_valid_plan: 0.0,
            last_valid_control: 0.0,
            last_oscillation_reset: 0.0,
            oscillation_pose: [0.0; 2],
            rotate: None,
            goal_status: GoalStatus::Active,
            planner_published: None,
            params: params.clone(),
            plans_made: 0,
            plans_failed: 0,
            plan_switches: 0,
            recoveries_run: 0,
            cfg,
        };
        mb.set_params(params)?;
        Ok(mb)
    }

    pub fn config(&self) -> &NavConfig {
        &self.cfg
    }
    pub fn state(&self) -> State {
        self.state
    }
    pub fn goal_status(&self) -> GoalStatus {
        self.goal_status
    }
    /// The entry of the recovery list that the next CLEARING runs (spec §4.5).
    pub fn recovery_index(&self) -> usize {
        self.recovery_index
    }
    /// Why the latest recoveries were triggered.
    pub fn trigger(&self) -> Trigger {
        self.trigger
    }
    pub fn params(&self) -> &ParamSet {
        &self.params
    }
    /// navfn's work counters (plans reused, propagations, cell updates).
    pub fn navfn_stats(&self) -> crate::navfn::NavFnStats {
        self.windowed.as_ref().map_or(self.navfn.stats, |w| w.stats())
    }

    /// The newest navfn plan (odom frame).
    pub fn latest_plan(&self) -> &[PlanPose] {
        &self.latest_plan
    }
    fn now(&self) -> f64 {
        self.tick as f64 / self.cfg.controller_frequency
    }

    /// Applies θ as dynamic_reconfigure would: the TrajectoryPlanner fields (sample counts
    /// truncated, as the Python client's `int()` does; `min_vel_theta = −max_vel_theta`), the
    /// goal flag cleared as `reconfigureCB` does, and the inflation radius of both costmaps (which
    /// re-inflates them on their next update).
    pub fn set_params(&mut self, params: &ParamSet) -> Result<(), crate::params::ParamError> {
        params.validate()?;
        let v = &params.values;
        let mut pc = self.local_planner.tp.cfg.clone();
        pc.max_vel_x = v[0];
        pc.max_vel_theta = v[1];
        pc.min_vel_theta = -v[1];
        pc.vx_samples = v[2].trunc() as usize;
        pc.vtheta_samples = v[3].trunc() as usize;
        pc.occdist_scale = v[4];
        pc.path_distance_bias = v[5];
        pc.goal_distance_bias = v[6];
        let res = self.local.master().resolution();
        self.local_planner.tp.reconfigure(pc, res);
        self.local_planner.clear_reached_goal();
        self.local.set_inflation_radius(v[7]);
        self.global.set_inflation_radius(v[7]);
        self.params = params.clone();
        Ok(())
    }

    /// A new goal (odom frame): zero velocity, wake the planner, reset the clocks.
    pub fn set_goal(&mut self, goal: PlanPose) -> Option<vel::Twist2> {
        self.goal = goal;
        self.state = State::Planning;
        self.recovery_index = 0;
        self.trigger = Trigger::Planning;
        self.run_planner = true;
        self.planner_wake_tick = self.tick;
        let now = self.now();
        self.last_valid_control = now;
        self.last_valid_plan = now;
        self.last_oscillation_reset = now;
        self.goal_status = GoalStatus::Active;
        self.rotate = None;
        Some(vel::Twist2::ZERO)
    }

    /// One controller period in the order of spec §8. Returns the command published this
    /// period, if any. The phases are public so a benchmark can time them one by one.
    pub fn tick(&mut self, s: &Sensing) -> Option<vel::Twist2> {
        self.update_local_costmap(s);
        self.update_global_costmap(s);
        self.planner_phase(s);
        self.control_phase(s)
    }

    fn due(&self, freq: f64) -> bool {
        let period = (self.cfg.controller_frequency / freq).round().max(1.0) as u64;
        self.tick.is_multiple_of(period)
    }

    /// Phase 2a: the local costmap's update loop, when due.
    pub fn update_local_costmap(&mut self, s: &Sensing) {
        if self.due(self.local.config().update_frequency) {
            self.local.update(s.pose, s.scan);
        }
    }

    /// Phase 2b: the global costmap's update loop, when due.
    pub fn update_global_costmap(&mut self, s: &Sensing) {
        if self.due(self.global.config().update_frequency) {
            self.global.update(s.pose, s.scan);
        }
    }

    /// Phase 3: the planner thread, when running and due.
    pub fn planner_phase(&mut self, s: &Sensing) {
        if self.goal_status == GoalStatus::Active && self.run_planner && self.tick >= self.planner_wake_tick {
            self.plan_once(s.pose);
        }
    }

    /// Phases 4–5: `executeCycle`, or the running recovery; ends the tick.
    pub fn control_phase(&mut self, s: &Sensing) -> Option<vel::Twist2> {
        let from_planner = self.planner_published.take();
        let cmd = if self.goal_status != GoalStatus::Active {
            None
        } else if self.rotate.is_some() {
            self.rotate_step(s)
        } else {
            self.execute_cycle(s)
        };
        self.tick += 1;
        // The controller publishes after the planner thread within a tick: the later one wins.
        cmd.or(from_planner)
    }

    fn plan_once(&mut self, pose: [f64; 3]) {
        let changed = self.global.take_dirty();
        let robot = [pose[0], pose[1]];
        let result = match &mut self.windowed {
            Some(w) => w.make_plan(self.global.master_mut(), changed, robot, self.goal),
            None => self.navfn.make_plan(self.global.master_mut(), changed, robot, self.goal),
        };
        match result {
            Ok(plan) if !plan.is_empty() => {
                self.plans_made += 1;
                if crate::plan_switch::plans_enclose_obstacle(self.global.master(), &self.latest_plan, &plan) {
                    self.plan_switches += 1;
                }
                self.latest_plan = plan;
                self.latest_plan_ready_tick = self.tick + self.cfg.planner_latency_ticks as u64;
                self.last_valid_plan = self.now();
                self.new_plan = true;
                if self.run_planner {
                    self.state = State::Controlling;
                }
                if self.cfg.planner_frequency <= 0.0 {
                    self.run_planner = false;
                }
            }
            _ => {
                self.plans_failed += 1;
                if self.state == State::Planning
                    && self.run_planner
                    && self.now() > self.last_valid_plan + self.cfg.planner_patience
                {
                    self.state = State::Clearing;
                    self.run_planner = false;
                    self.trigger = Trigger::Planning;
                    self.planner_published = Some(vel::Twist2::ZERO);
                }
            }
        }
        if self.cfg.planner_frequency > 0.0 {
            let period = (self.cfg.controller_frequency / self.cfg.planner_frequency).round().max(1.0) as u64;
            self.planner_wake_tick = self.tick + period;
        }
    }

    fn execute_cycle(&mut self, s: &Sensing) -> Option<vel::Twist2> {
        let now = self.now();
        let pos = [s.pose[0], s.pose[1]];
        if (pos[0] - self.oscillation_pose[0]).hypot(pos[1] - self.oscillation_pose[1]) >= self.cfg.oscillation_distance
        {
            self.last_oscillation_reset = now;
            self.oscillation_pose = pos;
            if self.trigger == Trigger::Oscillation {
                self.recovery_index = 0;
            }
        }
        if self.cfg.goal_check_before_new_plan
            && self.state == State::Controlling
            && self.local_planner.is_goal_reached()
        {
            return self.succeed();
        }
        if self.new_plan && self.tick >= self.latest_plan_ready_tick {
            self.new_plan = false;
            let plan = self.latest_plan.clone();
            self.local_planner.set_plan(&plan);
            if self.trigger == Trigger::Planning {
                self.recovery_index = 0;
            }
        }
        let mut published = None;
        match self.state {
            State::Planning => {
                self.run_planner = true;
                self.planner_wake_tick = self.tick + 1;
            }
            State::Controlling => {
                if self.local_planner.is_goal_reached() {
                    return self.succeed();
                }
                if self.cfg.oscillation_timeout > 0.0
                    && now > self.last_oscillation_reset + self.cfg.oscillation_timeout
                {
                    // move_base publishes zero here, but the computation below still runs and
                    // publishes after it this cycle.
                    self.state = State::Clearing;
                    self.trigger = Trigger::Oscillation;
                }
                let cmd = self.local_planner.compute_velocity_commands(self.local.master(), s.pose, s.vel);
                if cmd.ok {
                    self.last_valid_control = now;
                    published = Some(vel::Twist2 { v: cmd.vel.x, w: cmd.vel.th });
                    if self.trigger == Trigger::Controlling {
                        self.recovery_index = 0;
                    }
                } else if now > self.last_valid_control + self.cfg.controller_patience {
                    published = Some(vel::Twist2::ZERO);
                    self.state = State::Clearing;
                    self.trigger = Trigger::Controlling;
                } else {
                    self.last_valid_plan = now;
                    self.state = State::Planning;
                    published = Some(vel::Twist2::ZERO);
                    self.run_planner = true;
                    self.planner_wake_tick = self.tick + 1;
                }
            }
            State::Clearing => {
                if self.cfg.recovery_behavior_enabled && self.recovery_index < self.recoveries.len() {
                    self.recoveries_run += 1;
                    match self.recoveries[self.recovery_index] {
                        Recovery::ConservativeReset => self.clear_costmaps(s.pose, self.cfg.conservative_reset_dist),
                        Recovery::AggressiveReset => self.clear_costmaps(s.pose, 4.0 * self.cfg.circumscribed_radius),
                        Recovery::Rotate => {
                            self.rotate = Some(RotateState { start: s.pose[2], current: s.pose[2], got_180: false });
                            return self.rotate_step(s);
                        }
                    }
                    self.finish_recovery();
                } else {
                    self.goal_status = GoalStatus::Aborted;
                    self.reset_state();
                    return Some(vel::Twist2::ZERO);
                }
            }
        }
        published
    }

    fn succeed(&mut self) -> Option<vel::Twist2> {
        self.goal_status = GoalStatus::Succeeded;
        self.reset_state();
        Some(vel::Twist2::ZERO)
    }

    fn reset_state(&mut self) {
        self.state = State::Planning;
        self.recovery_index = 0;
        self.trigger = Trigger::Planning;
        self.run_planner = false;
    }

    fn finish_recovery(&mut self) {
        let now = self.now();
        self.last_oscillation_reset = now;
        self.last_valid_plan = now;
        self.state = State::Planning;
        self.recovery_index += 1;
    }

    fn clear_costmaps(&mut self, pose: [f64; 3], reset_distance: f64) {
        if self.cfg.clearing_recoveries_clear {
            self.local.obstacles_mut().clear_outside([pose[0], pose[1]], reset_distance);
            self.global.obstacles_mut().clear_outside([pose[0], pose[1]], reset_distance);
        }
    }

    /// One iteration of rotate_recovery's 20 Hz loop.
    fn rotate_step(&mut self, s: &Sensing) -> Option<vel::Twist2> {
        let rc = self.cfg.rotate_recovery.clone();
        let mut st = self.rotate.expect("rotating");
        if st.got_180 && wrap_angle(st.start - st.current).abs() <= rc.tolerance {
            self.rotate = None;
            self.finish_recovery();
            return None;
        }
        st.current = s.pose[2];
        let dist_left = if !st.got_180 {
            let to_180 = wrap_angle(st.start + std::f64::consts::PI - st.current).abs();
            if to_180 < rc.tolerance {
                st.got_180 = true;
            }
            std::f64::consts::PI + to_180
        } else {
            wrap_angle(st.start - st.current).abs()
        };
        self.rotate = Some(st);
        let mut sim_angle = 0.0;
        while sim_angle < dist_left {
            let th = st.current + sim_angle;
            if footprint_cost(self.local.master(), self.local.footprint(), s.pose[0], s.pose[1], th) < 0.0 {
                // "can't rotate in place because there is a potential collision": give up.
                self.rotate = None;
                self.finish_recovery();
                return None;
            }
            sim_angle += rc.sim_granularity;
        }
        let w = (2.0 * rc.acc_lim_theta * dist_left).sqrt().max(rc.min_rotational_vel).min(rc.max_rotational_vel);
        Some(vel::Twist2 { v: 0.0, w })
    }
}

/// Commands as move_base publishes them.
pub mod vel {
    /// A `cmd_vel` twist: forward m/s, yaw rate rad/s.
    #[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
    pub struct Twist2 {
        pub v: f64,
        pub w: f64,
    }
    impl Twist2 {
        pub const ZERO: Twist2 = Twist2 { v: 0.0, w: 0.0 };
    }
}
