//! The baselines' learners on tasks with known answers: APPLI's evidential classifier on a
//! separable synthetic set (and its confidence off that set), TD3 on a small control task
//! whose optimal policy is known in closed form.

use appl_learn::baselines::appli::{CENTRAL_BEAMS, Classifier, ClassifierConfig, central_features};
use appl_learn::baselines::applr::td3::{NStep, Replay, Td3, Td3Config};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// A 720-beam scan at 4 m with an obstacle at 1 m over the beams of sector `k` (of 3).
fn scan(k: Option<usize>, rng: &mut impl Rng) -> Vec<f32> {
    (0..720)
        .map(|i| {
            let near = k.is_some_and(|k| (100 + 200 * k..200 + 200 * k).contains(&i));
            (if near { 1.0 } else { 4.0 }) + rng.random_range(-0.05..0.05f32)
        })
        .collect()
}

fn inputs(scans: &[Vec<f32>]) -> Vec<f32> {
    let mut x = vec![0.0; scans.len() * CENTRAL_BEAMS];
    for (s, out) in scans.iter().zip(x.chunks_mut(CENTRAL_BEAMS)) {
        central_features(s, 5.0, out);
    }
    x
}

#[test]
fn the_evidential_classifier_learns_a_separable_set_and_is_unsure_off_it() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    let mut c = Classifier::new(ClassifierConfig::default(), 3, 3e-4, &mut rng).unwrap();
    let data: Vec<(Vec<f32>, u32)> = (0..300).map(|i| (scan(Some(i % 3), &mut rng), (i % 3) as u32)).collect();
    for epoch in 1..=15 {
        let kl = (epoch as f64 / 10.0).min(1.0);
        for chunk in data.chunks(32) {
            let scans: Vec<Vec<f32>> = chunk.iter().map(|d| d.0.clone()).collect();
            let labels: Vec<u32> = chunk.iter().map(|d| d.1).collect();
            c.update(&inputs(&scans), &labels, kl, &mut rng).unwrap();
        }
    }
    let test: Vec<Vec<f32>> = (0..30).map(|i| scan(Some(i % 3), &mut rng)).collect();
    let ev = c.evidence(&inputs(&test)).unwrap();
    let right = ev.iter().enumerate().filter(|(i, e)| e.predicted == i % 3).count();
    assert_eq!(right, 30, "held-out synthetic scans are classified correctly");
    let seen = ev.iter().map(|e| e.confidence).sum::<f32>() / 30.0;
    // Off the training set: boxed in, everything at 0.5 m, unlike any training scan.
    let boxed: Vec<Vec<f32>> = (0..10).map(|_| scan(None, &mut rng).iter().map(|r| r - 3.5).collect()).collect();
    let unseen = c.evidence(&inputs(&boxed)).unwrap().iter().map(|e| e.confidence).sum::<f32>() / 10.0;
    assert!(seen > 0.8, "confident on the kind of scan it was trained on: {seen}");
    assert!(unseen < 0.8 && unseen < seen - 0.25, "confidence drops off the training distribution: {unseen} vs {seen}");
}

/// s ∈ [−1, 1], a ∈ [−1, 1], s′ = clip(s + ¼a), r = −|s′|, 12 steps: optimal a*(s) = clip(−4s, −1, 1).
fn step(s: f32, a: f32) -> (f32, f32) {
    let s2 = (s + 0.25 * a).clamp(-1.0, 1.0);
    (s2, -s2.abs())
}

fn episode_return(policy: &dyn Fn(f32) -> f32, starts: &[f32]) -> f32 {
    let mut total = 0.0;
    for &s0 in starts {
        let mut s = s0;
        for _ in 0..12 {
            let (s2, r) = step(s, policy(s));
            total += r;
            s = s2;
        }
    }
    total / starts.len() as f32
}

#[test]
fn td3_finds_the_known_optimum_of_a_reaching_task() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let config = Td3Config {
        hidden: vec![64, 64],
        gamma: 0.9,
        n_step: 2,
        actor_lr: 1e-3,
        critic_lr: 1e-3,
        batch_size: 64,
        ..Td3Config::default()
    };
    let mut td3 = Td3::new(config.clone(), 1, 1, &mut rng).unwrap();
    let mut replay = Replay::new(1, 1, 100_000);
    let mut nstep = NStep::new(config.n_step, config.gamma);
    let mut s = rng.random_range(-1.0..1.0f32);
    let mut t = 0;
    for i in 0..6000 {
        let a = if i < 500 {
            rng.random_range(-1.0..1.0f32)
        } else {
            (td3.actor().unwrap().act(&[s]).unwrap()[0] + rng.random_range(-0.3..0.3f32)).clamp(-1.0, 1.0)
        };
        let (s2, r) = step(s, a);
        t += 1;
        let end = t == 12;
        for tr in nstep.push(vec![s], vec![a], r as f64, &[s2], end) {
            replay.push(&tr).unwrap();
        }
        s = if end { rng.random_range(-1.0..1.0f32) } else { s2 };
        if end {
            t = 0;
        }
        if replay.len() >= 256 {
            td3.update(&replay.batch(config.batch_size, &mut rng), &mut rng).unwrap();
        }
    }
    let actor = td3.actor().unwrap();
    let learned = |s: f32| actor.act(&[s]).unwrap()[0];
    let optimal = |s: f32| (-4.0 * s).clamp(-1.0, 1.0);
    let starts: Vec<f32> = (0..21).map(|i| -1.0 + 0.1 * i as f32).collect();
    let (best, got, idle) =
        (episode_return(&optimal, &starts), episode_return(&learned, &starts), episode_return(&|_| 0.0, &starts));
    for s in [-0.9f32, -0.5, 0.5, 0.9] {
        assert!((learned(s) - optimal(s)).abs() < 0.25, "π({s}) = {} vs optimal {}", learned(s), optimal(s));
    }
    assert!(best - got < 0.1 * (best - idle), "return {got} vs optimal {best} (standing still: {idle})");
}

#[test]
fn appli_refuses_to_fit_with_an_empty_context_class() {
    use appl_learn::baselines::appli::context::Context;
    use appl_learn::baselines::appli::train::{AppliHyper, ContextSample, fit_classifier};
    let hyper = AppliHyper { epochs: 1, ..AppliHyper::default() };
    let samples: Vec<ContextSample> = [Context::Curve, Context::OpenSpace, Context::NarrowEntrance]
        .iter()
        .map(|&context| ContextSample { world: 0, ranges_mm: vec![3000; 720], context })
        .collect();
    let mut c = hyper.classifier(0).unwrap();
    let e = fit_classifier(&hyper, &mut c, &samples, 0, &mut |_| std::ops::ControlFlow::Continue(())).unwrap_err();
    assert!(e.to_string().contains("`narrow_corridor` has no training scans"), "{e}");
}

fn tiny_worlds() -> std::sync::Arc<Vec<appl_world::World>> {
    std::sync::Arc::new(vec![appl_world::World::barn(0).unwrap(), appl_world::World::barn(7).unwrap()])
}

#[test]
fn an_applr_run_is_a_function_of_its_seed_and_thread_count() {
    use appl_learn::baselines::applr::{ApplrHyper, ApplrSpec, ApplrStart, train_applr};
    let mut hyper = ApplrHyper { warmup_steps: 12, round_steps: 6, ..ApplrHyper::default() };
    hyper.td3.hidden = vec![16, 16];
    hyper.td3.batch_size = 8;
    let spec = |seed| ApplrSpec {
        hyper: hyper.clone(),
        worlds: tiny_worlds(),
        sim: appl_sim::SimConfig::default(),
        nav: appl_nav::move_base::NavConfig::default(),
        initial: appl_nav::params::ParamSet::default_dwa(),
        budget: 48,
        seed,
        threads: 2,
    };
    let run = |seed| {
        let s = spec(seed);
        let mut agent = s.hyper.agent(seed).unwrap();
        let mut rounds = 0;
        let p = train_applr(&s, &mut agent, ApplrStart::Fresh, &mut |v| {
            assert!(v.round.mean_reward.is_finite());
            rounds += 1;
            std::ops::ControlFlow::Continue(())
        })
        .unwrap();
        let w: Vec<Vec<f32>> =
            agent.vars.named.iter().map(|(_, v)| v.as_tensor().flatten_all().unwrap().to_vec1().unwrap()).collect();
        (p, w, rounds)
    };
    let (pa, wa, ra) = run(3);
    let (pb, wb, _) = run(3);
    assert_eq!(pa, pb);
    assert_eq!(wa, wb, "same seed and threads, same weights bit for bit");
    assert!(pa.feedback >= 48 && pa.updates > 0 && ra >= 4, "{pa:?}");
    let (_, wc, _) = run(4);
    assert_ne!(wa, wc, "another seed, another run");
}

#[test]
fn appli_collection_does_not_depend_on_the_thread_count() {
    use appl_learn::baselines::appli::train::{AppliHyper, collect_contexts};
    let go = |threads| {
        collect_contexts(
            &AppliHyper::default(),
            &tiny_worlds(),
            &appl_sim::SimConfig::default(),
            &appl_nav::move_base::NavConfig::default(),
            &appl_nav::params::ParamSet::default_dwa(),
            120,
            5,
            threads,
            &mut |_| std::ops::ControlFlow::Continue(()),
        )
        .unwrap()
    };
    let (a, ca) = go(1);
    let (b, cb) = go(3);
    assert_eq!(a.len(), 120);
    assert_eq!(a, b);
    assert_eq!(ca, cb);
}

#[test]
fn appli_places_the_plan_from_the_robots_true_pose_which_is_the_odom_origin_with_ideal_physics() {
    use appl_learn::baselines::appli::train::plan_ahead;
    use appl_nav::navigator::{Drive, Navigator};
    use appl_sim::{Physics, Sim, SimConfig};
    let world = &tiny_worlds()[0];
    // Largest gap between plan_ahead's points and the plan placed through the fixed odom
    // origin, and the largest drift of the estimate, over a drive's looks.
    let drive = |physics: Physics| -> (f64, f64) {
        let sim_cfg = SimConfig::with_physics(physics);
        let mut sim = Sim::new(sim_cfg.clone()).unwrap();
        let mut nav = Navigator::new(
            appl_nav::move_base::NavConfig::default(),
            &appl_nav::params::ParamSet::default_dwa(),
            &sim_cfg.laser,
        )
        .unwrap();
        let mut drive = Drive::start(world, &mut sim, &mut nav, 3, "default", false);
        let (mut gap, mut drift) = (0f64, 0f64);
        for _ in 0..60 {
            let ahead = plan_ahead(&nav, &sim);
            let fixed: Vec<[f64; 2]> = nav.move_base.latest_plan().iter().map(|p| nav.to_world([p[0], p[1]])).collect();
            // plan_ahead drops the points behind the robot: compare its points with the tail.
            let tail = &fixed[fixed.len() - ahead.len()..];
            for (a, b) in ahead.iter().zip(tail) {
                gap = gap.max((a[0] - b[0]).hypot(a[1] - b[1]));
            }
            let (odom, truth) = (sim.odometry(), sim.pose());
            let believed = odom.origin.transform([odom.pose.x, odom.pose.y]);
            drift = drift.max((believed[0] - truth.x).hypot(believed[1] - truth.y));
            if drive.run_ticks(&mut sim, &mut nav, 5) {
                break;
            }
        }
        (gap, drift)
    };
    let (gap, drift) = drive(Physics::Ideal);
    assert!(gap < 1e-9 && drift < 1e-9, "ideal: gap {gap}, drift {drift}");
    let (gap, drift) = drive(Physics::Jackal);
    assert!(
        drift > 1e-3 && gap > 1e-3,
        "the Jackal's estimate drifts and the plan moves with the robot: gap {gap}, drift {drift}"
    );
}

#[test]
fn an_applr_run_stopped_at_a_round_and_resumed_ends_with_the_same_weights() {
    use appl_learn::baselines::applr::td3::Transition;
    use appl_learn::baselines::applr::{ApplrHyper, ApplrSpec, ApplrStart, ApplrState, train_applr};
    let mut hyper = ApplrHyper { warmup_steps: 12, round_steps: 6, ..ApplrHyper::default() };
    hyper.td3.hidden = vec![16, 16];
    hyper.td3.batch_size = 8;
    let spec = ApplrSpec {
        hyper,
        worlds: tiny_worlds(),
        sim: appl_sim::SimConfig::default(),
        nav: appl_nav::move_base::NavConfig::default(),
        initial: appl_nav::params::ParamSet::default_dwa(),
        budget: 60,
        seed: 5,
        threads: 2,
    };
    let weights = |a: &appl_learn::baselines::applr::td3::Td3| -> Vec<Vec<f32>> {
        a.vars.named.iter().map(|(_, v)| v.as_tensor().flatten_all().unwrap().to_vec1().unwrap()).collect()
    };
    // Stops after round `stop` (never, if 0) or goes on from `from`; returns the final agent and
    // what a checkpoint of the last round seen would keep.
    type Kept = (ApplrState, appl_learn::policy::LearnerState, Vec<Transition>);
    let run = |from: Option<&Kept>, stop: u64| {
        let mut agent = spec.hyper.agent(spec.seed).unwrap();
        let mut buffer: Vec<Transition> = from.map(|k| k.2.clone()).unwrap_or_default();
        let mut kept = None;
        let mut replay;
        let start = match from {
            None => ApplrStart::Fresh,
            Some(k) => {
                agent.restore(&k.1).unwrap();
                replay = k.2.clone().into_iter().map(Ok);
                ApplrStart::Exact { state: k.0.clone(), transitions: &mut replay }
            }
        };
        train_applr(&spec, &mut agent, start, &mut |v| {
            buffer.extend_from_slice(v.new_transitions);
            kept = Some((v.state.clone(), v.agent.state().unwrap(), buffer.clone()));
            if v.round.progress.rounds == stop {
                std::ops::ControlFlow::Break(())
            } else {
                std::ops::ControlFlow::Continue(())
            }
        })
        .unwrap();
        (weights(&agent), kept.unwrap())
    };
    let (whole, _) = run(None, 0);
    // Round 3 ends inside the random warm-up's last steps and with episodes in flight.
    let (_, stopped) = run(None, 3);
    assert!(stopped.0.collectors.iter().any(|c| !c.in_flight.is_empty()), "nothing in flight");
    assert!(stopped.0.random_warmup);
    let (resumed, _) = run(Some(&stopped), 0);
    assert_eq!(resumed, whole, "stopped after round 3 and resumed");
}
