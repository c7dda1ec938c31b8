//! The step API drives exactly the episode the navigator's own loop drives: the same record,
//! counters and trace for a fixed θ and for a policy re-choosing θ every period.

use appl_episodes::{Chooser, Episode, EpisodeError, run_one, run_seed};
use appl_learn::feedback::Levels;
use appl_learn::observation::Normalization;
use appl_learn::policy::{Deployed, Deployment, Method};
use appl_learn::train::Hyper;
use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Navigator, run_episode};
use appl_nav::params::ParamSet;
use appl_sim::{Sim, SimConfig};
use appl_world::World;

fn deployed(method: Method, levels: Levels) -> Deployed {
    let library = ParamSet::library_all();
    let learner = Hyper::paper(method, levels).learner(library.len(), 3).unwrap();
    Deployed {
        name: "untrained".into(),
        method,
        policy: learner.policy().unwrap(),
        library,
        normalization: Normalization::default(),
        mode: Deployment::Sample,
    }
}

/// The loop `run_one` used before the step API existed.
fn reference(world: &World, cfg: &SimConfig, nav: &NavConfig, chooser: &Chooser, seed: u64) -> appl_sim::Trace {
    let mut sim = Sim::new(cfg.clone()).unwrap();
    let mut planner = Navigator::new(nav.clone(), chooser.initial(), &cfg.laser).unwrap();
    let out = match chooser {
        Chooser::Fixed(p) => run_episode(world, &mut sim, &mut planner, seed, &p.name, true, &mut |_| None),
        Chooser::Policy(l) => {
            let mut rng = appl_episodes::deploy_rng(seed);
            run_episode(world, &mut sim, &mut planner, seed, &l.name, true, &mut |obs| {
                Some(l.decide(obs, &mut rng).unwrap())
            })
        }
    }
    .unwrap();
    out.trace.unwrap()
}

#[test]
fn run_one_on_the_step_api_repeats_the_navigator_loop() {
    let world = World::barn(3).unwrap();
    let cfg = SimConfig::default();
    let nav = NavConfig::default();
    let choosers = [
        Chooser::Fixed(ParamSet::library(3)),
        Chooser::Policy(Box::new(deployed(Method::Continuous, Levels::Continuous))),
        Chooser::Policy(Box::new(deployed(Method::Discrete, Levels::Discrete(3)))),
    ];
    for chooser in &choosers {
        let seed = run_seed(0, &world, 1);
        let (line, trace) = run_one(&world, &cfg, &nav, chooser, seed, true).unwrap();
        let want = reference(&world, &cfg, &nav, chooser, seed);
        assert_eq!(serde_json::to_string(&trace.unwrap()).unwrap(), serde_json::to_string(&want).unwrap());
        assert_eq!(Some(&line.record), want.record.as_ref());
        assert_eq!(
            line.deploy.is_some(),
            chooser.name() == "untrained" && matches!(chooser, Chooser::Policy(l) if l.method == Method::Continuous)
        );
    }
}

#[test]
fn an_episode_steps_one_second_at_a_time_and_refuses_bad_theta_and_steps_after_the_end() {
    let world = World::barn(0).unwrap();
    let cfg = SimConfig::default();
    let mut ep = Episode::start(&world, &cfg, &NavConfig::default(), &ParamSet::default_dwa(), 7, "t").unwrap();
    assert!(!ep.is_done());
    ep.step(None).unwrap();
    assert_eq!(ep.periods(), 1);
    assert!((ep.observation().time - 1.0).abs() < 1e-9);
    let mut bad = ParamSet::library(1);
    bad.values[0] = f64::NAN;
    let e = ep.step(Some(&bad)).unwrap_err();
    assert!(e.to_string().contains("max_vel_x"), "{e}");
    assert_eq!(ep.periods(), 1, "a refused θ drives nothing");
    while !ep.step(Some(&ParamSet::library(2))).unwrap() {}
    assert!(ep.line().is_some());
    assert!(matches!(ep.step(None), Err(EpisodeError::Ended)));
    assert!(!ep.plan_world().is_empty() || ep.line().unwrap().record.success);
}
