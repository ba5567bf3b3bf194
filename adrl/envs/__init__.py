"""Delayed-MDP environments: wrappers and the standard stack.

    make_env(env_id, delay=Δ, noise_p=p, seed=s) = ObservationDelay(ActionNoise(gym.make(env_id)))
"""

from adrl.envs.delay import ObservationDelay, RandomDelay, encode
from adrl.envs.make import LOCAL_ENVS, env_spaces, make_env
from adrl.envs.noise import ActionNoise

__all__ = [
    "LOCAL_ENVS",
    "ActionNoise",
    "ObservationDelay",
    "RandomDelay",
    "encode",
    "env_spaces",
    "make_env",
]
