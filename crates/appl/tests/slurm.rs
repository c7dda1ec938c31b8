//! `appl reproduce --slurm` against a real Slurm. The test starts munged, slurmctld and slurmd
//! on this machine (one node, 2 CPUs, a slurm.conf it writes into a temporary directory, ports
//! of its own), submits a tiny study through `--slurm`, waits for it, and checks that it equals
//! the same study run locally: the same runs.jsonl lines (in any order), byte-identical models,
//! the same report from its test-run tables on, the same statistics. Then it resumes: a second
//! submission with nothing left submits only the report job, and one after losing runs submits
//! only the shards that lost them.
//!
//! Needs Debian's `slurm-wlm` and `munge` and root (slurmd runs jobs as their user). Without
//! them it says why and passes — except under `APPL_REQUIRE_SLURM=1` (set by `.ci/run`, which
//! installs them), where it fails.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The tiny study: 4 models (disc. and cont. APPLE at 2 levels, APPLI, APPLR), 5 methods × 1
/// world × 2 runs.
const PLAN: [&str; 14] = [
    "--levels",
    "2",
    "--apple-budget",
    "60",
    "--appli-budget",
    "200",
    "--applr-budget",
    "60",
    "--worlds",
    // Default's fastest world (every run under 18 s): the test's time goes to Slurm, not driving.
    "barn:42",
    "--runs",
    "2",
    "--seed",
    "3",
];

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// `program` on PATH, or in /usr/sbin or /sbin where Debian puts the daemons.
fn program(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain([PathBuf::from("/usr/sbin"), PathBuf::from("/sbin")])
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

fn found(name: &str) -> bool {
    program(name).is_some()
}

/// Why this machine cannot run the test, if it cannot.
fn missing() -> Option<String> {
    for p in ["munged", "slurmctld", "slurmd", "sbatch", "sinfo", "squeue"] {
        if !found(p) {
            return Some(format!("{p} is not installed (Debian: apt-get install slurm-wlm munge)"));
        }
    }
    let uid = Command::new("id").arg("-u").output().map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    if uid.as_deref().ok() != Some("0") {
        return Some("slurmd must run as root".into());
    }
    None
}

/// A one-node Slurm cluster on this machine, stopped when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    daemons: Vec<Child>,
}

impl Cluster {
    fn start() -> Cluster {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("appl-slurm-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        for d in ["munge", "state", "spool", "log"] {
            std::fs::create_dir_all(dir.join(d)).unwrap();
            std::fs::set_permissions(dir.join(d), std::fs::Permissions::from_mode(0o700)).unwrap();
        }
        let mut key = vec![0u8; 1024];
        {
            use std::io::Read;
            std::fs::File::open("/dev/urandom").unwrap().read_exact(&mut key).unwrap();
        }
        let key_file = dir.join("munge/munge.key");
        std::fs::write(&key_file, &key).unwrap();
        std::fs::set_permissions(&key_file, std::fs::Permissions::from_mode(0o600)).unwrap();
        let host = Command::new("uname").arg("-n").output().unwrap();
        let host = String::from_utf8_lossy(&host.stdout).trim().split('.').next().unwrap().to_string();
        // Ports of our own, so a cluster already on this machine (or a parallel run) is untouched.
        let port = 20_000 + 2 * (std::process::id() % 10_000);
        let d = dir.display();
        let conf = dir.join("slurm.conf");
        std::fs::write(
            &conf,
            format!(
                "ClusterName=appltest\nSlurmctldHost={host}(127.0.0.1)\nSlurmctldPort={port}\nSlurmdPort={}\n\
                 AuthType=auth/munge\nAuthInfo=socket={d}/munge/munge.socket\nCredType=cred/munge\n\
                 SlurmUser=root\nSlurmdUser=root\nStateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\n\
                 SlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\n\
                 SlurmctldLogFile={d}/log/slurmctld.log\nSlurmdLogFile={d}/log/slurmd.log\n\
                 ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nJobAcctGatherType=jobacct_gather/none\n\
                 AccountingStorageType=accounting_storage/none\nJobCompType=jobcomp/none\n\
                 SchedulerType=sched/builtin\nSchedulerParameters=sched_interval=1\nSelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\n\
                 MpiDefault=none\nReturnToService=2\n\
                 NodeName={host} NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN\n\
                 PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n",
                port + 1
            ),
        )
        .unwrap();
        let spawn = |name: &str, args: &[String]| {
            Command::new(program(name).unwrap_or_else(|| PathBuf::from(name)))
                .args(args)
                .env("SLURM_CONF", &conf)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap_or_else(|e| panic!("cannot start {name}: {e}"))
        };
        let mut cluster = Cluster { dir: dir.clone(), conf: conf.clone(), daemons: Vec::new() };
        let s = |p: &str| format!("{d}/{p}");
        cluster.daemons.push(spawn(
            "munged",
            &[
                "--foreground".into(),
                "--force".into(),
                format!("--socket={}", s("munge/munge.socket")),
                format!("--key-file={}", s("munge/munge.key")),
                format!("--log-file={}", s("log/munged.log")),
                format!("--pid-file={}", s("munge/munged.pid")),
                format!("--seed-file={}", s("munge/seed")),
            ],
        ));
        cluster.wait_for(|| dir.join("munge/munge.socket").exists(), "munged's socket");
        let conf_arg = conf.display().to_string();
        cluster.daemons.push(spawn("slurmctld", &["-D".into(), "-f".into(), conf_arg.clone()]));
        cluster.daemons.push(spawn("slurmd", &["-D".into(), "-f".into(), conf_arg]));
        cluster.wait_for(
            || {
                let o = cluster.slurm("sinfo", &["-h", "-o", "%t"]);
                String::from_utf8_lossy(&o.stdout).trim() == "idle"
            },
            "the node to be idle",
        );
        cluster
    }

    fn slurm(&self, program: &str, args: &[&str]) -> Output {
        Command::new(program).args(args).env("SLURM_CONF", &self.conf).output().unwrap()
    }

    fn wait_for(&self, ready: impl Fn() -> bool, what: &str) {
        let start = Instant::now();
        while !ready() {
            if start.elapsed() > Duration::from_secs(60) {
                panic!("timed out waiting for {what}; logs:\n{}", self.logs());
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    fn logs(&self) -> String {
        let mut s = String::new();
        for f in ["munged.log", "slurmctld.log", "slurmd.log"] {
            let text = std::fs::read_to_string(self.dir.join("log").join(f)).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(30).collect();
            s += &format!("== {f}\n{}\n", tail.into_iter().rev().collect::<Vec<_>>().join("\n"));
        }
        s
    }

    /// `appl reproduce PLAN --out OUT EXTRA`, with this cluster's configuration.
    fn appl(&self, out: &Path, extra: &[&str]) -> Output {
        let mut child = Command::new(env!("CARGO_BIN_EXE_appl"))
            .arg("reproduce")
            .args(PLAN)
            .arg("--out")
            .arg(out)
            .args(extra)
            .env("SLURM_CONF", &self.conf)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let start = Instant::now();
        while child.try_wait().unwrap().is_none() {
            if start.elapsed() > Duration::from_secs(900) {
                let _ = child.kill();
                let queue = self.slurm("squeue", &[]);
                panic!("appl reproduce {extra:?} ran over 15 min; queue:\n{}\n{}", text(&queue), self.logs());
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        eprintln!("appl reproduce {extra:?}: {:.1} s", start.elapsed().as_secs_f64());
        child.wait_with_output().unwrap()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for d in self.daemons.iter_mut().rev() {
            let _ = d.kill();
            let _ = d.wait();
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn sorted_lines(path: &Path) -> Vec<String> {
    let mut lines: Vec<String> = std::fs::read_to_string(path).unwrap().lines().map(String::from).collect();
    lines.sort();
    lines
}

/// The report from its test-run table on (above it: wall times and which invocation trained).
fn results_part(dir: &Path) -> String {
    let r = std::fs::read_to_string(dir.join("report.md")).unwrap();
    r.split_once("## Test runs").map(|(_, rest)| rest.to_string()).unwrap_or_else(|| panic!("{r}"))
}

fn statistics(dir: &Path) -> serde_json::Value {
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    serde_json::json!({"plan": s["plan"], "methods": s["methods"], "comparisons": s["comparisons"], "claims": s["claims"]})
}

#[test]
fn a_study_through_slurm_equals_the_local_study_and_resumes() {
    if let Some(why) = missing() {
        assert!(std::env::var_os("APPL_REQUIRE_SLURM").is_none(), "APPL_REQUIRE_SLURM is set but {why}");
        eprintln!("skipping the Slurm test: {why}");
        return;
    }
    let cluster = Cluster::start();
    let slurm_dir = cluster.dir.join("study-slurm");
    let local_dir = cluster.dir.join("study-local");
    let submit = ["--slurm", "--cpus-per-task", "1", "--shards", "3", "--partition", "debug", "--wait"];

    // A dry run prints the six scripts and submits nothing.
    let o = cluster.appl(&slurm_dir, &["--slurm", "--cpus-per-task", "1", "--shards", "3", "--dry-run"]);
    assert!(o.status.success(), "{}", text(&o));
    let listing = String::from_utf8_lossy(&o.stdout);
    assert_eq!(listing.matches("#!/bin/bash").count(), 6, "{listing}");
    assert!(listing.contains("#SBATCH --array=0-2"), "{listing}");
    assert!(!slurm_dir.exists(), "a dry run writes nothing");
    assert_eq!(String::from_utf8_lossy(&cluster.slurm("squeue", &["-h"]).stdout).trim(), "");

    let o = cluster.appl(&slurm_dir, &submit);
    assert!(o.status.success(), "{}\n{}", text(&o), cluster.logs());
    let out = text(&o);
    assert!(out.contains("as 6 Slurm jobs: 4 of 4 models to train, 10 test runs missing"), "{out}");
    assert!(out.contains("done: report"), "{out}");
    assert!(!slurm_dir.join("slurm/shards").exists(), "the report job merged and removed the shards");

    let o = cluster.appl(&local_dir, &["--threads", "1"]);
    assert!(o.status.success(), "{}", text(&o));

    let runs = sorted_lines(&local_dir.join("runs.jsonl"));
    assert_eq!(runs.len(), 10);
    assert_eq!(sorted_lines(&slurm_dir.join("runs.jsonl")), runs);
    for m in ["apple-disc-l2", "apple-cont-l2", "appli", "applr"] {
        let weights = |d: &Path| std::fs::read(d.join("models").join(m).join("model.safetensors")).unwrap();
        assert!(weights(&slurm_dir) == weights(&local_dir), "{m}: the Slurm job trained other weights");
    }
    assert_eq!(results_part(&slurm_dir), results_part(&local_dir));
    assert_eq!(statistics(&slurm_dir), statistics(&local_dir));

    // Submitting again: nothing to train or run, only the report job.
    let o = cluster.appl(&slurm_dir, &submit);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("as 1 Slurm jobs: 0 of 4 models to train, 0 test runs missing"), "{}", text(&o));
    assert_eq!(sorted_lines(&slurm_dir.join("runs.jsonl")), runs);

    // Runs lost (runs.jsonl cut to its first 4 lines): only the shards holding them run again.
    let kept: Vec<String> =
        std::fs::read_to_string(slurm_dir.join("runs.jsonl")).unwrap().lines().take(4).map(String::from).collect();
    std::fs::write(slurm_dir.join("runs.jsonl"), kept.join("\n") + "\n").unwrap();
    let o = cluster.appl(&slurm_dir, &submit);
    assert!(o.status.success(), "{}\n{}", text(&o), cluster.logs());
    assert!(text(&o).contains("as 2 Slurm jobs: 0 of 4 models to train, 6 test runs missing"), "{}", text(&o));
    assert_eq!(sorted_lines(&slurm_dir.join("runs.jsonl")), runs);
    assert_eq!(results_part(&slurm_dir), results_part(&local_dir));

    // A failing job cancels the jobs that wait for it, and --wait says so and fails. Here a
    // file stands where one model's directory must be created.
    let failing = cluster.dir.join("study-failing");
    std::fs::create_dir_all(failing.join("models")).unwrap();
    std::fs::write(failing.join("models/apple-disc-l2"), "not a directory").unwrap();
    let o = cluster.appl(&failing, &submit);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("ended CANCELLED: a job it waits for failed"), "{}", text(&o));
    assert!(!failing.join("report.md").exists());
    // Its other training jobs were not waiting for anything: cancel them before the cluster stops.
    let ids = std::fs::read_to_string(failing.join("slurm/submitted")).unwrap();
    let ids: Vec<&str> = ids.lines().collect();
    assert_eq!(ids.len(), 6, "{ids:?}");
    cluster.slurm("scancel", &ids);
    cluster.wait_for(
        || String::from_utf8_lossy(&cluster.slurm("squeue", &["-h"]).stdout).trim().is_empty(),
        "an empty queue",
    );
}
