"""Delayed-MDP environments: wrappers and the standard stack.

    make_env(env_id, delay=Δ, noise_p=p, seed=s) = ObservationDelay(ActionNoise(gym.make(env_id)))

An env id is an adrl toy, a gymnasium id, or gymnasium's ``module:EnvId`` (a user's module);
:func:`check_env` checks one before any compute (spaces, episode end, seeding).
"""

from adrl.envs.check import EPISODE_CAP, EnvCheck, check_env, is_user_env
from adrl.envs.delay import ObservationDelay, RandomDelay, encode
from adrl.envs.make import LOCAL_ENVS, base_env, env_spaces, make_env
from adrl.envs.noise import ActionNoise

__all__ = [
    "EPISODE_CAP",
    "LOCAL_ENVS",
    "ActionNoise",
    "EnvCheck",
    "ObservationDelay",
    "RandomDelay",
    "base_env",
    "check_env",
    "encode",
    "env_spaces",
    "is_user_env",
    "make_env",
]
