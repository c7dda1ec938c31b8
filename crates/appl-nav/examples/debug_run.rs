use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Navigator, Planner};
use appl_nav::params::ParamSet;
use appl_sim::{Sim, SimConfig};
use appl_world::World;

fn main() {
    let world = World::barn(std::env::args().nth(1).map_or(0, |s| s.parse().unwrap())).unwrap();
    let cfg = SimConfig::noiseless();
    let mut sim = Sim::new(cfg.clone()).unwrap();
    let mut nc = NavConfig::default();
    nc.planner.meter_scoring_applied = std::env::var("METER").map_or(true, |v| v == "1");
    let mut nav = Navigator::new(nc, &ParamSet::default_dwa(), &cfg.laser).unwrap();
    let mut obs = sim.reset(&world, 0);
    nav.reset(&world, &obs);
    for tick in 0..2000 {
        let cmd = nav.step(&obs);
        let mb = &nav.move_base;
        if tick % 20 == 0 || tick < 5 {
            let plan = mb.latest_plan();
            let pose = nav.to_odom(&obs.pose);
            let lp = &mb.local_planner.transformed_plan;
            println!(
                "t={:.2} pose=({:.2},{:.2},{:.2}) v=({:.2},{:.2}) cmd={:?} state={:?} plan={} first={:?} last={:?} cropped={} g={:.2}",
                obs.time,
                pose[0],
                pose[1],
                pose[2],
                obs.velocity.v,
                obs.velocity.w,
                cmd.map(|c| (c.v, c.w)),
                mb.state(),
                plan.len(),
                plan.first().map(|p| (p[0], p[1])),
                plan.last(),
                lp.len(),
                nav.local_goal_direction(&obs)
            );
        }
        if tick == 240 {
            let pose = nav.to_odom(&obs.pose);
            let vel = appl_nav::trajectory::Vel { x: obs.velocity.v, y: 0.0, th: obs.velocity.w };
            let mb = &mut nav.move_base;
            let map = mb.local.master().clone();
            let tp = &mut mb.local_planner.tp;
            tp.record_rollouts = true;
            let best = tp.find_best_path(&map, pose, vel);
            let n1 = tp.rollouts.iter().filter(|t| t.cost == -1.0).count();
            let n2 = tp.rollouts.iter().filter(|t| t.cost == -2.0).count();
            println!(
                "best {:?} cost {} ; invalid -1: {n1}, -2: {n2}, total {}",
                (best.xv, best.thetav),
                best.cost,
                tp.rollouts.len()
            );
            for t in tp.rollouts.iter().filter(|t| t.cost >= 0.0).take(30) {
                println!("  valid ({:.2},{:.2}) cost {:.3} pts {}", t.xv, t.thetav, t.cost, t.points.len());
            }
            println!("footprint cost here {}", tp.footprint_cost(&map, pose[0], pose[1], pose[2]));
            let (cx, cy) = map.world_to_map(pose[0], pose[1]).unwrap();
            for dy in (-14i64..=14).rev() {
                let mut line = String::new();
                for dx in -14i64..=14 {
                    let v = map.cost((cx as i64 + dx) as usize, (cy as i64 + dy) as usize);
                    line.push(if dx == 0 && dy == 0 {
                        'R'
                    } else {
                        match v {
                            254 => '#',
                            253 => '+',
                            0 => '.',
                            _ => 'o',
                        }
                    });
                }
                println!("{line}");
            }
            let plan = mb.local_planner.transformed_plan.clone();
            for p in plan.iter().take(12) {
                println!("  plan {:.3} {:.3}", p[0] - pose[0], p[1] - pose[1]);
            }
            tp.record_rollouts = false;
        }
        let step = sim.step(cmd);
        obs = step.observation;
        if step.status.is_done() {
            println!("done {:?} at {:.2}", step.status, obs.time);
            break;
        }
    }
}
