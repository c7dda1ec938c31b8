"""APPLR in a page of Python: Stable-Baselines3's TD3 learns θ (the paper's box) on
appl/BarnParams-v0 with APPLR's reward, then drives one episode with its deterministic actor.

    python examples/sb3_td3.py --world barn:train --steps 200000 --out applr-sb3
"""

import argparse
import json

import gymnasium as gym
import numpy as np
from stable_baselines3 import TD3
from stable_baselines3.common.noise import NormalActionNoise

import appl  # noqa: F401  (registers appl/BarnParams-v0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--world", default="barn:train")
    ap.add_argument("--eval-world", default="barn:0")
    ap.add_argument("--steps", type=int, default=200_000, help="environment steps (1 s periods)")
    ap.add_argument("--learning-starts", type=int, default=2048)
    ap.add_argument("--batch-size", type=int, default=128)
    ap.add_argument("--tier", default="fast", help="fast for training, as `appl train`")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="save the SB3 model here")
    a = ap.parse_args(argv)

    # APPLR's observation clips ranges at 2 m; its reward is the environment's default.
    env = gym.make("appl/BarnParams-v0", world=a.world, action="box", reward="applr", tier=a.tier,
                   range_clip_m=2.0, plan_in_info=False)
    noise = NormalActionNoise(mean=np.zeros(8), sigma=0.2 * np.ones(8))
    model = TD3("MlpPolicy", env, action_noise=noise, learning_starts=a.learning_starts, batch_size=a.batch_size,
                gamma=0.99, policy_kwargs=dict(net_arch=[512, 512]), seed=a.seed, verbose=0, device="cpu")
    model.learn(total_timesteps=a.steps)
    if a.out:
        model.save(a.out)

    # Deploy on the faithful stack, one episode.
    test = gym.make("appl/BarnParams-v0", world=a.eval_world, action="box", reward="applr", range_clip_m=2.0)
    obs, info = test.reset(seed=a.seed)
    ret, done = 0.0, False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, r, terminated, truncated, info = test.step(action)
        ret += r
        done = terminated or truncated
    print(json.dumps({"steps": a.steps, "return": ret, "record": info["record"]}))


if __name__ == "__main__":
    main()
