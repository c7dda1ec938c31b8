//! `appl`: the command line. Thin wiring over the library crates; all I/O lives here.

mod baselines;
mod bench;
mod commands;
mod compare;
mod curve;
mod episodes;
mod fidelity;
mod figures;
mod files;
mod reproduce;
#[cfg(feature = "ros")]
mod ros;
mod run;
mod teach;
mod train;

use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// appl: adaptive planner parameter learning from evaluative feedback, on a fast BARN Jackal
/// simulator. Without a subcommand it runs the main job on built-in defaults: `appl reproduce
/// --profile quick`, the paper's simulated study in about 15 minutes, into
/// `appl-results/reproduce-quick/`.
#[derive(Parser)]
#[command(name = "appl", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Drive the Jackal through a world with the reference path follower, draw it, print the outcome.
    Simulate(commands::SimulateArgs),
    /// Drive the navigation stack (move_base + navfn + DWA) with a parameter set over worlds × runs.
    Run(run::RunArgs),
    /// Train a parameter policy on the BARN training worlds: APPLE from (simulated) evaluative
    /// feedback, or the baselines APPLI and APPLR.
    Train(train::TrainArgs),
    /// Teach the planner live in the browser: watch the Jackal, press for "bad job" (or "good
    /// job"); APPLE learns online, then deploys against Default.
    Teach(teach::TeachArgs),
    /// List the 8 APPLE parameters (ROS names, units, ranges, what each trades off) and the library θ1…θ7.
    Params {
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Inspect and export worlds.
    #[command(subcommand)]
    Worlds(commands::WorldsCommand),
    /// Print one laser scan taken from a given laser pose.
    Scan(commands::ScanArgs),
    /// Draw a world (and a driven trace) as PNG or SVG.
    Render(commands::RenderArgs),
    /// Reproduce the paper's simulated study: train every APPLE variant and the baselines, run
    /// them on the test worlds, test world by world, draw Fig. 3 and check the paper's claims.
    Reproduce(reproduce::ReproduceArgs),
    /// Compare a method's runs with a baseline's, world by world (Welch t-tests on traversal time).
    Compare(compare::CompareArgs),
    /// Measure the simulator's hot paths (single-threaded, release build).
    Bench(bench::BenchArgs),
    /// Re-derive the README's published figures from the committed result files (`docs/results`),
    /// print each with its source; `--check README.md` fails naming every figure it gets wrong.
    Figures(figures::FiguresArgs),
    /// Compare the fast navigation tier with the faithful one: the same jobs and seeds in both,
    /// a table per parameter set of success, collision, time and plan switches with paired tests.
    Fidelity(fidelity::FidelityArgs),
    /// APPLE on a ROS 1 graph: `sim` serves appl's simulated Jackal as the Jackal's topics and
    /// dynamic_reconfigure servers, `deploy` applies a model's θ to move_base at 1 Hz.
    #[cfg(feature = "ros")]
    #[command(subcommand)]
    Ros(ros::RosCommand),
}

fn main() {
    // Network work runs on one thread per worker (multi-threaded small matrix products are
    // slower on few cores); candle reads this variable. Worker pools set their sizes explicitly.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        // SAFETY: no other thread exists yet.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
    }
    let cli = Cli::parse();
    // A closed stdout (`appl run … | head -1`) ends the process quietly, as it does any Unix
    // filter, instead of every `println!` panicking on EPIPE. Not for the teaching server: its
    // sockets are written with writev, which would raise SIGPIPE when a browser goes away.
    #[cfg(unix)]
    if !matches!(cli.command, Some(Command::Teach(_))) {
        // SAFETY: no other thread exists yet, and SIG_DFL is a valid disposition for SIGPIPE.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    let result = match cli.command {
        None => commands::main_job(),
        Some(Command::Reproduce(args)) => reproduce::reproduce(&args),
        Some(Command::Simulate(args)) => commands::simulate(&args),
        Some(Command::Run(args)) => run::run(&args),
        Some(Command::Train(args)) => train::train(&args),
        Some(Command::Teach(args)) => teach::teach(&args),
        Some(Command::Worlds(cmd)) => commands::worlds(cmd),
        Some(Command::Params { json }) => commands::params(json),
        Some(Command::Scan(args)) => commands::scan(&args),
        Some(Command::Render(args)) => commands::render(&args),
        Some(Command::Bench(args)) => bench::run(&args),
        Some(Command::Compare(args)) => compare::run(&args),
        Some(Command::Figures(args)) => figures::run(&args),
        Some(Command::Fidelity(args)) => fidelity::run(&args),
        #[cfg(feature = "ros")]
        Some(Command::Ros(cmd)) => ros::run(&cmd),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

/// What a model card or a sample log records as the code that made it: the crate's version and
/// the commit it was built from.
fn code_version() -> String {
    format!("{} ({})", env!("CARGO_PKG_VERSION"), env!("APPL_GIT_REV"))
}

/// Where the default job writes.
fn default_results_dir() -> PathBuf {
    PathBuf::from("appl-results")
}
