"""The examples, run on tiny budgets."""

import json
import subprocess
import sys
from pathlib import Path

import appl

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(script, *args, timeout=600):
    out = subprocess.run([sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True,
                         timeout=timeout)
    assert out.returncode == 0, out.stderr[-4000:]
    return [json.loads(l) for l in out.stdout.splitlines() if l.startswith("{")]


def test_stable_baselines3_td3_learns_theta_on_barn_params(tmp_path):
    lines = _run("sb3_td3.py", "--world", "barn:0..4", "--eval-world", "barn:0", "--steps", "40",
                 "--learning-starts", "20", "--batch-size", "16", "--out", str(tmp_path / "td3"))
    rec = lines[-1]["record"]
    assert lines[-1]["steps"] == 40 and rec["world"] == "barn:0"
    assert (tmp_path / "td3.zip").exists()


def test_ray_actors_collect_the_episodes_one_process_drives():
    lines = _run("ray_collect.py", "--world", "barn:0..2", "--runs", "1", "--actors", "2", "--tier", "fast")
    records, summary = lines[:-1], lines[-1]["summary"]
    assert summary["runs"] == 2 and [r["world"] for r in records] == ["barn:0", "barn:1"]
    env = appl.BarnParamsEnv(world="barn:0..2", action="library", tier="fast")
    for w, rec in enumerate(records):
        env.reset(seed=0, options={"world": w, "run": 0})
        while True:
            *_, term, trunc, info = env.step(0)
            if term or trunc:
                break
        assert info["record"] == rec
