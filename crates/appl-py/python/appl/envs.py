"""``appl/BarnParams-v0``: the navigation stack in a BARN world, one step per 1 s parameter period.

Action
    ``action="box"`` (default): Box(-1, 1, (8,)), the paper's parameter box in normalised
    coordinates (as continuous APPLE and APPLR act; integer parameters rounded).
    ``action="theta"``: Box(8) in the parameters' own units over the paper's ranges.
    ``action="library"``: Discrete(K), an index into ``library`` (default θ1…θ7).
    Every step applies its θ through dynamic_reconfigure at the start of the period, as
    ``appl run --policy`` and the learners do.

Observation
    Box(721,) float32: the 720 laser ranges clipped at ``range_clip_m`` (5 m) and mapped to
    r/clip − 0.5, then the local goal direction g/π: the learners' x.

Reward
    ``reward="applr"``: progress_reward·Δy, + success_reward on success, + failure_reward on a
    collision or the time limit (APPLR's). ``reward="oracle"``: the simulated oracle's
    e = v·cos(g) at the end of the period, with ``levels`` (L bins over [0, 2] m/s; the reward
    is the level's value), ``noise_std``, ``delay_periods`` and ``miss_rate`` (a silent period
    rewards 0, ``info["feedback"]`` is None).

Episodes end with ``terminated`` on success or collision, ``truncated`` at BARN's 100 s limit.
``reset(seed=S)`` restarts the episode stream: episode k is job k of ``appl run --world W
--seed S`` (world k mod W, run ``run`` + k div W), so the same (world, run, seed) gives the same
episode as ``appl run``; ``options={"run": R, "world": i or name}`` picks one.

Info: time, pose (x, y, yaw; true), velocity (v, ω; the stack's estimate), local_goal_direction,
theta (the θ of the period just driven), theta_name, status, periods, world, run, seed, plan
(the global plan, an (N, 2) array in world coordinates), feedback / feedback_level (oracle
rewards), and at the end ``record``: the run line ``appl run --json`` prints (BARN's metrics:
success, collided, timeout, time_s, path_length_m, optimal_time_s, nav_metric, …).
"""

import json

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _appl, _convert

OBS_DIM = 721
_PARAMS = json.loads(_appl.params_json())


def _core_kwargs(world, action, library, reward, progress_reward, success_reward, failure_reward, levels,
                 noise_std, delay_periods, miss_rate, tier, physics, noise, nav_config, run, range_clip_m,
                 method):
    return dict(
        world=str(world),
        action=str(action),
        library=_convert.library(library),
        reward=str(reward),
        progress_reward=float(progress_reward),
        success_reward=float(success_reward),
        failure_reward=float(failure_reward),
        levels=_convert.levels(levels),
        noise_std=float(noise_std),
        delay_periods=int(delay_periods),
        miss_rate=float(miss_rate),
        tier=str(tier),
        physics=str(physics),
        noise=bool(noise),
        nav_config=_convert.nav_config(nav_config),
        run=int(run),
        range_clip_m=float(range_clip_m),
        method=str(method),
    )


def _spaces(action, k):
    low = np.full(OBS_DIM, -0.5, dtype=np.float32)
    high = np.full(OBS_DIM, 0.5, dtype=np.float32)
    low[-1], high[-1] = -1.0, 1.0
    obs = spaces.Box(low, high, dtype=np.float32)
    if action == "library":
        act = spaces.Discrete(k)
    elif action == "theta":
        lo = np.array([p["min"] for p in _PARAMS["params"]], dtype=np.float32)
        hi = np.array([p["max"] for p in _PARAMS["params"]], dtype=np.float32)
        act = spaces.Box(lo, hi, dtype=np.float32)
    else:
        act = spaces.Box(-1.0, 1.0, (8,), dtype=np.float32)
    return obs, act


def _obs(b):
    return np.frombuffer(b, dtype="<f4").astype(np.float32)


def _info(d, step=None):
    if "plan" in d:
        d["plan"] = np.frombuffer(d["plan"], dtype="<f8").reshape(-1, 2).copy()
    d["pose"] = np.asarray(d["pose"])
    d["velocity"] = np.asarray(d["velocity"])
    d["theta"] = np.asarray(d["theta"])
    if step is not None:
        d["feedback"], d["feedback_level"] = step
    return d


class BarnParamsEnv(gym.Env):
    """One BARN episode of the navigation stack per Gymnasium episode (see the module doc)."""

    metadata = {"render_modes": []}

    def __init__(self, world="barn:train", action="box", library=None, reward="applr", progress_reward=1.0,
                 success_reward=20.0, failure_reward=-100.0, levels="inf", noise_std=0.0, delay_periods=0,
                 miss_rate=0.0, tier="faithful", physics="jackal", noise=True, nav_config=None, run=0,
                 range_clip_m=5.0, method="gym", plan_in_info=True, render_mode=None):
        if render_mode is not None:
            raise _convert._config_error("render_mode", f"{render_mode!r}: appl draws with `appl render`")
        kw = _core_kwargs(world, action, library, reward, progress_reward, success_reward, failure_reward, levels,
                          noise_std, delay_periods, miss_rate, tier, physics, noise, nav_config, run, range_clip_m,
                          method)
        self._core = _appl.Env(kw)
        self._discrete = kw["action"] == "library"
        self._plan = bool(plan_in_info)
        self.library = self._core.library
        self.observation_space, self.action_space = _spaces(kw["action"], len(self.library))
        self._world_names = None
        self._spec_text = kw["world"]

    def _world_index(self, w):
        if w is None or isinstance(w, (int, np.integer)):
            return None if w is None else int(w)
        if self._world_names is None:
            self._world_names = [x["name"] for x in json.loads(_appl.worlds_json(self._spec_text))]
        try:
            return self._world_names.index(str(w))
        except ValueError:
            raise _convert._config_error("options['world']", f"{w!r} is not a world of {self._spec_text!r}") from None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"run", "world"}
        if unknown:
            raise _convert._config_error(f"options['{sorted(unknown)[0]}']", "unknown option: expected 'run' or 'world'")
        run = options.get("run")
        b = self._core.reset(seed=seed, run=None if run is None else int(run),
                             world=self._world_index(options.get("world")))
        return _obs(b), _info(self._core.info(self._plan))

    def step(self, action):
        a = _convert.action_index(action) if self._discrete else _convert.action_bytes(action)
        b, reward, terminated, truncated, feedback, level = self._core.step(a)
        info = _info(self._core.info(self._plan), (feedback, level))
        if terminated or truncated:
            info["record"] = json.loads(self._core.record_json())
        return _obs(b), float(reward), bool(terminated), bool(truncated), info

    def raw_observation(self):
        """The raw scan (720 ranges, m; inf where nothing returned) and g (rad) now."""
        b, g = self._core.raw()
        return {"ranges": np.frombuffer(b, dtype="<f4").copy(), "goal_direction": g}

    def run_rust(self, action, steps):
        """Drives up to `steps` periods with one action entirely in Rust; (steps, seconds)."""
        a = _convert.action_index(action) if self._discrete else _convert.action_bytes(action)
        return self._core.run_rust(a, int(steps))

    @property
    def rust_seconds(self):
        """Seconds spent in the Rust reset/step work so far (for overhead measurements)."""
        return self._core.busy_s


def _vec_info(d):
    """An info made batchable: seeds as uint64 (they use all 64 bits), no feedback as NaN / −1."""
    d["seed"] = np.uint64(d["seed"])
    if "feedback" in d:
        d["feedback"] = np.nan if d["feedback"] is None else float(d["feedback"])
        d["feedback_level"] = -1 if d["feedback_level"] is None else int(d["feedback_level"])
    if "record" in d:
        d["record"]["seed"] = np.uint64(d["record"]["seed"])
    return d


class BarnParamsVectorEnv(VectorEnv):
    """``num_envs`` BarnParams episodes stepped together on Rust threads with the GIL released.

    Sub-environment i drives jobs i, i + N, i + 2N, … of the episode stream (so N environments
    over W worlds cover the jobs of ``appl run``), whatever ``threads`` is. Autoreset is
    Gymnasium's next-step mode: the step after an episode ends resets that sub-environment
    (its action ignored) and reports reward 0. ``infos`` carry time, pose, velocity, theta,
    status, world, run, seed (uint64), feedback (NaN when silent) and feedback_level (−1), autoreset
    and, at an episode's end, ``record``.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs=1, threads=None, world="barn:train", action="box", library=None, reward="applr",
                 progress_reward=1.0, success_reward=20.0, failure_reward=-100.0, levels="inf", noise_std=0.0,
                 delay_periods=0, miss_rate=0.0, tier="faithful", physics="jackal", noise=True, nav_config=None,
                 run=0, range_clip_m=5.0, method="gym", render_mode=None, **unused):
        if unused:
            raise TypeError(f"BarnParamsVectorEnv got an unexpected keyword argument '{sorted(unused)[0]}'")
        if render_mode is not None:
            raise _convert._config_error("render_mode", f"{render_mode!r}: appl draws with `appl render`")
        kw = _core_kwargs(world, action, library, reward, progress_reward, success_reward, failure_reward, levels,
                          noise_std, delay_periods, miss_rate, tier, physics, noise, nav_config, run, range_clip_m,
                          method)
        self._core = _appl.VecEnv(int(num_envs), None if threads is None else int(threads), kw)
        self.num_envs = int(num_envs)
        self._discrete = kw["action"] == "library"
        self.library = self._core.library
        self.single_observation_space, self.single_action_space = _spaces(kw["action"], len(self.library))
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    def _obs(self, b):
        return np.frombuffer(b, dtype="<f4").reshape(self.num_envs, OBS_DIM).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        if isinstance(seed, (list, tuple)):
            if len(set(seed)) != 1:
                raise _convert._config_error(
                    "seed", "one base seed for all sub-environments (each drives its own jobs of the stream)")
            seed = seed[0]
        super().reset(seed=seed)
        if options:
            raise _convert._config_error("options", "the vector environment takes no reset options")
        obs = self._obs(self._core.reset(seed))
        infos = {}
        for i in range(self.num_envs):
            infos = self._add_info(infos, _vec_info(_info(self._core.info(i))), i)
        return obs, infos

    def step(self, actions):
        if self._discrete:
            acts = [_convert.action_index(a, f"actions[{i}]") for i, a in enumerate(np.asarray(actions).reshape(self.num_envs, -1))]
        else:
            arr = np.asarray(actions, dtype="<f8").reshape(self.num_envs, -1)
            acts = [row.tobytes() for row in arr]
        b, outs = self._core.step(acts)
        rewards = np.array([o[0] for o in outs], dtype=np.float64)
        terminations = np.array([o[1] for o in outs], dtype=np.bool_)
        truncations = np.array([o[2] for o in outs], dtype=np.bool_)
        infos = {}
        for i, o in enumerate(outs):
            info = _info(self._core.info(i), (o[3], o[4]))
            info["autoreset"] = o[5]
            if o[1] or o[2]:
                info["record"] = json.loads(self._core.record_json(i))
            infos = self._add_info(infos, _vec_info(info), i)
        return self._obs(b), rewards, terminations, truncations, infos
