"""``--algo sac``: the a-sac module with Δ forced to 0 (its update math is tested in test_a_sac).

What is specific to the delay-free reference: whatever the task's Δ, the env, the replay views
and both networks see the true state s_t only.
"""

from __future__ import annotations

import numpy as np
import pytest

from adrl.algos import ALGOS
from adrl.config import TrialConfig
from adrl.trial import Trial, run_trial
from tests.agents.sac_testing import tiny_config, widths_seen

S, A = 3, 1  # Pendulum-v1


def test_registry_reuses_the_augmented_state_module() -> None:
    assert ALGOS["sac"].module == ALGOS["a-sac"].module and ALGOS["sac"].delay_free


@pytest.mark.parametrize("delay", [1, 4])
def test_networks_read_the_true_state(delay):
    config = TrialConfig(algo="sac", env="Pendulum-v1", delay=delay, seed=0, total_steps=12,
                         eval_interval=100, eval_episodes=1,
                         hparams={"hidden": (8, 8), "batch_size": 4, "learning_starts": 5})
    trial = Trial(config)
    trial.run()
    actor_w, critic_w = widths_seen(trial.agent.actor), widths_seen(trial.agent.critic.net)
    trial.agent.update(trial.replay, 14)
    trial.agent.act(trial.envs[0].view(trial.delay)[None], None, explore=True)
    assert set(actor_w) == {S}
    assert set(critic_w) == {S + A}
    trial.close()


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
@pytest.mark.parametrize(("env", "delay"), [("Pendulum-v1", 5), ("InvertedPendulum-v4", 3)])
def test_smoke(env, delay):
    config = TrialConfig(algo="sac", env=env, delay=delay, seed=2, total_steps=200,
                         eval_interval=200, eval_episodes=1,
                         hparams={"learning_starts": 100, "batch_size": 32, "hidden": (32, 32)})
    ((record,),) = run_trial(config)
    assert record.step == 200 and np.isfinite(record.return_mean)
    assert {"critic_loss", "q_mean", "actor_loss", "alpha"} <= set(record.metrics)


def test_runs_delay_free_whatever_the_tasks_delay():
    config = tiny_config("sac", delay=7)
    assert config.effective_delay == 0
    trial = Trial(config)
    assert trial.envs[0].observation_space.shape == (S,)
    assert trial.agent.actor.body[0].weight.shape[1] == S  # (K, in, out)
    trial.close()
