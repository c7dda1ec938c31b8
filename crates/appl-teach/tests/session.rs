//! The teaching session without a server: labels, modes, deployment, and resuming from a log.

use appl_learn::feedback::{FeedbackScale, Levels};
use appl_learn::observation::Normalization;
use appl_learn::policy::Method;
use appl_learn::train::Hyper;
use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Navigator, run_episode};
use appl_nav::params::ParamSet;
use appl_sim::{Sim, SimConfig};
use appl_teach::learner::InlineLearner;
use appl_teach::log::{self, Header, LOG_VERSION, SessionLog};
use appl_teach::protocol::{Judgement, Mode, Source};
use appl_teach::session::{Event, LabelMade, Resume, SessionConfig, TeachSession, WINDOW_TICKS};
use appl_world::World;
use appl_world::seed::{derive, label};

fn hyper() -> Hyper {
    Hyper {
        batch_size: 16,
        updates_per_sample: 2.0,
        warmup_samples: 4,
        ..Hyper::paper(Method::Discrete, Levels::Discrete(2))
    }
}

fn config(mode: Mode) -> SessionConfig {
    SessionConfig {
        world: World::barn(266).unwrap(),
        mode,
        method: Method::Discrete,
        library: ParamSet::library_all(),
        explore_rate: 0.3,
        normalization: Normalization::default(),
        scale: FeedbackScale::default(),
        sim: SimConfig::noiseless(),
        nav: NavConfig::default(),
        seed: 5,
    }
}

fn session(mode: Mode, resume: Resume) -> TeachSession {
    let h = hyper();
    let learner = InlineLearner::new(h.learner(7, 5).unwrap(), h.clone(), 5);
    TeachSession::new(config(mode), Box::new(learner), resume).unwrap()
}

fn labels(events: &[Event]) -> Vec<LabelMade> {
    events.iter().filter_map(|e| if let Event::Label(l) = e { Some(l.clone()) } else { None }).collect()
}

/// Steps `n` periods, pressing `press` at the listed frame ticks; returns every event.
fn drive(s: &mut TeachSession, n: usize, press: &[(u64, Judgement)]) -> Vec<Event> {
    let mut events = Vec::new();
    for _ in 0..n {
        events.extend(s.step());
        for &(t, v) in press {
            if s.tick() == t {
                s.feedback(t, v, Source::Key).unwrap();
            }
        }
    }
    events
}

#[test]
fn negative_only_silence_is_good_and_a_press_marks_its_own_window_bad() {
    let mut s = session(Mode::NegativeOnly, Resume::default());
    s.start();
    let events = drive(&mut s, 200, &[(57, Judgement::Bad)]);
    let ls = labels(&events);
    assert!(ls.len() >= 15, "{} labels in 10 s", ls.len());
    for l in &ls {
        assert_eq!(l.tick_end - l.tick_start, WINDOW_TICKS);
        let pressed = l.tick_start < 57 && 57 <= l.tick_end;
        assert_eq!(l.value, Some(if pressed { Judgement::Bad } else { Judgement::Good }), "{l:?}");
    }
    assert_eq!(s.label_totals().1, 1);
    // Every label became a sample the learner holds, and it learned.
    let st = s.learner_status();
    assert_eq!(st.samples, ls.len());
    assert!(st.updates > 0);
}

#[test]
fn a_pause_for_lost_attention_voids_the_window_it_cuts_and_a_teachers_pause_does_not() {
    for (voids, expected) in [(true, None), (false, Some(Judgement::Good))] {
        let mut s = session(Mode::NegativeOnly, Resume::default());
        s.start();
        let mut events = drive(&mut s, 25, &[]);
        let cut = s.tick();
        events.extend(s.pause("the page is hidden", voids));
        // Paused, nothing moves.
        events.extend(drive(&mut s, 10, &[]));
        assert_eq!(s.tick(), cut);
        events.extend(s.start());
        // Past the cut window's end and its grace, and a few windows more.
        events.extend(drive(&mut s, 60, &[]));
        let ls = labels(&events);
        let (cut_windows, others): (Vec<_>, Vec<_>) = ls.iter().partition(|l| l.tick_start < cut && cut < l.tick_end);
        assert_eq!(cut_windows.len(), 1, "one window spans tick {cut}: {ls:?}");
        assert_eq!(cut_windows[0].value, expected, "voids = {voids}: {:?}", cut_windows[0]);
        assert!(others.len() >= 4 && others.iter().all(|l| l.value == Some(Judgement::Good)), "{others:?}");
    }
}

#[test]
fn explicit_mode_labels_only_the_windows_someone_pressed_in() {
    let mut s = session(Mode::Explicit, Resume::default());
    s.start();
    let events = drive(&mut s, 200, &[(33, Judgement::Good), (76, Judgement::Bad), (78, Judgement::Good)]);
    let ls = labels(&events);
    let valued: Vec<_> = ls.iter().filter(|l| l.value.is_some()).collect();
    assert_eq!(valued.len(), 2, "{ls:?}");
    assert_eq!(valued[0].value, Some(Judgement::Good));
    // Two presses in one window: the later one decides.
    assert_eq!((valued[1].presses, valued[1].value), (2, Some(Judgement::Good)));
    assert_eq!(s.learner_status().samples, 2);
}

#[test]
fn feedback_outside_a_taught_trial_or_for_unseen_ticks_is_refused() {
    let mut s = session(Mode::NegativeOnly, Resume::default());
    assert!(s.feedback(0, Judgement::Bad, Source::Key).unwrap_err().contains("while a trial is taught"));
    s.start();
    drive(&mut s, 30, &[]);
    assert!(s.feedback(31, Judgement::Bad, Source::Key).unwrap_err().contains("not been shown"));
    assert!(s.feedback(29, Judgement::Good, Source::Key).unwrap_err().contains("negative-only"));
    assert!(s.feedback(29, Judgement::Bad, Source::Key).unwrap().counted);
}

#[test]
fn deploy_drives_the_learned_policy_then_default_with_the_same_seed() {
    // With the simulator's noise on, so that the seed decides the run.
    let cfg = SessionConfig { sim: SimConfig::default(), ..config(Mode::NegativeOnly) };
    let h = hyper();
    let learner = InlineLearner::new(h.learner(7, 5).unwrap(), h.clone(), 5);
    let mut s = TeachSession::new(cfg.clone(), Box::new(learner), Resume::default()).unwrap();
    s.start();
    drive(&mut s, 100, &[]);
    s.deploy();
    let mut result = None;
    for _ in 0..20_000 {
        for e in s.step() {
            if let Event::Deploy(d) = e {
                result = Some(d);
            }
        }
        if result.is_some() {
            break;
        }
    }
    let d = result.expect("the deployment finishes");
    assert_eq!(s.trials().len(), 1);
    assert_eq!(s.trials()[0].outcome.outcome, "aborted");
    // Default's drive equals an independent run of θ1 with the deployment's seed, and not one
    // with another seed.
    let theta1 = |seed: u64| {
        let mut sim = Sim::new(cfg.sim.clone()).unwrap();
        let mut nav = Navigator::new(NavConfig::default(), &ParamSet::default_dwa(), &cfg.sim.laser).unwrap();
        run_episode(&cfg.world, &mut sim, &mut nav, seed, "theta1", false, &mut |_| None).unwrap().record
    };
    let seed = derive(5, &[label("deploy")]);
    let (reference, other) = (theta1(seed), theta1(seed + 1));
    assert_eq!(d.seed, seed);
    assert_eq!(
        (d.default.time_s, d.default.path_length_m, d.default.outcome == "success"),
        (reference.time_s, reference.path_length_m, reference.success)
    );
    assert_ne!(d.default.path_length_m, other.path_length_m, "the seed matters to this run");
    assert!(d.learned.time_s > 0.0);
}

#[test]
fn a_resumed_log_gives_back_its_samples_and_counters_and_drops_a_cut_off_last_line() {
    let dir = std::env::temp_dir().join(format!("appl-teach-resume-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = config(Mode::NegativeOnly);
    let header = Header {
        kind: "session".into(),
        version: LOG_VERSION,
        world: cfg.world.name.clone(),
        method: Method::Discrete,
        mode: Mode::NegativeOnly,
        explore_rate: 0.3,
        seed: 5,
        scale: FeedbackScale::default(),
        library: cfg.library.clone(),
        physics: appl_sim::Physics::Jackal,
    };
    let mut log = SessionLog::create(&dir, &header).unwrap();
    assert!(SessionLog::create(&dir, &header).is_err(), "a log is never overwritten");
    let mut s = session(Mode::NegativeOnly, Resume::default());
    s.start();
    let mut events = drive(&mut s, 120, &[(45, Judgement::Bad)]);
    events.extend(s.next_trial());
    events.extend(drive(&mut s, 60, &[]));
    for e in &events {
        log.record(e).unwrap();
    }
    drop(log);
    let made = labels(&events);
    let labelled = made.iter().filter(|l| l.value.is_some()).count();
    // A crash mid-write leaves half a line.
    let file = dir.join(log::LOG_FILE);
    let mut text = std::fs::read_to_string(&file).unwrap();
    let whole = text.len();
    text.push_str(r#"{"kind":"sample","episode":2,"ti"#);
    std::fs::write(&file, &text).unwrap();

    let r = log::read(&dir).unwrap();
    assert_eq!(r.header, header);
    assert_eq!(r.dropped_tail, text.len() - whole);
    assert_eq!(std::fs::read_to_string(&file).unwrap().len(), whole, "the partial line is cut off");
    assert_eq!(r.samples.len(), labelled);
    assert_eq!((r.resume.good + r.resume.bad) as usize, labelled);
    assert_eq!(r.resume.bad, 1);
    assert_eq!(r.resume.trials.len(), 1, "the first trial ended (aborted) when the second began");
    assert_eq!(r.resume.next_window, made.last().unwrap().window + 1);
    // A session resumed from it goes on numbering trials, ticks and windows.
    let mut again = session(Mode::NegativeOnly, r.resume.clone());
    again.learner().preload(r.samples.clone());
    assert_eq!(again.learner_status().samples, labelled);
    again.start();
    assert_eq!(again.trial(), 2);
    let more = labels(&drive(&mut again, 40, &[]));
    assert!(more[0].window >= r.resume.next_window && more[0].tick_start >= r.resume.tick);
    // A corrupt line in the middle is an error naming the line.
    let mut lines: Vec<String> = std::fs::read_to_string(&file).unwrap().lines().map(String::from).collect();
    lines[3] = "{oops".into();
    std::fs::write(&file, lines.join("\n") + "\n").unwrap();
    let err = log::read(&dir).err().expect("a corrupt line is refused").to_string();
    assert!(err.contains("line 4") && err.contains("session.jsonl"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn continuous_apple_can_be_taught_too() {
    let h = Hyper { method: Method::Continuous, ..hyper() };
    let cfg = SessionConfig { method: Method::Continuous, ..config(Mode::NegativeOnly) };
    let learner = InlineLearner::new(h.learner(7, 5).unwrap(), h.clone(), 5);
    let mut s = TeachSession::new(cfg, Box::new(learner), Resume::default()).unwrap();
    s.start();
    let events = drive(&mut s, 200, &[(57, Judgement::Bad)]);
    let ls = labels(&events);
    assert!(ls.iter().all(|l| l.set.is_none() && l.set_name == "apple-cont"), "continuous θ, not a library set");
    assert_eq!(ls.iter().filter(|l| l.value == Some(Judgement::Bad)).count(), 1);
    assert!(s.learner_status().updates > 0);
    let (per_set, active) = s.predictions();
    assert_eq!(per_set.len(), 7);
    assert!(per_set.iter().chain([&active]).all(|p| (0.0..=1.0).contains(p)), "{per_set:?} {active}");
    // Logged samples carry the applied θ in box coordinates.
    let sample = events.iter().find_map(|e| if let Event::Sample(s) = e { Some(s.clone()) } else { None }).unwrap();
    assert!(matches!(sample.action, appl_learn::record::LoggedAction::Theta(ref t) if t.len() == 8));
}
