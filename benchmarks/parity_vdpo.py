"""Print the VDPO parity table (docs/evidence/sac-parity.md) from two runs.

Not a benchmark (``benchmarks/run.py`` does not pick it up): it only reads outputs.

- adrl: the ``--out`` folder of ``adrl train --algo vdpo --seeds 0,1,2 ...``
  (``seed<s>/evals.csv``: ``step``, ``return_mean``; ``wall_s`` since the trial's start).
- the authors' code: one CSV per seed written by a small wrapper around their ``VDPO.py``,
  run outside the project in its own venv (docs/evidence/sac-parity.md says what the wrapper
  does). Columns:
  ``step``, ``authors_mean`` (their evaluation: every episode reset to the seed's one start
  state), ``adrl_protocol_mean`` (the same policy scored on adrl's evaluation start states),
  ``cpu_s`` / ``wall_s`` since the trainer's start, ``cpu_at_learn_start``.

``--adrl`` and ``--ref`` may be repeated: runs of several blocks of seeds are read together
(each seed from the first folder / pattern that has it).

The gap column's interval is the two-sided 95 % Student-t interval of the mean per-seed
difference adrl − authors on adrl's start states (:func:`adrl.compare.paired_bounds` at
0.025 a side): a seed's two sides share its 10 start states, nothing else (the two codes draw
different random numbers), so the pairing removes the start states' share of the spread.

Usage::

    python benchmarks/parity_vdpo.py --adrl OUT --ref 'DIR/ref_seed{seed}.csv' \
        --seeds 0,1,2 --steps 5000,10000
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from pathlib import Path


def _rows(path: Path) -> dict[int, dict[str, str]]:
    with path.open(newline="") as f:
        return {int(r["step"]): r for r in csv.DictReader(f)}


def _fmt(values: list[float]) -> str:
    mean = statistics.fmean(values)
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{mean:.1f} ± {sd:.1f} ({' / '.join(f'{v:.1f}' for v in values)})"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--adrl", type=Path, action="append", required=True,
                   help="adrl train --out folder (repeat for several blocks)")
    p.add_argument("--ref", action="append", required=True,
                   help="authors' CSV path with {seed} (repeat for several folders)")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--steps", default="5000,10000", help="the budgets to read")
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    steps = [int(s) for s in args.steps.split(",")]
    folder = {s: _first([d / f"seed{s}" for d in args.adrl], f"adrl seed {s}") for s in seeds}
    ours = {s: _rows(folder[s] / "evals.csv") for s in seeds}
    ref = {s: _rows(_first([Path(r.format(seed=s)) for r in args.ref], f"authors' seed {s}"))
           for s in seeds}

    print("| step | adrl (mean ± sd over seeds; per seed) | authors, own evaluation "
          "| authors, adrl's start states | gap adrl − authors (adrl's start states) "
          "[95 % interval] |")
    print("|---|---|---|---|---|")
    for step in steps:
        have = [s for s in seeds if step in ours[s] and step in ref[s]]
        if not have:
            print(f"| {step} | (not reached) | | | |")
            continue
        a = [float(ours[s][step]["return_mean"]) for s in have]
        r_own = [float(ref[s][step]["authors_mean"]) for s in have]
        r_alt = [float(ref[s][step]["adrl_protocol_mean"]) for s in have]
        gap = statistics.fmean(a) - statistics.fmean(r_alt)
        print(f"| {step} | {_fmt(a)} | {_fmt(r_own)} | {_fmt(r_alt)} | {gap:+.1f} "
              f"{_interval([x - y for x, y in zip(a, r_alt, strict=True)])} |")

    print()
    warm_up = _learn_start(folder[seeds[0]])
    for s in seeds:
        if ref[s]:
            last = ref[s][max(ref[s])]
            learn = max(max(ref[s]) - warm_up, 1)
            cpu = float(last["cpu_s"]) - float(last["cpu_at_learn_start"] or 0.0)
            print(f"authors seed {s}: {max(ref[s])} steps, {float(last['wall_s']):.0f} s wall, "
                  f"{cpu:.0f} s CPU after the warm-up = {1e3 * cpu / learn:.1f} ms CPU per "
                  f"learning env step (evaluations included)")
    for block in args.adrl:
        mine = [s for s in seeds if folder[s].parent == block and ours[s]]
        if mine:
            last_step = max(ours[mine[0]])
            print(f"adrl block {block} (seeds {', '.join(map(str, mine))}): {last_step} steps, "
                  f"{float(ours[mine[0]][last_step]['wall_s']):.0f} s wall (trial's own clock)")


def _first(paths: list[Path], what: str) -> Path:
    """The first of ``paths`` that exists (several runs of blocks are read together)."""
    for path in paths:
        if path.exists():
            return path
    raise SystemExit(f"{what}: none of {', '.join(map(str, paths))} exists")


def _interval(diffs: list[float]) -> str:
    """Two-sided 95 % interval of the mean difference (Student's t; "" below 2 seeds)."""
    from adrl.compare import paired_bounds

    if len(diffs) < 2:
        return ""
    lo, hi = paired_bounds(diffs, 0.025)
    return f"[{lo:+.1f}, {hi:+.1f}]"


def _learn_start(seed_dir: Path) -> int:
    """The warm-up length from adrl's config.json (both sides ran the same)."""
    config = json.loads((seed_dir / "config.json").read_text())
    return int(config["config"]["hparams"]["learning_starts"])


if __name__ == "__main__":
    main()
