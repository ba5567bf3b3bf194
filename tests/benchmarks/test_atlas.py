"""benchmarks/atlas.py: the cell list parses, a finished cell is known from its files without
Ray, and docs/atlas.md is exactly what the generator writes from the committed results."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from adrl.sweep.spec.parse import load_spec
from tests.benchmarks import BENCHMARKS

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def atlas():
    # Registered in sys.modules while it loads: its dataclasses look their module up there.
    spec = importlib.util.spec_from_file_location("atlas", BENCHMARKS / "atlas.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["atlas"] = module
    try:
        spec.loader.exec_module(module)
    finally:
        del sys.modules["atlas"]
    return module


def test_the_cell_list_parses_and_each_cell_names_a_spec_that_parses(atlas):
    cells, planned = atlas.load_cells()
    assert cells and len({c.name for c in cells}) == len(cells)
    for c in cells:
        spec = load_spec(str(REPO / c.spec), {"envs": [c.env], "delays": [c.delay],
                                              "noises": [c.noise], "algo": c.algo,
                                              "profile": c.profile})
        assert [g.env for g in spec.groups] == [c.env] and spec.groups[0].delay == c.delay
        args = c.command(1)
        assert args[:3] == ["sweep", "--spec", c.spec]
        assert args[args.index("--out") + 1] == f"atlas/sweeps/{c.name}"
        assert "--no-report" in args and args[args.index("--workers") + 1] == "1"
    # The atlas's minimum (issue 32): every one of these tasks has a cell of its own.
    listed = {(c.env, c.delay, c.noise, c.algo) for c in cells}
    need = ({("Acrobot-v1", d, p, "ad-dqn") for d in (5, 10, 20) for p in (0.0, 0.1)}
            | {("CartPole-v1", d, 0.1, "ad-dqn") for d in (4, 8)}
            | {(e, 5, 0.1, "ad-sac") for e in ("Pendulum-v1", "InvertedPendulum-v4")})
    assert need <= listed, sorted(need - listed)
    assert sum(c.algo == "ad-ql" for c in cells) >= 12 and planned == []


def test_a_malformed_cell_list_is_refused_in_one_line(atlas, tmp_path):
    bad = tmp_path / "cells.yaml"
    bad.write_text("cells:\n  - {name: x, env: toy-tradeoff, delay: 3}\n")
    with pytest.raises(ValueError, match=r"cells\[0\] must have exactly the keys"):
        atlas.load_cells(bad)
    row = "{name: a, env: e, delay: 3, noise: 0, algo: ad-ql, spec: s, profile: quick}"
    bad.write_text(f"cells:\n  - {row}\n  - {row}\n")
    with pytest.raises(ValueError, match="names repeat"):
        atlas.load_cells(bad)


@pytest.mark.smoke  # the report's analysis and the solver on every committed cell
def test_the_page_is_what_the_generator_writes_from_the_committed_results(atlas):
    cells, planned = atlas.load_cells()
    page = (REPO / "docs" / "atlas.md").read_text()
    assert atlas.render_page(cells, planned) == page, (
        "docs/atlas.md is stale: run `make atlas-page`")
    for c in cells:
        assert f"`{c.name}`" in page
    rows = [r for r in (atlas.measured_row(c) for c in cells) if r is not None]
    for env in atlas.plot_envs(rows):
        assert (REPO / "docs" / "img" / atlas.image_name(env)).is_file()
    # The shipped library is the rows that learn, regenerated with the page.
    shipped = (REPO / "adrl" / "data" / "atlas_cells.csv").read_text()
    assert shipped == atlas.library_csv(rows), "adrl/data/atlas_cells.csv is stale"
    for r in rows:
        assert (f"\n{r.cell.name}," in shipped) == r.learns
        assert ("(barely learns)" in next(line for line in page.splitlines()
                                          if line.startswith(f"| `{r.cell.name}` |"))) \
            == (not r.learns)


def test_a_row_learns_from_a_tenth_of_the_way_to_delay_free(atlas):
    cell = atlas.Cell("c", "toy-tradeoff", 3, 0.0, "ad-ql", "atlas/toy.yaml", "quick")
    row = atlas.Row(cell, 100, 0, (0,), "", "", "", None, "", "", 0.0)
    assert atlas.LEARNS == 0.1 and row.learns  # no score scale: not judged
    assert not dataclasses.replace(row, normalized=0.099).learns
    assert dataclasses.replace(row, normalized=0.1).learns
    assert not dataclasses.replace(row, normalized=-0.2).learns


@pytest.mark.smoke  # a subprocess
def test_finished_cells_are_known_from_their_files_without_ray(atlas):
    code = ("import sys; sys.path.insert(0, 'benchmarks'); import atlas; "
            "cells, _ = atlas.load_cells(); "
            "print(json.dumps([atlas.finished(c) for c in cells])); "
            "assert 'ray' not in sys.modules")
    out = subprocess.run([sys.executable, "-c", "import json; " + code], cwd=REPO,
                         capture_output=True, text=True, check=True).stdout
    cells, _ = atlas.load_cells()
    states = json.loads(out)
    assert len(states) == len(cells)
    for c, done in zip(cells, states, strict=True):
        assert done == ((REPO / "atlas" / "sweeps" / c.name / "race.json").is_file()
                        and atlas.answer(c) is not None)


def test_finished_needs_the_groups_answer_and_its_confirmation(atlas, tmp_path):
    cell = atlas.Cell("c", "toy-tradeoff", 3, 0.0, "ad-ql", "atlas/toy.yaml", "quick")
    d = cell.directory(tmp_path)
    d.mkdir()
    assert not atlas.finished(cell, tmp_path)
    (d / "results.parquet").write_bytes(b"")
    (d / "sweep.json").write_text(json.dumps({"identity": {"confirm_seeds": 3,
                                                          "trial_values": 2}}))
    (d / "race.json").write_text(json.dumps({"toy-tradeoff_d5_p0_ad-ql": {"best": 3}}))
    assert not atlas.finished(cell, tmp_path)  # another group's answer
    (d / "race.json").write_text(json.dumps({cell.group: {"best": 2}}))
    assert not atlas.finished(cell, tmp_path)  # the confirmation on fresh seeds is missing
    (d / "race.json").write_text(json.dumps({cell.group: {"best": 2, "confirm": {}}}))
    assert atlas.finished(cell, tmp_path) and atlas.outdated(cell, tmp_path) is None
    # made under older trial values (no version in its identity): not finished, re-run
    (d / "sweep.json").write_text(json.dumps({"identity": {"confirm_seeds": 3}}))
    assert not atlas.finished(cell, tmp_path) and atlas.outdated(cell, tmp_path) == 1
    (d / "sweep.json").write_text(json.dumps({"identity": {}}))
    (d / "race.json").write_text(json.dumps({cell.group: {"best": None}}))
    assert not atlas.finished(cell, tmp_path)


def test_cpu_seconds_sums_each_segments_clock(atlas):
    table = pd.DataFrame({
        "aux_delay": pd.array([0, 0, 0, 0, 1, 0], dtype="Int64"),
        "seed": [0, 0, 0, 0, 0, 7],
        "step": [10, 20, 30, 40, 10, 40],
        "wall_s": [1.0, 2.0, 0.5, 1.5, 4.0, 3.0],
        "trial_state": ["COMPLETE"] * 5 + ["CONFIRM"],
    })
    # Δτ=0 seed 0: segments 0..20 (2.0 s) and 20..40 (1.5 s); Δτ=1: 4.0; the confirm seed: 3.0
    assert atlas.cpu_seconds(table) == pytest.approx(2.0 + 1.5 + 4.0 + 3.0)


def test_verdicts_name_every_other_candidate(atlas):
    a = {"evidence": {"0": {"verdict": "worse"}, "3": {"verdict": "best"},
                      "10": {"verdict": "not separable", "seeds_needed": 36},
                      "2": {"verdict": "equivalent"}}}
    assert atlas.verdicts(a) == "0: worse; 2: equivalent; 10: not separable (≈36 seeds)"


def test_the_exact_answer_of_the_tradeoff_toy(atlas):
    best, returns = atlas.exact_answer("toy-tradeoff", 5, 0.0, range(5))
    assert best == [3, 4]  # docs/tabular.md: operator fixed points, 100-step returns
    assert returns[0] == pytest.approx(67.25, abs=0.01) and returns[3] == pytest.approx(80.0)
    assert atlas.exact_answer("Acrobot-v1", 5, 0.0, range(5)) is None


def test_a_copied_cell_is_still_finished(atlas, tmp_path):
    cells, _ = atlas.load_cells()
    done = [c for c in cells if atlas.finished(c)]
    if not done:
        pytest.skip("no finished cell committed yet")
    c = done[0]
    for name in ("results.parquet", "race.json", "sweep.json"):
        (tmp_path / c.name).mkdir(exist_ok=True)
        shutil.copy(c.directory() / name, tmp_path / c.name / name)
    assert atlas.finished(c, tmp_path)


def test_a_finished_cell_whose_spec_changed_its_decisions_is_run_again(atlas, tmp_path):
    # `make atlas` skips a finished cell only while its spec would record the same identity;
    # a changed decision layer (here the references the report normalizes by) runs the sweep
    # again, which replays the stored trials and trains nothing they already hold.
    cells, _ = atlas.load_cells()
    done = [c for c in cells if atlas.finished(c) and c.spec == "atlas/toy.yaml"]
    if not done:
        pytest.skip("no finished toy cell committed yet")
    c = done[0]
    (tmp_path / c.name).mkdir()
    for name in ("results.parquet", "race.json", "sweep.json"):
        shutil.copy(c.directory() / name, tmp_path / c.name / name)
    assert atlas.redesigned(c, tmp_path) == []
    spec = tmp_path / "toy.yaml"
    spec.write_text((REPO / c.spec).read_text() + "\nreferences: {random: 0.0, delay_free: 1.0}\n")
    moved = atlas.Cell(c.name, c.env, c.delay, c.noise, c.algo, str(spec), c.profile)
    assert atlas.finished(moved, tmp_path) and atlas.redesigned(moved, tmp_path) == ["references"]
    assert atlas.redesigned(atlas.Cell("none", *list(vars(c).values())[1:]), tmp_path) == []
