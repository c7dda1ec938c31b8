import numpy as np

import appl


def test_the_step_api_trains_discrete_apple_from_the_callers_feedback(tmp_path):
    env = appl.BarnParamsEnv(world="barn:10", action="library", tier="fast")
    t = appl.AppleTrainer("apple-disc", levels=2, seed=3, budget=40,
                          hyper={"warmup_samples": 16, "batch_size": 16, "hidden": [32]})
    obs, _ = env.reset(seed=0)
    eps0 = t.epsilon
    for _ in range(40):
        d = t.act(obs)
        assert isinstance(d["action"], int) and d["name"] == env.library[d["action"]][0]
        nxt, _, term, trunc, info = env.step(d["action"])
        s = t.feedback(obs, d["action"], 1.0 if d["action"] == 4 else 0.0)  # "use θ5"
        obs = nxt if not (term or trunc) else env.reset()[0]
    assert s["samples"] == 40 and s["updates"] >= 24 and np.isfinite(s["loss"])
    assert t.epsilon < eps0
    path = t.save(tmp_path / "m")
    model = appl.load_model(tmp_path / "m")
    assert path.endswith("model.json") and model.method == "apple-disc"
    live = t.model()
    for _ in range(3):
        assert model.decide(obs)["index"] == live.decide(obs)["index"]


def test_train_apple_with_a_callback_trains_continuous_apple(tmp_path):
    seen = []

    def feedback(info):
        seen.append(info["time"])
        return None if len(seen) % 4 == 0 else appl.oracle_feedback(info)  # silent every fourth period

    t = appl.train_apple(feedback, 30, method="apple-cont", levels="inf", world="barn:11", seed=0, tier="fast",
                         hyper={"warmup_samples": 16, "batch_size": 16, "hidden": [32]}, out=tmp_path / "c")
    assert t.status()["samples"] == 30 and len(seen) == 39
    d = t.act(np.zeros(721, dtype=np.float32))
    assert d["index"] is None and d["action"].shape == (8,) and np.all(np.abs(d["action"]) <= 1)
    m = appl.load_model(tmp_path / "c", deploy="sample")
    assert m.method == "apple-cont" and m.deploy == "sample"
