//! The names and timings of the bridge, from a TOML file (`--config ros.toml`); every field is
//! optional and defaults to the Jackal's. The file is read raw, then checked: an unknown key, a
//! name that is not a global ROS name or a non-positive time is an error naming the field.

use crate::reconfigure::PlannerNames;
use serde::Deserialize;

/// The checked configuration.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RosConfig {
    /// The node's name; None: the command's own (appl_deploy, appl_teach), see [`RosConfig::node`].
    pub node_name: Option<String>,
    pub topics: Topics,
    pub services: Services,
    pub planner_names: PlannerNames,
    /// How often θ is decided, s.
    pub decision_period_s: f64,
    /// A topic whose last message is older than this is stale (no decision), s.
    pub stale_after_s: f64,
    /// How long one Reconfigure call may take, s.
    pub service_timeout_s: f64,
    /// The teacher's joystick (`appl ros teach`).
    pub joystick: Joystick,
}

/// The joystick a person teaches with (`appl ros teach`): a sensor_msgs/Joy topic and which of
/// its buttons mean what. The defaults are an Xbox pad's layout under joy_node, as the browser
/// page reads a gamepad: A (button 0) good, B (button 1) bad; Start (button 7) ends the trial.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Joystick {
    /// sensor_msgs/Joy (the Jackal's teleop joy_node publishes on /bluetooth_teleop/joy).
    pub topic: String,
    /// Button index meaning "good job" (explicit mode only; in negative-only mode silence is good).
    pub good: usize,
    /// Button index meaning "bad job".
    pub bad: usize,
    /// Button index that ends the trial and starts the next.
    pub next_trial: usize,
    /// No Joy message for this long pauses teaching (joy_node must publish continuously: set
    /// its `autorepeat_rate`), s.
    pub timeout_s: f64,
}

impl Default for Joystick {
    fn default() -> Self {
        Joystick { topic: "/bluetooth_teleop/joy".into(), good: 0, bad: 1, next_trial: 7, timeout_s: 1.5 }
    }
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
            node_name: None,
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
            joystick: Joystick::default(),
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
    joystick: Option<RawJoystick>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawJoystick {
    topic: Option<String>,
    good: Option<usize>,
    bad: Option<usize>,
    next_trial: Option<usize>,
    timeout_s: Option<f64>,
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
        let node_name = raw.node_name.map(|n| check_param_name("node_name", n)).transpose()?;
        let joy = raw.joystick.unwrap_or_default();
        let dj = d.joystick;
        let joystick = Joystick {
            topic: check_global_name("joystick.topic", joy.topic.unwrap_or(dj.topic))?,
            good: joy.good.unwrap_or(dj.good),
            bad: joy.bad.unwrap_or(dj.bad),
            next_trial: joy.next_trial.unwrap_or(dj.next_trial),
            timeout_s: check_seconds("joystick.timeout_s", joy.timeout_s.unwrap_or(dj.timeout_s))?,
        };
        for (field, a, b) in [
            ("joystick.bad", joystick.bad, joystick.good),
            ("joystick.next_trial", joystick.next_trial, joystick.good),
            ("joystick.next_trial", joystick.next_trial, joystick.bad),
        ] {
            if a == b {
                return Err(ConfigError::Field {
                    field,
                    message: format!("button {a} is already used by another action"),
                });
            }
        }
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
            joystick,
        })
    }

    /// The node's name: the file's `node_name`, or `default` (the command's).
    pub fn node<'a>(&'a self, default: &'a str) -> &'a str {
        self.node_name.as_deref().unwrap_or(default)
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

    #[test]
    fn the_joystick_defaults_to_an_xbox_pad_on_the_jackals_teleop_topic() {
        let d = RosConfig::default();
        assert_eq!((d.joystick.good, d.joystick.bad, d.joystick.next_trial), (0, 1, 7));
        assert_eq!(d.joystick.topic, "/bluetooth_teleop/joy");
        assert_eq!(d.node("appl_teach"), "appl_teach");
        let c =
            RosConfig::from_toml("node_name = \"t\"\n[joystick]\ntopic = \"/joy\"\nbad = 2\ntimeout_s = 3\n").unwrap();
        assert_eq!(
            (c.node("appl_teach"), c.joystick.topic.as_str(), c.joystick.bad, c.joystick.timeout_s),
            ("t", "/joy", 2, 3.0)
        );
        let e = RosConfig::from_toml("[joystick]\nbad = 0\n").unwrap_err();
        assert!(matches!(e, ConfigError::Field { field: "joystick.bad", .. }), "{e}");
        let e = RosConfig::from_toml("[joystick]\ntimeout_s = 0\n").unwrap_err();
        assert!(matches!(e, ConfigError::Field { field: "joystick.timeout_s", .. }), "{e}");
        let e = RosConfig::from_toml("[joystick]\nbad = -1\n").unwrap_err();
        assert!(matches!(e, ConfigError::Toml(_)), "{e}");
    }
}
