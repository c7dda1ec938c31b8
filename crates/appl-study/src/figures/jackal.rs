//! The Jackal physics against the ideal one (issue 22): Default (θ1), θ3 and θ4 on all 300
//! worlds × 10 runs with the same seeds, from the pieces `docs/results/jackal/run-pieces.sh`
//! writes against the published ideal passes; and θ1's failure kinds on barn:250..299, where
//! every ideal failure was replayed to classify it (`jackal/ideal-failures-theta1.jsonl`).

use super::runs::{Run, RunFile, read_pieces, read_runs};
use super::{Block, Builder, FiguresError, Outcomes, all, compared, files, number_word, outcomes, percent0};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Failure kinds (`appl_sim::FailureKind`) in the order the tables list them.
const KINDS: [&str; 5] = ["stalled", "spin", "back-and-forth", "slow", "collision"];
/// The worlds whose ideal failures were replayed: barn:250..299.
const REPLAYED_WORLDS: std::ops::Range<u32> = 250..300;

pub(super) fn blocks(
    root: &Path,
    ideal_theta1: &RunFile,
    ideal_theta3: &RunFile,
    ideal_theta4: &RunFile,
) -> Result<Vec<Block>, FiguresError> {
    let theta1 = jackal_pass(root, files::JACKAL_THETA1, "theta1", ideal_theta1)?;
    let theta3 = jackal_pass(root, files::JACKAL_THETA3, "theta3", ideal_theta3)?;
    let theta4 = jackal_pass(root, files::JACKAL_THETA4, "theta4", ideal_theta4)?;
    let replayed = read_runs(root, files::JACKAL_IDEAL_FAILURES_THETA1)?;
    let mut blocks = vec![
        theta1_block(ideal_theta1, &theta1, &replayed)?,
        pass_block("jackal-theta3", "θ3", ideal_theta3, &theta3)?,
        pass_block("jackal-theta4", "θ4", ideal_theta4, &theta4)?,
    ];
    // The methods' tables, Default's runs taken from the Jackal θ1 pass.
    blocks.extend(super::test_set(root, &files::JACKAL, &theta1)?);
    Ok(blocks)
}

/// A Jackal pass, required to be of `method`, in the Jackal physics, and run for run the
/// ideal pass's (same worlds, runs and seeds).
fn jackal_pass(root: &Path, dir: &str, method: &str, ideal: &RunFile) -> Result<RunFile, FiguresError> {
    let pass = read_pieces(root, dir)?;
    pass.require_method(method)?;
    if pass.physics()? != "jackal" {
        return Err(FiguresError::Data { path: pass.path.clone(), message: "is not in the Jackal physics".into() });
    }
    pass.paired_with(ideal)?;
    if pass.runs.len() != ideal.runs.len() {
        return Err(FiguresError::Data {
            path: pass.path.clone(),
            message: format!("has {} runs, {} has {}", pass.runs.len(), ideal.path, ideal.runs.len()),
        });
    }
    Ok(pass)
}

fn world_index(r: &Run) -> Option<u32> {
    r.world.strip_prefix("barn:")?.parse().ok()
}

/// `stalled 117, spin 24, slow 14, back-and-forth 11 and collision 7`: the kinds of the failed
/// runs, commonest first, then ` (barn:237 five times; barn:109 and barn:181 once)` for the
/// collisions.
fn failure_phrase(runs: &[&Run], path: &str) -> Result<String, FiguresError> {
    let counts = kind_counts(runs, path)?;
    let mut kinds: Vec<(&str, usize)> = KINDS.iter().map(|&k| (k, counts[k])).filter(|(_, n)| *n > 0).collect();
    // Stable: equal counts keep the tables' order.
    kinds.sort_by_key(|&(_, n)| std::cmp::Reverse(n));
    let words: Vec<String> = kinds.iter().map(|(k, n)| format!("{k} {n}")).collect();
    let mut phrase = if words.is_empty() { "none".to_string() } else { joined(&words) };
    // Worlds in index order (barn:109 before barn:237).
    let mut per_world: BTreeMap<(u32, &str), usize> = BTreeMap::new();
    for r in runs.iter().filter(|r| r.collided) {
        *per_world.entry((world_index(r).unwrap_or(u32::MAX), r.world.as_str())).or_default() += 1;
    }
    if !per_world.is_empty() {
        let mut by_count: BTreeMap<std::cmp::Reverse<usize>, Vec<String>> = BTreeMap::new();
        for ((_, world), n) in per_world {
            by_count.entry(std::cmp::Reverse(n)).or_default().push(world.to_string());
        }
        let groups: Vec<String> = by_count
            .into_iter()
            .map(|(std::cmp::Reverse(n), worlds)| {
                let times = match n {
                    1 => "once".to_string(),
                    2 => "twice".to_string(),
                    n => format!("{} times", number_word(n)),
                };
                format!("{} {times}", joined(&worlds))
            })
            .collect();
        phrase.push_str(&format!(" ({})", groups.join("; ")));
    }
    Ok(phrase)
}

/// Failed runs per kind; every failed run must say its kind.
fn kind_counts(runs: &[&Run], path: &str) -> Result<BTreeMap<&'static str, usize>, FiguresError> {
    let mut counts: BTreeMap<&'static str, usize> = KINDS.iter().map(|&k| (k, 0)).collect();
    for r in runs.iter().filter(|r| !r.success) {
        let kind = r.failure.as_deref().ok_or_else(|| FiguresError::Data {
            path: path.to_string(),
            message: format!("{} run {} failed but has no `failure` kind", r.world, r.run),
        })?;
        let slot = KINDS.iter().find(|&&k| k == kind).ok_or_else(|| FiguresError::Data {
            path: path.to_string(),
            message: format!("{} run {} has the unknown failure kind `{kind}`", r.world, r.run),
        })?;
        *counts.get_mut(slot).expect("every kind counted") += 1;
    }
    Ok(counts)
}

/// `a`, `a and b`, `a, b and c`.
fn joined(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [one] => one.clone(),
        [rest @ .., last] => format!("{} and {last}", rest.join(", ")),
    }
}

/// `| 0.23 % (7 runs) |`-style collision cell, `| 0 % |` without collisions.
fn collision_cell(b: &mut Builder, row: &str, o: &Outcomes) {
    let n = o.collided.len();
    if n == 0 {
        b.fig(&format!("{row}.collision"), "0").text(" % | ");
    } else {
        b.fig(&format!("{row}.collision"), o.collision(2))
            .text(" % (")
            .fig(&format!("{row}.collided-runs"), n)
            .text(if n == 1 { " run) | " } else { " runs) | " });
    }
}

/// The before/after table of one parameter set over all 300 worlds.
fn table(b: &mut Builder, header: &str, ideal: (&RunFile, &Outcomes), jackal: (&RunFile, &Outcomes)) {
    b.text(&format!(
        "\n| {header} | success | collision | timeout | mean time, successes | mean time, failures = 100 s | score | worlds never solved |\n|---|---|---|---|---|---|---|---|\n"
    ));
    for (row, label, (file, o)) in [("ideal", "ideal (published)", ideal), ("jackal", "Jackal", jackal)] {
        outcome_row(b, row, label, &file.path, o);
        b.fig(&format!("{row}.score"), o.score())
            .text(" | ")
            .fig(&format!("{row}.never-solved"), o.never_solved)
            .text(" |\n");
    }
}

/// `| Jackal | 94.2 % | 0.23 % (7 runs) | 5.5 % | 28.09 s | 32.23 s | `: a row's first cells,
/// both tables'.
fn outcome_row(b: &mut Builder, row: &str, label: &str, source: &str, o: &Outcomes) {
    b.text(&format!("| {label} | ")).from(&[source]).fig(&format!("{row}.success"), o.success()).text(" % | ");
    collision_cell(b, row, o);
    b.fig(&format!("{row}.timeout"), o.timeout())
        .text(" % | ")
        .fig(&format!("{row}.time"), o.time())
        .text(" s | ")
        .fig(&format!("{row}.time-failures-at-limit"), o.time_fail())
        .text(" s | ");
}

/// World by world and run by run, the Jackal pass against the ideal one, then its failures.
fn comparison_sentence(
    b: &mut Builder,
    set: Option<&str>,
    ideal: &RunFile,
    jackal: &RunFile,
) -> Result<(), FiguresError> {
    let c = compared(&all(jackal), &all(ideal), &jackal.path)?;
    let pairs = jackal.paired_with(ideal)?;
    let mut successes: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    for (j, i) in &pairs {
        let e = successes.entry(&j.world).or_default();
        e.0 += j.success as usize;
        e.1 += i.success as usize;
    }
    let more = successes.values().filter(|(j, i)| j > i).count();
    let less = successes.values().filter(|(j, i)| j < i).count();
    let both: Vec<&(&Run, &Run)> = pairs.iter().filter(|(j, i)| j.success && i.success).collect();
    let mean = |f: fn(&(&Run, &Run)) -> f64| both.iter().map(|p| f(p)).sum::<f64>() / both.len() as f64;
    let lead = match set {
        Some(set) => format!("\nWith {set} the Jackal"),
        None => "\nThe Jackal".to_string(),
    };
    b.text(&format!("{lead} is significantly faster on "))
        .from(&[&jackal.path, &ideal.path])
        .fig("faster", percent0(c.better))
        .text(" % of the worlds and slower on ")
        .fig("slower", percent0(c.worse))
        .text(" %; it\nsucceeds more often in ")
        .fig("more-successes", more)
        .text(" worlds and less often in ")
        .fig("fewer-successes", less)
        .text("; over the ")
        .fig("both-succeed.runs", both.len())
        .text(" runs that succeed in\nboth it takes ")
        .fig("both-succeed.time", format!("{:.2}", mean(|(j, _)| j.time_s)))
        .text(" s against ")
        .fig("both-succeed.ideal-time", format!("{:.2}", mean(|(_, i)| i.time_s)))
        .text(" s.\nIts failures: ")
        .from(&[&jackal.path])
        .fig("failures", failure_phrase(&all(jackal), &jackal.path)?)
        .text(".\n");
    Ok(())
}

fn pass_block(name: &'static str, set: &str, ideal: &RunFile, jackal: &RunFile) -> Result<Block, FiguresError> {
    let (oi, oj) = (outcomes(&all(ideal)), outcomes(&all(jackal)));
    let mut b = Builder::new(name);
    table(&mut b, &format!("{set}, physics"), (ideal, &oi), (jackal, &oj));
    comparison_sentence(&mut b, Some(set), ideal, jackal)?;
    Ok(b.build())
}

fn theta1_block(ideal: &RunFile, jackal: &RunFile, replayed: &RunFile) -> Result<Block, FiguresError> {
    let (oi, oj) = (outcomes(&all(ideal)), outcomes(&all(jackal)));
    let mut b = Builder::new("jackal-theta1");
    table(&mut b, "physics", (ideal, &oi), (jackal, &oj));
    comparison_sentence(&mut b, None, ideal, jackal)?;

    // The replays must be exactly the ideal pass's failures in those worlds, with its times.
    let in_range = |r: &&Run| world_index(r).is_some_and(|w| REPLAYED_WORLDS.contains(&w));
    let ideal_part: Vec<&Run> = ideal.runs.iter().filter(in_range).collect();
    let jackal_part: Vec<&Run> = jackal.runs.iter().filter(in_range).collect();
    let failed: BTreeMap<(&str, u64), &Run> =
        ideal_part.iter().filter(|r| !r.success).map(|r| ((r.world.as_str(), r.run), *r)).collect();
    let mismatch = |message: String| FiguresError::Data { path: replayed.path.clone(), message };
    let mut seen = BTreeSet::new();
    for r in &replayed.runs {
        let published = failed.get(&(r.world.as_str(), r.run)).ok_or_else(|| {
            mismatch(format!("{} run {} is not a failed run of {} in barn:250..299", r.world, r.run, ideal.path))
        })?;
        if r.seed != published.seed || r.time_s != published.time_s || r.success || r.physics != "ideal" {
            return Err(mismatch(format!("{} run {} is not the published ideal run replayed", r.world, r.run)));
        }
        seen.insert((r.world.as_str(), r.run));
    }
    if seen.len() != failed.len() || seen.len() != replayed.runs.len() {
        return Err(mismatch(format!(
            "replays {} runs, {} has {} failed runs there",
            seen.len(),
            ideal.path,
            failed.len()
        )));
    }
    let ideal_counts = kind_counts(&replayed.runs.iter().collect::<Vec<_>>(), &replayed.path)?;
    let jackal_counts = kind_counts(&jackal_part, &jackal.path)?;
    b.text("\nOn the 50 worlds barn:250..299, where all ")
        .from(&[&replayed.path])
        .fig("replayed.runs", replayed.runs.len())
        .text(" ideal failures were\nreplayed to classify them (failure kinds by the rule of `appl_sim::FailureKind`):\n\n| physics | success | collision | timeout | mean time, successes | mean time, failures = 100 s | failures: ")
        .text(&KINDS.join(" / "))
        .text(" |\n|---|---|---|---|---|---|---|\n");
    let rows = [
        ("part.ideal", "ideal (published)", &ideal.path, &ideal_part, &ideal_counts, &replayed.path),
        ("part.jackal", "Jackal", &jackal.path, &jackal_part, &jackal_counts, &jackal.path),
    ];
    for (row, label, source, runs, counts, kinds_path) in rows {
        outcome_row(&mut b, row, label, source, &outcomes(runs));
        b.from(&[kinds_path]);
        for (i, kind) in KINDS.iter().enumerate() {
            b.fig(&format!("{row}.failures.{kind}"), counts[kind]).text(if i + 1 < KINDS.len() {
                " / "
            } else {
                " |\n"
            });
        }
    }
    Ok(b.build())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn failed(world: &str, kind: &str, collided: bool) -> Run {
        Run {
            world: world.into(),
            method: "theta1".into(),
            run: 0,
            seed: 1,
            success: false,
            collided,
            timeout: !collided,
            time_s: 100.0,
            nav_metric: 0.0,
            recoveries: 0,
            plan_switches: None,
            physics: "jackal".into(),
            failure: Some(kind.into()),
        }
    }

    #[test]
    fn failures_are_listed_commonest_first_with_the_collisions_by_world() {
        let runs = [
            failed("barn:237", "collision", true),
            failed("barn:5", "spin", false),
            failed("barn:237", "collision", true),
            failed("barn:109", "collision", true),
            failed("barn:6", "stalled", false),
            failed("barn:7", "slow", false),
        ];
        let refs: Vec<&Run> = runs.iter().collect();
        assert_eq!(
            failure_phrase(&refs, "f").unwrap(),
            "collision 3, stalled 1, spin 1 and slow 1 (barn:237 twice; barn:109 once)"
        );
        assert_eq!(failure_phrase(&refs[1..2], "f").unwrap(), "spin 1");
        let mut unknown = failed("barn:1", "spin", false);
        unknown.failure = Some("wobble".into());
        assert!(failure_phrase(&[&unknown], "f").unwrap_err().to_string().contains("`wobble`"));
        unknown.failure = None;
        assert!(failure_phrase(&[&unknown], "f").unwrap_err().to_string().contains("no `failure`"));
    }

    #[test]
    fn the_replays_must_be_exactly_the_published_failures() {
        let ideal_run = |run: u64, success: bool| Run {
            run,
            seed: run + 10,
            success,
            timeout: !success,
            time_s: if success { 30.0 } else { 100.0 },
            physics: "ideal".into(),
            failure: None,
            ..failed("barn:250", "spin", false)
        };
        let ideal = RunFile { path: "ideal".into(), runs: vec![ideal_run(0, true), ideal_run(1, false)] };
        let jackal = RunFile {
            path: "jackal".into(),
            runs: ideal.runs.iter().map(|r| Run { physics: "jackal".into(), success: true, ..r.clone() }).collect(),
        };
        let replay = |run: u64, time_s: f64| Run { failure: Some("spin".into()), time_s, ..ideal_run(run, false) };
        let replayed = |runs: Vec<Run>| RunFile { path: "replayed".into(), runs };
        let block = theta1_block(&ideal, &jackal, &replayed(vec![replay(1, 100.0)])).unwrap();
        assert!(
            block
                .render()
                .contains("| ideal (published) | 50.0 % | 0 % | 50.0 % | 30.00 s | 65.00 s | 0 / 1 / 0 / 0 / 0 |")
        );
        let error = |runs| theta1_block(&ideal, &jackal, &replayed(runs)).unwrap_err().to_string();
        assert!(error(vec![replay(1, 99.0)]).contains("not the published ideal run replayed"));
        assert!(error(vec![replay(0, 100.0)]).contains("is not a failed run"));
        assert!(error(vec![]).contains("replays 0 runs"));
    }

    #[test]
    fn lists_are_joined_as_prose() {
        let s = |v: &[&str]| joined(&v.iter().map(|x| x.to_string()).collect::<Vec<_>>());
        assert_eq!(
            (s(&["a"]), s(&["a", "b"]), s(&["a", "b", "c"])),
            ("a".into(), "a and b".into(), "a, b and c".into())
        );
    }
}
