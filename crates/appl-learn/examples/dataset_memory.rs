//! Peak resident memory of a paper-budget dataset: fills a `Dataset` with N samples of real
//! BARN-like scans (default 2.5 M, the paper's budget) and prints the process's peak RSS.
//! `cargo run --release -p appl-learn --example dataset_memory [N]`

use appl_learn::dataset::{Action, Dataset, Sample};
use appl_learn::observation::{BEAMS, CompactObservation};

fn peak_rss_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

fn main() {
    let n: usize = std::env::args().nth(1).map_or(2_500_000, |s| s.parse().expect("a sample count"));
    let before = peak_rss_kib();
    let mut d = Dataset::new(BEAMS, n);
    let mut sample = Sample {
        obs: CompactObservation { ranges_mm: vec![0; BEAMS], goal_direction: 0.0 },
        action: Action::Set(0),
        value: 0.0,
        level: 0,
    };
    for i in 0..n {
        for (b, r) in sample.obs.ranges_mm.iter_mut().enumerate() {
            *r = ((i * 31 + b * 7) % 5001) as u16;
        }
        sample.action = Action::Set((i % 7) as u16);
        d.push(&sample);
    }
    let peak = peak_rss_kib();
    println!(
        "{n} samples: dataset {:.2} GiB, peak RSS {:.2} GiB (process before filling {:.1} MiB)",
        d.bytes() as f64 / (1u64 << 30) as f64,
        peak as f64 / (1u64 << 20) as f64,
        before as f64 / 1024.0
    );
}
