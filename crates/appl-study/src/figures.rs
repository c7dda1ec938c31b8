//! The README's published figures, re-derived from the committed result files (`docs/results/`).
//!
//! Each [`Block`] is the text of one README passage — a paragraph, a table, a sentence — with
//! its numbers as [`Figure`]s computed from the files they come from; the words around them are
//! the README's own. [`readme::check`] compares the marked blocks of a Markdown file with them
//! figure by figure, [`readme::rewrite`] writes them in. `appl figures` is the command.
//!
//! Not derived here, because no committed file holds what they come from: the benchmark
//! timings, the teaching session's trial times, APPLR's untrained actor, the per-set shares of
//! single traced runs (barn:0, barn:100) and the quick study's wall time.

mod jackal;
pub mod readme;
pub mod runs;

use crate::claims::{self, ClaimVerdict};
use crate::compare::{Comparison, RunTime, compare};
use crate::stats::Verdict;
use runs::{Run, RunFile, read_json, read_runs};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

pub use readme::{InFile, Mismatch, check, marked_blocks, rewrite};

/// Why the figures cannot be derived, or a file's markers read.
#[derive(Debug, thiserror::Error)]
pub enum FiguresError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path} line {line}: {message}")]
    Line { path: String, line: usize, message: String },
    #[error("{path}: `{field}` {message}")]
    Field { path: String, field: String, message: String },
    #[error("{path}: {message}")]
    Data { path: String, message: String },
    #[error("{path} line {line}: {message}")]
    Marker { path: String, line: usize, message: String },
}

/// One number (or short phrase) of the README and the files it is computed from.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// Name within its block, e.g. `success` or `disc.wall-time`.
    pub name: String,
    /// As the README prints it.
    pub value: String,
    /// The result files it is computed from, as the results directory was named.
    pub sources: Vec<String>,
}

/// A piece of a block: the README's words, or a figure.
#[derive(Clone, Debug, PartialEq)]
pub enum Piece {
    Text(String),
    Figure(Figure),
}

/// One README passage with its figures.
#[derive(Clone, Debug, PartialEq)]
pub struct Block {
    /// The marker name: `<!-- figure:NAME -->` … `<!-- /figure:NAME -->`.
    pub name: &'static str,
    pub pieces: Vec<Piece>,
}

impl Block {
    /// The passage as the README should read.
    pub fn render(&self) -> String {
        self.pieces
            .iter()
            .map(|p| match p {
                Piece::Text(t) => t.as_str(),
                Piece::Figure(f) => f.value.as_str(),
            })
            .collect()
    }

    pub fn figures(&self) -> impl Iterator<Item = &Figure> {
        self.pieces.iter().filter_map(|p| match p {
            Piece::Figure(f) => Some(f),
            Piece::Text(_) => None,
        })
    }
}

/// Builds a block piece by piece; figures take the sources named last.
struct Builder {
    block: Block,
    sources: Vec<String>,
}

impl Builder {
    fn new(name: &'static str) -> Self {
        Builder { block: Block { name, pieces: Vec::new() }, sources: Vec::new() }
    }
    fn from(&mut self, sources: &[&str]) -> &mut Self {
        self.sources = sources.iter().map(|s| s.to_string()).collect();
        self
    }
    fn text(&mut self, text: &str) -> &mut Self {
        self.block.pieces.push(Piece::Text(text.to_string()));
        self
    }
    fn fig(&mut self, name: &str, value: impl ToString) -> &mut Self {
        let figure = Figure { name: name.to_string(), value: value.to_string(), sources: self.sources.clone() };
        self.block.pieces.push(Piece::Figure(figure));
        self
    }
    fn build(&mut self) -> Block {
        std::mem::replace(&mut self.block, Block { name: "", pieces: Vec::new() })
    }
}

/// The committed result files, relative to the results directory.
pub mod files {
    pub const DEFAULT_ALL: &str = "default-dwa-barn-all-10runs.jsonl";
    pub const DEFAULT_ALL_BARN: &str = "default-dwa-barn-all-10runs.barn.txt";
    pub const THETA4_ALL: &str = "theta4-barn-all-10runs.jsonl";
    pub const THETA3_ALL: &str = "theta3-barn-all-10runs.jsonl";
    /// The Jackal physics' passes over all 300 worlds, in pieces (folders of `*.jsonl`).
    pub const JACKAL_THETA1: &str = "jackal/pieces/theta1";
    pub const JACKAL_THETA3: &str = "jackal/pieces/theta3";
    pub const JACKAL_THETA4: &str = "jackal/pieces/theta4";
    pub const JACKAL_IDEAL_FAILURES_THETA1: &str = "jackal/ideal-failures-theta1.jsonl";

    /// The files of one physics' test-world tables (the methods on barn:test × 10 against
    /// Default in the same runs) and quick study, each part with the README block it fills.
    pub struct TestSet {
        /// The APPLE table's block.
        pub apple_block: &'static str,
        pub apple_disc_runs: &'static str,
        pub apple_disc_model: &'static str,
        pub apple_cont_runs: &'static str,
        pub apple_cont_model: &'static str,
        pub baselines: Option<Baselines>,
        pub quick: Option<Quick>,
    }

    /// APPLI's and APPLR's files, for the baselines table and the cross comparison.
    pub struct Baselines {
        /// The baselines table's and the cross comparison's blocks.
        pub blocks: [&'static str; 2],
        pub appli_runs: &'static str,
        pub appli_model: &'static str,
        pub appli_contexts: &'static str,
        pub applr_runs: &'static str,
        pub applr_model: &'static str,
    }

    /// The quick study, for its path-switching sentence.
    pub struct Quick {
        pub block: &'static str,
        pub runs: &'static str,
        pub summary: &'static str,
    }

    /// The ideal physics (`--physics ideal`), Default from [`DEFAULT_ALL`].
    pub const IDEAL: TestSet = TestSet {
        apple_block: "apple-test",
        apple_disc_runs: "apple/apple-disc-l3-20k-barn-test-10runs.jsonl",
        apple_disc_model: "apple/disc-l3/model.json",
        apple_cont_runs: "apple/apple-cont-linf-20k-barn-test-10runs.jsonl",
        apple_cont_model: "apple/cont-linf/model.json",
        baselines: Some(Baselines {
            blocks: ["baselines-test", "baselines-cross"],
            appli_runs: "baselines/appli-barn-test-10runs.jsonl",
            appli_model: "baselines/appli/model.json",
            appli_contexts: "baselines/appli/contexts.json",
            applr_runs: "baselines/applr-barn-test-10runs.jsonl",
            applr_model: "baselines/applr/model.json",
        }),
        quick: Some(Quick {
            block: "quick-switching",
            runs: "reproduce-quick/runs.jsonl",
            summary: "reproduce-quick/summary.json",
        }),
    };

    /// The Jackal physics (the default), Default from [`JACKAL_THETA1`]'s pieces.
    pub const JACKAL: TestSet = TestSet {
        apple_block: "apple-test-jackal",
        apple_disc_runs: "jackal/apple-disc-l3-20k-barn-test-10runs.jsonl",
        apple_disc_model: "jackal/models/disc-l3/model.json",
        apple_cont_runs: "jackal/apple-cont-linf-20k-barn-test-10runs.jsonl",
        apple_cont_model: "jackal/models/cont-linf/model.json",
        baselines: Some(Baselines {
            blocks: ["baselines-test-jackal", "baselines-cross-jackal"],
            appli_runs: "jackal/appli-barn-test-10runs.jsonl",
            appli_model: "jackal/models/appli/model.json",
            appli_contexts: "jackal/models/appli/contexts.json",
            applr_runs: "jackal/applr-barn-test-10runs.jsonl",
            applr_model: "jackal/models/applr/model.json",
        }),
        quick: Some(Quick {
            block: "quick-switching-jackal",
            runs: "jackal/reproduce-quick/runs.jsonl",
            summary: "jackal/reproduce-quick/summary.json",
        }),
    };
}

/// BARN's time limit: a failed run counts as this long, s.
const TIME_LIMIT_S: f64 = 100.0;
/// The README's significance level for per-world Welch tests.
const ALPHA: f64 = 0.05;

/// Outcome counts and means over a set of runs.
struct Outcomes {
    runs: usize,
    successes: usize,
    collided: Vec<String>,
    timeouts: usize,
    mean_time_success: f64,
    mean_time_fail_at_limit: f64,
    mean_score: f64,
    never_solved: usize,
    recoveries: u64,
}

fn outcomes(runs: &[&Run]) -> Outcomes {
    let n = runs.len() as f64;
    let successes: Vec<&&Run> = runs.iter().filter(|r| r.success).collect();
    let mut solved: BTreeMap<&str, bool> = BTreeMap::new();
    for r in runs {
        *solved.entry(&r.world).or_default() |= r.success;
    }
    Outcomes {
        runs: runs.len(),
        successes: successes.len(),
        collided: runs.iter().filter(|r| r.collided).map(|r| r.world.clone()).collect(),
        timeouts: runs.iter().filter(|r| r.timeout).count(),
        mean_time_success: successes.iter().map(|r| r.time_s).sum::<f64>() / successes.len() as f64,
        mean_time_fail_at_limit: runs
            .iter()
            .map(|r| if r.success { r.time_s.min(TIME_LIMIT_S) } else { TIME_LIMIT_S })
            .sum::<f64>()
            / n,
        mean_score: runs.iter().map(|r| r.nav_metric).sum::<f64>() / n,
        never_solved: solved.values().filter(|s| !**s).count(),
        recoveries: runs.iter().map(|r| r.recoveries).sum(),
    }
}

impl Outcomes {
    fn share(&self, count: usize) -> f64 {
        100.0 * count as f64 / self.runs as f64
    }
    fn success(&self) -> String {
        format!("{:.1}", self.share(self.successes))
    }
    fn timeout(&self) -> String {
        format!("{:.1}", self.share(self.timeouts))
    }
    fn collision(&self, decimals: usize) -> String {
        format!("{:.*}", decimals, self.share(self.collided.len()))
    }
    fn time(&self) -> String {
        format!("{:.2}", self.mean_time_success)
    }
    fn time_fail(&self) -> String {
        format!("{:.2}", self.mean_time_fail_at_limit)
    }
    fn score(&self) -> String {
        format!("{:.3}", self.mean_score)
    }
    /// ` (two runs, both in barn:197)`, ` (one run)` or nothing.
    fn collision_note(&self) -> String {
        let worlds: BTreeSet<&str> = self.collided.iter().map(String::as_str).collect();
        let n = self.collided.len();
        match (n, worlds.len()) {
            (0, _) => String::new(),
            (1, _) => " (one run)".into(),
            (2, 1) => format!(" (two runs, both in {})", self.collided[0]),
            (_, 1) => format!(" ({} runs, all in {})", number_word(n), self.collided[0]),
            _ => format!(" ({} runs, in {})", number_word(n), worlds.into_iter().collect::<Vec<_>>().join(", ")),
        }
    }
    /// The sentence after a table: `No run collided.` or how many did, method by method.
    fn collided_by_method(all: &[(&str, &Outcomes)]) -> String {
        if all.iter().all(|(_, o)| o.collided.is_empty()) {
            return "No run collided.".into();
        }
        let counts: Vec<String> = all.iter().map(|(name, o)| format!("{name} {}", o.collided.len())).collect();
        format!("Runs that collided: {}.", counts.join(", "))
    }
}

fn number_word(n: usize) -> String {
    const WORDS: [&str; 11] = ["no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten"];
    WORDS.get(n).map_or_else(|| n.to_string(), |w| w.to_string())
}

/// `15 000`: thousands separated by a space, as the README writes budgets.
fn grouped(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, ch) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(ch);
    }
    out
}

fn minutes(seconds: f64) -> String {
    format!("{:.1}", seconds / 60.0)
}

fn percent0(share: f64) -> String {
    format!("{:.0}", 100.0 * share)
}

fn times(runs: &[&Run]) -> Vec<RunTime> {
    runs.iter().map(|r| RunTime { world: r.world.clone(), success: r.success, time_s: r.time_s }).collect()
}

fn compared(a: &[&Run], b: &[&Run], a_path: &str) -> Result<Comparison, FiguresError> {
    compare(&times(a), &times(b), TIME_LIMIT_S, ALPHA)
        .map_err(|e| FiguresError::Data { path: a_path.to_string(), message: e.to_string() })
}

fn all(file: &RunFile) -> Vec<&Run> {
    file.runs.iter().collect()
}

/// Every block the README's published figures live in, derived from the files under `results`.
pub fn derive(results: &Path) -> Result<Vec<Block>, FiguresError> {
    let default_all = read_runs(results, files::DEFAULT_ALL)?;
    default_all.require_method(claims::DEFAULT)?;
    runs::check_barn_lines(results, files::DEFAULT_ALL_BARN, &default_all)?;
    let theta4 = read_runs(results, files::THETA4_ALL)?;
    theta4.require_method("theta4")?;
    let theta3 = read_runs(results, files::THETA3_ALL)?;
    theta3.require_method("theta3")?;
    // Every pass ran each (world, run) with Default's seed for it.
    theta3.paired_with(&default_all)?;
    let mut blocks = vec![default_dwa(&default_all)?, theta4_theta3(&default_all, &theta4, &theta3)?];
    blocks.extend(test_set(results, &files::IDEAL, &default_all)?);
    blocks.extend(jackal::blocks(results, &default_all, &theta3, &theta4)?);
    Ok(blocks)
}

/// The test-world tables and the quick study's path switching of one physics, Default's runs
/// taken from `default_all`.
fn test_set(results: &Path, set: &files::TestSet, default_all: &RunFile) -> Result<Vec<Block>, FiguresError> {
    let test = TestWorldRuns::read(results, set, default_all)?;
    let mut blocks = vec![apple_test(set.apple_block, &test)?];
    if let Some(files) = &set.baselines {
        let baselines = BaselineRuns::read(results, files, &test, default_all)?;
        let [table, cross] = files.blocks;
        blocks.push(baselines_test(table, results, files, &test, &baselines)?);
        blocks.push(baselines_cross(cross, &test, &baselines)?);
    }
    if let Some(quick) = &set.quick {
        blocks.push(quick_switching(quick, results)?);
    }
    Ok(blocks)
}

fn default_dwa(file: &RunFile) -> Result<Block, FiguresError> {
    let o = outcomes(&all(file));
    let recoveries = if o.recoveries == 0 {
        "no recovery ever ran".to_string()
    } else {
        format!("recoveries ran {} times", o.recoveries)
    };
    let mut b = Builder::new("default-dwa");
    b.from(&[&file.path])
        .text("\n`appl run --world barn:all --params default --physics ")
        .fig("physics", file.physics()?)
        .text(" --runs ")
        .fig("runs-per-world", file.runs_per_world()?)
        .text(" --seed 0` (")
        .fig("runs", o.runs)
        .text(" runs, default noise):\nsuccess **")
        .fig("success", o.success())
        .text(" %**, collision ")
        .fig("collision", o.collision(1))
        .text(" %, timeout ")
        .fig("timeout", o.timeout())
        .text(" %; mean traversal time of successful runs\n**")
        .fig("time", o.time())
        .text(" s**; mean BARN score **")
        .fig("score", o.score())
        .text("**; ")
        .fig("never-solved", o.never_solved)
        .text(" worlds never solved; ")
        .fig("recoveries", recoveries)
        .text(
            " (failures are\nrobots rotating in place before a gap they judge too costly, until the 100 s limit). Per-run lines:\n`docs/results/default-dwa-barn-all-10runs.jsonl` (BARN format: `…barn.txt`).\n",
        );
    Ok(b.build())
}

fn recovery_phrase(total: u64) -> String {
    if total == 0 { "no recovery".into() } else { format!("{total} recoveries") }
}

fn theta4_theta3(default: &RunFile, theta4: &RunFile, theta3: &RunFile) -> Result<Block, FiguresError> {
    let (o4, o3) = (outcomes(&all(theta4)), outcomes(&all(theta3)));
    // θ4 against θ1 run by run (same world, run index and seed).
    let pairs = theta4.paired_with(default)?;
    let both: Vec<&(&Run, &Run)> = pairs.iter().filter(|(a, b)| a.success && b.success).collect();
    let mean = |f: fn(&(&Run, &Run)) -> f64| both.iter().map(|p| f(p)).sum::<f64>() / both.len() as f64;
    let mut successes: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    for (a, b) in &pairs {
        let e = successes.entry(&a.world).or_default();
        e.0 += a.success as usize;
        e.1 += b.success as usize;
    }
    let fewer = successes.values().filter(|(a, b)| a < b).count();
    let more = successes.values().filter(|(a, b)| a > b).count();
    let mut b = Builder::new("theta4-theta3");
    b.from(&[&theta4.path])
        .text("\nθ4 (open_space), `appl run --world barn:all --params theta4 --physics ")
        .fig("theta4.physics", theta4.physics()?)
        .text(" --runs ")
        .fig("theta4.runs-per-world", theta4.runs_per_world()?)
        .text(" --seed 0 --json` (")
        .fig("theta4.runs", o4.runs)
        .text("\nruns): success ")
        .fig("theta4.success", o4.success())
        .text(" %, collision ")
        .fig("theta4.collision", o4.collision(2))
        .text(" %")
        .fig("theta4.collided-runs", o4.collision_note())
        .text(", timeout ")
        .fig("theta4.timeout", o4.timeout())
        .text(" %, mean time of\nsuccesses ")
        .fig("theta4.time", o4.time())
        .text(" s (")
        .fig("theta4.time-failures-at-limit", o4.time_fail())
        .text(" s with failures at 100 s), mean score ")
        .fig("theta4.score", o4.score())
        .text(", ")
        .fig("theta4.never-solved", o4.never_solved)
        .text(" worlds never solved,\n")
        .fig("theta4.recoveries", recovery_phrase(o4.recoveries))
        .text(". Faster where it gets through (")
        .from(&[&theta4.path, &default.path])
        .fig("theta4.both-finish.time", format!("{:.2}", mean(|(a, _)| a.time_s)))
        .text(" s against θ1's ")
        .fig("theta4.both-finish.theta1-time", format!("{:.2}", mean(|(_, b)| b.time_s)))
        .text(" s over the ")
        .fig("theta4.both-finish.runs", both.len())
        .text(" runs both\nfinish), stuck more often before gaps: fewer successes than θ1 in ")
        .fig("theta4.worlds-fewer-successes", fewer)
        .text(" worlds, more in ")
        .fig("theta4.worlds-more-successes", more)
        .text("\n(`docs/results/theta4-barn-all-10runs.jsonl`). θ3 (narrow_corridor),\n`appl run --world barn:all --params theta3 --physics ")
        .from(&[&theta3.path])
        .fig("theta3.physics", theta3.physics()?)
        .text(" --runs ")
        .fig("theta3.runs-per-world", theta3.runs_per_world()?)
        .text(" --seed 0 --json` (")
        .fig("theta3.runs", o3.runs)
        .text(" runs): success\n")
        .fig("theta3.success", o3.success())
        .text(" %, collision ")
        .fig("theta3.collision", o3.collision(2))
        .text(" %")
        .fig("theta3.collided-runs", o3.collision_note())
        .text(", timeout ")
        .fig("theta3.timeout", o3.timeout())
        .text(" %, mean time of successes ")
        .fig("theta3.time", o3.time())
        .text(" s (")
        .fig("theta3.time-failures-at-limit", o3.time_fail())
        .text(" s with\nfailures at 100 s), mean score ")
        .fig("theta3.score", o3.score())
        .text(", ")
        .fig("theta3.never-solved", o3.never_solved)
        .text(" worlds never solved, ")
        .fig("theta3.recoveries", recovery_phrase(o3.recoveries))
        .text(
            " — at 0.22 m/s it is\nslow everywhere and still times out before gaps (`docs/results/theta3-barn-all-10runs.jsonl`;\nits run 0 is exactly the earlier one-run pass).\n",
        );
    Ok(b.build())
}

/// A method's test-world runs and its model card, read and checked against Default's runs: the
/// method the card names, and Default's seed for each (world, run).
fn method_runs(
    root: &Path,
    runs: &str,
    model: &str,
    default_all: &RunFile,
) -> Result<(RunFile, runs::Json), FiguresError> {
    let (file, card) = (read_runs(root, runs)?, read_json(root, model)?);
    file.require_method(card.str("name")?)?;
    file.paired_with(default_all)?;
    Ok((file, card))
}

/// `file` ran exactly the worlds of `reference`.
fn same_worlds(file: &RunFile, reference: &RunFile) -> Result<(), FiguresError> {
    if file.worlds() != reference.worlds() {
        return Err(FiguresError::Data {
            path: file.path.clone(),
            message: format!("ran other worlds than {}", reference.path),
        });
    }
    Ok(())
}

/// The APPLE models' test-world runs, and Default DWA's runs in those worlds.
struct TestWorldRuns {
    default_path: String,
    default: Vec<Run>,
    apple_disc: (RunFile, runs::Json),
    apple_cont: (RunFile, runs::Json),
}

/// APPLI's and APPLR's test-world runs (the same worlds and runs as APPLE's).
struct BaselineRuns {
    appli: (RunFile, runs::Json),
    applr: (RunFile, runs::Json),
}

impl BaselineRuns {
    fn read(
        root: &Path,
        files: &files::Baselines,
        test: &TestWorldRuns,
        default_all: &RunFile,
    ) -> Result<Self, FiguresError> {
        let appli = method_runs(root, files.appli_runs, files.appli_model, default_all)?;
        let applr = method_runs(root, files.applr_runs, files.applr_model, default_all)?;
        for (file, _) in [&appli, &applr] {
            same_worlds(file, &test.apple_disc.0)?;
        }
        Ok(BaselineRuns { appli, applr })
    }
}

impl TestWorldRuns {
    fn read(root: &Path, set: &files::TestSet, default_all: &RunFile) -> Result<Self, FiguresError> {
        let method = |runs: &str, model: &str| method_runs(root, runs, model, default_all);
        let apple_disc = method(set.apple_disc_runs, set.apple_disc_model)?;
        let worlds: BTreeSet<String> = apple_disc.0.worlds().into_iter().map(str::to_string).collect();
        let per_world = apple_disc.0.runs_per_world()? as u64;
        // Default's rows cover the same runs as the methods' rows.
        let default =
            default_all.runs.iter().filter(|r| worlds.contains(&r.world) && r.run < per_world).cloned().collect();
        let test = TestWorldRuns {
            default_path: default_all.path.clone(),
            default,
            apple_disc,
            apple_cont: method(set.apple_cont_runs, set.apple_cont_model)?,
        };
        same_worlds(&test.apple_cont.0, &test.apple_disc.0)?;
        Ok(test)
    }
    fn default(&self) -> Vec<&Run> {
        self.default.iter().collect()
    }
}

/// `| 82.0 % | 18.0 % | 26.15 s | 39.44 s | 0.191 |`-style cells of a table row.
fn outcome_cells(b: &mut Builder, row: &str, o: &Outcomes, with_timeout: bool) {
    b.fig(&format!("{row}.success"), o.success()).text(" % | ");
    if with_timeout {
        b.fig(&format!("{row}.timeout"), o.timeout()).text(" % | ");
    }
    b.fig(&format!("{row}.time"), o.time())
        .text(" s | ")
        .fig(&format!("{row}.time-failures-at-limit"), o.time_fail())
        .text(" s | ")
        .fig(&format!("{row}.score"), o.score())
        .text(" |");
}

fn apple_test(name: &'static str, t: &TestWorldRuns) -> Result<Block, FiguresError> {
    let (disc, disc_card) = &t.apple_disc;
    let (cont, cont_card) = &t.apple_cont;
    let default = t.default();
    let (od, o1, o2) = (outcomes(&default), outcomes(&all(disc)), outcomes(&all(cont)));
    let mut b = Builder::new(name);
    b.text("\n| method | success | timeout | mean time, successes | mean time, failures = 100 s | mean score | training wall time | better / worse than Default |\n|---|---|---|---|---|---|---|---|\n| Default DWA (θ1) | ");
    b.from(&[&t.default_path]);
    outcome_cells(&mut b, "default", &od, true);
    b.text(" — | — |\n");
    for (row, label, file, card, o) in [
        ("disc", "APPLE (disc.), 3 levels", disc, disc_card, &o1),
        ("cont", "APPLE (cont.), continuous feedback", cont, cont_card, &o2),
    ] {
        b.text(&format!("| {label} | ")).from(&[&file.path]);
        outcome_cells(&mut b, row, o, true);
        b.text(" ").from(&[&card.path]).fig(&format!("{row}.wall-time"), minutes(card.f64("wall_s")?));
        let c = compared(&all(file), &default, &file.path)?;
        b.text(" min | ")
            .from(&[&file.path, &t.default_path])
            .fig(&format!("{row}.better"), percent0(c.better))
            .text(" % / ")
            .fig(&format!("{row}.worse"), percent0(c.worse))
            .text(" % |\n");
    }
    b.text("\n").from(&[&t.default_path, &disc.path, &cont.path]).fig(
        "collisions",
        Outcomes::collided_by_method(&[("Default DWA", &od), ("APPLE (disc.)", &o1), ("APPLE (cont.)", &o2)]),
    );
    Ok(b.build())
}

fn baselines_test(
    name: &'static str,
    root: &Path,
    files: &files::Baselines,
    t: &TestWorldRuns,
    baselines: &BaselineRuns,
) -> Result<Block, FiguresError> {
    let contexts = read_json(root, files.appli_contexts)?;
    let default = t.default();
    let od = outcomes(&default);
    let mut b = Builder::new(name);
    b.text("\n| method | budget | training wall time | success | mean time, successes | mean time, failures = 100 s | mean score | better / worse than Default |\n|---|---|---|---|---|---|---|---|\n| Default DWA (θ1) | — | — | ");
    b.from(&[&t.default_path]);
    outcome_cells(&mut b, "default", &od, false);
    b.text(" — |\n");
    let mut all_outcomes = vec![("Default DWA", od)];
    let rows: [(&str, &str, &(RunFile, runs::Json)); 4] = [
        ("appli", "APPLI", &baselines.appli),
        ("applr", "APPLR", &baselines.applr),
        ("disc", "APPLE (disc.), 3 levels", &t.apple_disc),
        ("cont", "APPLE (cont.), continuous", &t.apple_cont),
    ];
    for (row, label, (file, card)) in rows {
        let budget = grouped(card.u64("budget")?);
        b.text(&format!("| {label} | ")).from(&[&card.path]).fig(&format!("{row}.budget"), budget);
        match row {
            "appli" => {
                b.text(" context scans (")
                    .fig("appli.episodes", grouped(card.u64("progress.episodes")?))
                    .text(" episodes) | ")
                    .from(&[&contexts.path])
                    .fig("appli.collection-time", minutes(contexts.f64("collect_s")?))
                    .text(" min collection + ")
                    .fig("appli.fit-time", minutes(contexts.f64("fit_s")?))
                    .text(" min fit | ");
            }
            "applr" => {
                b.text(" steps (")
                    .fig("applr.episodes", grouped(card.u64("progress.episodes")?))
                    .text(" episodes) | ")
                    .fig("applr.wall-time", minutes(card.f64("wall_s")?))
                    .text(" min | ");
            }
            _ => {
                b.text(" feedback | ").fig(&format!("{row}.wall-time"), minutes(card.f64("wall_s")?)).text(" min | ");
            }
        }
        let o = outcomes(&all(file));
        b.from(&[&file.path]);
        outcome_cells(&mut b, row, &o, false);
        let c = compared(&all(file), &default, &file.path)?;
        b.text(" ")
            .from(&[&file.path, &t.default_path])
            .fig(&format!("{row}.better"), percent0(c.better))
            .text(" % / ")
            .fig(&format!("{row}.worse"), percent0(c.worse))
            .text(" % |\n");
        let short = match row {
            "disc" => "APPLE (disc.)",
            "cont" => "APPLE (cont.)",
            _ => label,
        };
        all_outcomes.push((short, o));
    }
    let classes = contexts.strings("classes")?;
    let per_class = contexts.f64s("final_epoch.holdout_per_class")?;
    let class_accuracy = |name: &str| -> Result<String, FiguresError> {
        let i = classes.iter().position(|c| c == name).ok_or_else(|| FiguresError::Field {
            path: contexts.path.clone(),
            field: "classes".into(),
            message: format!("has no `{name}`"),
        })?;
        let accuracy = per_class.get(i).ok_or_else(|| FiguresError::Field {
            path: contexts.path.clone(),
            field: "final_epoch.holdout_per_class".into(),
            message: format!("has no entry {i} (for `{name}`)"),
        })?;
        Ok(percent0(*accuracy))
    };
    let sources: Vec<&str> =
        std::iter::once(t.default_path.as_str()).chain(rows.iter().map(|(_, _, (f, _))| f.path.as_str())).collect();
    let outcome_refs: Vec<(&str, &Outcomes)> = all_outcomes.iter().map(|(l, o)| (*l, o)).collect();
    b.text("\n")
        .from(&sources)
        .fig("collisions", Outcomes::collided_by_method(&outcome_refs))
        .text(" APPLI's classifier reached ")
        .from(&[&contexts.path])
        .fig("appli.accuracy", format!("{:.1}", 100.0 * contexts.f64("final_epoch.holdout_accuracy")?))
        .text(" % accuracy on the scans of the 50 held-out\ntraining worlds (per context:");
    // Every context the model has, in class order, three to a line.
    for (i, name) in classes.iter().enumerate() {
        let gap = if i > 0 && i % 3 == 0 { "\n" } else { " " };
        let sep = if i > 0 { "," } else { "" };
        b.text(&format!("{sep}{gap}{name} ")).fig(&format!("appli.accuracy.{name}"), class_accuracy(name)?).text(" %");
    }
    b.text("); ")
        .fig("appli.confident-share", percent0(contexts.f64("final_epoch.holdout_confident_share")?))
        .text(" % of those scans clear the ")
        .from(&[&baselines.appli.1.path])
        .fig("appli.confidence-gate", baselines.appli.1.f64("hyper.confidence_threshold")?)
        .text(" confidence gate and ")
        .from(&[&contexts.path])
        .fig(
            "appli.confident-accuracy",
            format!("{:.1}", 100.0 * contexts.f64("final_epoch.holdout_confident_accuracy")?),
        )
        .text(" % of those are\nright");
    Ok(b.build())
}

fn baselines_cross(name: &'static str, t: &TestWorldRuns, baselines: &BaselineRuns) -> Result<Block, FiguresError> {
    let (cont, applr) = (&t.apple_cont.0, &baselines.applr.0);
    let (disc, appli) = (&t.apple_disc.0, &baselines.appli.0);
    let cont_vs_applr = compared(&all(cont), &all(applr), &cont.path)?;
    let disc_vs_appli = compared(&all(disc), &all(appli), &disc.path)?;
    let mut b = Builder::new(name);
    b.text("World by\nworld, APPLE (cont.) is significantly better than APPLR on ")
        .from(&[&cont.path, &applr.path])
        .fig("cont-vs-applr.better", percent0(cont_vs_applr.better))
        .text(" % of the test worlds and worse on\n")
        .fig("cont-vs-applr.worse", percent0(cont_vs_applr.worse))
        .text(" % (the paper: better on 29 %); APPLE (disc., 3 levels) beats APPLI on ")
        .from(&[&disc.path, &appli.path])
        .fig("disc-vs-appli.better", percent0(disc_vs_appli.better))
        .text(" % and loses on ")
        .fig("disc-vs-appli.worse", percent0(disc_vs_appli.worse))
        .text(" %.");
    Ok(b.build())
}

/// The quick study's test of "most losses come from path switching", re-run from its runs.
fn quick_switching(quick: &files::Quick, root: &Path) -> Result<Block, FiguresError> {
    let summary = read_json(root, quick.summary)?;
    let levels = summary.strings("plan.levels")?;
    let alpha = summary.f64("plan.alpha")?;
    let limit = summary.f64("plan.time_limit_s")?;
    let per_world = summary.u64("plan.runs")?;
    let test_worlds = summary.str("plan.test_worlds")?;
    let wanted: BTreeSet<&str> = test_worlds.split(',').map(str::trim).collect();
    let file = read_runs(root, quick.runs)?;
    let kept: Vec<&Run> = file.runs.iter().filter(|r| wanted.contains(r.world.as_str()) && r.run < per_world).collect();
    let default_worlds: BTreeSet<&str> =
        kept.iter().filter(|r| r.method == claims::DEFAULT).map(|r| r.world.as_str()).collect();
    if default_worlds != wanted {
        return Err(FiguresError::Field {
            path: summary.path.clone(),
            field: "plan.test_worlds".into(),
            message: format!("names worlds that {} has no Default DWA runs in", file.path),
        });
    }
    let by_method = |m: &str| -> Vec<&Run> { kept.iter().copied().filter(|r| r.method == m).collect() };
    let mut comparisons: BTreeMap<(String, String), Comparison> = BTreeMap::new();
    for (a, b) in claims::pairs(&levels) {
        let c = compare(&times(&by_method(&a)), &times(&by_method(&b)), limit, alpha)
            .map_err(|e| FiguresError::Data { path: file.path.clone(), message: format!("{a} against {b}: {e}") })?;
        comparisons.insert((a, b), c);
    }
    let get =
        |a: &str, b: &str| comparisons.get(&(a.to_string(), b.to_string())).cloned().filter(|c| !c.worlds.is_empty());
    // Mean switches per run of a method, in one world or all (None if a run lacks its count).
    let mean_switches = |m: &str, world: Option<&str>| -> Option<f64> {
        let counts: Option<Vec<u64>> = kept
            .iter()
            .filter(|r| r.method == m && world.is_none_or(|w| r.world == w))
            .map(|r| r.plan_switches)
            .collect();
        counts.filter(|c| !c.is_empty()).map(|c| c.iter().sum::<u64>() as f64 / c.len() as f64)
    };
    let switches = |m: &str, w: &str| mean_switches(m, Some(w));
    let checks = claims::check(&levels, &get, &switches);
    let claim = checks.iter().find(|c| c.id == "losses-from-path-switching").expect("claims::check checks every claim");
    let verdict = match claim.verdict {
        ClaimVerdict::Reproduced => "holds",
        ClaimVerdict::NotReproduced => "does not hold",
        ClaimVerdict::NotTested => "cannot be tested",
    };
    // As the claim counts them: every (APPLE variant, test world) pair, split by whether the
    // variant is significantly worse than Default there.
    let (mut in_losses, mut elsewhere) = (Vec::new(), Vec::new());
    for l in &levels {
        for m in [claims::disc(l), claims::cont(l)] {
            let Some(c) = get(&m, claims::DEFAULT) else { continue };
            for w in &c.worlds {
                let own = switches(&m, &w.world).ok_or_else(|| FiguresError::Data {
                    path: file.path.clone(),
                    message: format!("runs of {m} in {} lack `plan_switches`", w.world),
                })?;
                if w.verdict == Verdict::Worse { in_losses.push(own) } else { elsewhere.push(own) }
            }
        }
    }
    let mean = |v: &[f64]| if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 };
    let default_switches = mean_switches(claims::DEFAULT, None).ok_or_else(|| FiguresError::Data {
        path: file.path.clone(),
        message: "Default DWA's runs lack `plan_switches`".into(),
    })?;
    let mut b = Builder::new(quick.block);
    b.from(&[&file.path, &summary.path])
        .fig("verdict", verdict)
        .text("\n(APPLE's runs switch ")
        .fig("switches-in-losses", format!("{:.1}", mean(&in_losses)))
        .text(" times per run in their losses, ")
        .fig("switches-elsewhere", format!("{:.1}", mean(&elsewhere)))
        .text(" elsewhere, Default ")
        .fig("default-switches", format!("{default_switches:.1}"))
        .text(")");
    Ok(b.build())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_written_as_the_readme_writes_them() {
        assert_eq!(grouped(15_000), "15 000");
        assert_eq!(grouped(1_373), "1 373");
        assert_eq!(grouped(999), "999");
        assert_eq!(grouped(2_500_000), "2 500 000");
        assert_eq!(minutes(1820.4), "30.3");
        assert_eq!(percent0(0.36), "36");
        assert_eq!(number_word(3), "three");
    }

    fn run(world: &str, success: bool, collided: bool) -> Run {
        Run {
            world: world.into(),
            method: "theta4".into(),
            run: 0,
            seed: 1,
            success,
            collided,
            timeout: !success && !collided,
            time_s: if success { 20.0 } else { 100.0 },
            nav_metric: if success { 0.3 } else { 0.0 },
            recoveries: 0,
            plan_switches: None,
            physics: "ideal".into(),
            failure: None,
        }
    }

    #[test]
    fn collisions_are_counted_in_words_with_their_worlds() {
        let note = |runs: &[Run]| outcomes(&runs.iter().collect::<Vec<_>>()).collision_note();
        assert_eq!(note(&[run("barn:1", true, false)]), "");
        assert_eq!(note(&[run("barn:1", false, true), run("barn:2", true, false)]), " (one run)");
        assert_eq!(
            note(&[run("barn:197", false, true), run("barn:197", false, true)]),
            " (two runs, both in barn:197)"
        );
        assert_eq!(
            note(&[run("barn:1", false, true), run("barn:2", false, true), run("barn:2", false, true)]),
            " (three runs, in barn:1, barn:2)"
        );
    }

    #[test]
    fn outcomes_count_failures_at_the_limit_and_worlds_never_solved() {
        let runs = [run("barn:1", true, false), run("barn:1", false, false), run("barn:2", false, true)];
        let o = outcomes(&runs.iter().collect::<Vec<_>>());
        assert_eq!((o.success(), o.timeout(), o.collision(2)), ("33.3".into(), "33.3".into(), "33.33".into()));
        assert_eq!((o.time(), o.time_fail(), o.never_solved), ("20.00".into(), "73.33".into(), 1));
    }

    fn committed() -> (std::path::PathBuf, String) {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
        (root.join("docs/results"), readme)
    }

    #[test]
    fn the_committed_readme_is_what_the_committed_results_give_word_for_word() {
        let (results, readme) = committed();
        let blocks = derive(&results).unwrap();
        for block in &blocks {
            // The check finds where a figure ends by the words after it: two figures may not touch.
            for pair in block.pieces.windows(2) {
                assert!(!matches!(pair, [Piece::Figure(_), Piece::Figure(_)]), "{}: adjacent figures", block.name);
            }
        }
        // Rewriting changes nothing: not even the line breaks differ.
        let (rewritten, changed) = rewrite("README.md", &readme, &blocks).unwrap();
        assert_eq!(changed, Vec::<String>::new());
        assert!(rewritten == readme);
    }
}
