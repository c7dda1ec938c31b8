//! The PyO3 bindings: `appl._appl`. Arrays cross as little-endian bytes (the Python side wraps
//! them with `numpy.frombuffer`), work runs with the GIL released, every `FieldError` becomes
//! `appl.ConfigError` (a `ValueError` whose `field` names the argument) and a panic, should one
//! happen, becomes a `RuntimeError` instead of crossing the boundary.

use crate::api::{self, RunArgs};
use crate::env::{Action, EnvArgs, EnvConfig, EnvCore, StepOut, VecCore};
use crate::error::FieldError;
use crate::model::{Decision, ModelCore, Obs};
use crate::trainer::{self, FeedbackTrainer, TrainerStatus};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Mutex, MutexGuard};

/// The lock, even if a panic (turned into an exception) poisoned it.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

pyo3::create_exception!(_appl, ConfigError, PyValueError, "A bad argument; `field` names it.");

fn to_py(e: FieldError) -> PyErr {
    Python::attach(|py| {
        let err = ConfigError::new_err(e.to_string());
        let _ = err.value(py).setattr("field", e.field.as_str());
        let _ = err.value(py).setattr("message", e.message.as_str());
        err
    })
}

/// Runs `f`, turning a `FieldError` into `ConfigError` and a panic into `RuntimeError`.
fn guard<T>(f: impl FnOnce() -> Result<T, FieldError>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py(e)),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            Err(PyRuntimeError::new_err(format!("internal error in appl (please report it): {msg}")))
        }
    }
}

/// [`guard`] with the GIL released.
fn detached<T: Send>(py: Python<'_>, f: impl FnOnce() -> Result<T, FieldError> + Send) -> PyResult<T> {
    py.detach(|| catch_unwind(AssertUnwindSafe(f)))
        .map_or_else(|panic| guard::<T>(|| std::panic::resume_unwind(panic)), |r| r.map_err(to_py))
}

fn f32_bytes(x: &[f32]) -> Vec<u8> {
    x.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn f64_bytes(x: impl IntoIterator<Item = f64>) -> Vec<u8> {
    x.into_iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn read_f64(field: &str, b: &[u8]) -> Result<Vec<f64>, FieldError> {
    if !b.len().is_multiple_of(8) {
        return Err(FieldError::new(field, format!("{} bytes are not float64 values", b.len())));
    }
    Ok(b.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))).collect())
}

fn read_f32(field: &str, b: &[u8]) -> Result<Vec<f32>, FieldError> {
    if !b.len().is_multiple_of(4) {
        return Err(FieldError::new(field, format!("{} bytes are not float32 values", b.len())));
    }
    Ok(b.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes"))).collect())
}

/// An action from Python: an int (Discrete) or float64 bytes (Box).
fn action(a: &Bound<'_, PyAny>) -> PyResult<Action> {
    if let Ok(b) = a.cast::<PyBytes>() {
        return guard(|| read_f64("action", b.as_bytes()).map(Action::Vector));
    }
    if let Ok(k) = a.extract::<i64>() {
        return Ok(Action::Index(k));
    }
    let v: Vec<f64> =
        a.extract().map_err(|_| to_py(FieldError::new("action", "expected an integer or a sequence of numbers")))?;
    Ok(Action::Vector(v))
}

/// An observation from Python: float32 bytes (features) or (float32 bytes of ranges, g).
fn obs(o: &Bound<'_, PyAny>) -> PyResult<Obs> {
    if let Ok(b) = o.cast::<PyBytes>() {
        return guard(|| read_f32("obs", b.as_bytes()).map(Obs::Features));
    }
    let (ranges, g): (Vec<u8>, f64) = o
        .extract()
        .map_err(|_| to_py(FieldError::new("obs", "expected the 721 features or {'ranges', 'goal_direction'}")))?;
    guard(|| Ok(Obs::Raw { ranges: read_f32("obs['ranges']", &ranges)?, goal_direction: g }))
}

/// A step's (reward, terminated, truncated, feedback, level, reset).
type StepTuple = (f64, bool, bool, Option<f32>, Option<u16>, bool);

/// `Env.step`'s result: the observation's bytes and the step's (reward, terminated, truncated,
/// feedback, level).
type EnvStep<'py> = (Bound<'py, PyBytes>, f64, bool, bool, Option<f32>, Option<u16>);

fn step_tuple(o: &StepOut) -> StepTuple {
    (o.reward, o.terminated, o.truncated, o.feedback, o.feedback_level, o.reset)
}

/// The environment's arguments from the dict `appl.envs` builds (with every key; a missing
/// one keeps `EnvArgs::default()`). A value of the wrong type or an unknown key is a
/// `ConfigError` naming it.
fn env_args(d: &Bound<'_, PyDict>) -> PyResult<EnvArgs> {
    fn get<'a, 'py, T: FromPyObject<'a, 'py>>(key: &str, v: &'a Bound<'py, PyAny>, what: &str) -> PyResult<T> {
        v.extract().map_err(|_| to_py(FieldError::new(key, format!("expected {what}"))))
    }
    let mut a = EnvArgs::default();
    for (k, v) in d.iter() {
        let key: String = k.extract()?;
        let key = key.as_str();
        match key {
            "world" => a.world = get(key, &v, "a world spec string")?,
            "action" => a.action = get(key, &v, "a string")?,
            "library" => a.library = get(key, &v, "None or a list of parameter-set strings")?,
            "reward" => a.reward = get(key, &v, "a string")?,
            "progress_reward" => a.progress_reward = get(key, &v, "a number")?,
            "success_reward" => a.success_reward = get(key, &v, "a number")?,
            "failure_reward" => a.failure_reward = get(key, &v, "a number")?,
            "levels" => a.levels = get(key, &v, "a string")?,
            "noise_std" => a.noise_std = get(key, &v, "a number")?,
            "delay_periods" => a.delay_periods = get(key, &v, "an integer")?,
            "miss_rate" => a.miss_rate = get(key, &v, "a number")?,
            "tier" => a.tier = get(key, &v, "a string")?,
            "physics" => a.physics = get(key, &v, "a string")?,
            "noise" => a.noise = get(key, &v, "a bool")?,
            "nav_config" => a.nav_config = get(key, &v, "None or a string")?,
            "run" => a.first_run = get(key, &v, "an integer")?,
            "range_clip_m" => a.range_clip_m = get(key, &v, "a number")?,
            "method" => a.method = get(key, &v, "a string")?,
            _ => return Err(to_py(FieldError::new(key, "unknown argument"))),
        }
    }
    Ok(a)
}

fn info_dict<'py>(py: Python<'py>, env: &EnvCore, plan: bool) -> PyResult<Bound<'py, PyDict>> {
    let (i, p, job) = guard(|| Ok((env.info()?, if plan { Some(env.plan()?) } else { None }, env.job())))?;
    let d = PyDict::new(py);
    d.set_item("time", i.time)?;
    d.set_item("pose", i.pose)?;
    d.set_item("velocity", i.velocity)?;
    d.set_item("local_goal_direction", i.local_goal_direction)?;
    d.set_item("theta", i.theta)?;
    d.set_item("theta_name", i.theta_name)?;
    d.set_item("status", i.status)?;
    d.set_item("periods", i.periods)?;
    d.set_item("world", job.0)?;
    d.set_item("run", job.1)?;
    d.set_item("seed", job.2)?;
    if let Some(p) = p {
        d.set_item("plan", PyBytes::new(py, &f64_bytes(p.iter().flatten().copied())))?;
    }
    Ok(d)
}

/// One environment's Rust core (`appl.envs.BarnParamsEnv` wraps it).
// Sim is Send but not Sync: the cores sit behind a mutex (uncontended: one caller at a time).
#[pyclass(module = "appl._appl")]
struct Env {
    core: Mutex<EnvCore>,
}

#[pymethods]
impl Env {
    /// `args`: the dict `appl.envs.BarnParamsEnv` builds (its keyword arguments, converted).
    #[new]
    fn new(args: &Bound<'_, PyDict>) -> PyResult<Env> {
        let a = env_args(args)?;
        guard(|| Ok(Env { core: Mutex::new(EnvCore::new(Arc::new(EnvConfig::new(&a)?), 0, 1)) }))
    }

    /// Starts an episode; returns the observation as float32 bytes.
    #[pyo3(signature = (seed=None, run=None, world=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        run: Option<u64>,
        world: Option<usize>,
    ) -> PyResult<Bound<'py, PyBytes>> {
        let mut core = lock(&self.core);
        let c = &mut *core;
        detached(py, || c.reset(seed, run, world))?;
        Ok(PyBytes::new(py, &f32_bytes(core.observation())))
    }

    /// One parameter period: (obs bytes, reward, terminated, truncated, feedback, level).
    fn step<'py>(&mut self, py: Python<'py>, a: &Bound<'py, PyAny>) -> PyResult<EnvStep<'py>> {
        let a = action(a)?;
        let mut core = lock(&self.core);
        let c = &mut *core;
        let out = detached(py, || c.step(&a))?;
        let (r, t, tr, f, l, _) = step_tuple(&out);
        Ok((PyBytes::new(py, &f32_bytes(core.observation())), r, t, tr, f, l))
    }

    #[pyo3(signature = (plan=true))]
    fn info<'py>(&self, py: Python<'py>, plan: bool) -> PyResult<Bound<'py, PyDict>> {
        info_dict(py, &lock(&self.core), plan)
    }

    /// The raw scan (float32 bytes, m) and g (rad).
    fn raw<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyBytes>, f64)> {
        let (r, g) = guard(|| lock(&self.core).raw())?;
        Ok((PyBytes::new(py, &f32_bytes(&r)), g))
    }

    /// The run line (JSON) once the episode has ended, else None.
    fn record_json(&self) -> PyResult<Option<String>> {
        guard(|| lock(&self.core).record_json())
    }

    /// Drives the episode in Rust with one action for up to `steps` periods (no Python per
    /// step): the loop the overhead benchmark compares with. Returns (steps, Rust seconds).
    fn run_rust(&mut self, py: Python<'_>, a: &Bound<'_, PyAny>, steps: u64) -> PyResult<(u64, f64)> {
        let a = action(a)?;
        let mut core = lock(&self.core);
        let core = &mut *core;
        detached(py, || {
            let t0 = std::time::Instant::now();
            let mut n = 0;
            while n < steps && !core.is_done() {
                core.step(&a)?;
                n += 1;
            }
            Ok((n, t0.elapsed().as_secs_f64()))
        })
    }

    /// Seconds spent in the Rust reset/step work so far.
    #[getter]
    fn busy_s(&self) -> f64 {
        lock(&self.core).busy_ns as f64 * 1e-9
    }

    #[getter]
    fn is_done(&self) -> bool {
        lock(&self.core).is_done()
    }

    #[getter]
    fn num_worlds(&self) -> usize {
        lock(&self.core).config().worlds.len()
    }

    /// The library as (name, θ) pairs.
    #[getter]
    fn library(&self) -> Vec<(String, [f64; 8])> {
        lock(&self.core).config().library.iter().map(|s| (s.name.clone(), s.values)).collect()
    }
}

/// N environments stepped together on Rust threads (`appl.envs.BarnParamsVectorEnv` wraps it).
#[pyclass(module = "appl._appl")]
struct VecEnv {
    core: Mutex<VecCore>,
}

#[pymethods]
impl VecEnv {
    /// `args`: as for `Env`, the same for every sub-environment.
    #[new]
    #[pyo3(signature = (num_envs, threads, args))]
    fn new(num_envs: usize, threads: Option<usize>, args: &Bound<'_, PyDict>) -> PyResult<VecEnv> {
        let a = env_args(args)?;
        guard(|| Ok(VecEnv { core: Mutex::new(VecCore::new(Arc::new(EnvConfig::new(&a)?), num_envs, threads)?) }))
    }

    fn observations<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        let core = lock(&self.core);
        let mut b = Vec::with_capacity(core.envs.len() * appl_learn::observation::OBS_DIM * 4);
        for e in &core.envs {
            b.extend(f32_bytes(e.observation()));
        }
        PyBytes::new(py, &b)
    }

    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyBytes>> {
        {
            let mut core = lock(&self.core);
            let c = &mut *core;
            detached(py, || c.reset(seed))?;
        }
        Ok(self.observations(py))
    }

    /// Steps all: (obs bytes N × 721, [(reward, terminated, truncated, feedback, level, reset)]).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyBytes>, Vec<StepTuple>)> {
        let actions = actions.iter().map(action).collect::<PyResult<Vec<_>>>()?;
        let outs = {
            let mut core = lock(&self.core);
            let c = &mut *core;
            detached(py, || c.step(&actions))?
        };
        Ok((self.observations(py), outs.iter().map(step_tuple).collect()))
    }

    #[pyo3(signature = (i, plan=false))]
    fn info<'py>(&self, py: Python<'py>, i: usize, plan: bool) -> PyResult<Bound<'py, PyDict>> {
        let core = lock(&self.core);
        info_dict(py, env_at(&core, i)?, plan)
    }

    fn record_json(&self, i: usize) -> PyResult<Option<String>> {
        let core = lock(&self.core);
        let env = env_at(&core, i)?;
        guard(|| env.record_json())
    }

    #[getter]
    fn library(&self) -> Vec<(String, [f64; 8])> {
        lock(&self.core).envs[0].config().library.iter().map(|s| (s.name.clone(), s.values)).collect()
    }
}

fn env_at(core: &VecCore, i: usize) -> PyResult<&EnvCore> {
    core.envs
        .get(i)
        .ok_or_else(|| to_py(FieldError::new("i", format!("{i} is not one of {} environments", core.envs.len()))))
}

fn decision_dict<'py>(py: Python<'py>, d: &Decision) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("theta", d.theta.values)?;
    out.set_item("name", d.theta.name.as_str())?;
    out.set_item("index", d.index)?;
    out.set_item("box", d.box_coords)?;
    Ok(out)
}

/// A trained model ready to decide θ (`appl.load_model`).
#[pyclass(module = "appl._appl")]
struct Model {
    core: ModelCore,
}

#[pymethods]
impl Model {
    #[staticmethod]
    #[pyo3(signature = (path, deploy="mean".to_string()))]
    fn load(py: Python<'_>, path: String, deploy: String) -> PyResult<Model> {
        detached(py, || Ok(Model { core: ModelCore::load(&path, &deploy)? }))
    }

    /// θ for an observation: a dict with `theta` (8 values), `name`, `index` (library methods)
    /// and `box` (box coordinates).
    fn decide<'py>(&mut self, py: Python<'py>, o: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        let o = obs(o)?;
        let core = &mut self.core;
        let d = detached(py, || core.decide(&o))?;
        decision_dict(py, &d)
    }

    /// Restarts continuous APPLE's sampling stream for the episode with this seed.
    fn reset(&mut self, episode_seed: u64) {
        self.core.reset(episode_seed);
    }

    #[getter]
    fn name(&self) -> String {
        self.core.deployed.name.clone()
    }

    #[getter]
    fn method(&self) -> String {
        self.core.deployed.method.to_string()
    }

    #[getter]
    fn deploy(&self) -> &'static str {
        self.core.deployed.mode.name()
    }

    #[getter]
    fn library(&self) -> Vec<(String, [f64; 8])> {
        self.core.deployed.library.iter().map(|s| (s.name.clone(), s.values)).collect()
    }
}

fn status_dict<'py>(py: Python<'py>, s: TrainerStatus) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("samples", s.samples)?;
    d.set_item("updates", s.updates)?;
    d.set_item("loss", s.loss)?;
    Ok(d)
}

/// APPLE trained from feedback the caller supplies (`appl.AppleTrainer`).
#[pyclass(module = "appl._appl")]
struct Trainer {
    core: FeedbackTrainer,
}

#[pymethods]
impl Trainer {
    #[new]
    #[pyo3(signature = (method="apple-disc".to_string(), levels="3".to_string(), library=None, seed=0, budget=None, hyper=None, name=None))]
    fn new(
        method: String,
        levels: String,
        library: Option<Vec<String>>,
        seed: u64,
        budget: Option<u64>,
        hyper: Option<String>,
        name: Option<String>,
    ) -> PyResult<Trainer> {
        guard(|| {
            let m = trainer::method(&method)?;
            let h = trainer::hyper(m, crate::env::levels(&levels)?, hyper.as_deref())?;
            let lib = crate::env::library(library.as_deref())?;
            Ok(Trainer { core: FeedbackTrainer::new(h, lib, seed, budget, name)? })
        })
    }

    #[pyo3(signature = (o, explore=true, epsilon=None))]
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        o: &Bound<'py, PyAny>,
        explore: bool,
        epsilon: Option<f32>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let o = obs(o)?;
        let core = &mut self.core;
        let d = detached(py, || core.act(&o, explore, epsilon))?;
        decision_dict(py, &d)
    }

    fn feedback<'py>(
        &mut self,
        py: Python<'py>,
        o: &Bound<'py, PyAny>,
        a: &Bound<'py, PyAny>,
        value: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (o, a) = (obs(o)?, action(a)?);
        let core = &mut self.core;
        let s = detached(py, || core.feedback(&o, &a, value))?;
        status_dict(py, s)
    }

    fn status<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        status_dict(py, self.core.status())
    }

    #[getter]
    fn epsilon(&self) -> f32 {
        self.core.epsilon()
    }

    #[getter]
    fn method(&self) -> String {
        self.core.hyper.method.to_string()
    }

    #[getter]
    fn library(&self) -> Vec<(String, [f64; 8])> {
        self.core.library.iter().map(|s| (s.name.clone(), s.values)).collect()
    }

    #[pyo3(signature = (deploy="mean".to_string()))]
    fn model(&mut self, deploy: String) -> PyResult<Model> {
        guard(|| Ok(Model { core: self.core.model(crate::model::deployment(&deploy)?)? }))
    }

    #[pyo3(signature = (path, worlds="python".to_string(), tier="faithful".to_string(), physics="jackal".to_string()))]
    fn save(&self, py: Python<'_>, path: String, worlds: String, tier: String, physics: String) -> PyResult<String> {
        let core = &self.core;
        detached(py, || {
            let tier = match tier.as_str() {
                "faithful" => appl_nav::move_base::Tier::Faithful,
                "fast" => appl_nav::move_base::Tier::Fast,
                other => return Err(FieldError::new("tier", format!("`{other}`: expected `faithful` or `fast`"))),
            };
            let physics = match physics.as_str() {
                "jackal" => appl_sim::Physics::Jackal,
                "ideal" => appl_sim::Physics::Ideal,
                other => return Err(FieldError::new("physics", format!("`{other}`: expected `jackal` or `ideal`"))),
            };
            core.save(&path, &worlds, tier, physics)
        })
    }
}

/// `appl run --world W --seed S --first-run R --runs 1 --json`'s line for one run (JSON text),
/// and the trace if asked.
#[pyfunction]
#[pyo3(signature = (world, params=None, policy=None, deploy="mean".to_string(), seed=0, run=0, tier=None,
    physics="jackal".to_string(), noise=true, nav_config=None, trace=false))]
#[allow(clippy::too_many_arguments)]
fn run_episode_json(
    py: Python<'_>,
    world: String,
    params: Option<String>,
    policy: Option<String>,
    deploy: String,
    seed: u64,
    run: u64,
    tier: Option<String>,
    physics: String,
    noise: bool,
    nav_config: Option<String>,
    trace: bool,
) -> PyResult<(String, Option<String>)> {
    let a = RunArgs { world, params, policy, deploy, seed, run, tier, physics, noise, nav_config };
    detached(py, || api::run_episode(&a, trace))
}

#[pyfunction]
fn worlds_json(py: Python<'_>, spec: String) -> PyResult<String> {
    detached(py, || api::worlds_json(&spec))
}

#[pyfunction]
fn params_json() -> String {
    api::params_json()
}

/// Panics on purpose (for the test that no panic crosses the boundary).
#[pyfunction]
fn _panic_for_test() -> PyResult<()> {
    guard(|| -> Result<(), FieldError> { panic!("a deliberate panic") })
}

#[pymodule]
fn _appl(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("ConfigError", m.py().get_type::<ConfigError>())?;
    m.add_class::<Env>()?;
    m.add_class::<VecEnv>()?;
    m.add_class::<Model>()?;
    m.add_class::<Trainer>()?;
    m.add_function(wrap_pyfunction!(run_episode_json, m)?)?;
    m.add_function(wrap_pyfunction!(worlds_json, m)?)?;
    m.add_function(wrap_pyfunction!(params_json, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_test, m)?)?;
    Ok(())
}
