"""The sweep's write-ahead log: every evaluation record, appended and fsynced, before it counts.

    <sweep_dir>/log/<group key>/<name>.jsonl     one JSON object per line, one line per report

A race segment appends its record (every seed of its block at one evaluation step) to
``dt<Δτ>-b<block>-<start>.jsonl`` (``-b<block>s<seed>-`` for a per-seed segment) *before*
it reports to Tune (so a report the driver never received, because it was killed, is still
on disk); a trial of an Optuna-pruned group is
logged by the driver, to ``<tune trial id>.jsonl``, before the table is written. The results
table is compacted from these records (:class:`adrl.sweep.run.monitor.SweepMonitor` applies them
in log order, by :func:`stale_keys`), so a lost or damaged ``results.parquet`` is rebuilt from
the log on resume, and ``adrl sweep --check`` compares the two.

A record::

    {"v": 1, "group": <group key>, "candidate": <dt<Δτ> or Tune trial id>, "aux_delay": Δτ,
     "extra": {searched hyper-parameters}, "block": <seed block or null>, "step": n,
     "seeds": [{"seed", "return_mean", "return_std", "return_count", "wall_s", "metrics",
                "random_return_mean", "random_return_std", …}, …],
     "adrl_version": …, "git_commit": …}

Order matters only within one file (every record of one (candidate, seed) lives in files of
its own segment chain, read in order of their start step). A line that does not parse — a
write cut by a crash or a full disk — is skipped and counted; each append first ends a
previous torn line, so a torn record never swallows the next one.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

LOG_DIR = "log"
VERSION = 1
# Rows the table held and the log lacked (a sweep made before the log existed, or a lost log
# file) are logged again to ``!table-<candidate>.jsonl`` ("!" sorts before every candidate
# id), unless their series has records, whose last file they are appended to instead.
TABLE_PREFIX = "!table-"

# A row of the results table is keyed by (group key, candidate id, seed, step).
RowKey = tuple[str, str, int, int]


def log_root(sweep_dir: str | Path) -> Path:
    return Path(sweep_dir) / LOG_DIR


def segment_log(sweep_dir: str | Path, group: str, candidate: str, block: int,
                start: int, seed: int | None = None) -> Path:
    """The log file of one race segment (a seed block of a candidate from ``start``;
    ``<candidate>-b<block>s<seed>-<start>`` for one seed of it trained on its own)."""
    part = f"{int(block)}" if seed is None else f"{int(block)}s{int(seed)}"
    return log_root(sweep_dir) / group / f"{candidate}-b{part}-{int(start)}.jsonl"


def trial_log(sweep_dir: str | Path, group: str, trial_id: str) -> Path:
    """The log file of one Tune trial of an Optuna-pruned group."""
    return log_root(sweep_dir) / group / f"{trial_id}.jsonl"


def make_record(*, group: str, candidate: str, aux_delay: Any, extra: Mapping[str, Any],
                block: int | None, step: int, seeds: list[dict[str, Any]],
                adrl_version: str = "", git_commit: str = "") -> dict[str, Any]:
    return {"v": VERSION, "group": group, "candidate": candidate, "aux_delay": aux_delay,
            "extra": dict(extra), "block": block, "step": int(step), "seeds": seeds,
            "adrl_version": adrl_version, "git_commit": git_commit}


def append(path: Path, record: Mapping[str, Any]) -> None:
    """Append one record as a line and fsync it (raises OSError, e.g. on a full disk).

    One ``write`` per record with ``O_APPEND``. If the file does not end with a newline (a
    previous write was cut), the record starts on a new line so that it stays readable.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    line = (json.dumps(record, sort_keys=True, allow_nan=True) + "\n").encode()
    fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)  # RDWR: pread below
    try:
        size = os.fstat(fd).st_size
        if size:
            with contextlib.suppress(OSError):
                if os.pread(fd, 1, size - 1) != b"\n":
                    line = b"\n" + line
        written = os.write(fd, line)
        if written != len(line):  # a short write: the disk filled up mid-record
            raise OSError(28, "No space left on device (short write)", str(path))
        os.fsync(fd)
    finally:
        os.close(fd)


@dataclass
class LogRead:
    """What :func:`read_log` found.

    Attributes:
        records: every readable record, in compaction order.
        sources: the file of each record.
        torn: (file, line number) of each line that did not parse.
        files: the log files read.
    """

    records: list[dict[str, Any]] = field(default_factory=list)
    sources: list[Path] = field(default_factory=list)
    torn: list[tuple[Path, int]] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)


def _file_order(path: Path) -> tuple[str, bool, str, str, int]:
    """Per group: re-logged table rows first, then segment files of one candidate and block
    in order of their start step (``dt2-b0-1000`` after ``dt2-b0-0``)."""
    stem = path.stem
    head, _, start = stem.rpartition("-")
    later = not stem.startswith(TABLE_PREFIX)
    if head and start.isdigit() and "-b" in head:
        cand, _, block = head.rpartition("-b")
        return (path.parent.name, later, cand, block, int(start))
    return (path.parent.name, later, stem, "", 0)


def log_files(sweep_dir: str | Path) -> list[Path]:
    root = log_root(sweep_dir)
    if not root.is_dir():
        return []
    return sorted(root.glob("*/*.jsonl"), key=_file_order)


def parse_lines(lines: Iterable[str]) -> Iterator[tuple[int, dict[str, Any] | None]]:
    """(line number, record or None if torn) for each non-empty line."""
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except ValueError:
            yield i, None
            continue
        ok = isinstance(rec, dict) and {"group", "candidate", "step", "seeds"} <= set(rec)
        yield i, rec if ok else None


def read_log(sweep_dir: str | Path) -> LogRead:
    out = LogRead()
    for path in log_files(sweep_dir):
        out.files.append(path)
        if not path.is_file():  # not a regular file (a device, a dangling link): unreadable
            out.torn.append((path, 0))
            continue
        try:
            text = path.read_text(errors="replace")
        except OSError:
            out.torn.append((path, 0))
            continue
        for n, rec in parse_lines(text.splitlines()):
            if rec is None:
                out.torn.append((path, n))
            else:
                out.records.append(rec)
                out.sources.append(path)
    return out


def stale_keys(keys: Iterable[RowKey], group: str, candidate: str, seeds: set[int],
               step: int) -> list[RowKey]:
    """Rows a record at ``step`` replaces: the same seeds' rows at later steps.

    A trial restarted from a checkpoint re-reports the steps after it; what it had reported
    past the checkpoint belongs to the run that was lost (a race re-trains a segment from its
    rung and reports the same values; an Optuna-pruned trial resumes with fresh episodes).
    """
    return [k for k in keys if k[0] == group and k[1] == candidate and k[2] in seeds
            and k[3] > step]


@dataclass
class Compacted:
    """The log compacted: what the table is made of.

    Attributes:
        rows: (group, candidate, seed, step) → (its record, that seed's entry).
        superseded: rows some record had that a later record replaced (:func:`stale_keys`).
        last_file: (group, candidate, seed) → the file of its latest record.
    """

    rows: dict[RowKey, tuple[dict[str, Any], dict[str, Any]]]
    superseded: set[RowKey]
    last_file: dict[tuple[str, str, int], Path]


def compact_log(log: LogRead) -> Compacted:
    """:func:`compact`, keeping each row's record and where each series was last logged."""
    per_seed: dict[tuple[str, str, int], dict[int, tuple[dict[str, Any], dict[str, Any]]]] = {}
    superseded: set[RowKey] = set()
    last_file: dict[tuple[str, str, int], Path] = {}
    sources = log.sources or [Path()] * len(log.records)
    for rec, src in zip(log.records, sources, strict=True):
        gk, cand, step = str(rec["group"]), str(rec["candidate"]), int(rec["step"])
        for s in rec["seeds"]:
            series = (gk, cand, int(s["seed"]))
            steps = per_seed.setdefault(series, {})
            for later in [k for k in steps if k > step]:  # stale_keys, indexed by series
                del steps[later]
                superseded.add((*series, later))
            steps[step] = (rec, s)
            superseded.discard((*series, step))
            last_file[series] = src
    rows = {(gk, cand, seed, step): v for (gk, cand, seed), steps in per_seed.items()
            for step, v in steps.items()}
    return Compacted(rows, superseded, last_file)


def compact(records: Iterable[Mapping[str, Any]]) -> dict[RowKey, dict[str, Any]]:
    """The log's final word per row: (group, candidate, seed, step) → that seed's entry.

    Records are applied in order: each one's seeds lose their later rows (:func:`stale_keys`)
    and get its entries. An entry is the record's per-seed dict with ``aux_delay`` added.
    """
    got = compact_log(LogRead(records=[dict(r) for r in records]))
    return {k: {**entry, "aux_delay": rec.get("aux_delay")}
            for k, (rec, entry) in got.rows.items()}
