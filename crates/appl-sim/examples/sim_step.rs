//! The cost of one `Sim::step` (50 ms) in each physics, over whole path-follower episodes on
//! the 50 test worlds, measured in one sitting, best of three passes:
//! `cargo run --release -p appl-sim --example sim_step`.
use appl_sim::{FollowConfig, PathFollower, Physics, Sim, SimConfig};
use appl_world::World;
use std::time::Instant;

fn main() {
    let worlds: Vec<World> = (250..300).map(|i| World::barn(i).unwrap()).collect();
    let mut best = [f64::INFINITY; 2];
    for _ in 0..3 {
        for (k, physics) in [Physics::Ideal, Physics::Jackal].into_iter().enumerate() {
            let mut sim = Sim::new(SimConfig::with_physics(physics)).unwrap();
            let (mut steps, mut wall) = (0u64, 0.0);
            for (seed, w) in worlds.iter().enumerate() {
                let mut obs = sim.reset(w, seed as u64);
                let mut follower = PathFollower::new(w, FollowConfig::default(), &sim.config().laser);
                while !sim.status().is_done() {
                    let cmd = follower.command(&obs);
                    let t0 = Instant::now();
                    obs = sim.step(cmd).observation;
                    wall += t0.elapsed().as_secs_f64();
                    steps += 1;
                }
            }
            best[k] = best[k].min(wall * 1e6 / steps as f64);
        }
    }
    println!("Sim::step: ideal {:.2} µs, jackal {:.2} µs ({:.2}×)", best[0], best[1], best[1] / best[0]);
}
