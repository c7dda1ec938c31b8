//! Times navfn alone on global costmaps recorded from real Default-DWA drives: the fastest of
//! several passes, so a busy machine disturbs it little. Each recorded case is planned from two
//! neighbouring robot cells in turn, so every call is a full propagation (no cached plan).
//!
//! `cargo run --release -p appl-nav --example navfn_replay [-- WORLDS [PASSES]]`

use appl_nav::costmap::Costmap2D;
use appl_nav::move_base::NavConfig;
use appl_nav::navfn::{NavFn, PlanPose};
use appl_nav::navigator::{Navigator, Planner};
use appl_nav::params::ParamSet;
use appl_sim::{Sim, SimConfig};
use appl_world::World;
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let worlds: Vec<usize> = args
        .next()
        .map_or(vec![250, 262, 274, 286, 298], |s| s.split(',').map(|w| w.parse().expect("world index")).collect());
    let passes: usize = args.next().map_or(5, |s| s.parse().expect("passes"));

    // Record (costmap, robot, goal) every 40 ticks of each drive.
    let mut cases: Vec<(Costmap2D, [f64; 2], PlanPose)> = Vec::new();
    let sim_cfg = SimConfig::default();
    let mut sim = Sim::new(sim_cfg.clone()).unwrap();
    let mut nav = Navigator::new(NavConfig::default(), &ParamSet::default_dwa(), &sim_cfg.laser).unwrap();
    for &w in &worlds {
        let world = World::barn(w).unwrap();
        let mut obs = sim.reset(&world, 0);
        nav.reset(&world, &obs);
        let mut tick = 0;
        while !sim.status().is_done() {
            let cmd = nav.step(&obs);
            let plan = nav.move_base.latest_plan();
            if tick % 40 == 20 && plan.len() > 1 {
                let robot = [plan[0][0] + 0.025, plan[0][1] + 0.025];
                cases.push((nav.move_base.global.master().clone(), robot, *plan.last().unwrap()));
            }
            obs = sim.step(cmd).observation;
            tick += 1;
        }
    }

    let mut planners: Vec<NavFn> = cases.iter().map(|_| NavFn::new()).collect();
    let mut best = f64::INFINITY;
    let mut updates = 0;
    for pass in 0..passes {
        let t0 = Instant::now();
        let before: u64 = planners.iter().map(|p| p.stats.cell_updates).sum();
        for ((map, robot, goal), nf) in cases.iter_mut().zip(&mut planners) {
            for dx in [0.0, 0.05] {
                let _ = std::hint::black_box(nf.make_plan(map, None, [robot[0] + dx, robot[1]], *goal));
            }
        }
        let dt = t0.elapsed().as_secs_f64();
        updates = planners.iter().map(|p| p.stats.cell_updates).sum::<u64>() - before;
        // The first pass also translates every map.
        if pass > 0 {
            best = best.min(dt);
        }
    }
    let plans = 2 * cases.len();
    println!(
        "navfn replay: {} cases × 2 robot cells, best of {} passes: {:.1} µs per plan, {:.0} cell updates per plan, {:.2} ns per update",
        cases.len(),
        passes - 1,
        best * 1e6 / plans as f64,
        updates as f64 / plans as f64,
        best * 1e9 / updates as f64
    );
}
