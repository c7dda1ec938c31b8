//! Online training end to end on real BARN worlds (tiny budgets), determinism, and checkpoints.

use appl_learn::checkpoint::{self, CheckpointError, MethodHyper, Model, ModelCard, current_ranges};
use appl_learn::feedback::{BinScheme, FeedbackScale, Levels};
use appl_learn::observation::OBS_DIM;
use appl_learn::policy::{Explore, Learner, Method};
use appl_learn::train::{Hyper, Progress, RoundStats, Start, TrainError, TrainSpec, bin_sample, bin_sets, train};
use appl_nav::move_base::NavConfig;
use appl_nav::params::ParamSet;
use appl_sim::SimConfig;
use appl_world::World;
use rand::SeedableRng;
use std::ops::ControlFlow;
use std::sync::Arc;

fn spec(method: Method, levels: Levels, budget: u64, seed: u64) -> TrainSpec {
    let mut hyper = Hyper::paper(method, levels);
    hyper.round_periods = 10;
    hyper.warmup_samples = 16;
    hyper.batch_size = 16;
    hyper.updates_per_sample = 0.5;
    TrainSpec {
        hyper,
        library: ParamSet::library_all(),
        worlds: Arc::new(vec![World::barn(0).unwrap(), World::barn(7).unwrap()]),
        sim: SimConfig::default(),
        nav: NavConfig::default(),
        budget,
        seed,
        threads: 2,
    }
}

fn run(spec: &TrainSpec) -> (Learner, Progress, Vec<RoundStats>) {
    let mut learner = spec.hyper.learner(spec.library.len(), spec.seed).unwrap();
    let mut rounds = Vec::new();
    let progress = train(spec, &mut learner, Start::Fresh, &mut |s: &RoundStats, _: &Learner| {
        rounds.push(s.clone());
        ControlFlow::Continue(())
    })
    .unwrap();
    (learner, progress, rounds)
}

fn weights(l: &Learner) -> Vec<(String, Vec<f32>)> {
    l.vars().named.iter().map(|(n, v)| (n.clone(), v.as_tensor().flatten_all().unwrap().to_vec1().unwrap())).collect()
}

fn probe() -> Vec<f32> {
    (0..OBS_DIM).map(|i| ((i * 37) % 100) as f32 / 100.0 - 0.5).collect()
}

#[test]
fn a_training_run_is_a_function_of_its_seed_and_thread_count() {
    let s = spec(Method::Discrete, Levels::Discrete(3), 60, 5);
    let (a, pa, ra) = run(&s);
    let (b, pb, _) = run(&s);
    assert_eq!(pa, pb);
    assert_eq!(weights(&a), weights(&b));
    assert_eq!(pa.feedback, 60);
    assert!(pa.updates > 0, "{pa:?}");
    assert!(ra.iter().all(|r| r.mean_feedback.is_finite()));
    let (c, _, _) = run(&spec(Method::Discrete, Levels::Discrete(3), 60, 6));
    assert_ne!(weights(&a), weights(&c), "another seed, another run");
}

fn card(spec: &TrainSpec, progress: Progress) -> ModelCard {
    ModelCard {
        format: String::new(),
        name: format!("{}-l{}", spec.hyper.method, spec.hyper.levels),
        method: spec.hyper.method,
        library: spec.library.clone(),
        param_ranges: current_ranges(),
        hyper: MethodHyper::Apple(spec.hyper.clone()),
        seed: spec.seed,
        threads: spec.threads,
        budget: spec.budget,
        worlds: "barn:0,barn:7".into(),
        tier: spec.nav.tier,
        physics: spec.sim.physics().expect("a preset"),
        progress,
        wall_s: 0.0,
        code_version: "test".into(),
        weights: String::new(),
        weights_bytes: 0,
        weights_fnv1a: String::new(),
        resume: None,
    }
}

#[test]
fn a_checkpoint_round_trip_gives_bit_identical_predictions_and_bad_files_are_refused() {
    let dir = std::env::temp_dir().join(format!("appl-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let s = spec(Method::Continuous, Levels::Continuous, 40, 9);
    let (learner, progress, _) = run(&s);
    let file = dir.join("model.json");
    checkpoint::save(&file, &card(&s, progress.clone()), learner.vars()).unwrap();
    let loaded = checkpoint::load(&dir).unwrap();
    assert_eq!(loaded.card.progress, progress);
    let mut r1 = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(0);
    let mut r2 = r1.clone();
    let x = probe();
    let a = learner.policy().unwrap().act(&x, Explore::None, &mut r1).unwrap();
    let b = loaded.policy.act(&x, Explore::None, &mut r2).unwrap();
    assert_eq!(a, b);
    let Model::Apple(loaded_learner) = &loaded.model else { panic!("an APPLE model") };
    assert_eq!(weights(&learner), weights(loaded_learner));

    // Truncated weights.
    let weights_file = dir.join("model.safetensors");
    let bytes = std::fs::read(&weights_file).unwrap();
    std::fs::write(&weights_file, &bytes[..bytes.len() / 2]).unwrap();
    let e = checkpoint::load(&dir).err().unwrap();
    assert!(matches!(e, CheckpointError::Weights { .. }) && e.to_string().contains("model.safetensors"), "{e}");
    // Corrupt card.
    std::fs::write(&weights_file, &bytes).unwrap();
    let text = std::fs::read_to_string(&file).unwrap();
    std::fs::write(&file, &text[..text.len() - 10]).unwrap();
    let e = checkpoint::load(&dir).err().unwrap();
    assert!(e.to_string().contains("model.json"), "{e}");
    // A card whose weights are another model's (right hash, wrong shapes).
    let d = spec(Method::Discrete, Levels::Discrete(3), 20, 1);
    let (dl, dp, _) = run(&d);
    checkpoint::save(&dir.join("other.json"), &card(&d, dp), dl.vars()).unwrap();
    let mut other: serde_json::Value = serde_json::from_str(&text).unwrap();
    let o: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("other.json")).unwrap()).unwrap();
    for k in ["weights", "weights_bytes", "weights_fnv1a"] {
        other[k] = o[k].clone();
    }
    std::fs::write(&file, serde_json::to_vec(&other).unwrap()).unwrap();
    let e = checkpoint::load(&dir).err().unwrap();
    assert!(e.to_string().contains("missing") || e.to_string().contains("shape"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

// Regressions of the update accounting (issue 20, item 1): a run or resume with less budget
// left than the warm-up still learns, and the updates due for the last round's samples are
// made before the run ends.

fn accounting_spec(budget: u64, warmup_samples: usize, updates_per_sample: f64, threads: usize) -> TrainSpec {
    let mut s = spec(Method::Discrete, Levels::Discrete(3), budget, 3);
    s.hyper.warmup_samples = warmup_samples;
    s.hyper.updates_per_sample = updates_per_sample;
    s.threads = threads;
    s
}

/// Continues `learner` from `start` and returns the final counters and every round's stats.
fn run_from(spec: &TrainSpec, learner: &mut Learner, start: Progress) -> (Progress, Vec<RoundStats>) {
    let mut rounds = Vec::new();
    let progress = train(spec, learner, Start::Counters(start), &mut |s: &RoundStats, _: &Learner| {
        rounds.push(s.clone());
        ControlFlow::Continue(())
    })
    .unwrap();
    (progress, rounds)
}

/// The training loop's own rule, replayed from the rounds: the dataset of a run starting at
/// `start` holds at most the budget left (none of these budgets reach `dataset_capacity`);
/// once it holds `max(warmup_samples, batch_size)` — capped at that capacity — each round's
/// samples are due `updates_per_sample` updates (fractions accumulate), made during the next
/// round, or at the end of the last. Returns the total due after each round.
fn due_after_each_round(spec: &TrainSpec, start: &Progress, rounds: &[RoundStats]) -> Vec<u64> {
    let h = &spec.hyper;
    let capacity = h.dataset_capacity.min((spec.budget - start.feedback) as usize);
    let warm = h.warmup_samples.max(h.batch_size).min(capacity);
    let (mut fed_before, mut fed_since_warm) = (start.feedback, 0u64);
    rounds
        .iter()
        .map(|r| {
            let fed = r.progress.feedback - fed_before;
            fed_before = r.progress.feedback;
            // Every sample of the round is counted at its level (3 levels here).
            assert_eq!(r.level_counts.len(), 3);
            assert_eq!(r.level_counts.iter().sum::<u64>(), fed, "{:?}", r.level_counts);
            assert_eq!(r.dataset_len as u64, (r.progress.feedback - start.feedback).min(capacity as u64));
            if r.dataset_len >= warm {
                fed_since_warm += fed;
            }
            (h.updates_per_sample * fed_since_warm as f64).floor() as u64
        })
        .collect()
}

/// Every round has made the updates due for the rounds before it, and the run ends with
/// every update due (the last round's included) made.
fn assert_updates_as_due(spec: &TrainSpec, start: &Progress, rounds: &[RoundStats], end: &Progress) {
    let due = due_after_each_round(spec, start, rounds);
    let made: Vec<u64> = rounds.iter().map(|r| r.progress.updates - start.updates).collect();
    let mut expected: Vec<u64> = std::iter::once(0).chain(due.iter().copied()).take(rounds.len()).collect();
    *expected.last_mut().expect("at least one round") = *due.last().expect("at least one round");
    assert_eq!(made, expected, "updates made by the end of each round (due after each: {due:?})");
    assert_eq!(end.updates - start.updates, *due.last().unwrap(), "{end:?}");
    assert_eq!(end, &rounds.last().unwrap().progress, "the observer saw the final counters");
}

#[test]
fn a_run_or_resume_with_less_budget_left_than_the_warm_up_still_makes_updates() {
    // The paper's warm-up (512 samples) is more than a fresh run of 60 signals can collect.
    let fresh = accounting_spec(60, 512, 1.0, 2);
    let mut learner = fresh.hyper.learner(fresh.library.len(), fresh.seed).unwrap();
    let (first, rounds) = run_from(&fresh, &mut learner, Progress::default());
    assert!(first.feedback >= 60, "{first:?}");
    assert!(first.updates > 0, "a fresh run of 60 signals made no update: {first:?}");
    assert_updates_as_due(&fresh, &Progress::default(), &rounds, &first);

    // Resumed with 40 signals left: its dataset starts empty and can hold only those 40.
    let resumed = accounting_spec(first.feedback + 40, 512, 1.0, 2);
    let (end, rounds) = run_from(&resumed, &mut learner, first.clone());
    assert!(end.updates > first.updates, "a resume with 40 signals left made no update: {first:?} → {end:?}");
    assert_updates_as_due(&resumed, &first, &rounds, &end);
}

#[test]
fn the_updates_due_for_the_last_rounds_samples_are_made() {
    // A warm-up the run passes early, and 1.5 updates per sample so every round past it
    // (the last included: it brings at least one sample) is due at least one update.
    for threads in [1, 2] {
        let s = accounting_spec(60, 16, 1.5, threads);
        let mut learner = s.hyper.learner(s.library.len(), s.seed).unwrap();
        let (end, rounds) = run_from(&s, &mut learner, Progress::default());
        assert!(rounds.len() >= 3, "{} rounds", rounds.len());
        assert_updates_as_due(&s, &Progress::default(), &rounds, &end);
    }
}

// Feedback bin schemes as data (issue 20, item 2).

#[test]
fn equal_top_bins_span_the_fastest_max_vel_x_of_the_library_or_the_box() {
    let top = |method, levels, library: &[ParamSet]| {
        let mut h = Hyper::paper(method, levels);
        h.scale.scheme = BinScheme::EqualTop;
        h.resolve_bins(library, || -> Result<Vec<f32>, TrainError> { panic!("equal-top drives nothing") })
            .unwrap()
            .scale
    };
    let library = ParamSet::library_all();
    // Discrete APPLE: the library's fastest set, θ4 (open_space, max_vel_x 1.91).
    let d = top(Method::Discrete, Levels::Discrete(3), &library);
    assert_eq!((d.scheme, d.min, d.max), (BinScheme::EqualTop, 0.0, 1.91));
    let expected = [0.0, 1.91 / 3.0, 2.0 * 1.91 / 3.0, 1.91];
    assert_eq!(d.edges.len(), 4);
    assert!(d.edges.iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-6), "{:?}", d.edges);
    // θ4's top speed is now the top level; over [0, 2] 1.3 m/s was the middle one.
    assert_eq!((d.level_of(1.3, 3), d.level_of(1.2, 3), d.level_of(1.91, 3)), (2, 1, 2));
    assert_eq!(FeedbackScale::default().level_of(1.3, 3), 1);
    assert!((d.level_value(0, 3) - 1.91 / 6.0).abs() < 1e-6);
    // Continuous APPLE: the box's upper bound, 2 m/s (the same bins as `equal`).
    let c = top(Method::Continuous, Levels::Discrete(5), &library);
    assert_eq!((c.min, c.max), (0.0, 2.0));
    assert_eq!(c.edges, FeedbackScale::default().bin_edges(5));
    // A library of its own: its own top speed.
    let slow: Vec<ParamSet> = ["max_vel_x=0.8", "max_vel_x=0.5"].iter().map(|t| ParamSet::parse(t).unwrap()).collect();
    assert_eq!(top(Method::Discrete, Levels::Discrete(2), &slow).max, 0.8);
    // Continuous feedback is not binned: nothing to resolve.
    assert!(top(Method::Continuous, Levels::Continuous, &library).edges.is_empty());
}

#[test]
fn quantile_bins_are_fitted_once_on_default_and_library_driving_and_saved_in_the_card() {
    let worlds = vec![World::barn(0).unwrap(), World::barn(7).unwrap()];
    let library = ParamSet::library_all();
    assert_eq!(bin_sets(&library).len(), 7, "θ1 is Default: driven once");
    let sample = |seed, threads| {
        bin_sample(&library, &worlds, &SimConfig::default(), &NavConfig::default(), 6, seed, threads).unwrap()
    };
    let values = sample(1, 1);
    assert_eq!(values.len(), 7 * 6);
    assert_eq!(values, sample(1, 2), "a function of the seed, not the thread count");
    assert_ne!(values, sample(2, 2));

    let mut s = spec(Method::Discrete, Levels::Discrete(3), 30, 4);
    s.hyper.scale.scheme = BinScheme::Quantile;
    // Not fitted: training refuses rather than binning by another scheme.
    let mut unfitted = s.hyper.learner(7, 4).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(unfitted.contains("not fitted"), "{unfitted}");
    let h = s.hyper.clone();
    unfitted = h.resolve_bins(&library, || Err("no worlds".to_string().into())).err().unwrap().to_string();
    assert!(unfitted.contains("no worlds"), "{unfitted}");
    s.hyper = h.resolve_bins(&library, || Ok(values.clone())).unwrap();
    let scale = s.hyper.scale.clone();
    let mut counts = [0usize; 3];
    for &v in &values {
        counts[scale.level_of(v, 3)] += 1;
    }
    assert_eq!(counts, [14, 14, 14], "equal shares of the fitted values: {:?}", scale.edges);
    let (learner, progress, rounds) = run(&s);
    let per_level: u64 = rounds.iter().map(|r| r.level_counts.iter().sum::<u64>()).sum();
    assert_eq!(per_level, progress.feedback, "every sample counted in one level");

    // The card keeps the scheme, edges and level values; loading reuses them.
    let dir = std::env::temp_dir().join(format!("appl-bins-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    checkpoint::save(&dir.join("model.json"), &card(&s, progress.clone()), learner.vars()).unwrap();
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("model.json")).unwrap()).unwrap();
    assert_eq!(json["hyper"]["scale"]["scheme"], "quantile");
    assert_eq!(json["hyper"]["scale"]["edges"].as_array().unwrap().len(), 4);
    let loaded = checkpoint::load(&dir).unwrap();
    assert_eq!(loaded.card.hyper.apple().unwrap().scale, scale);
    let x = probe();
    let mut r = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(0);
    assert_eq!(
        learner.policy().unwrap().act(&x, Explore::None, &mut r.clone()).unwrap(),
        loaded.policy.act(&x, Explore::None, &mut r).unwrap()
    );
    // A card whose quantile edges went missing is refused.
    let mut broken = json.clone();
    broken["hyper"]["scale"]["edges"] = serde_json::json!([]);
    broken["hyper"]["scale"]["values"] = serde_json::json!([]);
    std::fs::write(dir.join("model.json"), serde_json::to_vec(&broken).unwrap()).unwrap();
    let e = checkpoint::load(&dir).err().unwrap().to_string();
    assert!(e.contains("quantile") && e.contains("model.json"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_card_from_before_bin_schemes_reads_as_equal_bins_over_0_to_2() {
    let dir = std::env::temp_dir().join(format!("appl-old-card-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut s = spec(Method::Discrete, Levels::Discrete(3), 20, 2);
    s.hyper = s.hyper.resolve_bins(&s.library, || -> Result<Vec<f32>, TrainError> { unreachable!() }).unwrap();
    assert_eq!(s.hyper.scale.edges, vec![0.0, 2.0 / 3.0, 4.0 / 3.0, 2.0], "the equal edges, recorded");
    let (learner, progress, _) = run(&s);
    checkpoint::save(&dir.join("model.json"), &card(&s, progress), learner.vars()).unwrap();
    let mut json: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("model.json")).unwrap()).unwrap();
    json["hyper"]["scale"] = serde_json::json!({"min": 0.0, "max": 2.0});
    std::fs::write(dir.join("model.json"), serde_json::to_vec(&json).unwrap()).unwrap();
    let loaded = checkpoint::load(&dir).unwrap();
    assert_eq!(loaded.card.hyper.apple().unwrap().scale, FeedbackScale::default());
    let x = probe();
    let mut r = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(0);
    assert_eq!(
        learner.policy().unwrap().act(&x, Explore::None, &mut r.clone()).unwrap(),
        loaded.policy.act(&x, Explore::None, &mut r).unwrap()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

// Exact resume (issue 16, item 5): a run stopped at a round boundary and started again from
// what that round handed its observer ends with the same weights, bit for bit.

/// What a checkpoint would keep of a run stopped after the round where `stop` says so.
struct Stopped {
    state: appl_learn::train::RoundState,
    learner: appl_learn::policy::LearnerState,
    samples: Vec<appl_learn::dataset::Sample>,
}

fn run_until(spec: &TrainSpec, start: Option<&Stopped>, stop: impl Fn(&RoundStats) -> bool) -> (Learner, Stopped) {
    use appl_learn::train::{EveryRound, Round};
    let mut learner = spec.hyper.learner(spec.library.len(), spec.seed).unwrap();
    let mut samples: Vec<_> = start.map(|s| s.samples.clone()).unwrap_or_default();
    let mut kept = None;
    let mut replay;
    let begin = match start {
        None => Start::Fresh,
        Some(s) => {
            learner.restore(&s.learner).unwrap();
            replay = s.samples.clone().into_iter().map(Ok);
            Start::Exact { state: s.state.clone(), samples: &mut replay }
        }
    };
    train(
        spec,
        &mut learner,
        begin,
        &mut EveryRound(|r: &Round<'_>| {
            samples.extend_from_slice(r.new_samples);
            kept =
                Some(Stopped { state: r.state.clone(), learner: r.learner_state().unwrap(), samples: samples.clone() });
            if stop(r.stats) { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }
        }),
    )
    .unwrap();
    (learner, kept.expect("at least one round"))
}

#[test]
fn a_run_stopped_at_any_round_and_resumed_ends_with_the_same_weights() {
    for (method, levels) in [(Method::Discrete, Levels::Discrete(3)), (Method::Continuous, Levels::Continuous)] {
        let s = spec(method, levels, 100, 11);
        let (whole, _) = run_until(&s, None, |_| false);
        // Stopped after its second round (episodes are in flight then: they last longer than
        // a round), resumed with the same budget.
        let (_, stopped) = run_until(&s, None, |r| r.progress.rounds == 2);
        assert!(stopped.state.collectors.iter().any(|c| !c.in_flight.is_empty()), "{method}: nothing in flight");
        assert_eq!(stopped.samples.len() as u64, stopped.state.progress.feedback);
        let (resumed, _) = run_until(&s, Some(&stopped), |_| false);
        assert_eq!(weights(&resumed), weights(&whole), "{method}: stopped after round 2 and resumed");
    }
}

#[test]
fn a_continuous_run_to_half_the_budget_continued_to_the_whole_equals_one_run() {
    // Continuous APPLE has no schedule over the budget (discrete APPLE's ε decays over it), so
    // a run to 40 continued to 100 is the run to 100. 40 is a multiple of a round's 20 signals.
    let whole_spec = spec(Method::Continuous, Levels::Continuous, 100, 12);
    let (whole, _) = run_until(&whole_spec, None, |_| false);
    let half_spec = TrainSpec { budget: 40, ..whole_spec.clone() };
    let (half, stopped) = run_until(&half_spec, None, |_| false);
    // The half run made the updates due for its last round's samples; the state holds the
    // learner from before them, as the next round of the whole run starts from it.
    assert!(stopped.state.pending_updates > 0, "{:?}", stopped.state);
    assert_ne!(weights(&half), weights(&Learner::Continuous(Box::new(restored(&whole_spec, &stopped)))));
    let (continued, _) = run_until(&whole_spec, Some(&stopped), |_| false);
    assert_eq!(weights(&continued), weights(&whole));
}

fn restored(spec: &TrainSpec, s: &Stopped) -> appl_learn::apple::continuous::ContinuousApple {
    let mut l = spec.hyper.learner(spec.library.len(), spec.seed).unwrap();
    l.restore(&s.learner).unwrap();
    match l {
        Learner::Continuous(c) => *c,
        Learner::Discrete(_) => unreachable!(),
    }
}

#[test]
fn a_resume_refuses_a_dataset_or_thread_count_that_does_not_match_its_state() {
    let s = spec(Method::Discrete, Levels::Discrete(3), 60, 13);
    let (_, mut stopped) = run_until(&s, None, |r| r.progress.rounds == 1);
    let mut learner = s.hyper.learner(s.library.len(), s.seed).unwrap();
    let mut fewer = stopped.samples[1..].iter().cloned().map(Ok);
    let e = train(
        &s,
        &mut learner,
        Start::Exact { state: stopped.state.clone(), samples: &mut fewer },
        &mut |_: &RoundStats, _: &Learner| ControlFlow::Continue(()),
    )
    .unwrap_err();
    assert!(e.to_string().contains("holds 19 samples, the counters 20"), "{e}");
    let mut broken = std::iter::once(Err("chunk 1: truncated".to_string()));
    let e = train(
        &s,
        &mut learner,
        Start::Exact { state: stopped.state.clone(), samples: &mut broken },
        &mut |_: &RoundStats, _: &Learner| ControlFlow::Continue(()),
    )
    .unwrap_err();
    assert!(e.to_string().contains("chunk 1: truncated"), "{e}");
    stopped.state.collectors.pop();
    let mut all = stopped.samples.clone().into_iter().map(Ok);
    let e = train(
        &s,
        &mut learner,
        Start::Exact { state: stopped.state, samples: &mut all },
        &mut |_: &RoundStats, _: &Learner| ControlFlow::Continue(()),
    )
    .unwrap_err();
    assert!(e.to_string().contains("1 collectors, this run 2 threads"), "{e}");
}
