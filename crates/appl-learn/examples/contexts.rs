//! How often each APPLI context holds while Default DWA drives some BARN training worlds:
//! `cargo run --release -p appl-learn --example contexts -- [WORLDS] [THREADS]`.
use appl_learn::baselines::appli::train::{AppliHyper, collect_contexts};
use std::ops::ControlFlow;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let spec = args.get(1).map_or("barn:train", |s| s.as_str());
    let threads = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2);
    let worlds = spec.parse::<appl_world::spec::WorldSpec>().expect("a world spec").load().expect("worlds");
    let hyper = AppliHyper::default();
    let t = std::time::Instant::now();
    let n = worlds.len();
    let (_, c) = collect_contexts(
        &hyper,
        &worlds,
        &appl_sim::SimConfig::default(),
        &appl_nav::move_base::NavConfig::default(),
        &appl_nav::params::ParamSet::default_dwa(),
        usize::MAX,
        0,
        threads,
        &mut |c| if c.episodes >= n as u64 { ControlFlow::Break(()) } else { ControlFlow::Continue(()) },
    )
    .expect("collection");
    println!("{c:?} in {:.1} s", t.elapsed().as_secs_f64());
}
