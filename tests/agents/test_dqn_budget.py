"""Training budget (issue 12 §2): "all methods train with the same amount of gradient descent".

Every ``train_freq`` env steps (from ``learning_starts``) each DQN-family agent takes exactly one
Adam step on one batch: ``a-dqn``, ``a-ddqn`` and ``dqn`` on their one Q, ``ad-dqn`` on Q *or*
Q^τ by a fair coin. So over N env steps every algorithm of the family (read from the registry)
takes the same number of gradient steps, and AD-DQN's
deployed Q gets half of them (in expectation) — the paper's "the training times of π in our
AD-RL is half of that in all baselines". Target copies: every ``target_update_freq`` steps,
both of AD-DQN's targets at once.
"""

from __future__ import annotations

import pytest
import torch

from adrl.algos import ALGOS, AlgoSpec
from adrl.config import TrialConfig
from adrl.envs import env_spaces
from tests import registry_cases as rc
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




def _dqn_family(spec: AlgoSpec) -> bool:
    return spec.family == "dqn"


DQN_ALGOS = rc.algos(_dqn_family)  # no exclusions: the budget rule binds the whole family


def test_every_dqn_algorithm_of_the_registry_is_counted() -> None:
    assert rc.uncovered(DQN_ALGOS, _dqn_family) == []
    assert {"a-dqn", "a-ddqn", "dqn", "ad-dqn"} <= set(DQN_ALGOS)
    # A broken copy: the parameter list without a-ddqn is reported.
    assert rc.uncovered([a for a in DQN_ALGOS if a != "a-ddqn"], _dqn_family) == ["a-ddqn"]


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
@pytest.mark.parametrize("algo", DQN_ALGOS)
def test_gradient_steps_per_env_step_are_the_same_for_every_algo(algo: str) -> None:
    ad = ALGOS[algo].uses_aux_delay
    cfg = TrialConfig(algo=algo, env="Acrobot-v1", delay=10, aux_delay=0 if ad else None,
                      seed=0, total_steps=N_STEPS, hparams=SMALL)
    agent = ALGOS[algo].load().build(cfg, env_spaces("Acrobot-v1"))
    replay = dt.filled_replay(N_STEPS)
    # Every Q-network the agent holds: its deployed Q, and an AD agent's auxiliary Q^τ.
    q_steps = _count_steps(agent.q.optimizer)
    aux_steps = _count_steps(agent.q_aux.optimizer) if ad else [0]
    assert hasattr(agent, "q_aux") == ad
    for step in range(1, N_STEPS + 1):
        agent.update(replay, step)
    assert EXPECTED_STEPS == 181
    # The same number of gradient steps (one batch each) for every algorithm ...
    assert q_steps[0] + aux_steps[0] == EXPECTED_STEPS
    if ad:
        # ... of which the deployed Q gets half by a fair coin (Binomial(181, ½): outside
        # [60, 121] with P < 1e-5).
        assert 60 <= q_steps[0] <= 121
    else:
        assert aux_steps[0] == 0
