"""benchmarks/parity_vdpo.py reads two sides' outputs into the parity table of
docs/evidence/sac-parity.md: the gap on the same start states and its 95 % interval, seeds read
from several blocks' folders."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from scipy.stats import t as student_t

from tests.benchmarks import load


@pytest.fixture(scope="module")
def parity():
    return load("parity_vdpo")


def _adrl_seed(block: Path, seed: int, returns: dict[int, float]) -> None:
    folder = block / f"seed{seed}"
    folder.mkdir(parents=True)
    rows = ["step,return_mean,wall_s"] + [f"{k},{v},{k / 10}" for k, v in returns.items()]
    (folder / "evals.csv").write_text("\n".join(rows) + "\n")
    (folder / "config.json").write_text(json.dumps({"config": {"hparams": {"learning_starts":
                                                                            1000}}}))


def _ref_seed(path: Path, own: dict[int, float], alt: dict[int, float]) -> None:
    head = "step,authors_mean,adrl_protocol_mean,cpu_s,wall_s,cpu_at_learn_start"
    rows = [head] + [f"{k},{own[k]},{alt[k]},{k / 100},{k / 50},0.5" for k in own]
    path.write_text("\n".join(rows) + "\n")


def test_the_gap_pairs_seeds_and_reads_several_blocks(parity, tmp_path, capsys) -> None:
    # adrl: seeds 0, 1 in one block, seed 2 in another; the authors' seed 2 in a second folder.
    adrl = {0: {5000: -150.0, 10000: -140.0}, 1: {5000: -170.0, 10000: -150.0},
            2: {5000: -130.0, 10000: -160.0}}
    alt = {0: {5000: -210.0, 10000: -150.0}, 1: {5000: -180.0, 10000: -145.0},
           2: {5000: -200.0, 10000: -155.0}}
    own = {s: {k: v + 50.0 for k, v in alt[s].items()} for s in alt}
    _adrl_seed(tmp_path / "a", 0, adrl[0])
    _adrl_seed(tmp_path / "a", 1, adrl[1])
    _adrl_seed(tmp_path / "b", 2, adrl[2])
    (tmp_path / "r1").mkdir()
    (tmp_path / "r2").mkdir()
    _ref_seed(tmp_path / "r1" / "ref_seed0.csv", own[0], alt[0])
    _ref_seed(tmp_path / "r1" / "ref_seed1.csv", own[1], alt[1])
    _ref_seed(tmp_path / "r2" / "ref_seed2.csv", own[2], alt[2])

    parity.main(["--adrl", str(tmp_path / "a"), "--adrl", str(tmp_path / "b"),
                 "--ref", str(tmp_path / "r1" / "ref_seed{seed}.csv"),
                 "--ref", str(tmp_path / "r2" / "ref_seed{seed}.csv"),
                 "--seeds", "0,1,2", "--steps", "5000,10000"])
    out = capsys.readouterr().out
    rows = {line.split("|")[1].strip(): line for line in out.splitlines()
            if line.startswith("| 5000") or line.startswith("| 10000")}

    # 5k: differences 60, 10, 70 → mean +46.7, sd 32.1; 95 % half-width t(.975, 2)·sd/√3.
    diffs = [60.0, 10.0, 70.0]
    mean = sum(diffs) / 3
    sd = (sum((d - mean) ** 2 for d in diffs) / 2) ** 0.5
    half = float(student_t.isf(0.025, 2)) * sd / 3 ** 0.5
    assert f"+{mean:.1f} [{mean - half:+.1f}, {mean + half:+.1f}]" in rows["5000"]
    # The authors' own evaluation is the third column, the like-for-like one the fourth.
    assert "-146.7" in rows["5000"].split("|")[3] and "-196.7" in rows["5000"].split("|")[4]
    # 10k: differences 10, −5, −5 → mean 0.0.
    assert "+0.0 [" in rows["10000"]
    assert "seeds 0, 1" in out and "seeds 2" in out


def test_a_seed_missing_from_every_folder_is_named(parity, tmp_path) -> None:
    _adrl_seed(tmp_path / "a", 0, {5000: -150.0})
    with pytest.raises(SystemExit, match="adrl seed 1"):
        parity.main(["--adrl", str(tmp_path / "a"), "--ref", str(tmp_path / "r{seed}.csv"),
                     "--seeds", "0,1"])
