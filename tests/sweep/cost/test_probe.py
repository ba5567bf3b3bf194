"""The plan's probe: the unit costs it times on a real toy run, its time boxes, its cache key."""

from __future__ import annotations

import math

import pytest

from adrl.sweep.cost import probe as probe_mod
from adrl.sweep.spec import parse_spec
from adrl.work import EVAL, IMITATION, KL, LEARN, ROLLOUT, WARMUP
from tests.sweep.cost.test_plan import SPEC


def test_probe_measures_a_real_toy_run():
    rate = probe_mod.probe_throughput(parse_spec(SPEC), steps=300)
    assert math.isfinite(rate) and rate > 0


def test_the_probe_costs_every_kind_a_toy_run_does():
    costs = probe_mod.probe_costs(parse_spec(SPEC), steps=300)
    assert {LEARN, WARMUP, EVAL, ROLLOUT} <= set(costs)
    assert all(math.isfinite(c) and c > 0 for c in costs.values())


def test_the_probe_times_the_asked_algorithms_group(monkeypatch):
    import adrl.trial

    built = []

    class Spy(adrl.trial.Trial):
        def __init__(self, config, *args, **kwargs):
            built.append(config.algo)
            super().__init__(config, *args, **kwargs)

    monkeypatch.setattr(adrl.trial, "Trial", Spy)
    raw = dict(SPEC)
    raw.pop("algo")
    spec = parse_spec({**raw, "algos": ["ad-ql", "random"]})
    for algo in ("random", "ad-ql"):
        rate = probe_mod.probe_throughput(spec, steps=200, algo=algo)
        assert math.isfinite(rate) and rate > 0
    assert built == ["random", "ad-ql"]
    assert probe_mod.probe_throughput(spec, steps=200) > 0 and built[-1] == "ad-ql"


@pytest.mark.parametrize(("algo", "burst", "extra"), [
    ("dida", IMITATION, {"imitation_hidden": [8]}),
    ("vdpo", KL, {"embedding_dim": 8, "kl_freq": 1000}),
])
def test_the_probe_prices_the_bursts_a_short_run_never_reaches(algo, burst, extra):
    # A 400-step budget: DIDA's first fit (after step 300) and VDPO's first KL phase (step
    # 1000) are beyond the probe's window, yet both come out priced.
    raw = {"name": "b", "algo": algo, "envs": ["Pendulum-v1"], "delays": [2],
           "profile": "smoke", "profiles": {"smoke": {
               "total_steps": 400, "eval_interval": 200, "eval_episodes": 1, "seeds": 2,
               "hparams": {"hidden": [8, 8], "batch_size": 4, "learning_starts": 50,
                           **extra}}}}
    costs = probe_mod.probe_costs(parse_spec(raw), steps=100)
    assert burst in costs and math.isfinite(costs[burst]) and costs[burst] > 0
    assert all(math.isfinite(c) and c > 0 for c in costs.values())


# ---------------------------------------------------------------------------- the cache key
def test_the_key_holds_algo_env_delay_block_and_machine(monkeypatch):
    spec = parse_spec(SPEC)
    key = probe_mod.probe_key(spec, spec.groups[0])
    assert key.startswith("ad-ql | toy-tradeoff | Δ=5 | block=3 | ")
    assert probe_mod.machine() in key
    other_delay = parse_spec({**SPEC, "delays": [6]})
    race = parse_spec({**SPEC, "pruner": {"type": "race", "seeds_min": 2}})
    hp = parse_spec({**SPEC, "hparams": {"lr": 0.2}})
    keys = {probe_mod.probe_key(s, s.groups[0]) for s in (other_delay, race, hp)}
    assert len(keys | {key}) == 4
    monkeypatch.setattr(probe_mod, "machine", lambda: "elsewhere · a CPU · 64 CPUs")
    assert probe_mod.probe_key(spec, spec.groups[0]) != key


# ---------------------------------------------------------------------------- time-bounded windows
class FakeClock:
    """A clock that moves ``tick`` seconds on every read."""

    def __init__(self, tick: float) -> None:
        self.t, self.tick = 0.0, tick

    def __call__(self) -> float:
        self.t += self.tick
        return self.t


def test_the_learning_window_ends_at_its_time_box():
    # Without a time box the window would run 300 steps and 3 CPU seconds at least (here:
    # the whole 1000-step budget); at 0.5 s a read, the 10 s budget's learning box (5.5 s)
    # ends it after a few steps, and the evaluation's box cuts it after MIN_ACTS acts.
    spec = parse_spec(SPEC)
    clock = FakeClock(0.5)
    p = probe_mod.probe(spec, steps=300, budget_s=10.0, cpu=clock, wall=clock)
    lo, last = p.window
    assert probe_mod.MIN_LEARN <= last - lo < 20 and p.timed >= 1
    assert p.eval_cut and all(math.isfinite(c) and c > 0 for c in p.costs.values())
    # The same probe with the time to spare runs its steps.
    free = probe_mod.probe(spec, steps=300, budget_s=1e9)
    assert free.window[1] - free.window[0] >= 300 and not free.eval_cut


def test_a_burst_is_timed_within_its_budget():
    calls = []
    clock = FakeClock(1.0)
    seconds = probe_mod._time_calls(lambda: calls.append(1), budget_s=2.0, clock=clock,
                                   wall=clock)
    assert 2 <= len(calls) <= 3 and seconds > 0  # 23 calls without the box


def test_the_window_stops_before_a_burst_and_the_warm_up_is_cut():
    # VDPO's first KL phase (1000 KL steps at step 1000 after learning_starts 5000 by default)
    # would cost minutes at E = 256: the probe's warm-up is cut to 512 steps (twice the
    # batch) and its window ends before the phase.
    from adrl.work import algo_work, minus

    spec = parse_spec({"name": "v", "algo": "vdpo", "envs": ["Pendulum-v1"], "delays": [3],
                       "profile": "paper", "profiles": {"paper": {
                           "total_steps": 100_000, "eval_interval": 5000,
                           "eval_episodes": 10, "seeds": 2}}})
    g = spec.groups[0]
    config, lo, stop = probe_mod._probe_window(spec.trial_config(g, None, 0), 300)
    assert config.hparams.learning_starts == 512 and lo == 511
    assert lo + probe_mod.MIN_LEARN <= stop < 1000
    units = minus(algo_work("vdpo", config.hparams, 100_000, stop),
                  algo_work("vdpo", config.hparams, 100_000, lo))
    assert units == {**{k: 0 for k in units}, LEARN: stop - lo}
