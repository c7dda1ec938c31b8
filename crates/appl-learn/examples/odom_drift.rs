//! How far the robot's odometry estimate drifts from the truth while Default DWA drives, and
//! what that does to APPLI's context labels: the rule reads the plan ahead in the true world,
//! and the plan lives in `odom`. Placed through the fixed `odom` origin, the plan is off by the
//! drift; placed relative to where the robot really is (the plan as the robot intends it, seen
//! from its true pose: what `plan_ahead` does), it is not. Prints, per world, the largest
//! drift and how many looks the two placements label differently:
//! `cargo run --release -p appl-learn --example odom_drift -- [WORLDS]` (default: every fifth
//! training world).
use appl_learn::baselines::appli::train::{AppliHyper, from_nearest, plan_ahead};
use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Drive, Navigator};
use appl_nav::params::ParamSet;
use appl_sim::{Sim, SimConfig};

fn main() {
    let spec = std::env::args()
        .nth(1)
        .unwrap_or_else(|| (0..250).step_by(5).map(|w| format!("barn:{w}")).collect::<Vec<_>>().join(","));
    let worlds = spec.parse::<appl_world::spec::WorldSpec>().expect("a world spec").load().expect("worlds");
    let hyper = AppliHyper::default();
    let rule = hyper.context_rule;
    let sim_cfg = SimConfig::default();
    let (mut looks, mut labelled, mut differ) = (0usize, 0usize, 0usize);
    let mut confusion = std::collections::BTreeMap::<(String, String), usize>::new();
    println!("world,looks,max_drift_m,max_yaw_drift_rad,labels_differ");
    for world in &worlds {
        let mut sim = Sim::new(sim_cfg.clone()).expect("sim");
        let mut nav = Navigator::new(NavConfig::default(), &ParamSet::default_dwa(), &sim_cfg.laser).expect("nav");
        let mut drive = Drive::start(world, &mut sim, &mut nav, 0, "default", false);
        let (mut n, mut max_d, mut max_yaw, mut n_differ) = (0usize, 0f64, 0f64, 0usize);
        loop {
            let truth = sim.pose();
            let odom = drive.latest().odom;
            let believed = odom.origin.transform([odom.pose.x, odom.pose.y]);
            max_d = max_d.max((believed[0] - truth.x).hypot(believed[1] - truth.y));
            max_yaw = max_yaw.max(appl_world::geometry::wrap_angle(odom.origin.yaw + odom.pose.yaw - truth.yaw).abs());
            // plan_ahead places the plan from the true pose; the alternative, through the fixed
            // odom origin, from its point nearest the robot on.
            let relative = plan_ahead(&nav, &sim);
            let fixed =
                from_nearest(nav.move_base.latest_plan().iter().map(|p| nav.to_world([p[0], p[1]])).collect(), &truth);
            let pose = [truth.x, truth.y, truth.yaw];
            let (a, b) = (rule.label(world, pose, &fixed), rule.label(world, pose, &relative));
            let name = |c: Option<appl_learn::baselines::appli::context::Context>| c.map_or("none", |c| c.set_name());
            n += 1;
            if a.is_some() || b.is_some() {
                labelled += 1;
            }
            if a != b {
                n_differ += 1;
                *confusion.entry((name(a).to_string(), name(b).to_string())).or_default() += 1;
            }
            if drive.run_ticks(&mut sim, &mut nav, hyper.label_every_ticks) {
                break;
            }
        }
        println!("{},{n},{max_d:.3},{max_yaw:.4},{n_differ}", world.name);
        looks += n;
        differ += n_differ;
    }
    eprintln!("{looks} looks, {labelled} labelled by either placement, {differ} labelled differently");
    for ((a, b), n) in confusion {
        eprintln!("  fixed origin {a:>16} → relative to the true pose {b:>16}: {n}");
    }
}
