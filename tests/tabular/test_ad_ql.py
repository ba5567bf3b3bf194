"""Tabular AD-QL: TD targets by hand, the behaviour rule, a smoke run, and convergence."""

from __future__ import annotations

import numpy as np
import pytest

from adrl.algos import ALGOS, in_family
from adrl.cli import main as cli_main
from adrl.config import TrialConfig
from adrl.tabular import solver as so
from adrl.tabular.ad_ql import ADQLAgent
from adrl.tabular.qtable import Hyperparams, Transition
from adrl.tabular.toys import StochasticToy, TradeoffToy
from adrl.trial import Trial, run_trial


def _agent(**hp):
    return ADQLAgent(Hyperparams(**hp), n_actions=4, delay=2, aux_delay=1, gamma=0.5,
                     q_init=0.0, behavior="paper", seed=0)


def test_td_targets_by_hand():
    ag = _agent(lr=0.5, lr_decay=0.0)
    ag.q.rows[b"x'"] = np.array([1.0, 3.0, 2.0, 0.0])  # Δ-policy picks a' = 1 in x'
    ag.q_aux.rows[b"t'"] = np.array([5.0, 4.0, 9.0, 1.0])
    ag.q_aux.counts[b"t'"] = np.zeros(4, np.int64)
    ag.learn(Transition(b"x", b"t", 2, 1.0, 0.5, b"x'", b"t'"))
    # Q target: r + γ Q^τ(x^τ', argmax Q(x')) = 1 + 0.5·4 = 3; Q^τ target: 1 + 0.5·9 = 5.5
    assert ag.q.rows[b"x"].tolist() == [0.0, 0.0, 1.5, 0.0]
    assert ag.q_aux.rows[b"t"].tolist() == [0.0, 0.0, 2.75, 0.0]
    # terminated (cont = 0): both targets are the reward alone
    ag.learn(Transition(b"x", b"t", 2, 1.0, 0.0, b"x'", b"t'"))
    assert ag.q.rows[b"x"][2] == pytest.approx(1.25)
    assert ag.q_aux.rows[b"t"][2] == pytest.approx(1.875)


def test_q_target_reads_the_aux_table_before_it_moves():
    """x^τ' == x^τ (e.g. a slow action): the target uses Q^τ as it was before this update."""
    ag = _agent(lr=1.0)
    ag.q_aux.rows[b"t"] = np.array([2.0, 0.0, 0.0, 0.0])
    ag.q_aux.counts[b"t"] = np.zeros(4, np.int64)
    ag.learn(Transition(b"x", b"t", 0, 0.0, 1.0, b"x", b"t"))
    assert ag.q.rows[b"x"][0] == 2.0 and ag.q_aux.rows[b"t"][0] == 2.0


def test_behaviour_rule_keeps_the_action_q_aux_values_lower():
    ag = _agent(epsilon=0.0)
    x, t = np.zeros(3, np.float32), np.ones(3, np.float32)
    ag.q.rows[x.tobytes()] = np.array([0.0, 0.0, 5.0, 0.0])  # Δ-greedy: 2
    ag.q_aux.rows[t.tobytes()] = np.array([0.0, 7.0, 3.0, 0.0])  # aux-greedy: 1
    assert ag.act(x, t, explore=True) == 2  # Q^τ(2) = 3 < Q^τ(1) = 7
    # Since the aux-greedy action maximises Q^τ, the rule returns the Δ-greedy action
    # for any tables (the paper's argmin) ...
    rng = np.random.default_rng(0)
    for _ in range(200):
        ag.q.rows[x.tobytes()] = rng.normal(size=4)
        ag.q_aux.rows[t.tobytes()] = rng.normal(size=4)
        assert ag.act(x, t, explore=True) == int(np.argmax(ag.q.rows[x.tobytes()]))
    # ... and evaluation ignores x^τ.
    assert ag.act(x, None, explore=False) == int(np.argmax(ag.q.rows[x.tobytes()]))


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_smoke_and_reproducible():
    cfg = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=5, aux_delay=3, seed=3,
                      total_steps=1500, eval_interval=500, eval_episodes=2)
    (a,), (b,) = run_trial(cfg), run_trial(cfg)  # one seed: one list of records
    assert [r.return_mean for r in a] == [r.return_mean for r in b]
    assert a[-1].metrics["updates"] == 1500  # every transition learned from, exactly once
    assert a[-1].metrics["q_aux_states"] <= 2 * 4**3 + 2 * (4**2 + 4 + 1)


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_a_block_of_seeds_learns_each_seed_as_it_would_alone():
    """The tabular learners do not batch: a block runs one learner per seed side by side
    (PerSeed), each on its own ring of the block's replay, so a seed's records are its solo
    run's, diagnostics included."""
    cfg = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=4, aux_delay=2, seed=0,
                      total_steps=900, eval_interval=300, eval_episodes=2)

    def summary(records):
        return [(r.step, r.return_mean, r.return_std, r.metrics) for r in records]

    block = run_trial(cfg, seeds=(3, 4))
    assert len(block) == 2
    for seed, mine in zip((3, 4), block, strict=True):
        (solo,) = run_trial(cfg.replace(seed=seed))
        assert summary(mine) == summary(solo), seed
    assert summary(block[0]) != summary(block[1])


def test_checkpoint_resume_restores_the_tables(tmp_path):
    cfg = TrialConfig(algo="ad-ql", env="toy-stochastic", delay=3, aux_delay=1, seed=0,
                      total_steps=400, eval_interval=200, eval_episodes=1)
    trial = Trial(cfg)
    saved: dict[str, dict[bytes, list[float]]] = {}

    def save_at_200(recs, tr):
        if recs[0].step == 200:
            tr.save(tmp_path / "ck")
            (agent,) = tr.agent.agents
            saved.update(q={k: v.tolist() for k, v in agent.q.rows.items()},
                         q_aux={k: v.tolist() for k, v in agent.q_aux.rows.items()})

    trial.run(save_at_200)
    back = Trial.restore(cfg, tmp_path / "ck")
    (agent,) = back.agent.agents
    assert back.step == 200 and len(agent.q) > 0
    assert {k: v.tolist() for k, v in agent.q.rows.items()} == saved["q"]
    assert {k: v.tolist() for k, v in agent.q_aux.rows.items()} == saved["q_aux"]
    back.run()
    assert back.step == 400


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
@pytest.mark.parametrize("algo", in_family("tabular"))  # every tabular learner registered
def test_cli_end_to_end(tmp_path, algo):
    args = ["train", "--algo", algo, "--env", "toy-tradeoff", "--delay", "5", "--steps", "1500",
            "--eval-interval", "500", "--eval-episodes", "2", "--out", str(tmp_path),
            "--quiet", "--set", "gamma=0.9"]
    if ALGOS[algo].uses_aux_delay:
        args += ["--aux-delay", "3"]
    assert cli_main(args) == 0
    lines = (tmp_path / "evals.csv").read_text().splitlines()
    assert len(lines) == 4 and (tmp_path / "checkpoint" / "trial.pt").exists()


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_learns_the_stochastic_fixed_point():
    """AD-QL(Δτ) on toy-stochastic Δ=4: the learned greedy policy's exact 100-step return is
    within 1% of the fixed point's (90.1 = 1 + 0.9·99, the same for every Δτ)."""
    delay = 4
    mdp = StochasticToy().tabular()
    target = so.start_value(mdp, so.policy_value(mdp, delay, so.ad_policy(mdp, delay, 0),
                                                 gamma=1.0, horizon=100))
    assert target == pytest.approx(90.1)
    for aux in (0, 2):
        cfg = TrialConfig(algo="ad-ql", env="toy-stochastic", delay=delay, aux_delay=aux,
                          seed=0, total_steps=6000, eval_interval=6000, eval_episodes=1)
        trial = Trial(cfg)
        trial.run()
        q = trial.agent.agents[0].q
        pol = so.policy_from_lookup(mdp, delay, lambda x, q=q: (
            int(np.argmax(q.rows[x.tobytes()])) if x.tobytes() in q.rows else None))
        got = so.start_value(mdp, so.policy_value(mdp, delay, pol, gamma=1.0, horizon=100))
        assert got >= 0.99 * target, (aux, got)


def _exact_return(mdp, delay, q):
    pol = so.policy_from_lookup(mdp, delay, lambda x: (
        int(np.argmax(q.rows[x.tobytes()])) if x.tobytes() in q.rows else None))
    return so.start_value(mdp, so.policy_value(mdp, delay, pol, gamma=1.0, horizon=100))


@pytest.mark.slow
def test_stochastic_delay10_learners_approach_the_solver():
    """Paper's setting Δ=10 (toy-stochastic): exact 100-step return of the greedy policies
    vs the solver's 90.1, seed 0. Measured: AD-QL(0) and AD-QL(5) at 90.1 from 16k steps,
    A-QL 82.4 / 87.5 / 89.3 after 16k / 48k / 64k."""
    delay, mdp = 10, StochasticToy().tabular()
    for algo, aux, steps in (("ad-ql", 0, 40_000), ("ad-ql", 5, 40_000), ("a-ql", None, 80_000)):
        cfg = TrialConfig(algo=algo, env="toy-stochastic", delay=delay, aux_delay=aux, seed=0,
                          total_steps=steps, eval_interval=steps, eval_episodes=1)
        trial = Trial(cfg)
        trial.run()
        assert _exact_return(mdp, delay, trial.agent.agents[0].q) >= 0.98 * 90.1, (algo, aux)


@pytest.mark.slow
def test_tradeoff_learners_reach_the_fixed_point_ranking():
    """toy-tradeoff Δ=5 (fixed points' 100-step returns: Δτ 0–2: 67.2, Δτ 3–4: 80.0), seed 0,
    200k steps: the exact returns of AD-QL(3) and AD-QL(4)'s greedy policies beat those of
    Δτ = 0, 1, 2. Measured (seeds 0–2) the ranking holds from 150k steps on."""
    delay = 5
    mdp = TradeoffToy().tabular()
    got = {}
    for aux in range(delay):
        cfg = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=delay, aux_delay=aux, seed=0,
                          total_steps=200_000, eval_interval=200_000, eval_episodes=1)
        trial = Trial(cfg)
        trial.run()
        got[aux] = _exact_return(mdp, delay, trial.agent.agents[0].q)
    assert min(got[3], got[4]) > max(got[0], got[1], got[2]), got


def test_both_updates_by_hand_with_the_step_size_schedule():
    """x, x', x^τ, x^τ' all differ and all hold rows; the entries have update histories.

    Q(x, a)    += α_n [r + γ Q^τ(x^τ', argmax Q(x', ·)) − Q(x, a)],  α_n = lr / (1 + c(n−1))
    Q^τ(x^τ, a) += α_m [r + γ max Q^τ(x^τ', ·) − Q^τ(x^τ, a)]       (its own count m)
    """
    ag = ADQLAgent(Hyperparams(lr=0.8, lr_decay=0.5), n_actions=3, delay=2, aux_delay=1,
                   gamma=0.9, q_init=0.5, behavior="paper", seed=0)
    ag.q.rows = {b"x": np.array([0.2, -0.4, 1.0]), b"x'": np.array([1.0, 3.0, 2.0])}
    ag.q.counts = {b"x": np.array([0, 2, 0]), b"x'": np.array([1, 1, 1])}
    ag.q_aux.rows = {b"t": np.array([-1.0, 2.0, 0.0]), b"t'": np.array([5.0, 4.0, 9.0])}
    ag.q_aux.counts = {b"t": np.array([0, 0, 3]), b"t'": np.array([1, 1, 1])}
    # Wrong readings of the Q target (right: 1.5 + 0.9·Q^τ(t', 1) = 5.1):
    #   Q^τ picks a' (max Q^τ(t') = 9) → 9.6; Q values a' (Q(x', 1) = 3) → 4.2;
    #   current views (Q^τ(t, argmax Q(x) = 2) = 0) → 1.5; the stored action (Q^τ(t', 1)) is
    #   a' here, so a = 1 also checks that the row of a, not of a', is the one that moves.
    ag.learn(Transition(b"x", b"t", 1, 1.5, 0.9, b"x'", b"t'"))
    # Q: n = 3 → α = 0.8 / (1 + 0.5·2) = 0.4: −0.4 + 0.4·(5.1 + 0.4) = 1.8
    # Q^τ: m = 1 → α = 0.8: target 1.5 + 0.9·9 = 9.6; 2 + 0.8·(9.6 − 2) = 8.08
    np.testing.assert_allclose(ag.q.rows[b"x"], [0.2, 1.8, 1.0])
    np.testing.assert_allclose(ag.q_aux.rows[b"t"], [-1.0, 8.08, 0.0])
    assert ag.q.counts[b"x"].tolist() == [0, 3, 0] and ag.q_aux.counts[b"t"].tolist() == [0, 1, 3]
    # The bootstrap rows are read, never written.
    assert ag.q.rows[b"x'"].tolist() == [1.0, 3.0, 2.0]
    assert ag.q_aux.rows[b"t'"].tolist() == [5.0, 4.0, 9.0]
    assert set(ag.q.rows) == {b"x", b"x'"} and set(ag.q_aux.rows) == {b"t", b"t'"}
    # Terminated (cont = 0), same entries again: targets are r alone, step sizes shrink.
    ag.learn(Transition(b"x", b"t", 1, -2.0, 0.0, b"x'", b"t'"))
    # Q: n = 4 → α = 0.8 / 2.5 = 0.32: 1.8 + 0.32·(−2 − 1.8) = 0.584
    # Q^τ: m = 2 → α = 0.8 / 1.5: 8.08 + (0.8/1.5)·(−2 − 8.08) = 2.704
    assert ag.q.rows[b"x"][1] == pytest.approx(0.584)
    assert ag.q_aux.rows[b"t"][1] == pytest.approx(8.08 - 0.8 / 1.5 * 10.08)
    assert ag.updates == 2


def test_unvisited_bootstrap_rows_read_q_init():
    """x', x^τ' never updated: a' is the argmax of a blank row (index 0), Q^τ(x^τ', ·) = q_init."""
    ag = ADQLAgent(Hyperparams(lr=0.5, lr_decay=0.0), n_actions=2, delay=2, aux_delay=0,
                   gamma=0.9, q_init=3.0, behavior="paper", seed=0)
    ag.learn(Transition(b"x", b"t", 1, 1.0, 0.9, b"x'", b"t'"))
    # target 1 + 0.9·3 = 3.7 for both tables, from q_init 3: 3 + 0.5·0.7 = 3.35
    assert ag.q.rows[b"x"].tolist() == [3.0, pytest.approx(3.35)]
    assert ag.q_aux.rows[b"t"].tolist() == [3.0, pytest.approx(3.35)]
    assert b"x'" not in ag.q.rows and b"t'" not in ag.q_aux.rows


@pytest.mark.parametrize(("algo", "aux"), [("a-ql", None), ("ad-ql", 1)])
def test_table_updates_per_env_step(monkeypatch, algo, aux):
    """Budget (docs/tabular.md): each env step's transition updates one entry of each table —
    A-QL one update per step, AD-QL two (one in Q, one in Q^τ): Q gets as many as A-QL's Q."""
    from adrl.tabular import qtable

    counts: dict[int, int] = {}
    real = qtable.QTable.td_update

    def counting(self, *args):
        counts[id(self)] = counts.get(id(self), 0) + 1
        return real(self, *args)

    monkeypatch.setattr(qtable.QTable, "td_update", counting)
    steps = 600
    cfg = TrialConfig(algo=algo, env="toy-tradeoff", delay=3, aux_delay=aux, seed=0,
                      total_steps=steps, eval_interval=steps, eval_episodes=1)
    trial = Trial(cfg)
    trial.run()
    (agent,) = trial.agent.agents
    tables = [agent.q] + ([agent.q_aux] if aux is not None else [])
    assert [counts.get(id(t), 0) for t in tables] == [steps] * len(tables)
    assert sum(counts.values()) == steps * len(tables)
    assert agent.updates == steps
