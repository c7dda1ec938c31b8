//! Does the fast navigation tier drive like the faithful one? The same (world, run, θ) jobs with
//! the same seeds in both tiers, compared set by set against sampling noise.
//!
//! The stack is chaotic — a change in the last bit of a potential can re-sample a noisy run — so
//! the runs of the two tiers are paired samples, not copies. For each parameter set:
//! - success and collision rates: exact McNemar test on the discordant pairs;
//! - mean time with failures at the time limit, and plan switches per run: paired t-test;
//! - a per-world Welch test of the time (p < 0.05) counts the worlds that differ.
//!
//! A set passes when every quantity's test gives p ≥ `p_min` and its difference stays within its
//! bound; the table passes when every set does and, pooled over all sets, the share of (set,
//! world) pairs whose per-world p < 0.05 is at most `world_share` (5 % is chance).

use crate::stats::{StatsError, welch};
use serde::Serialize;
use statrs::distribution::{Binomial, ContinuousCDF, DiscreteCDF, StudentsT};

/// One (world, run) job in both tiers: `[faithful, fast]`.
#[derive(Clone, Debug, PartialEq)]
pub struct PairedRun {
    pub world: String,
    pub success: [bool; 2],
    pub collided: [bool; 2],
    /// Traversal time, with failures counted at the time limit, s.
    pub time_s: [f64; 2],
    pub switches: [f64; 2],
}

/// How close the tiers must be (the bounds, as defaults).
#[derive(Clone, Debug, Serialize)]
pub struct Limits {
    /// Largest success-rate difference, percentage points.
    pub success_points: f64,
    pub collision_points: f64,
    /// Largest relative difference of the mean time.
    pub time_relative: f64,
    /// Largest relative difference of plan switches per run, or `switches_floor` per run where
    /// that is larger (sets that hardly switch would otherwise need identical counts).
    pub switches_relative: f64,
    pub switches_floor: f64,
    /// Each per-set test must give at least this p-value.
    pub p_min: f64,
    /// Significance of the per-world tests, and the largest pooled share of worlds below it.
    pub world_alpha: f64,
    pub world_share: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            success_points: 6.0,
            collision_points: 1.5,
            time_relative: 0.08,
            switches_relative: 0.20,
            switches_floor: 0.2,
            p_min: 0.001,
            world_alpha: 0.05,
            world_share: 0.07,
        }
    }
}

/// One quantity of one set in both tiers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Quantity {
    pub faithful: f64,
    pub fast: f64,
    /// Two-sided p-value of the paired test.
    pub p: f64,
    /// The largest difference allowed.
    pub bound: f64,
    pub within: bool,
}

impl Quantity {
    fn new(faithful: f64, fast: f64, p: f64, bound: f64, p_min: f64) -> Self {
        Quantity { faithful, fast, p, bound, within: p >= p_min && (fast - faithful).abs() <= bound }
    }
}

/// One row of the table.
#[derive(Clone, Debug, Serialize)]
pub struct SetRow {
    pub set: String,
    pub runs: usize,
    /// Rates in percent.
    pub success: Quantity,
    pub collision: Quantity,
    pub timeout_percent: [f64; 2],
    pub time_s: Quantity,
    pub switches: Quantity,
    pub worlds: usize,
    /// Worlds whose per-world Welch test of the time gives p < `world_alpha`.
    pub worlds_differing: usize,
    pub pass: bool,
}

/// The whole comparison.
#[derive(Clone, Debug, Serialize)]
pub struct Table {
    pub limits: Limits,
    pub rows: Vec<SetRow>,
    /// Share of all (set, world) pairs with a per-world p < `world_alpha`.
    pub pooled_world_share: f64,
    pub pass: bool,
}

/// Exact two-sided McNemar test: of the `b + c` discordant pairs, `b` went one way.
pub fn mcnemar_exact(b: u64, c: u64) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    let binomial = Binomial::new(0.5, n).expect("p = 0.5 is a valid probability");
    (2.0 * binomial.cdf(b.min(c))).min(1.0)
}

/// Paired two-sided t-test of mean(b − a) = 0. Identical pairs give p = 1; a constant non-zero
/// difference p = 0.
pub fn paired_t(a: &[f64], b: &[f64]) -> Result<f64, StatsError> {
    if a.len() != b.len() || a.len() < 2 {
        return Err(StatsError::TooFew { a: a.len(), b: b.len() });
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
    if d.iter().any(|v| !v.is_finite()) {
        return Err(StatsError::NonFinite);
    }
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0);
    if var == 0.0 {
        return Ok(if mean == 0.0 { 1.0 } else { 0.0 });
    }
    let t = mean / (var / n).sqrt();
    let dist = StudentsT::new(0.0, 1.0, n - 1.0).expect("n ≥ 2 gives positive degrees of freedom");
    Ok(2.0 * (1.0 - dist.cdf(t.abs())))
}

fn mean(x: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = x.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    s / n.max(1) as f64
}

/// Judges each set's paired runs (at least two per world) against `limits`.
pub fn judge(sets: &[(String, Vec<PairedRun>)], limits: &Limits) -> Result<Table, StatsError> {
    let mut rows = Vec::new();
    let (mut pairs, mut differing) = (0usize, 0usize);
    for (set, runs) in sets {
        let rate = |f: &dyn Fn(&PairedRun) -> bool| 100.0 * mean(runs.iter().map(|r| f(r) as u8 as f64));
        let discordant = |f: &dyn Fn(&PairedRun, usize) -> bool| {
            let b = runs.iter().filter(|r| f(r, 0) && !f(r, 1)).count() as u64;
            let c = runs.iter().filter(|r| !f(r, 0) && f(r, 1)).count() as u64;
            mcnemar_exact(b, c)
        };
        let success = Quantity::new(
            rate(&|r| r.success[0]),
            rate(&|r| r.success[1]),
            discordant(&|r, t| r.success[t]),
            limits.success_points,
            limits.p_min,
        );
        let collision = Quantity::new(
            rate(&|r| r.collided[0]),
            rate(&|r| r.collided[1]),
            discordant(&|r, t| r.collided[t]),
            limits.collision_points,
            limits.p_min,
        );
        let column = |f: &dyn Fn(&PairedRun) -> f64| runs.iter().map(f).collect::<Vec<f64>>();
        let (t0, t1) = (column(&|r| r.time_s[0]), column(&|r| r.time_s[1]));
        let (s0, s1) = (column(&|r| r.switches[0]), column(&|r| r.switches[1]));
        let (mt0, ms0) = (mean(t0.iter().copied()), mean(s0.iter().copied()));
        let time_s =
            Quantity::new(mt0, mean(t1.iter().copied()), paired_t(&t0, &t1)?, limits.time_relative * mt0, limits.p_min);
        let switches = Quantity::new(
            ms0,
            mean(s1.iter().copied()),
            paired_t(&s0, &s1)?,
            (limits.switches_relative * ms0).max(limits.switches_floor),
            limits.p_min,
        );
        let timeout = |t: usize| rate(&|r| !r.success[t] && !r.collided[t]);
        let mut worlds: Vec<&str> = runs.iter().map(|r| r.world.as_str()).collect();
        worlds.sort_unstable();
        worlds.dedup();
        let mut worlds_differing = 0;
        for w in &worlds {
            let times = |t: usize| runs.iter().filter(|r| r.world == *w).map(|r| r.time_s[t]).collect::<Vec<f64>>();
            if welch(&times(0), &times(1))?.p < limits.world_alpha {
                worlds_differing += 1;
            }
        }
        pairs += worlds.len();
        differing += worlds_differing;
        let pass = success.within && collision.within && time_s.within && switches.within;
        rows.push(SetRow {
            set: set.clone(),
            runs: runs.len(),
            success,
            collision,
            timeout_percent: [timeout(0), timeout(1)],
            time_s,
            switches,
            worlds: worlds.len(),
            worlds_differing,
            pass,
        });
    }
    let pooled_world_share = differing as f64 / pairs.max(1) as f64;
    let pass = rows.iter().all(|r| r.pass) && pooled_world_share <= limits.world_share;
    Ok(Table { limits: limits.clone(), rows, pooled_world_share, pass })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mcnemar_is_the_two_sided_binomial_tail() {
        // 8 pairs one way, 1 the other: 2 · (C(9,0) + C(9,1)) / 2⁹ = 20 / 512.
        assert!((mcnemar_exact(8, 1) - 20.0 / 512.0).abs() < 1e-12);
        assert!((mcnemar_exact(1, 8) - 20.0 / 512.0).abs() < 1e-12);
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        assert_eq!(mcnemar_exact(3, 3), 1.0);
    }

    #[test]
    fn paired_t_matches_a_hand_computation() {
        // d = 1, 2, 3, 4: mean 2.5, s = √(5/3), t = 2.5 / (s / 2) = 3.873, df 3.
        // scipy.stats.ttest_1samp([1, 2, 3, 4], 0) gives p = 0.030466.
        let p = paired_t(&[0.0; 4], &[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert!((p - 0.030466).abs() < 1e-5, "{p}");
        assert_eq!(paired_t(&[1.0, 2.0], &[1.0, 2.0]).unwrap(), 1.0);
        assert_eq!(paired_t(&[1.0, 2.0], &[2.0, 3.0]).unwrap(), 0.0);
        assert!(paired_t(&[1.0], &[1.0]).is_err());
    }

    fn run(world: &str, ok: [bool; 2], time: [f64; 2], switches: [f64; 2]) -> PairedRun {
        PairedRun { world: world.into(), success: ok, collided: [false; 2], time_s: time, switches }
    }

    #[test]
    fn identical_tiers_pass_and_a_slower_fast_tier_fails_on_time() {
        let same: Vec<PairedRun> = (0..40)
            .map(|i| {
                run(&format!("w{}", i % 4), [i % 5 != 0; 2], [30.0 + (i % 5) as f64 * 0.5; 2], [(i % 3) as f64; 2])
            })
            .collect();
        let table = judge(&[("theta1".into(), same.clone())], &Limits::default()).unwrap();
        assert!(table.pass && table.rows[0].pass);
        assert_eq!((table.rows[0].worlds, table.rows[0].worlds_differing), (4, 0));
        // 10 % slower in every run: the paired test and the 8 % bound both reject it.
        let slower: Vec<PairedRun> =
            same.iter().map(|r| PairedRun { time_s: [r.time_s[0], r.time_s[0] * 1.1], ..r.clone() }).collect();
        let table = judge(&[("theta1".into(), slower)], &Limits::default()).unwrap();
        let row = &table.rows[0];
        assert!(!row.time_s.within && row.success.within && row.switches.within && !table.pass);
        assert_eq!(row.worlds_differing, 4);
    }

    #[test]
    fn lost_successes_fail_the_success_test() {
        // 12 of 40 successes lost (30 points), none gained.
        let runs: Vec<PairedRun> = (0..40)
            .map(|i| run(&format!("w{}", i % 4), [true, i >= 12], [30.0, if i >= 12 { 30.0 } else { 100.0 }], [1.0; 2]))
            .collect();
        let row = &judge(&[("theta4".into(), runs)], &Limits::default()).unwrap().rows[0];
        assert_eq!((row.success.faithful, row.success.fast), (100.0, 70.0));
        assert!(row.success.p < 0.001 && !row.success.within && !row.pass);
    }
}
