"""The plan's units of work (adrl.work): each algorithm's counts written out by hand for small
budgets, and checked against what its agent really does in a short trial (one source of truth:
the agent's update asks the same schedule functions the counts are made of)."""

from __future__ import annotations

import pytest

from adrl.agents import dida, sac_parts, vdpo
from adrl.config import TrialConfig
from adrl.trial import Trial
from adrl.work import (
    EVAL,
    IMITATION,
    KL,
    LEARN,
    ROLLOUT,
    WARMUP,
    algo_work,
    evaluations,
    is_eval_step,
    minus,
    trial_work,
    work_seconds,
)


def _hp(algo: str, **fields):
    return TrialConfig(algo=algo, env="Pendulum-v1", delay=2, seed=0, total_steps=100,
                       hparams=fields).hparams


def test_evaluations_every_interval_and_at_the_end():
    # Budget 1050, every 500: after steps 500, 1000 and 1050 (the end).
    assert evaluations(1050, 500, 1050) == 3
    assert evaluations(999, 500, 1050) == 1
    assert evaluations(1000, 500, 1000) == 2  # the end is an interval: counted once
    assert [s for s in range(1, 1051) if is_eval_step(s, 500, 1050)] == [500, 1000, 1050]


def test_the_sac_family_warms_up_then_learns_every_step():
    hp = _hp("a-sac", learning_starts=10)
    # Updates from step 10 on: steps 1..9 are warm-up.
    assert algo_work("a-sac", hp, 100) == {WARMUP: 9, LEARN: 91}
    assert algo_work("dcac", _hp("dcac", learning_starts=10), 100, 5) == {WARMUP: 5, LEARN: 0}
    assert next(s for s in range(1, 20) if sac_parts.learns_at(s, hp)) == 10


def test_dqn_and_tabular_warm_ups():
    dqn = TrialConfig(algo="ad-dqn", env="CartPole-v1", delay=2, aux_delay=0, seed=0,
                      total_steps=100, hparams={"learning_starts": 10}).hparams
    assert algo_work("ad-dqn", dqn, 100) == {WARMUP: 9, LEARN: 91}
    # A tabular learner learns from step learning_starts + 1 (default 0: from the first).
    ql = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=5, aux_delay=3, seed=0,
                     total_steps=100, hparams={"learning_starts": 10}).hparams
    assert algo_work("ad-ql", ql, 100) == {WARMUP: 10, LEARN: 90}


def test_dida_imitation_steps_by_hand():
    # T = 100, T_E = ⌊0.5·100⌋ = 50, N = 20: iterations end at 70, 90 and the cut one at 100.
    # B = 32, 2 epochs: ⌈2·70/32⌉ + ⌈2·90/32⌉ + ⌈2·100/32⌉ = 5 + 6 + 7 = 18 imitation steps.
    hp = _hp("dida", learning_starts=5, dagger_steps=20, imitation_batch_size=32,
             imitation_epochs=2)
    assert algo_work("dida", hp, 100) == {WARMUP: 4, LEARN: 46, ROLLOUT: 50, IMITATION: 18}
    # Up to step 90 only the first two fits are done; up to 60 none.
    assert algo_work("dida", hp, 100, 90)[IMITATION] == 11
    assert algo_work("dida", hp, 100, 60) == {WARMUP: 4, LEARN: 46, ROLLOUT: 10, IMITATION: 0}
    # |D| stops growing at buffer_size = 80: ⌈2·70/32⌉ + 2·⌈2·80/32⌉ = 5 + 5 + 5.
    capped = _hp("dida", learning_starts=5, dagger_steps=20, imitation_batch_size=32,
                 imitation_epochs=2, buffer_size=80)
    assert algo_work("dida", capped, 100)[IMITATION] == 15


def test_dida_quadratic_growth_at_the_default_scale():
    # 1M steps, T_E = 500k, a fit every 1000 steps: Σ_{i=1..500} ⌈(500k + 1000 i) / 32⌉
    # = (500·500k + 1000·500·501/2) / 32 = 11,726,562.5 → 11,726,750 with the ceilings.
    hp = dida.Hyperparams()
    n = algo_work("dida", hp, 1_000_000)[IMITATION]
    assert n == sum(-(-(500_000 + 1000 * i) // 32) for i in range(1, 501))
    assert n == pytest.approx(11.73e6, rel=1e-3)


def test_vdpo_kl_phases_by_hand():
    # learning_starts 5, kl_freq 20, T = 100: phases at 20, 40, 60, 80, 100 → 5 × 20 KL steps.
    hp = _hp("vdpo", learning_starts=5, kl_freq=20)
    assert algo_work("vdpo", hp, 100) == {WARMUP: 4, LEARN: 96, KL: 100}
    # learning_starts 45: the phases at 20 and 40 fall in the warm-up.
    late = _hp("vdpo", learning_starts=45, kl_freq=20)
    assert algo_work("vdpo", late, 100)[KL] == 60
    assert algo_work("vdpo", late, 100, 44)[KL] == 0
    assert [s for s in range(1, 101) if vdpo.kl_phase_at(s, late)] == [60, 80, 100]


def test_trial_work_adds_the_evaluation_episodes():
    config = TrialConfig(algo="a-sac", env="Pendulum-v1", delay=2, seed=0, total_steps=1050,
                         eval_interval=500, eval_episodes=4, hparams={"learning_starts": 10})
    assert trial_work(config) == {WARMUP: 9, LEARN: 1041, EVAL: 12}
    assert trial_work(config.replace(eval_delay="random"))[EVAL] == 24  # the side evaluation
    assert minus(trial_work(config), trial_work(config, 500)) == {WARMUP: 0, LEARN: 550, EVAL: 8}


def test_work_seconds_names_a_kind_the_probe_did_not_time():
    assert work_seconds({LEARN: 10, KL: 0}, {LEARN: 0.5}) == {LEARN: 5.0}
    with pytest.raises(KeyError, match="KL steps"):
        work_seconds({KL: 3}, {LEARN: 0.5})


SMALL = {"hidden": (8, 8), "batch_size": 4, "learning_starts": 5}


def _count_calls(monkeypatch, cls, name):
    calls = []
    original = getattr(cls, name)

    def spy(self, *args, **kwargs):
        calls.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(cls, name, spy)
    return calls


def test_dida_agent_does_the_counted_imitation_steps(monkeypatch):
    config = TrialConfig(algo="dida", env="Pendulum-v1", delay=2, seed=0, total_steps=100,
                         eval_interval=100, eval_episodes=1,
                         hparams={**SMALL, "imitation_hidden": (8,), "dagger_steps": 20,
                                  "imitation_batch_size": 32, "imitation_epochs": 2})
    calls = _count_calls(monkeypatch, dida.DIDA, "imitation_step")
    trial = Trial(config, (0, 1))
    try:
        trial.run()
    finally:
        trial.close()
    assert len(calls) == algo_work("dida", config.hparams, 100)[IMITATION] == 18


def test_vdpo_agent_does_the_counted_kl_steps(monkeypatch):
    config = TrialConfig(algo="vdpo", env="Pendulum-v1", delay=2, seed=0, total_steps=50,
                         eval_interval=50, eval_episodes=1,
                         hparams={**SMALL, "embedding_dim": 8, "kl_freq": 10})
    calls = _count_calls(monkeypatch, vdpo.VDPO, "kl_step")
    belief = _count_calls(monkeypatch, vdpo.VDPO, "belief_step")
    trial = Trial(config)
    try:
        trial.run()
    finally:
        trial.close()
    work = algo_work("vdpo", config.hparams, 50)
    assert len(calls) == work[KL] == 50  # phases at 10, 20, 30, 40, 50
    assert len(belief) == work[LEARN] == 46  # one belief step per learning step (5 … 50)
