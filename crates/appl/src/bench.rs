//! `appl bench`: timings of the simulator's hot paths, single-threaded.

use anyhow::Result;
use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Navigator, Phase, Planner};
use appl_nav::params::ParamSet;
use appl_sim::{FollowConfig, PathFollower, Sim, SimConfig};
use appl_world::spec::WorldSpec;
use appl_world::{Pose2, World};
use clap::Args;
use std::time::Instant;

#[derive(Args)]
pub struct BenchArgs {
    /// Worlds to measure on.
    #[arg(long, default_value = "barn:test")]
    pub worlds: String,
    /// Repeat each measurement this many times and report the fastest (least disturbed) pass.
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Feedback signals of the end-to-end training measurement.
    #[arg(long, default_value_t = 1000)]
    pub train_feedback: u64,
    /// Measure the navigation stack only (skip the scan, simulator and learning measurements).
    #[arg(long)]
    pub stack_only: bool,
    /// Navigation tier(s) of the whole-stack and training measurements, comma-separated; with
    /// two, both are measured in one sitting and one report per tier is printed (`--json`: one
    /// JSON object per line).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "faithful")]
    pub tier: Vec<crate::commands::TierArg>,
    /// The simulator's physics for every measurement (the simulator alone is also timed with
    /// `ideal`, in the same sitting, for the ratio).
    #[arg(long, value_enum, default_value = "jackal")]
    pub physics: crate::commands::PhysicsArg,
}

#[derive(serde::Serialize)]
struct Report {
    /// The navigation tier of the whole-stack and training figures.
    tier: &'static str,
    /// The simulator's physics (`jackal` or `ideal`).
    physics: &'static str,
    worlds: usize,
    /// Mean cost of one noiseless 720-beam scan at poses along each world's BARN path, µs.
    scan_us: Option<f64>,
    scans_timed: usize,
    /// Mean cost of one `Sim::step` (one 50 ms control period: physics substeps, collision checks,
    /// one scan), µs, over whole path-follower episodes with default noise.
    sim_step_us: Option<f64>,
    sim_steps_timed: usize,
    /// The same with the ideal physics (unicycle, true pose), measured in the same sitting.
    sim_step_us_ideal: Option<f64>,
    /// Simulated seconds per wall second of the simulator alone.
    sim_realtime_factor: Option<f64>,
    /// Whole stack (simulator + move_base + navfn + DWA) with θ1, simulated seconds per wall second.
    realtime_factor: f64,
    /// Mean cost per 50 ms tick of each part of the whole-stack runs, µs.
    per_tick_us: PartCosts,
    stack_ticks_timed: u64,
    stack_success_rate: f64,
    /// navfn's work: propagations run (plans not answered from the cache) per tick, cells
    /// updated per propagation, and the cost of one cell update, ns.
    navfn_propagations_per_tick: f64,
    navfn_cell_updates_per_propagation: f64,
    navfn_ns_per_cell_update: f64,
    /// Learner updates alone on random batches of the default size, one thread, the best of
    /// `repeats` one-second passes, per second: discrete APPLE (721 → 128 → 128 → 7 × 3 levels,
    /// forward + backward + Adam), continuous APPLE (critic, actor and α steps together, 3
    /// levels) and APPLR's TD3 (2 × 512, a critic step each update, an actor step and the target
    /// updates every second one).
    update_steps_per_s_disc: Option<f64>,
    update_steps_per_s_cont: Option<f64>,
    update_steps_per_s_td3: Option<f64>,
    /// Floating-point operations of one update (its matrix products, a multiply and an add per
    /// term; TD3's averaged over its policy-delay cycle), and the rate they ran at.
    update_flops_per_step_disc: Option<f64>,
    update_flops_per_step_cont: Option<f64>,
    update_flops_per_step_td3: Option<f64>,
    update_gflops_per_s_disc: Option<f64>,
    update_gflops_per_s_cont: Option<f64>,
    update_gflops_per_s_td3: Option<f64>,
    /// Same as `update_steps_per_s_disc` (the name older reports used).
    update_steps_per_s: Option<f64>,
    update_batch_size: usize,
    /// End-to-end discrete APPLE training (simulation + planner + oracle + learning, 3 levels)
    /// on the BARN training worlds with all cores, feedback signals per wall second.
    train_feedback_per_s: Option<f64>,
    /// The same for continuous APPLE (∞ levels) and APPLR (environment steps per second).
    train_feedback_per_s_cont: Option<f64>,
    train_steps_per_s_applr: Option<f64>,
    train_threads: usize,
    build_profile: &'static str,
}

/// One learner's update throughput: steps per second and FLOPs per step.
#[derive(Clone, Copy)]
struct UpdateRate {
    steps_per_s: f64,
    flops_per_step: f64,
}

impl UpdateRate {
    fn gflops_per_s(&self) -> f64 {
        self.steps_per_s * self.flops_per_step / 1e9
    }
}

/// The best of `repeats` passes of `seconds` each of `step(i)`, in steps per second.
fn best_rate(repeats: usize, seconds: f64, step: &mut dyn FnMut(usize) -> Result<()>) -> Result<f64> {
    for i in 0..4 {
        step(i)?;
    }
    let mut best = 0.0f64;
    for _ in 0..repeats {
        let t0 = Instant::now();
        let mut n = 0usize;
        while t0.elapsed().as_secs_f64() < seconds {
            step(n)?;
            n += 1;
        }
        best = best.max(n as f64 / t0.elapsed().as_secs_f64());
    }
    Ok(best)
}

/// APPLE network updates per second on random data of the right shapes, and the batch size.
fn update_rate(method: appl_learn::Method, repeats: usize, seconds: f64) -> Result<(UpdateRate, usize)> {
    use appl_learn::dataset::Batch;
    use appl_learn::observation::OBS_DIM;
    use appl_learn::policy::Learner;
    use rand::Rng;
    let levels = appl_learn::feedback::Levels::Discrete(3);
    let hyper = appl_learn::train::Hyper::paper(method, levels);
    let mut learner = hyper.learner(7, 0)?;
    let mut rng = appl_world::seed::stream(0, &[1]);
    let b = hyper.batch_size;
    // Fresh batches, as in training: one batch repeated is memorised, its gradients shrink into
    // subnormal floats and the timing no longer reflects real updates.
    let batches: Vec<Batch> = (0..32)
        .map(|_| Batch {
            size: b,
            x: (0..b * OBS_DIM).map(|_| rng.random_range(-0.5..0.5)).collect(),
            set: (0..b).map(|_| rng.random_range(0..7)).collect(),
            theta: (0..b * 8).map(|_| rng.random_range(-1.0..1.0)).collect(),
            value: (0..b).map(|_| rng.random_range(0.0..2.0)).collect(),
            level: (0..b).map(|_| rng.random_range(0..3)).collect(),
        })
        .collect();
    let flops_per_step = match &learner {
        Learner::Discrete(d) => d.flops_per_update(b),
        Learner::Continuous(c) => c.flops_per_update(b),
    };
    let steps_per_s = best_rate(repeats, seconds, &mut |i| {
        learner.update(&batches[i % batches.len()], &mut rng)?;
        Ok(())
    })?;
    Ok((UpdateRate { steps_per_s, flops_per_step }, b))
}

/// APPLR's TD3 updates per second (its default networks and batch) on random transitions.
fn td3_update_rate(repeats: usize, seconds: f64) -> Result<UpdateRate> {
    use appl_learn::baselines::applr::td3::Td3Batch;
    use appl_learn::baselines::applr::{APPLR_OBS_DIM, ApplrHyper};
    use rand::Rng;
    let hyper = ApplrHyper::default();
    let mut agent = hyper.agent(0)?;
    let mut rng = appl_world::seed::stream(0, &[2]);
    let (b, act) = (hyper.td3.batch_size, agent.act_dim);
    let batches: Vec<Td3Batch> = (0..16)
        .map(|_| Td3Batch {
            size: b,
            obs: (0..b * APPLR_OBS_DIM).map(|_| rng.random_range(-0.5..0.5)).collect(),
            action: (0..b * act).map(|_| rng.random_range(-1.0..1.0)).collect(),
            ret: (0..b).map(|_| rng.random_range(-1.0..1.0)).collect(),
            next_obs: (0..b * APPLR_OBS_DIM).map(|_| rng.random_range(-0.5..0.5)).collect(),
            discount: vec![hyper.td3.gamma.powi(hyper.td3.n_step as i32) as f32; b],
        })
        .collect();
    let flops_per_step = agent.flops_per_update(b);
    let steps_per_s = best_rate(repeats, seconds, &mut |i| {
        agent.update(&batches[i % batches.len()], &mut rng)?;
        Ok(())
    })?;
    Ok(UpdateRate { steps_per_s, flops_per_step })
}

/// End-to-end APPLE training throughput with `threads` collectors, feedback signals per second.
fn train_rate(
    method: appl_learn::Method,
    sim: &SimConfig,
    nav: &NavConfig,
    threads: usize,
    budget: u64,
) -> Result<f64> {
    use appl_learn::feedback::Levels;
    use appl_learn::train::{Hyper, TrainSpec, train};
    let levels = match method {
        appl_learn::Method::Continuous => Levels::Continuous,
        _ => Levels::Discrete(3),
    };
    let spec = TrainSpec {
        hyper: Hyper::paper(method, levels),
        library: ParamSet::library_all(),
        worlds: std::sync::Arc::new("barn:train".parse::<WorldSpec>()?.load()?),
        sim: sim.clone(),
        nav: nav.clone(),
        budget,
        seed: 0,
        threads,
    };
    let mut learner = spec.hyper.learner(spec.library.len(), 0)?;
    let t0 = Instant::now();
    let p = train(&spec, &mut learner, appl_learn::train::Start::Fresh, &mut |_: &_, _: &_| {
        std::ops::ControlFlow::Continue(())
    })?;
    Ok(p.feedback as f64 / t0.elapsed().as_secs_f64())
}

/// End-to-end APPLR training throughput (TD3 past its warm-up), environment steps per second.
fn applr_train_rate(sim: &SimConfig, nav: &NavConfig, threads: usize, budget: u64) -> Result<f64> {
    use appl_learn::baselines::applr::{ApplrHyper, ApplrSpec, train_applr};
    let mut hyper = ApplrHyper::default();
    // Timing the learner needs updates from the start: no random warm-up beyond one batch.
    hyper.warmup_steps = hyper.td3.batch_size as u64;
    let spec = ApplrSpec {
        hyper,
        worlds: std::sync::Arc::new("barn:train".parse::<WorldSpec>()?.load()?),
        sim: sim.clone(),
        nav: nav.clone(),
        initial: ParamSet::default_dwa(),
        budget,
        seed: 0,
        threads,
    };
    let mut agent = spec.hyper.agent(0)?;
    let t0 = Instant::now();
    let p = train_applr(&spec, &mut agent, appl_learn::baselines::applr::ApplrStart::Fresh, &mut |_: &_| {
        std::ops::ControlFlow::Continue(())
    })?;
    Ok(p.feedback as f64 / t0.elapsed().as_secs_f64())
}

#[derive(serde::Serialize, Default)]
struct PartCosts {
    /// `Sim::step`: physics, collision checks and the laser scan.
    sim_and_laser: f64,
    scan_projection: f64,
    local_costmap: f64,
    global_costmap: f64,
    navfn: f64,
    dwa_and_move_base: f64,
}

/// The best of `repeats` passes: mean cost of one item, µs, and how many were timed.
#[derive(Clone, Copy)]
struct Cost {
    us: f64,
    timed: usize,
}

/// Noiseless 720-beam scans at poses along each world's BARN path, heading along the path.
fn scan_cost(worlds: &[World], repeats: usize) -> Cost {
    let laser = appl_sim::Laser::new(SimConfig::noiseless().laser);
    let cases: Vec<_> = worlds
        .iter()
        .map(|w| {
            let poses: Vec<Pose2> = w
                .path_points()
                .windows(2)
                .map(|p| Pose2::new(p[0][0], p[0][1], (p[1][1] - p[0][1]).atan2(p[1][0] - p[0][0])))
                .collect();
            (w.index(), poses)
        })
        .collect();
    let mut ranges = Vec::with_capacity(720);
    let mut best = Cost { us: f64::INFINITY, timed: 0 };
    for _ in 0..repeats {
        let mut scans = 0;
        let t0 = Instant::now();
        for (index, poses) in &cases {
            for p in poses {
                laser.cast_into(index, p, &mut ranges);
                std::hint::black_box(&ranges);
                scans += 1;
            }
        }
        best = Cost { us: best.us.min(t0.elapsed().as_secs_f64() * 1e6 / scans as f64), timed: scans };
    }
    best
}

/// `Sim::step` alone, over whole path-follower episodes with default noise.
#[derive(Clone, Copy)]
struct SimCost {
    step: Cost,
    /// Simulated seconds per wall second.
    realtime_factor: f64,
}

fn sim_step_cost(worlds: &[World], sim_cfg: &SimConfig, repeats: usize) -> Result<SimCost> {
    let mut sim = Sim::new(sim_cfg.clone())?;
    let mut best = SimCost { step: Cost { us: f64::INFINITY, timed: 0 }, realtime_factor: 0.0 };
    for _ in 0..repeats {
        let (mut steps, mut sim_seconds, mut wall) = (0, 0.0, 0.0);
        for (k, w) in worlds.iter().enumerate() {
            let mut obs = sim.reset(w, k as u64);
            let mut follower = PathFollower::new(w, FollowConfig::default(), &sim.config().laser);
            while !sim.status().is_done() {
                let cmd = follower.command(&obs);
                let t0 = Instant::now();
                let step = sim.step(cmd);
                wall += t0.elapsed().as_secs_f64();
                obs = step.observation;
                steps += 1;
            }
            sim_seconds += sim.time();
        }
        let us = wall * 1e6 / steps as f64;
        if us < best.step.us {
            best = SimCost { step: Cost { us, timed: steps }, realtime_factor: sim_seconds / wall };
        }
    }
    Ok(best)
}

/// The whole stack with θ1 in one tier, one episode per world, phases timed at their boundaries.
struct StackCost {
    realtime_factor: f64,
    per_tick_us: PartCosts,
    ticks: u64,
    success_rate: f64,
    propagations_per_tick: f64,
    cell_updates_per_propagation: f64,
    ns_per_cell_update: f64,
}

fn stack_cost(worlds: &[World], sim_cfg: &SimConfig, nav_cfg: &NavConfig) -> Result<StackCost> {
    let mut sim = Sim::new(sim_cfg.clone())?;
    let mut nav = Navigator::new(nav_cfg.clone(), &ParamSet::default_dwa(), &sim_cfg.laser)?;
    let mut parts = PartCosts::default();
    let (mut propagations, mut cell_updates) = (0u64, 0u64);
    let (mut ticks, mut stack_seconds, mut successes) = (0u64, 0.0, 0usize);
    let stack_t0 = Instant::now();
    for (k, w) in worlds.iter().enumerate() {
        let mut obs = sim.reset(w, k as u64);
        nav.reset(w, &obs);
        while !sim.status().is_done() {
            let mut last = Instant::now();
            let cmd = nav.step_with(&obs, &mut |phase| {
                let now = Instant::now();
                let dt = (now - last).as_secs_f64();
                last = now;
                match phase {
                    Phase::ScanProjection => parts.scan_projection += dt,
                    Phase::LocalCostmap => parts.local_costmap += dt,
                    Phase::GlobalCostmap => parts.global_costmap += dt,
                    Phase::GlobalPlanner => parts.navfn += dt,
                    Phase::Controller => parts.dwa_and_move_base += dt,
                }
            });
            let t0 = Instant::now();
            obs = sim.step(cmd).observation;
            parts.sim_and_laser += t0.elapsed().as_secs_f64();
            ticks += 1;
        }
        successes += sim.record().success as usize;
        stack_seconds += sim.time();
        // `reset` rebuilds move_base (and its navfn), so the counters are read per episode.
        let stats = nav.move_base.navfn_stats();
        propagations += stats.propagations;
        cell_updates += stats.cell_updates;
    }
    let stack_wall = stack_t0.elapsed().as_secs_f64();
    let per = 1e6 / ticks.max(1) as f64;
    Ok(StackCost {
        realtime_factor: stack_seconds / stack_wall,
        per_tick_us: PartCosts {
            sim_and_laser: parts.sim_and_laser * per,
            scan_projection: parts.scan_projection * per,
            local_costmap: parts.local_costmap * per,
            global_costmap: parts.global_costmap * per,
            navfn: parts.navfn * per,
            dwa_and_move_base: parts.dwa_and_move_base * per,
        },
        ticks,
        success_rate: successes as f64 / worlds.len().max(1) as f64,
        propagations_per_tick: propagations as f64 / ticks.max(1) as f64,
        cell_updates_per_propagation: cell_updates as f64 / propagations.max(1) as f64,
        ns_per_cell_update: parts.navfn * 1e9 / cell_updates.max(1) as f64,
    })
}

pub fn run(args: &BenchArgs) -> Result<()> {
    anyhow::ensure!(args.repeats >= 1, "--repeats must be at least 1");
    anyhow::ensure!(!args.tier.is_empty(), "--tier: name at least one tier");
    let spec: WorldSpec = args.worlds.parse()?;
    let worlds = spec.load()?;
    let sim_cfg = crate::commands::sim_config(args.physics, crate::commands::Switch::On);
    let ideal = crate::commands::sim_config(crate::commands::PhysicsArg::Ideal, crate::commands::Switch::On);
    let (scan, sim_alone, sim_ideal) = if args.stack_only {
        (None, None, None)
    } else {
        (
            Some(scan_cost(&worlds, args.repeats)),
            Some(sim_step_cost(&worlds, &sim_cfg, args.repeats)?),
            Some(sim_step_cost(&worlds, &ideal, args.repeats)?),
        )
    };
    let train_threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let (mut disc, mut cont, mut td3) = (None, None, None);
    let mut update_batch_size = 0;
    if !args.stack_only {
        let (rate, batch) = update_rate(appl_learn::Method::Discrete, args.repeats, 1.0)?;
        disc = Some(rate);
        update_batch_size = batch;
        cont = Some(update_rate(appl_learn::Method::Continuous, args.repeats, 1.0)?.0);
        td3 = Some(td3_update_rate(args.repeats, 1.0)?);
    }
    for &tier in &args.tier {
        let nav_cfg = NavConfig { tier: tier.into(), ..NavConfig::default() };
        let stack = stack_cost(&worlds, &sim_cfg, &nav_cfg)?;
        let (mut train_disc, mut train_cont, mut train_applr) = (None, None, None);
        if !args.stack_only {
            let n = args.train_feedback;
            train_disc = Some(train_rate(appl_learn::Method::Discrete, &sim_cfg, &nav_cfg, train_threads, n)?);
            train_cont = Some(train_rate(appl_learn::Method::Continuous, &sim_cfg, &nav_cfg, train_threads, n)?);
            train_applr = Some(applr_train_rate(&sim_cfg, &nav_cfg, train_threads, n)?);
        }
        let report = Report {
            tier: nav_cfg.tier.name(),
            physics: appl_sim::Physics::from(args.physics).name(),
            worlds: worlds.len(),
            scan_us: scan.map(|c| c.us),
            scans_timed: scan.map_or(0, |c| c.timed),
            sim_step_us: sim_alone.map(|c| c.step.us),
            sim_steps_timed: sim_alone.map_or(0, |c| c.step.timed),
            sim_step_us_ideal: sim_ideal.map(|c| c.step.us),
            sim_realtime_factor: sim_alone.map(|c| c.realtime_factor),
            realtime_factor: stack.realtime_factor,
            per_tick_us: stack.per_tick_us,
            stack_ticks_timed: stack.ticks,
            stack_success_rate: stack.success_rate,
            navfn_propagations_per_tick: stack.propagations_per_tick,
            navfn_cell_updates_per_propagation: stack.cell_updates_per_propagation,
            navfn_ns_per_cell_update: stack.ns_per_cell_update,
            update_steps_per_s_disc: disc.map(|r| r.steps_per_s),
            update_steps_per_s_cont: cont.map(|r| r.steps_per_s),
            update_steps_per_s_td3: td3.map(|r| r.steps_per_s),
            update_flops_per_step_disc: disc.map(|r| r.flops_per_step),
            update_flops_per_step_cont: cont.map(|r| r.flops_per_step),
            update_flops_per_step_td3: td3.map(|r| r.flops_per_step),
            update_gflops_per_s_disc: disc.map(|r| r.gflops_per_s()),
            update_gflops_per_s_cont: cont.map(|r| r.gflops_per_s()),
            update_gflops_per_s_td3: td3.map(|r| r.gflops_per_s()),
            update_steps_per_s: disc.map(|r| r.steps_per_s),
            update_batch_size,
            train_feedback_per_s: train_disc,
            train_feedback_per_s_cont: train_cont,
            train_steps_per_s_applr: train_applr,
            train_threads,
            build_profile: if cfg!(debug_assertions) { "debug" } else { "release" },
        };
        print_report(args.json, &report, disc, cont, td3);
    }
    Ok(())
}

fn print_report(
    json: bool,
    report: &Report,
    disc: Option<UpdateRate>,
    cont: Option<UpdateRate>,
    td3: Option<UpdateRate>,
) {
    if json {
        println!("{}", serde_json::to_string(&report).expect("a report of numbers serialises"));
    } else {
        println!("tier                  {}", report.tier);
        println!("physics               {}", report.physics);
        println!("worlds                {}", report.worlds);
        if let Some(us) = report.scan_us {
            println!("720-beam scan         {us:.2} µs  ({} scans)", report.scans_timed);
        }
        if let (Some(us), Some(rf)) = (report.sim_step_us, report.sim_realtime_factor) {
            println!("simulator step (50 ms) {us:.2} µs  ({} steps)", report.sim_steps_timed);
            if let Some(ideal) = report.sim_step_us_ideal {
                println!("  with ideal physics  {ideal:.2} µs  ({:.2}× as long with {})", us / ideal, report.physics);
            }
            println!("simulator alone       {rf:.0}× real time");
        }
        let p = &report.per_tick_us;
        println!(
            "whole stack (θ1)      {:.1}× real time over {} ticks, success {:.0}%",
            report.realtime_factor,
            report.stack_ticks_timed,
            100.0 * report.stack_success_rate
        );
        println!(
            "  per 50 ms tick, µs: sim+laser {:.1} · scan projection {:.1} · local costmap {:.1} · global costmap {:.1} · navfn {:.1} · DWA+move_base {:.1}",
            p.sim_and_laser, p.scan_projection, p.local_costmap, p.global_costmap, p.navfn, p.dwa_and_move_base
        );
        println!(
            "  navfn: {:.2} propagations per tick, {:.0} cell updates each, {:.1} ns per update",
            report.navfn_propagations_per_tick,
            report.navfn_cell_updates_per_propagation,
            report.navfn_ns_per_cell_update
        );
        if let (Some(d), Some(c), Some(t)) = (disc, cont, td3) {
            let show = |r: UpdateRate| {
                format!("{:.0}/s ({:.0} MFLOP, {:.1} GFLOP/s)", r.steps_per_s, r.flops_per_step / 1e6, r.gflops_per_s())
            };
            println!(
                "learner updates       APPLE disc {} · cont {} · APPLR TD3 {} (batch {}, one thread)",
                show(d),
                show(c),
                show(t),
                report.update_batch_size
            );
        }
        if let (Some(d), Some(c), Some(r)) =
            (report.train_feedback_per_s, report.train_feedback_per_s_cont, report.train_steps_per_s_applr)
        {
            println!(
                "training end to end   APPLE disc {d:.1} · cont {c:.1} feedback signals/s · APPLR {r:.1} steps/s ({} threads)",
                report.train_threads
            );
        }
        if cfg!(debug_assertions) {
            println!("(debug build: use `cargo run --release -- bench` for real figures)");
        }
    }
}
