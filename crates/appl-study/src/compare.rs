//! Method against baseline, world by world, as in the paper's Fig. 3: for each world both ran,
//! a Welch t-test on traversal time with every failed run counted at the time limit; then the
//! share of worlds where the method is significantly better or worse.

use crate::stats::{StatsError, Verdict, verdict, welch};
use serde::Serialize;
use std::collections::BTreeMap;

/// One run as the study needs it.
#[derive(Clone, Debug, PartialEq)]
pub struct RunTime {
    pub world: String,
    pub success: bool,
    /// Traversal time, s (ignored for failures, which count as the time limit).
    pub time_s: f64,
}

/// One world's comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WorldComparison {
    pub world: String,
    pub runs_a: usize,
    pub runs_b: usize,
    pub success_a: f64,
    pub success_b: f64,
    /// Mean time with failures at the limit, s.
    pub mean_time_a: f64,
    pub mean_time_b: f64,
    pub t: f64,
    pub df: f64,
    pub p: f64,
    pub verdict: Verdict,
}

/// All worlds' comparisons and the shares.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    pub alpha: f64,
    pub time_limit_s: f64,
    pub worlds: Vec<WorldComparison>,
    /// Shares of the compared worlds, in [0, 1].
    pub better: f64,
    pub worse: f64,
    /// Worlds only one side ran (not compared).
    pub unmatched: Vec<String>,
}

fn by_world(runs: &[RunTime], limit: f64) -> BTreeMap<&str, (Vec<f64>, usize)> {
    let mut m: BTreeMap<&str, (Vec<f64>, usize)> = BTreeMap::new();
    for r in runs {
        let e = m.entry(r.world.as_str()).or_default();
        e.0.push(if r.success { r.time_s.min(limit) } else { limit });
        e.1 += r.success as usize;
    }
    m
}

/// Compares `a` (the method) with `b` (the baseline) on every world both ran.
pub fn compare(a: &[RunTime], b: &[RunTime], time_limit_s: f64, alpha: f64) -> Result<Comparison, StatsError> {
    let (ma, mb) = (by_world(a, time_limit_s), by_world(b, time_limit_s));
    let mut worlds = Vec::new();
    let mut unmatched: Vec<String> = Vec::new();
    for (w, (ta, sa)) in &ma {
        let Some((tb, sb)) = mb.get(w) else {
            unmatched.push(w.to_string());
            continue;
        };
        let test = welch(ta, tb)?;
        worlds.push(WorldComparison {
            world: w.to_string(),
            runs_a: ta.len(),
            runs_b: tb.len(),
            success_a: *sa as f64 / ta.len() as f64,
            success_b: *sb as f64 / tb.len() as f64,
            mean_time_a: test.mean_a,
            mean_time_b: test.mean_b,
            t: test.t,
            df: test.df,
            p: test.p,
            verdict: verdict(&test, alpha),
        });
    }
    unmatched.extend(mb.keys().filter(|w| !ma.contains_key(*w)).map(|w| w.to_string()));
    let n = worlds.len().max(1) as f64;
    let share = |v: Verdict| worlds.iter().filter(|w| w.verdict == v).count() as f64 / n;
    Ok(Comparison {
        alpha,
        time_limit_s,
        better: share(Verdict::Better),
        worse: share(Verdict::Worse),
        worlds,
        unmatched,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn runs(world: &str, times: &[Option<f64>]) -> Vec<RunTime> {
        times.iter().map(|t| RunTime { world: world.into(), success: t.is_some(), time_s: t.unwrap_or(3.0) }).collect()
    }

    #[test]
    fn failures_count_at_the_time_limit_and_shares_are_per_compared_world() {
        let mut a = runs("w1", &[Some(10.0), Some(11.0), Some(9.0)]);
        a.extend(runs("w2", &[Some(50.0), None, Some(52.0)]));
        a.extend(runs("only-a", &[Some(1.0), Some(1.0)]));
        let mut b = runs("w1", &[Some(30.0), Some(31.0), Some(29.5)]);
        b.extend(runs("w2", &[Some(50.0), Some(51.0), Some(49.0)]));
        let c = compare(&a, &b, 100.0, 0.05).unwrap();
        assert_eq!(c.worlds.len(), 2);
        assert_eq!(c.worlds[0].verdict, Verdict::Better);
        // w2: A's failure counts as 100 s, so A's mean is (50 + 100 + 52) / 3.
        assert!((c.worlds[1].mean_time_a - 202.0 / 3.0).abs() < 1e-12);
        assert!((c.worlds[1].success_a - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(c.worlds[1].verdict, Verdict::NoDifference, "p = {}", c.worlds[1].p);
        assert_eq!((c.better, c.worse), (0.5, 0.0));
        assert_eq!(c.unmatched, vec!["only-a".to_string()]);
    }
}
