//! The paper's claims about its simulated study (section "Simulated Experiments", Fig. 3),
//! each turned into a test on the per-world comparisons, with the numbers behind the verdict.
//! How each sentence is operationalised is part of the claim's text, so a reader can disagree.
//!
//! Method names follow the model cards: `apple-disc-l{L}` / `apple-cont-l{L}` for L in
//! `2, 3, 5, 10, inf`; the baselines are `theta1` (Default DWA), `appli` and `applr`.

use crate::compare::Comparison;
use serde::Serialize;

pub const DEFAULT: &str = "theta1";
pub const APPLI: &str = "appli";
pub const APPLR: &str = "applr";
/// The three baselines of Fig. 3, with their display names.
pub const BASELINES: [(&str, &str); 3] = [(DEFAULT, "Default"), (APPLI, "APPLI"), (APPLR, "APPLR")];

pub fn disc(levels: &str) -> String {
    format!("apple-disc-l{levels}")
}
pub fn cont(levels: &str) -> String {
    format!("apple-cont-l{levels}")
}

/// The outcome of one claim.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClaimVerdict {
    Reproduced,
    NotReproduced,
    /// The run lacks what the test needs (a resolution, a baseline) or we cannot measure it.
    NotTested,
}

/// One claim, checked.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ClaimCheck {
    pub id: &'static str,
    /// The paper's sentence, paraphrased closely.
    pub paper: &'static str,
    /// Our test of it.
    pub test: &'static str,
    /// The measured shares behind the verdict.
    pub numbers: String,
    pub verdict: ClaimVerdict,
}

/// Every (method, baseline) pair the study compares: the Fig. 3 pairs, then the pairs the
/// claims compare directly.
pub fn pairs(levels: &[String]) -> Vec<(String, String)> {
    let mut p = Vec::new();
    for l in levels {
        for (b, _) in BASELINES {
            p.push((disc(l), b.to_string()));
            p.push((cont(l), b.to_string()));
        }
    }
    let has = |l: &str| levels.iter().any(|x| x == l);
    if has("2") && has("3") {
        p.push((disc("3"), disc("2")));
        p.push((cont("3"), cont("2")));
    }
    if has("3") {
        for l in levels.iter().filter(|l| !matches!(l.as_str(), "2" | "3")) {
            p.push((disc(l), disc("3")));
        }
        if has("inf") {
            p.push((cont("inf"), cont("3")));
        }
    }
    for l in levels.iter().filter(|l| matches!(l.as_str(), "2" | "3" | "inf")) {
        p.push((cont(l), disc(l)));
    }
    p
}

fn pct(x: f64) -> String {
    format!("{:.0} %", 100.0 * x)
}

fn shares(c: &Comparison) -> String {
    format!("{} better / {} worse", pct(c.better), pct(c.worse))
}

/// A loss counts as the global planner's switching when the APPLE variant's runs in that world
/// switch paths at least this often (mean per run) and more often than Default's runs there.
pub const SWITCHING_LOSS_MIN_SWITCHES: f64 = 2.0;

/// Checks every claim; `get(method, baseline)` is the comparison of a pair from [`pairs`], and
/// `switches(method, world)` the mean number of global path switches per run (None where the
/// runs did not count them).
pub fn check(
    levels: &[String],
    get: &dyn Fn(&str, &str) -> Option<Comparison>,
    switches: &dyn Fn(&str, &str) -> Option<f64>,
) -> Vec<ClaimCheck> {
    let mut out = Vec::new();
    let missing = |what: String| (what, ClaimVerdict::NotTested);
    let mut beats_at_every_level = |id, paper, test, family: fn(&str) -> String, baseline: &str| {
        let mut parts = Vec::new();
        let mut ok = !levels.is_empty();
        let mut lacking = None;
        for l in levels {
            match get(&family(l), baseline) {
                Some(c) => {
                    ok &= c.better > c.worse;
                    parts.push(format!("L={l}: {}", shares(&c)));
                }
                None => lacking = Some(format!("no runs of {} or {baseline}", family(l))),
            }
        }
        let (numbers, verdict) = match lacking {
            Some(m) => missing(m),
            None => (parts.join("; "), if ok { ClaimVerdict::Reproduced } else { ClaimVerdict::NotReproduced }),
        };
        out.push(ClaimCheck { id, paper, test, numbers, verdict });
    };
    let every = "at every resolution run, significantly better on more test worlds than worse";
    beats_at_every_level(
        "disc-beats-default",
        "APPLE (disc.) outperforms Default DWA at all feedback resolutions.",
        every,
        disc,
        DEFAULT,
    );
    beats_at_every_level(
        "cont-beats-default",
        "APPLE (cont.) outperforms Default DWA at all feedback resolutions.",
        every,
        cont,
        DEFAULT,
    );
    beats_at_every_level(
        "disc-beats-appli",
        "APPLE (disc.) outperforms APPLI at all feedback resolutions.",
        every,
        disc,
        APPLI,
    );
    beats_at_every_level(
        "cont-beats-appli",
        "APPLE (cont.) outperforms APPLI at all feedback resolutions.",
        every,
        cont,
        APPLI,
    );

    // 3 levels over 2.
    let (numbers, verdict) = match (get(&disc("3"), &disc("2")), get(&cont("3"), &cont("2"))) {
        (Some(d), Some(c)) => (
            format!("disc. 3 vs 2: {}; cont. 3 vs 2: {}", shares(&d), shares(&c)),
            if d.better > d.worse && c.better > c.worse {
                ClaimVerdict::Reproduced
            } else {
                ClaimVerdict::NotReproduced
            },
        ),
        _ => missing("needs levels 2 and 3".into()),
    };
    out.push(ClaimCheck {
        id: "three-levels-beat-two",
        paper: "3 feedback levels are significantly better than 2, for both discrete and continuous policies.",
        test: "APPLE at 3 levels against APPLE at 2 levels, world by world: better on more worlds than worse, for both policies",
        numbers,
        verdict,
    });

    // More levels add little (discrete).
    let more: Vec<&String> = levels.iter().filter(|l| !matches!(l.as_str(), "2" | "3")).collect();
    let mut parts = Vec::new();
    let mut ok = !more.is_empty();
    let mut lacking = more.is_empty().then(|| "needs 3 and a resolution above it".to_string());
    for l in &more {
        match get(&disc(l), &disc("3")) {
            Some(c) => {
                ok &= (c.better - c.worse).abs() <= 0.10;
                parts.push(format!("disc. {l} vs 3: {}", shares(&c)));
            }
            None => lacking = Some(format!("no runs of {} or {}", disc(l), disc("3"))),
        }
    }
    let (numbers, verdict) = match lacking {
        Some(m) => missing(m),
        None => (parts.join("; "), if ok { ClaimVerdict::Reproduced } else { ClaimVerdict::NotReproduced }),
    };
    out.push(ClaimCheck {
        id: "more-levels-add-little",
        paper: "Beyond 3 levels, more resolution does not improve the (discrete) policy much.",
        test: "APPLE (disc.) at 5, 10 and ∞ levels against 3 levels: better and worse shares within 10 points of each other",
        numbers,
        verdict,
    });

    let (numbers, verdict) = match get(&cont("inf"), &cont("3")) {
        Some(c) => (
            format!("cont. ∞ vs 3: {}", shares(&c)),
            if c.better > c.worse { ClaimVerdict::Reproduced } else { ClaimVerdict::NotReproduced },
        ),
        None => missing("needs levels 3 and inf".into()),
    };
    out.push(ClaimCheck {
        id: "continuous-feedback-helps-cont",
        paper: "Continuous feedback (∞ levels) does improve the continuous policy.",
        test: "APPLE (cont.) with ∞ levels against 3 levels: better on more worlds than worse",
        numbers,
        verdict,
    });

    let (numbers, verdict) = match get(&cont("inf"), APPLR) {
        Some(c) => (
            format!("cont. ∞ vs APPLR: {} (paper: 29 % better)", shares(&c)),
            if c.better >= 0.19 && c.better > c.worse { ClaimVerdict::Reproduced } else { ClaimVerdict::NotReproduced },
        ),
        None => missing("needs apple-cont-linf and applr".into()),
    };
    out.push(ClaimCheck {
        id: "cont-beats-applr-29",
        paper: "APPLE (cont.) with continuous feedback outperforms APPLR in 29 % of the test environments.",
        test: "APPLE (cont., ∞) against APPLR: significantly better on at least 19 % of worlds (29 % less 10 points), and on more worlds than worse",
        numbers,
        verdict,
    });

    let mut parts = Vec::new();
    let mut gaps = Vec::new();
    for l in levels {
        if let Some(c) = get(&disc(l), APPLR) {
            gaps.push(c.worse - c.better);
            parts.push(format!("L={l}: {}", shares(&c)));
        }
    }
    let (numbers, verdict) = if gaps.is_empty() {
        missing("needs applr and APPLE (disc.)".into())
    } else {
        let mean = gaps.iter().sum::<f64>() / gaps.len() as f64;
        (
            format!("{}; mean (worse − better) {:+.0} points", parts.join("; "), 100.0 * mean),
            if (0.0..=0.20).contains(&mean) { ClaimVerdict::Reproduced } else { ClaimVerdict::NotReproduced },
        )
    };
    out.push(ClaimCheck {
        id: "disc-slightly-worse-than-applr",
        paper: "APPLE (disc.) performs only slightly worse than APPLR.",
        test: "APPLE (disc.) against APPLR, averaged over resolutions: worse minus better between 0 and 20 points",
        numbers,
        verdict,
    });

    let low: Vec<Comparison> = ["2", "3"].iter().filter_map(|l| get(&cont(l), &disc(l))).collect();
    let (numbers, verdict) = match (low.len(), get(&cont("inf"), &disc("inf"))) {
        (2, Some(hi)) => (
            format!("cont. vs disc. at 2: {}; at 3: {}; at ∞: {}", shares(&low[0]), shares(&low[1]), shares(&hi)),
            if low.iter().all(|c| (c.better - c.worse).abs() <= 0.15) && hi.better - hi.worse >= 0.15 {
                ClaimVerdict::Reproduced
            } else {
                ClaimVerdict::NotReproduced
            },
        ),
        _ => missing("needs levels 2, 3 and inf".into()),
    };
    out.push(ClaimCheck {
        id: "cont-comparable-low-better-inf",
        paper: "APPLE (cont.) is comparable with APPLE (disc.) at low feedback resolutions and much better with continuous feedback.",
        test: "APPLE (cont.) against APPLE (disc.) at the same resolution: at 2 and 3 levels better and worse within 15 points; at ∞ better by at least 15 points more than worse",
        numbers,
        verdict,
    });

    // Every (APPLE variant, world) where the variant is significantly worse than Default.
    // The other (variant, world) cases give the variants' usual switching, for contrast.
    let (mut losses, mut switching, mut uncounted) = (0usize, 0usize, 0usize);
    let mut examples = Vec::new();
    let (mut in_losses, mut elsewhere) = (Vec::new(), Vec::new());
    for l in levels {
        for m in [disc(l), cont(l)] {
            let Some(c) = get(&m, DEFAULT) else { continue };
            for w in &c.worlds {
                let own = switches(&m, &w.world);
                if w.verdict != crate::stats::Verdict::Worse {
                    elsewhere.extend(own);
                    continue;
                }
                losses += 1;
                in_losses.extend(own);
                match (own, switches(DEFAULT, &w.world)) {
                    (Some(a), Some(b)) => {
                        if a >= SWITCHING_LOSS_MIN_SWITCHES && a > b {
                            switching += 1;
                            if examples.len() < 3 {
                                examples.push(format!("{m} in {}: {a:.1} vs {b:.1}", w.world));
                            }
                        }
                    }
                    _ => uncounted += 1,
                }
            }
        }
    }
    let (numbers, verdict) = if losses == 0 {
        missing("no world where an APPLE variant is significantly worse than Default".into())
    } else if uncounted > 0 {
        missing(format!("{uncounted} of {losses} losses have runs without path-switch counts (re-run them)"))
    } else {
        let share = switching as f64 / losses as f64;
        let eg = if examples.is_empty() { String::new() } else { format!(" (e.g. {})", examples.join("; ")) };
        let mean = |v: &[f64]| if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 };
        let (lost, other) = (mean(&in_losses), mean(&elsewhere));
        (
            format!(
                "{switching} of {losses} losses ({}) with more switching than Default{eg}; APPLE's switches per run: {lost:.1} in its losses, {other:.1} in its other {} (variant, world) cases",
                pct(share),
                elsewhere.len()
            ),
            if share > 0.5 && lost > other { ClaimVerdict::Reproduced } else { ClaimVerdict::NotReproduced },
        )
    };
    out.push(ClaimCheck {
        id: "losses-from-path-switching",
        paper: "Most cases where APPLE is worse come from the global planner switching between two global paths.",
        test: "over every (APPLE variant, test world) significantly worse than Default: in more than half, the variant's runs switch global path (a new navfn plan passing a known obstacle on the other side) at least twice per run on average and more often than Default's runs in that world; and the variants switch more in their losses than in their other worlds",
        numbers,
        verdict,
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(better: f64, worse: f64) -> Comparison {
        Comparison { alpha: 0.05, time_limit_s: 100.0, worlds: Vec::new(), better, worse, unmatched: Vec::new() }
    }

    #[test]
    fn claims_follow_the_shares_and_missing_runs_are_not_tested() {
        let levels: Vec<String> = ["2", "3", "inf"].iter().map(|s| s.to_string()).collect();
        let all = |m: &str, b: &str| -> Option<Comparison> {
            Some(match (m, b) {
                (m, "theta1") if m.contains("disc") => c(0.5, 0.1),
                ("apple-cont-l2", "theta1") => c(0.1, 0.2), // loses at 2 levels
                (_, "theta1") => c(0.6, 0.0),
                ("apple-cont-linf", "applr") => c(0.3, 0.1),
                _ => c(0.2, 0.1),
            })
        };
        let checks = check(&levels, &all, &|_, _| None);
        let v = |id: &str| checks.iter().find(|k| k.id == id).unwrap().verdict;
        assert_eq!(v("disc-beats-default"), ClaimVerdict::Reproduced);
        assert_eq!(v("cont-beats-default"), ClaimVerdict::NotReproduced);
        assert_eq!(v("cont-beats-applr-29"), ClaimVerdict::Reproduced);
        assert_eq!(v("losses-from-path-switching"), ClaimVerdict::NotTested);
        assert!(
            checks
                .iter()
                .find(|k| k.id == "cont-beats-default")
                .unwrap()
                .numbers
                .contains("L=2: 10 % better / 20 % worse")
        );
        let none = |_: &str, _: &str| None;
        assert!(check(&levels, &none, &|_, _| None).iter().all(|k| k.verdict == ClaimVerdict::NotTested));
        // Every pair a claim reads is in `pairs`.
        let p = pairs(&levels);
        for (a, b) in [
            ("apple-disc-l3", "apple-disc-l2"),
            ("apple-cont-linf", "apple-cont-l3"),
            ("apple-cont-linf", "apple-disc-linf"),
        ] {
            assert!(p.contains(&(a.to_string(), b.to_string())), "{a} vs {b}");
        }
    }

    fn world(name: &str, verdict: crate::stats::Verdict) -> crate::compare::WorldComparison {
        crate::compare::WorldComparison {
            world: name.into(),
            runs_a: 10,
            runs_b: 10,
            success_a: 1.0,
            success_b: 1.0,
            mean_time_a: 30.0,
            mean_time_b: 20.0,
            t: 3.0,
            df: 18.0,
            p: 0.01,
            verdict,
        }
    }

    #[test]
    fn losses_count_as_path_switching_when_apple_switches_more_than_default_there() {
        use crate::stats::Verdict::{Better, Worse};
        let levels = vec!["3".to_string()];
        // apple-disc-l3 loses in w1 and w2 (and wins in w3); apple-cont-l3 loses in w1.
        let get = |m: &str, b: &str| -> Option<Comparison> {
            let worlds = match (m, b) {
                ("apple-disc-l3", "theta1") => vec![world("w1", Worse), world("w2", Worse), world("w3", Better)],
                ("apple-cont-l3", "theta1") => vec![world("w1", Worse)],
                _ => return None,
            };
            Some(Comparison { worlds, ..c(0.0, 0.0) })
        };
        let verdict_with = |switches: &dyn Fn(&str, &str) -> Option<f64>| {
            let checks = check(&levels, &get, switches);
            checks.into_iter().find(|k| k.id == "losses-from-path-switching").unwrap()
        };
        // In w1 both variants switch 5× per run against Default's 1×; in w2 APPLE switches less.
        let counted = |m: &str, w: &str| {
            Some(match (m, w) {
                ("theta1", "w1") => 1.0,
                ("theta1", _) => 4.0,
                (_, "w1") => 5.0,
                _ => 0.5,
            })
        };
        let k = verdict_with(&counted);
        assert_eq!(k.verdict, ClaimVerdict::Reproduced, "{}", k.numbers);
        assert!(k.numbers.starts_with("2 of 3 losses (67 %)"), "{}", k.numbers);
        assert!(k.numbers.contains("3.5 in its losses, 0.5 in its other 1"), "{}", k.numbers);
        // Losses that switch more than Default, but less than the variants do where they win,
        // do not single switching out.
        let everywhere = |m: &str, w: &str| {
            Some(if m == "theta1" {
                0.0
            } else if w == "w3" {
                10.0
            } else {
                3.0
            })
        };
        assert_eq!(verdict_with(&everywhere).verdict, ClaimVerdict::NotReproduced);
        // Switching that stays below two per run on average does not count.
        let rare = |m: &str, _: &str| Some(if m == "theta1" { 0.0 } else { 1.5 });
        assert_eq!(verdict_with(&rare).verdict, ClaimVerdict::NotReproduced);
        // Runs without counts: not tested, saying so.
        let k = verdict_with(&|_, _| None);
        assert_eq!(k.verdict, ClaimVerdict::NotTested);
        assert!(k.numbers.contains("without path-switch counts"), "{}", k.numbers);
    }
}
