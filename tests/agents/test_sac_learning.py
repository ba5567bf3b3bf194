"""Slow tier: the SAC family learns Pendulum-v1 with Δ = 5 (``make test-slow``).

The issue's check: on a ~20k-step budget, ``sac`` and ``ad-sac`` clearly beat ``random``, and
``ad-sac`` with Δτ = 0 beats ``a-sac`` on the mean over 3 seeds. To fit a shared 2-core machine
the networks are (128, 128) with batch 128 (the paper's defaults are (256, 256), 256); every
other hyper-parameter is each algorithm's default (5k warm-up steps; n = 3 for ad-sac, n = 1 for
sac and a-sac as in their source, docs/sac.md). Each algorithm's 3 seeds train as one block
(seed-stacked networks); the blocks go two at a time.
Figures are printed (run with ``-s``) and written to ``$ADRL_LEARNING_OUT`` if set.
"""

from __future__ import annotations

import json
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

ENV, DELAY, STEPS, SEEDS = "Pendulum-v1", 5, 20_000, (0, 1, 2)
SMALL = {"hidden": (128, 128), "batch_size": 128}
RUNS = {  # name → (algo, aux_delay, hyper-parameter overrides)
    "random": ("random", None, {}),
    "sac": ("sac", None, SMALL),
    "ad-sac(0)": ("ad-sac", 0, SMALL),
    "a-sac": ("a-sac", None, SMALL),
}
# "Clearly beats": by at least this much return (Pendulum's random policy scores about -1200;
# a solved swing-up about -150 to -300).
MARGIN = 500.0


def _final_returns(name: str) -> list[float]:
    import torch

    from adrl.config import TrialConfig
    from adrl.trial import run_trial

    torch.set_num_threads(1)
    algo, aux, hp = RUNS[name]
    config = TrialConfig(algo=algo, env=ENV, delay=DELAY, aux_delay=aux, seed=SEEDS[0],
                         total_steps=STEPS, eval_interval=5_000, eval_episodes=10, hparams=hp)
    return [mine[-1].return_mean for mine in run_trial(config, seeds=SEEDS)]


@pytest.fixture(scope="module")
def returns() -> dict[str, list[float]]:
    with ProcessPoolExecutor(max_workers=2) as pool:
        out = dict(zip(RUNS, pool.map(_final_returns, RUNS), strict=True))
    for name, values in out.items():
        print(f"{name:10s} final return per seed {np.round(values, 1).tolist()} "
              f"mean {np.mean(values):.1f}")
    if os.environ.get("ADRL_LEARNING_OUT"):
        with open(os.environ["ADRL_LEARNING_OUT"], "w") as f:
            json.dump(out, f, indent=2)
    return out


@pytest.mark.slow
@pytest.mark.timeout(3600)
@pytest.mark.parametrize("name", ["sac", "ad-sac(0)"])
def test_learns_clearly_better_than_random(returns: dict[str, list[float]], name: str) -> None:
    assert np.mean(returns[name]) > np.mean(returns["random"]) + MARGIN


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_ad_sac_beats_a_sac(returns: dict[str, list[float]]) -> None:
    assert np.mean(returns["ad-sac(0)"]) > np.mean(returns["a-sac"])
