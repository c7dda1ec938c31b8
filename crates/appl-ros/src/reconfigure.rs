//! θ and dynamic_reconfigure, both ways, without ROS types.
//!
//! Client side ([`planner_update`], [`inflation_update`]): θ's 8 values become one Reconfigure
//! request for move_base/TrajectoryPlannerROS and one for each costmap's inflater layer, with
//! the simulator's semantics (`appl_nav::move_base::MoveBase::set_params`): `min_vel_theta =
//! −max_vel_theta`, the sample counts as integers truncated as dynamic_reconfigure's Python
//! client does, and the same inflation radius on both costmaps.
//!
//! Server side ([`Server`]): what a ROS dynamic_reconfigure server does with a request — every
//! known parameter it names is clamped to the description's range, others keep their value,
//! unknown names are ignored, and the whole configuration in force is the answer.

use appl_nav::params::{PARAMS, ParamError, ParamSet};
use std::collections::BTreeMap;

/// One dynamic_reconfigure value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    Bool(bool),
    Int(i32),
    Double(f64),
}

/// A Config message's values by name (groups are always the one default group).
pub type Values = BTreeMap<String, Value>;

/// The names TrajectoryPlannerROS gives the two distance weights: `path_distance_bias` /
/// `goal_distance_bias` from navigation 1.16.4 on, `pdist_scale` / `gdist_scale` before.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct PlannerNames {
    pub path_distance_bias: String,
    pub goal_distance_bias: String,
}

impl Default for PlannerNames {
    fn default() -> Self {
        PlannerNames {
            path_distance_bias: "path_distance_bias".into(),
            goal_distance_bias: "goal_distance_bias".into(),
        }
    }
}

/// The TrajectoryPlannerROS request for θ (θ must pass [`ParamSet::validate`]).
pub fn planner_update(theta: &ParamSet, names: &PlannerNames) -> Result<Values, ParamError> {
    theta.validate()?;
    let v = &theta.values;
    // Validated to [1, 300], so the truncation fits an i32.
    let count = |x: f64| Value::Int(x.trunc() as i32);
    Ok(Values::from([
        ("max_vel_x".into(), Value::Double(v[0])),
        ("max_vel_theta".into(), Value::Double(v[1])),
        ("min_vel_theta".into(), Value::Double(-v[1])),
        ("vx_samples".into(), count(v[2])),
        ("vtheta_samples".into(), count(v[3])),
        ("occdist_scale".into(), Value::Double(v[4])),
        (names.path_distance_bias.clone(), Value::Double(v[5])),
        (names.goal_distance_bias.clone(), Value::Double(v[6])),
    ]))
}

/// The request for each inflater layer (global and local costmap alike).
pub fn inflation_update(theta: &ParamSet) -> Result<Values, ParamError> {
    theta.validate()?;
    Ok(Values::from([("inflation_radius".into(), Value::Double(theta.values[7]))]))
}

/// The kind of a served parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Int,
    Double,
}

impl Kind {
    /// The `type` of a ParamDescription.
    pub fn ros_name(self) -> &'static str {
        match self {
            Kind::Int => "int",
            Kind::Double => "double",
        }
    }
}

/// One parameter of a served description.
#[derive(Clone, Debug, PartialEq)]
pub struct Param {
    pub name: String,
    pub kind: Kind,
    pub min: f64,
    pub max: f64,
    /// The .cfg default (the description's `dflt`), not necessarily the value in force.
    pub default: f64,
    pub description: String,
}

/// A dynamic_reconfigure server's description and the configuration in force.
#[derive(Clone, Debug, PartialEq)]
pub struct Server {
    pub params: Vec<Param>,
    values: BTreeMap<String, f64>,
}

impl Server {
    /// The parameters of move_base/TrajectoryPlannerROS that the simulator's planner takes
    /// (BaseLocalPlanner.cfg's names, ranges and defaults), holding θ's values and
    /// `min_vel_theta = −max_vel_theta`.
    pub fn trajectory_planner(theta: &ParamSet, names: &PlannerNames) -> Result<Server, ParamError> {
        // θ's parameter `i` (in PARAMS order) under its ROS name.
        let from_theta = |i: usize, ros: &str, default: f64| {
            let s = &PARAMS[i];
            let kind = if s.integer { Kind::Int } else { Kind::Double };
            Param { name: ros.into(), kind, min: s.hard_min, max: s.hard_max, default, description: s.doc.into() }
        };
        let params = vec![
            from_theta(0, "max_vel_x", 0.55),
            from_theta(1, "max_vel_theta", 1.0),
            Param {
                name: "min_vel_theta".into(),
                kind: Kind::Double,
                min: -20.0,
                max: 0.0,
                default: -1.0,
                description: "smallest (most negative) turn rate sampled, rad/s".into(),
            },
            from_theta(2, "vx_samples", 20.0),
            from_theta(3, "vtheta_samples", 20.0),
            from_theta(4, "occdist_scale", 0.01),
            from_theta(5, &names.path_distance_bias, 0.6),
            from_theta(6, &names.goal_distance_bias, 0.8),
        ];
        let mut server = Server { params, values: BTreeMap::new() };
        let initial = planner_update(theta, names)?;
        for p in &server.params {
            server.values.insert(p.name.clone(), p.default);
        }
        server.apply(&initial);
        Ok(server)
    }

    /// An inflater layer's server (InflationPlugin.cfg's `inflation_radius`), at θ's radius.
    pub fn inflater(theta: &ParamSet) -> Result<Server, ParamError> {
        theta.validate()?;
        let s = &PARAMS[7];
        let params = vec![Param {
            name: "inflation_radius".into(),
            kind: Kind::Double,
            min: s.hard_min,
            max: s.hard_max,
            default: 0.55,
            description: s.doc.into(),
        }];
        let values = BTreeMap::from([("inflation_radius".to_string(), theta.values[7])]);
        Ok(Server { params, values })
    }

    /// Applies a request as a ROS server does and returns the configuration in force. Returns
    /// also the names whose value changed.
    pub fn apply(&mut self, request: &Values) -> (Values, Vec<String>) {
        let mut changed = Vec::new();
        for p in &self.params {
            let Some(v) = request.get(&p.name) else { continue };
            let x = match *v {
                Value::Int(i) => i as f64,
                Value::Double(d) => d,
                Value::Bool(b) => f64::from(u8::from(b)),
            };
            if !x.is_finite() {
                continue; // the C++ server would clamp NaN unpredictably; keep the value in force
            }
            let x = match p.kind {
                Kind::Int => x.trunc().clamp(p.min, p.max),
                Kind::Double => x.clamp(p.min, p.max),
            };
            if self.values.insert(p.name.clone(), x) != Some(x) {
                changed.push(p.name.clone());
            }
        }
        (self.config(), changed)
    }

    /// The configuration in force.
    pub fn config(&self) -> Values {
        self.params.iter().map(|p| (p.name.clone(), self.typed(p, self.values[&p.name]))).collect()
    }

    fn typed(&self, p: &Param, x: f64) -> Value {
        match p.kind {
            Kind::Int => Value::Int(x as i32),
            Kind::Double => Value::Double(x),
        }
    }

    /// The description's min, max and default configurations.
    pub fn bounds(&self) -> (Values, Values, Values) {
        let pick = |f: fn(&Param) -> f64| self.params.iter().map(|p| (p.name.clone(), self.typed(p, f(p)))).collect();
        (pick(|p| p.min), pick(|p| p.max), pick(|p| p.default))
    }

    /// A value in force, by name.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.values.get(name).copied()
    }
}

/// The θ the simulator's stack runs with, from its three servers (the local costmap's radius
/// stands for θ's inflation_radius; the global one and min_vel_theta are applied beside it).
pub fn theta_of(planner: &Server, local_inflater: &Server, names: &PlannerNames) -> ParamSet {
    let g = |n: &str| planner.get(n).unwrap_or(f64::NAN);
    ParamSet {
        name: "ros".into(),
        values: [
            g("max_vel_x"),
            g("max_vel_theta"),
            g("vx_samples"),
            g("vtheta_samples"),
            g("occdist_scale"),
            g(&names.path_distance_bias),
            g(&names.goal_distance_bias),
            local_inflater.get("inflation_radius").unwrap_or(f64::NAN),
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn theta_maps_onto_the_planner_and_both_inflaters_with_the_simulators_semantics() {
        let theta = ParamSet::library(3); // open_space: 1.91, 1.70, 10, 47, 0.08, 0.71, 0.35, 0.23
        let p = planner_update(&theta, &PlannerNames::default()).unwrap();
        assert_eq!(p["max_vel_x"], Value::Double(1.91));
        assert_eq!(p["max_vel_theta"], Value::Double(1.70));
        assert_eq!(p["min_vel_theta"], Value::Double(-1.70));
        assert_eq!(p["vx_samples"], Value::Int(10));
        assert_eq!(p["vtheta_samples"], Value::Int(47));
        assert_eq!(p["occdist_scale"], Value::Double(0.08));
        assert_eq!(p["path_distance_bias"], Value::Double(0.71));
        assert_eq!(p["goal_distance_bias"], Value::Double(0.35));
        assert_eq!(p.len(), 8);
        assert_eq!(inflation_update(&theta).unwrap(), Values::from([("inflation_radius".into(), Value::Double(0.23))]));
        let old = PlannerNames { path_distance_bias: "pdist_scale".into(), goal_distance_bias: "gdist_scale".into() };
        let p = planner_update(&theta, &old).unwrap();
        assert_eq!((p["pdist_scale"], p["gdist_scale"]), (Value::Double(0.71), Value::Double(0.35)));
        // Counts truncate as the Python client's int() and the simulator do.
        let mut t = theta.clone();
        t.values[2] = 6.9;
        assert_eq!(planner_update(&t, &PlannerNames::default()).unwrap()["vx_samples"], Value::Int(6));
        t.values[0] = f64::NAN;
        assert!(matches!(
            planner_update(&t, &PlannerNames::default()),
            Err(ParamError::NonFinite { name: "max_vel_x", .. })
        ));
    }

    #[test]
    fn servers_clamp_to_the_description_keep_the_rest_and_answer_the_whole_config() {
        let names = PlannerNames::default();
        let mut s = Server::trajectory_planner(&ParamSet::default_dwa(), &names).unwrap();
        assert_eq!(s.get("min_vel_theta"), Some(-1.57));
        assert_eq!(s.get("vx_samples"), Some(6.0));
        let (config, changed) = s.apply(&Values::from([
            ("max_vel_x".into(), Value::Double(25.0)),
            ("vx_samples".into(), Value::Int(0)),
            ("occdist_scale".into(), Value::Double(f64::NAN)),
            ("no_such_param".into(), Value::Double(1.0)),
        ]));
        assert_eq!(config["max_vel_x"], Value::Double(20.0));
        assert_eq!(config["vx_samples"], Value::Int(1));
        assert_eq!(config["occdist_scale"], Value::Double(0.1));
        assert_eq!(config["vtheta_samples"], Value::Int(20));
        assert_eq!(config.len(), 8);
        assert_eq!(changed, vec!["max_vel_x".to_string(), "vx_samples".to_string()]);
        let (_, changed) = s.apply(&Values::from([("max_vel_x".into(), Value::Double(20.0))]));
        assert!(changed.is_empty());
        let theta = theta_of(&s, &Server::inflater(&ParamSet::default_dwa()).unwrap(), &names);
        assert_eq!(theta.values, [20.0, 1.57, 1.0, 20.0, 0.1, 0.75, 1.0, 0.3]);
        let (min, max, dflt) = s.bounds();
        assert_eq!(
            (min["min_vel_theta"], max["vx_samples"], dflt["max_vel_x"]),
            (Value::Double(-20.0), Value::Int(300), Value::Double(0.55))
        );
        let mut i = Server::inflater(&ParamSet::default_dwa()).unwrap();
        assert_eq!(
            i.apply(&Values::from([("inflation_radius".into(), Value::Double(-1.0))])).0["inflation_radius"],
            Value::Double(0.0)
        );
    }
}
