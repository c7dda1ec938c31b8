//! The Jackal physics (issue 22) by hand-worked cases: the skid-steer ICR model, the wheel
//! odometry and robot_localization's estimate seen through the simulator, determinism, and the
//! spin on the spot that an ideal unicycle holds forever.

use appl_sim::odometry::world_to_frame;
use appl_sim::{Physics, Sim, SimConfig, SkidSteerConfig, Twist};
use appl_world::geometry::wrap_angle;
use appl_world::{Grid, Pose2, World};

fn open_world() -> World {
    World::new("open", Grid::new(30, 30), vec![(15, 0)]).unwrap()
}

fn jackal(noise: bool) -> SimConfig {
    let cfg = SimConfig::with_physics(Physics::Jackal);
    if noise { cfg } else { cfg.without_noise() }
}

/// Holds `cmd` for `steps` controller periods (the command republished every period).
fn hold(sim: &mut Sim, cmd: Twist, steps: usize) {
    for _ in 0..steps {
        assert!(!sim.step(cmd).status.is_done());
    }
}

/// The yaw a ramp from rest to `w` at 25 rad/s² (the controller's limit, 0.125 rad/s per 5 ms
/// substep) loses against turning at `w` from the start.
fn ramp_shortfall(w: f64) -> f64 {
    let step = 25.0 * 0.005;
    let mut rate: f64 = 0.0;
    let mut lost = 0.0;
    while rate < w {
        rate = (rate + step).min(w);
        lost += (w - rate) * 0.005;
    }
    lost
}

#[test]
fn a_noiseless_turn_on_the_spot_circles_the_pivot_while_the_estimate_stays_put() {
    let world = open_world();
    let cfg = jackal(false);
    let k = cfg.skid_steer.clone();
    let mut sim = Sim::new(cfg).unwrap();
    let start = sim.reset(&world, 7).pose;
    let pivot = start.transform([k.icr_offset, 0.0]);
    let mut max_gap: f64 = 0.0;
    for tick in 0..200 {
        let obs = sim.step(Twist::new(0.0, 1.0)).observation;
        // Past the 40 ms ramp (25 rad/s²), base_link stays on the circle of radius x_I.
        if tick > 0 {
            let r = (obs.pose.x - pivot[0]).hypot(obs.pose.y - pivot[1]);
            assert!((r - k.icr_offset).abs() < 1e-12, "tick {tick}: {r}");
        }
        // Wheel odometry and the EKF see a turn without translation.
        assert_eq!((obs.odom.pose.x, obs.odom.pose.y), (0.0, 0.0), "tick {tick}");
        assert_eq!((sim.wheel_odometry().x, sim.wheel_odometry().y), (0.0, 0.0));
        let truth = world_to_frame(&obs.odom.origin, &obs.pose);
        max_gap = max_gap.max((truth.x - obs.odom.pose.x).hypot(truth.y - obs.odom.pose.y));
    }
    // 10 s at 1 rad/s: more than a half turn, so the gap reaches the circle's diameter.
    assert!((max_gap - 2.0 * k.icr_offset).abs() < 1e-3, "{max_gap}");
    // χ = m: the commanded yaw rate is achieved.
    let turned = 10.0 - ramp_shortfall(1.0);
    let yaw = sim.pose().yaw;
    assert!(wrap_angle(yaw - start.yaw - turned).abs() < 1e-9, "{yaw} vs {}", wrap_angle(start.yaw + turned));
}

#[test]
fn with_unexpanded_treads_the_body_turns_faster_than_the_odometry_reports() {
    let world = open_world();
    let mut cfg = jackal(false);
    cfg.skid_steer = SkidSteerConfig { icr_expansion: 1.0, ..SkidSteerConfig::default() };
    let mut sim = Sim::new(cfg).unwrap();
    let start = sim.reset(&world, 0).pose;
    hold(&mut sim, Twist::new(0.0, 0.5), 20);
    // Commanded (and wheel-odometry) turn: 1 s at 0.5 rad/s less the ramp.
    let commanded = 0.5 - ramp_shortfall(0.5);
    assert!((sim.wheel_odometry().yaw - commanded).abs() < 1e-12, "{:?}", sim.wheel_odometry());
    let truth = wrap_angle(sim.pose().yaw - start.yaw);
    // The body turns m/χ = 1.5× as fast; friction allows it 37 rad/s², a little less than the
    // 1.5 × 25 its target ramps at, so it also lags on the ramp.
    let (mut wheel, mut body, mut lag) = (0.0f64, 0.0f64, 0.0);
    for _ in 0..200 {
        wheel = (wheel + 25.0 * 0.005).min(0.5);
        body += (1.5 * wheel - body).clamp(-37.0 * 0.005, 37.0 * 0.005);
        lag += (1.5 * wheel - body) * 0.005;
    }
    assert!(lag > 0.0);
    assert!((truth - (1.5 * commanded - lag)).abs() < 1e-12, "{truth} vs {}", 1.5 * commanded - lag);
}

#[test]
fn straight_driving_never_slides_and_wheel_spin_is_counted_by_the_odometry() {
    let world = open_world();
    let cfg = jackal(false);
    let (mu, g) = (cfg.skid_steer.traction_mu, appl_sim::skid_steer::GRAVITY);
    let (acc, dt) = (cfg.robot.max_linear_acceleration, cfg.physics_dt);
    let mut sim = Sim::new(cfg).unwrap();
    let start = sim.reset(&world, 0).pose;
    let v0 = 0.5;
    hold(&mut sim, Twist::new(v0, 0.0), 40);
    let p = sim.pose();
    assert_eq!((p.x, p.yaw), (start.x, start.yaw), "straight along +y leaves x and the heading untouched");
    // The wheels reach 0.5 m/s at 20 m/s², the body at μg = 4.9 m/s²: the odometry counts the
    // difference of the two ramps' shortfalls.
    let travelled = p.y - start.y;
    let counted = sim.wheel_odometry().x;
    let expected = v0 * v0 / (2.0 * mu * g) - v0 * v0 / (2.0 * acc);
    assert!((counted - travelled - expected).abs() < v0 * dt, "{counted} − {travelled} vs {expected}");
    assert_eq!(sim.wheel_odometry().y, 0.0);
}

#[test]
fn the_estimate_follows_a_noiseless_drive_and_its_yaw_is_the_imus() {
    let world = open_world();
    let mut sim = Sim::new(jackal(false)).unwrap();
    sim.reset(&world, 0);
    for tick in 0..100 {
        let cmd = if tick < 50 { Twist::new(0.6, 0.4) } else { Twist::new(0.4, -0.6) };
        let obs = sim.step(cmd).observation;
        let truth = world_to_frame(&obs.odom.origin, &obs.pose);
        // Melodic: the IMU's absolute yaw (the world's) is fused with variance 1e-9; the estimate
        // is that of the last 50 Hz cycle, 10 ms before the period ends (no prediction to now).
        let stale = 0.6 * 0.010 + 1e-6;
        assert!(wrap_angle(obs.odom.pose.yaw - truth.yaw).abs() < stale, "tick {tick}: {:?} vs {truth:?}", obs.odom);
        // Position from integrated velocities: the body's sideways slide and traction lag are
        // unseen, so the estimate drifts, but slowly.
        let gap = (obs.odom.pose.x - truth.x).hypot(obs.odom.pose.y - truth.y);
        assert!(gap < 0.1, "tick {tick}: {gap}");
    }
    // The odom frame has the world's axes and starts at the start position.
    let o = sim.odometry().origin;
    assert_eq!(o.yaw, 0.0);
}

#[test]
fn the_estimate_starts_converged_on_the_truth() {
    // robot_localization has run for a while when the goal is sent: no half-initialised yaw.
    let world = open_world();
    for noise in [false, true] {
        let cfg = jackal(noise);
        let mount = cfg.laser.mount;
        let mut sim = Sim::new(cfg).unwrap();
        let obs = sim.reset(&world, 2);
        let truth = world_to_frame(&obs.odom.origin, &obs.pose);
        assert!(wrap_angle(obs.odom.pose.yaw - truth.yaw).abs() < 1e-6, "{:?} vs {truth:?}", obs.odom);
        assert_eq!((obs.odom.pose.x, obs.odom.pose.y), (0.0, 0.0));
        let laser = truth.compose(&mount);
        let l = obs.odom.laser_pose;
        assert!(
            (l.x - laser.x).abs() < 1e-6 && (l.y - laser.y).abs() < 1e-6 && wrap_angle(l.yaw - laser.yaw).abs() < 1e-6
        );
        assert_eq!(sim.wheel_odometry(), Pose2::new(0.0, 0.0, 0.0));
    }
}

#[test]
fn noetic_integrates_the_gyro_and_predicts_to_the_current_time() {
    let world = open_world();
    let mut cfg = jackal(false);
    cfg.ekf.profile = appl_sim::EkfProfile::Noetic;
    let mut sim = Sim::new(cfg).unwrap();
    let start = sim.reset(&world, 0);
    // Noetic's odom frame starts at the start pose: the estimate starts at zero yaw.
    assert_eq!(start.odom.origin, start.pose);
    let errors: Vec<f64> = (0..60)
        .map(|_| {
            let obs = sim.step(Twist::new(0.0, 0.4)).observation;
            wrap_angle(obs.odom.pose.yaw - world_to_frame(&obs.odom.origin, &obs.pose).yaw)
        })
        .collect();
    // The integrated yaw keeps the few milliradians its constant-velocity model lost on the ramp…
    assert!(errors.iter().all(|e| e.abs() < 0.01), "{errors:?}");
    // …but is predicted to each period's end: the 50 ms periods end 10 ms after every other
    // filter cycle, and unpredicted those ticks would lag by 0.4 rad/s × 10 ms = 0.004 rad.
    for (tick, pair) in errors[10..].windows(2).enumerate() {
        assert!((pair[1] - pair[0]).abs() < 1e-4, "ticks {} and {}: {pair:?}", tick + 10, tick + 11);
    }
}

#[test]
fn runs_repeat_bit_for_bit_per_seed_and_differ_across_seeds() {
    let world = open_world();
    let drive = |seed: u64| {
        let mut sim = Sim::new(jackal(true)).unwrap();
        sim.reset(&world, seed);
        let mut out = Vec::new();
        for tick in 0..120 {
            let w = if tick % 40 < 20 { 1.0 } else { -0.7 };
            let obs = sim.step(Twist::new(0.3, w)).observation;
            out.push((obs.pose, obs.odom));
        }
        out
    };
    assert_eq!(drive(3), drive(3));
    assert_ne!(drive(3), drive(4));
}

#[test]
fn a_spin_on_the_spot_no_longer_holds_the_pose_forever() {
    let world = open_world();
    let spin = |cfg: SimConfig, seed: u64| -> Vec<Pose2> {
        let mut sim = Sim::new(cfg).unwrap();
        sim.reset(&world, seed);
        // 60 s at 1 rad/s; the pose at each full revolution (every 2π s ≈ 126 periods).
        let mut at_revolutions = Vec::new();
        for tick in 1..=1200 {
            sim.step(Twist::new(0.0, 1.0));
            if tick % 126 == 0 {
                at_revolutions.push(sim.pose());
            }
        }
        at_revolutions
    };
    // The ideal unicycle turns with slip but never moves: every revolution ends where it began.
    for seed in 0..3 {
        let poses = spin(SimConfig::with_physics(Physics::Ideal), seed);
        assert!(poses.iter().all(|p| (p.x, p.y) == (poses[0].x, poses[0].y)), "seed {seed}");
    }
    // The skid-steer Jackal's pivot wanders with its slip: after 60 s, 20 seeds end spread out.
    let ends: Vec<Pose2> = (0..20).map(|seed| *spin(jackal(true), seed).last().unwrap()).collect();
    let (mx, my) = (ends.iter().map(|p| p.x).sum::<f64>() / 20.0, ends.iter().map(|p| p.y).sum::<f64>() / 20.0);
    let spread = (ends.iter().map(|p| (p.x - mx).powi(2) + (p.y - my).powi(2)).sum::<f64>() / 19.0).sqrt();
    assert!(spread > 0.01, "spread of the end positions {spread} m");
    assert_eq!(spin(jackal(true), 5), spin(jackal(true), 5));
}
