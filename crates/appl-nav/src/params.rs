//! The APPLE parameter space as data: the 8 planner parameters θ, their ranges, the paper's
//! library θ1…θ7, and parsing of parameter sets from names, `key=value` lists and files.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Number of tuned parameters.
pub const DIM: usize = 8;

/// One tunable parameter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ParamSpec {
    /// APPLE's name (the order of θ everywhere).
    pub name: &'static str,
    /// Where it lives in ROS (TrajectoryPlannerROS or the inflation layer), with old aliases.
    pub ros_names: &'static [&'static str],
    pub unit: &'static str,
    /// The paper's Table 1 range: the box the continuous policy acts in.
    pub min: f64,
    pub max: f64,
    /// The dynamic_reconfigure range ROS clamps to; values outside are rejected as input errors.
    pub hard_min: f64,
    pub hard_max: f64,
    /// An integer parameter: dynamic_reconfigure's Python client truncates it (`int()`), so
    /// policies that produce real numbers round before applying.
    pub integer: bool,
    /// What the parameter trades off.
    pub doc: &'static str,
}

/// The 8 parameters in θ order. (Table 1 writes π as 3.14.)
#[allow(clippy::approx_constant)]
pub const PARAMS: [ParamSpec; DIM] = [
    ParamSpec {
        name: "max_vel_x",
        ros_names: &["TrajectoryPlannerROS/max_vel_x"],
        unit: "m/s",
        min: 0.2,
        max: 2.0,
        hard_min: 0.0,
        hard_max: 20.0,
        integer: false,
        doc: "top forward speed the sampler may choose: faster traversal against less time to react near obstacles",
    },
    ParamSpec {
        name: "max_vel_theta",
        ros_names: &["TrajectoryPlannerROS/max_vel_theta", "TrajectoryPlannerROS/min_vel_theta (= −value)"],
        unit: "rad/s",
        min: 0.31,
        max: 3.14,
        hard_min: 0.0,
        hard_max: 20.0,
        integer: false,
        doc: "largest turn rate sampled: sharper, quicker turns against jerkier, less predictable motion",
    },
    ParamSpec {
        name: "vx_samples",
        ros_names: &["TrajectoryPlannerROS/vx_samples"],
        unit: "count",
        min: 4.0,
        max: 20.0,
        hard_min: 1.0,
        hard_max: 300.0,
        integer: true,
        doc: "forward speeds tried per cycle: finer speed choice against more rollouts (compute) per cycle",
    },
    ParamSpec {
        name: "vtheta_samples",
        ros_names: &["TrajectoryPlannerROS/vtheta_samples"],
        unit: "count",
        min: 8.0,
        max: 40.0,
        hard_min: 1.0,
        hard_max: 300.0,
        integer: true,
        doc: "turn rates tried per speed: finer steering against more rollouts per cycle",
    },
    ParamSpec {
        name: "occdist_scale",
        ros_names: &["TrajectoryPlannerROS/occdist_scale"],
        unit: "per cost unit",
        min: 0.10,
        max: 1.50,
        hard_min: 0.0,
        hard_max: 5.0,
        integer: false,
        doc: "weight on the highest obstacle cost along a rollout: keeping clear of obstacles against following the path",
    },
    ParamSpec {
        name: "path_distance_bias",
        ros_names: &["TrajectoryPlannerROS/path_distance_bias", "TrajectoryPlannerROS/pdist_scale (≤ 1.16.3)"],
        unit: "per cell",
        min: 0.10,
        max: 2.00,
        hard_min: 0.0,
        hard_max: 5.0,
        integer: false,
        doc: "weight on distance from the global plan: hugging the plan against cutting corners toward the goal",
    },
    ParamSpec {
        name: "goal_distance_bias",
        ros_names: &["TrajectoryPlannerROS/goal_distance_bias", "TrajectoryPlannerROS/gdist_scale (≤ 1.16.3)"],
        unit: "per cell",
        min: 0.01,
        max: 1.00,
        hard_min: 0.0,
        hard_max: 5.0,
        integer: false,
        doc: "weight on distance to the local goal: making progress against staying on the plan",
    },
    ParamSpec {
        name: "inflation_radius",
        ros_names: &["global_costmap/inflater_layer/inflation_radius", "local_costmap/inflater_layer/inflation_radius"],
        unit: "m",
        min: 0.10,
        max: 0.60,
        hard_min: 0.0,
        hard_max: 50.0,
        integer: false,
        doc: "how far obstacle cost spreads in both costmaps: wide safety margins against passable narrow gaps",
    },
];

/// A parameter vector θ in [`PARAMS`] order, with an optional name (e.g. `theta4`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamSet {
    pub name: String,
    pub values: [f64; DIM],
}

/// The paper's library (Table 1), in order θ1…θ7, with the names the APPLI code gives them.
pub const LIBRARY: [(&str, [f64; DIM]); 7] = [
    ("default", [0.50, 1.57, 6.0, 20.0, 0.10, 0.75, 1.00, 0.30]),
    ("curve", [0.26, 2.00, 13.0, 44.0, 0.57, 0.76, 0.94, 0.02]),
    ("narrow_corridor", [0.22, 0.87, 13.0, 31.0, 0.30, 0.36, 0.71, 0.30]),
    ("open_space", [1.91, 1.70, 10.0, 47.0, 0.08, 0.71, 0.35, 0.23]),
    ("narrow_entrance", [0.72, 0.73, 19.0, 59.0, 0.62, 1.00, 0.32, 0.24]),
    ("normal_1", [0.37, 1.33, 9.0, 6.0, 0.95, 0.83, 0.93, 0.01]),
    ("normal_2", [0.31, 1.05, 17.0, 20.0, 0.45, 0.61, 0.22, 0.23]),
];

/// Why a parameter set is not acceptable. Each variant names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error(
        "unknown parameter `{0}` (known: max_vel_x, max_vel_theta, vx_samples, vtheta_samples, occdist_scale, path_distance_bias, goal_distance_bias, inflation_radius)"
    )]
    UnknownName(String),
    #[error(
        "unknown parameter set `{0}` (use default, theta1..theta7, a library name, key=value pairs or a .toml/.json file)"
    )]
    UnknownSet(String),
    #[error("parameter `{name}`: `{text}` is not a number")]
    NotANumber { name: String, text: String },
    #[error("parameter `{name}` is {value}, which is not finite")]
    NonFinite { name: &'static str, value: f64 },
    #[error("parameter `{name}` is {value}, outside its allowed range [{min}, {max}]")]
    OutOfRange { name: &'static str, value: f64, min: f64, max: f64 },
    #[error("parameter `{0}` is given twice")]
    Duplicate(String),
    #[error("parameter file {file}: {message}")]
    File { file: String, message: String },
}

/// The most sets a library may hold.
pub const MAX_LIBRARY_SETS: usize = 256;

/// How a library file is written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LibraryFormat {
    /// A list of `{"name": …, "values": [8 numbers]}`.
    Json,
    /// One table per set, `[name]` with `key = value` lines (unnamed keys keep θ1's values).
    Toml,
}

impl LibraryFormat {
    /// JSON for a `.json` file, TOML otherwise.
    pub fn of_path(path: &std::path::Path) -> LibraryFormat {
        if path.extension().is_some_and(|e| e == "json") { LibraryFormat::Json } else { LibraryFormat::Toml }
    }
}

/// Why a library file is not acceptable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LibraryError {
    #[error("invalid JSON: {0}")]
    Json(String),
    #[error("invalid TOML: {0}")]
    Toml(String),
    #[error("set `{set}`: {error}")]
    Set { set: String, error: ParamError },
    #[error("no parameter sets")]
    Empty,
    #[error("{0} sets, at most {MAX_LIBRARY_SETS} are supported")]
    TooMany(usize),
}

/// Parses and checks a library (`appl train --library FILE`): 1 to 256 sets, each within the
/// parameters' hard ranges.
pub fn parse_library(text: &str, format: LibraryFormat) -> Result<Vec<ParamSet>, LibraryError> {
    let sets: Vec<ParamSet> = match format {
        LibraryFormat::Json => serde_json::from_str(text).map_err(|e| LibraryError::Json(e.to_string()))?,
        LibraryFormat::Toml => {
            let tables: BTreeMap<String, BTreeMap<String, f64>> =
                toml::from_str(text).map_err(|e| LibraryError::Toml(e.to_string()))?;
            tables
                .iter()
                .map(|(name, map)| {
                    ParamSet::from_map(name, map).map_err(|error| LibraryError::Set { set: name.clone(), error })
                })
                .collect::<Result<_, _>>()?
        }
    };
    if sets.is_empty() {
        return Err(LibraryError::Empty);
    }
    if sets.len() > MAX_LIBRARY_SETS {
        return Err(LibraryError::TooMany(sets.len()));
    }
    for s in &sets {
        s.validate().map_err(|error| LibraryError::Set { set: s.name.clone(), error })?;
    }
    Ok(sets)
}

impl ParamSet {
    /// θ1, the Jackal's default TrajectoryPlannerROS configuration.
    pub fn default_dwa() -> ParamSet {
        Self::library(0)
    }

    /// Library entry `k` (0-based: `library(3)` is θ4), named `theta{k+1}`.
    pub fn library(k: usize) -> ParamSet {
        ParamSet { name: format!("theta{}", k + 1), values: LIBRARY[k].1 }
    }

    /// The whole library θ1…θ7.
    pub fn library_all() -> Vec<ParamSet> {
        (0..LIBRARY.len()).map(Self::library).collect()
    }

    /// Looks a value up by parameter name.
    pub fn get(&self, name: &str) -> Option<f64> {
        index_of(name).map(|i| self.values[i])
    }

    /// Checks that every value is finite and within the hard (dynamic_reconfigure) range.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (spec, &v) in PARAMS.iter().zip(&self.values) {
            if !v.is_finite() {
                return Err(ParamError::NonFinite { name: spec.name, value: v });
            }
            if v < spec.hard_min || v > spec.hard_max {
                return Err(ParamError::OutOfRange {
                    name: spec.name,
                    value: v,
                    min: spec.hard_min,
                    max: spec.hard_max,
                });
            }
        }
        Ok(())
    }

    /// Clips every value into the paper's box (used for continuous policies).
    pub fn clipped_to_box(&self) -> ParamSet {
        let mut values = self.values;
        for (v, spec) in values.iter_mut().zip(&PARAMS) {
            *v = v.clamp(spec.min, spec.max);
        }
        ParamSet { name: self.name.clone(), values }
    }

    /// Parses what a user types after `--params`: `default`, `theta1`…`theta7`, a library name
    /// (`open_space`), `key=value,…` pairs (unnamed keys keep θ1's values), or a `.toml`/`.json`
    /// file of `key = value` pairs.
    pub fn parse(text: &str) -> Result<ParamSet, ParamError> {
        let text = text.trim();
        if text.ends_with(".toml") || text.ends_with(".json") {
            return Self::from_file(std::path::Path::new(text));
        }
        if text.contains('=') {
            let mut map = BTreeMap::new();
            for pair in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
                let (k, v) = pair.split_once('=').ok_or_else(|| ParamError::UnknownSet(pair.to_string()))?;
                let (k, v) = (k.trim(), v.trim());
                let value = v.parse::<f64>().map_err(|_| ParamError::NotANumber { name: k.into(), text: v.into() })?;
                if map.insert(k.to_string(), value).is_some() {
                    return Err(ParamError::Duplicate(k.into()));
                }
            }
            return Self::from_map("custom", &map);
        }
        if text == "default" {
            return Ok(Self::default_dwa());
        }
        if let Some(k) = text.strip_prefix("theta").and_then(|n| n.parse::<usize>().ok())
            && (1..=LIBRARY.len()).contains(&k)
        {
            return Ok(Self::library(k - 1));
        }
        if let Some(k) = LIBRARY.iter().position(|(n, _)| *n == text) {
            return Ok(Self::library(k));
        }
        Err(ParamError::UnknownSet(text.to_string()))
    }

    /// Builds a set from `name → value`; missing names keep θ1's value.
    pub fn from_map(set_name: &str, map: &BTreeMap<String, f64>) -> Result<ParamSet, ParamError> {
        let mut set = ParamSet { name: set_name.to_string(), ..Self::default_dwa() };
        for (k, &v) in map {
            let i = index_of(k).ok_or_else(|| ParamError::UnknownName(k.clone()))?;
            set.values[i] = v;
        }
        set.validate()?;
        Ok(set)
    }

    /// Reads a TOML or JSON file of `name = value` pairs (an optional `name` string names the set).
    pub fn from_file(path: &std::path::Path) -> Result<ParamSet, ParamError> {
        let file = path.display().to_string();
        let err = |message: String| ParamError::File { file: file.clone(), message };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let value: serde_json::Value = if file.ends_with(".json") {
            serde_json::from_str(&text).map_err(|e| err(format!("invalid JSON: {e}")))?
        } else {
            let t: toml::Value = toml::from_str(&text).map_err(|e| err(format!("invalid TOML: {e}")))?;
            serde_json::to_value(t).map_err(|e| err(e.to_string()))?
        };
        let obj = value.as_object().ok_or_else(|| err("expected a table of name = value pairs".into()))?;
        let mut map = BTreeMap::new();
        let mut set_name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("custom").to_string();
        for (k, v) in obj {
            if k == "name" {
                set_name = v.as_str().ok_or_else(|| err("field `name` must be a string".into()))?.to_string();
                continue;
            }
            let x = v.as_f64().ok_or_else(|| err(format!("field `{k}` must be a number")))?;
            map.insert(k.clone(), x);
        }
        Self::from_map(&set_name, &map).map_err(|e| match e {
            ParamError::File { .. } => e,
            other => err(other.to_string()),
        })
    }

    /// `name=value` pairs, θ order.
    pub fn describe(&self) -> String {
        PARAMS.iter().zip(&self.values).map(|(s, v)| format!("{}={}", s.name, v)).collect::<Vec<_>>().join(",")
    }
}

/// Position of `name` in θ; the old TrajectoryPlannerROS names `pdist_scale`/`gdist_scale` are accepted.
pub fn index_of(name: &str) -> Option<usize> {
    let name = match name {
        "pdist_scale" => "path_distance_bias",
        "gdist_scale" => "goal_distance_bias",
        n => n,
    };
    PARAMS.iter().position(|p| p.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn library_is_the_papers_table_1() {
        // Table 1 of the paper (v w s t o p g i), with the APPLI code's names for the sets.
        let table: [(&str, [f64; DIM]); 7] = [
            ("default", [0.50, 1.57, 6.0, 20.0, 0.10, 0.75, 1.00, 0.30]),
            ("curve", [0.26, 2.00, 13.0, 44.0, 0.57, 0.76, 0.94, 0.02]),
            ("narrow_corridor", [0.22, 0.87, 13.0, 31.0, 0.30, 0.36, 0.71, 0.30]),
            ("open_space", [1.91, 1.70, 10.0, 47.0, 0.08, 0.71, 0.35, 0.23]),
            ("narrow_entrance", [0.72, 0.73, 19.0, 59.0, 0.62, 1.00, 0.32, 0.24]),
            ("normal_1", [0.37, 1.33, 9.0, 6.0, 0.95, 0.83, 0.93, 0.01]),
            ("normal_2", [0.31, 1.05, 17.0, 20.0, 0.45, 0.61, 0.22, 0.23]),
        ];
        assert_eq!(ParamSet::library_all().len(), 7);
        for (k, (name, values)) in table.iter().enumerate() {
            let theta = ParamSet::parse(&format!("theta{}", k + 1)).unwrap();
            assert_eq!((theta.name.as_str(), theta.values), (format!("theta{}", k + 1).as_str(), *values));
            assert_eq!(ParamSet::parse(name).unwrap(), theta, "{name}");
            assert!(theta.validate().is_ok(), "{name}");
        }
        assert_eq!(ParamSet::parse("default").unwrap(), ParamSet::default_dwa());
        // The table's min and max rows are the box (π written 3.14, as in the table).
        let min = [0.2, 0.31, 4.0, 8.0, 0.10, 0.10, 0.01, 0.10];
        #[allow(clippy::approx_constant)]
        let max = [2.0, 3.14, 20.0, 40.0, 1.50, 2.00, 1.00, 0.60];
        assert_eq!(PARAMS.map(|p| p.min), min);
        assert_eq!(PARAMS.map(|p| p.max), max);
    }

    #[test]
    fn key_value_lists_override_theta1() {
        let p = ParamSet::parse("max_vel_x=1.2, vx_samples=10,pdist_scale=0.5").unwrap();
        assert_eq!(p.get("max_vel_x"), Some(1.2));
        assert_eq!(p.get("vx_samples"), Some(10.0));
        assert_eq!(p.get("path_distance_bias"), Some(0.5));
        assert_eq!(p.get("inflation_radius"), Some(0.3));
    }

    #[test]
    fn bad_values_name_the_field() {
        assert!(matches!(ParamSet::parse("max_vel_x=nan"), Err(ParamError::NonFinite { name: "max_vel_x", .. })));
        assert!(matches!(ParamSet::parse("vx_samples=0"), Err(ParamError::OutOfRange { name: "vx_samples", .. })));
        assert!(matches!(ParamSet::parse("speed=1"), Err(ParamError::UnknownName(n)) if n == "speed"));
        assert!(matches!(ParamSet::parse("max_vel_x=fast"), Err(ParamError::NotANumber { .. })));
        assert!(matches!(ParamSet::parse("theta8"), Err(ParamError::UnknownSet(_))));
        assert!(matches!(ParamSet::parse("max_vel_x=1,max_vel_x=2"), Err(ParamError::Duplicate(_))));
    }

    #[test]
    fn files_in_toml_and_json() {
        let dir = std::env::temp_dir().join(format!("appl-params-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let toml = dir.join("fast.toml");
        std::fs::write(&toml, "name = \"fast\"\nmax_vel_x = 1.5\ninflation_radius = 0.2\n").unwrap();
        let p = ParamSet::parse(toml.to_str().unwrap()).unwrap();
        assert_eq!((p.name.as_str(), p.get("max_vel_x"), p.get("inflation_radius")), ("fast", Some(1.5), Some(0.2)));
        let json = dir.join("bad.json");
        std::fs::write(&json, r#"{"occdist_scale": "lots"}"#).unwrap();
        let e = ParamSet::parse(json.to_str().unwrap()).unwrap_err().to_string();
        assert!(e.contains("bad.json") && e.contains("occdist_scale"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
