"""The same (world, run, seed) gives the same episode from Python as from `appl run`."""

import json
import subprocess

import numpy as np

import appl


def cli_line(appl_bin, *args):
    out = subprocess.run([appl_bin, "run", *args, "--runs", "1", "--json"], check=True, capture_output=True, text=True)
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 2 and "summary" in json.loads(lines[1])
    return json.loads(lines[0])


def test_run_episode_is_the_line_appl_run_prints(appl_bin):
    for world, params, seed, run, extra in [
        ("barn:3", "theta4", 2, 1, {}),
        ("barn:120", "max_vel_x=1.2,vx_samples=10", 0, 0, {"tier": "fast"}),
        ("ca:5", "default", 9, 3, {"physics": "ideal"}),
    ]:
        got = appl.run_episode(world, params=params, seed=seed, run=run, **extra)
        flags = ["--world", world, "--params", params, "--seed", str(seed), "--first-run", str(run)]
        for k, v in extra.items():
            flags += [f"--{k}", v]
        assert got == cli_line(appl_bin, *flags)


def test_run_episode_with_a_policy_is_the_line_appl_run_policy_prints(appl_bin, disc_model, cont_model):
    for model, deploy in [(disc_model, "mean"), (cont_model, "sample"), (cont_model, "mean")]:
        got = appl.run_episode("barn:260", policy=model, deploy=deploy, seed=3, run=2)
        want = cli_line(appl_bin, "--world", "barn:260", "--policy", str(model), "--deploy", deploy, "--seed", "3",
                        "--first-run", "2")
        assert got == want


def _drive_env_with(model, world, seed, run):
    env = appl.BarnParamsEnv(world=world, action="theta", method=model.name)
    obs, info = env.reset(seed=seed, options={"run": run})
    model.reset(info["seed"])
    while True:
        theta = model.decide(obs)["theta"]
        obs, _, term, trunc, info = env.step(theta)
        if term or trunc:
            return info["record"]


def test_a_model_driving_the_env_repeats_appl_run_policy(disc_model, cont_model):
    for path, deploy in [(disc_model, "mean"), (cont_model, "sample")]:
        model = appl.load_model(path, deploy=deploy)
        rec = _drive_env_with(model, "barn:260", 3, 2)
        want = appl.run_episode("barn:260", policy=path, deploy=deploy, seed=3, run=2)
        want.pop("deploy", None)  # the env's lines do not say how θ was chosen
        assert rec == want


def test_model_decides_the_same_from_features_and_from_the_raw_scan(disc_model):
    model = appl.load_model(disc_model)
    env = appl.BarnParamsEnv(world="barn:260", action="library")
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        d1 = model.decide(obs)
        d2 = model.decide(env.raw_observation())
        assert d1["index"] == d2["index"] and d1["name"] == d2["name"]
        np.testing.assert_array_equal(d1["theta"], d2["theta"])
        obs, *_ = env.step(d1["index"])
