//! Steps per second of the three learner updates — discrete APPLE, continuous APPLE (critic +
//! actor + α) and APPLR's TD3 — on random batches of 128, one thread: the hand-written update
//! next to the candle-autodiff reference it is tested against, with each update's FLOP count.
//! Passes alternate between the two so that load from other processes hits both alike; the best
//! pass and the spread are printed.
//!
//! `RAYON_NUM_THREADS=1 cargo run --release -p appl-learn --example update_speed -- [seconds] [repeats] [disc,cont,td3] [fast-only]`
use appl_learn::baselines::applr::td3::{Td3, Td3Batch, Td3Config};
use appl_learn::dataset::Batch;
use appl_learn::feedback::Levels;
use appl_learn::observation::OBS_DIM;
use appl_learn::policy::{Learner, Method};
use appl_learn::train::Hyper;
use rand::{Rng, SeedableRng};
use std::time::Instant;

const BATCH: usize = 128;

fn apple_batches(rng: &mut impl Rng) -> Vec<Batch> {
    (0..32)
        .map(|_| Batch {
            size: BATCH,
            x: (0..BATCH * OBS_DIM).map(|_| rng.random_range(-0.5..0.5)).collect(),
            set: (0..BATCH).map(|_| rng.random_range(0..7)).collect(),
            theta: (0..BATCH * 8).map(|_| rng.random_range(-1.0..1.0)).collect(),
            value: (0..BATCH).map(|_| rng.random_range(0.0..2.0)).collect(),
            level: (0..BATCH).map(|_| rng.random_range(0..3)).collect(),
        })
        .collect()
}

fn td3_batches(rng: &mut impl Rng) -> Vec<Td3Batch> {
    (0..16)
        .map(|_| Td3Batch {
            size: BATCH,
            obs: (0..BATCH * OBS_DIM).map(|_| rng.random_range(-0.5..0.5)).collect(),
            action: (0..BATCH * 8).map(|_| rng.random_range(-1.0..1.0)).collect(),
            ret: (0..BATCH).map(|_| rng.random_range(-1.0..1.0)).collect(),
            next_obs: (0..BATCH * OBS_DIM).map(|_| rng.random_range(-0.5..0.5)).collect(),
            discount: vec![0.95f32.powi(4); BATCH],
        })
        .collect()
}

/// Seconds this thread has run on a CPU (Linux's schedstat), to tell an update's own cost from
/// the time other processes took the core; None elsewhere.
fn thread_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    Some(s.split_whitespace().next()?.parse::<f64>().ok()? / 1e9)
}

/// Steps per wall second and per CPU second of `step(i)` over `seconds`, after a warm-up.
fn rate(seconds: f64, step: &mut dyn FnMut(usize)) -> (f64, f64) {
    for i in 0..4 {
        step(i);
    }
    let (t0, c0) = (Instant::now(), thread_cpu_seconds());
    let mut n = 4;
    while t0.elapsed().as_secs_f64() < seconds {
        step(n);
        n += 1;
    }
    let wall = t0.elapsed().as_secs_f64();
    let cpu = match (c0, thread_cpu_seconds()) {
        (Some(a), Some(b)) => b - a,
        _ => wall,
    };
    ((n - 4) as f64 / wall, (n - 4) as f64 / cpu)
}

fn summary(passes: &[(f64, f64)]) -> String {
    let best = passes.iter().map(|p| p.0).fold(0.0, f64::max);
    let worst = passes.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let cpu = passes.iter().map(|p| p.1).fold(0.0, f64::max);
    format!("{best:7.1}/s (passes {worst:.1}–{best:.1}; {cpu:.1} per CPU-second)")
}

struct Options {
    seconds: f64,
    repeats: usize,
    /// Which updates to time (disc, cont, td3).
    only: Vec<String>,
    /// Skip the autodiff reference (for profiling the hand-written updates alone).
    fast_only: bool,
}

fn compare(name: &str, flops: f64, o: &Options, fast: &mut dyn FnMut(usize), reference: &mut dyn FnMut(usize)) {
    if !o.only.iter().any(|n| n == name) {
        return;
    }
    let (mut f, mut r) = (Vec::new(), Vec::new());
    for _ in 0..o.repeats {
        if !o.fast_only {
            r.push(rate(o.seconds, reference));
        }
        f.push(rate(o.seconds, fast));
    }
    let best = f.iter().map(|p| p.0).fold(0.0, f64::max);
    let cpu = f.iter().map(|p| p.1).fold(0.0, f64::max);
    println!(
        "{name:5} {:6.1} MFLOP/step   hand-written {}  {:5.1} GFLOP/s ({:.1} per CPU-second)",
        flops / 1e6,
        summary(&f),
        best * flops / 1e9,
        cpu * flops / 1e9,
    );
    if !r.is_empty() {
        println!("{:24}autodiff reference {}", "", summary(&r));
    }
}

/// One matrix product of an update: (m, n, k) and which pass it belongs to.
#[derive(Clone, Copy)]
enum Product {
    /// z = a·Wᵀ: rows × outputs × inputs.
    Forward { rows: usize, inputs: usize, outputs: usize },
    /// ∂W = δᵀ·a.
    WeightGrad { rows: usize, inputs: usize, outputs: usize },
    /// ∂a = δ·W[:, ..columns].
    InputGrad { rows: usize, columns: usize, inputs: usize, outputs: usize },
}

/// The products of the hand-written update (as `dense.rs` calls them) of MLPs of `sizes`.
fn pass(sizes: &[usize], rows: usize, forward: bool, weights: bool, input_columns: usize) -> Vec<Product> {
    let mut out = Vec::new();
    for (i, w) in sizes.windows(2).enumerate() {
        let (inputs, outputs) = (w[0], w[1]);
        if forward {
            out.push(Product::Forward { rows, inputs, outputs });
        }
        if weights {
            out.push(Product::WeightGrad { rows, inputs, outputs });
        }
        let columns = if i == 0 { input_columns } else { inputs };
        if columns > 0 {
            out.push(Product::InputGrad { rows, columns, inputs, outputs });
        }
    }
    out
}

/// Updates per second if they were nothing but their matrix products: the same gemm calls
/// (shapes, strides, kernel) on preallocated buffers, back to back.
fn products_alone(products: &[Product], per_update: f64, o: &Options) -> (f64, f64) {
    let big = 1 << 20;
    let (a, b) = (vec![0.25f32; big], vec![0.5f32; big]);
    let mut dst = vec![0f32; big];
    let mut run = |p: Product| {
        // (m, n, k, dst strides, lhs strides, rhs strides), row-major (row stride, column stride).
        let (m, n, k, ds, ls, rs) = match p {
            // dense.rs writes z column-major (faster in gemm), then transposes.
            Product::Forward { rows, inputs, outputs } => (rows, outputs, inputs, (1, rows), (inputs, 1), (1, inputs)),
            Product::WeightGrad { rows, inputs, outputs } => {
                (outputs, inputs, rows, (inputs, 1), (1, outputs), (inputs, 1))
            }
            Product::InputGrad { rows, columns, inputs, outputs } => {
                (rows, columns, outputs, (columns, 1), (outputs, 1), (inputs, 1))
            }
        };
        // SAFETY: every operand is 2²⁰ floats, more than any product here reads or writes.
        unsafe {
            gemm::gemm(
                m,
                n,
                k,
                dst.as_mut_ptr(),
                ds.1 as isize,
                ds.0 as isize,
                false,
                a.as_ptr(),
                ls.1 as isize,
                ls.0 as isize,
                b.as_ptr(),
                rs.1 as isize,
                rs.0 as isize,
                0.0f32,
                1.0f32,
                false,
                false,
                false,
                gemm::Parallelism::None,
            )
        }
    };
    let (mut best, mut best_cpu) = (0.0f64, 0.0f64);
    for _ in 0..o.repeats {
        let mut n = 0usize;
        let r = rate(o.seconds, &mut |_| {
            n += 1;
            for &p in products {
                run(p);
            }
        });
        best = best.max(r.0);
        best_cpu = best_cpu.max(r.1);
    }
    // `products` may hold several updates' worth (TD3's cycle).
    (best * per_update, best_cpu * per_update)
}

fn print_products_alone(name: &str, products: &[Product], per_update: f64, o: &Options) {
    if o.only.iter().any(|n| n == name) {
        let (wall, cpu) = products_alone(products, per_update, o);
        println!("{:24}its matrix products alone {wall:7.1}/s ({cpu:.1} per CPU-second)", "");
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let o = Options {
        seconds: args.next().map_or(2.0, |s| s.parse().expect("seconds")),
        repeats: args.next().map_or(3, |s| s.parse().expect("repeats")),
        only: args.next().unwrap_or("disc,cont,td3".into()).split(',').map(String::from).collect(),
        fast_only: args.next().is_some_and(|a| a == "fast-only"),
    };
    let mut data_rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(0);
    let data = apple_batches(&mut data_rng);
    let levels = Levels::Discrete(3);
    let learner = |method| Hyper::paper(method, levels).learner(7, 0).expect("learner");

    let (Learner::Discrete(mut fast), Learner::Discrete(mut reference)) =
        (learner(Method::Discrete), learner(Method::Discrete))
    else {
        unreachable!()
    };
    let flops = fast.flops_per_update(BATCH);
    compare(
        "disc",
        flops,
        &o,
        &mut |i| {
            let _ = fast.update(&data[i % data.len()]).unwrap();
        },
        &mut |i| {
            let _ = reference.update_autodiff(&data[i % data.len()]).unwrap();
        },
    );

    print_products_alone("disc", &[pass(&[721, 128, 128, 21], BATCH, true, true, 0)].concat(), 1.0, &o);

    let (Learner::Continuous(mut fast), Learner::Continuous(mut reference)) =
        (learner(Method::Continuous), learner(Method::Continuous))
    else {
        unreachable!()
    };
    let flops = fast.flops_per_update(BATCH);
    let (mut rng_a, mut rng_b) = (data_rng.clone(), data_rng.clone());
    compare(
        "cont",
        flops,
        &o,
        &mut |i| {
            let _ = fast.update(&data[i % data.len()], &mut rng_a).unwrap();
        },
        &mut |i| {
            let _ = reference.update_autodiff(&data[i % data.len()], &mut rng_b).unwrap();
        },
    );

    let (critic, actor) = ([729, 128, 128, 3], [721, 128, 128, 16]);
    let cont = [
        pass(&critic, BATCH, true, true, 0),
        pass(&actor, BATCH, true, true, 0),
        pass(&critic, BATCH, true, false, 0),
        pass(&critic, BATCH, false, false, 8),
    ]
    .concat();
    print_products_alone("cont", &cont, 1.0, &o);

    let td3_data = td3_batches(&mut data_rng);
    let new_td3 =
        || Td3::new(Td3Config::default(), OBS_DIM, 8, &mut rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1));
    let (mut fast, mut reference) = (new_td3().unwrap(), new_td3().unwrap());
    let flops = fast.flops_per_update(BATCH);
    compare(
        "td3",
        flops,
        &o,
        &mut |i| {
            let _ = fast.update(&td3_data[i % td3_data.len()], &mut rng_a).unwrap();
        },
        &mut |i| {
            let _ = reference.update_autodiff(&td3_data[i % td3_data.len()], &mut rng_b).unwrap();
        },
    );
    let (critic, actor) = ([729, 512, 512, 1], [721, 512, 512, 8]);
    // A cycle of policy_delay = 2 updates: two critic steps, one actor step.
    let critic_step = [
        pass(&actor, BATCH, true, false, 0),
        pass(&critic, BATCH, true, false, 0),
        pass(&critic, BATCH, true, false, 0),
        pass(&critic, BATCH, true, true, 0),
        pass(&critic, BATCH, true, true, 0),
    ]
    .concat();
    let actor_step = [
        pass(&actor, BATCH, true, true, 0),
        pass(&critic, BATCH, true, false, 0),
        pass(&critic, BATCH, false, false, 8),
    ]
    .concat();
    print_products_alone("td3", &[critic_step.clone(), critic_step, actor_step].concat(), 2.0, &o);
}
