//! Where a discrete APPLE update's time goes on candle's autodiff path (forward, backward,
//! Adam), one thread; `update_speed` times the hand-written update against it.
//! `RAYON_NUM_THREADS=1 cargo run --release -p appl-learn --example nn_speed`
use appl_learn::apple::discrete::DiscreteApple;
use appl_learn::apple::head::Head;
use appl_learn::dataset::Batch;
use appl_learn::feedback::{FeedbackScale, Levels};
use appl_learn::observation::OBS_DIM;
use rand::{Rng, SeedableRng};
use std::time::Instant;

fn main() {
    adam_alone();
    let b = std::env::args().nth(1).map_or(128, |s| s.parse().unwrap());
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(0);
    let head = Head::new(Levels::Discrete(3), FeedbackScale::default()).unwrap();
    let mut f = DiscreteApple::new(7, head, &[128, 128], 1e-3, &mut rng).unwrap();
    let batch = Batch {
        size: b,
        x: (0..b * OBS_DIM).map(|_| rng.random_range(-0.5..0.5)).collect(),
        set: (0..b).map(|_| rng.random_range(0..7)).collect(),
        theta: vec![],
        value: vec![0.0; b],
        level: (0..b).map(|_| rng.random_range(0..3)).collect(),
    };
    for _ in 0..20 {
        f.update_autodiff(&batch).unwrap();
    }
    let n = 500;
    let t = Instant::now();
    for _ in 0..n {
        f.update_autodiff(&batch).unwrap();
    }
    let full = t.elapsed().as_secs_f64() / n as f64;
    let t = Instant::now();
    for _ in 0..n {
        f.loss(&batch).unwrap();
    }
    let fwd = t.elapsed().as_secs_f64() / n as f64;
    let t = Instant::now();
    for _ in 0..n {
        let l = f.loss(&batch).unwrap();
        let _ = l.backward().unwrap();
    }
    let fb = t.elapsed().as_secs_f64() / n as f64;
    println!(
        "batch {b}: update {:.0} µs ({:.0}/s) = forward+loss {:.0} µs, backward {:.0} µs, Adam {:.0} µs",
        full * 1e6,
        1.0 / full,
        fwd * 1e6,
        (fb - fwd) * 1e6,
        (full - fb) * 1e6
    );
}

fn adam_alone() {
    use candle_core::{Device, Tensor, Var};
    use candle_nn::Optimizer;
    let w = Var::from_tensor(&Tensor::randn(0f32, 1.0, (128, 721), &Device::Cpu).unwrap()).unwrap();
    let loss = w.as_tensor().sqr().unwrap().sum_all().unwrap();
    let grads = loss.backward().unwrap();
    let p = candle_nn::ParamsAdamW { weight_decay: 0.0, ..Default::default() };
    let mut ours = appl_learn::nn::optim::Adam::new(vec![w.clone()], p.clone()).unwrap();
    let mut theirs = candle_nn::AdamW::new(vec![w.clone()], p).unwrap();
    let t = Instant::now();
    for _ in 0..200 {
        ours.step(&grads).unwrap();
    }
    let a = t.elapsed().as_secs_f64() / 200.0;
    let t = Instant::now();
    for _ in 0..200 {
        theirs.step(&grads).unwrap();
    }
    let b = t.elapsed().as_secs_f64() / 200.0;
    println!("Adam step on 128×721: fused {:.0} µs, candle AdamW {:.0} µs", a * 1e6, b * 1e6);
}
