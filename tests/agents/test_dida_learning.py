"""Slow tier: DIDA learns Pendulum-v1 with Δ = 5 (``make test-slow``).

One block of 3 seeds, 20k env steps in all: the first 10k train the SAC expert on s_t
(``expert_fraction = 0.5``), the rest are 10 DAgger iterations of 1000 steps (β_0 = 1, then 0).
To fit a shared 2-core machine the expert's networks are (128, 128) with batch 128 and a 1k-step
warm-up (``--algo sac``'s defaults are (256, 256), 256 and 5k); DIDA's own fields are the
authors' defaults. Checks: DIDA's final return (π_D on x_t, the delayed task) clearly beats
``random``'s, and recovers most of its own expert's return on the undelayed task (the frozen
expert's mode on s_t, measured here on the trial's evaluation start states).
Figures are printed (run with ``-s``) and written to ``$ADRL_LEARNING_OUT`` if set.
"""

from __future__ import annotations

import json
import os
import time

import numpy as np
import pytest

ENV, DELAY, STEPS, SEEDS, EPISODES = "Pendulum-v1", 5, 20_000, (0, 1, 2), 10
EXPERT = {"hidden": (128, 128), "batch_size": 128, "learning_starts": 1000}
MARGIN = 500.0  # "clearly beats" random (about -1200 on Pendulum; solved: -150 to -300)
# "Approaches its expert": DIDA's score normalised between random (0) and its own expert on the
# undelayed task (1), means over the seeds. Measured: 0.77 (seed 2 imitates worst: 0.39).
NORMALISED = 0.6


def _expert_returns(trial) -> list[float]:
    """Per seed, the frozen expert's mean return acting with its mode on the true state s_t
    (the undelayed task), on the trial's evaluation start states."""
    from adrl.envs import make_env
    from adrl.trial.loop import _EVAL_SEED_TAG, derived_seed

    agent, out = trial.agent, []
    for k, seed in enumerate(trial.seeds):
        env = make_env(ENV, delay=0)
        total = 0.0
        for j in range(EPISODES):
            s, _ = env.reset(seed=derived_seed(seed, _EVAL_SEED_TAG, j))
            done = False
            while not done:
                rows = np.repeat(np.asarray(s, np.float32)[None], len(trial.seeds), axis=0)
                a = agent.expert.act(rows, None, explore=False)[k]
                s, r, term, trunc, _ = env.step(a)
                total += float(r)
                done = term or trunc
        env.close()
        out.append(total / EPISODES)
    return out


@pytest.fixture(scope="module")
def returns() -> dict[str, list[float]]:
    import torch

    from adrl.config import TrialConfig
    from adrl.trial import Trial, run_trial

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    config = TrialConfig(algo="dida", env=ENV, delay=DELAY, seed=SEEDS[0], total_steps=STEPS,
                         eval_interval=5_000, eval_episodes=EPISODES, hparams=EXPERT)
    trial = Trial(config, SEEDS)
    records = trial.run()
    dida_s = time.perf_counter() - t0
    out = {"dida": [mine[-1].return_mean for mine in records],
           "dida_at_switch": [mine[1].return_mean for mine in records],  # step 10k
           "expert": _expert_returns(trial),
           "imitation_loss": [mine[-1].metrics["imitation_loss"] for mine in records]}
    trial.close()
    rand = TrialConfig(algo="random", env=ENV, delay=DELAY, seed=SEEDS[0], total_steps=STEPS,
                       eval_interval=STEPS, eval_episodes=EPISODES)
    out["random"] = [mine[-1].return_mean for mine in run_trial(rand, seeds=SEEDS)]
    out["dida_wall_s"] = [dida_s]
    for name, values in out.items():
        print(f"{name:15s} per seed {np.round(values, 3).tolist()} mean {np.mean(values):.1f}")
    if os.environ.get("ADRL_LEARNING_OUT"):
        with open(os.environ["ADRL_LEARNING_OUT"], "w") as f:
            json.dump(out, f, indent=2)
    return out


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_dida_clearly_beats_random(returns: dict[str, list[float]]) -> None:
    assert np.mean(returns["dida"]) > np.mean(returns["random"]) + MARGIN


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_dida_approaches_its_expert(returns: dict[str, list[float]]) -> None:
    assert np.mean(returns["expert"]) > np.mean(returns["random"]) + MARGIN  # an expert at all
    low, high = np.mean(returns["random"]), np.mean(returns["expert"])
    assert (np.mean(returns["dida"]) - low) / (high - low) > NORMALISED
