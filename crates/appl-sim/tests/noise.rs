//! The simulator's noise, measured against what it documents (`env.rs`, `laser.rs`, README
//! "What is simulated"): laser returns carry zero-mean Gaussian noise with σ = 0.001 m; the
//! executed velocities carry a relative slip, independent Ornstein–Uhlenbeck processes with
//! stationary σ 2 % (linear) and 3 % (angular) and a 0.5 s correlation time, started in their
//! stationary distribution; wheel odometry does not see the slip.
//!
//! Every bound is five standard errors of its estimator under the documented model (a false
//! alarm about once in 1.7 million per check; the seeds are fixed, so a run passes or fails for
//! good), and each comment says where the standard error comes from. Changing a documented
//! constant in the product (σ 0.001 → 0.0015, 2 % → 3 %, 0.5 s → 0.7 s) fails the matching test
//! by a wide margin.

use appl_sim::{LaserConfig, Physics, Sim, SimConfig, Twist};
use appl_world::geometry::wrap_angle;
use appl_world::{Grid, Pose2, World};
use std::sync::OnceLock;

/// The documented values under test.
const LASER_SIGMA_M: f64 = 0.001;
const SLIP_LINEAR_SIGMA: f64 = 0.02;
const SLIP_ANGULAR_SIGMA: f64 = 0.03;
const SLIP_CORRELATION_S: f64 = 0.5;

/// Standard errors allowed before a test fails.
const Z: f64 = 5.0;

/// Chi-square quantile bounds of `Σ zᵢ²` over `n` independent standard normals, at ±`z`
/// standard normal deviates, by Wilson–Hilferty (accurate to well under 0.1 % for n ≥ 100).
fn chi_square_bounds(n: f64, z: f64) -> (f64, f64) {
    let h = 2.0 / (9.0 * n);
    let quantile = |z: f64| n * (1.0 - h + z * h.sqrt()).powi(3);
    (quantile(-z), quantile(z))
}

/// The first hit of a ray with any BARN cylinder, by the quadratic formula over every cylinder:
/// no spatial index, no beam fan.
fn exact_range(world: &World, origin: [f64; 2], angle: f64, min: f64, max: f64) -> Option<f64> {
    let (dx, dy) = (angle.cos(), angle.sin());
    let mut nearest: Option<f64> = None;
    for c in &world.obstacles {
        let (fx, fy) = (origin[0] - c.x, origin[1] - c.y);
        let b = fx * dx + fy * dy;
        let disc = b * b - (fx * fx + fy * fy - c.r * c.r);
        if disc < 0.0 {
            continue;
        }
        let t = -b - disc.sqrt();
        if (min..=max).contains(&t) && nearest.is_none_or(|n| t < n) {
            nearest = Some(t);
        }
    }
    nearest
}

#[test]
fn laser_noise_is_zero_mean_gaussian_with_the_documented_sigma() {
    // The start scan of `reset` in 8 BARN worlds, 25 seeds each: ~136 000 returns, each compared
    // with the exact range from the same laser pose (the ranges' f32 rounding, < 1e-6 m, is
    // negligible against σ).
    let mut sim = Sim::new(SimConfig::default()).unwrap();
    let laser = sim.config().laser.clone();
    let mut residuals = Vec::new();
    for w in 0..8u64 {
        let world = World::barn(w as usize).unwrap();
        let pose = sim.reset(&world, 25 * w).scan.laser_pose;
        let exact: Vec<Option<f64>> = (0..laser.beams)
            .map(|i| {
                let angle = pose.yaw + laser.beam_angle(i);
                exact_range(&world, [pose.x, pose.y], angle, laser.range_min, laser.range_max)
            })
            .collect();
        // The noise stream depends on the seed alone, not the world: every scan gets a seed of its own.
        for seed in 25 * w..25 * (w + 1) {
            let scan = sim.reset(&world, seed).scan;
            assert_eq!(scan.laser_pose, pose, "the start scan is taken from the same pose every time");
            for (i, (&noisy, exact)) in scan.ranges.iter().zip(&exact).enumerate() {
                match exact {
                    Some(r) => residuals.push(noisy as f64 - r),
                    None => assert!(
                        noisy.is_infinite(),
                        "{} seed {seed} beam {i}: {noisy} where nothing is hit",
                        world.name
                    ),
                }
            }
        }
    }
    let n = residuals.len() as f64;
    assert!(n > 100_000.0, "only {n} returns");
    let mean = residuals.iter().sum::<f64>() / n;
    // Independent draws: the mean's standard error is σ/√n.
    assert!(mean.abs() < Z * LASER_SIGMA_M / n.sqrt(), "mean residual {mean:.3e} m: the noise is biased");
    // With the mean known to be 0, Σr²/σ² is chi-square with n degrees of freedom.
    let sum_sq = residuals.iter().map(|r| r * r).sum::<f64>();
    let (lo, hi) = chi_square_bounds(n, Z);
    let sigma = (sum_sq / n).sqrt();
    println!(
        "laser: {n} returns, mean {mean:.2e} m, σ {sigma:.6} m (allowed {:.6}–{:.6})",
        LASER_SIGMA_M * (lo / n).sqrt(),
        LASER_SIGMA_M * (hi / n).sqrt()
    );
    assert!(
        (lo..=hi).contains(&(sum_sq / (LASER_SIGMA_M * LASER_SIGMA_M))),
        "laser σ {sigma:.6} m over {n} returns; documented {LASER_SIGMA_M} m, allowed {:.6}–{:.6} m",
        LASER_SIGMA_M * (lo / n).sqrt(),
        LASER_SIGMA_M * (hi / n).sqrt()
    );
    // Gaussian, not just the right σ: the shares within 1σ and 2σ are binomial proportions with
    // standard error √(p(1 − p)/n) (a uniform law with this σ would put 57.7 % within 1σ).
    for (k, p) in [(1.0, 0.682_689_492), (2.0, 0.954_499_736)] {
        let share = residuals.iter().filter(|r| r.abs() < k * LASER_SIGMA_M).count() as f64 / n;
        let se = (p * (1.0 - p) / n).sqrt();
        assert!((share - p).abs() < Z * se, "{:.4} of the returns within {k}σ, a Gaussian has {p:.4}", share);
    }
}

/// An obstacle-free field: only the 96 cylinders of BARN's containment corridor, which leave
/// more than a metre around the start pose.
fn open_world() -> World {
    World::new("open", Grid::new(30, 30), vec![(15, 0)]).unwrap()
}

/// One episode per seed of a constant command driven on a 0.5 m circle, observed every 5 ms
/// physics step.
struct SlipRecord {
    /// Executed over tracked velocity, minus one, per step: the slip processes themselves.
    linear: Vec<Vec<f64>>,
    angular: Vec<Vec<f64>>,
    /// Steps at which odometry reported something other than the command, once the controller
    /// had reached it.
    odometry_off_command: usize,
    steps_at_command: usize,
}

const COMMAND: Twist = Twist::new(0.5, 1.0);
const EPISODES: u64 = 400;
/// 5 s each: ten correlation times.
const STEPS: usize = 1000;

fn slip_record() -> &'static SlipRecord {
    static RECORD: OnceLock<SlipRecord> = OnceLock::new();
    RECORD.get_or_init(|| {
        // One physics step per `step()`, so consecutive observed poses give each step's executed
        // velocity exactly; one beam, as the scan plays no part here. The unicycle drive applies
        // the slip to the command directly (the skid-steer body also lags it by traction, which
        // tests/physics.rs covers).
        let defaults = SimConfig::with_physics(Physics::Ideal);
        let cfg = SimConfig {
            control_period: defaults.physics_dt,
            laser: LaserConfig { beams: 1, ..LaserConfig::default() },
            ..defaults
        };
        let dt = cfg.physics_dt;
        let world = open_world();
        let mut sim = Sim::new(cfg).unwrap();
        let mut record =
            SlipRecord { linear: Vec::new(), angular: Vec::new(), odometry_off_command: 0, steps_at_command: 0 };
        for seed in 0..EPISODES {
            let mut pose: Pose2 = sim.reset(&world, seed).pose;
            let (mut linear, mut angular) = (Vec::with_capacity(STEPS), Vec::with_capacity(STEPS));
            for k in 0..STEPS {
                let step = sim.step(COMMAND);
                assert!(!step.status.is_done(), "seed {seed} step {k}: the open-field drive ended ({:?})", step.status);
                let (next, odometry) = (step.observation.pose, step.observation.velocity);
                // The motion is an exact arc: the yaw change gives w, the chord 2·(v/w)·sin(Δθ/2) gives v.
                let turn = wrap_angle(next.yaw - pose.yaw);
                let chord = (next.x - pose.x).hypot(next.y - pose.y);
                let executed = Twist::new(chord * (turn / 2.0) / (turn / 2.0).sin() / dt, turn / dt);
                linear.push(executed.v / odometry.v - 1.0);
                angular.push(executed.w / odometry.w - 1.0);
                // The controller reaches 0.5 m/s and 1 rad/s within 8 steps (20 m/s², 25 rad/s²).
                if k >= 8 {
                    record.steps_at_command += 1;
                    record.odometry_off_command += (odometry != COMMAND) as usize;
                }
                pose = next;
            }
            record.linear.push(linear);
            record.angular.push(angular);
        }
        record
    })
}

/// `a = exp(−dt/τ)`: the documented process's correlation from one physics step to the next.
fn documented_step_correlation() -> f64 {
    (-SimConfig::default().physics_dt / SLIP_CORRELATION_S).exp()
}

fn count(episodes: &[Vec<f64>]) -> f64 {
    episodes.iter().map(Vec::len).sum::<usize>() as f64
}

/// `Σ x_t·x_{t+lag}` over the pairs within each episode, and how many pairs there are.
fn lagged_products(episodes: &[Vec<f64>], lag: usize) -> (f64, f64) {
    let sum = episodes.iter().flat_map(|e| e.iter().zip(&e[lag..]).map(|(a, b)| a * b)).sum();
    let pairs = episodes.iter().map(|e| e.len().saturating_sub(lag)).sum::<usize>() as f64;
    (sum, pairs)
}

#[test]
fn slip_has_the_documented_spread_and_no_bias() {
    let record = slip_record();
    let a = documented_step_correlation();
    for (name, episodes, sigma) in
        [("linear", &record.linear, SLIP_LINEAR_SIGMA), ("angular", &record.angular, SLIP_ANGULAR_SIGMA)]
    {
        let n = count(episodes);
        let mean = episodes.iter().flatten().sum::<f64>() / n;
        // The mean of n samples of an AR(1) with step correlation a has variance
        // (σ²/n)·(1 + a)/(1 − a) (episodes are independent and each starts stationary).
        let mean_se = sigma * ((1.0 + a) / (1.0 - a) / n).sqrt();
        assert!(mean.abs() < Z * mean_se, "{name} slip mean {mean:.2e}, allowed ±{:.2e}", Z * mean_se);
        // Σx²/n about the known zero mean: for a Gaussian AR(1) its relative variance is
        // (2/n)·(1 + a²)/(1 − a²), i.e. chi-square with n·(1 − a²)/(1 + a²) effective
        // degrees of freedom (4000 here).
        let spread = (episodes.iter().flatten().map(|x| x * x).sum::<f64>() / n).sqrt();
        let dof = n * (1.0 - a * a) / (1.0 + a * a);
        let (lo, hi) = chi_square_bounds(dof, Z);
        let (lo, hi) = (sigma * (lo / dof).sqrt(), sigma * (hi / dof).sqrt());
        println!("{name} slip: mean {mean:.2e} (±{:.2e}), σ {spread:.5} (allowed {lo:.5}–{hi:.5})", Z * mean_se);
        assert!(
            (lo..=hi).contains(&spread),
            "{name} slip σ {spread:.5} over {n} steps; documented {sigma}, allowed {lo:.5}–{hi:.5}"
        );
    }
}

#[test]
fn slip_decorrelates_with_the_documented_correlation_time() {
    let record = slip_record();
    let dt = SimConfig::default().physics_dt;
    let a = documented_step_correlation();
    for (name, episodes) in [("linear", &record.linear), ("angular", &record.angular)] {
        let n = count(episodes);
        let energy = episodes.iter().flatten().map(|x| x * x).sum::<f64>() / n;
        let autocorrelation = |lag: usize| {
            let (sum, pairs) = lagged_products(episodes, lag);
            (sum / pairs / energy, pairs)
        };
        // τ from the lag-1 autocorrelation, the AR(1) coefficient's least-squares estimate:
        // its standard error is √((1 − a²)/n); the bounds on it map to bounds on τ = −dt/ln a.
        let (step, pairs) = autocorrelation(1);
        let tau = -dt / step.ln();
        let se = ((1.0 - a * a) / pairs).sqrt();
        let (tau_lo, tau_hi) = (-dt / (a - Z * se).ln(), -dt / (a + Z * se).ln());
        println!("{name} slip: τ {tau:.4} s (allowed {tau_lo:.4}–{tau_hi:.4})");
        assert!(
            (tau_lo..=tau_hi).contains(&tau),
            "{name} slip correlation time {tau:.4} s (lag-1 autocorrelation {step:.6}); documented {SLIP_CORRELATION_S} s, allowed {tau_lo:.4}–{tau_hi:.4} s"
        );
        // The decay is exponential out to the correlation time: at lag τ the autocorrelation is
        // 1/e, within Bartlett's standard error for an AR(1),
        // √((1/n)·[(1 + a²)(1 − a^2k)/(1 − a²) − 2k·a^2k]).
        let k = (SLIP_CORRELATION_S / dt).round() as usize;
        let (at_tau, pairs) = autocorrelation(k);
        let a2k = a.powi(2 * k as i32);
        let se = (((1.0 + a * a) * (1.0 - a2k) / (1.0 - a * a) - 2.0 * k as f64 * a2k) / pairs).sqrt();
        let expected = a.powi(k as i32);
        println!(
            "{name} slip: autocorrelation at {SLIP_CORRELATION_S} s {at_tau:.4} (allowed {expected:.4} ± {:.4})",
            Z * se
        );
        assert!(
            (at_tau - expected).abs() < Z * se,
            "{name} slip autocorrelation {at_tau:.4} at {SLIP_CORRELATION_S} s, documented e⁻¹ = {expected:.4} ± {:.4}",
            Z * se
        );
    }
    // Independent processes: the lag-0 cross-correlation of two independent AR(1) series with
    // coefficient a has standard error √((1/n)·(1 + a²)/(1 − a²)).
    let n = count(&record.linear);
    let cross = record.linear.iter().flatten().zip(record.angular.iter().flatten()).map(|(v, w)| v * w).sum::<f64>()
        / n
        / (SLIP_LINEAR_SIGMA * SLIP_ANGULAR_SIGMA);
    let se = ((1.0 + a * a) / (1.0 - a * a) / n).sqrt();
    println!("linear–angular slip correlation {cross:.4} (allowed ±{:.4})", Z * se);
    assert!(cross.abs() < Z * se, "linear and angular slip correlate: {cross:.4}, allowed ±{:.4}", Z * se);
}

#[test]
fn slip_starts_in_its_stationary_distribution() {
    // The first step's slip in each episode is `a·s₀ + √(1 − a²)·σ·z`: stationary (variance σ²)
    // only if s₀ was drawn from the stationary law; started at 0 it would be 2 % of σ². Over
    // independent episodes Σx²/σ² is chi-square with one degree of freedom per episode.
    let record = slip_record();
    for (name, episodes, sigma) in
        [("linear", &record.linear, SLIP_LINEAR_SIGMA), ("angular", &record.angular, SLIP_ANGULAR_SIGMA)]
    {
        let n = episodes.len() as f64;
        let sum_sq = episodes.iter().map(|e| e[0] * e[0]).sum::<f64>();
        let (lo, hi) = chi_square_bounds(n, Z);
        println!(
            "{name} slip at the first step: σ {:.5} over {n} episodes (allowed {:.5}–{:.5})",
            (sum_sq / n).sqrt(),
            sigma * (lo / n).sqrt(),
            sigma * (hi / n).sqrt()
        );
        assert!(
            (lo..=hi).contains(&(sum_sq / (sigma * sigma))),
            "{name} slip σ at the first step {:.5} over {n} episodes; documented {sigma}, allowed {:.5}–{:.5}",
            (sum_sq / n).sqrt(),
            sigma * (lo / n).sqrt(),
            sigma * (hi / n).sqrt()
        );
    }
}

#[test]
fn odometry_reports_the_tracked_velocity_not_the_slip() {
    // While the executed velocity slips by σ ≈ 2–3 % (measured above from the true poses), the
    // observation's velocity is the command, exactly, at every step once the controller has
    // reached it.
    let record = slip_record();
    assert!(record.steps_at_command > 300_000, "{} steps at the command", record.steps_at_command);
    assert_eq!(
        record.odometry_off_command, 0,
        "odometry differed from the tracked command on {} of {} steps",
        record.odometry_off_command, record.steps_at_command
    );
    let spread = |e: &[Vec<f64>]| (e.iter().flatten().map(|x| x * x).sum::<f64>() / count(e)).sqrt();
    assert!(spread(&record.linear) > 0.5 * SLIP_LINEAR_SIGMA && spread(&record.angular) > 0.5 * SLIP_ANGULAR_SIGMA);
}
