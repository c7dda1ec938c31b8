//! The context rule's four quantities at every look while Default DWA drives BARN worlds, as CSV
//! (world, t, c0, c1, width, turn, context), so the thresholds can be checked against their
//! distributions:
//! `cargo run --release -p appl-learn --example context_geometry -- [WORLDS] > g.csv`
//! (default: every fifth training world).
use appl_learn::baselines::appli::context::Geometry;
use appl_learn::baselines::appli::train::{AppliHyper, plan_ahead};
use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Drive, Navigator};
use appl_nav::params::ParamSet;
use appl_sim::{Sim, SimConfig};

fn main() {
    // Default: every fifth training world.
    let spec = std::env::args()
        .nth(1)
        .unwrap_or_else(|| (0..250).step_by(5).map(|w| format!("barn:{w}")).collect::<Vec<_>>().join(","));
    let worlds = spec.parse::<appl_world::spec::WorldSpec>().expect("a world spec").load().expect("worlds");
    let hyper = AppliHyper::default();
    let rule = hyper.context_rule;
    let sim_cfg = SimConfig::default();
    println!("world,t,c0,c1,width,turn,context");
    for world in &worlds {
        let mut sim = Sim::new(sim_cfg.clone()).expect("sim");
        let mut nav = Navigator::new(NavConfig::default(), &ParamSet::default_dwa(), &sim_cfg.laser).expect("nav");
        let mut drive = Drive::start(world, &mut sim, &mut nav, 0, "default", false);
        loop {
            let pose = sim.pose();
            let ahead = plan_ahead(&nav, &sim);
            if let Some(g) = Geometry::measure(world, [pose.x, pose.y, pose.yaw], &ahead, rule.lookahead_m) {
                let context = rule.label(world, [pose.x, pose.y, pose.yaw], &ahead);
                let name = context.map_or("none", |c| c.set_name());
                println!(
                    "{},{:.2},{:.3},{:.3},{:.3},{:.3},{name}",
                    world.name,
                    drive.latest().time,
                    g.c0,
                    g.c1,
                    g.width,
                    g.turn
                );
            }
            if drive.run_ticks(&mut sim, &mut nav, hyper.label_every_ticks) {
                break;
            }
        }
    }
}
