//! The teaching server under load (issue 19, part 3), on the real `appl teach` over loopback:
//! while a teacher teaches, 49 more tabs connect at once — viewers that read everything, slow
//! readers that never drain their socket, a tab flooding 10 000 messages a second (valid,
//! malformed, out of order, oversized, binary), and connections dropped mid-handshake and
//! mid-frame. Measured: the simulation's pace against the wall clock (with and without the
//! load), the server's resident memory (the kernel's VmRSS and VmHWM), the teacher's press→ack
//! latency; checked: every press is acknowledged for the tick it named and its label is the
//! window holding that tick, and nothing panics.
//!
//! `APPL_LOAD_SECONDS` (default 12) sets how long the load lasts; the figures are printed.

mod support;

use serde_json::json;
use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};
use support::ws::{self, Ws};
use support::{Server, Teacher, proc_kib, temp_dir};

/// Simulated seconds per tick (the controller's 20 Hz).
const TICK_S: f64 = 0.05;

/// Pace (simulated s per wall s) and the longest gap between frames, over the frames received
/// in `[from, to)` while a trial was being taught.
fn pace(t: &Teacher, from: Instant, to: Instant) -> (f64, Duration, usize) {
    let (mut ticks, mut wall, mut gap, mut n) = (0u64, 0f64, Duration::ZERO, 0);
    for w in t.frames.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if b.at < from || b.at >= to || a.state != "teaching" || b.state != "teaching" || a.trial != b.trial {
            continue;
        }
        ticks += b.tick - a.tick;
        wall += (b.at - a.at).as_secs_f64();
        gap = gap.max(b.at - a.at);
        n += 1;
    }
    (ticks as f64 * TICK_S / wall.max(1e-9), gap, n)
}

/// Keeps teaching: restarts a trial that ended, presses `bad` every 700 ms.
fn teach(t: &mut Teacher, d: Duration, last_press: &mut Instant) {
    t.pump(d, |t| {
        if t.state == "between_trials" {
            t.control("start");
            t.state = "starting".into();
        }
        if t.state == "teaching" && last_press.elapsed() >= Duration::from_millis(700) {
            *last_press = Instant::now();
            t.press_bad();
        }
    });
}

struct Load {
    stop: Arc<AtomicBool>,
    handles: Vec<std::thread::JoinHandle<()>>,
    viewer_msgs: Arc<AtomicU64>,
    viewer_bytes: Arc<AtomicU64>,
    flood_sent: Arc<AtomicU64>,
    flood_replies: Arc<AtomicU64>,
    dropped: Arc<AtomicU64>,
    slow: Vec<Ws>,
}

/// 49 tabs at once (with the teacher, 50): `viewers` readers, `slow` tabs that never read,
/// one flooder, and one thread opening and dropping connections mid-handshake or mid-frame.
fn start_load(addr: &str, viewers: usize, slow: usize, flood_per_s: u64) -> Load {
    let stop = Arc::new(AtomicBool::new(false));
    let viewer_msgs = Arc::new(AtomicU64::new(0));
    let viewer_bytes = Arc::new(AtomicU64::new(0));
    let flood_sent = Arc::new(AtomicU64::new(0));
    let flood_replies = Arc::new(AtomicU64::new(0));
    let dropped = Arc::new(AtomicU64::new(0));
    let barrier = Arc::new(Barrier::new(viewers + 3));
    let mut handles = Vec::new();
    for _ in 0..viewers {
        let (addr, stop, msgs, bytes, barrier) =
            (addr.to_string(), stop.clone(), viewer_msgs.clone(), viewer_bytes.clone(), barrier.clone());
        handles.push(std::thread::spawn(move || {
            barrier.wait();
            let mut c = Ws::connect(&addr).expect("a viewer connects");
            while !stop.load(Ordering::Relaxed) {
                if let Some((_, p)) = c.recv(Duration::from_millis(100)).expect("a viewer's socket stays open") {
                    msgs.fetch_add(1, Ordering::Relaxed);
                    bytes.fetch_add(p.len() as u64, Ordering::Relaxed);
                }
            }
        }));
    }
    // The flooder: 10 000 messages a second in bursts every 5 ms; another thread reads replies.
    {
        let (addr, stop, sent, replies, barrier) =
            (addr.to_string(), stop.clone(), flood_sent.clone(), flood_replies.clone(), barrier.clone());
        handles.push(std::thread::spawn(move || {
            barrier.wait();
            let mut c = Ws::connect(&addr).expect("the flooder connects");
            let mut w = c.writer().unwrap();
            let reader_stop = stop.clone();
            let reader = std::thread::spawn(move || {
                while !reader_stop.load(Ordering::Relaxed) {
                    match c.recv(Duration::from_millis(100)) {
                        Ok(Some(_)) => {
                            replies.fetch_add(1, Ordering::Relaxed);
                        }
                        Ok(None) => {}
                        Err(_) => break,
                    }
                }
            });
            let big = format!(r#"{{"type":"control","seq":1,"action":"start","pad":"{}"}}"#, "x".repeat(5000));
            let start = Instant::now();
            let mut seq = 0u64;
            let mut burst = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                let due = (start.elapsed().as_secs_f64() * flood_per_s as f64) as u64;
                let n = sent.load(Ordering::Relaxed);
                if n >= due {
                    std::thread::sleep(Duration::from_millis(5));
                    continue;
                }
                burst.clear();
                for i in n..due {
                    seq += 1;
                    let f = match i % 20 {
                        0 => ws::frame(ws::TEXT, b"{not json"),
                        1 => ws::frame(ws::TEXT, br#"{"type":"control","seq":0,"action":"start"}"#),
                        2 => ws::frame(ws::TEXT, big.as_bytes()),
                        3 => ws::frame(ws::BINARY, &[1, 2, 3]),
                        4 => ws::frame(
                            ws::TEXT,
                            json!({"type": "feedback", "seq": seq, "tick": 1, "value": "bad", "source": "key"})
                                .to_string()
                                .as_bytes(),
                        ),
                        _ => ws::frame(
                            ws::TEXT,
                            json!({"type": "attention", "seq": seq, "visible": true, "focused": true, "gamepad": "none"})
                                .to_string()
                                .as_bytes(),
                        ),
                    };
                    burst.extend_from_slice(&f);
                }
                if w.write_all(&burst).is_err() {
                    break;
                }
                sent.store(due, Ordering::Relaxed);
            }
            reader.join().unwrap();
        }));
    }
    // Connections dropped mid-handshake, mid-frame header, mid-payload, and reset.
    {
        let (addr, stop, dropped, barrier) = (addr.to_string(), stop.clone(), dropped.clone(), barrier.clone());
        handles.push(std::thread::spawn(move || {
            barrier.wait();
            let mut k = 0u64;
            while !stop.load(Ordering::Relaxed) {
                k += 1;
                if k.is_multiple_of(4) {
                    let mut s = std::net::TcpStream::connect(&addr).unwrap();
                    let req = ws::handshake_request(&addr);
                    let _ = s.write_all(&req.as_bytes()[..req.len() / 2]);
                } else if let Ok(mut c) = Ws::connect(&addr) {
                    let f = ws::frame(ws::TEXT, json!({"type": "attention", "seq": 1, "visible": true, "focused": true, "gamepad": "none", "pad": "y".repeat(300)}).to_string().as_bytes());
                    let cut = if k % 4 == 1 { 1 } else { f.len() / 2 };
                    let _ = c.stream.write_all(&f[..cut]);
                    if k % 4 == 3 {
                        // A reset instead of an orderly close.
                        let _ = socket_linger_zero(&c.stream);
                    }
                }
                dropped.fetch_add(1, Ordering::Relaxed);
                std::thread::sleep(Duration::from_millis(20));
            }
        }));
    }
    let slow = (0..slow)
        .map(|_| {
            let c = Ws::connect(addr).expect("a slow reader connects");
            // A small receive buffer, so that what the server sends soon stays on its side.
            set_rcvbuf(&c.stream, 128 << 10).unwrap();
            c
        })
        .collect();
    barrier.wait();
    Load { stop, handles, viewer_msgs, viewer_bytes, flood_sent, flood_replies, dropped, slow }
}

/// SO_RCVBUF: how much the kernel holds for a reader that does not read.
fn set_rcvbuf(s: &std::net::TcpStream, bytes: libc::c_int) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    // SAFETY: a valid socket descriptor and a correctly sized option value.
    let r = unsafe {
        libc::setsockopt(
            s.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            &bytes as *const libc::c_int as *const libc::c_void,
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if r == 0 { Ok(()) } else { Err(std::io::Error::last_os_error()) }
}

/// SO_LINGER 0: closing the socket sends a reset.
fn socket_linger_zero(s: &std::net::TcpStream) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    let l = libc::linger { l_onoff: 1, l_linger: 0 };
    // SAFETY: a valid socket descriptor and a correctly sized option value.
    let r = unsafe {
        libc::setsockopt(
            s.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_LINGER,
            &l as *const libc::linger as *const libc::c_void,
            std::mem::size_of::<libc::linger>() as libc::socklen_t,
        )
    };
    if r == 0 { Ok(()) } else { Err(std::io::Error::last_os_error()) }
}

fn mib(kib: u64) -> f64 {
    kib as f64 / 1024.0
}

#[test]
fn fifty_tabs_a_flood_slow_readers_and_dropped_frames_keep_the_pace_memory_and_ticks() {
    let load_s: u64 = std::env::var("APPL_LOAD_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(12);
    let dir = temp_dir("load");
    let session = dir.join("session");
    let mut server = Server::start(
        &["--world", "barn:266", "--seed", "1", "--out", session.to_str().unwrap()],
        &dir.join("stderr.txt"),
    );
    let pid = server.pid();
    let rss = Arc::new(std::sync::Mutex::new(Vec::<(Instant, u64)>::new()));
    let sampling = Arc::new(AtomicBool::new(true));
    let sampler = {
        let (rss, sampling) = (rss.clone(), sampling.clone());
        std::thread::spawn(move || {
            while sampling.load(Ordering::Relaxed) {
                if let Some(k) = proc_kib(pid, "VmRSS") {
                    rss.lock().unwrap().push((Instant::now(), k));
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        })
    };

    let mut t = Teacher::connect(&server.addr);
    assert_eq!(t.role, "teacher");
    t.control("start");
    t.until("teaching", Duration::from_secs(10), |v| v["type"] == "state" && v["state"] == "teaching");
    let mut last_press = Instant::now();
    let quiet_from = Instant::now();
    teach(&mut t, Duration::from_secs(4), &mut last_press);
    let load_from = Instant::now();
    let rss_before = rss.lock().unwrap().iter().rev().take(10).map(|r| r.1).max().unwrap();

    let flood: u64 = std::env::var("APPL_LOAD_FLOOD").ok().and_then(|s| s.parse().ok()).unwrap_or(10_000);
    let mut load = start_load(&server.addr, 41, 6, flood);
    let connected = Instant::now();
    teach(&mut t, Duration::from_secs(load_s), &mut last_press);
    let load_to = Instant::now();
    load.stop.store(true, Ordering::Relaxed);
    let flood_secs = (load_to - connected).as_secs_f64();
    // The load threads end, then the slow readers finally read (what the server kept for them
    // is bounded by its queue); the teacher goes on teaching meanwhile.
    let handles = std::mem::take(&mut load.handles);
    let slow = std::mem::take(&mut load.slow);
    let live_tick = t.last_tick() + 2;
    let finisher = std::thread::spawn(move || {
        for h in handles {
            h.join().expect("a load thread panicked");
        }
        let joined_s = load_to.elapsed().as_secs_f64();
        let drains: Vec<_> = slow
            .into_iter()
            .map(|mut c| {
                std::thread::spawn(move || {
                    // Counts what was kept for it: the messages before the first live frame.
                    let mut n = 0u64;
                    loop {
                        match c.recv(Duration::from_secs(5)) {
                            Ok(Some((_, p))) => {
                                let v: serde_json::Value = serde_json::from_slice(&p).unwrap();
                                if v["type"] == "frame" && v["tick"].as_u64().unwrap() >= live_tick {
                                    return n;
                                }
                                n += 1;
                            }
                            Ok(None) => panic!("a slow reader got no live frame after {n} messages"),
                            Err(e) => panic!("a slow reader's socket failed after {n} messages: {e}"),
                        }
                    }
                })
            })
            .collect();
        let counts: Vec<u64> = drains.into_iter().map(|d| d.join().unwrap()).collect();
        (counts, joined_s, load_to.elapsed().as_secs_f64())
    });
    while !finisher.is_finished() {
        teach(&mut t, Duration::from_millis(100), &mut last_press);
    }
    let (slow_msgs, joined_s, drained_s) = finisher.join().expect("the load did not end cleanly");
    // Labels wait a second of wall time for late presses.
    teach(&mut t, Duration::from_millis(2500), &mut last_press);
    // The last press can go out as that pump ends: read on, without pressing, until it is answered.
    let drain_from = Instant::now();
    while t.presses.iter().any(|p| p.reply.is_none()) && drain_from.elapsed() < Duration::from_secs(2) {
        t.pump(Duration::from_millis(50), |_| {});
    }
    let drain_ms = drain_from.elapsed().as_secs_f64() * 1e3;
    let end_at = Instant::now();
    sampling.store(false, Ordering::Relaxed);
    sampler.join().unwrap();
    let hwm = proc_kib(pid, "VmHWM").unwrap();

    // Still serving: a fresh tab gets its hello (a viewer's) at once.
    let mut late = Ws::connect(&server.addr).expect("the server still accepts tabs");
    let hello = late.recv_text(Duration::from_secs(5)).unwrap().expect("a hello");
    assert!(hello.contains(r#""type":"hello""#) && hello.contains(r#""role":"viewer""#), "{hello}");
    assert!(server.alive(), "appl teach died: {}", server.stderr_text());
    let stderr = server.stderr_text();
    assert!(!stderr.contains("panicked"), "the server panicked:\n{stderr}");

    // Pace and frames.
    let (pace_quiet, gap_quiet, n_quiet) = pace(&t, quiet_from, load_from);
    let (pace_load, gap_load, n_load) = pace(&t, load_from, load_to);
    // Memory.
    let samples = rss.lock().unwrap().clone();
    let during: Vec<u64> = samples.iter().filter(|r| r.0 >= load_from && r.0 < load_to).map(|r| r.1).collect();
    let rss_peak = *during.iter().max().unwrap();
    let half = during.len() / 2;
    let (first_half, second_half) = (*during[..half].iter().max().unwrap(), *during[half..].iter().max().unwrap());
    let rss_after = samples.last().unwrap().1;
    // Presses.
    let mut latencies: Vec<f64> = Vec::new();
    let mut checked = 0;
    let mut ended_on = 0;
    for p in &t.presses {
        let (at, reply) =
            p.reply.as_ref().unwrap_or_else(|| panic!("press seq {} (tick {}) got no reply", p.seq, p.tick));
        // A press on a trial's last frames is refused once the trial has ended (its windows are
        // labelled at once): only then.
        let trial_ended =
            t.trial_ends.iter().any(|&e| e + Duration::from_millis(200) >= p.sent && e <= *at + Duration::from_secs(1));
        if reply["type"] == "error" && trial_ended && reply["message"].as_str().unwrap_or("").contains("too late") {
            ended_on += 1;
            continue;
        }
        assert_eq!(reply["type"], "ack", "press at tick {}: {reply}", p.tick);
        assert_eq!((reply["tick"].as_u64(), reply["counted"].as_bool()), (Some(p.tick), Some(true)), "{reply}");
        latencies.push((*at - p.sent).as_secs_f64() * 1e3);
        let window = reply["window"].as_u64().unwrap();
        if let Some(label) = t.labels.get(&window) {
            let (s, e) = (label["tick_start"].as_u64().unwrap(), label["tick_end"].as_u64().unwrap());
            assert!(
                s < p.tick && p.tick <= e,
                "the press at tick {} was counted for window {window} [{s}, {e}]",
                p.tick
            );
            assert_eq!(label["value"], "bad", "window {window} had a press: {label}");
            checked += 1;
        } else {
            // Only the last presses may still wait for their label (or a trial ended on them).
            assert!(
                p.sent + Duration::from_millis(1500) > end_at,
                "the press at tick {} (window {window}) never got its label",
                p.tick
            );
        }
    }
    latencies.sort_by(f64::total_cmp);
    let lat_p50 = latencies[latencies.len() / 2];
    let lat_max = *latencies.last().unwrap();
    // The log has every press, with the tick and window it was acknowledged for.
    let log = std::fs::read_to_string(session.join("session.jsonl")).unwrap();
    let logged: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .filter(|v: &serde_json::Value| v["kind"] == "feedback")
        .collect();
    for p in &t.presses {
        let reply = &p.reply.as_ref().unwrap().1;
        if reply["type"] != "ack" {
            continue;
        }
        assert!(
            logged.iter().any(|l| l["seq"] == p.seq && l["tick"] == p.tick && l["window"] == reply["window"]),
            "press seq {} is not in the log as acknowledged",
            p.seq
        );
    }

    let sent = load.flood_sent.load(Ordering::Relaxed);
    let replies = load.flood_replies.load(Ordering::Relaxed);
    let frames_broadcast = t.frames.iter().filter(|f| f.at >= connected && f.at < load_to).count();
    eprintln!(
        "load: {load_s} s with 50 tabs (41 viewers, 6 slow readers, 1 flooder, 1 dropper + the teacher)\n\
         pace: {pace_quiet:.3} quiet ({n_quiet} frame pairs, longest gap {gap_quiet:?}), \
         {pace_load:.3} under load ({n_load} pairs, longest gap {gap_load:?})\n\
         flood: {sent} messages in {flood_secs:.1} s = {:.0}/s, {replies} replies read\n\
         viewers: {} messages, {:.1} MiB read; slow readers got {slow_msgs:?} of ≥ {frames_broadcast} frames when they finally read\n\
         dropped connections: {}; load threads ended {joined_s:.1} s after the load, slow readers drained at {drained_s:.1} s\n\
         presses: {} sent, {ended_on} refused as the trial ended, {checked} labels checked; press→ack p50 {lat_p50:.1} ms, max {lat_max:.1} ms; {drain_ms:.0} ms to answer the last\n\
         server RSS: {:.1} MiB before the load, peak {:.1} MiB (first half {:.1}, second half {:.1}), {:.1} MiB after; VmHWM {:.1} MiB",
        sent as f64 / flood_secs,
        load.viewer_msgs.load(Ordering::Relaxed),
        load.viewer_bytes.load(Ordering::Relaxed) as f64 / (1 << 20) as f64,
        load.dropped.load(Ordering::Relaxed),
        t.presses.len(),
        mib(rss_before),
        mib(rss_peak),
        mib(first_half),
        mib(second_half),
        mib(rss_after),
        mib(hwm),
    );

    assert!(n_quiet > 30 && n_load > 30 * load_s as usize / 2, "too few frames: {n_quiet}, {n_load}");
    assert!((0.9..=1.1).contains(&pace_quiet), "pace without load {pace_quiet:.3}");
    assert!((0.9..=1.1).contains(&pace_load), "the session lost its real-time pace under load: {pace_load:.3}");
    assert!(gap_load < Duration::from_millis(500), "a {gap_load:?} gap between frames under load");
    assert!(sent as f64 / flood_secs > 0.9 * flood as f64, "the flood reached only {:.0}/s", sent as f64 / flood_secs);
    assert!(replies > sent / 20, "the flooder got {replies} replies to {sent} messages");
    assert!(checked >= 5, "only {checked} presses were checked against their labels");
    assert!(lat_max < 1000.0, "a press waited {lat_max:.0} ms for its ack");
    assert!(
        slow_msgs.iter().all(|&n| (n as usize) < frames_broadcast + 700),
        "a slow reader got more than the queue holds: {slow_msgs:?}"
    );
    assert!(
        rss_peak < rss_before + 200 * 1024,
        "the server grew from {:.1} to {:.1} MiB under load",
        mib(rss_before),
        mib(rss_peak)
    );
    assert!(
        second_half < first_half + 32 * 1024,
        "memory kept growing under a steady load: {:.1} → {:.1} MiB",
        mib(first_half),
        mib(second_half)
    );
    drop(late);
    let _ = std::fs::remove_dir_all(&dir);
}
