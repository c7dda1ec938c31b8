import threading
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import appl


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(action="box", reward="applr"),
        dict(action="library", reward="oracle", levels=3, noise_std=0.1, delay_periods=1, miss_rate=0.2),
        dict(action="theta", reward="oracle", levels="inf", tier="fast", physics="ideal"),
    ],
)
def test_registered_env_passes_the_gymnasium_checker(kwargs):
    env = gym.make("appl/BarnParams-v0", world="barn:3", **kwargs)
    check_env(env.unwrapped, skip_render_check=True)
    if kwargs["action"] == "library":
        assert env.action_space == gym.spaces.Discrete(7)
    else:
        assert env.action_space.shape == (8,)
    assert env.observation_space.shape == (721,)


def _drive(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out = [(obs.copy(), info["pose"].copy())]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs.copy(), r, term, trunc, info["pose"].copy(), info["theta"].copy()))
    return out


def _same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for u, v in zip(x, y):
            np.testing.assert_array_equal(u, v)


def test_reset_with_a_seed_makes_episodes_reproducible():
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, 8).astype(np.float32) for _ in range(6)]
    e1 = appl.BarnParamsEnv(world="barn:7", tier="fast")
    e2 = appl.BarnParamsEnv(world="barn:7", tier="fast")
    a = _drive(e1, 11, actions)
    _same(a, _drive(e2, 11, actions))
    _same(a, _drive(e1, 11, actions))  # the same env, reset with the seed again
    other = _drive(e1, 12, actions)
    assert not np.array_equal(a[-1][0], other[-1][0]), "another seed, another episode (noise is on)"
    # The stream: without a seed the next reset is the next run; options pick (world, run).
    e1.reset(seed=11)
    _, info = e1.reset()
    assert (info["world"], info["run"]) == ("barn:7", 1)
    _, info = e1.reset(options={"run": 5})
    assert info["run"] == 5


def test_an_episode_ends_terminated_or_truncated_with_the_barn_record():
    env = appl.BarnParamsEnv(world="barn:0", action="library", tier="fast")
    obs, info = env.reset(seed=0)
    assert info["time"] == 0.0 and info["status"] == "running" and info["plan"].shape[1] == 2
    steps, ret = 0, 0.0
    while True:
        obs, r, term, trunc, info = env.step(0)
        steps += 1
        ret += r
        assert env.observation_space.contains(obs)
        if term or trunc:
            break
    rec = info["record"]
    assert rec["world"] == "barn:0" and rec["run"] == 0 and rec["method"] == "gym"
    assert term == (rec["success"] or rec["collided"]) and trunc == rec["timeout"]
    assert {"nav_metric", "time_s", "optimal_time_s", "path_length_m", "plans", "goal_status"} <= rec.keys()
    assert abs(info["time"] - steps) <= 1.0
    if rec["success"]:
        assert ret > 19.0  # APPLR: the progress plus the success bonus
    with pytest.raises(appl.ConfigError) as e:
        env.step(0)
    assert e.value.field == "step"


def test_the_vector_env_steps_the_jobs_of_single_envs_on_threads():
    kw = dict(world="barn:0..3", tier="fast", action="box")
    acts = np.full((3, 8), 0.3, dtype=np.float32)
    results = []
    for threads in (1, 3):
        v = gym.make_vec("appl/BarnParams-v0", num_envs=3, vectorization_mode="vector_entry_point", threads=threads, **kw)
        obs, infos = v.reset(seed=4)
        assert obs.shape == (3, 721) and list(infos["world"]) == ["barn:0", "barn:1", "barn:2"]
        for _ in range(5):
            obs, rew, term, trunc, infos = v.step(acts)
        results.append(obs)
        v.close()
    np.testing.assert_array_equal(results[0], results[1])
    single = appl.BarnParamsEnv(**kw)
    single.reset(seed=4, options={"world": "barn:2", "run": 0})
    for _ in range(5):
        o, *_ = single.step(acts[2])
    np.testing.assert_array_equal(o, results[0][2])


def test_the_vector_env_autoresets_on_the_next_step():
    v = appl.BarnParamsVectorEnv(num_envs=2, world="barn:0", tier="fast", action="library")
    v.reset(seed=0)
    ended = None
    for _ in range(200):
        obs, rew, term, trunc, infos = v.step(np.zeros(2, dtype=np.int64))
        done = term | trunc
        if ended is not None:
            assert infos["autoreset"][ended] and rew[ended] == 0.0 and infos["time"][ended] == 0.0
            assert infos["run"][ended] in (2, 3)
            break
        if done.any():
            ended = int(np.argmax(done))
            assert infos["_record"][ended]
    assert ended is not None


def test_the_gil_is_released_while_the_vector_env_steps():
    v = appl.BarnParamsVectorEnv(num_envs=2, world="barn:0", threads=2)
    v.reset(seed=0)
    ticks = [0]
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks[0] += 1
            time.sleep(0)

    t = threading.Thread(target=count)
    t.start()
    t0 = time.perf_counter()
    for _ in range(5):
        v.step(np.zeros((2, 8), dtype=np.float32))
    stop.set()
    t.join()
    assert time.perf_counter() - t0 > 0.01
    assert ticks[0] > 50, "another Python thread ran while Rust stepped"


def test_worlds_params_and_their_metrics():
    ws = appl.worlds("barn:0,barn:299,ca:1")
    assert [w.name for w in ws] == ["barn:0", "barn:299", "ca:1"]
    assert ws[0].grid.shape == (30, 30) and ws[0].grid.dtype == np.uint8
    assert set(ws[0].metrics) == {"distance_to_closest_obstacle", "average_visibility", "dispersion",
                                  "characteristic_dimension", "tortuosity"}
    p = appl.params()
    assert [x["name"] for x in p["params"]][0] == "max_vel_x" and len(p["library"]) == 7
