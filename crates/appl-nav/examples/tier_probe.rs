//! navfn's share of the stack in each tier: the same drives (θ1, 10 BARN test worlds, 600 ticks
//! each) in the faithful and the fast tier, with the cost per tick of the whole stack and of the
//! global planner, and navfn's cell updates per propagation.
//!
//! `cargo run --release -p appl-nav --example tier_probe`
use appl_nav::move_base::{NavConfig, Tier};
use appl_nav::navigator::{Navigator, Phase, Planner};
use appl_nav::params::ParamSet;
use appl_sim::{Sim, SimConfig};
use appl_world::World;
use std::time::Instant;

fn main() {
    for tier in [Tier::Faithful, Tier::Fast] {
        let cfg = SimConfig::default();
        let mut sim = Sim::new(cfg.clone()).unwrap();
        let mut nav =
            Navigator::new(NavConfig { tier, ..Default::default() }, &ParamSet::default_dwa(), &cfg.laser).unwrap();
        let (mut ticks, mut navfn_s, mut stack_s) = (0u64, 0.0, 0.0);
        let (mut propagations, mut updates) = (0u64, 0u64);
        for w in (250..300).step_by(5) {
            let world = World::barn(w).unwrap();
            let mut obs = sim.reset(&world, 0);
            nav.reset(&world, &obs);
            for _ in 0..600 {
                let t0 = Instant::now();
                let (mut costmap_done, mut planner_done) = (t0, t0);
                let cmd = nav.step_with(&obs, &mut |phase| match phase {
                    Phase::GlobalCostmap => costmap_done = Instant::now(),
                    Phase::GlobalPlanner => planner_done = Instant::now(),
                    _ => {}
                });
                stack_s += t0.elapsed().as_secs_f64();
                navfn_s += (planner_done - costmap_done).as_secs_f64();
                ticks += 1;
                let step = sim.step(cmd);
                obs = step.observation;
                if step.status.is_done() {
                    break;
                }
            }
            let stats = nav.move_base.navfn_stats();
            propagations += stats.propagations;
            updates += stats.cell_updates;
        }
        println!(
            "{}: {ticks} ticks, stack {:.0} µs per tick, of which navfn {:.0} µs; {:.0} cell updates per propagation",
            tier.name(),
            stack_s * 1e6 / ticks as f64,
            navfn_s * 1e6 / ticks as f64,
            updates as f64 / propagations as f64
        );
    }
}
