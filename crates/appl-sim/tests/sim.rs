//! Behaviour of the simulator that everything above it relies on.

use appl_sim::{FollowConfig, PathFollower, Sim, SimConfig, Status, Twist};
use appl_world::{Circle, Grid, Pose2, World};

/// A world whose field holds only BARN's two side-wall rows: nothing near the corridor's centre.
fn empty_world() -> World {
    let mut g = Grid::new(30, 30);
    for c in 0..30 {
        g.set(0, c, true);
        g.set(29, c, true);
    }
    let path = std::iter::once((15, 0)).chain((0..30).map(|c| (15, c))).collect();
    World::new("empty", g, path).unwrap()
}

fn drive(sim: &mut Sim, world: &World, seed: u64, steps: usize) -> Vec<Pose2> {
    let obs = sim.reset(world, seed);
    let mut follower = PathFollower::new(world, FollowConfig::default(), &sim.config().laser);
    let mut poses = vec![obs.pose];
    let mut obs = obs;
    for _ in 0..steps {
        let step = sim.step(follower.command(&obs));
        poses.push(step.observation.pose);
        obs = step.observation;
        if step.status.is_done() {
            break;
        }
    }
    poses
}

#[test]
fn same_seed_same_run_different_seed_different_run() {
    let world = World::barn(0).unwrap();
    let mut sim = Sim::new(SimConfig::default()).unwrap();
    let a = drive(&mut sim, &world, 7, 300);
    let b = drive(&mut sim, &world, 7, 300);
    let c = drive(&mut sim, &world, 8, 300);
    assert_eq!(a, b, "same seed must reproduce the run bit for bit");
    assert_ne!(a, c, "another seed must give another run");
    // A fresh simulator gives the same run too: no hidden state survives reset.
    let mut other = Sim::new(SimConfig::default()).unwrap();
    assert_eq!(drive(&mut other, &world, 7, 300), a);
}

#[test]
fn noiseless_runs_do_not_depend_on_the_seed() {
    let world = World::barn(5).unwrap();
    let mut sim = Sim::new(SimConfig::noiseless()).unwrap();
    assert_eq!(drive(&mut sim, &world, 1, 200), drive(&mut sim, &world, 2, 200));
}

#[test]
fn velocity_tracks_commands_under_the_jackal_limits() {
    let world = empty_world();
    let mut sim = Sim::new(SimConfig::noiseless()).unwrap();
    sim.reset(&world, 0);
    // 20 m/s² over one 50 ms period is 1.0 m/s; 25 rad/s² is 1.25 rad/s.
    let s = sim.step(Twist::new(5.0, 10.0));
    assert!((s.observation.velocity.v - 1.0).abs() < 1e-9, "{:?}", s.observation.velocity);
    assert!((s.observation.velocity.w - 1.25).abs() < 1e-9);
    // The velocity limits (2.0 m/s, 4.0 rad/s) cap the rest.
    for _ in 0..3 {
        sim.step(Twist::new(5.0, 10.0));
    }
    let v = sim.observation().velocity;
    assert!((v.v - 2.0).abs() < 1e-9 && (v.w - 4.0).abs() < 1e-9, "{v:?}");
}

#[test]
fn stale_command_means_stop_after_the_timeout() {
    let world = empty_world();
    let mut sim = Sim::new(SimConfig::noiseless()).unwrap();
    sim.reset(&world, 0);
    sim.step(Twist::new(0.5, 0.0));
    // Non-finite commands are ignored (diff_drive_controller), so the 0.5 m/s command ages.
    for _ in 0..4 {
        let s = sim.step(Twist::new(f64::NAN, 0.0));
        assert!((s.observation.velocity.v - 0.5).abs() < 1e-9, "still driving at {}", s.observation.time);
    }
    // 0.25 s after the command the controller stops the robot (25 ms to brake from 0.5 m/s).
    let s = sim.step(Twist::new(f64::NAN, 0.0));
    assert_eq!(s.observation.velocity.v, 0.0);
}

#[test]
fn first_contact_ends_the_episode_at_the_exact_contact_pose() {
    let mut world = empty_world();
    // A cylinder 0.5 m ahead of the chassis front (front face at 0.21 m from base_link).
    let start = world.protocol.start;
    world.obstacles.push(Circle { x: start.x, y: start.y + 0.21 + 0.075 + 0.5, r: 0.075 });
    let mut sim = Sim::new(SimConfig::noiseless()).unwrap();
    sim.reset(&world, 0);
    let mut last = Status::Running;
    for _ in 0..100 {
        last = sim.step(Twist::new(0.5, 0.0)).status;
        if last.is_done() {
            break;
        }
    }
    assert_eq!(last, Status::Collision);
    let pose = sim.pose();
    assert!((pose.y - (start.y + 0.5)).abs() < 1e-5, "contact at y = {}", pose.y);
    assert!(sim.record().collided && !sim.record().success);
    // Once ended, stepping changes nothing.
    let again = sim.step(Twist::new(1.0, 0.0));
    assert_eq!(again.status, Status::Collision);
    assert_eq!(again.observation.pose, pose);
}

#[test]
fn grazing_past_a_cylinder_is_not_a_collision() {
    let mut world = empty_world();
    let start = world.protocol.start;
    // Beside the path, 1 mm clear of the wheels' outer faces (y half-extent 0.207795).
    world.obstacles.push(Circle { x: start.x - 0.207795 - 0.075 - 0.001, y: start.y + 1.0, r: 0.075 });
    let mut sim = Sim::new(SimConfig::noiseless()).unwrap();
    sim.reset(&world, 0);
    for _ in 0..60 {
        let s = sim.step(Twist::new(0.5, 0.0));
        assert_ne!(s.status, Status::Collision, "at {:?}", s.observation.pose);
    }
    assert!(sim.pose().y > start.y + 1.3);
}

#[test]
fn success_within_one_metre_of_the_goal_and_barn_clock() {
    let mut world = empty_world();
    world.protocol.start = Pose2::new(-2.25, 11.5, std::f64::consts::FRAC_PI_2);
    let mut sim = Sim::new(SimConfig::noiseless()).unwrap();
    sim.reset(&world, 0);
    let mut status = Status::Running;
    for _ in 0..100 {
        status = sim.step(Twist::new(0.5, 0.0)).status;
        if status.is_done() {
            break;
        }
    }
    assert_eq!(status, Status::Success);
    let rec = sim.record();
    assert!(sim.pose().y > 12.0 - 0.011 && sim.pose().y <= 12.01);
    // The clock starts after 0.1 m of motion: the remaining 0.4 m at 0.5 m/s take 0.8 s.
    assert!((rec.time_s - 0.8).abs() < 0.011, "{rec:?}");
    assert!(sim.time() - rec.time_s > 0.19);
    assert!(rec.nav_metric > 0.0 && rec.success);
}

#[test]
fn a_robot_that_never_moves_times_out_at_the_limit() {
    let world = empty_world();
    let mut sim = Sim::new(SimConfig::noiseless()).unwrap();
    sim.reset(&world, 0);
    let mut steps = 0;
    loop {
        steps += 1;
        if sim.step(Twist::ZERO).status.is_done() {
            break;
        }
    }
    assert_eq!(sim.status(), Status::Timeout);
    assert_eq!(steps, 2000); // 100 s at 20 Hz
    assert!(sim.record().timeout);
}

/// The first hit of the ray `o + t·(cos a, sin a)`, `range_min ≤ t ≤ range_max`, with any of the
/// cylinders: the smaller root of |o + t·u − c|² = r², written out (no index, no fan).
fn closed_form_range(obstacles: &[Circle], o: [f64; 2], a: f64) -> Option<f64> {
    let u = [a.cos(), a.sin()];
    let mut best: Option<f64> = None;
    for c in obstacles {
        let (fx, fy) = (o[0] - c.x, o[1] - c.y);
        let b = fx * u[0] + fy * u[1];
        let disc = b * b - (fx * fx + fy * fy - c.r * c.r);
        if disc < 0.0 {
            continue;
        }
        let t = -b - disc.sqrt();
        if (0.1..=30.0).contains(&t) && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    }
    best
}

#[test]
fn observed_scan_is_taken_from_the_mounted_laser() {
    let world = World::barn(3).unwrap();
    let mut sim = Sim::new(SimConfig::noiseless()).unwrap();
    let obs = sim.reset(&world, 0);
    assert_eq!(obs.scan.ranges.len(), 720);
    // The UST-10 sits 0.055 m ahead of base_link, unrotated; beam i is at
    // −2.35619 + i·4.71238/719 rad from the heading.
    let p = obs.pose;
    let laser = [p.x + 0.055 * p.yaw.cos(), p.y + 0.055 * p.yaw.sin()];
    let mut hits = 0;
    for (i, &r) in obs.scan.ranges.iter().enumerate() {
        let a = p.yaw - 2.35619 + i as f64 * (4.71238 / 719.0);
        match (closed_form_range(&world.obstacles, laser, a), r.is_finite()) {
            (Some(want), true) => {
                assert!((r as f64 - want).abs() < 1e-5, "beam {i}: {r} vs {want}");
                hits += 1;
            }
            (None, false) => {}
            (want, _) => panic!("beam {i}: {r} vs {want:?}"),
        }
    }
    // From the start the corridor walls and the field fill most of the view.
    assert!(hits > 500, "{hits} beams hit");
}

#[test]
fn bad_config_names_the_field() {
    let mut cfg = SimConfig::default();
    cfg.laser.range_max = f64::NAN;
    assert_eq!(Sim::new(cfg).err().unwrap().field, "laser.range_max");
    let cfg = SimConfig { physics_dt: 0.007, ..SimConfig::default() };
    assert_eq!(Sim::new(cfg).err().unwrap().field, "control_period");
    let mut cfg = SimConfig::default();
    cfg.robot.max_linear_acceleration = -1.0;
    assert_eq!(Sim::new(cfg).err().unwrap().field, "robot.max_linear_acceleration");
    // The Jackal physics' own fields.
    let mut cfg = SimConfig::default();
    cfg.skid_steer.icr_expansion = 0.9;
    assert_eq!(Sim::new(cfg).err().unwrap().field, "skid_steer.icr_expansion");
    let mut cfg = SimConfig::default();
    cfg.robot.track = 0.0;
    assert_eq!(Sim::new(cfg).err().unwrap().field, "robot.track");
    let mut cfg = SimConfig::default();
    cfg.ekf.process_noise[5] = f64::NAN;
    assert_eq!(Sim::new(cfg).err().unwrap().field, "ekf.process_noise[5]");
    let mut cfg = SimConfig::default();
    cfg.ekf.rate_hz = 30.0;
    assert_eq!(Sim::new(cfg).err().unwrap().field, "ekf.rate_hz");
    let mut cfg = SimConfig::default();
    cfg.actuation_noise.icr_offset_stddev = -0.01;
    assert_eq!(Sim::new(cfg).err().unwrap().field, "actuation_noise.icr_offset_stddev");
    // A unicycle read by the truth needs no track.
    let mut cfg = SimConfig::with_physics(appl_sim::Physics::Ideal);
    cfg.robot.track = 0.0;
    assert!(Sim::new(cfg).is_ok());
}
