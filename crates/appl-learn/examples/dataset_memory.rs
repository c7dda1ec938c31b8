//! Peak resident memory of a paper-budget dataset: fills a `Dataset` with N samples of real
//! BARN-like scans (default 2.5 M, the paper's budget) and prints the process's peak RSS.
//! `cargo run --release -p appl-learn --example dataset_memory [N]`
//!
//! With a directory, the samples go the way an exact resume takes them instead: written as a
//! checkpoint's dataset chunks (ten, as `--checkpoint-every` a tenth of the budget writes them),
//! then read back into a `Dataset` — the chunks' size on disk, the time of each half, and the
//! peak RSS of the whole.
//! `cargo run --release -p appl-learn --example dataset_memory 2500000 /tmp/chunks`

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

fn sample_at(i: usize, sample: &mut Sample) {
    for (b, r) in sample.obs.ranges_mm.iter_mut().enumerate() {
        *r = ((i * 31 + b * 7) % 5001) as u16;
    }
    sample.action = Action::Set((i % 7) as u16);
}

fn through_checkpoint(n: usize, dir: &std::path::Path) {
    use appl_learn::chunks::{ChunkWriter, Chunks};
    let card = dir.join("model.json");
    let start = std::time::Instant::now();
    let mut sample = Sample {
        obs: CompactObservation { ranges_mm: vec![0; BEAMS], goal_direction: 0.0 },
        action: Action::Set(0),
        value: 0.0,
        level: 0,
    };
    let per_chunk = n.div_ceil(10);
    let mut chunks = Vec::new();
    for c in 0..n.div_ceil(per_chunk) {
        let mut w = ChunkWriter::create(&card, "dataset", c + 1).expect("a chunk file");
        for i in c * per_chunk..((c + 1) * per_chunk).min(n) {
            sample_at(i, &mut sample);
            w.append(std::slice::from_ref(&sample)).expect("written");
        }
        chunks.push(w.seal().expect("sealed"));
    }
    let written = start.elapsed().as_secs_f64();
    let bytes: u64 = chunks.iter().map(|c| c.bytes).sum();
    let after_write = peak_rss_kib();
    let start = std::time::Instant::now();
    let mut d = Dataset::new(BEAMS, n);
    for s in Chunks::<Sample>::open(dir, &chunks) {
        d.push(&s.expect("a valid chunk"));
    }
    let read = start.elapsed().as_secs_f64();
    assert_eq!(d.len(), n);
    let gib = |b: f64| b / (1u64 << 30) as f64;
    println!(
        "{n} samples through {} chunks: {:.2} GiB on disk ({} B a sample), written in {written:.1} s, read back in {read:.1} s; dataset {:.2} GiB; peak RSS {:.2} GiB (after writing {:.1} MiB)",
        chunks.len(),
        gib(bytes as f64),
        bytes / n as u64,
        gib(d.bytes() as f64),
        gib(peak_rss_kib() as f64 * 1024.0),
        after_write as f64 / 1024.0
    );
}

fn main() {
    let n: usize = std::env::args().nth(1).map_or(2_500_000, |s| s.parse().expect("a sample count"));
    if let Some(dir) = std::env::args().nth(2) {
        return through_checkpoint(n, std::path::Path::new(&dir));
    }
    let before = peak_rss_kib();
    let mut d = Dataset::new(BEAMS, n);
    let mut sample = Sample {
        obs: CompactObservation { ranges_mm: vec![0; BEAMS], goal_direction: 0.0 },
        action: Action::Set(0),
        value: 0.0,
        level: 0,
    };
    for i in 0..n {
        sample_at(i, &mut sample);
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
