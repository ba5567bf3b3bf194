"""Regenerate README.md's figure, docs/img/toy-curves.png, from a real toy sweep.

The figure is the report's own learning-curve plot of the default sweep (`sweeps/toy.yaml`,
profile `quick`: AD-QL on toy-tradeoff, Δ=5, Δτ ∈ 0..4), copied as the report drew it:

    python benchmarks/readme_figure.py [SWEEP_DIR]      # also: make readme-figure

Without SWEEP_DIR it runs (or resumes) `adrl sweep --spec toy --profile quick` into
runs/sweeps/readme-toy (minutes on 2 cores), which also builds the report; with SWEEP_DIR it
rebuilds that sweep's report (`adrl report`) and takes its curves.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FIGURE = REPO / "docs" / "img" / "toy-curves.png"
DEFAULT_SWEEP = REPO / "runs" / "sweeps" / "readme-toy"


def adrl(*args: str) -> None:
    exe = Path(sys.executable).with_name("adrl")
    subprocess.run([str(exe), *args], check=True, cwd=REPO)


def main(argv: list[str]) -> int:
    if argv:
        sweep = Path(argv[0]).resolve()
        adrl("report", str(sweep))
    else:
        sweep = DEFAULT_SWEEP
        adrl("sweep", "--spec", "toy", "--profile", "quick", "--out", str(sweep))
    curves = sorted((sweep / "report" / "plots").glob("curves_*.png"))
    if len(curves) != 1:
        print(f"expected one curves_*.png under {sweep}/report/plots, found {len(curves)}",
              file=sys.stderr)
        return 1
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(curves[0], FIGURE)
    print(f"wrote {FIGURE.relative_to(REPO)} from {curves[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
