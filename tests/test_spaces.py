"""adrl.spaces: EnvSpaces facts, and env_spaces probing real envs into them."""

from __future__ import annotations

import numpy as np

from adrl.envs import env_spaces
from adrl.spaces import EnvSpaces


def test_obs_dim_is_state_plus_delay_actions():
    sp = EnvSpaces(3, 2, False, 0, np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    assert sp.obs_dim(0) == 3 and sp.obs_dim(4) == 3 + 4 * 2


def test_discrete_and_box_envs():
    acro = env_spaces("Acrobot-v1")
    assert acro.discrete and acro.n_actions == 3 and acro.action_dim == 3  # one-hot actions
    assert acro.state_dim == 6 and acro.obs_dim(10) == 36
    pend = env_spaces("Pendulum-v1")
    assert not pend.discrete and pend.n_actions == 0 and pend.action_dim == 1
    np.testing.assert_array_equal(pend.action_low, [-2.0])
    np.testing.assert_array_equal(pend.action_high, [2.0])
