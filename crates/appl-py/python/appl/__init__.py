"""appl from Python: BARN worlds, the ROS-faithful move_base/navfn/DWA stack and the APPLE
learners, with Gymnasium environments.

``import appl`` registers ``appl/BarnParams-v0``::

    import gymnasium as gym, appl
    env = gym.make("appl/BarnParams-v0", world="barn:3", action="box", reward="applr")
    vec = gym.make_vec("appl/BarnParams-v0", num_envs=4, vectorization_mode="vector_entry_point")
"""

import gymnasium as _gym

from ._appl import ConfigError, __version__
from .api import (
    AppleTrainer,
    Model,
    World,
    load_model,
    oracle_feedback,
    params,
    run_episode,
    train_apple,
    worlds,
)
from .envs import BarnParamsEnv, BarnParamsVectorEnv

ENV_ID = "appl/BarnParams-v0"

if ENV_ID not in _gym.registry:
    _gym.register(
        id=ENV_ID,
        entry_point="appl.envs:BarnParamsEnv",
        vector_entry_point="appl.envs:BarnParamsVectorEnv",
        # The environment ends episodes itself: truncated at BARN's 100 s limit.
        max_episode_steps=None,
    )

__all__ = [
    "AppleTrainer",
    "BarnParamsEnv",
    "BarnParamsVectorEnv",
    "ConfigError",
    "ENV_ID",
    "Model",
    "World",
    "__version__",
    "load_model",
    "oracle_feedback",
    "params",
    "run_episode",
    "train_apple",
    "worlds",
]
