"""Training budget (issue 12 §2): "all methods train with the same amount of gradient descent".

Every ``train_freq`` env steps (from ``learning_starts``) each DQN-family agent takes exactly one
Adam step on one batch: ``a-dqn`` and ``dqn`` on their one Q, ``ad-dqn`` on Q *or* Q^τ by a fair
coin. So over N env steps all three take the same number of gradient steps, and AD-DQN's
deployed Q gets half of them (in expectation) — the paper's "the training times of π in our
AD-RL is half of that in all baselines". Target copies: every ``target_update_freq`` steps,
both of AD-DQN's targets at once.
"""

from __future__ import annotations

import pytest
import torch

from adrl.agents import a_dqn, ad_dqn
from adrl.config import TrialConfig
from adrl.envs import env_spaces
from tests.agents import dqn_testing as dt

torch.set_num_threads(1)  # as the trial runner does; two threads crawl on a busy machine
SMALL = {"hidden": (16,), "batch_size": 16, "learning_starts": 100, "buffer_size": 2000,
         "train_freq": 5, "target_update_freq": 50}
N_STEPS = 1000
# Steps 100, 105, ..., 1000.
EXPECTED_STEPS = len([s for s in range(1, N_STEPS + 1) if s >= 100 and s % 5 == 0])


def _count_steps(optimizer: torch.optim.Optimizer) -> list[int]:
    count = [0]

    def hook(*_: object) -> None:
        count[0] += 1

    optimizer.register_step_post_hook(hook)
    return count


@pytest.mark.parametrize("algo", ["a-dqn", "dqn", "ad-dqn"])
def test_gradient_steps_per_env_step_are_the_same_for_every_algo(algo: str) -> None:
    aux = 0 if algo == "ad-dqn" else None
    cfg = TrialConfig(algo=algo, env="Acrobot-v1", delay=10, aux_delay=aux, seed=0,
                      total_steps=N_STEPS, hparams=SMALL)
    spaces = env_spaces("Acrobot-v1")
    replay = dt.filled_replay(N_STEPS)
    agent: a_dqn.ADQNAgent | ad_dqn.ADDQNAgent
    if algo == "ad-dqn":
        agent = ad_dqn.build(cfg, spaces)
        q_steps, aux_steps = _count_steps(agent.q.optimizer), _count_steps(agent.q_aux.optimizer)
    else:
        agent = a_dqn.build(cfg, spaces)
        q_steps, aux_steps = _count_steps(agent.q.optimizer), [0]
    for step in range(1, N_STEPS + 1):
        agent.update(replay, step)
    assert EXPECTED_STEPS == 181
    # The same number of gradient steps (one batch each) for every algorithm ...
    assert q_steps[0] + aux_steps[0] == EXPECTED_STEPS
    if algo == "ad-dqn":
        # ... of which the deployed Q gets half by a fair coin (Binomial(181, ½): outside
        # [60, 121] with P < 1e-5).
        assert 60 <= q_steps[0] <= 121
    else:
        assert aux_steps[0] == 0
