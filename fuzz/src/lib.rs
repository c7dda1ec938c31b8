//! Fuzz targets for every parser and loader appl reads user files and messages with. Each
//! target takes arbitrary bytes and must return (an `Err` is fine) without panicking, hanging
//! or growing memory without bound. They call the crates' public loading functions, the same
//! ones the `appl` binary calls after reading a file.

use appl_learn::feedback::Levels;
use appl_learn::policy::Method;
use appl_learn::train::Hyper;
use std::path::PathBuf;

/// A fuzz target.
pub type Target = fn(&[u8]);

/// Every target, by name (the seed folder `fuzz/seeds/NAME` goes with each).
pub const TARGETS: &[(&str, Target)] = &[
    ("world_npy", world_npy),
    ("world_json", world_json),
    ("world_spec", world_spec),
    ("params", params),
    ("library", library),
    ("hyper", hyper),
    ("nav_config", nav_config),
    ("model", model),
    ("samples", samples),
    ("session_log", session_log),
    ("runs", runs),
    ("protocol", protocol),
];

pub fn target(name: &str) -> Option<Target> {
    TARGETS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// A scratch directory of this process (inputs that loaders read from files go there).
fn scratch() -> PathBuf {
    let d = std::env::temp_dir().join(format!("appl-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("a scratch directory");
    d
}

fn write(name: &str, data: &[u8]) -> PathBuf {
    let p = scratch().join(name);
    std::fs::write(&p, data).expect("writing a scratch file");
    p
}

fn text(data: &[u8]) -> Option<&str> {
    std::str::from_utf8(data).ok()
}

/// `.npy` worlds: the grid reader, the path reader and the whole world loader.
pub fn world_npy(data: &[u8]) {
    let _ = appl_world::npy::read_grid(data);
    let _ = appl_world::npy::read_path(data, 30, 30);
    let _ = appl_world::spec::load_file(&write("world.npy", data));
}

/// `.json` worlds (grid rows and an optional path; planned with A* when absent).
pub fn world_json(data: &[u8]) {
    let _ = appl_world::spec::load_file(&write("world.json", data));
}

/// World specs (`barn:0-49,ca:7,FILE.npy`): parsed, and loaded when they name a few BARN worlds.
pub fn world_spec(data: &[u8]) {
    let Some(s) = text(data) else { return };
    if let Ok(spec) = s.parse::<appl_world::spec::WorldSpec>() {
        // Loading builds every world, so only small specs are loaded, and only of BARN worlds:
        // files have their own targets, and a generated world (`ca:N`) is the generator's
        // work from an integer seed, up to 0.1 s in a release build and seconds under the
        // fuzzer's instrumentation (fuzz/regressions/world_spec: `ca:1941`), not parsing.
        let small =
            spec.sources.len() <= 4 && spec.sources.iter().all(|w| matches!(w, appl_world::spec::WorldSource::Barn(_)));
        if small {
            let _ = spec.load();
        }
    }
}

/// `--params` strings (`name=value,…`) and parameter files (TOML, or JSON by extension).
pub fn params(data: &[u8]) {
    if let Some(s) = text(data) {
        let _ = appl_nav::params::ParamSet::parse(s);
    }
    let _ = appl_nav::params::ParamSet::from_file(&write("params.toml", data));
    let _ = appl_nav::params::ParamSet::from_file(&write("params.json", data));
}

/// Library files, as `appl train --library` reads them, in both formats.
pub fn library(data: &[u8]) {
    use appl_nav::params::{LibraryFormat, parse_library};
    let Some(s) = text(data) else { return };
    for format in [LibraryFormat::Json, LibraryFormat::Toml] {
        let _ = parse_library(s, format);
    }
}

/// Hyperparameter files, as `appl train --hyper` reads them: the TOML overrides merged into
/// each method's defaults, then validated; a valid one goes on to what it is used for first.
pub fn hyper(data: &[u8]) {
    let Some(s) = text(data) else { return };
    for base in
        [Hyper::paper(Method::Discrete, Levels::Discrete(3)), Hyper::paper(Method::Continuous, Levels::Continuous)]
    {
        if let Ok(h) = appl_learn::overrides::apply(&base, s)
            && h.validate().is_ok()
        {
            let _ = h.top_speed(&appl_nav::params::ParamSet::library_all());
        }
    }
}

/// Navigation config files (`--nav FILE`, TOML).
pub fn nav_config(data: &[u8]) {
    let Some(s) = text(data) else { return };
    let _ = toml::from_str::<appl_nav::move_base::NavConfig>(s);
}

/// A model: `model.json` and `model.safetensors`, the input being the card, a line
/// `--weights--`, and the weights' bytes.
pub fn model(data: &[u8]) {
    const SEP: &[u8] = b"\n--weights--\n";
    let (card, weights) = match data.windows(SEP.len()).position(|w| w == SEP) {
        Some(i) => (&data[..i], &data[i + SEP.len()..]),
        None => (data, &[][..]),
    };
    let dir = scratch().join("model");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("model.safetensors"), weights).unwrap();
    std::fs::write(dir.join("model.json"), card).unwrap();
    let _ = appl_learn::checkpoint::load(&dir.join("model.json"));
}

/// Sample logs (`appl train --from-samples`): discrete (16 sets) and continuous.
pub fn samples(data: &[u8]) {
    let Some(s) = text(data) else { return };
    let scale = appl_learn::feedback::FeedbackScale::default();
    for sets in [Some(16), None] {
        let _ = appl_learn::record::for_each_sample(s, sets, |e| scale.level_of(e, 2) as u16, |_| ());
    }
}

/// Session logs (`appl teach --resume`, `appl train --from-session`).
pub fn session_log(data: &[u8]) {
    let dir = scratch().join("session");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(appl_teach::log::LOG_FILE), data).unwrap();
    let _ = appl_teach::log::read(&dir);
}

/// A study's `runs.jsonl`, as the figures and README tables read it.
pub fn runs(data: &[u8]) {
    let Some(s) = text(data) else { return };
    let _ = appl_study::figures::runs::parse_runs("runs.jsonl", s);
}

/// The teaching protocol's client messages.
pub fn protocol(data: &[u8]) {
    let Some(s) = text(data) else { return };
    let _ = appl_teach::protocol::parse(s, None);
    let _ = appl_teach::protocol::parse(s, Some(7));
}
