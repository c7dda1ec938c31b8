//! Tests that check the method, not the plumbing: each learner solves a problem whose answer
//! is known. Train in release mode (`cargo test --release`).

use appl_learn::apple::continuous::{ContinuousApple, ContinuousRates};
use appl_learn::apple::discrete::DiscreteApple;
use appl_learn::apple::head::Head;
use appl_learn::dataset::Batch;
use appl_learn::feedback::{FeedbackScale, Levels};
use appl_learn::observation::OBS_DIM;
use appl_nav::params::DIM;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

fn rng(seed: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(seed)
}

/// Random observations in the network's input range [−0.5, 0.5].
fn observations(n: usize, rng: &mut impl Rng) -> Vec<f32> {
    (0..n * OBS_DIM).map(|_| rng.random_range(-0.5..0.5)).collect()
}

/// The synthetic truth: set k's feedback at x depends on two input features.
fn truth(x: &[f32], k: usize) -> f32 {
    let (a, b) = (x[0], x[OBS_DIM - 1]);
    match k {
        0 => 1.0 + a,
        1 => 1.0 - a + 0.5 * b,
        _ => 0.8 + 1.5 * a * b,
    }
}

#[test]
fn feedback_predictor_recovers_a_known_feedback_function() {
    let mut r = rng(1);
    let head = Head::new(Levels::Continuous, FeedbackScale::default()).unwrap();
    let mut f = DiscreteApple::new(3, head, &[128, 128], 1e-3, &mut r).unwrap();
    for _ in 0..1500 {
        let x = observations(64, &mut r);
        let set: Vec<u32> = (0..64).map(|_| r.random_range(0..3)).collect();
        let value = (0..64).map(|i| truth(&x[i * OBS_DIM..(i + 1) * OBS_DIM], set[i] as usize)).collect();
        f.update(&Batch { size: 64, x, set, theta: vec![], value, level: vec![0; 64] }).unwrap();
    }
    let x = observations(200, &mut r);
    let pred = f.live_policy().expected_feedback(&x).unwrap();
    let mut err = 0.0;
    for i in 0..200 {
        for k in 0..3 {
            err += (pred[i * 3 + k] - truth(&x[i * OBS_DIM..(i + 1) * OBS_DIM], k)).powi(2);
        }
    }
    let rmse = (err / 600.0).sqrt();
    // The targets vary with a standard deviation of ≈ 0.3; a useful fit is far below that.
    assert!(rmse < 0.08, "held-out RMSE {rmse}");
}

#[test]
fn discrete_policy_finds_the_best_set_of_a_contextual_bandit() {
    // Context = sign of the goal-direction feature; the best of 4 sets differs per context,
    // and feedback comes as 3 levels of a noisy value, as the oracle's would.
    let mut r = rng(2);
    let scale = FeedbackScale::default();
    let head = Head::new(Levels::Discrete(3), scale.clone()).unwrap();
    let mut f = DiscreteApple::new(4, head, &[128, 128], 1e-3, &mut r).unwrap();
    let mean = |x: &[f32], k: usize| -> f32 {
        let left = x[OBS_DIM - 1] < 0.0;
        match (k, left) {
            (0, true) | (2, false) => 1.7,
            (1, _) => 1.0,
            _ => 0.3,
        }
    };
    for step in 0..1200 {
        let policy = f.live_policy();
        let eps = 0.3 - 0.28 * (step as f32 / 600.0).min(1.0);
        let x = observations(32, &mut r);
        let mut set = Vec::new();
        let mut level = Vec::new();
        for i in 0..32 {
            let xi = &x[i * OBS_DIM..(i + 1) * OBS_DIM];
            let k = policy.act(xi, eps, &mut r).unwrap();
            let e = mean(xi, k) + r.random_range(-0.3..0.3);
            set.push(k as u32);
            level.push(scale.level_of(e, 3) as u32);
        }
        f.update(&Batch { size: 32, x, set, theta: vec![], value: vec![0.0; 32], level }).unwrap();
    }
    let policy = f.live_policy();
    let x = observations(400, &mut r);
    let correct = (0..400)
        .filter(|&i| {
            let xi = &x[i * OBS_DIM..(i + 1) * OBS_DIM];
            let best = if xi[OBS_DIM - 1] < 0.0 { 0 } else { 2 };
            policy.greedy(xi).unwrap() == best
        })
        .count();
    assert!(correct >= 380, "greedy choice right in {correct} of 400 contexts");
}

/// The maximiser a*(x) of the synthetic feedback −|a − a*(x)|².
fn optimum(x: &[f32]) -> [f32; DIM] {
    std::array::from_fn(|j| if j % 2 == 0 { 0.6 * (2.0 * x[OBS_DIM - 1]) } else { -0.4 })
}

#[test]
fn continuous_actor_finds_the_maximiser_of_a_known_feedback_function() {
    let mut r = rng(3);
    let head = Head::new(Levels::Continuous, FeedbackScale::default()).unwrap();
    let rates = ContinuousRates { critic_lr: 1e-3, actor_lr: 1e-3, alpha_lr: 3e-3, initial_alpha: 0.01 };
    let mut apple = ContinuousApple::new(head, &[128, 128], rates, &mut r).unwrap();
    for _ in 0..2500 {
        let x = observations(64, &mut r);
        let theta: Vec<f32> = (0..64 * DIM).map(|_| r.random_range(-1.0..1.0)).collect();
        let value = (0..64)
            .map(|i| {
                let a = optimum(&x[i * OBS_DIM..(i + 1) * OBS_DIM]);
                1.0 - (0..DIM).map(|j| (theta[i * DIM + j] - a[j]).powi(2)).sum::<f32>()
            })
            .collect();
        apple.update(&Batch { size: 64, x, set: vec![0; 64], theta, value, level: vec![0; 64] }, &mut r).unwrap();
    }
    let policy = apple.live_policy();
    let x = observations(50, &mut r);
    let mut err = 0.0;
    for i in 0..50 {
        let xi = &x[i * OBS_DIM..(i + 1) * OBS_DIM];
        let a = policy.act(xi, false, &mut r).unwrap();
        let best = optimum(xi);
        err += (0..DIM).map(|j| (a[j] - best[j]).powi(2)).sum::<f32>() / DIM as f32;
    }
    let rmse = (err / 50.0).sqrt();
    // A random action is ≈ 0.7 away per coordinate.
    assert!(rmse < 0.15, "mean action RMSE to the maximiser {rmse}");
}

#[test]
fn temperature_moves_the_policy_entropy_toward_its_target() {
    // A sharply peaked feedback pulls the actor toward a point (entropy → −∞); α must rise until
    // the entropy settles near the target.
    let mut r = rng(4);
    let head = Head::new(Levels::Continuous, FeedbackScale::default()).unwrap();
    let rates = ContinuousRates { critic_lr: 1e-3, actor_lr: 1e-3, alpha_lr: 1e-2, initial_alpha: 1e-3 };
    let mut apple = ContinuousApple::new(head, &[64, 64], rates, &mut r).unwrap();
    apple.target_entropy = -4.0;
    let mut last = Vec::new();
    for step in 0..3000 {
        let x = observations(64, &mut r);
        let theta: Vec<f32> = (0..64 * DIM).map(|_| r.random_range(-1.0..1.0)).collect();
        let value = (0..64)
            .map(|i| 1.0 - 4.0 * (0..DIM).map(|j| theta[i * DIM + j].powi(2)).sum::<f32>() / DIM as f32)
            .collect();
        let s =
            apple.update(&Batch { size: 64, x, set: vec![0; 64], theta, value, level: vec![0; 64] }, &mut r).unwrap();
        if step >= 2500 {
            last.push(s);
        }
    }
    let entropy = last.iter().map(|s| s.entropy).sum::<f32>() / last.len() as f32;
    let alpha = last.last().unwrap().alpha;
    assert!(alpha > 1e-3, "α rose from 1e-3 to {alpha}");
    assert!((entropy - -4.0).abs() < 1.5, "entropy {entropy} vs target −4");
}

#[test]
fn offline_fit_learns_the_rule_of_a_recorded_sample_log() {
    use appl_learn::dataset::Dataset;
    use appl_learn::observation::{BEAMS, Normalization};
    use appl_learn::record::read_samples;
    use appl_learn::train::{Hyper, fit};
    // Near obstacles (1 m everywhere) set 1 is praised and set 0 scolded; in the open, the reverse.
    let mut text = String::new();
    for i in 0..400u64 {
        let near = i % 2 == 0;
        let set = (i / 2 % 2) as u16;
        let good = (near && set == 1) || (!near && set == 0);
        let line = serde_json::json!({
            "kind": "sample", "episode": i, "time": 1.0, "world": "barn:0",
            "obs": {"ranges_mm": vec![if near { 1000u16 } else { 5000 }; BEAMS], "goal_direction": 0.0},
            "action": {"set": set}, "feedback": if good { 1.8 } else { 0.1 },
        });
        text += &format!("{line}\n");
    }
    let hyper = Hyper::paper(appl_learn::Method::Discrete, Levels::Discrete(2));
    let mut dataset = Dataset::new(BEAMS, 400);
    let summary = read_samples(&text, Some(2), |e| hyper.scale.level_of(e, 2) as u16, &mut dataset).unwrap();
    assert_eq!(summary.samples, 400);
    let mut learner = hyper.learner(2, 0).unwrap();
    fit(&hyper, &mut learner, &dataset, 300, 0).unwrap();
    let policy = learner.policy().unwrap();
    let norm = Normalization::default();
    let features = |mm: u16| {
        norm.features(&appl_learn::observation::CompactObservation { ranges_mm: vec![mm; BEAMS], goal_direction: 0.0 })
    };
    let mut r = rng(5);
    let act = |x: &[f32], r: &mut Xoshiro256PlusPlus| policy.act(x, appl_learn::Explore::None, r).unwrap();
    assert_eq!(act(&features(1000), &mut r), appl_learn::dataset::Action::Set(1));
    assert_eq!(act(&features(5000), &mut r), appl_learn::dataset::Action::Set(0));
}
