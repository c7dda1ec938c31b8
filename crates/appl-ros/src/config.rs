//! The names and timings of the bridge, from a TOML file (`--config ros.toml`); every field is
//! optional and defaults to the Jackal's. The file is read raw, then checked: an unknown key, a
//! name that is not a global ROS name or a non-positive time is an error naming the field.

use crate::reconfigure::PlannerNames;
use serde::Deserialize;

/// The checked configuration.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RosConfig {
    pub node_name: String,
    pub topics: Topics,
    pub services: Services,
    pub planner_names: PlannerNames,
    /// How often θ is decided, s.
    pub decision_period_s: f64,
    /// A topic whose last message is older than this is stale (no decision), s.
    pub stale_after_s: f64,
    /// How long one Reconfigure call may take, s.
    pub service_timeout_s: f64,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Topics {
    /// sensor_msgs/LaserScan.
    pub scan: String,
    /// nav_msgs/Path: the plan the local planner follows.
    pub plan: String,
    /// nav_msgs/Odometry, in the plan's frame.
    pub odometry: String,
}

/// The dynamic_reconfigure servers' `set_parameters` services.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Services {
    pub planner: String,
    pub global_inflater: String,
    pub local_inflater: String,
}

impl Default for RosConfig {
    fn default() -> Self {
        RosConfig {
            node_name: "appl_deploy".into(),
            topics: Topics {
                scan: "/front/scan".into(),
                plan: "/move_base/TrajectoryPlannerROS/global_plan".into(),
                odometry: "/odometry/filtered".into(),
            },
            services: Services {
                planner: "/move_base/TrajectoryPlannerROS/set_parameters".into(),
                global_inflater: "/move_base/global_costmap/inflater_layer/set_parameters".into(),
                local_inflater: "/move_base/local_costmap/inflater_layer/set_parameters".into(),
            },
            planner_names: PlannerNames::default(),
            decision_period_s: 1.0,
            stale_after_s: 2.0,
            service_timeout_s: 2.0,
        }
    }
}

/// A configuration that cannot be used; names the field.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("invalid TOML: {0}")]
    Toml(String),
    #[error("`{field}`: {message}")]
    Field { field: &'static str, message: String },
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct Raw {
    node_name: Option<String>,
    topics: Option<RawTopics>,
    services: Option<RawServices>,
    planner_names: Option<RawPlannerNames>,
    decision_period_s: Option<f64>,
    stale_after_s: Option<f64>,
    service_timeout_s: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawTopics {
    scan: Option<String>,
    plan: Option<String>,
    odometry: Option<String>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawServices {
    planner: Option<String>,
    global_inflater: Option<String>,
    local_inflater: Option<String>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawPlannerNames {
    path_distance_bias: Option<String>,
    goal_distance_bias: Option<String>,
}

/// A global graph resource name: `/` then segments of letters, digits and `_`, each starting
/// with a letter (or `_`), separated by single `/`.
fn check_global_name(field: &'static str, name: String) -> Result<String, ConfigError> {
    let bad = |why: &str| ConfigError::Field { field, message: format!("`{name}` is not a global ROS name: {why}") };
    let Some(rest) = name.strip_prefix('/') else { return Err(bad("it must start with /")) };
    if rest.is_empty() {
        return Err(bad("it is empty"));
    }
    for segment in rest.split('/') {
        let mut chars = segment.chars();
        match chars.next() {
            None => return Err(bad("it has an empty segment")),
            Some(c) if !(c.is_ascii_alphabetic() || c == '_') => {
                return Err(bad("a segment starts with a digit or symbol"));
            }
            _ => {}
        }
        if !chars.all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(bad("only letters, digits, _ and / are allowed"));
        }
    }
    Ok(name)
}

/// A parameter name (one segment, no slashes).
fn check_param_name(field: &'static str, name: String) -> Result<String, ConfigError> {
    let ok = name.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if ok { Ok(name) } else { Err(ConfigError::Field { field, message: format!("`{name}` is not a parameter name") }) }
}

fn check_seconds(field: &'static str, value: f64) -> Result<f64, ConfigError> {
    if value.is_finite() && value > 0.0 && value <= 3600.0 {
        Ok(value)
    } else {
        Err(ConfigError::Field { field, message: format!("{value} is not a time in (0, 3600] s") })
    }
}

impl RosConfig {
    /// Parses and checks a TOML text.
    pub fn from_toml(text: &str) -> Result<RosConfig, ConfigError> {
        let raw: Raw = toml::from_str(text).map_err(|e| ConfigError::Toml(e.to_string()))?;
        let d = RosConfig::default();
        let topics = raw.topics.unwrap_or_default();
        let services = raw.services.unwrap_or_default();
        let names = raw.planner_names.unwrap_or_default();
        let node_name = raw.node_name.unwrap_or(d.node_name);
        check_param_name("node_name", node_name.clone())?;
        Ok(RosConfig {
            node_name,
            topics: Topics {
                scan: check_global_name("topics.scan", topics.scan.unwrap_or(d.topics.scan))?,
                plan: check_global_name("topics.plan", topics.plan.unwrap_or(d.topics.plan))?,
                odometry: check_global_name("topics.odometry", topics.odometry.unwrap_or(d.topics.odometry))?,
            },
            services: Services {
                planner: check_global_name("services.planner", services.planner.unwrap_or(d.services.planner))?,
                global_inflater: check_global_name(
                    "services.global_inflater",
                    services.global_inflater.unwrap_or(d.services.global_inflater),
                )?,
                local_inflater: check_global_name(
                    "services.local_inflater",
                    services.local_inflater.unwrap_or(d.services.local_inflater),
                )?,
            },
            planner_names: PlannerNames {
                path_distance_bias: check_param_name(
                    "planner_names.path_distance_bias",
                    names.path_distance_bias.unwrap_or(d.planner_names.path_distance_bias),
                )?,
                goal_distance_bias: check_param_name(
                    "planner_names.goal_distance_bias",
                    names.goal_distance_bias.unwrap_or(d.planner_names.goal_distance_bias),
                )?,
            },
            decision_period_s: check_seconds(
                "decision_period_s",
                raw.decision_period_s.unwrap_or(d.decision_period_s),
            )?,
            stale_after_s: check_seconds("stale_after_s", raw.stale_after_s.unwrap_or(d.stale_after_s))?,
            service_timeout_s: check_seconds(
                "service_timeout_s",
                raw.service_timeout_s.unwrap_or(d.service_timeout_s),
            )?,
        })
    }

    /// The namespace of a `.../set_parameters` service: where its server publishes
    /// `parameter_updates` and `parameter_descriptions`.
    pub fn server_namespace(service: &str) -> &str {
        service.strip_suffix("/set_parameters").unwrap_or(service)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_file_is_the_jackal() {
        assert_eq!(RosConfig::from_toml("").unwrap(), RosConfig::default());
        let d = RosConfig::default();
        assert_eq!(d.topics.scan, "/front/scan");
        assert_eq!(RosConfig::server_namespace(&d.services.planner), "/move_base/TrajectoryPlannerROS");
    }

    #[test]
    fn fields_override_and_errors_name_the_field() {
        let c = RosConfig::from_toml(
            "decision_period_s = 0.5\n[topics]\nscan = \"/scan\"\n[planner_names]\npath_distance_bias = \"pdist_scale\"\n",
        )
        .unwrap();
        assert_eq!((c.topics.scan.as_str(), c.decision_period_s), ("/scan", 0.5));
        assert_eq!(c.planner_names.path_distance_bias, "pdist_scale");
        assert_eq!(c.topics.plan, RosConfig::default().topics.plan);
        let e = RosConfig::from_toml("[topics]\nscan = \"front scan\"\n").unwrap_err();
        assert!(matches!(e, ConfigError::Field { field: "topics.scan", .. }), "{e}");
        let e = RosConfig::from_toml("[services]\nplanner = \"/a//b\"\n").unwrap_err();
        assert!(matches!(e, ConfigError::Field { field: "services.planner", .. }), "{e}");
        let e = RosConfig::from_toml("stale_after_s = -1\n").unwrap_err();
        assert!(matches!(e, ConfigError::Field { field: "stale_after_s", .. }), "{e}");
        let e = RosConfig::from_toml("[topics]\nlaser = \"/scan\"\n").unwrap_err();
        assert!(matches!(e, ConfigError::Toml(ref m) if m.contains("laser")), "{e}");
        let e = RosConfig::from_toml("[planner_names]\ngoal_distance_bias = \"a/b\"\n").unwrap_err();
        assert!(matches!(e, ConfigError::Field { field: "planner_names.goal_distance_bias", .. }), "{e}");
    }
}
