"""The Python overhead per step against the Rust loop: one step per simulated second (the
navigation stack's 1 s parameter period), the same episode driven both ways.

The two are interleaved period by period (a Python `env.step` of one environment, then one
period of an identical environment in the Rust loop, alternating which goes first), so that
both see the same load on a shared machine; the time each Python step spends outside the Rust
work is measured within the same steps too. The whole-episode Rust loop is reported beside."""

import json
import os
import time

import appl

WORLD = "barn:0"
ROUNDS = 3


def _paired_episode():
    py_env = appl.BarnParamsEnv(world=WORLD, action="library", plan_in_info=True)
    rust_env = appl.BarnParamsEnv(world=WORLD, action="library")
    py_env.reset(seed=0)
    rust_env.reset(seed=0)
    busy0 = py_env.rust_seconds
    py_s = rust_s = 0.0
    steps = 0
    done = False
    while not done:
        def python_step():
            t0 = time.perf_counter()
            _, _, term, trunc, _ = py_env.step(0)
            return time.perf_counter() - t0, term or trunc

        if steps % 2 == 0:
            dt, done = python_step()
            n, rs = rust_env.run_rust(0, 1)
        else:
            n, rs = rust_env.run_rust(0, 1)
            dt, done = python_step()
        assert n == 1
        py_s += dt
        rust_s += rs
        steps += 1
    assert rust_env._core.is_done, "the same episode both ways"
    return steps, py_s, rust_s, py_s - (py_env.rust_seconds - busy0)


def _rust_episode():
    env = appl.BarnParamsEnv(world=WORLD, action="library")
    env.reset(seed=0)
    return env.run_rust(0, 10**6)


def test_python_overhead_per_step_is_within_five_percent_of_the_rust_loop():
    ratios, outside, py, rust, loop = [], [], [], [], []
    for _ in range(ROUNDS):
        steps, py_s, rust_s, out_s = _paired_episode()
        ratios.append(py_s / rust_s - 1.0)
        outside.append(out_s / rust_s)
        py.append(py_s / steps)
        rust.append(rust_s / steps)
        rsteps, rwall = _rust_episode()
        assert rsteps == steps
        loop.append(rwall / rsteps)
    ratios.sort()
    outside.sort()
    result = {
        "world": WORLD,
        "steps": steps,
        "rounds": ROUNDS,
        "python_ms_per_step": [round(1e3 * x, 3) for x in py],
        "rust_loop_ms_per_step_interleaved": [round(1e3 * x, 3) for x in rust],
        "rust_loop_ms_per_step_whole_episode": [round(1e3 * x, 3) for x in loop],
        "overhead_vs_rust_loop_median": ratios[len(ratios) // 2],
        "overhead_outside_rust_median": outside[len(outside) // 2],
    }
    print("\nbench: " + json.dumps(result))
    if os.environ.get("APPL_BENCH_OUT"):
        with open(os.environ["APPL_BENCH_OUT"], "w") as f:
            json.dump(result, f, indent=1)
    assert result["overhead_outside_rust_median"] <= 0.05, result
    assert result["overhead_vs_rust_loop_median"] <= 0.05, result
