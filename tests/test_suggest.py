"""``adrl suggest`` and :mod:`adrl.suggest`: the rule on hand-built libraries (every expected
value worked out by hand in the comments), leave-one-cell-out, the published rows, reading
sweep directories, and the CLI's answers and one-line refusals."""

from __future__ import annotations

import json
import math

import pandas as pd
import pytest

from adrl.cli import main
from adrl.errors import ConfigError
from adrl.results import COLUMNS, race_path, write_table
from adrl.suggest import (
    Cell,
    Task,
    atlas_cells,
    atlas_csv,
    baselines,
    hit_rate_lines,
    leave_one_out,
    load_library,
    published_cells,
    scaled,
    suggest,
    sweep_cells,
)


def cell(env: str, delay: int, noise: float, best: int, plausible: tuple[int, ...],
         algo: str = "ad-dqn", budget: int | None = 100_000, kwargs: str = "{}",
         grid: tuple[int, ...] = ()) -> Cell:
    return Cell(env, delay, noise, algo, budget, best, plausible, "measured", "hand",
                kwargs, grid)


# A: env E at Δ = 10 and 40 (p = 0.1) and Δ = 10 (p = 0), env F at Δ = 10 (p = 0.1).
C1 = cell("E", 10, 0.1, 3, (3, 4))
C2 = cell("E", 40, 0.1, 2, (1, 2))
C3 = cell("E", 10, 0.0, 0, (0,))
C4 = cell("F", 10, 0.1, 5, (5,))
A = (C1, C2, C3, C4)


@pytest.mark.parametrize(("aux", "frm", "to", "want"), [
    (4, 50, 10, 1),  # 0.8 → 1
    (2, 50, 10, 0),  # 0.4 → 0
    (5, 50, 10, 1),  # 1.0
    (1, 2, 3, 2),  # 1.5 rounds half up → 2
    (3, 4, 2, 1),  # 1.5 → 2, but at most Δ − 1 = 1
    (3, 5, 5, 3),  # the same Δ: itself
    (1, 40, 20, 1),  # 0.5 → 1
])
def test_scaled_maps_by_the_ratio_of_delays_half_up_below_delta(aux, frm, to, want) -> None:
    assert scaled(aux, frm, to) == want


def test_the_cell_of_the_task_itself_answers() -> None:
    s = suggest(Task("E", 10, 0.1, "ad-dqn"), A)
    assert s is not None
    assert (s.aux_delay, s.candidates, s.cells, s.pool) == (3, (0, 3, 4), (C1,),
                                                           "same env and algorithm")


def test_two_cells_equally_near_in_delta_both_count() -> None:
    # Δ = 20 sits at ratio 2 from Δ = 10 and from Δ = 40. Mapped Δτ_best: C1 3·2 = 6,
    # C2 2/2 = 1 → lower median of [1, 6] = 1. Plausible: C1 {3, 4} → {6, 8}; C2 {1, 2} →
    # {0.5 → 1, 1}. With 0: {0, 1, 6, 8}.
    s = suggest(Task("E", 20, 0.1, "ad-dqn"), A)
    assert s is not None
    assert (s.aux_delay, s.candidates, set(s.cells)) == (1, (0, 1, 6, 8), {C1, C2})


def test_noise_is_matched_before_delay() -> None:
    # p = 0.05: C1, C2, C3 are all 0.05 away in p; in Δ, C1 and C3 (Δ = 10) are nearer than
    # C2 (ratio 4). Mapped bests [3, 0] → lower median 0; candidates {0} ∪ {3, 4} ∪ {0}.
    s = suggest(Task("E", 10, 0.05, "ad-dqn"), A)
    assert s is not None
    assert (s.aux_delay, s.candidates, set(s.cells)) == (0, (0, 3, 4), {C1, C3})
    # p = 0: C3 alone.
    s = suggest(Task("E", 10, 0.0, "ad-dqn"), A)
    assert s is not None and (s.aux_delay, s.candidates, s.cells) == (0, (0,), (C3,))


def test_pools_same_env_first_then_other_envs_of_the_same_algorithm() -> None:
    s = suggest(Task("E", 10, 0.1, "ad-ql"), A)  # E's cells, though of ad-dqn
    assert s is not None and s.pool == "same env, another algorithm" and s.cells == (C1,)
    # G has no cell: E and F's ad-dqn cells at Δ = 10, p = 0.1 (C1, C4) tie; bests [3, 5]
    # → 3; candidates {0} ∪ {3, 4} ∪ {5}.
    s = suggest(Task("G", 10, 0.1, "ad-dqn"), A)
    assert s is not None and s.pool == "other envs, same algorithm"
    assert (s.aux_delay, s.candidates, set(s.cells)) == (3, (0, 3, 4, 5), {C1, C4})
    # Another env and another algorithm: nothing usable.
    assert suggest(Task("G", 10, 0.1, "ad-sac"), A) is None
    assert suggest(Task("E", 10, 0.1, "ad-dqn"), ()) is None


def test_env_arguments_make_another_env() -> None:
    q3 = cell("toy-tradeoff", 5, 0.0, 4, (3, 4), algo="ad-ql", kwargs='{"q": 0.3}')
    q5 = cell("toy-tradeoff", 5, 0.0, 1, (1,), algo="ad-ql")
    s = suggest(Task("toy-tradeoff", 5, 0.0, "ad-ql", {"q": 0.3}), (q3, q5))
    assert s is not None and s.cells == (q3,) and s.candidates == (0, 3, 4)
    s = suggest(Task("toy-tradeoff", 5, 0.0, "ad-ql"), (q3, q5))
    assert s is not None and s.cells == (q5,)


def test_the_answer_names_its_cells_and_its_measured_hit_rate() -> None:
    s = suggest(Task("E", 20, 0.1, "ad-dqn"), A)
    assert s is not None
    text = "\n".join(s.lines())
    assert "suggested Δτ = 1; candidate set {0, 1, 6, 8}" in text
    assert "E Δ=10 p=0.1 ad-dqn, 100000 steps: Δτ_best = 3 (→ 6 at Δ=20)" in text
    assert "measured (hand)" in text and "published" not in text
    block = hit_rate_lines()
    assert s.lines()[-len(block):] == block == hit_rate_lines(load_library())
    assert block[0].startswith("hit rate, leave-one-cell-out on the shipped library")


def test_baselines_by_hand() -> None:
    # Δ = 20: middle of 0..min(5, 19) = 0..5 → 2; nearest cells C1, C2 unmapped [3, 2] → 2.
    assert baselines(Task("E", 20, 0.1, "ad-dqn"), A) == {
        "always 0": {0}, "middle of range": {2}, "nearest cell": {2}}
    # Δ = 3: middle of 0..2 → 1; the nearest cell's 3 is at most Δ − 1 = 2.
    assert baselines(Task("E", 3, 0.1, "ad-dqn"), [C1])["middle of range"] == {1}
    assert baselines(Task("E", 3, 0.1, "ad-dqn"), [C1])["nearest cell"] == {2}


def test_leave_one_cell_out_on_a_hand_built_library() -> None:
    a = cell("E", 10, 0.1, 3, (3, 4), grid=(0, 1, 2, 3, 4, 5))
    b = cell("E", 20, 0.1, 6, (6,), grid=(0, 3, 6, 9))
    c = cell("E", 10, 0.0, 0, (0, 1), grid=(0, 1))  # its whole grid plausible: not narrowed
    d = cell("E", 10, 0.1, 4, (4,), budget=200_000, grid=(0, 2, 4))  # task a, another budget
    # held a (d leaves with it): from b alone, 6·10/20 = 3 → set {0, 3}, Δτ 3; truth {3, 4}:
    #   set hit, Δτ hit, 0 miss, middle 2 miss, nearest cell 6 miss.
    # held d: the same prediction; truth {4}: all miss.
    # held b: a and d tie (p = 0.1, Δ = 10): mapped [6, 8] → 6; set {0, 6, 8}; truth {6}:
    #   set hit, Δτ hit, 0 miss, middle 2 miss, nearest cell lower median [3, 4] = 3 miss.
    # held c: p = 0.1 for all; Δ = 10: a, d → mapped [3, 4] → 3; set {0, 3, 4}; truth {0, 1}:
    #   set hit, Δτ miss, 0 hit, middle 2 miss, nearest cell 3 miss.
    scores = {s.name: s for s in leave_one_out([a, b, c, d])}
    # Lowest Δτ, same size: held a, d {0, 1}, held b {0, 1, 2}, held c {0, 1, 2}: only c hit.
    got = {k: (s.hits, s.n) for k, s in scores.items()}
    assert got == {"rule: candidate set": (3, 4), "lowest Δτ, same size": (1, 4),
                   "rule: suggested Δτ": (2, 4), "always 0": (1, 4), "middle of range": (0, 4),
                   "nearest cell": (0, 4)}
    assert scores["lowest Δτ, same size"].mean_size == scores["rule: candidate set"].mean_size
    assert scores["rule: candidate set"].mean_size == pytest.approx((2 + 2 + 3 + 3) / 4)
    assert scores["rule: candidate set"].rate == pytest.approx(0.75)
    assert all(s.mean_size == 1 for k, s in scores.items()
               if k not in ("rule: candidate set", "lowest Δτ, same size"))
    # On the narrowed cells a, b, d (c kept its whole grid, so any set hits it): set a, b;
    # Δτ a, b; always 0 none (its one hit was c).
    assert {k: (s.narrowed_hits, s.narrowed) for k, s in scores.items()} == {
        "rule: candidate set": (2, 3), "lowest Δτ, same size": (0, 3),
        "rule: suggested Δτ": (2, 3), "always 0": (0, 3), "middle of range": (0, 3),
        "nearest cell": (0, 3)}
    assert math.isnan(leave_one_out([a])[0].rate)  # nothing left to learn from: not counted
    # What every suggestion prints: the same counts, in one line.
    assert hit_rate_lines([a, b, c, d], "the hand library") == [
        "hit rate, leave-one-cell-out on the hand library (4 cells, 4 predicted; 3 narrowed: "
        "their plausible set is narrower than the grid):",
        "  rule: candidate set   3/4  narrowed 2/3  (mean size 2.5)",
        "  lowest Δτ, same size  1/4  narrowed 0/3  (mean size 2.5)",
        "  rule: suggested Δτ    2/4  narrowed 2/3  (mean size 1.0)",
        "  always 0              1/4  narrowed 0/3  (mean size 1.0)",
        "  middle of range       0/4  narrowed 0/3  (mean size 1.0)",
        "  nearest cell          0/4  narrowed 0/3  (mean size 1.0)"]
    # Every held-out cell narrowed: nothing to count apart.
    wide = cell("E", 10, 0.0, 0, (0, 1), grid=(0, 1, 2))
    assert not any("narrow" in line for line in hit_rate_lines([a, b, wide, d]))
    assert hit_rate_lines([a])[0].startswith("hit rate: not measured")


def test_the_atlas_cells_round_trip_through_the_shipped_file() -> None:
    a = cell("toy-tradeoff", 5, 0.0, 3, (3, 4), algo="ad-ql", grid=(0, 1, 2, 3, 4))
    b = cell("toy-tradeoff", 5, 0.1, 4, (4,), algo="ad-ql", kwargs='{"q": 0.3}', grid=(3, 4))
    text = atlas_csv([("c-a", a), ("c-b", b)])
    assert text.startswith("# Measured by adrl")
    back = atlas_cells(text)
    assert [(c.env, c.delay, c.noise, c.algo, c.budget, c.best, c.plausible, c.env_kwargs,
             c.grid) for c in back] == [(c.env, c.delay, c.noise, c.algo, c.budget, c.best,
                                         c.plausible, c.env_kwargs, c.grid) for c in (a, b)]
    assert [c.origin for c in back] == ["adrl atlas, cell c-a", "adrl atlas, cell c-b"]
    assert all(c.source == "measured" for c in back)
    shipped = atlas_cells()
    assert set(shipped) <= set(load_library()) and not set(shipped) & set(
        load_library(atlas=False))


def test_the_published_rows_are_the_papers_table() -> None:
    cells = {c.env: c for c in published_cells()}
    # The paper's table::stochastic_delay, Δτ_best per env (AD-SAC, Δ = 50, p = 0.1, 1M).
    assert {e: c.best for e, c in cells.items()} == {
        "Ant-v4": 4, "HalfCheetah-v4": 2, "Hopper-v4": 5, "Humanoid-v4": 0,
        "HumanoidStandup-v4": 1, "Pusher-v4": 3, "Reacher-v4": 1, "Swimmer-v4": 0,
        "Walker2d-v4": 0}
    assert all((c.delay, c.noise, c.algo, c.budget, c.source, c.plausible)
               == (50, 0.1, "ad-sac", 1_000_000, "published", (c.best,))
               for c in cells.values())
    # One Δτ_best named from a grid the paper does not list: a hit on it is informative.
    assert all(c.narrowed and c.grid == () for c in cells.values())
    text = "# a comment\nenv,delay,noise,algo,total_steps,aux_delay_best\nX,5,0,ad-ql,10,2\n"
    assert [(c.env, c.best) for c in published_cells(text)] == [("X", 2)]


def _sweep_dir(path, answers, rows=()):
    path.mkdir(parents=True)
    race_path(path).write_text(json.dumps(answers))
    if rows:
        base = {c: None for c in COLUMNS}
        df = pd.DataFrame([{**base, "sweep": "s", "aux_delay": 0, "seed": 0, "trial_id": "t",
                            "step": r["total_steps"], "return_mean": 1.0, "return_std": 0.0,
                            "return_count": 1, "trial_state": "COMPLETE", "wall_s": 1.0,
                            "hparams": "{}", "adrl_version": "x", "git_commit": "", **r}
                           for r in rows])
        write_table(df, path / "results.parquet")
    return path


def _answer(env, delay, noise, algo, best, plausible, grid=()):
    return {"env": env, "delay": delay, "noise": noise, "algo": algo, "best": best,
            "plausible": plausible, "evidence": {str(x): {} for x in grid}}


def test_a_sweep_directory_gives_its_finished_groups_as_measured_cells(tmp_path) -> None:
    d = _sweep_dir(tmp_path / "s", {
        "Acrobot-v1_d10_p0.1_ad-dqn": _answer("Acrobot-v1", 10, 0.1, "ad-dqn", 3, [2, 3],
                                              grid=[0, 2, 3, 5]),
        "Acrobot-v1_d10_p0.1_dqn": _answer("Acrobot-v1", 10, 0.1, "dqn", None, [None])},
        rows=[{"env": "Acrobot-v1", "delay": 10, "noise": 0.1, "algo": "ad-dqn",
               "total_steps": 300_000, "env_kwargs": '{"x": 1}'}])
    (c,) = sweep_cells(d)
    assert (c.env, c.delay, c.noise, c.algo, c.budget, c.best, c.plausible, c.source,
            c.env_kwargs, c.grid) == ("Acrobot-v1", 10, 0.1, "ad-dqn", 300_000, 3, (2, 3),
                                      "measured", '{"x": 1}', (0, 2, 3, 5))
    assert c.narrowed
    bare = _sweep_dir(tmp_path / "bare", {"k": _answer("E", 4, 0.0, "ad-ql", 1, [1])})
    assert [x.budget for x in sweep_cells(bare)] == [None]
    assert len(load_library([d, bare])) == len(published_cells()) + len(atlas_cells()) + 2
    assert len(load_library([d, bare], atlas=False)) == len(published_cells()) + 2


@pytest.mark.parametrize("case", ["missing", "no race", "not json", "malformed"])
def test_an_unusable_library_directory_is_refused_with_its_cure(tmp_path, case) -> None:
    d = tmp_path / "s"
    if case != "missing":
        d.mkdir()
    if case == "not json":
        race_path(d).write_text("{cut")
    if case == "malformed":
        race_path(d).write_text(json.dumps({"k": {"best": 2}}))
    with pytest.raises(ConfigError) as err:
        sweep_cells(d)
    msg = str(err.value)
    assert msg.startswith(f"--library {d}") and "\n" not in msg
    assert any(cure in msg for cure in ("give finished sweep", "finish the sweep",
                                        "adrl sweep --check"))


# ----------------------------------------------------------------------------- the CLI
def test_cli_answers_ant_from_the_published_row(capsys) -> None:
    assert main(["suggest", "--env", "Ant-v4", "--delay", "50", "--noise", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "Ant-v4 Δ=50 p=0.1 ad-sac: suggested Δτ = 4; candidate set {0, 4}" in out
    assert "learned from 1 cell" in out and "published (Wu et al. ICML 2024" in out
    assert "not measured by adrl" in out and "hit rate, leave-one-cell-out" in out


def test_cli_learns_from_a_library_and_says_measured(tmp_path, capsys, monkeypatch) -> None:
    import adrl.suggest

    # The user's library alone: the shipped atlas holds an Acrobot cell of its own.
    monkeypatch.setattr(adrl.suggest, "atlas_cells", lambda text=None: ())
    d = _sweep_dir(tmp_path / "s", {
        "k": _answer("Acrobot-v1", 10, 0.1, "ad-dqn", 3, [2, 3])})
    assert main(["suggest", "--env", "Acrobot-v1", "--delay", "20", "--noise", "0.1",
                 "--algo", "ad-dqn", "--library", str(d)]) == 0
    out = capsys.readouterr().out
    # 3·20/10 = 6; plausible {2, 3} → {4, 6}; with 0: {0, 4, 6}.
    assert "suggested Δτ = 6; candidate set {0, 4, 6}" in out
    assert f"measured ({d})" in out and "from measured cells" in out


def test_cli_says_no_usable_library_in_one_line(capsys, monkeypatch) -> None:
    # Without the atlas's cells no AD-DQN cell is left (the published rows are AD-SAC).
    import adrl.suggest

    monkeypatch.setattr(adrl.suggest, "atlas_cells", lambda text=None: ())
    code = main(["suggest", "--env", "CartPole-v1", "--delay", "4", "--algo", "ad-dqn"])
    captured = capsys.readouterr()
    assert code == 2 and captured.out == ""
    (line,) = captured.err.strip().splitlines()
    assert line.startswith("adrl suggest: no usable library for CartPole-v1 Δ=4 ad-dqn")
    assert "--library DIR" in line


@pytest.mark.parametrize(("argv", "cure"), [
    (["--delay", "0"], "--delay >= 1"),
    (["--delay", "x"], "an integer >= 1"),
    (["--delay", "5", "--noise", "2"], "in [0, 1]"),
    (["--delay", "5", "--algo", "sac"], "give an AD algorithm"),
    (["--delay", "5", "--algo", "nope"], "give an AD algorithm"),
    (["--delay", "5", "--env-kwargs", "q"], "NAME=VALUE"),
    (["--delay", "5", "--library", "/no/such/dir"], "give finished sweep directories"),
])
def test_cli_refusals_are_one_line_naming_the_cure(argv, cure, capsys) -> None:
    assert main(["suggest", "--env", "toy-tradeoff", "--algo", "ad-ql", *argv]) == 2
    captured = capsys.readouterr()
    (line,) = captured.err.strip().splitlines()
    assert line.startswith("adrl: error: ") and cure in line and captured.out == ""


def test_the_docs_example_is_what_the_cli_prints(capsys) -> None:
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "suggest.md").read_text()
    shown = page.split("```text\n", 1)[1].split("```", 1)[0]
    assert main(["suggest", "--env", "Ant-v4", "--delay", "50", "--noise", "0.1"]) == 0
    assert capsys.readouterr().out == shown


# ----------------------------------------------------------------- aux_delays: suggest (sweep)
RAW_SUGGEST = {"name": "s", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [5],
               "aux_delays": "suggest", "profile": "smoke"}


def test_a_spec_races_the_suggested_set_and_names_its_cells() -> None:
    """``aux_delays: suggest``: each group gets the suggester's candidates and the cells they
    came from (in the identity: the decision layer, not the trial layer)."""
    from adrl.sweep.spec import parse_spec
    from adrl.sweep.spec.design import trial_layer

    asked = []

    def fake(env, delay, noise, algo, kwargs, library):  # type: ignore[no-untyped-def]
        asked.append((env, delay, noise, algo, dict(kwargs), tuple(library)))
        return (0, 2, 3), ("cell A", "cell B")

    spec = parse_spec({**RAW_SUGGEST, "library": ["runs/x"]}, suggester=fake)
    (g,) = spec.groups
    assert g.aux_delays == (0, 2, 3) and g.suggested_from == ("cell A", "cell B")
    assert asked == [("toy-tradeoff", 5, 0.0, "ad-ql", {}, ("runs/x",))]
    ident = spec.identity()
    assert ident["groups"][0]["suggested_from"] == ["cell A", "cell B"]
    assert "suggested_from" not in trial_layer(ident)["groups"][0]
    plain = parse_spec({**RAW_SUGGEST, "aux_delays": [0, 2, 3]})
    assert "suggested_from" not in plain.identity()["groups"][0]
    assert trial_layer(plain.identity()) == trial_layer(ident)
    with pytest.raises(ConfigError, match="aux_delays': suggest needs adrl's library"):
        parse_spec(RAW_SUGGEST)
    with pytest.raises(ConfigError, match="'library' is read by aux_delays: suggest only"):
        parse_spec({**RAW_SUGGEST, "aux_delays": [0, 1], "library": ["runs/x"]})


def test_the_cli_suggester_is_adrl_suggests_rule_with_zero(monkeypatch) -> None:
    import adrl.suggest
    from adrl.cli import sweep_suggester

    task = Task("Ant-v4", 50, 0.1, "ad-sac")
    want = suggest(task, load_library())
    assert want is not None
    cands, cells = sweep_suggester("Ant-v4", 50, 0.1, "ad-sac", {}, ())
    assert cands == tuple(sorted({0, *want.candidates})) and 0 in cands
    assert cells == tuple(c.label for c in want.cells) and cells
    monkeypatch.setattr(adrl.suggest, "atlas_cells", lambda text=None: ())  # no AD-DQN cell
    with pytest.raises(ConfigError, match=r"^aux_delays: suggest: no usable library for "
                                          r"CartPole-v1 Δ=4 ad-dqn"):
        sweep_suggester("CartPole-v1", 4, 0.0, "ad-dqn", {}, ())


def test_the_answer_says_it_raced_a_suggested_set() -> None:
    from adrl.results import answer_text

    rec = {"best": 3, "evidence": {"3": {"verdict": "best"}, "0": {"verdict": "worse",
                                                                   "seeds": 3}},
           "suggested_from": ["toy-tradeoff Δ=5 ad-ql, 100000 steps"]}
    assert answer_text("g", rec) == (
        "g: Use Δτ = 3. Δτ = 0 is worse. Raced a suggested Δτ set (adrl suggest, from 1 cell: "
        "toy-tradeoff Δ=5 ad-ql, 100000 steps).")


def test_sweep_aux_delays_suggest_plans_the_suggested_set(capsys, tmp_path) -> None:
    """``adrl sweep --aux-delays suggest`` (plan only): the suggested set per group, and the
    cells it came from, before any compute."""
    assert main(["sweep", "--env", "Ant-v4", "--delay", "50", "--noise", "0.1",
                 "--aux-delays", "suggest", "--plan-only", "--no-probe",
                 "--out", str(tmp_path / "s")]) == 0
    out = capsys.readouterr().out
    cands, cells = __import__("adrl.cli").cli.sweep_suggester("Ant-v4", 50, 0.1, "ad-sac",
                                                               {}, ())
    assert f"racing the suggested Δτ set {list(cands)} (adrl suggest, from 1 cell(s): " \
        f"{cells[0]})" in out
    assert f"Δτ∈{list(cands)}" in out
