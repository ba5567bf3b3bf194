"""The race's per-group rounds (adrl.sweep.run.rounds.RaceRounds), driven by hand without Ray.

A fake monitor stands in for the results table: a segment's rows (a fixed function of Δτ,
seed and step) arrive when the test says the segment ended, and the segment's rung
checkpoint is written then, as ``train_segment`` would.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from adrl.sweep.cost.model import segment_cost
from adrl.sweep.decide.race import Segment
from adrl.sweep.run.rounds import RaceRounds
from adrl.sweep.run.trainable import segment_checkpoint
from adrl.sweep.spec import parse_spec, resolve_sweep
from adrl.sweep.store import answers

pytestmark = pytest.mark.unit

# Two groups: Δ=2 with Δτ ∈ {0, 1} and Δ=4 with Δτ ∈ {0, 1, 2, 3}; 4 seeds in blocks of 2,
# rungs at half and all of a 400-step budget, a race that decides on the first block's data
# when the gaps below are large.
RAW = {"name": "rounds", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [2, 4],
       "aux_delays": "auto", "profile": "smoke",
       "profiles": {"smoke": {"total_steps": 400, "eval_interval": 100, "eval_episodes": 1,
                              "seeds": 4}},
       "pruner": {"type": "race", "rungs": [0.5, 1.0], "confidence": 0.6, "seeds_min": 2,
                  "seeds_step": 2, "epsilon": 0.0}}


def _return(aux: int | None, seed: int, step: int) -> float:
    """Δτ=1 best, the others far behind; seeds differ a little (a fixed pattern)."""
    base = {0: 10.0, 1: 30.0, 2: 12.0, 3: 11.0}.get(aux, 0.0)  # type: ignore[arg-type]
    return base + 0.5 * ((seed * 7 + step // 100) % 3) + step / 100


class FakeMonitor:
    """What RaceRounds reads of the live monitor: the group's curves, and a stream."""

    def __init__(self) -> None:
        self.stream = io.StringIO()
        self.rows: dict[str, dict[Any, dict[int, dict[int, float]]]] = {}
        self.states: list[str] = []

    def add(self, key: str, work: dict[str, Any], interval: int) -> None:
        cands = self.rows.setdefault(key, {})
        for seed in work["seeds"]:
            for step in range(work["start"] + interval, work["stop"] + 1, interval):
                cands.setdefault(work["aux_delay"], {}).setdefault(seed, {})[step] = \
                    _return(work["aux_delay"], seed, step)

    def curves(self, group: Any) -> dict[Any, dict[int, dict[int, float]]]:
        return self.rows.get(group.key, {})

    def set_race_states(self, group: Any, res: Any, failed: Any) -> None:
        self.states.append(group.key)

    def flush(self) -> None:
        pass

    def table(self) -> pd.DataFrame:
        return pd.DataFrame()


@pytest.fixture
def no_study(monkeypatch):
    """The Optuna mirror is tested with the real table elsewhere; here only its call."""
    written: list[str] = []
    monkeypatch.setattr(answers, "write_race_study",
                        lambda sweep_dir, group, table, res, spec: written.append(group.key))
    return written


def _end(rr: RaceRounds, fake: FakeMonitor, tmp: Path, tid: str,
         configs: dict[str, dict[str, Any]], error: bool = False) -> None:
    """Segment ``tid`` ended: its rows and its rung checkpoint exist, then the event."""
    work = configs.pop(tid)["work"]
    if not error:
        fake.add(work["group"], work, rr.spec.budget.eval_interval)
        if work["stop"] < rr.spec.budget.total_steps:
            ckpt = segment_checkpoint(tmp / "race" / work["group"], work["aux_delay"],
                                      work["seeds"], work["stop"])
            ckpt.mkdir(parents=True, exist_ok=True)
            (ckpt / "trial.pt").write_bytes(b"")
    rr.segment_ended(tid, error)


def _drive(tmp: Path, workers: int, no_study: list[str]) -> tuple[RaceRounds, FakeMonitor,
                                                                   list[str]]:
    """Run the race to the end on ``workers`` slots, always ending the oldest live one."""
    spec = parse_spec(RAW)
    fake = FakeMonitor()
    rr = RaceRounds(resolve_sweep(spec), list(spec.groups), tmp, fake)  # type: ignore[arg-type]
    live: dict[str, dict[str, Any]] = {}
    n, events = 0, []
    while True:
        while len(live) < workers:
            cfg = rr.next_segment(f"t{n}")
            if cfg is None:
                break
            live[f"t{n}"] = cfg
            events.append(f"start {cfg['work']['group']} {cfg['work']['aux_delay']}")
            n += 1
        if not live:
            assert rr.exhausted()
            break
        _end(rr, fake, tmp, next(iter(live)), live)
    return rr, fake, events


def test_a_group_starts_its_next_round_while_another_groups_segment_runs(tmp_path, no_study):
    spec = parse_spec(RAW)
    short, long_ = spec.groups  # Δ=2: 2 candidates; Δ=4: 4 candidates
    fake = FakeMonitor()
    resolved = resolve_sweep(spec)
    rr = RaceRounds(resolved, list(spec.groups), tmp_path, fake)  # type: ignore[arg-type]
    live: dict[str, dict[str, Any]] = {}
    # Round 1 of both groups is queued: block 0 (seeds 0, 1) of 2 + 4 candidates to the rung,
    # one segment per seed (AD-QL is a per-seed learner).
    for i in range(12):
        live[f"t{i}"] = rr.next_segment(f"t{i}")  # type: ignore[assignment]
    assert rr.next_segment("t12") is None and rr.ready == []
    by_group: dict[str, list[str]] = {}
    for tid, cfg in live.items():
        by_group.setdefault(cfg["work"]["group"], []).append(tid)
    assert {k: len(v) for k, v in by_group.items()} == {short.key: 4, long_.key: 8}
    assert sorted((live[t]["work"]["aux_delay"], live[t]["work"]["seeds"][0])
                  for t in by_group[short.key]) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    # The short group's four segments end; the long group's eight are still running.
    for tid in by_group[short.key]:
        _end(rr, fake, tmp_path, tid, live)
    nxt = rr.next_segment("t13")
    # ... and the short group's next round is handed out at once (a barrier would wait).
    assert nxt is not None and nxt["work"]["group"] == short.key
    assert nxt["work"]["start"] == 200 and nxt["work"]["stop"] == 400
    assert len([t for t in live if live[t]["work"]["group"] == long_.key]) == 8
    assert f"{short.key}: round 2" in fake.stream.getvalue()
    assert f"{long_.key}: round 2" not in fake.stream.getvalue()


def test_per_group_rounds_give_the_same_answers_on_any_worker_count(tmp_path, no_study):
    one, _, _ = _drive(tmp_path / "w1", 1, no_study)
    three, fake3, _ = _drive(tmp_path / "w3", 3, no_study)
    eight, _, _ = _drive(tmp_path / "w8", 8, no_study)
    keys = [g.key for g in one.spec.groups]
    assert set(one.answers) == set(keys) and one.answers == three.answers == eight.answers
    a = one.answers[keys[1]]
    assert a["best"] == 1 and a["plausible"] == [1]
    assert all(st.finished for st in three.groups.values())
    assert sorted(no_study) == sorted(keys * 3)  # one study per group and run
    for key in keys:
        assert (tmp_path / "w3" / "tune" / key / ".adrl-done").exists()
        assert f"{key}: decided after" in fake3.stream.getvalue()


def test_ready_segments_go_longest_first_ties_in_spec_order(tmp_path, no_study):
    raw = {k: v for k, v in RAW.items() if k != "algo"}
    spec = parse_spec({**raw, "algos": ["ad-ql", "a-ql"]})
    rates = {"ad-ql": 1000.0, "a-ql": 100.0}  # a-ql 10x slower per env step
    cost = segment_cost(spec, rates)
    resolved = resolve_sweep(spec)
    rr = RaceRounds(resolved, list(spec.groups), tmp_path, FakeMonitor(), cost)  # type: ignore
    order = []
    while (cfg := rr.next_segment(f"t{len(order)}")) is not None:
        order.append((cfg["work"]["group"], cfg["work"]["aux_delay"], cfg["work"]["stop"]))
    costs = [cost((spec.group(g), Segment(a, 0, (0,), 0, s))) for g, a, s in order]
    assert costs == sorted(costs, reverse=True)
    # a lone a-ql candidate trains straight to the end, 10x slower: it goes first
    assert order[0][1] is None and order[0][2] == 400
    # equal costs keep spec order (group, then candidate, then the block's seeds: one segment
    # per seed for these per-seed learners)
    ad = [(g, a) for g, a, _ in order if a is not None]
    spec_order = [(g.key, a) for g in spec.groups if g.algo == "ad-ql" for a in g.aux_delays
                  for _ in (0, 1)]
    assert ad == spec_order


def test_a_failed_segment_holds_only_its_group_until_it_is_recorded(tmp_path, no_study):
    spec = parse_spec(RAW)
    short, long_ = spec.groups
    fake = FakeMonitor()
    resolved = resolve_sweep(spec)
    rr = RaceRounds(resolved, list(spec.groups), tmp_path, fake)  # type: ignore[arg-type]
    live = {f"t{i}": rr.next_segment(f"t{i}") for i in range(12)}
    tids = {k: [t for t in live if live[t]["work"]["group"] == k]  # type: ignore[index]
            for k in (short.key, long_.key)}
    _end(rr, fake, tmp_path, tids[short.key][0], live, error=True)  # type: ignore[arg-type]
    for tid in tids[short.key][1:]:
        _end(rr, fake, tmp_path, tid, live)  # type: ignore[arg-type]
    for tid in tids[long_.key]:
        _end(rr, fake, tmp_path, tid, live)  # type: ignore[arg-type]
    nxt = rr.next_segment("t9")
    assert nxt is not None and nxt["work"]["group"] == long_.key  # the other group goes on
    assert not rr.groups[short.key].finished and rr.groups[short.key].stalled
    rr.record_failures([(short.key, 0, "DivergenceError")])
    assert rr.groups[short.key].failed == {0} and not rr.groups[short.key].stalled
    assert "Δτ=0 failed after 2 retries (DivergenceError)" in fake.stream.getvalue()
    assert (tmp_path / "race" / short.key / "failed.json").exists()


def test_confirmation_runs_after_the_race_on_fresh_seeds_and_joins_the_answer(tmp_path,
                                                                             no_study):
    raw = {**RAW, "confirm_seeds": 2}
    spec = parse_spec(raw)
    c4, c5 = spec.confirm_seed_ids
    assert (c4, c5) == (1_000_000, 1_000_001)  # a range raced seeds never reach
    fake = FakeMonitor()
    resolved = resolve_sweep(spec)
    rr = RaceRounds(resolved, list(spec.groups), tmp_path, fake)  # type: ignore[arg-type]
    live: dict[str, dict[str, Any]] = {}
    handed: list[dict[str, Any]] = []
    n = 0
    while True:
        while (cfg := rr.next_segment(f"t{n}")) is not None:
            live[f"t{n}"] = cfg
            handed.append(cfg["work"])
            n += 1
        if not live:
            break
        _end(rr, fake, tmp_path, next(iter(live)), live)
    fresh = [w for w in handed if set(w["seeds"]) & {c4, c5}]
    # per group: the answer and Δτ=0 on seeds 4, 5, one whole-budget block each, after the race
    key = spec.groups[1].key
    assert sorted((w["aux_delay"], w["seeds"], w["start"], w["stop"]) for w in fresh
                  if w["group"] == key) == [(0, [c4], 0, 400), (0, [c5], 0, 400),
                                            (1, [c4], 0, 400), (1, [c5], 0, 400)]
    assert all(w["block"] >= 1000 for w in fresh)
    conf = rr.answers[key]["confirm"]
    assert conf["best"] == 1 and conf["reference"] == 0 and conf["seeds"] == [c4, c5]
    # _return: Δτ=1 − Δτ=0 = 20 plus the seed pattern (the same for both): gain exactly 20
    assert conf["gain"] == pytest.approx(20.0)
    assert "confirmation on fresh seeds — 4 segment(s)" in fake.stream.getvalue()
    # the race itself is the one without confirmation
    plain, _, _ = _drive(tmp_path / "plain", 1, no_study)
    assert {k: v for k, v in rr.answers[key].items() if k not in ("confirm", "design")} == \
        {k: v for k, v in plain.answers[key].items() if k != "design"}


def test_confirm_seeds_needs_the_race():
    from adrl.errors import ConfigError

    with pytest.raises(ConfigError, match=r"'confirm_seeds'=3 .* needs pruner: race"):
        parse_spec({**RAW, "confirm_seeds": 3, "pruner": "median"})
    with pytest.raises(ConfigError, match="confirm_seeds"):
        parse_spec({**RAW, "confirm_seeds": -1})
    assert "confirm_seeds" not in parse_spec(RAW).identity()  # old sweeps keep their identity
    assert parse_spec({**RAW, "confirm_seeds": 2}).identity()["confirm_seeds"] == 2


def test_a_batched_learner_trains_its_seed_block_as_one_segment(tmp_path, no_study):
    # AD-DQN steps its block's seeds together (a 3-seed block trains 1.70× a lone seed's env
    # steps per CPU second): one segment per (candidate, block); AD-QL gets one per seed.
    smoke = {**RAW["profiles"]["smoke"], "hparams": {"learning_starts": 100}}  # type: ignore
    spec = parse_spec({**RAW, "algo": "ad-dqn", "delays": [2], "profiles": {"smoke": smoke}})
    resolved = resolve_sweep(spec)
    rr = RaceRounds(resolved, list(spec.groups), tmp_path, FakeMonitor())  # type: ignore[arg-type]
    handed = []
    while (cfg := rr.next_segment(f"t{len(handed)}")) is not None:
        handed.append(cfg["work"])
    assert [(w["aux_delay"], w["seeds"]) for w in handed] == [(0, [0, 1]), (1, [0, 1])]
    tab = parse_spec({**RAW, "delays": [2]})
    resolved = resolve_sweep(tab)
    rr = RaceRounds(resolved, list(tab.groups), tmp_path / "t", FakeMonitor())  # type: ignore
    handed = []
    while (cfg := rr.next_segment(f"t{len(handed)}")) is not None:
        handed.append(cfg["work"])
    assert [(w["aux_delay"], w["seeds"]) for w in handed] == [(0, [0]), (0, [1]), (1, [0]),
                                                              (1, [1])]


# ------------------------------------------------- only missing work: seeds and their chains
def _chain(root: Path, aux: int, seeds: tuple[int, ...], step: int) -> None:
    ckpt = segment_checkpoint(root, aux, seeds, step)
    ckpt.mkdir(parents=True, exist_ok=True)
    (ckpt / "trial.pt").write_bytes(b"")


def test_a_segment_splits_along_the_checkpoint_chains_it_can_continue(tmp_path):
    """Seeds (0, 1, 2) from step 200: an earlier design left (0, 1) a chain at 200 and seed 2
    none, so the work is (0, 1) from their checkpoint and (2) alone (rebuilt from its latest
    earlier checkpoint or 0); with its own chain, the work as it is; from 0, as it is."""
    from adrl.sweep.run.rounds import chain_parts

    root = tmp_path / "race" / "g"
    work = Segment(aux=1, block=0, seeds=(0, 1, 2), start=200, stop=400)
    assert chain_parts(root, work) == [Segment(1, 0, (0, 1, 2), 200, 400)]  # nothing there
    _chain(root, 1, (0, 1), 200)
    _chain(root, 1, (0, 1), 100)  # an older rung of the chain: not this segment's start
    _chain(root, 1, (5,), 200)  # another seed's chain
    _chain(root, 2, (2,), 200)  # another candidate's
    assert chain_parts(root, work) == [Segment(1, 0, (0, 1), 200, 400),
                                       Segment(1, 0, (2,), 200, 400)]
    _chain(root, 1, (0, 1, 2), 200)
    assert chain_parts(root, work) == [work]
    fresh = Segment(aux=1, block=0, seeds=(0, 1, 2), start=0, stop=200)
    assert chain_parts(root, fresh) == [fresh]


def test_a_batched_block_trains_only_its_seeds_missing_rows(tmp_path):
    """AD-DQN (a batched learner): a block segment whose seed 0 already has its rows in the
    segment's steps (trained by an earlier design) trains seeds 1 and 2 only; a block whose
    rows are all in trains nothing."""
    raw = {**RAW, "algo": "ad-dqn", "envs": ["CartPole-v1"], "delays": [3],
           "aux_delays": [0, 1], "hparams": {"learning_starts": 50}}
    spec = parse_spec(raw)
    rr = RaceRounds(resolve_sweep(spec), list(spec.groups), tmp_path,  # type: ignore[arg-type]
                    FakeMonitor())
    group = spec.groups[0]
    steps = rr.steps
    half = steps[len(steps) // 2 - 1]
    curves = {1: {0: dict.fromkeys(steps, 1.0), 1: {s: 1.0 for s in steps if s <= half}}}
    block = Segment(aux=1, block=0, seeds=(0, 1, 2), start=0, stop=steps[-1])
    assert rr._parts(group, [block], curves) == [Segment(1, 0, (1, 2), 0, steps[-1])]
    done = Segment(aux=1, block=0, seeds=(0,), start=0, stop=steps[-1])
    assert rr._parts(group, [done], curves) == []
    first = Segment(aux=1, block=0, seeds=(0, 1), start=0, stop=half)
    assert rr._parts(group, [first], curves) == []  # both have their rows up to the rung
