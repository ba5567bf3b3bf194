"""adrl.tb: scalars written with tensorboardX read back, tag by tag and step by step."""

from __future__ import annotations

import pytest

from adrl.tb import ScalarWriter, read_scalars


def test_scalars_round_trip_per_run_directory(tmp_path):
    a, b = ScalarWriter(tmp_path / "g" / "dt0-s0"), ScalarWriter(tmp_path / "g" / "dt1-s0")
    a.write(100, 1.5, 0.25, {"loss": 0.5, "alpha": 0.2})
    a.write(200, 2.5, 0.5, {"loss": 0.25})  # a diagnostic may be missing at a step
    b.write(100, -3.0, 0.0, {})
    a.close()
    b.close()
    run = read_scalars(tmp_path / "g" / "dt0-s0")
    assert run["eval/return_mean"] == [(100, 1.5), (200, 2.5)]
    assert run["train/loss"] == [(100, 0.5), (200, 0.25)]
    assert run["train/alpha"] == [(100, pytest.approx(0.2))]
    assert read_scalars(tmp_path / "g" / "dt1-s0") == {
        "eval/return_mean": [(100, -3.0)], "eval/return_std": [(100, 0.0)]}
    both = read_scalars(tmp_path / "g")  # a parent directory reads every run below it
    assert len(both["eval/return_mean"]) == 3
    assert read_scalars(tmp_path / "empty") == {}
