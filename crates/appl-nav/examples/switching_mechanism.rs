//! Why do APPLE's policies make navfn switch global paths more than any fixed parameter set?
//! Alternate two sets every second (as a 1 Hz policy can) and count the switches, with the
//! inflation radius changing, everything else changing, or both.
//!
//! `cargo run --release -p appl-nav --example switching_mechanism [-- WORLDS RUNS]`

use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Navigator, run_episode};
use appl_nav::params::ParamSet;
use appl_sim::{Sim, SimConfig};
use appl_world::World;

fn main() {
    let mut args = std::env::args().skip(1);
    let worlds: Vec<usize> = args
        .next()
        .map_or(vec![250, 256, 262, 268, 274, 280, 286, 292], |s| s.split(',').map(|w| w.parse().unwrap()).collect());
    let runs: u64 = args.next().map_or(2, |s| s.parse().unwrap());
    let set = |s: &str| ParamSet::parse(s).unwrap();
    let theta1 = set("theta1");
    let theta2 = set("theta2");
    let mut only_inflation = theta1.clone();
    only_inflation.values[7] = theta2.values[7];
    only_inflation.name = "theta1 with theta2's inflation".into();
    let mut all_but_inflation = theta2.clone();
    all_but_inflation.values[7] = theta1.values[7];
    all_but_inflation.name = "theta2 with theta1's inflation".into();
    let cases = [
        ("θ1 fixed", theta1.clone(), theta1.clone()),
        ("θ1 ↔ θ1 with θ2's inflation_radius", theta1.clone(), only_inflation),
        ("θ1 ↔ θ2 with θ1's inflation_radius", theta1.clone(), all_but_inflation),
        ("θ1 ↔ θ2", theta1.clone(), theta2),
    ];
    let sim_cfg = SimConfig::default();
    for (label, a, b) in cases {
        let (mut switches, mut plans, mut successes, mut n) = (0u64, 0u64, 0u64, 0u64);
        for &w in &worlds {
            let world = World::barn(w).unwrap();
            for run in 0..runs {
                let mut sim = Sim::new(sim_cfg.clone()).unwrap();
                let mut nav = Navigator::new(NavConfig::default(), &a, &sim_cfg.laser).unwrap();
                let mut second = 0u64;
                let out = run_episode(&world, &mut sim, &mut nav, 1000 * w as u64 + run, label, false, &mut |_| {
                    second += 1;
                    Some(if second % 2 == 1 { a.clone() } else { b.clone() })
                })
                .unwrap();
                switches += nav.move_base.plan_switches;
                plans += nav.move_base.plans_made;
                successes += out.record.success as u64;
                n += 1;
            }
        }
        println!(
            "{label:40} {n} runs: {:.1} switches per run ({:.2} per 100 plans), success {:.0} %",
            switches as f64 / n as f64,
            100.0 * switches as f64 / plans as f64,
            100.0 * successes as f64 / n as f64
        );
    }
}
