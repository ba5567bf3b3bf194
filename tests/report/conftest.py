"""Fixtures for the report tests; the synthetic tables live in report_synth.py."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest

from adrl.results import write_table


@pytest.fixture
def make_sweep(tmp_path: Path) -> Callable[..., Path]:
    """Write a table into a fresh sweep directory; returns the directory."""

    def make(df: pd.DataFrame, name: str = "sweep") -> Path:
        d = tmp_path / name
        write_table(df, d / "results.parquet")
        return d

    return make
