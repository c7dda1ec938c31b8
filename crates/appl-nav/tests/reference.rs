//! The product's navfn and TrajectoryPlanner against reference implementations written plainly
//! from the spec (`spec/`), on random costmaps and on costmaps recorded from real BARN drives:
//! potentials bit for bit, plans, footprint costs, both MapGrid fields and every rollout.
//!
//! Each reference can also run with a deliberate defect (`Mutation`); the corpus must expose
//! every one, which shows the comparisons can fail and that the corpus reaches the code paths
//! those defects live on (the quadratic branch, the 10 000-entry buffer limit, the push order,
//! the gradient's interpolation, the grid-following fallback, the closing edge, the line numerator, the robot's exemption, unknown cells, the local goal).

mod spec;

use appl_nav::costmap::Costmap2D;
use appl_nav::move_base::{MoveBase, NavConfig};
use appl_nav::navfn::{NavFn, PlanError, PlanPose};
use appl_nav::navigator::{Navigator, Planner};
use appl_nav::params::{PARAMS, ParamSet};
use appl_nav::trajectory::{PlannerConfig, TrajectoryPlanner, Vel, footprint_cost};
use appl_sim::{Sim, SimConfig};
use appl_world::World;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use spec::{Grid, local, navfn};
use std::sync::OnceLock;

fn grid_of(map: &Costmap2D) -> Grid {
    Grid {
        nx: map.size_x(),
        ny: map.size_y(),
        resolution: map.resolution(),
        origin: map.origin(),
        data: map.data().to_vec(),
    }
}

// ---------------------------------------------------------------------------------------------
// Corpora

/// What a real drive gives both planners at one tick.
#[derive(Clone)]
struct Recorded {
    global: Costmap2D,
    robot: [f64; 3],
    goal: PlanPose,
    local: Costmap2D,
    vel: Vel,
    cropped_plan: Vec<PlanPose>,
    cfg: PlannerConfig,
    weights: (f64, f64, f64),
    footprint: Vec<[f64; 2]>,
}

/// Drives four BARN worlds, switching through the library θ1…θ7 every second (so inflation radii
/// and sample counts vary), and records both costmaps every 15 ticks.
fn recorded() -> &'static [Recorded] {
    static CASES: OnceLock<Vec<Recorded>> = OnceLock::new();
    CASES.get_or_init(|| {
        let sim_cfg = SimConfig::default();
        let mut sim = Sim::new(sim_cfg.clone()).unwrap();
        let mut nav = Navigator::new(NavConfig::default(), &ParamSet::default_dwa(), &sim_cfg.laser).unwrap();
        let mut cases = Vec::new();
        for (w, world_index) in [3usize, 97, 181, 262].into_iter().enumerate() {
            let world = World::barn(world_index).unwrap();
            let mut obs = sim.reset(&world, w as u64);
            nav.reset(&world, &obs);
            for tick in 0..300 {
                if tick % 20 == 0 {
                    nav.set_params(&ParamSet::library((tick / 20 + w) % 7)).unwrap();
                }
                let pose = nav.to_odom(&obs.pose);
                let vel = Vel { x: obs.velocity.v, y: 0.0, th: obs.velocity.w };
                let cmd = nav.step(&obs);
                let mb = &nav.move_base;
                let lp = &mb.local_planner;
                if tick % 15 == 7 && mb.latest_plan().len() > 1 && !lp.transformed_plan.is_empty() {
                    cases.push(Recorded {
                        global: mb.global.master().clone(),
                        robot: pose,
                        goal: *mb.latest_plan().last().unwrap(),
                        local: mb.local.master().clone(),
                        vel,
                        cropped_plan: lp.transformed_plan.clone(),
                        cfg: lp.tp.cfg.clone(),
                        weights: lp.tp.weights(),
                        footprint: mb.local.footprint().to_vec(),
                    });
                }
                let step = sim.step(cmd);
                if step.status.is_done() {
                    break;
                }
                obs = step.observation;
            }
        }
        assert!(cases.len() >= 60, "only {} recorded cases", cases.len());
        cases
    })
}

/// A random costmap: lethal discs with an inflated band (a decaying cost computed here, not by
/// the inflation layer), unknown rectangles, and scattered cells of any value.
fn random_costmap(rng: &mut ChaCha8Rng, nx: usize, ny: usize, origin: [f64; 2]) -> Costmap2D {
    let mut map = Costmap2D::new(nx, ny, 0.05, origin, 0);
    let data = map.data_mut();
    for _ in 0..rng.random_range(0..4) {
        let (x0, y0) = (rng.random_range(0..nx), rng.random_range(0..ny));
        let (w, h) = (rng.random_range(1..nx / 3 + 2), rng.random_range(1..ny / 3 + 2));
        for y in y0..(y0 + h).min(ny) {
            for x in x0..(x0 + w).min(nx) {
                data[y * nx + x] = 255;
            }
        }
    }
    let discs = rng.random_range(0..(nx * ny / 300).max(2));
    for _ in 0..discs {
        let (cx, cy) = (rng.random_range(0..nx) as f64, rng.random_range(0..ny) as f64);
        let core = rng.random_range(0.0..2.5);
        let band = rng.random_range(0.0..12.0);
        let (x0, x1) = ((cx - core - band).max(0.0) as usize, ((cx + core + band) as usize + 1).min(nx));
        let (y0, y1) = ((cy - core - band).max(0.0) as usize, ((cy + core + band) as usize + 1).min(ny));
        for y in y0..y1 {
            for x in x0..x1 {
                let d = (x as f64 - cx).hypot(y as f64 - cy);
                let v = if d <= core {
                    254
                } else if d <= core + 1.5 {
                    253
                } else if d <= core + band {
                    (252.0 * (-0.4 * (d - core - 1.5)).exp()) as u8
                } else {
                    continue;
                };
                let k = y * nx + x;
                data[k] = data[k].max(v).min(if data[k] == 255 { 255 } else { 254 });
            }
        }
    }
    for _ in 0..rng.random_range(0..nx * ny / 20 + 1) {
        let k = rng.random_range(0..nx * ny);
        data[k] = rng.random_range(0..=255);
    }
    map
}

// ---------------------------------------------------------------------------------------------
// navfn

/// What the product's navfn returned for one call.
struct ProductPlan {
    result: Result<Vec<PlanPose>, PlanError>,
    potentials: Vec<f32>,
    path_cells: Vec<[f32; 2]>,
}

/// One navfn case: the map as the product saw it (robot cell already FREE), the robot and goal.
struct NavfnCase {
    label: String,
    map: Costmap2D,
    robot: [f64; 2],
    goal: PlanPose,
    product: ProductPlan,
}

/// The window of cells where `a` and `b` differ, `[x0, y0, xn, yn)`.
fn changed_window(a: &Costmap2D, b: &Costmap2D) -> Option<[usize; 4]> {
    let nx = a.size_x();
    let mut w: Option<[usize; 4]> = None;
    for (k, (&p, &q)) in a.data().iter().zip(b.data()).enumerate() {
        if p != q {
            let (x, y) = (k % nx, k / nx);
            let v = w.get_or_insert([x, y, x + 1, y + 1]);
            *v = [v[0].min(x), v[1].min(y), v[2].max(x + 1), v[3].max(y + 1)];
        }
    }
    w
}

/// Plans every case with one product instance, passing it only the changed window between
/// consecutive maps of one size (so its cost cache, plan reuse and partial resets all work).
fn run_product(cases: Vec<(String, Costmap2D, [f64; 2], PlanPose)>) -> Vec<NavfnCase> {
    let mut nf = NavFn::new();
    let mut previous: Option<Costmap2D> = None;
    let mut out = Vec::new();
    for (label, mut map, robot, goal) in cases {
        let changed = match &previous {
            Some(p) if p.size_x() == map.size_x() && p.size_y() == map.size_y() => changed_window(p, &map),
            _ => Some([0, 0, map.size_x(), map.size_y()]),
        };
        let result = nf.make_plan(&mut map, changed, robot, goal);
        let (nx, ny) = (map.size_x(), map.size_y());
        let potentials = match result {
            Err(PlanError::RobotOffMap | PlanError::GoalOffMap) => vec![],
            _ => (0..ny).flat_map(|y| (0..nx).map(move |x| (x, y))).map(|(x, y)| nf.potential(x, y)).collect(),
        };
        let product = ProductPlan { result, potentials, path_cells: nf.path_cells.clone() };
        previous = Some(map.clone());
        out.push(NavfnCase { label, map, robot, goal, product });
    }
    out
}

/// Compares one product plan with the reference's; `Err` describes the first difference.
fn check_navfn(case: &NavfnCase, mutation: navfn::Mutation) -> Result<usize, String> {
    let g = grid_of(&case.map);
    let (Some(robot), Some(goal)) =
        (g.world_to_map(case.robot[0], case.robot[1]), g.world_to_map(case.goal[0], case.goal[1]))
    else {
        return match case.product.result {
            Err(PlanError::RobotOffMap | PlanError::GoalOffMap) => Ok(0),
            _ => Err("product planned from or to a cell off the map".into()),
        };
    };
    // The product wrote FREE into the robot cell (the NavfnROS side effect) before planning.
    if g.at(robot) != 0 {
        return Err(format!("robot cell holds {} after make_plan, not FREE", g.at(robot)));
    }
    let r = navfn::plan(&g.data, g.nx, g.ny, robot, goal, mutation);
    for (k, (p, q)) in case.product.potentials.iter().zip(&r.potentials).enumerate() {
        if p.to_bits() != q.to_bits() {
            return Err(format!("potential of cell ({}, {}): product {p}, reference {q}", k % g.nx, k / g.nx));
        }
    }
    if case.product.potentials.len() != r.potentials.len() {
        return Err("potential arrays differ in size".into());
    }
    match (&r.path, &case.product.result) {
        (None, Err(PlanError::NoPotentialAtGoal)) => Ok(r.dropped_pushes),
        (Some(path), Ok(plan)) => {
            if &case.product.path_cells != path {
                return Err(format!(
                    "path cells differ: product {} points, reference {}",
                    case.product.path_cells.len(),
                    path.len()
                ));
            }
            // §2.7: corner-referenced, reversed (robot first), yaw 0, then the goal pose.
            let mut expected: Vec<PlanPose> = path
                .iter()
                .rev()
                .map(|p| [g.origin[0] + p[0] as f64 * g.resolution, g.origin[1] + p[1] as f64 * g.resolution, 0.0])
                .collect();
            expected.push(case.goal);
            if plan != &expected {
                return Err("world plan differs from the reference path's conversion".into());
            }
            Ok(r.dropped_pushes)
        }
        (r, p) => Err(format!(
            "outcome differs: reference {:?}, product {:?}",
            r.as_ref().map(|p| p.len()),
            p.as_ref().map(|p| p.len())
        )),
    }
}

/// Random maps of many sizes (start and goal anywhere, in obstacles too), the same map re-planned
/// from neighbouring robot cells, one open map wide enough to fill the priority buffers, and the
/// recorded BARN global costmaps planned from the robot and from random free cells.
fn navfn_cases() -> &'static [NavfnCase] {
    static CASES: OnceLock<Vec<NavfnCase>> = OnceLock::new();
    CASES.get_or_init(|| {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let mut raw = Vec::new();
        for i in 0..240 {
            let (nx, ny) = if i % 40 == 0 { (300, 260) } else { (rng.random_range(5..120), rng.random_range(5..120)) };
            let origin = [rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)];
            let map = random_costmap(&mut rng, nx, ny, origin);
            let o = map.origin();
            let anywhere = |rng: &mut ChaCha8Rng| {
                [
                    o[0] + rng.random_range(-0.1..nx as f64 * 0.05 + 0.1),
                    o[1] + rng.random_range(-0.1..ny as f64 * 0.05 + 0.1),
                ]
            };
            let robot = anywhere(&mut rng);
            let goal = anywhere(&mut rng);
            let goal = [goal[0], goal[1], rng.random_range(-3.0..3.0)];
            raw.push((format!("random {i} ({nx}×{ny})"), map.clone(), robot, goal));
            if i % 3 == 0 {
                // The same map again: from the same cell (a reused plan), then a neighbouring one.
                raw.push((format!("random {i} again"), map.clone(), robot, goal));
                raw.push((format!("random {i} moved"), map, [robot[0] + 0.05, robot[1]], goal));
            }
        }
        // Wide, with costs of every passable value: cells wait in OVER for several threshold
        // steps, so the wavefront's ring outgrows the 10 000-entry buffers.
        let mut wide = Costmap2D::new(2000, 2000, 0.05, [0.0, 0.0], 0);
        wide.data_mut().iter_mut().for_each(|v| *v = rng.random_range(0..=252));
        raw.push(("wide 2000×2000".into(), wide, [50.0, 50.0], [99.0, 98.0, 0.0]));
        for (i, rec) in recorded().iter().enumerate() {
            raw.push((format!("BARN recorded {i}"), rec.global.clone(), [rec.robot[0], rec.robot[1]], rec.goal));
            if i % 2 == 0 {
                let (nx, ny) = (rec.global.size_x(), rec.global.size_y());
                let free: Vec<usize> = (0..nx * ny).filter(|&k| rec.global.data()[k] < 128).collect();
                let k = free[rng.random_range(0..free.len())];
                let (wx, wy) = rec.global.map_to_world(k % nx, k / nx);
                raw.push((format!("BARN recorded {i}, another start"), rec.global.clone(), [wx, wy], rec.goal));
            }
        }
        run_product(raw)
    })
}

#[test]
fn navfn_potentials_and_plans_equal_the_reference_bit_for_bit() {
    let cases = navfn_cases();
    let mut dropped_cases = 0;
    let mut planned = 0;
    let mut unreachable = 0;
    for case in cases {
        let dropped = check_navfn(case, navfn::Mutation::None).unwrap_or_else(|e| panic!("{}: {e}", case.label));
        dropped_cases += (dropped > 0) as usize;
        match case.product.result {
            Ok(_) => planned += 1,
            Err(PlanError::NoPotentialAtGoal) => unreachable += 1,
            Err(_) => {}
        }
    }
    // The corpus must reach every outcome, including full priority buffers.
    assert!(planned > 150 && unreachable > 20, "{planned} planned, {unreachable} unreachable");
    assert!(dropped_cases >= 1, "no case filled a priority buffer");
}

#[test]
fn every_navfn_mutation_is_caught() {
    use navfn::Mutation::*;
    for mutation in
        [SwappedQuadraticBranch, BufferLimitOffByOne, PushOrder, SwappedInterpolationWeights, NoFallbackNearUnreached]
    {
        let caught = navfn_cases().iter().any(|c| check_navfn(c, mutation).is_err());
        assert!(caught, "{mutation:?} passes every case");
    }
}

// ---------------------------------------------------------------------------------------------
// Footprint cost, MapGrid fields and rollouts

fn settings(cfg: &PlannerConfig, weights: (f64, f64, f64)) -> local::Settings {
    local::Settings {
        acc_lim: [cfg.acc_lim_x, cfg.acc_lim_y, cfg.acc_lim_theta],
        max_vel_x: cfg.max_vel_x,
        min_vel_x: cfg.min_vel_x,
        max_vel_theta: cfg.max_vel_theta,
        min_vel_theta: cfg.min_vel_theta,
        min_in_place_vel_theta: cfg.min_in_place_vel_theta,
        escape_vel: cfg.escape_vel,
        sim_time: cfg.sim_time,
        sim_granularity: cfg.sim_granularity,
        angular_sim_granularity: cfg.angular_sim_granularity,
        vx_samples: cfg.vx_samples,
        vtheta_samples: cfg.vtheta_samples,
        weights: [weights.0, weights.1, weights.2],
        heading_lookahead: cfg.heading_lookahead,
        sim_period: cfg.sim_period,
    }
}

/// One `findBestPath` input and what the product made of it.
struct LocalCase {
    label: String,
    map: Costmap2D,
    footprint: Vec<[f64; 2]>,
    plan: Vec<PlanPose>,
    pose: [f64; 3],
    vel: Vel,
    settings: local::Settings,
    rollouts: Vec<(f64, f64, f64, Vec<[f64; 3]>)>,
    best: (f64, f64, f64, Vec<[f64; 3]>),
    /// The product's (path, goal) distance at every cell, queried after the rollouts.
    fields: Vec<(u32, u32)>,
}

fn run_local(
    label: String,
    map: Costmap2D,
    footprint: Vec<[f64; 2]>,
    cfg: PlannerConfig,
    plan: Vec<PlanPose>,
    pose: [f64; 3],
    vel: Vel,
) -> LocalCase {
    let mut tp = TrajectoryPlanner::new(cfg.clone(), footprint.clone(), map.resolution());
    tp.update_plan(&plan);
    tp.record_rollouts = true;
    let best = tp.find_best_path(&map, pose, vel);
    let rollouts = tp.rollouts.iter().map(|t| (t.xv, t.thetav, t.cost, t.points.clone())).collect();
    let (nx, ny) = (map.size_x(), map.size_y());
    let fields =
        (0..ny).flat_map(|y| (0..nx).map(move |x| (x, y))).map(|(x, y)| tp.grid_distances(&map, x, y)).collect();
    let settings = settings(&cfg, tp.weights());
    LocalCase {
        label,
        map,
        footprint,
        plan,
        pose,
        vel,
        settings,
        rollouts,
        best: (best.xv, best.thetav, best.cost, best.points),
        fields,
    }
}

/// A planner configuration for library set `k`, or for a random θ from the paper's box.
fn planner_config(rng: &mut ChaCha8Rng) -> (PlannerConfig, Vec<[f64; 2]>) {
    let params = if rng.random_bool(0.5) {
        ParamSet::library(rng.random_range(0..7))
    } else {
        let mut values = [0.0; 8];
        for (v, spec) in values.iter_mut().zip(PARAMS.iter()) {
            *v = rng.random_range(spec.min..=spec.max);
        }
        ParamSet { name: "random".into(), values }
    };
    let mb = MoveBase::new(NavConfig::default(), &params).unwrap();
    (mb.local_planner.tp.cfg.clone(), mb.local.footprint().to_vec())
}

fn local_cases() -> &'static [LocalCase] {
    static CASES: OnceLock<Vec<LocalCase>> = OnceLock::new();
    CASES.get_or_init(|| {
        let mut rng = ChaCha8Rng::seed_from_u64(22);
        let mut cases = Vec::new();
        for (i, rec) in recorded().iter().enumerate() {
            let case = run_local(
                format!("BARN recorded {i}"),
                rec.local.clone(),
                rec.footprint.clone(),
                rec.cfg.clone(),
                rec.cropped_plan.clone(),
                rec.robot,
                rec.vel,
            );
            // A planner built from the recorded configuration weighs as the live one did.
            assert_eq!(case.settings.weights, [rec.weights.0, rec.weights.1, rec.weights.2]);
            cases.push(case);
        }
        for i in 0..160 {
            let n = 200;
            let origin = [rng.random_range(-6.0..-4.0), rng.random_range(-6.0..-4.0)];
            let map = random_costmap(&mut rng, n, n, origin);
            let (cfg, footprint) = planner_config(&mut rng);
            let centre = [origin[0] + 5.0, origin[1] + 5.0];
            let mut pose = [
                centre[0] + rng.random_range(-1.5..1.5),
                centre[1] + rng.random_range(-1.5..1.5),
                rng.random_range(-3.2..3.2),
            ];
            if i % 10 == 0 {
                // Near the map's edge: vertices and rollouts leave the map.
                pose[0] = origin[0] + rng.random_range(0.05..0.5);
            }
            let vel = Vel {
                x: rng.random_range(0.0..cfg.max_vel_x),
                y: if i % 7 == 0 { rng.random_range(-0.05..0.05) } else { 0.0 },
                th: rng.random_range(cfg.min_vel_theta..cfg.max_vel_theta),
            };
            // A wandering plan from near the robot, sometimes out of the map.
            let mut plan = Vec::new();
            let (mut x, mut y, mut h) =
                (pose[0] + rng.random_range(-0.3..0.3), pose[1] + rng.random_range(-0.3..0.3), pose[2]);
            for _ in 0..rng.random_range(2..300) {
                plan.push([x, y, 0.0]);
                h += rng.random_range(-0.2..0.2);
                let step = rng.random_range(0.01..0.09);
                x += step * h.cos();
                y += step * h.sin();
            }
            cases.push(run_local(format!("random {i}"), map, footprint, cfg, plan, pose, vel));
        }
        cases
    })
}

/// Compares one product `findBestPath` with the reference's; `Err` describes the first difference.
fn check_local(case: &LocalCase, mutation: local::Mutation) -> Result<(), String> {
    let grid = grid_of(&case.map);
    let scene = local::Scene {
        map: &grid,
        footprint: &case.footprint,
        plan: &case.plan,
        pose: case.pose,
        vel: [case.vel.x, case.vel.y, case.vel.th],
        settings: &case.settings,
    };
    let within = local::filled_footprint(&grid, &case.footprint, case.pose);
    let path = local::field(&grid, &case.plan, &within, false, mutation);
    let goal = local::field(&grid, &case.plan, &[], true, mutation);
    for (k, &(p, g)) in case.fields.iter().enumerate() {
        if p as f64 != path.dist[k] || g as f64 != goal.dist[k] {
            return Err(format!(
                "grid distances at ({}, {}): product ({p}, {g}), reference ({}, {})",
                k % grid.nx,
                k / grid.nx,
                path.dist[k],
                goal.dist[k]
            ));
        }
    }
    let (rollouts, best) = local::find_best_path(&scene, mutation);
    if rollouts.len() != case.rollouts.len() {
        return Err(format!("{} rollouts, reference {}", case.rollouts.len(), rollouts.len()));
    }
    for (i, (p, r)) in case.rollouts.iter().zip(&rollouts).enumerate() {
        if (p.0, p.1, p.2) != (r.vx, r.vth, r.cost) || p.3 != r.points {
            return Err(format!(
                "rollout {i}: product (v {}, ω {}, cost {}, {} points), reference (v {}, ω {}, cost {}, {} points)",
                p.0,
                p.1,
                p.2,
                p.3.len(),
                r.vx,
                r.vth,
                r.cost,
                r.points.len()
            ));
        }
    }
    if (case.best.0, case.best.1, case.best.2) != (best.vx, best.vth, best.cost) || case.best.3 != best.points {
        return Err(format!(
            "chosen ({}, {}, {}) vs reference ({}, {}, {})",
            case.best.0, case.best.1, case.best.2, best.vx, best.vth, best.cost
        ));
    }
    Ok(())
}

#[test]
fn rollouts_grid_fields_and_choice_equal_the_reference() {
    let cases = local_cases();
    let (mut lethal, mut blocked, mut escapes, mut valid) = (0, 0, 0, 0);
    for case in cases {
        check_local(case, local::Mutation::None).unwrap_or_else(|e| panic!("{}: {e}", case.label));
        lethal += case.rollouts.iter().filter(|r| r.2 == -1.0).count();
        blocked += case.rollouts.iter().filter(|r| r.2 == -2.0).count();
        valid += case.rollouts.iter().filter(|r| r.2 >= 0.0).count();
        escapes += (case.best.0 < 0.0) as usize;
    }
    // The corpus must reach every kind of rollout outcome, and the escape branch.
    assert!(
        lethal > 500 && blocked > 100 && valid > 5000,
        "{lethal} lethal, {blocked} blocked, {valid} valid rollouts"
    );
    assert!(escapes > 0, "no case took the escape branch");
}

#[test]
fn every_rollout_mutation_is_caught() {
    use local::Mutation::*;
    for mutation in [OpenOutline, LineNumeratorZero, NoRobotExemption, UnknownPassable, LastInsideGoal] {
        let caught = local_cases().iter().any(|c| check_local(c, mutation).is_err());
        assert!(caught, "{mutation:?} passes every case");
    }
}

#[test]
fn footprint_costs_equal_the_reference_at_random_poses() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let mut outcomes = [0usize; 4]; // −3/−1 (off the map or lethal), −2, 0, > 0
    for case in local_cases().iter().step_by(4) {
        let grid = grid_of(&case.map);
        let o = grid.origin;
        for _ in 0..500 {
            let (x, y, th) =
                (o[0] + rng.random_range(-0.3..10.3), o[1] + rng.random_range(-0.3..10.3), rng.random_range(-7.0..7.0));
            let product = footprint_cost(&case.map, &case.footprint, x, y, th);
            let reference = local::footprint_cost(&grid, &case.footprint, x, y, th, local::Mutation::None);
            // The product returns −1 where 1.16.3+ returns −3 (a vertex or the centre off the
            // map): any negative cost ends a rollout as −1 alike, so only the value differs.
            let reference = if reference == -3.0 { -1.0 } else { reference };
            assert_eq!(product, reference, "{}: pose ({x}, {y}, {th})", case.label);
            let outcome = if product == -2.0 {
                1
            } else if product < 0.0 {
                0
            } else if product == 0.0 {
                2
            } else {
                3
            };
            outcomes[outcome] += 1;
        }
    }
    assert!(outcomes.iter().all(|&n| n > 50), "outcomes −1/−2/0/>0: {outcomes:?}");
}
