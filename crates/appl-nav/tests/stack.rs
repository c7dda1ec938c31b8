//! The navigation stack driving the simulated Jackal: behaviour users rely on.

use appl_nav::costmap::{Costmap2D, FREE, LETHAL, pad_footprint};
use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Navigator, Planner, run_episode};
use appl_nav::params::ParamSet;
use appl_nav::trajectory::{PlannerConfig, TrajectoryPlanner, Vel, footprint_cost};
use appl_sim::{Sim, SimConfig};
use appl_world::World;
use rand::{Rng, SeedableRng};

fn episode(
    world: &World,
    params: &ParamSet,
    cfg: NavConfig,
    sim_cfg: SimConfig,
    seed: u64,
) -> (appl_sim::EpisodeRecord, appl_sim::Trace) {
    let mut sim = Sim::new(sim_cfg.clone()).unwrap();
    let mut nav = Navigator::new(cfg, params, &sim_cfg.laser).unwrap();
    let out = run_episode(world, &mut sim, &mut nav, seed, &params.name, true, &mut |_| None).unwrap();
    (out.record, out.trace.unwrap())
}

#[test]
fn default_dwa_reaches_the_goal_in_easy_barn_worlds() {
    for i in [1, 5, 9] {
        let w = World::barn(i).unwrap();
        let (rec, _) = episode(&w, &ParamSet::default_dwa(), NavConfig::default(), SimConfig::noiseless(), 0);
        assert!(rec.success, "barn:{i}: {rec:?}");
        // 0.5 m/s top speed over a ≥ 9 m route: never faster than 18 s; and not absurdly slow.
        assert!(rec.time_s > 17.0 && rec.time_s < 45.0, "barn:{i}: {rec:?}");
    }
}

#[test]
fn open_space_parameters_drive_faster_than_the_default_in_open_worlds() {
    let w = World::barn(5).unwrap();
    let (default, _) = episode(&w, &ParamSet::default_dwa(), NavConfig::default(), SimConfig::noiseless(), 0);
    let (fast, _) = episode(&w, &ParamSet::parse("theta4").unwrap(), NavConfig::default(), SimConfig::noiseless(), 0);
    assert!(default.success, "θ1 {default:?}");
    assert!(fast.success, "θ4 {fast:?}");
    assert!(fast.time_s < default.time_s, "θ4 {fast:?} vs θ1 {default:?}");
}

#[test]
fn speed_ups_are_exact_the_straightforward_stack_drives_the_same_run() {
    // θ1, and θ5 with its 1 121 rollouts a cycle, where bounded scoring skips the most.
    for (world, params) in [(17, "default"), (42, "theta5")] {
        let w = World::barn(world).unwrap();
        let params = ParamSet::parse(params).unwrap();
        let (fast, fast_trace) = episode(&w, &params, NavConfig::default(), SimConfig::default(), 3);
        let reference = NavConfig { reference_mode: true, ..NavConfig::default() };
        let (slow, slow_trace) = episode(&w, &params, reference, SimConfig::default(), 3);
        assert_eq!(fast, slow, "barn:{world} {}", params.name);
        assert_eq!(fast_trace.samples, slow_trace.samples, "barn:{world} {}", params.name);
    }
}

#[test]
fn runs_are_deterministic_in_the_seed() {
    let w = World::barn(42).unwrap();
    let p = ParamSet::default_dwa();
    let a = episode(&w, &p, NavConfig::default(), SimConfig::default(), 1).1;
    let b = episode(&w, &p, NavConfig::default(), SimConfig::default(), 1).1;
    let c = episode(&w, &p, NavConfig::default(), SimConfig::default(), 2).1;
    assert_eq!(a.samples, b.samples);
    assert_ne!(a.samples, c.samples);
}

#[test]
fn switching_parameters_while_driving_takes_effect_and_is_recorded() {
    let w = World::barn(5).unwrap();
    let sim_cfg = SimConfig::noiseless();
    let mut sim = Sim::new(sim_cfg.clone()).unwrap();
    let mut nav = Navigator::new(NavConfig::default(), &ParamSet::default_dwa(), &sim_cfg.laser).unwrap();
    let fast = ParamSet::parse("max_vel_x=1.5,inflation_radius=0.5").unwrap();
    let mut calls = 0;
    let out = run_episode(&w, &mut sim, &mut nav, 0, "switch", true, &mut |obs| {
        calls += 1;
        assert!(obs.local_goal_direction.is_finite());
        (obs.time >= 3.0).then(|| fast.clone())
    })
    .unwrap();
    let trace = out.trace.unwrap();
    assert_eq!(calls as u64, out.ticks.div_ceil(20), "asked once per 20 ticks (1 Hz), from t = 0");
    assert!(out.record.success, "{:?}", out.record);
    assert_eq!(trace.samples[0].params.as_deref(), Some("theta1"));
    assert_eq!(trace.samples.last().unwrap().params.as_deref(), Some("custom"));
    let top = trace.samples.iter().map(|s| s.v).fold(0.0, f64::max);
    assert!(top > 0.6, "faster than θ1 allows after the switch: {top}");
    // Both costmaps were re-inflated with the new radius, not only reconfigured.
    assert_eq!(nav.move_base.local.config().inflation_radius, 0.5);
    assert_eq!(nav.move_base.global.config().inflation_radius, 0.5);
    let band = assert_inflated_to_half_a_metre(nav.move_base.local.master(), "local");
    assert!(band > 100, "local: only {band} cells 0.3–0.5 m from an obstacle");
    let band = assert_inflated_to_half_a_metre(nav.move_base.global.master(), "global");
    assert!(band > 1000, "global: only {band} cells 0.3–0.5 m from an obstacle");
}

/// Checks every cell of `map` against inflation radius 0.5 m (spec §1.6, Jackal r_in = 0.265,
/// κ = 10): with ρ = 0.5 the kernel reaches ceil(0.5 / 0.05) = 10 cells, so a cell d ≤ 10 cells
/// from the nearest lethal cell costs between cost(10) = trunc(252·e^(−10·(0.5 − 0.265))) = 24
/// and cost(d) (propagation may reach it from a farther source first), and a farther cell 0.
/// θ1's 0.3 m would leave the cells more than 6 and up to 10 cells away at 0. Returns how many
/// cells lie in that band. Cells within 10 cells of the map's edge are skipped: a rolling window keeps costs from
/// obstacles that have rolled off it.
fn assert_inflated_to_half_a_metre(map: &Costmap2D, name: &str) -> usize {
    const REACH: i64 = 10;
    let kernel = |d: f64| {
        if d * 0.05 <= 0.265 { 253 } else { (252.0 * (-10.0 * (d * 0.05 - 0.265)).exp()) as u8 }
    };
    let (nx, ny) = (map.size_x() as i64, map.size_y() as i64);
    let mut nearest = vec![f64::INFINITY; map.data().len()];
    for (k, _) in map.data().iter().enumerate().filter(|&(_, &v)| v == LETHAL) {
        let (lx, ly) = ((k as i64) % nx, (k as i64) / nx);
        for y in (ly - REACH).max(0)..=(ly + REACH).min(ny - 1) {
            for x in (lx - REACH).max(0)..=(lx + REACH).min(nx - 1) {
                let d = ((x - lx) as f64).hypot((y - ly) as f64);
                let c = &mut nearest[(y * nx + x) as usize];
                *c = c.min(d);
            }
        }
    }
    let mut band = 0;
    for y in REACH..ny - REACH {
        for x in REACH..nx - REACH {
            let (cost, d) = (map.cost(x as usize, y as usize), nearest[(y * nx + x) as usize]);
            if d == 0.0 {
                continue;
            }
            if d > REACH as f64 {
                assert_eq!(cost, 0, "{name} ({x}, {y}): {d:.2} cells from the nearest obstacle");
            } else {
                let (lo, hi) = (kernel(REACH as f64), kernel(d));
                assert!(lo <= cost && cost <= hi, "{name} ({x}, {y}): cost {cost} at {d:.2} cells, not in {lo}..={hi}");
                band += usize::from(d > 6.0);
            }
        }
    }
    band
}

#[test]
fn bad_parameters_are_rejected_with_the_field_named() {
    let sim_cfg = SimConfig::noiseless();
    let mut nav = Navigator::new(NavConfig::default(), &ParamSet::default_dwa(), &sim_cfg.laser).unwrap();
    let mut bad = ParamSet::default_dwa();
    bad.values[3] = f64::NAN;
    let e = nav.set_params(&bad).unwrap_err().to_string();
    assert!(e.contains("vtheta_samples"), "{e}");
    bad.values[3] = 20.0;
    bad.values[7] = -0.1;
    assert!(nav.set_params(&bad).unwrap_err().to_string().contains("inflation_radius"));
    assert_eq!(nav.params().name, "theta1", "a rejected set changes nothing");
}

#[test]
fn the_chosen_rollout_never_touches_lethal_cost() {
    // Property: on random clutter, from random poses and velocities, whenever the planner returns
    // a forward or rotation trajectory (not the blind escape), no pose of it has a lethal outline.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let fp = pad_footprint(&[[-0.21, -0.165], [-0.21, 0.165], [0.21, 0.165], [0.21, -0.165]], 0.1);
    let plan: Vec<[f64; 3]> = (0..120).map(|i| [i as f64 * 0.05, 0.0, 0.0]).collect();
    let mut checked = 0;
    for case in 0..300 {
        let mut map = Costmap2D::new(200, 200, 0.05, [-5.0, -5.0], FREE);
        for _ in 0..rng.random_range(5..60) {
            let (x, y) = (rng.random_range(0..200), rng.random_range(0..200));
            for dx in 0..3 {
                for dy in 0..3 {
                    map.set_cost((x + dx).min(199), (y + dy).min(199), LETHAL);
                }
            }
        }
        let mut tp = TrajectoryPlanner::new(PlannerConfig::default(), fp.clone(), 0.05);
        tp.update_plan(&plan);
        let pose = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-3.1..3.1)];
        if footprint_cost(&map, &fp, pose[0], pose[1], pose[2]) < 0.0 {
            continue; // already in contact: only the escape can apply
        }
        let vel = Vel { x: rng.random_range(0.0..0.5), y: 0.0, th: rng.random_range(-1.0..1.0) };
        let best = tp.find_best_path(&map, pose, vel);
        if best.cost < 0.0 || best.xv < 0.0 {
            continue; // no valid trajectory, or the blind escape
        }
        for p in &best.points {
            assert!(footprint_cost(&map, &fp, p[0], p[1], p[2]) >= 0.0, "case {case}: pose {p:?} of {best:?}");
        }
        checked += 1;
    }
    assert!(checked > 150, "only {checked} cases exercised");
}

#[test]
fn switching_between_two_global_paths_is_counted() {
    // Noiseless barn:254 with the ideal physics: Default DWA times out with navfn flipping between
    // the two sides of an obstacle ahead (70 switches); barn:251 is driven straight through
    // without one. (With the Jackal physics the same drive of barn:254 gets through after 17.)
    let count = |i: usize| {
        let w = World::barn(i).unwrap();
        let sim_cfg = SimConfig::with_physics(appl_sim::Physics::Ideal).without_noise();
        let mut sim = Sim::new(sim_cfg.clone()).unwrap();
        let mut nav = Navigator::new(NavConfig::default(), &ParamSet::default_dwa(), &sim_cfg.laser).unwrap();
        let out = run_episode(&w, &mut sim, &mut nav, 0, "theta1", false, &mut |_| None).unwrap();
        (out.record.success, nav.move_base.plan_switches, nav.move_base.plans_made)
    };
    let (ok, switches, plans) = count(251);
    assert!(ok && switches == 0, "barn:251: success {ok}, {switches} switches in {plans} plans");
    let (ok, switches, plans) = count(254);
    assert!(!ok && switches > 20, "barn:254: success {ok}, {switches} switches in {plans} plans");
}

/// `--physics ideal` is the simulator every published result before the Jackal physics was
/// measured with: it must still drive those runs to the last digit (the stuck runs of issue 22
/// included: barn:35 run 1, barn:74 run 5).
#[test]
fn ideal_physics_reproduces_the_published_default_runs() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/results/default-dwa-barn-all-10runs.jsonl");
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    for (world, run) in [("barn:0", 0), ("barn:35", 1), ("barn:74", 5), ("barn:181", 3)] {
        let line = lines.iter().find(|l| l["world"] == world && l["run"] == run).unwrap();
        let w: appl_world::spec::WorldSpec = world.parse().unwrap();
        let w = w.load().unwrap().remove(0);
        let sim_cfg = SimConfig::with_physics(appl_sim::Physics::Ideal);
        let mut sim = Sim::new(sim_cfg.clone()).unwrap();
        let mut nav = Navigator::new(NavConfig::default(), &ParamSet::default_dwa(), &sim_cfg.laser).unwrap();
        let seed = line["seed"].as_u64().unwrap();
        let out = run_episode(&w, &mut sim, &mut nav, seed, "theta1", false, &mut |_| None).unwrap();
        let r = &out.record;
        assert_eq!(
            (r.success, r.collided, r.time_s, nav.move_base.plans_made),
            (
                line["success"].as_bool().unwrap(),
                line["collided"].as_bool().unwrap(),
                line["time_s"].as_f64().unwrap(),
                line["plans"].as_u64().unwrap()
            ),
            "{world} run {run}"
        );
        // A few ulps of slack: the stored value went through a text round trip.
        let stored = line["path_length_m"].as_f64().unwrap();
        assert!((r.path_length_m - stored).abs() <= 4.0 * f64::EPSILON * stored, "{world} run {run}");
    }
}
