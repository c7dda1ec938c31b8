"""Bad input is a Python exception naming the field; no panic crosses the boundary."""

import gymnasium as gym
import numpy as np
import pytest

import appl
from appl import _appl


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(world="barn:300"), "world"),
        (dict(world="nowhere:1"), "world"),
        (dict(action="joystick"), "action"),
        (dict(reward="likes"), "reward"),
        (dict(reward="oracle", levels=1), "levels"),
        (dict(reward="oracle", levels=True), "levels"),
        (dict(reward="oracle", noise_std=-1), "noise_std"),
        (dict(reward="oracle", delay_periods=99), "delay_periods"),
        (dict(reward="oracle", miss_rate=1.5), "miss_rate"),
        (dict(success_reward=float("nan")), "success_reward"),
        (dict(tier="slow"), "tier"),
        (dict(physics="quantum"), "physics"),
        (dict(library=["theta1", "max_vel_x=50"]), "library[1]"),
        (dict(library=[]), "library"),
        (dict(nav_config={"planner": {"no_such_field": 1}}), "nav_config"),
        (dict(nav_config="/no/such/file.toml"), "nav_config"),
        (dict(range_clip_m=0), "range_clip_m"),
        (dict(run=-1), "run"),
    ],
)
def test_bad_kwargs_raise_config_error_naming_the_field(kwargs, field):
    with pytest.raises(appl.ConfigError) as e:
        appl.BarnParamsEnv(**{"world": "barn:0", **kwargs})
    assert e.value.field == field, str(e.value)
    assert isinstance(e.value, ValueError)
    assert str(e.value).startswith(field)


def test_unknown_kwargs_are_type_errors_naming_them():
    with pytest.raises(TypeError, match="max_speed"):
        gym.make("appl/BarnParams-v0", world="barn:0", max_speed=2)


def test_bad_actions_and_calls_name_the_field():
    env = appl.BarnParamsEnv(world="barn:0")
    with pytest.raises(appl.ConfigError) as e:
        env.step(np.zeros(8))
    assert e.value.field == "reset"
    env.reset(seed=0)
    bad = np.zeros(8)
    bad[5] = np.nan
    with pytest.raises(appl.ConfigError) as e:
        env.step(bad)
    assert e.value.field == "action[5] (path_distance_bias)"
    with pytest.raises(appl.ConfigError) as e:
        env.step(np.zeros(3))
    assert e.value.field == "action"
    with pytest.raises(appl.ConfigError) as e:
        env.reset(options={"speed": 2})
    assert e.value.field == "options['speed']"
    with pytest.raises(appl.ConfigError) as e:
        env.reset(options={"world": "barn:1"})
    assert e.value.field == "options['world']"
    lib = appl.BarnParamsEnv(world="barn:0", action="library")
    lib.reset()
    with pytest.raises(appl.ConfigError) as e:
        lib.step(7)
    assert e.value.field == "action"
    theta = appl.BarnParamsEnv(world="barn:0", action="theta")
    theta.reset()
    with pytest.raises(appl.ConfigError) as e:
        theta.step([-1.0, 1.0, 8, 16, 0.1, 0.75, 1.0, 0.3])
    assert e.value.field == "action" and "max_vel_x" in str(e.value)
    v = appl.BarnParamsVectorEnv(num_envs=2, world="barn:0")
    v.reset(seed=0)
    acts = np.zeros((2, 8))
    acts[1, 0] = np.inf
    with pytest.raises(appl.ConfigError) as e:
        v.step(acts)
    assert e.value.field == "actions[1].action[0] (max_vel_x)"


def test_bad_run_episode_model_and_trainer_arguments_name_the_field(tmp_path):
    cases = [
        (lambda: appl.run_episode("barn:0..2"), "world"),
        (lambda: appl.run_episode("barn:0", params="max_vel_x=-9"), "params"),
        (lambda: appl.run_episode("barn:0", params="theta1", policy="x"), "policy"),
        (lambda: appl.run_episode("barn:0", policy=tmp_path / "none"), "policy"),
        (lambda: appl.run_episode("barn:0", tier="slow"), "tier"),
        (lambda: appl.load_model(tmp_path / "none"), "path"),
        (lambda: appl.load_model(tmp_path, deploy="maybe"), "deploy"),
        (lambda: appl.AppleTrainer("applr"), "method"),
        (lambda: appl.AppleTrainer("apple-disc", levels=300), "levels"),
        (lambda: appl.AppleTrainer("apple-disc", hyper={"lr": -1.0}), "hyper.lr"),
        (lambda: appl.AppleTrainer("apple-disc", hyper={"learning_rate": 1.0}), "hyper.learning_rate"),
        (lambda: appl.AppleTrainer("apple-disc").act(np.zeros(5)), "obs"),
        (lambda: appl.AppleTrainer("apple-disc").feedback(np.zeros(721), 9, 1.0), "action"),
        (lambda: appl.AppleTrainer("apple-disc").feedback(np.zeros(721), 1, float("nan")), "value"),
        (lambda: appl.worlds("barn:1000"), "spec"),
    ]
    for call, field in cases:
        with pytest.raises(appl.ConfigError) as e:
            call()
        assert e.value.field == field, str(e.value)


def test_a_panic_in_rust_becomes_a_runtime_error():
    with pytest.raises(RuntimeError, match="internal error in appl"):
        _appl._panic_for_test()
