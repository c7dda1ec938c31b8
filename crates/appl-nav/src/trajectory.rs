//! base_local_planner's TrajectoryPlanner with `dwa: true`, and the TrajectoryPlannerROS wrapper
//! around it (spec §3.1–§3.2). This is the local planner APPLE tunes.

use crate::costmap::{Costmap2D, LETHAL, NO_INFORMATION, column_fill, footprint_radii, line_cells, oriented_footprint};
use crate::mapgrid::MapGrid;
use crate::navfn::PlanPose;
use appl_world::geometry::wrap_angle;
use serde::{Deserialize, Serialize};

/// Parameters in force for the Jackal (spec §3.2.1). The APPLE parameters are overwritten at
/// 1 Hz through [`TrajectoryPlanner::reconfigure`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    pub acc_lim_x: f64,
    pub acc_lim_y: f64,
    pub acc_lim_theta: f64,
    pub max_vel_x: f64,
    pub min_vel_x: f64,
    pub max_vel_theta: f64,
    pub min_vel_theta: f64,
    pub min_in_place_vel_theta: f64,
    /// `escape_vel`, m/s (negative: backwards).
    pub escape_vel: f64,
    pub sim_time: f64,
    pub sim_granularity: f64,
    pub angular_sim_granularity: f64,
    pub vx_samples: usize,
    pub vtheta_samples: usize,
    pub path_distance_bias: f64,
    pub goal_distance_bias: f64,
    pub occdist_scale: f64,
    pub heading_lookahead: f64,
    pub oscillation_reset_dist: f64,
    pub escape_reset_dist: f64,
    pub escape_reset_theta: f64,
    /// **[ambiguous]** whether `meter_scoring` multiplies the path and goal weights (not the
    /// obstacle weight) by the resolution after each reconfigure (spec §3.2.11: the member is never
    /// initialised). Default **false**, calibrated: applied, the obstacle term outweighs progress
    /// 20× and Default DWA spins in place before ordinary BARN gaps (worlds 0 and 2 time out),
    /// unlike every published Default DWA baseline; and the kinetic-era planner APPLE names
    /// (`pdist_scale`) scaled all three weights alike, which ranks rollouts exactly as "not applied".
    pub meter_scoring_applied: bool,
    /// `1 / controller_frequency`, s.
    pub sim_period: f64,
    pub xy_goal_tolerance: f64,
    pub yaw_goal_tolerance: f64,
    pub latch_xy_goal_tolerance: bool,
    pub prune_plan: bool,
    /// TrajectoryPlannerROS's init-time `max_rotational_vel`, used only by rotate-to-goal
    /// **[quirk]** (the Jackal does not set it: 1.0).
    pub max_rotational_vel: f64,
    pub rot_stopped_velocity: f64,
    pub trans_stopped_velocity: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            acc_lim_x: 10.0,
            acc_lim_y: 2.5,
            acc_lim_theta: 20.0,
            max_vel_x: 0.5,
            min_vel_x: 0.1,
            max_vel_theta: 1.57,
            min_vel_theta: -1.57,
            min_in_place_vel_theta: 0.314,
            escape_vel: -0.5,
            sim_time: 2.0,
            sim_granularity: 0.02,
            angular_sim_granularity: 0.02,
            vx_samples: 6,
            vtheta_samples: 20,
            path_distance_bias: 0.75,
            goal_distance_bias: 1.0,
            occdist_scale: 0.1,
            heading_lookahead: 0.325,
            oscillation_reset_dist: 0.05,
            escape_reset_dist: 0.1,
            escape_reset_theta: 0.1,
            meter_scoring_applied: false,
            sim_period: 0.05,
            xy_goal_tolerance: 0.25,
            yaw_goal_tolerance: 0.157,
            latch_xy_goal_tolerance: false,
            prune_plan: true,
            max_rotational_vel: 1.0,
            rot_stopped_velocity: 0.01,
            trans_stopped_velocity: 0.01,
        }
    }
}

/// One rollout: the sample velocity, its cost (negative: invalid) and its points.
#[derive(Debug, Default, PartialEq)]
pub struct Trajectory {
    pub xv: f64,
    pub thetav: f64,
    pub cost: f64,
    pub points: Vec<[f64; 3]>,
}

impl Clone for Trajectory {
    fn clone(&self) -> Self {
        Trajectory { xv: self.xv, thetav: self.thetav, cost: self.cost, points: self.points.clone() }
    }

    /// Reuses `self`'s allocation (the planner keeps its best rollout this way).
    fn clone_from(&mut self, other: &Self) {
        self.xv = other.xv;
        self.thetav = other.thetav;
        self.cost = other.cost;
        self.points.clone_from(&other.points);
    }
}

/// Velocity state `(vx, vy, ω)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vel {
    pub x: f64,
    pub y: f64,
    pub th: f64,
}

/// `TrajectoryPlanner`: sampling, rollouts, scoring, oscillation and escape state.
#[derive(Clone, Debug)]
pub struct TrajectoryPlanner {
    pub cfg: PlannerConfig,
    /// Weights in force after `reconfigure` (path/goal possibly × resolution).
    pdist: f64,
    gdist: f64,
    footprint: Vec<[f64; 2]>,
    path_map: MapGrid,
    goal_map: MapGrid,
    plan: Vec<PlanPose>,
    final_goal: Option<[f64; 2]>,
    rotating_left: bool,
    rotating_right: bool,
    stuck_left: bool,
    stuck_right: bool,
    prev: [f64; 2],
    escaping: bool,
    escape: [f64; 3],
    /// The rollouts of the last `find_best_path`, for tests and drawings (off by default).
    pub record_rollouts: bool,
    /// Focused (default), lazy or eager distance fields.
    pub grid_evaluation: crate::mapgrid::Evaluation,
    /// Skip the outline walk where no non-free cell is near (exact; off in reference mode).
    pub use_clearance: bool,
    /// One flag per 8 × 8 block of the local costmap: does it hold any non-free cell? Rebuilt by
    /// `find_best_path`.
    busy_blocks: Vec<bool>,
    blocks_nx: usize,
    blocks_for: (usize, usize),
    /// Cells within which every outline cell of the footprint lies, from the footprint centre.
    outline_reach: usize,
    /// Look outline walks up by vertex cells (exact; off = the straightforward walk every time).
    pub use_outline_cache: bool,
    outline_cache: OutlineCache,
    /// The fast tier's departure: score (footprint, cell cost, distances) every this many
    /// rollout steps and the last; 1 (faithful) scores every step.
    pub collision_stride: usize,
    /// Score only the rollouts whose lower bound can still beat the best (exact; off in
    /// reference mode and while recording rollouts).
    pub bound_rollouts: bool,
    /// Rollouts scored so far (`generate` calls), for tests and benchmarks.
    pub generated: u64,
    samples: Vec<(f64, f64)>,
    /// The candidates of [`Self::best_by_bounds`] and their last cells (kept for their
    /// allocations).
    bounds: std::collections::BinaryHeap<Candidate>,
    bound_ends: Vec<(usize, usize)>,
    pub rollouts: Vec<Trajectory>,
    scratch: Trajectory,
    headings: Headings,
}

impl TrajectoryPlanner {
    pub fn new(cfg: PlannerConfig, footprint: Vec<[f64; 2]>, resolution: f64) -> Self {
        let outline_reach = (footprint_radii(&footprint).1 / resolution).floor() as usize + 1;
        let mut tp = Self {
            pdist: 0.0,
            gdist: 0.0,
            footprint,
            path_map: MapGrid::default(),
            goal_map: MapGrid::default(),
            plan: vec![],
            final_goal: None,
            rotating_left: false,
            rotating_right: false,
            stuck_left: false,
            stuck_right: false,
            prev: [0.0; 2],
            escaping: false,
            escape: [0.0; 3],
            record_rollouts: false,
            grid_evaluation: Default::default(),
            use_clearance: true,
            busy_blocks: vec![],
            blocks_nx: 0,
            blocks_for: (0, 0),
            outline_reach,
            use_outline_cache: true,
            outline_cache: OutlineCache::default(),
            collision_stride: 1,
            bound_rollouts: true,
            generated: 0,
            samples: vec![],
            bounds: Default::default(),
            bound_ends: vec![],
            rollouts: vec![],
            scratch: Trajectory::default(),
            headings: Headings::default(),
            cfg: cfg.clone(),
        };
        tp.reconfigure(cfg, resolution);
        tp
    }

    /// `reconfigure`: adopt a new configuration; meter scoring rescales the path and goal weights.
    pub fn reconfigure(&mut self, cfg: PlannerConfig, resolution: f64) {
        let scale = if cfg.meter_scoring_applied { resolution } else { 1.0 };
        self.pdist = cfg.path_distance_bias * scale;
        self.gdist = cfg.goal_distance_bias * scale;
        self.cfg = cfg;
    }

    /// The weights in force: `(path, goal, occupancy)`.
    pub fn weights(&self) -> (f64, f64, f64) {
        (self.pdist, self.gdist, self.cfg.occdist_scale)
    }

    /// The oscillation flags of spec §3.2.6, as the names in the source have them.
    pub fn rotating_left(&self) -> bool {
        self.rotating_left
    }
    pub fn rotating_right(&self) -> bool {
        self.rotating_right
    }
    pub fn stuck_left(&self) -> bool {
        self.stuck_left
    }
    pub fn stuck_right(&self) -> bool {
        self.stuck_right
    }
    /// Whether the planner is in escape mode (spec §3.2.5 E): forward samples are skipped.
    pub fn escaping(&self) -> bool {
        self.escaping
    }

    /// `updatePlan`: store the cropped plan and its last point as the final goal.
    pub fn update_plan(&mut self, plan: &[PlanPose]) {
        self.plan.clear();
        self.plan.extend_from_slice(plan);
        self.final_goal = plan.last().map(|p| [p[0], p[1]]);
    }

    /// The path and goal grids' values at a cell (tests and diagnostics).
    pub fn grid_distances(&mut self, costmap: &Costmap2D, mx: usize, my: usize) -> (u32, u32) {
        (self.path_map.distance(costmap, mx, my), self.goal_map.distance(costmap, mx, my))
    }

    /// `CostmapModel::footprintCost` of the oriented footprint: −1 for an off-map vertex or a
    /// lethal outline cell, −2 for an unknown one, else the maximum outline cost.
    pub fn footprint_cost(&self, costmap: &Costmap2D, x: f64, y: f64, th: f64) -> f64 {
        footprint_cost(costmap, &self.footprint, x, y, th)
    }

    /// `findBestPath`: reset and rebuild the grids around `pose`, then choose among the samples.
    pub fn find_best_path(&mut self, costmap: &Costmap2D, pose: [f64; 3], vel: Vel) -> Trajectory {
        let (nx, ny) = (costmap.size_x(), costmap.size_y());
        let focus = self.reachable_box(costmap, pose, vel);
        self.path_map.reset(nx, ny, self.grid_evaluation, focus);
        self.goal_map.reset(nx, ny, self.grid_evaluation, focus);
        for (x, y) in footprint_fill_cells(costmap, &self.footprint, pose) {
            self.path_map.set_within_robot(x, y);
        }
        self.path_map.set_target_cells(costmap, &self.plan);
        self.goal_map.set_local_goal(costmap, &self.plan);
        if self.grid_evaluation == crate::mapgrid::Evaluation::Eager {
            self.path_map.compute_all(costmap);
            self.goal_map.compute_all(costmap);
        }
        if self.use_clearance {
            self.rebuild_busy_blocks(costmap);
        }
        self.outline_cache.clear();
        self.rollouts.clear();
        self.create_trajectories(costmap, pose, vel)
    }

    /// The cells this cycle's rollouts and heading lookaheads can reach (`[x0, y0, x1, y1]`):
    /// where the focused distance searches aim. Only speed depends on it.
    fn reachable_box(&self, costmap: &Costmap2D, pose: [f64; 3], vel: Vel) -> [i32; 4] {
        let c = &self.cfg;
        let speed = c.max_vel_x.max(vel.x.abs()).max(c.escape_vel.abs()) + vel.y.abs();
        let reach = speed * c.sim_time + c.heading_lookahead;
        // No wider than the map (a box beyond it changes nothing), so no overflow either.
        let side = costmap.size_x().max(costmap.size_y()) as f64;
        let cells = (reach / costmap.resolution()).ceil().clamp(0.0, side) as i32 + 2;
        let (cx, cy) = costmap.world_to_map_enforce_bounds(pose[0], pose[1]);
        let (cx, cy) = (cx as i32, cy as i32);
        [cx - cells, cy - cells, cx + cells, cy + cells]
    }

    fn create_trajectories(&mut self, costmap: &Costmap2D, pose: [f64; 3], vel: Vel) -> Trajectory {
        let c = self.cfg.clone();
        let [x, y, theta] = pose;
        let mut max_vel_x = c.max_vel_x;
        if let Some(g) = self.final_goal {
            max_vel_x = max_vel_x.min((g[0] - x).hypot(g[1] - y) / c.sim_time);
        }
        let h = c.sim_period; // dwa
        let max_vx = max_vel_x.min(vel.x + c.acc_lim_x * h).max(c.min_vel_x);
        let min_vx = c.min_vel_x.max(vel.x - c.acc_lim_x * h);
        let max_vth = c.max_vel_theta.min(vel.th + c.acc_lim_theta * h);
        let min_vth = c.min_vel_theta.max(vel.th - c.acc_lim_theta * h);
        let dvx = (max_vx - min_vx) / (c.vx_samples as f64 - 1.0);
        let dvth = (max_vth - min_vth) / (c.vtheta_samples as f64 - 1.0);
        let mut best = Trajectory { cost: -1.0, ..Default::default() };
        let better = |t: &Trajectory, best: &Trajectory| t.cost >= 0.0 && (t.cost < best.cost || best.cost < 0.0);

        if !self.escaping {
            // The samples in ROS's order: per vx, first (vx, 0), then vθ from its minimum up.
            self.samples.clear();
            let mut vx_samp = min_vx;
            for _ in 0..c.vx_samples {
                self.samples.push((vx_samp, 0.0));
                let mut vth_samp = min_vth;
                for _ in 0..c.vtheta_samples.saturating_sub(1) {
                    self.samples.push((vx_samp, vth_samp));
                    vth_samp += dvth;
                }
                vx_samp += dvx;
            }
            let samples = std::mem::take(&mut self.samples);
            let (pdist, gdist, odist) = self.weights();
            if self.bound_rollouts && !self.record_rollouts && pdist >= 0.0 && gdist >= 0.0 && odist >= 0.0 {
                best = self.best_by_bounds(costmap, pose, vel, &samples);
            } else {
                for &(vx_samp, vth_samp) in &samples {
                    let t = self.generate(costmap, pose, vel, vx_samp, vth_samp);
                    if better(t, &best) {
                        best.clone_from(t);
                    }
                }
            }
            self.samples = samples;
        }

        // In-place rotations toward open space (lookahead on the goal grid).
        let mut vth_samp = min_vth;
        let mut heading_dist = f64::MAX;
        for _ in 0..c.vtheta_samples {
            let limited = if vth_samp > 0.0 {
                vth_samp.max(c.min_in_place_vel_theta)
            } else {
                vth_samp.min(-c.min_in_place_vel_theta)
            };
            let t = self.generate(costmap, pose, vel, 0.0, limited);
            if t.cost >= 0.0 && (t.cost <= best.cost || best.cost < 0.0) && (vth_samp > dvth || vth_samp < -dvth) {
                let end = *t.points.last().expect("valid rollouts have points");
                let xr = end[0] + c.heading_lookahead * end[2].cos();
                let yr = end[1] + c.heading_lookahead * end[2].sin();
                if let Some((cx, cy)) = costmap.world_to_map(xr, yr) {
                    let ahead = self.goal_map.distance(costmap, cx, cy) as f64;
                    if ahead < heading_dist {
                        // Reproduced literally, including the left/right naming swap **[quirk]**:
                        // a right turn (ω < 0) is refused by `stuck_left`, a left turn by `stuck_right`.
                        if (vth_samp < 0.0 && !self.stuck_left) || (vth_samp > 0.0 && !self.stuck_right) {
                            // `t` is the scratch rollout (its borrow ended for the goal-grid lookup).
                            best.clone_from(&self.scratch);
                            heading_dist = ahead;
                        }
                    }
                }
            }
            vth_samp += dvth;
        }

        if best.cost >= 0.0 {
            if best.xv <= 0.0 {
                if best.thetav < 0.0 {
                    if self.rotating_right {
                        self.stuck_right = true;
                    }
                    self.rotating_right = true;
                } else if best.thetav > 0.0 {
                    if self.rotating_left {
                        self.stuck_left = true;
                    }
                    self.rotating_left = true;
                }
                self.prev = [x, y];
            }
            self.reset_oscillation_flags_if_moved(x, y);
            self.leave_escape_if_moved(x, y, theta);
            return best;
        }

        // Escape: back up blindly, whatever the cost.
        let mut best = self.generate(costmap, pose, vel, c.escape_vel, 0.0).clone();
        self.reset_oscillation_flags_if_moved(x, y);
        if !self.escaping && best.cost > -2.0 {
            self.escape = [x, y, theta];
            self.escaping = true;
        }
        self.leave_escape_if_moved(x, y, theta);
        if best.cost == -1.0 {
            best.cost = 1.0; // "we'll allow moving backwards slowly even when the static map shows it as blocked"
        }
        best
    }

    fn reset_oscillation_flags_if_moved(&mut self, x: f64, y: f64) {
        if (x - self.prev[0]).hypot(y - self.prev[1]) > self.cfg.oscillation_reset_dist {
            self.rotating_left = false;
            self.rotating_right = false;
            self.stuck_left = false;
            self.stuck_right = false;
        }
    }

    fn leave_escape_if_moved(&mut self, x: f64, y: f64, theta: f64) {
        let d = (x - self.escape[0]).hypot(y - self.escape[1]);
        if d > self.cfg.escape_reset_dist || wrap_angle(theta - self.escape[2]).abs() > self.cfg.escape_reset_theta {
            self.escaping = false;
        }
    }

    fn rebuild_busy_blocks(&mut self, costmap: &Costmap2D) {
        let (nx, ny) = (costmap.size_x(), costmap.size_y());
        let bnx = nx.div_ceil(BLOCK);
        self.blocks_nx = bnx;
        self.blocks_for = (nx, ny);
        self.busy_blocks.clear();
        self.busy_blocks.resize(bnx * ny.div_ceil(BLOCK), false);
        for (y, row) in costmap.data().chunks_exact(nx).enumerate() {
            let brow = (y / BLOCK) * bnx;
            for (bx, chunk) in row.chunks(BLOCK).enumerate() {
                if chunk.iter().any(|&v| v != 0) {
                    self.busy_blocks[brow + bx] = true;
                }
            }
        }
    }

    /// [`footprint_cost`] at a rollout pose whose centre is in cell `(cx, cy)`: 0 without walking
    /// the outline when every block within the outline's reach is free and on the map (the same
    /// result: every outline cell lies within `outline_reach` cells of the centre cell).
    #[cfg(test)]
    fn step_footprint_cost(&mut self, costmap: &Costmap2D, cx: usize, cy: usize, x: f64, y: f64, th: f64) -> f64 {
        self.step_footprint_cost_sc(costmap, cx, cy, x, y, th, th.sin_cos())
    }

    /// [`Self::step_footprint_cost`] with θ's (sin, cos) already at hand.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn step_footprint_cost_sc(
        &mut self,
        costmap: &Costmap2D,
        cx: usize,
        cy: usize,
        x: f64,
        y: f64,
        th: f64,
        sc: (f64, f64),
    ) -> f64 {
        let (nx, ny) = (costmap.size_x(), costmap.size_y());
        if self.use_clearance && self.blocks_for == (nx, ny) {
            let r = self.outline_reach;
            if cx >= r && cy >= r && cx + r < nx && cy + r < ny {
                let (bx0, bx1) = ((cx - r) / BLOCK, (cx + r) / BLOCK);
                let (by0, by1) = ((cy - r) / BLOCK, (cy + r) / BLOCK);
                let busy = (by0..=by1).any(|by| {
                    self.busy_blocks[by * self.blocks_nx + bx0..=by * self.blocks_nx + bx1].iter().any(|&b| b)
                });
                if !busy {
                    return 0.0;
                }
            }
        }
        if self.use_outline_cache && (3..=CACHED_VERTICES).contains(&self.footprint.len()) {
            self.outline_cache.cost(costmap, &self.footprint, x, y, sc)
        } else {
            footprint_cost(costmap, &self.footprint, x, y, th)
        }
    }

    /// The first of the lowest-cost valid rollouts among `samples` — what scoring them all in
    /// order and keeping each strictly better one gives — without scoring those that cannot win.
    ///
    /// A valid rollout costs `pdist·p + gdist·g + odist·occ`: p and g are the hop distances of its
    /// last point to the plan and to the local goal, and occ is a maximum that includes that
    /// point's cell cost. Two lower bounds follow (the weights are non-negative and rounding is
    /// monotone): a cheap one, with p ≥ 0 and g ≥ the cell distance |Δx| + |Δy| to the goal cell
    /// (the grid is 4-connected), and a tighter one, with the distance fields' values at the last
    /// point where their lazy searches have already reached it. Only the kinematics are
    /// integrated for them. Candidates are taken in order of (bound, sample index): one with a
    /// cheap bound gets its tighter bound and goes back; one with a tighter bound is scored. It
    /// stops when the next bound exceeds the best (cost, index) — see [`first_cheapest`].
    fn best_by_bounds(&mut self, costmap: &Costmap2D, pose: [f64; 3], vel: Vel, samples: &[(f64, f64)]) -> Trajectory {
        let (_, gdist, odist) = self.weights();
        let goal = self.goal_map.goal.and_then(|g| costmap.world_to_map(g[0], g[1]));
        let mut heap = std::mem::take(&mut self.bounds).into_vec();
        heap.clear();
        self.bound_ends.clear();
        for (k, &(vx_samp, vth_samp)) in samples.iter().enumerate() {
            // A last point off the map makes the rollout invalid: it can never be the best.
            let [x, y] = self.rollout_end(pose, vel, vx_samp, vth_samp);
            let end = costmap.world_to_map(x, y);
            self.bound_ends.push(end.unwrap_or_default());
            let Some((cx, cy)) = end else { continue };
            let hops = goal.map_or(0, |(gx, gy)| cx.abs_diff(gx) + cy.abs_diff(gy));
            let bound = gdist * hops as f64 + odist * costmap.cost(cx, cy) as f64;
            heap.push(Candidate::new(bound, k, false));
        }
        let mut heap = std::collections::BinaryHeap::from(heap);
        let mut best = Trajectory { cost: -1.0, ..Default::default() };
        let mut search = BoundedSearch { tp: self, costmap, pose, vel, samples, best: &mut best };
        first_cheapest(&mut search, &mut heap);
        self.bounds = heap;
        best
    }

    /// The last point [`Self::generate`] scores for a sample: the same integration, unscored.
    fn rollout_end(&mut self, pose: [f64; 3], vel: Vel, vx_samp: f64, vth_samp: f64) -> [f64; 2] {
        let c = &self.cfg;
        let (num_steps, dt) = rollout_steps(c, vx_samp, vth_samp);
        let headings = self.headings.of(c, pose[2], vel.th, vth_samp, num_steps, dt);
        let [mut x, mut y, _] = pose;
        let (mut vx, mut vy) = (vel.x, vel.y);
        for &[th, sin_th, cos_th] in &headings[..num_steps as usize - 1] {
            vx = ramp(vx_samp, vx, c.acc_lim_x, dt);
            vy = ramp(0.0, vy, c.acc_lim_y, dt);
            advance(&mut x, &mut y, th, (sin_th, cos_th), vx, vy, dt);
        }
        [x, y]
    }

    /// `generateTrajectory` for sample `(vx_samp, 0, vth_samp)` from `pose` at velocity `vel`.
    pub(crate) fn generate(
        &mut self,
        costmap: &Costmap2D,
        pose: [f64; 3],
        vel: Vel,
        vx_samp: f64,
        vth_samp: f64,
    ) -> &Trajectory {
        self.generated += 1;
        let c = &self.cfg;
        let (num_steps, dt) = rollout_steps(c, vx_samp, vth_samp);
        let impossible = self.path_map.obstacle_costs();
        let mut traj = std::mem::take(&mut self.scratch);
        traj.points.clear();
        traj.xv = vx_samp;
        traj.thetav = vth_samp;
        traj.cost = -1.0;
        // The headings (and their sines and cosines) depend on the sample only through vth_samp
        // and num_steps, so rollouts that share them, and the bounds pass, share one integration.
        self.headings.of(c, pose[2], vel.th, vth_samp, num_steps, dt);
        let [mut x, mut y, _] = pose;
        let (mut vx, mut vy) = (vel.x, vel.y);
        let (mut path_dist, mut goal_dist, mut occ) = (0.0f64, 0.0f64, 0.0f64);
        let (acc_x, acc_y) = (c.acc_lim_x, c.acc_lim_y);
        let (pdist, gdist, odist) = (self.pdist, self.gdist, c.occdist_scale);
        let mut valid = true;
        let stride = self.collision_stride.max(1) as i64;
        for i in 0..num_steps {
            let [th, sin_th, cos_th] = self.headings.last()[i as usize];
            // The fast tier scores every `stride`-th step and the last; the faithful one, all.
            if i % stride == 0 || i + 1 == num_steps {
                let Some((cx, cy)) = costmap.world_to_map(x, y) else {
                    traj.cost = -1.0;
                    valid = false;
                    break;
                };
                let fc = self.step_footprint_cost_sc(costmap, cx, cy, x, y, th, (sin_th, cos_th));
                if fc < 0.0 {
                    traj.cost = -1.0;
                    valid = false;
                    break;
                }
                occ = occ.max(fc).max(costmap.cost(cx, cy) as f64);
                let p = self.path_map.distance(costmap, cx, cy);
                let g = self.goal_map.distance(costmap, cx, cy);
                if impossible <= g || impossible <= p {
                    traj.cost = -2.0;
                    valid = false;
                    break;
                }
                path_dist = p as f64;
                goal_dist = g as f64;
            }
            traj.points.push([x, y, th]);
            vx = ramp(vx_samp, vx, acc_x, dt);
            vy = ramp(0.0, vy, acc_y, dt);
            advance(&mut x, &mut y, th, (sin_th, cos_th), vx, vy, dt);
        }
        if valid {
            traj.cost = pdist * path_dist + gdist * goal_dist + odist * occ;
        }
        if self.record_rollouts {
            self.rollouts.push(traj.clone());
        }
        self.scratch = traj;
        &self.scratch
    }

    /// `checkTrajectory`: is the rollout of this sample valid (cost ≥ 0)?
    pub fn check_trajectory(&mut self, costmap: &Costmap2D, pose: [f64; 3], vel: Vel, vx: f64, vth: f64) -> bool {
        self.outline_cache.clear();
        self.generate(costmap, pose, vel, vx, vth).cost >= 0.0
    }
}

/// Side of the blocks of the free-space shortcut, cells.
const BLOCK: usize = 8;

/// A rollout waiting in [`first_cheapest`]: its lower bound (non-negative, so its bit pattern
/// orders as its value does), its sample index, and whether the bound is already the tight one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Candidate(std::cmp::Reverse<(u64, usize, bool)>);

impl Candidate {
    fn new(bound: f64, k: usize, tight: bool) -> Self {
        debug_assert!(bound >= 0.0);
        Candidate(std::cmp::Reverse((bound.to_bits(), k, tight)))
    }
}

/// What [`first_cheapest`] asks of the rollouts.
trait Candidates {
    /// The tight lower bound of candidate `k`'s cost, or `None` if it is certainly invalid.
    fn tighten(&mut self, k: usize) -> Option<f64>;
    /// Scores candidate `k`: its cost, or `None` if invalid.
    fn score(&mut self, k: usize) -> Option<f64>;
    /// Keeps the candidate scored last as the best so far.
    fn keep(&mut self);
}

/// The index of the first candidate (lowest index) among those of lowest cost — what scoring
/// every candidate in index order and keeping each strictly cheaper one chooses — scoring only
/// candidates whose bound can still win: they are taken in order of (bound, index), a cheap
/// bound is first replaced by the tight one, and the search stops when the next (bound, index)
/// exceeds the best (cost, index). Needs cheap ≤ tight ≤ cost for every valid candidate.
fn first_cheapest(c: &mut impl Candidates, heap: &mut std::collections::BinaryHeap<Candidate>) -> Option<usize> {
    let mut best: Option<(f64, usize)> = None;
    while let Some(Candidate(std::cmp::Reverse((bits, k, tight)))) = heap.pop() {
        let bound = f64::from_bits(bits);
        if let Some((cost, best_k)) = best
            && (bound > cost || (bound == cost && k > best_k))
        {
            break;
        }
        if !tight {
            if let Some(t) = c.tighten(k) {
                heap.push(Candidate::new(t.max(bound), k, true));
            }
            continue;
        }
        if let Some(cost) = c.score(k)
            && best.is_none_or(|(b, bk)| cost < b || (cost == b && k < bk))
        {
            best = Some((cost, k));
            c.keep();
        }
    }
    best.map(|(_, k)| k)
}

/// [`Candidates`] over a cycle's rollouts.
struct BoundedSearch<'a> {
    tp: &'a mut TrajectoryPlanner,
    costmap: &'a Costmap2D,
    pose: [f64; 3],
    vel: Vel,
    samples: &'a [(f64, f64)],
    best: &'a mut Trajectory,
}

impl Candidates for BoundedSearch<'_> {
    fn tighten(&mut self, k: usize) -> Option<f64> {
        let (pdist, gdist, odist) = self.tp.weights();
        let impossible = self.tp.path_map.obstacle_costs();
        let (cx, cy) = self.tp.bound_ends[k];
        // Only what the distance searches have already reached: driving them further for a
        // rollout that may collide early would cost more than it saves.
        let goal = self.tp.goal_map.goal.and_then(|g| self.costmap.world_to_map(g[0], g[1]));
        let hops = goal.map_or(0, |(gx, gy)| (cx.abs_diff(gx) + cy.abs_diff(gy)) as u32);
        let p = self.tp.path_map.settled(cx, cy).unwrap_or(0);
        let g = self.tp.goal_map.settled(cx, cy).unwrap_or(hops);
        // The last step is always scored: these distances would make it invalid.
        (impossible > g && impossible > p)
            .then(|| pdist * p as f64 + gdist * g as f64 + odist * self.costmap.cost(cx, cy) as f64)
    }

    fn score(&mut self, k: usize) -> Option<f64> {
        let (vx, vth) = self.samples[k];
        let t = self.tp.generate(self.costmap, self.pose, self.vel, vx, vth);
        (t.cost >= 0.0).then_some(t.cost)
    }

    fn keep(&mut self) {
        self.best.clone_from(&self.tp.scratch);
    }
}

/// The heading sequences of one planning cycle's rollouts, with their sines and cosines.
///
/// A rollout's heading at step i comes from the start heading and angular velocity, vth_samp,
/// acc_lim_theta and dt = sim_time / num_steps alone: the same arithmetic in the same order as
/// `generateTrajectory`'s, done once per (vth_samp, num_steps) instead of once per rollout (and
/// again for the bounds pass). The table is emptied whenever the start or the config changes.
#[derive(Clone, Debug, Default)]
struct Headings {
    /// Start heading, start angular velocity, sim_time, acc_lim_theta (bit patterns).
    basis: [u64; 4],
    index: std::collections::HashMap<(u64, i64), (usize, usize)>,
    /// `[θ, sin θ, cos θ]` per step, sequences end to end.
    values: Vec<[f64; 3]>,
    /// The range of the sequence last asked for.
    last: (usize, usize),
}

impl Headings {
    /// The `num_steps` headings of a rollout with angular sample `vth_samp`.
    fn of(&mut self, c: &PlannerConfig, th0: f64, vth0: f64, vth_samp: f64, num_steps: i64, dt: f64) -> &[[f64; 3]] {
        let basis = [th0.to_bits(), vth0.to_bits(), c.sim_time.to_bits(), c.acc_lim_theta.to_bits()];
        if basis != self.basis || self.values.len() > 1 << 20 {
            self.basis = basis;
            self.index.clear();
            self.values.clear();
        }
        let values = &mut self.values;
        self.last = *self.index.entry((vth_samp.to_bits(), num_steps)).or_insert_with(|| {
            let start = values.len();
            let (mut th, mut vth) = (th0, vth0);
            for _ in 0..num_steps {
                let (sin_th, cos_th) = th.sin_cos();
                values.push([th, sin_th, cos_th]);
                vth = ramp(vth_samp, vth, c.acc_lim_theta, dt);
                th += vth * dt;
            }
            (start, values.len())
        });
        self.last()
    }

    /// The sequence [`Headings::of`] returned last.
    fn last(&self) -> &[[f64; 3]] {
        &self.values[self.last.0..self.last.1]
    }
}

/// `generateTrajectory`'s step count (at least 1) and time step for a sample.
#[inline]
fn rollout_steps(c: &PlannerConfig, vx_samp: f64, vth_samp: f64) -> (i64, f64) {
    let vmag = vx_samp.abs(); // hypot(vx, 0)
    // [quirk] the angular term is not multiplied by sim_time.
    let mut num_steps =
        ((vmag * c.sim_time / c.sim_granularity).max(vth_samp.abs() / c.angular_sim_granularity) + 0.5) as i64;
    if num_steps == 0 {
        num_steps = 1;
    }
    (num_steps, c.sim_time / num_steps as f64)
}

/// One rollout step of the position (`generateTrajectory`'s update).
#[inline]
fn advance(x: &mut f64, y: &mut f64, th: f64, (sin_th, cos_th): (f64, f64), vx: f64, vy: f64, dt: f64) {
    if vy == 0.0 {
        // A differential drive has no lateral velocity: the vy terms are exactly 0.
        *x += (vx * cos_th) * dt;
        *y += (vx * sin_th) * dt;
    } else {
        *x += (vx * cos_th + vy * (std::f64::consts::FRAC_PI_2 + th).cos()) * dt;
        *y += (vx * sin_th + vy * (std::f64::consts::FRAC_PI_2 + th).sin()) * dt;
    }
}

/// `computeNewVelocity`: move `vi` toward `vg` by at most `a·dt`.
#[inline]
fn ramp(vg: f64, vi: f64, a: f64, dt: f64) -> f64 {
    if vg - vi >= 0.0 { vg.min(vi + a * dt) } else { vg.max(vi - a * dt) }
}

/// `CostmapModel::footprintCost` (spec §3.1.3). Allocation-free: it runs for every rollout step.
pub fn footprint_cost(costmap: &Costmap2D, footprint: &[[f64; 2]], x: f64, y: f64, th: f64) -> f64 {
    let Some((cx, cy)) = costmap.world_to_map(x, y) else { return -1.0 };
    let n = footprint.len();
    if n < 3 {
        return match costmap.cost(cx, cy) {
            NO_INFORMATION => -2.0,
            LETHAL | crate::costmap::INSCRIBED => -1.0,
            v => v as f64,
        };
    }
    let mut verts = Vec::with_capacity(n);
    let all_on_map = outline_vertices(costmap, footprint, x, y, th.sin_cos(), &mut verts);
    outline_cost(costmap, &verts, all_on_map)
}

/// The map cells of the footprint's vertices at pose (x, y, θ), up to the first one that falls
/// off the map; returns whether all are on it.
fn outline_vertices(
    costmap: &Costmap2D,
    footprint: &[[f64; 2]],
    x: f64,
    y: f64,
    (s, c): (f64, f64),
    out: &mut Vec<(usize, usize)>,
) -> bool {
    out.clear();
    for p in footprint {
        match costmap.world_to_map(x + p[0] * c - p[1] * s, y + p[0] * s + p[1] * c) {
            Some(v) => out.push(v),
            None => return false,
        }
    }
    true
}

/// The outline walk of `footprintCost` over known vertex cells: the edges between consecutive
/// vertices (and the closing edge when `closed`), in order, stopping at the first lethal (−1)
/// or unknown (−2) cell; −1 if the outline is not closed because a vertex fell off the map
/// (ROS computes each vertex just before walking to it, so the edges before it count first).
fn outline_cost(costmap: &Costmap2D, verts: &[(usize, usize)], closed: bool) -> f64 {
    let mut best = 0u8;
    let edges = if closed { verts.len() } else { verts.len().saturating_sub(1) };
    for i in 0..edges {
        let (a, b) = (verts[i], verts[(i + 1) % verts.len()]);
        let mut failure = 0.0;
        line_cells(a.0 as i64, a.1 as i64, b.0 as i64, b.1 as i64, |cx, cy| {
            match costmap.cost(cx as usize, cy as usize) {
                NO_INFORMATION => {
                    failure = -2.0;
                    false
                }
                LETHAL => {
                    failure = -1.0;
                    false
                }
                v => {
                    best = best.max(v);
                    true
                }
            }
        });
        if failure < 0.0 {
            return failure;
        }
    }
    if closed { best as f64 } else { -1.0 }
}

/// Outline costs keyed by the footprint's vertex cells. The walk depends on nothing else (for
/// one costmap state), and neighbouring rollout points — within one rollout and across the
/// samples that all start at the robot — mostly share their vertex cells, so most walks are
/// looked up instead. Direct-mapped; a generation counter empties it in O(1).
#[derive(Clone, Debug)]
struct OutlineCache {
    slots: Vec<OutlineSlot>,
    generation: u32,
    verts: Vec<(usize, usize)>,
}

#[derive(Clone, Copy, Debug, Default)]
struct OutlineSlot {
    generation: u32,
    key: [u32; CACHED_VERTICES * 2],
    cost: f64,
}

/// Footprints with more vertices are walked uncached.
const CACHED_VERTICES: usize = 8;
const OUTLINE_SLOTS: usize = 4096;

impl Default for OutlineCache {
    fn default() -> Self {
        OutlineCache { slots: vec![OutlineSlot::default(); OUTLINE_SLOTS], generation: 1, verts: Vec::new() }
    }
}

impl OutlineCache {
    /// Forget everything (the costmap may have changed).
    fn clear(&mut self) {
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.slots.iter_mut().for_each(|s| s.generation = 0);
            self.generation = 1;
        }
    }

    /// [`footprint_cost`], exactly, for a pose whose centre is on the map and a footprint of
    /// 3 to [`CACHED_VERTICES`] vertices.
    /// `sc` = (sin θ, cos θ).
    fn cost(&mut self, costmap: &Costmap2D, footprint: &[[f64; 2]], x: f64, y: f64, sc: (f64, f64)) -> f64 {
        debug_assert!((3..=CACHED_VERTICES).contains(&footprint.len()));
        let mut verts = std::mem::take(&mut self.verts);
        let cost = if outline_vertices(costmap, footprint, x, y, sc, &mut verts) {
            let mut key = [u32::MAX; CACHED_VERTICES * 2];
            let mut h: u64 = 0x9E37_79B9_7F4A_7C15;
            for (i, &(vx, vy)) in verts.iter().enumerate() {
                key[2 * i] = vx as u32;
                key[2 * i + 1] = vy as u32;
                h = (h ^ ((vx as u64) << 32 | vy as u64)).wrapping_mul(0x0000_0100_0000_01B3).rotate_left(29);
            }
            let slot = &mut self.slots[(h ^ (h >> 32)) as usize % OUTLINE_SLOTS];
            if slot.generation == self.generation && slot.key == key {
                slot.cost
            } else {
                let cost = outline_cost(costmap, &verts, true);
                *slot = OutlineSlot { generation: self.generation, key, cost };
                cost
            }
        } else {
            outline_cost(costmap, &verts, false)
        };
        self.verts = verts;
        cost
    }
}

/// `FootprintHelper::getFootprintCells(…, fill = true)`: outline with its own Bresenham, then the
/// column fill that stops short of each column's maximum y.
pub fn footprint_fill_cells(costmap: &Costmap2D, footprint: &[[f64; 2]], pose: [f64; 3]) -> Vec<(usize, usize)> {
    let pts = oriented_footprint(footprint, pose[0], pose[1], pose[2]);
    let mut cells = Vec::new();
    if pts.len() <= 1 {
        if let Some(c) = costmap.world_to_map(pose[0], pose[1]) {
            cells.push(c);
        }
        return cells;
    }
    let n = pts.len();
    for i in 0..n {
        let (a, b) = (pts[i], pts[(i + 1) % n]);
        let (Some(a), Some(b)) = (costmap.world_to_map(a[0], a[1]), costmap.world_to_map(b[0], b[1])) else {
            return cells; // partial list, as in the C++
        };
        line_cells(a.0 as i64, a.1 as i64, b.0 as i64, b.1 as i64, |x, y| {
            cells.push((x as usize, y as usize));
            true
        });
    }
    column_fill(&mut cells, false);
    cells
}

/// The TrajectoryPlannerROS wrapper: plan handling, goal behaviour, and the planner itself.
#[derive(Clone, Debug)]
pub struct LocalPlanner {
    pub tp: TrajectoryPlanner,
    global_plan: Vec<PlanPose>,
    reached_goal: bool,
    xy_tolerance_latch: bool,
    rotating_to_goal: bool,
    /// The plan as cropped in the last cycle (for the local goal direction and drawings).
    pub transformed_plan: Vec<PlanPose>,
    pub inscribed_radius: f64,
}

/// The command a cycle produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    pub ok: bool,
    pub vel: Vel,
}

impl LocalPlanner {
    pub fn new(cfg: PlannerConfig, footprint: Vec<[f64; 2]>, resolution: f64) -> Self {
        let (inscribed_radius, _) = footprint_radii(&footprint);
        Self {
            tp: TrajectoryPlanner::new(cfg, footprint, resolution),
            global_plan: vec![],
            reached_goal: false,
            xy_tolerance_latch: false,
            rotating_to_goal: false,
            transformed_plan: vec![],
            inscribed_radius,
        }
    }

    /// `setPlan`: a new global plan clears the goal flags.
    pub fn set_plan(&mut self, plan: &[PlanPose]) -> bool {
        self.global_plan = plan.to_vec();
        self.xy_tolerance_latch = false;
        self.reached_goal = false;
        true
    }

    pub fn is_goal_reached(&self) -> bool {
        self.reached_goal
    }

    /// Whether rotate-to-goal has begun (spec §3.2.9: no more stopping first).
    pub fn rotating_to_goal(&self) -> bool {
        self.rotating_to_goal
    }

    /// Whether the xy goal tolerance is latched (only with `latch_xy_goal_tolerance`).
    pub fn xy_tolerance_latched(&self) -> bool {
        self.xy_tolerance_latch
    }

    /// `reconfigureCB` clears the goal flag after every parameter change.
    pub fn clear_reached_goal(&mut self) {
        self.reached_goal = false;
    }

    /// `computeVelocityCommands` at robot `pose` with odometry `vel`.
    pub fn compute_velocity_commands(&mut self, costmap: &Costmap2D, pose: [f64; 3], vel: Vel) -> Command {
        let zero = Command { ok: false, vel: Vel::default() };
        if !transform_global_plan(&self.global_plan, pose, costmap, &mut self.transformed_plan) {
            return zero;
        }
        if self.tp.cfg.prune_plan {
            prune_plan(pose, &mut self.transformed_plan, &mut self.global_plan);
        }
        let Some(&goal) = self.transformed_plan.last() else { return zero };
        let c = self.tp.cfg.clone();
        if self.xy_tolerance_latch || (goal[0] - pose[0]).hypot(goal[1] - pose[1]) <= c.xy_goal_tolerance {
            if c.latch_xy_goal_tolerance {
                self.xy_tolerance_latch = true;
            }
            let angle = wrap_angle(goal[2] - pose[2]);
            if angle.abs() <= c.yaw_goal_tolerance {
                self.rotating_to_goal = false;
                self.xy_tolerance_latch = false;
                self.reached_goal = true;
                return Command { ok: true, vel: Vel::default() };
            }
            let plan = self.transformed_plan.clone();
            self.tp.update_plan(&plan);
            self.tp.find_best_path(costmap, pose, vel);
            let stopped = vel.th.abs() <= c.rot_stopped_velocity
                && vel.x.abs() <= c.trans_stopped_velocity
                && vel.y.abs() <= c.trans_stopped_velocity;
            if !self.rotating_to_goal && !stopped {
                // stopWithAccLimits
                let slow = |v: f64, a: f64| v.signum() * (v.abs() - a * c.sim_period).max(0.0);
                let cmd =
                    Vel { x: slow(vel.x, c.acc_lim_x), y: slow(vel.y, c.acc_lim_y), th: slow(vel.th, c.acc_lim_theta) };
                if self.tp.check_trajectory(costmap, pose, vel, cmd.x, cmd.th) {
                    return Command { ok: true, vel: cmd };
                }
                return zero;
            }
            self.rotating_to_goal = true;
            // rotateToGoal, with the init-time max_rotational_vel [quirk].
            let (max_th, min_th, min_in_place) =
                (c.max_rotational_vel, -c.max_rotational_vel, c.min_in_place_vel_theta);
            let clamp_band =
                |w: f64| if w > 0.0 { max_th.min(min_in_place.max(w)) } else { min_th.max((-min_in_place).min(w)) };
            let mut w = clamp_band(angle);
            let (max_acc, min_acc) =
                (vel.th.abs() + c.acc_lim_theta * c.sim_period, vel.th.abs() - c.acc_lim_theta * c.sim_period);
            w = w.signum() * w.abs().max(min_acc).min(max_acc);
            let max_speed_to_stop = (2.0 * c.acc_lim_theta * angle.abs()).sqrt();
            w = w.signum() * max_speed_to_stop.min(w.abs());
            w = clamp_band(w);
            if self.tp.check_trajectory(costmap, pose, vel, 0.0, w) {
                return Command { ok: true, vel: Vel { x: 0.0, y: 0.0, th: w } };
            }
            return zero;
        }
        let plan = self.transformed_plan.clone();
        self.tp.update_plan(&plan);
        let best = self.tp.find_best_path(costmap, pose, vel);
        if best.cost < 0.0 {
            return zero;
        }
        Command { ok: true, vel: Vel { x: best.xv, y: 0.0, th: best.thetav } }
    }
}

/// `transformGlobalPlan` (identity transform: both costmaps are in `odom`): from the first point
/// within half the local map's size, while the previously emitted point was within it.
pub fn transform_global_plan(plan: &[PlanPose], pose: [f64; 3], costmap: &Costmap2D, out: &mut Vec<PlanPose>) -> bool {
    out.clear();
    if plan.is_empty() {
        return false;
    }
    let threshold = (costmap.size_x() as f64 * costmap.resolution() / 2.0)
        .max(costmap.size_y() as f64 * costmap.resolution() / 2.0);
    let sq_threshold = threshold * threshold;
    let sq = |p: &PlanPose| (pose[0] - p[0]).powi(2) + (pose[1] - p[1]).powi(2);
    let mut i = 0;
    let mut sq_dist = 0.0;
    while i < plan.len() {
        sq_dist = sq(&plan[i]);
        if sq_dist <= sq_threshold {
            break;
        }
        i += 1;
    }
    while i < plan.len() && sq_dist <= sq_threshold {
        out.push(plan[i]);
        sq_dist = sq(&plan[i]);
        i += 1;
    }
    true
}

/// `prunePlan`: drop points (from both plans, in lockstep) until one lies within 1 m.
pub fn prune_plan(pose: [f64; 3], plan: &mut Vec<PlanPose>, global: &mut Vec<PlanPose>) {
    let keep_from =
        plan.iter().position(|p| (pose[0] - p[0]).powi(2) + (pose[1] - p[1]).powi(2) < 1.0).unwrap_or(plan.len());
    plan.drain(..keep_from);
    let n = keep_from.min(global.len());
    global.drain(..n);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::costmap::{FREE, INSCRIBED, pad_footprint};

    fn jackal_footprint() -> Vec<[f64; 2]> {
        pad_footprint(&[[-0.21, -0.165], [-0.21, 0.165], [0.21, 0.165], [0.21, -0.165]], 0.1)
    }

    fn open_costmap() -> Costmap2D {
        Costmap2D::new(200, 200, 0.05, [-4.9875 + 0.0125, -4.975], FREE)
    }

    fn straight_plan() -> Vec<PlanPose> {
        (0..=80).map(|i| [i as f64 * 0.05, 0.0, 0.0]).collect()
    }

    #[test]
    fn sample_set_from_rest_is_the_specs_worked_example() {
        let map = open_costmap();
        let mut tp = TrajectoryPlanner::new(PlannerConfig::default(), jackal_footprint(), 0.05);
        tp.update_plan(&straight_plan());
        tp.record_rollouts = true;
        tp.find_best_path(&map, [0.0, 0.0, 0.0], Vel::default());
        // 6 speeds × (straight + 19 angular) forward rollouts, then 20 in-place rotations.
        assert_eq!(tp.rollouts.len(), 120 + 20);
        let speeds: Vec<f64> = tp.rollouts[..120].iter().step_by(20).map(|t| t.xv).collect();
        for (s, e) in speeds.iter().zip([0.10, 0.18, 0.26, 0.34, 0.42, 0.50]) {
            assert!((s - e).abs() < 1e-9, "{speeds:?}");
        }
        let omegas: Vec<f64> = tp.rollouts[1..20].iter().map(|t| t.thetav).collect();
        assert!((omegas[0] + 1.0).abs() < 1e-12);
        assert!((omegas[18] - (-1.0 + 18.0 * 2.0 / 19.0)).abs() < 1e-9); // +0.895; +1.0 is never tried
        // Trajectory point counts: 0.5 m/s straight → 50 steps; 0.1 m/s straight → 10.
        let straight_fast = &tp.rollouts[100];
        assert_eq!((straight_fast.xv, straight_fast.thetav), (0.5, 0.0));
        assert_eq!(straight_fast.points.len(), 50);
        assert_eq!(tp.rollouts[0].points.len(), 10);
        // In place: magnitudes raised to min_in_place_vel_theta; ω = 1.0 → trunc(50.5) = 50 steps.
        let last = &tp.rollouts[139];
        assert!((last.thetav - 1.0).abs() < 1e-9 && last.xv == 0.0);
        assert_eq!(last.points.len(), 50);
    }

    #[test]
    fn rollout_cost_is_weighted_path_goal_and_obstacle_terms_at_the_last_point() {
        let mut map = open_costmap();
        // A graded obstacle cost along the robot's left side, touched by the footprint outline.
        for x in 0..200 {
            map.set_cost(x, 104, 120); // y ∈ [0.225, 0.275): the outline edge at y = +0.265
        }
        let mut tp = TrajectoryPlanner::new(PlannerConfig::default(), jackal_footprint(), 0.05);
        let plan = straight_plan(); // to x = 4.0 m; its last cell is the local goal
        tp.update_plan(&plan);
        tp.record_rollouts = true;
        tp.find_best_path(&map, [0.0, 0.0, 0.0], Vel::default());
        let straight = tp.rollouts[100].clone(); // 0.5 m/s, ω = 0
        let last = *straight.points.last().unwrap();
        let (cx, cy) = map.world_to_map(last[0], last[1]).unwrap();
        let (gx, gy) = map.world_to_map(4.0, 0.0).unwrap();
        // On an obstacle-free line the hop distance is the Manhattan distance; the rollout is on the plan.
        let goal_hops = (gx.abs_diff(cx) + gy.abs_diff(cy)) as f64;
        let (p, g) = tp.grid_distances(&map, cx, cy);
        assert_eq!((p, g as f64), (0, goal_hops));
        // The outline edge at y = +0.265 lies in row 104; the maximum obstacle cost is 120.
        let expected = 0.75 * 0.0 + 1.0 * goal_hops + 0.1 * 120.0;
        assert!((straight.cost - expected).abs() < 1e-9, "{} vs {expected}", straight.cost);
    }

    #[test]
    fn clearance_shortcut_gives_the_same_footprint_costs() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let mut map = open_costmap();
        for _ in 0..40 {
            let (x, y) = (rng.random_range(0..200), rng.random_range(0..200));
            map.set_cost(x, y, [LETHAL, 253, 180, 30][rng.random_range(0..4)]);
        }
        let mut tp = TrajectoryPlanner::new(PlannerConfig::default(), jackal_footprint(), 0.05);
        tp.update_plan(&straight_plan());
        tp.find_best_path(&map, [0.0, 0.0, 0.0], Vel::default()); // builds the clearance map
        let mut shortcuts = 0;
        for _ in 0..3_000 {
            let (x, y, th) = (rng.random_range(-5.2..5.2), rng.random_range(-5.2..5.2), rng.random_range(-3.2..3.2));
            let Some((cx, cy)) = map.world_to_map(x, y) else { continue };
            let fast = tp.step_footprint_cost(&map, cx, cy, x, y, th);
            let slow = footprint_cost(&map, tp.footprint.as_slice(), x, y, th);
            assert_eq!(fast, slow, "at ({x}, {y}, {th})");
            let r = tp.outline_reach;
            let far = (0..200).all(|yy: usize| {
                (0..200).all(|xx: usize| yy.abs_diff(cy) > r + 8 || xx.abs_diff(cx) > r + 8 || map.cost(xx, yy) == 0)
            });
            shortcuts += far as usize;
        }
        assert!(shortcuts > 300, "{shortcuts}");
    }

    #[test]
    fn the_fast_tiers_collision_stride_only_skips_checks_between_scored_steps() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (mut compared, mut missed, mut lower_occ) = (0, 0, 0);
        for _ in 0..30 {
            let mut map = open_costmap();
            for _ in 0..60 {
                let (x, y) = (rng.random_range(60..200), rng.random_range(40..160));
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    map.set_cost(x + dx, y + dy, [LETHAL, 253, 180, 60][rng.random_range(0..4)]);
                }
            }
            let vel = Vel { x: rng.random_range(0.0..0.5), y: 0.0, th: rng.random_range(-0.5..0.5) };
            let rollouts = |stride: usize| {
                let mut tp = TrajectoryPlanner::new(PlannerConfig::default(), jackal_footprint(), 0.05);
                tp.collision_stride = stride;
                tp.update_plan(&straight_plan());
                tp.record_rollouts = true;
                tp.find_best_path(&map, [0.0, 0.0, 0.0], vel);
                tp.rollouts
            };
            let (every, strided) = (rollouts(1), rollouts(2));
            assert_eq!(every.len(), strided.len());
            for (a, b) in every.iter().zip(&strided) {
                assert_eq!((a.xv, a.thetav), (b.xv, b.thetav));
                if a.cost >= 0.0 {
                    // Fewer checks find no collision the full walk does not, and a lower or equal
                    // obstacle term (a maximum over fewer steps); path and goal terms are the last
                    // step's, which is always scored.
                    assert!(b.cost >= 0.0 && b.cost <= a.cost, "{a:?} vs {b:?}");
                    assert_eq!(a.points, b.points);
                    lower_occ += (b.cost < a.cost) as usize;
                    compared += 1;
                } else if b.cost >= 0.0 {
                    missed += 1;
                }
            }
        }
        assert!(compared > 1000, "{compared}");
        // The departure is real but rare: it changes some rollouts, not most.
        assert!(lower_occ + missed > 0 && (lower_occ + missed) * 10 < compared, "{lower_occ} {missed} {compared}");
    }

    /// Candidates with given cheap bounds, tight bounds and costs (`None`: invalid).
    struct Synthetic {
        tight: Vec<Option<f64>>,
        cost: Vec<Option<f64>>,
        scored: Vec<usize>,
        kept: Vec<usize>,
    }

    impl Candidates for Synthetic {
        fn tighten(&mut self, k: usize) -> Option<f64> {
            self.tight[k]
        }
        fn score(&mut self, k: usize) -> Option<f64> {
            self.scored.push(k);
            self.cost[k]
        }
        fn keep(&mut self) {
            self.kept.push(*self.scored.last().unwrap());
        }
    }

    #[test]
    fn the_bounded_search_finds_the_first_cheapest_candidate_ties_included() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut skipped = 0;
        for case in 0..2_000 {
            let n = rng.random_range(0..40);
            // Few distinct values, so equal costs under different bounds are common.
            let cost: Vec<Option<f64>> =
                (0..n).map(|_| rng.random_bool(0.8).then(|| rng.random_range(0..6) as f64 * 0.5)).collect();
            let tight: Vec<Option<f64>> = cost
                .iter()
                .map(|c| match c {
                    Some(c) => Some(c - rng.random_range(0..=(*c * 2.0) as u32) as f64 * 0.5),
                    None => rng.random_bool(0.5).then_some(1.0), // invalid: a bound or not
                })
                .collect();
            let cheap: Vec<f64> = tight.iter().map(|t| t.map_or(0.0, |t| t * rng.random_range(0.0..=1.0))).collect();
            // Scoring all in index order, keeping each strictly cheaper one.
            let mut expected: Option<(f64, usize)> = None;
            for (k, c) in cost.iter().enumerate() {
                if let Some(c) = *c
                    && expected.is_none_or(|(b, _)| c < b)
                {
                    expected = Some((c, k));
                }
            }
            let mut heap: std::collections::BinaryHeap<Candidate> =
                cheap.iter().enumerate().map(|(k, &b)| Candidate::new(b, k, false)).collect();
            let mut syn = Synthetic { tight, cost, scored: vec![], kept: vec![] };
            let found = first_cheapest(&mut syn, &mut heap);
            assert_eq!(found, expected.map(|(_, k)| k), "case {case}");
            assert_eq!(syn.kept.last().copied(), found, "case {case}: the kept rollout is the one returned");
            skipped += n - syn.scored.len();
        }
        assert!(skipped > 10_000, "only {skipped} candidates skipped");
    }

    #[test]
    fn bounded_scoring_chooses_the_rollout_that_scoring_all_of_them_chooses() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (mut scored_fewer, mut cases) = (0, 0);
        for case in 0..300 {
            let mut map = open_costmap();
            // Clutter of every cost class, denser in some scenes (ties and invalid rollouts too).
            for _ in 0..rng.random_range(0..120) {
                let (x, y) = (rng.random_range(40..200), rng.random_range(20..180));
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    map.set_cost(
                        x + dx,
                        y + dy,
                        [LETHAL, INSCRIBED, NO_INFORMATION, 180, 60, 1][rng.random_range(0..6)],
                    );
                }
            }
            let mut cfg = PlannerConfig::default();
            cfg.max_vel_x = rng.random_range(0.2..2.0);
            cfg.max_vel_theta = rng.random_range(0.31..std::f64::consts::PI);
            cfg.min_vel_theta = -cfg.max_vel_theta;
            cfg.vx_samples = rng.random_range(4..21);
            cfg.vtheta_samples = rng.random_range(8..41);
            cfg.occdist_scale = rng.random_range(0.1..1.5);
            cfg.path_distance_bias = rng.random_range(0.1..2.0);
            cfg.goal_distance_bias = rng.random_range(0.01..1.0);
            if case % 10 == 0 {
                cfg.occdist_scale = 0.0; // exact ties between rollouts of equal distances
            }
            if case % 10 == 1 {
                // Round weights and two cost classes: rollouts of equal cost whose bounds differ
                // (the obstacle maximum lies before the last point), so the index decides.
                (cfg.occdist_scale, cfg.path_distance_bias, cfg.goal_distance_bias) = (0.5, 0.5, 0.5);
                for y in 0..map.size_y() {
                    for x in 0..map.size_x() {
                        let v = map.cost(x, y);
                        if v != FREE && v != LETHAL {
                            map.set_cost(x, y, 128);
                        }
                    }
                }
            }
            let plan: Vec<PlanPose> = {
                let bend = rng.random_range(-0.3..0.3);
                (0..=80).map(|i| [i as f64 * 0.05, bend * (i as f64 * 0.05).powi(2), 0.0]).collect()
            };
            let pose = [rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2), rng.random_range(-1.0..1.0)];
            let vel = Vel { x: rng.random_range(0.0..0.6), y: 0.0, th: rng.random_range(-0.8..0.8) };
            let mut planners: Vec<TrajectoryPlanner> = [false, true]
                .map(|bound| {
                    let mut tp = TrajectoryPlanner::new(cfg.clone(), jackal_footprint(), 0.05);
                    tp.bound_rollouts = bound;
                    tp.update_plan(&plan);
                    tp
                })
                .into();
            // A few cycles in a row, so the oscillation and escape state is compared too.
            for step in 0..3 {
                let p = [pose[0] + 0.01 * step as f64, pose[1], pose[2]];
                let [all, bounded] = [0, 1].map(|i| planners[i].find_best_path(&map, p, vel));
                assert_eq!(
                    (all.xv, all.thetav, all.cost, &all.points),
                    (bounded.xv, bounded.thetav, bounded.cost, &bounded.points),
                    "case {case} step {step}"
                );
                let flags = |tp: &TrajectoryPlanner| {
                    (tp.rotating_left, tp.rotating_right, tp.stuck_left, tp.stuck_right, tp.escaping)
                };
                assert_eq!(flags(&planners[0]), flags(&planners[1]), "case {case} step {step}");
            }
            cases += 1;
            // Did bounding actually skip work here? Count the rollouts each scored.
            let count = |bound: bool| {
                let mut tp = TrajectoryPlanner::new(cfg.clone(), jackal_footprint(), 0.05);
                tp.bound_rollouts = bound;
                tp.update_plan(&plan);
                tp.find_best_path(&map, pose, vel);
                tp.generated
            };
            scored_fewer += (count(true) < count(false)) as usize;
        }
        assert!(scored_fewer * 2 > cases, "bounding skipped rollouts in only {scored_fewer} of {cases} scenes");
    }

    #[test]
    fn outline_cache_gives_the_same_footprint_costs_as_walking_every_outline() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut map = open_costmap();
        for _ in 0..2_000 {
            let (x, y) = (rng.random_range(0..200), rng.random_range(0..200));
            map.set_cost(x, y, [LETHAL, NO_INFORMATION, 253, 180, 30, 1][rng.random_range(0..6)]);
        }
        let fp = jackal_footprint();
        let mut cache = OutlineCache::default();
        let (mut hits, mut off_map) = (0, 0);
        let mut last: (f64, f64, f64) = (0.0, 0.0, 0.0);
        for i in 0..20_000 {
            // Half the poses are a small step from the previous one, as along a rollout; some
            // reach past the map's edge.
            let (x, y, th) = if i % 2 == 1 {
                (last.0 + rng.random_range(-0.02..0.02), last.1 + rng.random_range(-0.02..0.02), last.2 + 0.01)
            } else {
                (rng.random_range(-5.2..5.2), rng.random_range(-5.2..5.2), rng.random_range(-3.2..3.2))
            };
            last = (x, y, th);
            if map.world_to_map(x, y).is_none() {
                continue;
            }
            let before = cache.slots.iter().filter(|s| s.generation == cache.generation).count();
            let cached = cache.cost(&map, &fp, x, y, th.sin_cos());
            hits += (cache.slots.iter().filter(|s| s.generation == cache.generation).count() == before) as usize;
            off_map += (cache.verts.len() < fp.len()) as usize;
            assert_eq!(cached, footprint_cost(&map, &fp, x, y, th), "at ({x}, {y}, {th})");
            if i % 5_000 == 0 {
                cache.clear();
            }
        }
        assert!(hits > 2_000 && off_map > 50, "{hits} lookups without a walk, {off_map} poses off the map");
    }

    #[test]
    fn on_an_open_straight_plan_the_planner_drives_forward_fast() {
        let map = open_costmap();
        let mut lp = LocalPlanner::new(PlannerConfig::default(), jackal_footprint(), 0.05);
        lp.set_plan(&straight_plan());
        let cmd = lp.compute_velocity_commands(&map, [0.0, 0.0, 0.0], Vel::default());
        assert!(cmd.ok);
        // From rest the window allows up to 0.5 m/s (10 m/s² × 0.05 s); straight ahead is best.
        assert!((cmd.vel.x - 0.5).abs() < 1e-9, "{cmd:?}");
        assert_eq!(cmd.vel.th, 0.0);
    }

    #[test]
    fn meter_scoring_scales_path_and_goal_weights_only() {
        let cfg = PlannerConfig { meter_scoring_applied: true, ..Default::default() };
        let tp = TrajectoryPlanner::new(cfg, jackal_footprint(), 0.05);
        let (p, g, o) = tp.weights();
        assert!((p - 0.0375).abs() < 1e-12 && (g - 0.05).abs() < 1e-12 && o == 0.1);
        let tp = TrajectoryPlanner::new(PlannerConfig::default(), jackal_footprint(), 0.05);
        assert_eq!(tp.weights(), (0.75, 1.0, 0.1));
    }

    #[test]
    fn footprint_cost_is_outline_only() {
        let mut map = open_costmap();
        let fp = jackal_footprint();
        let (cx, cy) = map.world_to_map(0.0, 0.0).unwrap();
        map.set_cost(cx, cy, LETHAL); // under the robot centre: not on the outline
        assert_eq!(footprint_cost(&map, &fp, 0.0, 0.0, 0.0), 0.0);
        let (ex, ey) = map.world_to_map(0.31, 0.0).unwrap();
        map.set_cost(ex, ey, 200);
        assert_eq!(footprint_cost(&map, &fp, 0.0, 0.0, 0.0), 200.0);
        map.set_cost(ex, ey, LETHAL);
        assert_eq!(footprint_cost(&map, &fp, 0.0, 0.0, 0.0), -1.0);
        map.set_cost(ex, ey, NO_INFORMATION);
        assert_eq!(footprint_cost(&map, &fp, 0.0, 0.0, 0.0), -2.0);
    }

    #[test]
    fn crop_includes_the_first_point_past_the_circle_and_prune_drops_passed_points() {
        let map = open_costmap();
        let plan: Vec<PlanPose> = (0..200).map(|i| [-2.0 + i as f64 * 0.05, 0.0, 0.0]).collect();
        let mut out = vec![];
        assert!(transform_global_plan(&plan, [0.0, 0.0, 0.0], &map, &mut out));
        // Threshold 5.0 m: x from −2.0 to 5.0, plus the first point past it (5.05).
        assert!((out.last().unwrap()[0] - 5.05).abs() < 1e-9, "{:?}", out.last());
        let mut global = plan.clone();
        prune_plan([0.0, 0.0, 0.0], &mut out, &mut global);
        assert!((out[0][0] + 0.95).abs() < 1e-9, "{:?}", out[0]);
        assert_eq!(global.len(), plan.len() - 21);
    }
}
