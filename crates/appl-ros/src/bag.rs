//! A `rosbag record` of a teaching run, read back as the samples an `appl ros teach` session
//! would have made of the same messages (`appl train --from-rosbag`). No ROS master is needed:
//! the bag (format 2.0, uncompressed, bz2 or lz4 chunks) is read with the `rosbag` crate and
//! each message body decoded with the generated types ([`crate::msgs`]).
//!
//! The recording is replayed in steps of [`TICK_S`] of its own time (the time each message was
//! received by the recorder, as a live node sees it arrive) through the robot session itself
//! ([`RobotTeach::replay`]): the scan, plan and odometry → x exactly as `appl ros deploy` and
//! `appl ros teach` build it ([`crate::decide::observe`], with the same staleness rule), the
//! Joy messages of each step → presses with the `[joystick]` mapping, and the half-second
//! windows, labels, the joystick-silence pause and the trials by appl-teach's rules. What is
//! not replayed is the choice of θ: each half-second takes the θ that was in force on the
//! robot at its middle, from the dynamic_reconfigure servers' `parameter_updates` (the
//! planner's 7 values from TrajectoryPlannerROS, inflation_radius from the local costmap's
//! inflater layer, else the global one's); a server with no recorded update, and any time
//! before its first one, stands at the θ given instead (`--params`), with a note saying so.
//!
//! Bad input is an error naming the file, the topic and the field: not a bag, a bag cut short
//! or never closed, a topic absent or of another type, a message that does not decode, a scan
//! with NaN ranges or a size its header contradicts, no Joy messages. Plans and odometry that
//! cannot be used (empty, another frame) are what a live session would meet, and are handled
//! as it handles them: no half-second is judged while they last.

use crate::config::RosConfig;
use crate::decide::{self, Inputs};
use crate::msgs::{dynamic_reconfigure as dr, nav_msgs, sensor_msgs};
use crate::reconfigure::{Value, Values};
use crate::ros1;
use crate::scan;
use crate::teach::{Output, RobotTeach, RobotTeachConfig, TICK_S};
use appl_learn::dataset::Action;
use appl_learn::feedback::FeedbackScale;
use appl_learn::observation::Normalization;
use appl_learn::policy::{Method, box_from_theta};
use appl_nav::params::{DIM, PARAMS, ParamSet};
use appl_teach::protocol::Mode;
use appl_teach::session::Event;
use appl_teach::session::WINDOW_TICKS;
use appl_teach::windows::Pick;
use roslibrust::RosMessageType;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// A feedback window's length, s.
const WINDOW_S: f64 = WINDOW_TICKS as f64 * TICK_S;

/// How a bag is turned into samples.
#[derive(Clone, Debug)]
pub struct BagOptions {
    /// Topic and service names and the joystick mapping (`--config`).
    pub config: RosConfig,
    /// The teaching mode the teacher pressed in.
    pub mode: Mode,
    /// Discrete APPLE (a sample's action is its library set) or continuous (box coordinates).
    pub method: Method,
    pub library: Vec<ParamSet>,
    /// θ for a server with no recorded update (and before its first one).
    pub fallback: ParamSet,
    pub normalization: Normalization,
    pub scale: FeedbackScale,
}

/// Why a bag cannot be used. Each names the file and, where there is one, the topic.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{}: cannot be read: {error}", file.display())]
    Io { file: PathBuf, error: std::io::Error },
    #[error("{}: not a ROS 1 bag: {why}", file.display())]
    NotABag { file: PathBuf, why: String },
    #[error("{}: {why}", file.display())]
    Damaged { file: PathBuf, why: String },
    #[error("{}: topic {topic} (`{field}` in --config): {why}", file.display())]
    Topic { file: PathBuf, topic: String, field: &'static str, why: String },
    #[error("{}: {topic} message {index} (t = {time_s:.2} s into the bag): {why}", file.display())]
    Message { file: PathBuf, topic: String, index: usize, time_s: f64, why: String },
    #[error("{}: {why}", file.display())]
    Options { file: PathBuf, why: String },
}

/// What replaying a bag gave.
#[derive(Clone, Debug, Default)]
pub struct Replay {
    /// What the session produced, in order: labels, samples, trials, presses, pauses (never
    /// `Apply`: nothing is picked). Sample lines of discrete APPLE whose θ is not a library set
    /// are left out (see `outside_library`).
    pub outputs: Vec<Output>,
    /// Lines for the person: θ fallbacks, unreadable Joy messages, time without an observation.
    pub notes: Vec<String>,
    /// Messages read per topic of interest.
    pub messages: BTreeMap<String, usize>,
    /// From the first message to the last, s.
    pub duration_s: f64,
    /// Labelled (good or bad) half-seconds whose sample is kept.
    pub labelled: usize,
    /// Labelled half-seconds left out: their θ is not one of the library's sets (discrete APPLE).
    pub outside_library: usize,
}

/// The bag's header says where its index is; `rosbag` needs a bag that was closed.
fn check_header(file: &Path, head: &[u8], len: u64) -> Result<(), BagError> {
    const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
    let not_a_bag = |why: String| BagError::NotABag { file: file.into(), why };
    if !head.starts_with(MAGIC) {
        if head.starts_with(b"#ROSBAG V") {
            let version: String = head[9..].iter().take(8).take_while(|&&b| b != b'\n').map(|&b| b as char).collect();
            return Err(not_a_bag(format!(
                "bag format {version}; only 2.0 (what ROS 1's rosbag writes) is read (`rosbag fix` converts 1.2)"
            )));
        }
        if head.starts_with(&[0x89, b'M', b'C', b'A', b'P']) {
            return Err(not_a_bag("it is an MCAP file (ROS 2), not a ROS 1 bag".into()));
        }
        return Err(not_a_bag("it does not start with `#ROSBAG V2.0`".into()));
    }
    let damaged = |why: String| BagError::Damaged { file: file.into(), why };
    let rest = &head[MAGIC.len()..];
    let u32_at = |b: &[u8], at: usize| b.get(at..at + 4).map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]));
    let header_len = u32_at(rest, 0).ok_or_else(|| damaged("it is cut short inside its header".into()))? as usize;
    let fields = rest.get(4..4 + header_len).ok_or_else(|| damaged("it is cut short inside its header".into()))?;
    let mut at = 0;
    let (mut op, mut index_pos) = (None, None);
    while at < fields.len() {
        let n = u32_at(fields, at).ok_or_else(|| damaged("its header is malformed".into()))? as usize;
        let field = fields.get(at + 4..at + 4 + n).ok_or_else(|| damaged("its header is malformed".into()))?;
        at += 4 + n;
        let Some(eq) = field.iter().position(|&b| b == b'=') else {
            return Err(damaged("its header has a field without `=`".into()));
        };
        match (&field[..eq], &field[eq + 1..]) {
            (b"op", v) => op = v.first().copied(),
            (b"index_pos", v) if v.len() == 8 => {
                index_pos = Some(u64::from_le_bytes([v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7]]))
            }
            _ => {}
        }
    }
    if op != Some(0x03) {
        return Err(damaged("its first record is not a bag header".into()));
    }
    // Where the chunks begin: after the header record's padding.
    let padding = u32_at(rest, 4 + header_len).ok_or_else(|| damaged("it is cut short inside its header".into()))?;
    let start = (MAGIC.len() + 8 + header_len) as u64 + u64::from(padding);
    match index_pos {
        None => Err(damaged("its header has no index_pos".into())),
        Some(p) if p != 0 && p < start => {
            Err(damaged(format!("its header is corrupt: the index at byte {p} would start inside the header")))
        }
        Some(0) => Err(damaged(
            "the bag has no index (index_pos 0): the recording was not closed (rosbag record killed, or still running); `rosbag reindex` repairs it"
                .into(),
        )),
        Some(p) if p > len => Err(damaged(format!(
            "the bag is truncated: its index starts at byte {p}, but the file has {len} bytes (copy it again; `rosbag reindex` may recover the messages before the cut)"
        ))),
        Some(_) => Ok(()),
    }
}

/// A decoded message and when the recorder received it (s since the bag's first message).
struct Timed<T> {
    t: f64,
    msg: T,
}

/// The topics of interest, their `--config` fields and types.
struct Wanted {
    topic: String,
    field: &'static str,
    descriptor: roslibrust::MessageDescriptor,
}

#[derive(Default)]
struct Raw {
    /// (receipt time, ns; body) per wanted topic index.
    bodies: Vec<Vec<(u64, Vec<u8>)>>,
    first_ns: Option<u64>,
    last_ns: u64,
    /// Every topic in the bag and its type, for error messages.
    topics: BTreeMap<String, String>,
}

fn md5_hex(md5: &[u8; 16]) -> String {
    md5.iter().map(|b| format!("{b:02x}")).collect()
}

fn read_raw(file: &Path, wanted: &[Wanted]) -> Result<Raw, BagError> {
    let io = |error: std::io::Error| BagError::Io { file: file.into(), error };
    let len = std::fs::metadata(file).map_err(io)?.len();
    let mut head = vec![0u8; 4096.min(len as usize)];
    {
        use std::io::Read;
        std::fs::File::open(file).map_err(io)?.read_exact(&mut head).map_err(io)?;
    }
    check_header(file, &head, len)?;
    let bag = rosbag::RosBag::new(file).map_err(io)?;
    let damaged = |why: String| BagError::Damaged { file: file.into(), why };
    let mut raw = Raw { bodies: wanted.iter().map(|_| Vec::new()).collect(), ..Raw::default() };
    // Connection id → indices into `wanted` (none: a topic not used here).
    let mut connections: HashMap<u32, Vec<usize>> = HashMap::new();
    for (chunk_no, record) in bag.chunk_records().enumerate() {
        let record = record.map_err(|e| damaged(format!("chunk record {chunk_no}: {e}")))?;
        let rosbag::ChunkRecord::Chunk(chunk) = record else { continue };
        for message in chunk.messages() {
            let message = message.map_err(|e| {
                damaged(format!("inside chunk record {chunk_no} ({:?} compression): {e}", chunk.compression))
            })?;
            match message {
                rosbag::MessageRecord::Connection(c) => {
                    raw.topics.insert(c.topic.to_string(), c.tp.to_string());
                    let indices: Vec<usize> = (0..wanted.len()).filter(|&i| wanted[i].topic == c.topic).collect();
                    for w in indices.iter().map(|&i| &wanted[i]) {
                        let (tp, md5) = (w.descriptor.ros_type_name, w.descriptor.md5sum);
                        if c.tp != tp || md5_hex(&c.md5sum) != md5 {
                            return Err(BagError::Topic {
                                file: file.into(),
                                topic: w.topic.clone(),
                                field: w.field,
                                why: format!(
                                    "recorded as {} (md5 {}), but it must be {tp} (md5 {md5})",
                                    c.tp,
                                    md5_hex(&c.md5sum)
                                ),
                            });
                        }
                    }
                    connections.insert(c.id, indices);
                }
                rosbag::MessageRecord::MessageData(m) => {
                    let Some(indices) = connections.get(&m.conn_id) else {
                        return Err(damaged(format!(
                            "a message on connection {} comes before its connection record",
                            m.conn_id
                        )));
                    };
                    raw.first_ns = Some(raw.first_ns.map_or(m.time, |f: u64| f.min(m.time)));
                    raw.last_ns = raw.last_ns.max(m.time);
                    for &i in indices {
                        raw.bodies[i].push((m.time, m.data.to_vec()));
                    }
                }
            }
        }
    }
    for bodies in &mut raw.bodies {
        // In receipt order (the recorder writes them so; a merged bag may not be).
        bodies.sort_by_key(|(t, _)| *t);
    }
    Ok(raw)
}

fn decode<T: RosMessageType>(body: &[u8]) -> Result<T, String> {
    let len = u32::try_from(body.len()).map_err(|_| "the message is over 4 GiB".to_string())?;
    roslibrust_serde_rosmsg::from_slice_known_length(body, len)
        .map_err(|e| format!("cannot be decoded as {}: {e}", T::DESCRIPTION.ros_type_name))
}

/// θ's values from a server's configuration: (θ index, parameter name) pairs.
fn config_value(values: &Values, name: &str) -> Option<f64> {
    values.get(name).map(|v| match *v {
        Value::Int(i) => i as f64,
        Value::Double(d) => d,
        Value::Bool(b) => f64::from(u8::from(b)),
    })
}

/// The θ in force at each time, from the recorded `parameter_updates`.
struct ThetaTimeline {
    fallback: ParamSet,
    /// (time, θ) sorted: every recorded change, in order, with each server's latest values.
    changes: Vec<(f64, [f64; DIM])>,
}

impl ThetaTimeline {
    fn at(&self, t: f64) -> [f64; DIM] {
        let i = self.changes.partition_point(|(at, _)| *at <= t);
        if i == 0 { self.fallback.values } else { self.changes[i - 1].1 }
    }
}

/// The pick a half-second ran with, and whether θ had to be clipped onto the paper's box.
fn pick_of(values: [f64; DIM], method: Method, library: &[ParamSet]) -> (Pick, bool) {
    let close = |i: usize, lib: f64, v: f64| {
        if PARAMS[i].integer { lib.trunc() == v.trunc() } else { (lib - v).abs() <= 1e-6 * lib.abs().max(1.0) }
    };
    let k = library.iter().position(|s| (0..DIM).all(|i| close(i, s.values[i], values[i])));
    let name = k.map_or_else(|| "recorded".to_string(), |k| library[k].name.clone());
    let theta = ParamSet { name, values };
    let boxed = box_from_theta(&theta);
    let clipped = boxed.iter().any(|a| a.abs() > 1.0);
    let boxed = boxed.map(|a| a.clamp(-1.0, 1.0));
    match (method, k) {
        (Method::Discrete, Some(k)) => {
            (Pick { theta: library[k].clone(), set: Some(k), action: Action::Set(k as u16), exploring: false }, false)
        }
        // Discrete APPLE cannot learn from a θ outside its library: its samples are left out.
        _ => (Pick { theta, set: None, action: Action::Theta(boxed), exploring: false }, clipped),
    }
}

/// Reads `file` and replays it as a robot teaching session; see the module's header.
pub fn read(file: &Path, options: &BagOptions) -> Result<Replay, BagError> {
    let opt_err = |why: String| BagError::Options { file: file.into(), why };
    if !matches!(options.method, Method::Discrete | Method::Continuous) {
        return Err(opt_err(format!("method {}: a bag trains APPLE (apple-disc or apple-cont)", options.method)));
    }
    options.fallback.validate().map_err(|e| opt_err(format!("the fallback θ: {e}")))?;
    let c = &options.config;
    let updates = |service: &str| format!("{}/parameter_updates", RosConfig::server_namespace(service));
    let wanted = vec![
        Wanted { topic: c.topics.scan.clone(), field: "topics.scan", descriptor: sensor_msgs::LaserScan::DESCRIPTION },
        Wanted { topic: c.topics.plan.clone(), field: "topics.plan", descriptor: nav_msgs::Path::DESCRIPTION },
        Wanted {
            topic: c.topics.odometry.clone(),
            field: "topics.odometry",
            descriptor: nav_msgs::Odometry::DESCRIPTION,
        },
        Wanted { topic: c.joystick.topic.clone(), field: "joystick.topic", descriptor: sensor_msgs::Joy::DESCRIPTION },
        Wanted { topic: updates(&c.services.planner), field: "services.planner", descriptor: dr::Config::DESCRIPTION },
        Wanted {
            topic: updates(&c.services.local_inflater),
            field: "services.local_inflater",
            descriptor: dr::Config::DESCRIPTION,
        },
        Wanted {
            topic: updates(&c.services.global_inflater),
            field: "services.global_inflater",
            descriptor: dr::Config::DESCRIPTION,
        },
    ];
    let raw = read_raw(file, &wanted)?;
    let Some(t0) = raw.first_ns else {
        return Err(BagError::Damaged { file: file.into(), why: "the bag holds no messages".into() });
    };
    let secs = |ns: u64| (ns - t0) as f64 * 1e-9;
    // A week of messages is far beyond any teaching run: times that far apart are corrupt.
    if secs(raw.last_ns) > 7.0 * 86_400.0 {
        return Err(BagError::Damaged {
            file: file.into(),
            why: format!("its message times span {:.0} s: some are corrupt", secs(raw.last_ns)),
        });
    }
    let recorded: Vec<String> = raw.topics.iter().map(|(t, ty)| format!("{t} ({ty})")).collect();
    for (w, bodies) in wanted.iter().zip(&raw.bodies).take(4) {
        if bodies.is_empty() {
            let why = if raw.topics.contains_key(&w.topic) { "has no messages" } else { "was not recorded" };
            return Err(BagError::Topic {
                file: file.into(),
                topic: w.topic.clone(),
                field: w.field,
                why: format!(
                    "{why} ({}); the bag has: {}",
                    w.descriptor.ros_type_name,
                    if recorded.is_empty() { "no topics".to_string() } else { recorded.join(", ") }
                ),
            });
        }
    }
    fn decode_all<T: RosMessageType>(
        file: &Path,
        w: &Wanted,
        bodies: &[(u64, Vec<u8>)],
        secs: impl Fn(u64) -> f64,
        check: impl Fn(&T) -> Result<(), String>,
    ) -> Result<Vec<Timed<T>>, BagError> {
        bodies
            .iter()
            .enumerate()
            .map(|(index, (ns, body))| {
                let err = |why: String| BagError::Message {
                    file: file.into(),
                    topic: w.topic.clone(),
                    index,
                    time_s: secs(*ns),
                    why,
                };
                let msg: T = decode(body).map_err(err)?;
                check(&msg).map_err(err)?;
                Ok(Timed { t: secs(*ns), msg })
            })
            .collect()
    }
    let target = scan::target_angles(&appl_sim::LaserConfig::default());
    let scans: Vec<Timed<sensor_msgs::LaserScan>> = decode_all(file, &wanted[0], &raw.bodies[0], secs, |m| {
        scan::resample(&ros1::scan_input(m), &target).map(|_| ()).map_err(|e| e.to_string())
    })?;
    let plans: Vec<Timed<nav_msgs::Path>> = decode_all(file, &wanted[1], &raw.bodies[1], secs, |_| Ok(()))?;
    let odoms: Vec<Timed<nav_msgs::Odometry>> = decode_all(file, &wanted[2], &raw.bodies[2], secs, |_| Ok(()))?;
    let joys: Vec<Timed<sensor_msgs::Joy>> = decode_all(file, &wanted[3], &raw.bodies[3], secs, |_| Ok(()))?;
    let configs: Vec<Vec<Timed<dr::Config>>> =
        (4..7).map(|i| decode_all(file, &wanted[i], &raw.bodies[i], secs, |_| Ok(()))).collect::<Result<_, _>>()?;

    let mut replay = Replay {
        messages: wanted.iter().zip(&raw.bodies).map(|(w, b)| (w.topic.clone(), b.len())).collect(),
        duration_s: secs(raw.last_ns),
        ..Replay::default()
    };
    let timeline = theta_timeline(options, &wanted[4..], &configs, &mut replay.notes);

    let cfg = RobotTeachConfig {
        mode: options.mode,
        library: options.library.clone(),
        explore_rate: 0.0,
        normalization: options.normalization,
        scale: options.scale.clone(),
        joystick: c.joystick.clone(),
        seed: 0,
    };
    let mut session = RobotTeach::replay(cfg).map_err(opt_err)?;
    let (mut next_scan, mut next_plan, mut next_odom, mut next_joy) = (0, 0, 0, 0);
    let latest = |next: &mut usize, t: f64, times: &dyn Fn(usize) -> Option<f64>| {
        while times(*next).is_some_and(|at| at <= t) {
            *next += 1;
        }
        next.checked_sub(1)
    };
    let mut unobserved: BTreeMap<&'static str, (u64, String)> = BTreeMap::new();
    let mut notes_seen = std::collections::BTreeSet::new();
    let steps = (replay.duration_s / TICK_S).ceil() as u64 + 1;
    let mut outputs = Vec::new();
    for k in 1..=steps {
        let t = k as f64 * TICK_S;
        let s = latest(&mut next_scan, t, &|i| scans.get(i).map(|m| m.t));
        let p = latest(&mut next_plan, t, &|i| plans.get(i).map(|m| m.t));
        let o = latest(&mut next_odom, t, &|i| odoms.get(i).map(|m| m.t));
        let first_joy = next_joy;
        latest(&mut next_joy, t, &|i| joys.get(i).map(|m| m.t));
        let plan_poses = p.map(|i| ros1::path_poses(&plans[i].msg)).unwrap_or_default();
        let inputs = Inputs {
            scan: s.map(|i| (ros1::scan_input(&scans[i].msg), t - scans[i].t)),
            plan: p.map(|i| (ros1::plan_input(&plans[i].msg, &plan_poses), t - plans[i].t)),
            odom: o.map(|i| (ros1::odom_input(&odoms[i].msg), t - odoms[i].t)),
            time: t,
        };
        let observed = decide::observe(&inputs, &target, c.stale_after_s);
        if let Err(e) = &observed {
            let entry = unobserved.entry(e.kind()).or_insert((0, e.to_string()));
            entry.0 += 1;
        }
        let buttons: Vec<&[i32]> = joys[first_joy..next_joy].iter().map(|j| j.msg.buttons.as_slice()).collect();
        // The half-second opening now runs until t + 0.5 s: it is credited to the θ in force
        // for most of it.
        let (pick, clipped) = pick_of(timeline.at(t + 0.5 * WINDOW_S), options.method, &options.library);
        if clipped && options.method == Method::Continuous {
            outputs.push(Output::Note(format!(
                "θ {} lies outside the paper's box: its samples are clipped onto the box (continuous APPLE)",
                pick.theta.describe()
            )));
        }
        let out = session.step_recorded(observed.as_ref().map_err(|e| e.to_string()), &buttons, &pick);
        outputs.extend(out);
    }
    outputs.extend(session.finish());
    for o in outputs {
        match &o {
            Output::Note(n) => {
                if notes_seen.insert(n.clone()) {
                    replay.notes.push(n.clone());
                }
                continue;
            }
            Output::Apply(_) => continue,
            Output::Session(Event::Sample(s)) => {
                let outside = options.method == Method::Discrete
                    && matches!(s.action, appl_learn::record::LoggedAction::Theta(_));
                match (outside, s.feedback.is_some()) {
                    (true, true) => replay.outside_library += 1,
                    (false, true) => replay.labelled += 1,
                    _ => {}
                }
                if outside {
                    continue;
                }
            }
            _ => {}
        }
        replay.outputs.push(o);
    }
    for (kind, (ticks, first)) in unobserved {
        replay.notes.push(format!(
            "no observation for {:.1} s of the bag ({kind}; first: {first}): no half-second was judged then, as live",
            ticks as f64 * TICK_S
        ));
    }
    if replay.outside_library > 0 {
        replay.notes.push(format!(
            "{} labelled half-seconds ran a θ that is not one of the library's sets: discrete APPLE cannot learn from them (they are left out; --method apple-cont can)",
            replay.outside_library
        ));
    }
    Ok(replay)
}

/// The θ in force over the bag, from the planner's and the inflaters' recorded updates.
fn theta_timeline(
    options: &BagOptions,
    wanted: &[Wanted],
    configs: &[Vec<Timed<dr::Config>>],
    notes: &mut Vec<String>,
) -> ThetaTimeline {
    let names = &options.config.planner_names;
    let planner_names: [(usize, &str); 7] = [
        (0, "max_vel_x"),
        (1, "max_vel_theta"),
        (2, "vx_samples"),
        (3, "vtheta_samples"),
        (4, "occdist_scale"),
        (5, names.path_distance_bias.as_str()),
        (6, names.goal_distance_bias.as_str()),
    ];
    let fallback = &options.fallback;
    let (planner, local, global) = (&configs[0], &configs[1], &configs[2]);
    // The inflation radius: the local costmap's (as `reconfigure::theta_of`), else the global's.
    let (inflater, inflater_wanted) = if local.is_empty() { (global, &wanted[2]) } else { (local, &wanted[1]) };
    if planner.is_empty() {
        notes.push(format!(
            "no dynamic_reconfigure updates on {}: the planner's 7 values of θ are those of --params ({}) throughout",
            wanted[0].topic, fallback.name
        ));
    } else if planner[0].t > 0.5 {
        notes.push(format!(
            "the first update on {} is {:.1} s into the bag: until then the planner's values are those of --params ({})",
            wanted[0].topic, planner[0].t, fallback.name
        ));
    }
    if inflater.is_empty() {
        notes.push(format!(
            "no dynamic_reconfigure updates on {} or {}: inflation_radius is that of --params ({}) throughout",
            wanted[1].topic, wanted[2].topic, fallback.name
        ));
    }
    let mut events: Vec<(f64, bool, Values)> = planner
        .iter()
        .map(|m| (m.t, true, ros1::values_of(&m.msg)))
        .chain(inflater.iter().map(|m| (m.t, false, ros1::values_of(&m.msg))))
        .collect();
    events.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut values = fallback.values;
    let mut missing = std::collections::BTreeSet::new();
    let mut changes = Vec::with_capacity(events.len());
    for (t, is_planner, config) in events {
        let mut set = |i: usize, name: &str, topic: &str| match config_value(&config, name) {
            Some(v) if v.is_finite() => values[i] = v,
            _ => {
                if missing.insert((topic.to_string(), name.to_string())) {
                    notes.push(format!(
                        "an update on {topic} has no `{name}`: θ keeps the value it had (at first, --params's)"
                    ));
                }
            }
        };
        if is_planner {
            for (i, name) in planner_names {
                set(i, name, &wanted[0].topic);
            }
        } else {
            set(7, "inflation_radius", &inflater_wanted.topic);
        }
        changes.push((t, values));
    }
    ThetaTimeline { fallback: fallback.clone(), changes }
}

#[cfg(test)]
mod tests {
    use super::*;
    use appl_teach::protocol::Judgement;
    use appl_teach::session::LabelMade;
    use std::process::Command;

    /// Writes a small bag the way `rosbag record` does (python3-rosbag): 8 s of a scan, a plan
    /// and odometry at 20 Hz; a joystick at 20 Hz for the first 6 s with B held from 2.0 to
    /// 2.2 s; the planner's updates at 0 s (θ1) and 3 s (θ4), the local inflater's at 0 s and 3 s.
    /// `variant`: "nan" (scan 50 has a NaN), "size" (scan 50 has 100 ranges), "nojoy",
    /// "noupdates", "short" (the joystick's messages have 2 buttons).
    const WRITE_BAG: &str = r#"
import sys, rosbag, rospy
from sensor_msgs.msg import LaserScan, Joy
from nav_msgs.msg import Path, Odometry
from geometry_msgs.msg import PoseStamped
from dynamic_reconfigure.msg import Config, DoubleParameter, IntParameter
out, compression, variant = sys.argv[1], sys.argv[2], sys.argv[3]
bag = rosbag.Bag(out, "w", compression=compression, chunk_threshold=64 * 1024)
T0 = 1000.0
def at(t):
    return rospy.Time.from_sec(T0 + t)
def planner(v):
    c = Config()
    for name, x in zip(["max_vel_x", "max_vel_theta", "occdist_scale", "path_distance_bias", "goal_distance_bias"], [v[0], v[1], v[4], v[5], v[6]]):
        c.doubles.append(DoubleParameter(name, x))
    c.doubles.append(DoubleParameter("min_vel_theta", -v[1]))
    c.ints.append(IntParameter("vx_samples", int(v[2])))
    c.ints.append(IntParameter("vtheta_samples", int(v[3])))
    return c
def inflater(r):
    c = Config()
    c.doubles.append(DoubleParameter("inflation_radius", r))
    return c
theta1 = [0.5, 1.57, 6, 20, 0.1, 0.75, 1.0, 0.3]
theta4 = [1.91, 1.70, 10, 47, 0.08, 0.71, 0.35, 0.23]
if variant != "noupdates":
    for t, v in [(0.0, theta1), (3.0, theta4)]:
        bag.write("/move_base/TrajectoryPlannerROS/parameter_updates", planner(v), at(t))
        bag.write("/move_base/local_costmap/inflater_layer/parameter_updates", inflater(v[7]), at(t))
for i in range(160):
    t = 0.05 * i
    s = LaserScan()
    s.header.stamp = at(t); s.header.frame_id = "front_laser"
    s.angle_min, s.angle_max = -2.35619449, 2.35619449
    s.angle_increment = 4.71238898 / 719
    s.range_min, s.range_max = 0.1, 30.0
    s.ranges = [1.0 + 0.001 * (j % 100) for j in range(720)]
    if i == 50 and variant == "nan":
        s.ranges[7] = float("nan")
    if i == 50 and variant == "size":
        s.ranges = [2.0] * 100
    bag.write("/front/scan", s, at(t))
    p = Path(); p.header.stamp = at(t); p.header.frame_id = "odom"
    for k in range(40):
        q = PoseStamped(); q.header.frame_id = "odom"
        q.pose.position.x = 0.02 * i + 0.025 * k; q.pose.orientation.w = 1.0
        p.poses.append(q)
    bag.write("/move_base/TrajectoryPlannerROS/global_plan", p, at(t))
    o = Odometry(); o.header.stamp = at(t); o.header.frame_id = "odom"
    o.pose.pose.position.x = 0.02 * i; o.pose.pose.orientation.w = 1.0
    o.twist.twist.linear.x = 0.4
    bag.write("/odometry/filtered", o, at(t))
    if t < 6.0 and variant != "nojoy":
        j = Joy(); j.header.stamp = at(t + 0.01)
        j.axes = [0.0] * 8
        j.buttons = [0] * 11 if variant != "short" else [0, 0]
        if 2.0 <= t < 2.2 and variant != "short":
            j.buttons[1] = 1
        bag.write("/bluetooth_teleop/joy", j, at(t + 0.01))
bag.close()
"#;

    fn python3() -> &'static str {
        if Path::new("/usr/bin/python3").is_file() { "/usr/bin/python3" } else { "python3" }
    }

    /// Why bags cannot be written here, if they cannot.
    fn missing() -> Option<String> {
        let ok = Command::new(python3())
            .args(["-c", "import rosbag, roslz4, sensor_msgs.msg, nav_msgs.msg, dynamic_reconfigure.msg"])
            .output()
            .is_ok_and(|o| o.status.success());
        if ok {
            None
        } else {
            Some("Debian's python3 cannot import rosbag, roslz4 and the message packages (Debian: apt-get install python3-rosbag python3-roslz4 python3-sensor-msgs python3-nav-msgs python3-dynamic-reconfigure)".into())
        }
    }

    /// A bag written by python3-rosbag, or None (and why) when ROS is not installed.
    fn bag(name: &str, compression: &str, variant: &str) -> Option<PathBuf> {
        if let Some(why) = missing() {
            assert!(std::env::var_os("APPL_REQUIRE_ROS").is_none(), "APPL_REQUIRE_ROS is set but {why}");
            eprintln!("skipping the bag test: {why}");
            return None;
        }
        let dir = std::env::temp_dir().join(format!("appl-bag-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join(format!("{name}-{compression}-{variant}.bag"));
        let o = Command::new(python3())
            .args(["-c", WRITE_BAG, file.to_str().unwrap(), compression, variant])
            .output()
            .unwrap();
        assert!(o.status.success(), "writing the bag: {}", String::from_utf8_lossy(&o.stderr));
        Some(file)
    }

    fn options(mode: Mode, method: Method) -> BagOptions {
        let hyper = appl_teach::learner::teach_hyper(method);
        BagOptions {
            config: RosConfig::default(),
            mode,
            method,
            library: ParamSet::library_all(),
            fallback: ParamSet::default_dwa(),
            normalization: hyper.normalization,
            scale: hyper.scale,
        }
    }

    fn labels(r: &Replay) -> Vec<LabelMade> {
        r.outputs
            .iter()
            .filter_map(|o| if let Output::Session(Event::Label(l)) = o { Some(l.clone()) } else { None })
            .collect()
    }

    fn samples(r: &Replay) -> Vec<appl_learn::record::LoggedSample> {
        r.outputs
            .iter()
            .filter_map(|o| if let Output::Session(Event::Sample(s)) = o { Some((**s).clone()) } else { None })
            .collect()
    }

    fn count(r: &Replay, f: impl Fn(&Output) -> bool) -> usize {
        r.outputs.iter().filter(|o| f(o)).count()
    }

    #[test]
    fn a_recorded_run_gives_the_windows_labels_theta_and_pause_of_a_live_session() {
        let Some(file) = bag("run", "none", "") else { return };
        let r = read(&file, &options(Mode::NegativeOnly, Method::Discrete)).unwrap();
        assert_eq!(r.messages["/front/scan"], 160);
        assert_eq!(r.messages["/bluetooth_teleop/joy"], 120);
        assert!((r.duration_s - 7.95).abs() < 1e-6, "{}", r.duration_s);
        let l = labels(&r);
        // The joystick is heard from 0.01 s (step 1) to 5.96 s (step 120): a window opens every
        // 10 steps from step 1 until the pause at step 151 (1.5 s of silence).
        let starts: Vec<u64> = l.iter().map(|l| l.tick_start).collect();
        assert_eq!(starts, (0..15).map(|k| 1 + 10 * k).collect::<Vec<_>>(), "{l:?}");
        let value = |w: &LabelMade| w.value;
        // B from 2.01 s (step 41): the window (31, 41].
        let bad: Vec<u64> = l.iter().filter(|w| value(w) == Some(Judgement::Bad)).map(|w| w.tick_start).collect();
        assert_eq!(bad, vec![31]);
        // Windows the joystick was not heard through have no label.
        for w in &l {
            assert_eq!(value(w).is_none(), w.tick_end > 120, "{w:?}");
        }
        assert_eq!(r.labelled, 11);
        assert_eq!(count(&r, |o| matches!(o, Output::Pause { tick: 151, .. })), 1);
        assert_eq!(count(&r, |o| matches!(o, Output::Pause { .. })), 1);
        assert_eq!(count(&r, |o| matches!(o, Output::GoOn { tick: 1, .. })), 1);
        assert_eq!(count(&r, |o| matches!(o, Output::Feedback { value: Judgement::Bad, counted: true, .. })), 1);
        // θ1 until the update at 3 s, θ4 for the windows that ran mostly after it.
        for w in &l {
            let expected = if w.tick_start <= 51 { (Some(0), "theta1") } else { (Some(3), "theta4") };
            assert_eq!((w.set, w.set_name.as_str()), expected, "{w:?}");
        }
        // One sample line per window, with the learner's action and the label's feedback.
        let s = samples(&r);
        assert_eq!(s.len(), l.len());
        let scale = &options(Mode::NegativeOnly, Method::Discrete).scale;
        for (s, w) in s.iter().zip(&l) {
            assert_eq!(s.action, appl_learn::record::LoggedAction::Set(w.set.unwrap() as u16));
            let expected = w.value.map(|v| scale.level_value(usize::from(v == Judgement::Good), 2));
            assert_eq!(s.feedback, expected);
            assert_eq!(s.obs.ranges_mm.len(), 720);
            assert_eq!(s.world, "robot");
            // The plan runs straight ahead of the robot: g = 0.
            assert!(s.obs.goal_direction.abs() < 1e-6, "{}", s.obs.goal_direction);
        }
        assert!((s[3].time - 31.0 * TICK_S).abs() < 1e-9, "{}", s[3].time);
        assert_eq!(s[0].obs.ranges_mm[5], 1005);
        // Nothing fell back on --params.
        assert!(!r.notes.iter().any(|n| n.contains("--params")), "{:?}", r.notes);
        // The trial is logged at the end with its labels.
        let trials: Vec<_> = r
            .outputs
            .iter()
            .filter_map(|o| if let Output::Session(Event::Trial(t)) = o { Some(t) } else { None })
            .collect();
        assert_eq!(trials.len(), 1);
        assert_eq!((trials[0].good, trials[0].bad), (10, 1));
    }

    #[test]
    fn explicit_mode_labels_only_presses_and_continuous_apple_gets_box_coordinates() {
        let Some(file) = bag("modes", "none", "") else { return };
        let r = read(&file, &options(Mode::Explicit, Method::Discrete)).unwrap();
        assert_eq!(r.labelled, 1);
        let l = labels(&r);
        assert_eq!(l.iter().filter(|w| w.value.is_some()).count(), 1);
        let r = read(&file, &options(Mode::NegativeOnly, Method::Continuous)).unwrap();
        assert_eq!(r.labelled, 11);
        let s = samples(&r);
        // θ4's vtheta_samples (47) and occdist_scale (0.08) lie outside the paper's box: the
        // critic gets the box's edge, and a note says so.
        let theta4 = box_from_theta(&ParamSet::library(3));
        assert!(theta4[3] > 1.0 && theta4[4] < -1.0, "{theta4:?}");
        let on_box = theta4.map(|a| a.clamp(-1.0, 1.0)).to_vec();
        assert_eq!(s.last().unwrap().action, appl_learn::record::LoggedAction::Theta(on_box));
        assert_eq!(r.notes.iter().filter(|n| n.contains("outside the paper's box")).count(), 1, "{:?}", r.notes);
        assert!(labels(&r).iter().all(|w| w.set.is_none()));
    }

    #[test]
    fn bz2_and_lz4_chunks_read_as_the_uncompressed_bag() {
        let Some(plain) = bag("chunks", "none", "") else { return };
        let o = options(Mode::NegativeOnly, Method::Discrete);
        let expected = samples(&read(&plain, &o).unwrap());
        for compression in ["bz2", "lz4"] {
            let file = bag("chunks", compression, "").unwrap();
            assert_eq!(samples(&read(&file, &o).unwrap()), expected, "{compression}");
        }
    }

    #[test]
    fn without_recorded_updates_theta_is_the_given_one_with_a_note() {
        let Some(file) = bag("fallback", "none", "noupdates") else { return };
        let mut o = options(Mode::NegativeOnly, Method::Discrete);
        o.fallback = ParamSet::library(1);
        let r = read(&file, &o).unwrap();
        assert!(labels(&r).iter().all(|w| w.set_name == "theta2"));
        assert_eq!(r.notes.iter().filter(|n| n.contains("no dynamic_reconfigure updates")).count(), 2, "{:?}", r.notes);
        assert_eq!(r.labelled, 11);
    }

    #[test]
    fn a_joystick_with_too_few_buttons_is_never_heard() {
        let Some(file) = bag("short", "none", "short") else { return };
        let r = read(&file, &options(Mode::NegativeOnly, Method::Discrete)).unwrap();
        assert_eq!(r.labelled, 0);
        assert!(r.notes.iter().any(|n| n.contains("has 2 buttons")), "{:?}", r.notes);
    }

    #[test]
    fn bad_bags_are_errors_naming_the_file_topic_and_field() {
        let Some(good) = bag("bad", "none", "") else { return };
        let o = options(Mode::NegativeOnly, Method::Discrete);
        let err = |file: &Path, o: &BagOptions| read(file, o).map(|_| ()).unwrap_err().to_string();
        let dir = good.parent().unwrap();
        let text = dir.join("not-a-bag.bag");
        std::fs::write(&text, "hello\n").unwrap();
        let e = err(&text, &o);
        assert!(e.contains("not-a-bag.bag") && e.contains("not a ROS 1 bag"), "{e}");
        let bytes = std::fs::read(&good).unwrap();
        let cut = dir.join("cut.bag");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let e = err(&cut, &o);
        assert!(e.contains("cut.bag") && e.contains("truncated"), "{e}");
        // A recording that was never closed: index_pos 0 in the header.
        let field = bytes.windows(10).position(|w| w == b"index_pos=").unwrap();
        let mut open = bytes.clone();
        open[field + 10..field + 18].fill(0);
        let unindexed = dir.join("open.bag");
        std::fs::write(&unindexed, &open).unwrap();
        let e = err(&unindexed, &o);
        assert!(e.contains("no index") && e.contains("rosbag reindex"), "{e}");
        let e = err(&dir.join("absent.bag"), &o);
        assert!(e.contains("absent.bag") && e.contains("cannot be read"), "{e}");
        // A topic that is not in the bag, or of another type.
        let mut other = o.clone();
        other.config.topics.scan = "/scan".into();
        let e = err(&good, &other);
        assert!(
            e.contains("topic /scan (`topics.scan` in --config): was not recorded")
                && e.contains("/front/scan (sensor_msgs/LaserScan)"),
            "{e}"
        );
        let mut wrong = o.clone();
        wrong.config.joystick.topic = "/front/scan".into();
        let e = err(&good, &wrong);
        assert!(
            e.contains("`joystick.topic`")
                && e.contains("recorded as sensor_msgs/LaserScan")
                && e.contains("sensor_msgs/Joy"),
            "{e}"
        );
        let e = err(&bag("bad", "none", "nojoy").unwrap(), &o);
        assert!(e.contains("topic /bluetooth_teleop/joy (`joystick.topic` in --config): was not recorded"), "{e}");
        let e = err(&bag("bad", "none", "nan").unwrap(), &o);
        assert!(e.contains("/front/scan message 50 (t = 2.50 s into the bag): scan range 7 is NaN"), "{e}");
        let e = err(&bag("bad", "none", "size").unwrap(), &o);
        assert!(e.contains("/front/scan message 50") && e.contains("scan has 100 ranges, but angle_min"), "{e}");
    }
}
