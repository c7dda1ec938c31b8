//! Drives θ1 on the given worlds and runs in both physics and prints one line per episode:
//! `cargo run --release -p appl-nav --example physics_probe -- barn:35:1 barn:74:5`.
use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Navigator, run_episode};
use appl_nav::params::ParamSet;
use appl_sim::{Physics, Sim, SimConfig};
use appl_world::seed::{derive, label};

fn main() {
    for arg in std::env::args().skip(1) {
        let (world, run) = arg.rsplit_once(':').expect("WORLD:RUN");
        let run: u64 = run.parse().expect("run");
        let w = world.parse::<appl_world::spec::WorldSpec>().unwrap().load().unwrap().remove(0);
        let seed = derive(0, &[label(&w.name), run]);
        for physics in [Physics::Ideal, Physics::Jackal] {
            let cfg = SimConfig::with_physics(physics);
            let mut sim = Sim::new(cfg.clone()).unwrap();
            let mut nav = Navigator::new(NavConfig::default(), &ParamSet::default_dwa(), &cfg.laser).unwrap();
            let t = std::time::Instant::now();
            let out = run_episode(&w, &mut sim, &mut nav, seed, "theta1", false, &mut |_| None).unwrap();
            let r = out.record;
            let est = sim.odometry();
            let truth = appl_sim::odometry::world_to_frame(&est.origin, &sim.pose());
            println!(
                "{arg} {physics}: success {} collided {} time {:.2} s, path {:.2} m, plans {}, switches {}, estimate off by {:.3} m ({:.2} s wall)",
                r.success,
                r.collided,
                r.time_s,
                r.path_length_m,
                nav.move_base.plans_made,
                nav.move_base.plan_switches,
                (est.pose.x - truth.x).hypot(est.pose.y - truth.y),
                t.elapsed().as_secs_f64()
            );
        }
    }
}
