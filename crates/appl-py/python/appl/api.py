"""The rest of appl from Python: worlds, one-off episodes, trained models, training from feedback."""

import json
import math
import os
from dataclasses import dataclass, field

import numpy as np

from . import _appl, _convert


@dataclass(frozen=True)
class World:
    """A world: its 30 × 30 grid (1 = obstacle, [row, col]), BARN's path cells, the protocol and
    BARN's five difficulty metrics (cells, as the dataset's metric files)."""

    name: str
    grid: np.ndarray
    path: list
    start: tuple
    goal: tuple
    success_radius: float
    time_limit: float
    metrics: dict = field(default_factory=dict)


def worlds(spec):
    """The worlds of a spec (``barn:N``, ``barn:A..B``, ``barn:train``, ``ca:SEED``, a file, …)."""
    out = []
    for w in json.loads(_appl.worlds_json(str(spec))):
        grid = np.array([[1 if ch == "#" else 0 for ch in row] for row in w["grid"]], dtype=np.uint8)
        out.append(World(w["name"], grid, [tuple(c) for c in w["path"]], tuple(w["start"]), tuple(w["goal"]),
                         w["success_radius"], w["time_limit"], w["metrics"]))
    return out


def params():
    """The 8 parameters (name, unit, the paper's range min/max, the dynamic_reconfigure range,
    integer) and the library θ1…θ7."""
    return json.loads(_appl.params_json())


def run_episode(world, params=None, policy=None, *, seed=0, run=0, deploy="mean", tier=None, physics="jackal",
                noise=True, nav_config=None, trace=False):
    """One episode as ``appl run --world W --seed S --first-run R --runs 1 --json`` drives it;
    returns the JSON line it prints, as a dict (and the trace, as ``--trace`` writes it, if
    ``trace``). ``params``: a name (``default``, ``theta4``, ``curve``…), ``'k=v,…'``, a file or
    a dict; ``policy``: a model directory (continuous APPLE deployed by ``deploy``)."""
    if params is not None and policy is not None:
        raise _convert._config_error("policy", "give params or policy, not both")
    line, tr = _appl.run_episode_json(
        str(world),
        params=None if params is None else _convert.param_set(params),
        policy=None if policy is None else os.fspath(policy),
        deploy=str(deploy),
        seed=int(seed),
        run=int(run),
        tier=None if tier is None else str(tier),
        physics=str(physics),
        noise=bool(noise),
        nav_config=_convert.nav_config(nav_config),
        trace=bool(trace),
    )
    record = json.loads(line)
    return (record, json.loads(tr)) if trace else record


def _decision(d):
    d["theta"] = np.asarray(d["theta"], dtype=np.float64)
    d["box"] = np.asarray(d["box"], dtype=np.float32)
    return d


class Model:
    """A trained model (``appl train``'s or one :class:`AppleTrainer` saved), ready to decide θ."""

    def __init__(self, core):
        self._core = core

    @property
    def name(self):
        return self._core.name

    @property
    def method(self):
        return self._core.method

    @property
    def deploy(self):
        return self._core.deploy

    @property
    def library(self):
        return self._core.library

    def decide(self, obs):
        """θ for an observation: the environment's 721 features, or {'ranges', 'goal_direction'}
        (raw, m and rad). Returns {'theta': 8 values, 'name', 'index' (library methods, else None),
        'box': box coordinates}; feed ``theta`` to ``action="theta"``, ``index`` to
        ``action="library"``. With the features, the APPLE methods see exactly what
        ``appl run --policy`` shows them; APPLI and APPLR read ranges beyond 5 m as 5 m then."""
        return _decision(self._core.decide(_convert.obs(obs)))

    def reset(self, episode_seed):
        """Restarts continuous APPLE's sampling stream (``deploy="sample"``) as ``appl run`` does
        for the run with this seed (``info["seed"]``)."""
        self._core.reset(int(episode_seed))


def load_model(path, deploy="mean"):
    """Loads a checkpoint (a model directory or its ``model.json``)."""
    return Model(_appl.Model.load(os.fspath(path), str(deploy)))


class AppleTrainer:
    """APPLE trained from feedback you supply, one period at a time::

        trainer = appl.AppleTrainer("apple-disc", levels=3)
        d = trainer.act(obs)                       # θ for the next period (exploring)
        obs2, *_ , info = env.step(d["action"])    # drive it (env action="library" / "box")
        trainer.feedback(obs, d["action"], value)  # how it went (m/s on the oracle's scale)

    Each sample joins the dataset and the networks make the updates due (``updates_per_sample``
    once ``warmup_samples`` are in); ``save(DIR)`` writes a model ``appl run --policy DIR`` and
    :func:`load_model` read. ``hyper`` overrides fields of the model card's ``hyper``; ``budget``
    plans discrete APPLE's ε decay like ``appl train --feedback``.
    """

    def __init__(self, method="apple-disc", levels=3, library=None, seed=0, budget=None, hyper=None, name=None):
        self._core = _appl.Trainer(
            method=str(method),
            levels=_convert.levels(levels),
            library=_convert.library(library),
            seed=int(seed),
            budget=None if budget is None else int(budget),
            hyper=None if hyper is None else json.dumps(hyper),
            name=None if name is None else str(name),
        )
        self._discrete = self._core.method == "apple-disc"

    @property
    def method(self):
        return self._core.method

    @property
    def library(self):
        return self._core.library

    @property
    def epsilon(self):
        return self._core.epsilon

    def act(self, obs, explore=True, epsilon=None):
        """θ for the next period. Adds ``action``: the library index (discrete APPLE) or the box
        coordinates (continuous) to step an environment with and to give back to ``feedback``."""
        d = _decision(self._core.act(_convert.obs(obs), bool(explore), None if epsilon is None else float(epsilon)))
        d["action"] = d["index"] if self._discrete else d["box"]
        return d

    def feedback(self, obs, action, value):
        """Labels the period driven from ``obs`` with ``action``; returns {samples, updates, loss}."""
        a = _convert.action_index(action) if self._discrete else _convert.action_bytes(action)
        return self._core.feedback(_convert.obs(obs), a, float(value))

    def status(self):
        return self._core.status()

    def model(self, deploy="mean"):
        """The policy as it is now."""
        return Model(self._core.model(str(deploy)))

    def save(self, path, worlds="python", tier="faithful", physics="jackal"):
        """Writes ``path/model.json`` + ``path/model.safetensors``; returns the card's path."""
        return self._core.save(os.fspath(path), str(worlds), str(tier), str(physics))


def oracle_feedback(info):
    """The paper's simulated oracle for a step's info: e = v·cos(g) (m/s)."""
    return float(info["velocity"][0] * math.cos(info["local_goal_direction"]))


def train_apple(feedback, budget, *, method="apple-disc", levels=3, world="barn:train", seed=0, hyper=None,
                library=None, out=None, tier="faithful", physics="jackal", noise=True, nav_config=None):
    """Trains APPLE on ``world`` from a feedback callback: after each 1 s period the callback gets
    the step's info (pose, velocity, local_goal_direction, theta, time, …) and returns the
    feedback for it, or None for none. Stops after ``budget`` signals; saves to ``out`` if
    given. Returns the :class:`AppleTrainer`."""
    from .envs import BarnParamsEnv

    trainer = AppleTrainer(method, levels=levels, library=library, seed=seed, budget=budget, hyper=hyper)
    env = BarnParamsEnv(world=world, action="library" if trainer._discrete else "box", library=library,
                        tier=tier, physics=physics, noise=noise, nav_config=nav_config, plan_in_info=False)
    obs, _ = env.reset(seed=seed)
    given = 0
    while given < int(budget):
        d = trainer.act(obs)
        nxt, _, terminated, truncated, info = env.step(d["action"])
        value = feedback(info)
        if value is not None:
            trainer.feedback(obs, d["action"], value)
            given += 1
        obs = nxt
        if terminated or truncated:
            obs, _ = env.reset()
    if out is not None:
        trainer.save(out, worlds=str(world), tier=tier, physics=physics)
    return trainer
