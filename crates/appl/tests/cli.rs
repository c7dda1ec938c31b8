//! The command line as a user drives it: real processes, real files.

use std::process::{Command, Output};

fn appl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_appl")).args(args).output().expect("appl runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("appl-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Independent reference: the first intersection of a ray with any cylinder, by the quadratic
/// formula over every cylinder (no index, no fan).
fn reference_range(obstacles: &[(f64, f64)], o: (f64, f64), a: f64, min: f64, max: f64) -> Option<f64> {
    let (dx, dy) = (a.cos(), a.sin());
    let mut best: Option<f64> = None;
    for &(cx, cy) in obstacles {
        let (fx, fy) = (o.0 - cx, o.1 - cy);
        let b = fx * dx + fy * dy;
        let c = fx * fx + fy * fy - 0.075 * 0.075;
        let disc = b * b - c;
        if disc < 0.0 {
            continue;
        }
        let t = -b - disc.sqrt();
        if t >= min && t <= max && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    }
    best
}

#[test]
fn scan_json_matches_an_independent_ray_caster() {
    let world = appl_world::World::barn(17).unwrap();
    let obstacles: Vec<(f64, f64)> = world.obstacles.iter().map(|c| (c.x, c.y)).collect();
    for pose in [(-2.25, 3.0, 1.5), (-1.2, 6.7, 0.4), (-3.0, 8.0, -2.0), (-2.0, 11.0, 3.0)] {
        let arg = format!("{},{},{}", pose.0, pose.1, pose.2);
        let out = appl(&["scan", "--world", "barn:17", "--pose", &arg, "--noise", "off", "--json"]);
        assert!(out.status.success(), "{}", stderr(&out));
        let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
        let ranges = v["ranges"].as_array().unwrap();
        assert_eq!(ranges.len(), 720);
        for (i, r) in ranges.iter().enumerate() {
            // Beam i as Gazebo spaces it.
            let a = pose.2 + -2.35619 + i as f64 * (4.71238 / 719.0);
            let expected = reference_range(&obstacles, (pose.0, pose.1), a, 0.1, 30.0);
            match (r.as_f64(), expected) {
                (Some(got), Some(want)) => assert!((got - want).abs() < 1e-5, "beam {i}: {got} vs {want}"),
                (None, None) => {}
                other => panic!("beam {i} at {pose:?}: {other:?}"),
            }
        }
    }
}

#[test]
fn worlds_stats_json_has_one_object_per_world_with_the_five_metrics() {
    let out = appl(&["worlds", "stats", "barn:test", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let lines: Vec<serde_json::Value> = stdout(&out).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 50);
    assert_eq!(lines[0]["world"], "barn:0");
    for key in
        ["distance_to_closest_obstacle", "average_visibility", "dispersion", "characteristic_dimension", "tortuosity"]
    {
        assert!(lines.iter().all(|l| l[key].is_number()), "{key}");
    }
    let generated = appl(&["worlds", "stats", "ca:0..3", "--json"]);
    assert_eq!(stdout(&generated).lines().count(), 3);
}

#[test]
fn simulate_is_deterministic_and_render_draws_its_trace() {
    let dir = temp_dir("simulate");
    let trace = dir.join("t.json");
    let run = |seed: &str| {
        let out =
            appl(&["simulate", "--world", "barn:42", "--seed", seed, "--json", "--trace", trace.to_str().unwrap()]);
        assert!(out.status.success(), "{}", stderr(&out));
        stdout(&out)
    };
    let a = run("3");
    assert_eq!(a, run("3"));
    assert_ne!(a, run("4"));
    let record: serde_json::Value = serde_json::from_str(&a).unwrap();
    for key in ["success", "collided", "timeout", "time_s", "path_length_m", "nav_metric"] {
        assert!(!record[key].is_null(), "{key}");
    }
    for ext in ["png", "svg"] {
        let img = dir.join(format!("w.{ext}"));
        let out =
            appl(&["render", "--world", "barn:42", "--trace", trace.to_str().unwrap(), "--out", img.to_str().unwrap()]);
        assert!(out.status.success(), "{}", stderr(&out));
        assert!(std::fs::metadata(&img).unwrap().len() > 10_000);
    }
    // The drawing holds the trace: one line (the driven colour, #D62728) through every sample,
    // labelled with the method that drove.
    let t: serde_json::Value = serde_json::from_slice(&std::fs::read(&trace).unwrap()).unwrap();
    let samples = t["samples"].as_array().unwrap().len();
    let svg = std::fs::read_to_string(dir.join("w.svg")).unwrap();
    let driven: Vec<usize> = svg
        .split("<polyline")
        .skip(1)
        .filter(|e| e.contains("stroke=\"#D62728\""))
        .map(|e| e.split("points=\"").nth(1).unwrap().split('"').next().unwrap().split_whitespace().count())
        .collect();
    assert!(samples > 100 && driven.contains(&samples), "{driven:?} vs {samples} samples");
    assert!(svg.contains(&format!("driven ({})", t["method"].as_str().unwrap())));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_is_a_clear_error_not_a_panic() {
    let dir = temp_dir("bad");
    let bad_npy = dir.join("broken.npy");
    std::fs::write(&bad_npy, b"\x93NUMPY\x01\x00garbage").unwrap();
    let bad_trace = dir.join("trace.json");
    std::fs::write(&bad_trace, b"{ not json").unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["scan".into(), "--world".into(), "mars:1".into(), "--pose".into(), "0,0,0".into()], "unknown world spec"),
        (vec!["scan".into(), "--world".into(), "barn:300".into(), "--pose".into(), "0,0,0".into()], "does not exist"),
        (vec!["scan".into(), "--world".into(), "barn:1".into(), "--pose".into(), "0,NaN,0".into()], "Y = `NaN`"),
        (
            vec!["scan".into(), "--world".into(), bad_npy.display().to_string(), "--pose".into(), "0,0,0".into()],
            "broken.npy",
        ),
        (vec!["worlds".into(), "stats".into(), "barn:7..3".into()], "empty range"),
        (
            vec![
                "render".into(),
                "--world".into(),
                "barn:1".into(),
                "--trace".into(),
                bad_trace.display().to_string(),
                "--out".into(),
                dir.join("x.png").display().to_string(),
            ],
            "not a valid trace",
        ),
        (vec!["render".into(), "--world".into(), "barn:1".into(), "--out".into(), "x.gif".into()], ".png or .svg"),
        (vec!["simulate".into(), "--world".into(), "barn:1".into(), "--speed=-1".into()], "--speed"),
    ];
    for (args, needle) in cases {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = appl(&refs);
        let err = stderr(&out);
        assert!(!out.status.success(), "{args:?} should fail");
        assert!(err.contains(needle), "{args:?}: stderr was {err}");
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    }
    assert!(!dir.join("x.png").exists(), "no output on failure");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn exported_worlds_load_back_as_files() {
    let dir = temp_dir("export");
    let out = appl(&["worlds", "export", "ca:5,barn:9", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let back = appl(&["worlds", "stats", dir.join("grid_1.npy").to_str().unwrap(), "--json"]);
    assert!(back.status.success(), "{}", stderr(&back));
    let original = appl(&["worlds", "stats", "barn:9", "--json"]);
    let a: serde_json::Value = serde_json::from_str(stdout(&back).trim()).unwrap();
    let b: serde_json::Value = serde_json::from_str(stdout(&original).trim()).unwrap();
    assert_eq!(a["cylinders"], b["cylinders"]);
    assert_eq!(a["occupied_fraction"], b["occupied_fraction"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn run_records_its_physics_and_ideal_physics_replays_the_published_runs() {
    let first = |physics: &str| -> serde_json::Value {
        let out = appl(&["run", "--world", "barn:0", "--runs", "1", "--json", "--physics", physics]);
        assert!(out.status.success(), "{}", stderr(&out));
        serde_json::from_str(stdout(&out).lines().next().unwrap()).unwrap()
    };
    let ideal = first("ideal");
    assert_eq!(ideal["physics"], "ideal");
    // docs/results/default-dwa-barn-all-10runs.jsonl, barn:0 run 0.
    assert_eq!((ideal["time_s"].as_f64(), ideal["plans"].as_u64()), (Some(33.245), Some(670)));
    let jackal = first("jackal");
    assert_eq!(jackal["physics"], "jackal");
    assert_eq!(jackal["seed"], ideal["seed"]);
    assert_ne!(jackal["time_s"], ideal["time_s"]);
    let out = appl(&["run", "--world", "barn:0", "--physics", "gazebo"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--physics"), "{}", stderr(&out));
}

#[test]
fn run_prints_one_json_line_per_run_identical_for_any_thread_count() {
    let dir = temp_dir("run");
    let barn = dir.join("barn.txt");
    let run = |threads: &str| {
        let out = appl(&[
            "run",
            "--world",
            "barn:1,barn:5",
            "--params",
            "default",
            "--runs",
            "2",
            "--seed",
            "4",
            "--json",
            "--threads",
            threads,
            "--barn-out",
            barn.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        stdout(&out)
    };
    let one = run("1");
    assert_eq!(one, run("2"), "results must not depend on the thread count");
    let lines: Vec<serde_json::Value> = one.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 5, "4 runs and a summary");
    for l in &lines[..4] {
        for key in
            ["world", "method", "seed", "success", "collided", "timeout", "time_s", "path_length_m", "nav_metric"]
        {
            assert!(!l[key].is_null(), "{key} missing in {l}");
        }
        assert_eq!(l["method"], "theta1");
    }
    assert_ne!(lines[0]["seed"], lines[1]["seed"], "each run has its own seed");
    // A later run replayed alone is the same run.
    let second =
        appl(&["run", "--world", "barn:5", "--params", "default", "--first-run", "1", "--seed", "4", "--json"]);
    assert!(second.status.success(), "{}", stderr(&second));
    assert_eq!(stdout(&second).lines().next().unwrap(), one.lines().nth(3).unwrap(), "barn:5 run 1 alone");
    assert_eq!(lines[4]["summary"]["runs"], 4);
    let barn_lines = std::fs::read_to_string(&barn).unwrap();
    let first: Vec<&str> = barn_lines.lines().next().unwrap().split(' ').collect();
    assert_eq!(first.len(), 6);
    assert_eq!(first[0], "1");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bench_stack_only_reports_every_part_of_the_stack_in_each_tier_and_skips_the_rest() {
    let out =
        appl(&["bench", "--worlds", "barn:250", "--repeats", "1", "--stack-only", "--json", "--tier", "faithful,fast"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let reports: Vec<serde_json::Value> =
        stdout(&out).lines().map(|l| serde_json::from_str(l).expect("one JSON object per line")).collect();
    let tiers: Vec<&str> = reports.iter().map(|r| r["tier"].as_str().unwrap()).collect();
    assert_eq!(tiers, ["faithful", "fast"]);
    assert!(reports.iter().all(|r| r["physics"] == "jackal"), "the Jackal physics is the default: {reports:?}");
    // The fast tier's navfn plans on a window: fewer cell updates per propagation.
    let updates = |r: &serde_json::Value| r["navfn_cell_updates_per_propagation"].as_f64().unwrap();
    assert!(updates(&reports[1]) < updates(&reports[0]), "{reports:?}");
    let r = &reports[0];
    assert!(r["realtime_factor"].as_f64().unwrap() > 0.0);
    assert!(r["stack_ticks_timed"].as_u64().unwrap() > 0);
    for part in ["sim_and_laser", "scan_projection", "local_costmap", "global_costmap", "navfn", "dwa_and_move_base"] {
        assert!(r["per_tick_us"][part].as_f64().unwrap() > 0.0, "{part} in {r}");
    }
    assert!(r["navfn_propagations_per_tick"].as_f64().unwrap() > 0.0);
    assert!(r["navfn_cell_updates_per_propagation"].as_f64().unwrap() > 0.0);
    for skipped in [
        "scan_us",
        "sim_step_us",
        "sim_step_us_ideal",
        "sim_realtime_factor",
        "update_steps_per_s",
        "train_feedback_per_s",
        "train_feedback_per_s_cont",
        "train_steps_per_s_applr",
    ] {
        assert!(r[skipped].is_null(), "{skipped} should be skipped: {r}");
    }
}

#[test]
fn teach_refuses_hyperparameters_that_contradict_its_method_or_binary_feedback() {
    let dir = temp_dir("teach-hyper");
    let hyper = dir.join("h.toml");
    for (text, method) in [("levels = { discrete = 3 }\n", "apple-disc"), ("method = \"apple-cont\"\n", "apple-disc")] {
        std::fs::write(&hyper, text).unwrap();
        // Spawned with a deadline: were the check gone, teach would start serving and never exit.
        let mut child = Command::new(env!("CARGO_BIN_EXE_appl"))
            .args(["teach", "--method", method, "--hyper", hyper.to_str().unwrap(), "--port", "0"])
            .args(["--out", dir.join("session").to_str().unwrap()])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
        while child.try_wait().unwrap().is_none() {
            if std::time::Instant::now() > deadline {
                child.kill().ok();
                panic!("teach accepted {text:?} and started a session");
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        let o = child.wait_with_output().unwrap();
        assert!(!o.status.success());
        assert!(stderr(&o).contains("teaching feedback has 2 levels"), "{text}: {}", stderr(&o));
        assert!(!dir.join("session").join("session.jsonl").exists(), "nothing written for a refused session");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[cfg(unix)]
#[test]
fn a_reader_that_stops_early_ends_the_run_quietly_without_a_panic() {
    use std::io::BufRead;
    use std::os::unix::process::ExitStatusExt;
    // `appl run … | head -1`: the later lines meet a closed pipe.
    let mut child = Command::new(env!("CARGO_BIN_EXE_appl"))
        .args(["run", "--world", "barn:1", "--runs", "3", "--threads", "1", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap()).read_line(&mut first).unwrap();
    assert!(first.starts_with("{\"method\""), "{first}");
    // The reader is dropped here: the pipe is closed before run 1 finishes.
    let o = child.wait_with_output().unwrap();
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    assert_eq!(o.status.signal(), Some(13), "ended by SIGPIPE, as a Unix filter is: {:?}", o.status);
}

#[test]
fn run_rejects_bad_parameters_naming_the_field() {
    for (params, needle) in [
        ("max_vel_x=nan", "max_vel_x"),
        ("vx_samples=0", "vx_samples"),
        ("speed=2", "unknown parameter `speed`"),
        ("theta9", "unknown parameter set"),
    ] {
        let out = appl(&["run", "--world", "barn:1", "--params", params]);
        assert!(!out.status.success());
        assert!(stderr(&out).contains(needle), "{params}: {}", stderr(&out));
    }
}

#[test]
fn nav_config_files_override_settings_and_bad_keys_are_named() {
    let dir = temp_dir("navcfg");
    let good = dir.join("nav.toml");
    std::fs::write(&good, "[planner]\nmeter_scoring_applied = true\n").unwrap();
    let out = appl(&["run", "--world", "barn:5", "--nav-config", good.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[planner]\nmeter_scoring = true\n").unwrap();
    let out = appl(&["run", "--world", "barn:5", "--nav-config", bad.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(err.contains("bad.toml") && err.contains("meter_scoring"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn train_writes_a_model_curve_and_checkpoint_that_run_policy_deploys_and_resume_continues() {
    let dir = temp_dir("train");
    let out = dir.join("disc");
    let o = appl(&[
        "train",
        "--method",
        "apple-disc",
        "--levels",
        "3",
        "--feedback",
        "60",
        "--world",
        "barn:0,barn:7",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--threads",
        "2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The share of samples per feedback level: three shares that add up to about 100 %.
    let levels = stdout(&o).lines().find(|l| l.starts_with("feedback levels")).map(str::to_string);
    let levels = levels.unwrap_or_else(|| panic!("no level shares in {}", stdout(&o)));
    let shares: Vec<f64> =
        levels.rsplit(": ").next().unwrap().trim_end_matches(" %").split(" / ").map(|v| v.parse().unwrap()).collect();
    assert_eq!(shares.len(), 3, "{levels}");
    assert!((shares.iter().sum::<f64>() - 100.0).abs() <= 2.0, "{levels}");
    for f in ["model.json", "model.safetensors", "curve.csv", "curve.png", "curve.svg"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let card: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("model.json")).unwrap()).unwrap();
    assert_eq!(card["name"], "apple-disc-l3");
    assert_eq!(card["tier"], "faithful");
    assert_eq!(card["progress"]["feedback"], 60);
    assert_eq!(card["library"].as_array().unwrap().len(), 7);
    let curve = std::fs::read_to_string(out.join("curve.csv")).unwrap();
    assert!(curve.starts_with("feedback,") && curve.lines().count() >= 2, "{curve}");

    // A second `train` into the same directory refuses to overwrite; --resume continues.
    let again = appl(&["train", "--feedback", "60", "--world", "barn:0", "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(!again.status.success() && stderr(&again).contains("--resume"), "{}", stderr(&again));
    // `appl train` on barn:0 into `out` up to `feedback` signals, continuing its checkpoint.
    let resume = |feedback: &str, extra: &[&str]| {
        let mut args = vec!["train", "--feedback", feedback, "--world", "barn:0", "--out", out.to_str().unwrap()];
        args.extend(["--quiet", "--resume"]);
        args.extend(extra);
        appl(&args)
    };
    let resumed = resume("100", &[]);
    assert!(resumed.status.success(), "{}", stderr(&resumed));
    let card: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("model.json")).unwrap()).unwrap();
    assert!(card["progress"]["feedback"].as_u64().unwrap() >= 100);
    // A model continues in the tier it was trained in…
    let other_tier = resume("140", &["--tier", "fast"]);
    assert!(
        !other_tier.status.success() && stderr(&other_tier).contains("trained in the faithful tier"),
        "{}",
        stderr(&other_tier)
    );
    // …and in the physics it was trained with (the card says which).
    assert_eq!(card["physics"], "jackal");
    let other_physics = resume("140", &["--physics", "ideal"]);
    assert!(
        !other_physics.status.success() && stderr(&other_physics).contains("trained with --physics jackal"),
        "{}",
        stderr(&other_physics)
    );
    let fast = dir.join("fast");
    let o = appl(&[
        "train",
        "--feedback",
        "20",
        "--world",
        "barn:0",
        "--out",
        fast.to_str().unwrap(),
        "--quiet",
        "--tier",
        "fast",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let card: serde_json::Value = serde_json::from_slice(&std::fs::read(fast.join("model.json")).unwrap()).unwrap();
    assert_eq!(card["tier"], "fast");

    // Deploy: same JSON lines as with --params, method = the model's name, θ changes recorded.
    let trace = dir.join("t.json");
    let o = appl(&[
        "run",
        "--world",
        "barn:0",
        "--policy",
        out.to_str().unwrap(),
        "--json",
        "--trace",
        trace.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let first: serde_json::Value = serde_json::from_str(stdout(&o).lines().next().unwrap()).unwrap();
    assert_eq!(first["method"], "apple-disc-l3");
    let t: serde_json::Value = serde_json::from_slice(&std::fs::read(&trace).unwrap()).unwrap();
    let names: std::collections::BTreeSet<String> =
        t["samples"].as_array().unwrap().iter().map(|s| s["params"].as_str().unwrap().to_string()).collect();
    assert!(names.iter().all(|n| n.starts_with("theta")), "{names:?}");

    // A corrupt model is a clear error naming the file.
    let w = out.join("model.safetensors");
    let bytes = std::fs::read(&w).unwrap();
    std::fs::write(&w, &bytes[..100]).unwrap();
    let o = appl(&["run", "--world", "barn:0", "--policy", out.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("model.safetensors"), "{}", stderr(&o));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn train_rejects_bad_flags_and_files_naming_them() {
    let dir = temp_dir("train-bad");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["--levels".into(), "1".into()], "levels"),
        (vec!["--method".into(), "dqn".into()], "method"),
        (vec!["--feedback".into(), "0".into()], "--feedback"),
    ];
    for (extra, needle) in cases {
        let mut args =
            vec!["train".to_string(), "--out".into(), dir.join("x").to_str().unwrap().into(), "--quiet".into()];
        args.extend(extra);
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = appl(&refs);
        assert!(!o.status.success() && stderr(&o).contains(needle), "{needle}: {}", stderr(&o));
    }
    let hyper = dir.join("h.toml");
    std::fs::write(&hyper, "batch_sise = 64\n").unwrap();
    let o = appl(&["train", "--hyper", hyper.to_str().unwrap(), "--out", dir.join("y").to_str().unwrap(), "--quiet"]);
    assert!(!o.status.success() && stderr(&o).contains("batch_sise"), "{}", stderr(&o));
    std::fs::write(&hyper, "updates_per_sample = nan\n").unwrap();
    let o = appl(&["train", "--hyper", hyper.to_str().unwrap(), "--out", dir.join("y").to_str().unwrap(), "--quiet"]);
    assert!(!o.status.success() && stderr(&o).contains("updates_per_sample"), "{}", stderr(&o));
    let lib = dir.join("lib.toml");
    std::fs::write(&lib, "[fast]\nmax_vel_x = -1.0\n").unwrap();
    let o = appl(&["train", "--library", lib.to_str().unwrap(), "--out", dir.join("z").to_str().unwrap(), "--quiet"]);
    assert!(!o.status.success() && stderr(&o).contains("max_vel_x") && stderr(&o).contains("fast"), "{}", stderr(&o));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A sample-log line as the teaching UI writes it.
fn sample_line(episode: u64, time: f64, ranges_mm: u16, set: u16, feedback: Option<f32>) -> String {
    serde_json::json!({
        "kind": "sample", "episode": episode, "time": time, "world": "barn:0",
        "obs": {"ranges_mm": vec![ranges_mm; 720], "goal_direction": 0.1},
        "action": {"set": set}, "feedback": feedback,
    })
    .to_string()
}

#[test]
fn train_from_samples_fits_a_recorded_log_and_names_bad_lines() {
    let dir = temp_dir("from-samples");
    let log = dir.join("session.jsonl");
    // Near obstacles (1 m) set 1 earns good feedback and set 0 bad; in the open (5 m) the reverse.
    let mut lines = vec![r#"{"kind":"feedback","episode":0,"time":1.0,"value":"bad"}"#.to_string()];
    for i in 0..200u64 {
        let near = i % 2 == 0;
        let set = (i / 2 % 2) as u16;
        let good = (near && set == 1) || (!near && set == 0);
        lines.push(sample_line(i, i as f64, if near { 1000 } else { 5000 }, set, Some(if good { 1.8 } else { 0.1 })));
    }
    lines.push(sample_line(999, 0.0, 3000, 2, None));
    std::fs::write(&log, lines.join("\n")).unwrap();
    let out = dir.join("m");
    let o = appl(&[
        "train",
        "--from-samples",
        log.to_str().unwrap(),
        "--levels",
        "2",
        "--updates",
        "300",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("200 samples (1 silent, 1 other lines skipped)"), "{}", stdout(&o));
    let card: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("model.json")).unwrap()).unwrap();
    assert_eq!(card["progress"]["feedback"], 200);
    assert_eq!(card["progress"]["updates"], 300);
    let o = appl(&["run", "--world", "barn:0", "--policy", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));

    for (bad, needle) in [
        (sample_line(0, 0.0, 1000, 9, Some(1.0)), "action.set is 9"),
        (sample_line(0, 0.0, 1000, 1, Some(1.0)).replace("\"feedback\":1.0", "\"feedback\":\"x\""), "line 2"),
        ("{not json".to_string(), "line 2: not JSON"),
    ] {
        std::fs::write(&log, format!("{}\n{bad}\n", sample_line(0, 0.0, 1000, 0, Some(1.0)))).unwrap();
        let o = appl(&["train", "--from-samples", log.to_str().unwrap(), "--out", dir.join("bad").to_str().unwrap()]);
        assert!(
            !o.status.success() && stderr(&o).contains(needle) && stderr(&o).contains("session.jsonl"),
            "{needle}: {}",
            stderr(&o)
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_baselines_train_deploy_and_refuse_mismatched_or_bad_input() {
    let dir = temp_dir("baselines");
    // APPLI: a few labelled scans from two worlds, a short fit.
    let hyper = dir.join("appli.toml");
    std::fs::write(&hyper, "epochs = 3\n[classifier]\nfilters = 8\n").unwrap();
    let appli = dir.join("appli");
    let o = appl(&[
        "train",
        "--method",
        "appli",
        "--budget",
        "400",
        "--world",
        "barn:0..8",
        "--hyper",
        hyper.to_str().unwrap(),
        "--out",
        appli.to_str().unwrap(),
        "--quiet",
        "--threads",
        "2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["model.json", "model.safetensors", "curve.csv", "curve.png", "contexts.json"] {
        assert!(appli.join(f).is_file(), "appli: {f} missing");
    }
    let card: serde_json::Value = serde_json::from_slice(&std::fs::read(appli.join("model.json")).unwrap()).unwrap();
    assert_eq!((card["method"].as_str(), card["progress"]["feedback"].as_u64()), (Some("appli"), Some(400)));
    assert_eq!(card["hyper"]["classifier"]["filters"], 8, "nested overrides merge field by field");
    assert_eq!(card["hyper"]["classifier"]["kernel"], 40);

    // APPLR: a tiny agent for a few steps.
    let hyper = dir.join("applr.toml");
    std::fs::write(&hyper, "warmup_steps = 16\nround_steps = 10\n[td3]\nhidden = [16, 16]\nbatch_size = 8\n").unwrap();
    let applr = dir.join("applr");
    let train_applr = |budget: &str, resume: bool| {
        let mut a = vec![
            "train",
            "--method",
            "applr",
            "--budget",
            budget,
            "--world",
            "barn:0",
            "--hyper",
            hyper.to_str().unwrap(),
            "--out",
            applr.to_str().unwrap(),
            "--quiet",
            "--threads",
            "1",
        ];
        if resume {
            a.push("--resume");
        }
        appl(&a)
    };
    let o = train_applr("40", false);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = train_applr("60", true);
    assert!(o.status.success(), "{}", stderr(&o));
    let card: serde_json::Value = serde_json::from_slice(&std::fs::read(applr.join("model.json")).unwrap()).unwrap();
    assert_eq!(card["method"], "applr");
    assert!(card["progress"]["feedback"].as_u64().unwrap() >= 60);

    // Both deploy through `run --policy`, named after the method.
    for (model, name) in [(&appli, "appli"), (&applr, "applr")] {
        let o = appl(&["run", "--world", "barn:3", "--policy", model.to_str().unwrap(), "--json"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let first: serde_json::Value = serde_json::from_str(stdout(&o).lines().next().unwrap()).unwrap();
        assert_eq!(first["method"], name);
    }

    // Resuming one method's directory as another is refused; so is a card whose hyper is another method's.
    let o = appl(&[
        "train",
        "--method",
        "applr",
        "--budget",
        "80",
        "--out",
        appli.to_str().unwrap(),
        "--resume",
        "--quiet",
    ]);
    assert!(!o.status.success() && stderr(&o).contains("not applr"), "{}", stderr(&o));
    let mut wrong = card.clone();
    wrong["method"] = "appli".into();
    std::fs::write(applr.join("model.json"), serde_json::to_vec(&wrong).unwrap()).unwrap();
    let o = appl(&["run", "--world", "barn:0", "--policy", applr.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("hyper (for appli)"), "{}", stderr(&o));
    // Bad hyperparameters name the nested field.
    for (text, needle) in [("[td3]\ngamma = 1.5\n", "td3.gamma"), ("[td3]\ngama = 0.9\n", "td3.gama")] {
        std::fs::write(&hyper, text).unwrap();
        let (h, x) = (hyper.to_str().unwrap(), dir.join("x"));
        let o = appl(&["train", "--method", "applr", "--hyper", h, "--out", x.to_str().unwrap(), "--quiet"]);
        assert!(!o.status.success() && stderr(&o).contains(needle), "{needle}: {}", stderr(&o));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn compare_counts_significantly_better_worlds_and_names_bad_lines() {
    let dir = temp_dir("compare");
    let line = |world: &str, method: &str, success: bool, t: f64| {
        format!(r#"{{"world":"{world}","method":"{method}","run":0,"success":{success},"time_s":{t}}}"#)
    };
    let fast: Vec<String> = [20.0, 21.0, 19.5, 20.5]
        .iter()
        .map(|&t| line("barn:1", "fast", true, t))
        .chain([30.0, 31.0, 29.0, 30.5].iter().map(|&t| line("barn:2", "fast", true, t)))
        .collect();
    let slow: Vec<String> = [40.0, 41.0, 39.0, 40.5]
        .iter()
        .map(|&t| line("barn:1", "slow", true, t))
        .chain(
            // barn:2: two failures count as 100 s each.
            [30.0, 12.0, 29.5, 30.2].iter().enumerate().map(|(i, &t)| line("barn:2", "slow", i % 2 == 0, t)),
        )
        .collect();
    let (a, b) = (dir.join("a.jsonl"), dir.join("b.jsonl"));
    std::fs::write(&a, fast.join("\n") + "\n{\"summary\":{}}\n").unwrap();
    std::fs::write(&b, slow.join("\n")).unwrap();
    let o = appl(&["compare", a.to_str().unwrap(), b.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let c: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(c["worlds"].as_array().unwrap().len(), 2);
    assert_eq!(c["worlds"][0]["verdict"], "better");
    assert_eq!(c["worlds"][1]["mean_time_b"], (30.0 + 100.0 + 29.5 + 100.0) / 4.0);
    assert_eq!(c["better"], 0.5);
    std::fs::write(&b, slow[..3].join("\n") + "\n{\"world\":\"barn:1\",\"success\":true}\n").unwrap();
    let o = appl(&["compare", a.to_str().unwrap(), b.to_str().unwrap()]);
    assert!(
        !o.status.success() && stderr(&o).contains("b.jsonl line 4") && stderr(&o).contains("time_s"),
        "{}",
        stderr(&o)
    );
    // Lines without `physics` are the ideal physics'; comparing two physics is named, mixing
    // two in one file is refused.
    let jackal: Vec<String> = slow.iter().map(|l| l.replacen('{', r#"{"physics":"jackal","#, 1)).collect();
    std::fs::write(&b, jackal.join("\n")).unwrap();
    let o = appl(&["compare", a.to_str().unwrap(), b.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("fast (ideal physics) vs slow (jackal physics)"), "{}", stdout(&o));
    std::fs::write(&b, [jackal[0].clone(), slow[1].clone()].join("\n")).unwrap();
    let o = appl(&["compare", a.to_str().unwrap(), b.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("b.jsonl line 2"), "{}", stderr(&o));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn compare_says_whether_the_two_files_hold_the_same_runs() {
    let dir = temp_dir("compare-seeds");
    let lines = |method: &str, seed_of: fn(u64) -> u64| -> String {
        (0..4u64)
            .map(|run| {
                let t = if method == "a" { 20.0 + run as f64 } else { 30.0 + run as f64 };
                format!(
                    r#"{{"world":"barn:1","method":"{method}","run":{run},"seed":{},"success":true,"time_s":{t}}}"#,
                    seed_of(run)
                )
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    let (a, b) = (dir.join("a.jsonl"), dir.join("b.jsonl"));
    std::fs::write(&a, lines("a", |run| 100 + run)).unwrap();
    std::fs::write(&b, lines("b", |run| 100 + run)).unwrap();
    let o = appl(&["compare", a.to_str().unwrap(), b.to_str().unwrap()]);
    assert!(o.status.success() && !stderr(&o).contains("warning"), "{}", stderr(&o));
    assert!(stdout(&o).contains("(4 runs in both files, each with the same seed in both)"), "{}", stdout(&o));
    std::fs::write(&b, lines("b", |run| if run >= 2 { 7 } else { 100 + run })).unwrap();
    let o = appl(&["compare", a.to_str().unwrap(), b.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o)
            .contains("warning: 2 of the 4 runs both files hold were driven with other seeds (first: barn:1 run 2)"),
        "{}",
        stderr(&o)
    );
    assert!(!stdout(&o).contains("same seed in both"), "{}", stdout(&o));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn train_from_session_retrains_offline_with_the_sessions_library_and_two_levels() {
    let dir = temp_dir("from-session");
    let header = serde_json::json!({
        "kind": "session", "version": 1, "world": "barn:0", "method": "apple-disc", "mode": "negative-only",
        "explore_rate": 0.3, "seed": 0, "scale": {"min": 0.0, "max": 2.0},
        "library": [
            {"name": "theta1", "values": [0.5, 1.57, 6.0, 20.0, 0.1, 0.75, 1.0, 0.3]},
            {"name": "fast", "values": [1.5, 1.57, 12.0, 20.0, 0.1, 0.75, 1.0, 0.3]},
        ],
    });
    let mut lines = vec![header.to_string()];
    for i in 0..120u64 {
        let set = (i % 2) as u16;
        lines.push(r#"{"kind":"feedback","seq":1,"tick":5,"window":0,"value":"bad","source":"key","counted":true,"trial":1,"wall_s":1.0}"#.into());
        lines.push(sample_line(1, i as f64 * 0.5, 3000, set, Some(if set == 1 { 1.5 } else { 0.5 })));
    }
    std::fs::write(dir.join("session.jsonl"), lines.join("\n") + "\n").unwrap();
    // A header without `physics` predates it: the session was driven with the ideal physics.
    let o = appl(&["train", "--from-session", dir.to_str().unwrap(), "--updates", "200"]);
    assert!(!o.status.success() && stderr(&o).contains("driven with --physics ideal"), "{}", stderr(&o));
    let o = appl(&["train", "--from-session", dir.to_str().unwrap(), "--updates", "200", "--physics", "ideal"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("apple-disc-l2: 120 samples"), "{}", stdout(&o));
    let card: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("offline/model.json")).unwrap()).unwrap();
    assert_eq!(card["library"][1]["name"], "fast", "the session's library, not θ1…θ7");
    assert_eq!(card["hyper"]["levels"], serde_json::json!({"discrete": 2}));
    assert_eq!(card["worlds"], format!("session:{}", dir.display()));
    assert_eq!(card["physics"], "ideal");
    // It deploys, and it learned that `fast` is the good set.
    let o = appl(&[
        "run",
        "--world",
        "barn:0",
        "--policy",
        dir.join("offline").to_str().unwrap(),
        "--trace",
        dir.join("t.json").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let trace = std::fs::read_to_string(dir.join("t.json")).unwrap();
    assert!(trace.matches("\"fast\"").count() > trace.matches("\"theta1\"").count(), "mostly the good set");
    // A second retrain into the same place is refused; a directory without a log is named.
    let o = appl(&["train", "--from-session", dir.to_str().unwrap(), "--physics", "ideal"]);
    assert!(!o.status.success() && stderr(&o).contains("already holds a model"), "{}", stderr(&o));
    let o = appl(&["train", "--from-session", dir.join("offline").to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("session.jsonl"), "{}", stderr(&o));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn continuous_apple_deploys_by_a_seeded_sample_or_by_the_mean_and_each_run_repeats() {
    let dir = temp_dir("deploy");
    let model = dir.join("cont");
    let o = appl(&[
        "train",
        "--method",
        "apple-cont",
        "--feedback",
        "20",
        "--world",
        "barn:0",
        "--out",
        model.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let drive = |mode: &str| {
        let trace = dir.join(format!("{mode}.json"));
        let o = appl(&[
            "run",
            "--world",
            "barn:3",
            "--policy",
            model.to_str().unwrap(),
            "--deploy",
            mode,
            "--json",
            "--trace",
            trace.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let line: serde_json::Value = serde_json::from_str(stdout(&o).lines().next().unwrap()).unwrap();
        assert_eq!(line["deploy"], mode, "{line}");
        let t: serde_json::Value = serde_json::from_slice(&std::fs::read(&trace).unwrap()).unwrap();
        let thetas: Vec<String> = t["samples"].as_array().unwrap().iter().map(|s| s["theta"].to_string()).collect();
        (stdout(&o), thetas)
    };
    let (sample, sample_thetas) = drive("sample");
    assert_eq!(drive("sample").0, sample, "a sampled run is a function of its seed");
    let (mean, mean_thetas) = drive("mean");
    assert_eq!(drive("mean").0, mean);
    assert_ne!(sample_thetas, mean_thetas, "sampling changes the θ chosen");
    // The mean is one θ per observation; samples spread around it.
    let distinct = |v: &[String]| v.iter().collect::<std::collections::BTreeSet<_>>().len();
    assert!(distinct(&sample_thetas) > 1, "{sample_thetas:?}");
    // --deploy is about policies.
    let o = appl(&["run", "--world", "barn:0", "--deploy", "sample"]);
    assert!(!o.status.success() && stderr(&o).contains("--policy"), "{}", stderr(&o));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn train_with_quantile_bins_saves_the_fitted_edges_and_bad_bins_name_the_field() {
    let dir = temp_dir("bins");
    let hyper = dir.join("h.toml");
    // A tiny fit: Default and the 6 other library sets drive 4 periods each.
    std::fs::write(&hyper, "[scale]\nfit_periods = 4\n").unwrap();
    let out = dir.join("q");
    let (h, o) = (hyper.to_str().unwrap(), out.to_str().unwrap());
    let common = ["train", "--method", "apple-disc", "--levels", "3", "--world", "barn:0", "--threads", "2"];
    let run = |extra: &[&str]| appl(&[&common[..], extra].concat());
    let t = run(&["--bins", "quantile", "--feedback", "20", "--hyper", h, "--out", o, "--quiet"]);
    assert!(t.status.success(), "{}", stderr(&t));
    let card: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("model.json")).unwrap()).unwrap();
    let scale = &card["hyper"]["scale"];
    assert_eq!(scale["scheme"], "quantile", "{scale}");
    let edges: Vec<f64> = scale["edges"].as_array().unwrap().iter().map(|e| e.as_f64().unwrap()).collect();
    assert_eq!(edges.len(), 4, "{scale}");
    assert!(edges.windows(2).all(|w| w[0] < w[1]), "{scale}");
    assert_eq!(scale["values"].as_array().unwrap().len(), 3, "{scale}");
    // The level shares and the bins in force are printed.
    let text = stdout(&t);
    let shares = text.lines().find(|l| l.starts_with("feedback levels")).unwrap_or_else(|| panic!("{text}"));
    assert_eq!(shares.matches(" / ").count(), 2, "{shares}");
    assert!(text.contains("feedback bins: quantile: edges"), "{text}");
    // Resuming keeps the fitted edges (no refit) and refuses other bins.
    let r = run(&["--feedback", "30", "--out", o, "--quiet", "--resume"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let again: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("model.json")).unwrap()).unwrap();
    assert_eq!(again["hyper"]["scale"], card["hyper"]["scale"]);
    let r = run(&["--feedback", "40", "--out", o, "--quiet", "--resume", "--bins", "equal"]);
    assert!(!r.status.success() && stderr(&r).contains("trained with quantile bins"), "{}", stderr(&r));

    // Equal bins over [0, v_top]: the library's fastest max_vel_x, θ4's 1.91 m/s.
    let top = dir.join("top");
    let t = run(&["--bins", "equal-top", "--feedback", "10", "--out", top.to_str().unwrap(), "--quiet"]);
    assert!(t.status.success(), "{}", stderr(&t));
    let card: serde_json::Value = serde_json::from_slice(&std::fs::read(top.join("model.json")).unwrap()).unwrap();
    let scale = &card["hyper"]["scale"];
    assert_eq!((scale["scheme"].as_str(), scale["max"].as_f64()), (Some("equal-top"), Some(1.91)), "{scale}");
    assert_eq!(scale["edges"].as_array().unwrap().len(), 4, "{scale}");

    // Bad bins are errors naming the flag or the field, before anything is driven.
    let x = dir.join("x");
    let x = x.to_str().unwrap();
    let cases = [
        ("scheme = \"median\"", "scale.scheme"),
        ("scheme = \"edges\"\nedges = [0, 1, 0.5, 2]", "scale.edges must increase"),
        ("scheme = \"edges\"\nedges = [0, 1, 2]", "scale.edges has 3 entries, 3 levels need 4"),
        ("scheme = \"edges\"\nedges = [0, nan, 1, 2]", "scale.edges[1] is NaN"),
        ("edges = [0, 0.5, 1, 2]", "set scheme = \"edges\""),
    ];
    for (text, needle) in cases {
        std::fs::write(&hyper, format!("[scale]\n{text}\n")).unwrap();
        let o = run(&["--hyper", h, "--out", x, "--quiet"]);
        assert!(!o.status.success() && stderr(&o).contains(needle), "{needle}: {}", stderr(&o));
    }
    for (bins, needle) in [("0,0.5", "scale.edges has 2 entries"), ("median", "--bins"), ("0,x,1,2", "`x`")] {
        let o = run(&["--bins", bins, "--out", x, "--quiet"]);
        assert!(!o.status.success() && stderr(&o).contains(needle), "{needle}: {}", stderr(&o));
    }
    let o = appl(&["train", "--method", "applr", "--bins", "quantile", "--out", x, "--quiet"]);
    assert!(!o.status.success() && stderr(&o).contains("--bins is for APPLE"), "{}", stderr(&o));
    assert!(!dir.join("x").exists(), "nothing written for bad input");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_published_four_context_appli_model_still_deploys_as_published() {
    // docs/results/baselines/appli predates the normal contexts: its card has no
    // context_rule.contexts, so it reads as the four-context rule (θ2…θ5) and must drive exactly as
    // its published line of docs/results/baselines/appli-barn-test-10runs.jsonl (barn:0, run 0).
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/results/baselines/appli");
    let out = appl(&[
        "run",
        "--world",
        "barn:0",
        "--runs",
        "1",
        "--seed",
        "0",
        "--policy",
        model,
        "--physics",
        "ideal",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let line: serde_json::Value = serde_json::from_str(stdout(&out).lines().next().unwrap()).unwrap();
    assert_eq!(line["method"], "appli");
    assert_eq!((line["time_s"].as_f64(), line["plans"].as_u64()), (Some(22.625), Some(457)));
}
