//! One-shot calls: an episode as `appl run` drives it, and worlds with their metrics.

use crate::env::{load_worlds, nav_config, sim_config};
use crate::error::FieldError;
use appl_episodes::{Chooser, run_one, run_seed};
use appl_nav::params::ParamSet;
use appl_world::metrics::DifficultyMetrics;

/// The arguments of [`run_episode`] (`appl run`'s flags).
#[derive(Clone, Debug, Default)]
pub struct RunArgs {
    pub world: String,
    pub params: Option<String>,
    pub policy: Option<String>,
    pub deploy: String,
    pub seed: u64,
    pub run: u64,
    pub tier: Option<String>,
    pub physics: String,
    pub noise: bool,
    pub nav_config: Option<String>,
}

/// The JSON line `appl run --world W --seed S --first-run R --runs 1 --json` prints for the
/// run (and the trace, if asked, as `appl run --trace` writes it).
pub fn run_episode(a: &RunArgs, trace: bool) -> Result<(String, Option<String>), FieldError> {
    let worlds = load_worlds("world", &a.world)?;
    let [world] = <[_; 1]>::try_from(worlds)
        .map_err(|w| FieldError::new("world", format!("`{}` names {} worlds, expected one", a.world, w.len())))?;
    let chooser = match (&a.params, &a.policy) {
        (Some(_), Some(_)) => return Err(FieldError::new("policy", "give params or policy, not both")),
        (_, Some(path)) => {
            let mode = crate::model::deployment(&a.deploy)?;
            Chooser::load_policy(std::path::Path::new(path), mode)
                .map_err(|e| FieldError::new("policy", error_chain(&e)))?
        }
        (params, None) => {
            let text = params.as_deref().unwrap_or("default");
            Chooser::Fixed(ParamSet::parse(text).map_err(|e| FieldError::new("params", e.to_string()))?)
        }
    };
    let sim = sim_config(&a.physics, a.noise)?;
    let nav = nav_config(a.nav_config.as_deref(), a.tier.as_deref())?;
    let (mut line, t) = run_one(&world, &sim, &nav, &chooser, run_seed(a.seed, &world, a.run), trace)
        .map_err(|e| FieldError::new("episode", error_chain(&e)))?;
    line.run = a.run;
    let json = serde_json::to_string(&line).expect("a run line serialises");
    Ok((json, t.map(|t| serde_json::to_string(&t).expect("a trace serialises"))))
}

/// An error and its sources, as the CLI prints them.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(inner) = src {
        s += &format!(": {inner}");
        src = inner.source();
    }
    s
}

/// The worlds of a spec as a JSON list: name, grid (rows of `#`/`.`), BARN path cells, start
/// pose, goal, success radius, time limit and BARN's five difficulty metrics.
pub fn worlds_json(spec: &str) -> Result<String, FieldError> {
    let worlds = load_worlds("spec", spec)?;
    let list: Vec<serde_json::Value> = worlds
        .iter()
        .map(|w| {
            let p = &w.protocol;
            serde_json::json!({
                "name": w.name,
                "grid": w.grid.to_text().lines().collect::<Vec<_>>(),
                "path": w.path.iter().map(|&(r, c)| [r, c]).collect::<Vec<_>>(),
                "start": [p.start.x, p.start.y, p.start.yaw],
                "goal": p.goal,
                "success_radius": p.success_radius,
                "time_limit": p.time_limit,
                "metrics": DifficultyMetrics::of_world(&w.grid, &w.path),
            })
        })
        .collect();
    Ok(serde_json::to_string(&list).expect("worlds serialise"))
}

/// The 8 parameters (name, unit, the paper's range, the dynamic_reconfigure range, integer)
/// and the library θ1…θ7, as JSON.
pub fn params_json() -> String {
    let params: Vec<serde_json::Value> = appl_nav::params::PARAMS
        .iter()
        .map(|p| {
            serde_json::json!({
                "name": p.name, "unit": p.unit, "min": p.min, "max": p.max,
                "hard_min": p.hard_min, "hard_max": p.hard_max, "integer": p.integer,
            })
        })
        .collect();
    let library: Vec<serde_json::Value> =
        ParamSet::library_all().iter().map(|s| serde_json::json!({"name": s.name, "values": s.values})).collect();
    serde_json::json!({"params": params, "library": library}).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_world_only_and_errors_name_the_argument() {
        let a = RunArgs {
            world: "barn:0..2".into(),
            physics: "jackal".into(),
            deploy: "mean".into(),
            ..Default::default()
        };
        assert_eq!(run_episode(&a, false).unwrap_err().field, "world");
        let a = RunArgs { world: "barn:0".into(), params: Some("max_vel_x=99".into()), ..a };
        let e = run_episode(&a, false).unwrap_err();
        assert!(e.field == "params" && e.message.contains("max_vel_x"), "{e}");
        let a = RunArgs { params: None, policy: Some("/no/such/model".into()), ..a };
        assert_eq!(run_episode(&a, false).unwrap_err().field, "policy");
        let w: serde_json::Value = serde_json::from_str(&worlds_json("barn:0,barn:7").unwrap()).unwrap();
        assert_eq!(w[1]["name"], "barn:7");
        assert_eq!(w[0]["grid"].as_array().unwrap().len(), 30);
        assert!(w[0]["metrics"]["tortuosity"].as_f64().unwrap() >= 1.0);
    }
}
