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
     "adrl_version": …, "git_commit": …, "sum": <checksum>}

Every record carries ``sum`` (:func:`checksum`: a short hash of its canonical JSON without
``sum``) and its trial's identity (group, candidate, block, seeds), which must match the file
it is in (:func:`identity_problem`). A record that fails either is a *hole*, like a line
that does not parse, anywhere in a file; so is a step missing between recorded ones
(:func:`missing_steps`: a lost file, a removed line). Records written before checksums (no
``sum``) are read as before. Rows re-logged from the table (``"fill": true``) never replace
later steps.

Order matters only within one file (every record of one (candidate, seed) lives in files of
its own segment chain, read in order of their start step; blocks sort as numbers). A line
that does not parse — a write cut by a crash or a full disk — is skipped and counted (a hole);
each append first ends a previous torn line, so a torn record never swallows the next one.
"""

from __future__ import annotations

import contextlib
import hashlib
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
                start: int, seed: int | None = None,
                seeds: Iterable[int] | None = None) -> Path:
    """The log file of one race segment of a candidate from ``start``:
    ``<candidate>-b<block>s<seed>-<start>`` for one seed trained on its own,
    ``<candidate>-b<block>k<s1>.<s2>…-<start>`` for the seeds of a block trained together
    (``seeds``: two parts of one block never share a file), ``-b<block>-`` (older sweeps)."""
    if seed is not None:
        part = f"{int(block)}s{int(seed)}"
    elif seeds is not None:
        part = f"{int(block)}k" + ".".join(str(int(s)) for s in seeds)
    else:
        part = f"{int(block)}"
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


def _canonical(record: Mapping[str, Any]) -> str:
    return json.dumps(record, sort_keys=True, allow_nan=True)


def checksum(record: Mapping[str, Any]) -> str:
    """A record's checksum: 16 hex digits of the SHA-256 of its canonical JSON (sorted keys),
    ``sum`` left out. A JSON round trip keeps it (Python floats print and parse exactly)."""
    body = {k: v for k, v in record.items() if k != "sum"}
    return hashlib.sha256(_canonical(body).encode()).hexdigest()[:16]


def sealed(record: Mapping[str, Any]) -> dict[str, Any]:
    """The record with its ``sum``."""
    out = {k: v for k, v in record.items() if k != "sum"}
    out["sum"] = checksum(out)
    return out


def sum_ok(record: Mapping[str, Any]) -> bool:
    """The record's checksum holds (a record without one, written before them, is legacy:
    accepted as before)."""
    return "sum" not in record or record["sum"] == checksum(record)


def append(path: Path, record: Mapping[str, Any]) -> None:
    """Append one record (:func:`sealed`: with its checksum) as a line and fsync it (raises
    OSError, e.g. on a full disk).

    One ``write`` per record with ``O_APPEND``. If the file does not end with a newline (a
    previous write was cut), the record starts on a new line so that it stays readable.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    line = (_canonical(sealed(record)) + "\n").encode()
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
        bad: (file, line number, what failed: "checksum" or "identity", the record) of each
            record that parsed but fails its checksum or its file's identity: a hole, like
            a torn line.
    """

    records: list[dict[str, Any]] = field(default_factory=list)
    sources: list[Path] = field(default_factory=list)
    torn: list[tuple[Path, int]] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    bad: list[tuple[Path, int, str, dict[str, Any]]] = field(default_factory=list)


def file_identity(path: Path) -> tuple[str, str, int | None, int | None, int | None]:
    """What a log file's name says of its records: (group, candidate, block, seed, start
    step); block, seed and start are None where the name does not say (a Tune trial's file,
    re-logged table rows). A block part's seeds: :func:`file_seeds`."""
    group, cand, block, seed, start, _ = _name_parts(path)
    return group, cand, block, seed, start


def file_seeds(path: Path) -> tuple[int, ...] | None:
    """The seeds a log file's name holds (one seed, or a block part's); None: not said."""
    _, _, _, seed, _, seeds = _name_parts(path)
    return (seed,) if seed is not None else seeds


def _name_parts(path: Path) -> tuple[str, str, int | None, int | None, int | None,
                                     tuple[int, ...] | None]:
    stem, group = path.stem, path.parent.name
    if stem.startswith(TABLE_PREFIX):
        return group, stem[len(TABLE_PREFIX):], None, None, None, None
    head, _, start = stem.rpartition("-")
    if head and start.isdigit() and "-b" in head:
        cand, _, part = head.rpartition("-b")
        if "k" in part:
            block, _, tag = part.partition("k")
            ids = tag.split(".")
            if block.isdigit() and all(i.isdigit() for i in ids):
                return group, cand, int(block), None, int(start), tuple(int(i) for i in ids)
        block, _, seed = part.partition("s")
        if block.isdigit() and (not seed or seed.isdigit()):
            return group, cand, int(block), int(seed) if seed else None, int(start), None
    return group, stem, None, None, None, None


def _file_order(path: Path) -> tuple[str, bool, str, int, int, int, str]:
    """Per group: re-logged table rows first, then segment files of one candidate and block
    (blocks as numbers: ``b2`` before ``b10``) in order of their start step (``dt2-b0-1000``
    after ``dt2-b0-0``)."""
    group, cand, block, seed, start = file_identity(path)
    later = not path.stem.startswith(TABLE_PREFIX)
    return (group, later, cand, -1 if block is None else block, -1 if seed is None else seed,
            start or 0, path.name)  # the name last: parts of one block in a fixed order


def identity_problem(path: Path, record: Mapping[str, Any]) -> bool:
    """The record names another trial than its file does (group, candidate, block, seed)."""
    group, cand, block, seed, _, part = _name_parts(path)
    if str(record["group"]) != group or str(record["candidate"]) != cand:
        return True
    seeds = [s.get("seed") if isinstance(s, dict) else None for s in record["seeds"]]
    if seed is not None and seeds != [seed]:
        return True
    if part is not None and not record.get("fill") and seeds != list(part):
        return True
    # Rows re-logged from the table carry no block (fills; before fills, legacy ones too).
    return bool(block is not None and not record.get("fill")
                and record.get("block") not in (None, block))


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
            elif not sum_ok(rec):
                out.bad.append((path, n, "checksum", rec))
            elif identity_problem(path, rec):
                out.bad.append((path, n, "identity", rec))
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
            # stale_keys, indexed by series; a row re-logged from the table (a fill) only
            # fills its own row, it never replaces later steps
            for later in [] if rec.get("fill") else [k for k in steps if k > step]:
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


def missing_steps(keys: Iterable[RowKey], eval_steps: Iterable[int]
                  ) -> dict[tuple[str, str, int], list[int]]:
    """Holes between recorded steps: per (group, candidate, seed), the evaluation steps below
    its latest recorded one that it lacks (a lost file, a removed or damaged line)."""
    grid = sorted(int(s) for s in eval_steps)
    have: dict[tuple[str, str, int], set[int]] = {}
    for gk, cand, seed, step in keys:
        have.setdefault((gk, cand, seed), set()).add(step)
    out = {}
    for series, steps in sorted(have.items()):
        gap = [s for s in grid if s < max(steps) and s not in steps]
        if gap:
            out[series] = gap
    return out


@dataclass(frozen=True)
class Hole:
    """Work the log does not hold whole: a cut line, a record failing its checksum or its
    identity, or steps missing between recorded ones.

    Attributes:
        kind: "cut line" | "checksum" | "identity" | "missing step" | "unreadable file".
        group, candidate: whose work it is.
        block: its seed block, where known.
        seeds: its seeds, where known (a cut line: those of its file's other records).
        steps: the evaluation steps it may leave open (a cut line: every step between its
            file's records before and after it).
        at: ``file:line`` of the damaged line ("" for missing steps).
    """

    kind: str
    group: str
    candidate: str
    block: int | None
    seeds: tuple[int, ...] | None
    steps: tuple[int, ...]
    at: str = ""

    def describe(self) -> str:
        who = " ".join(x for x in (
            f"block {self.block}" if self.block is not None else "",
            f"seeds {list(self.seeds)}" if self.seeds is not None else "") if x)
        lo, hi = (self.steps[0], self.steps[-1]) if self.steps else (None, None)
        span = ("no step" if lo is None else f"step {lo}" if lo == hi else f"steps {lo}..{hi}")
        where = f" ({self.at})" if self.at else ""
        return f"{self.kind}: {self.group} {self.candidate} {who} {span}{where}".replace("  ", " ")

    def keys(self) -> list[RowKey]:
        """The rows it leaves open (a cut line of unknown seeds: none named)."""
        return [(self.group, self.candidate, s, st) for s in self.seeds or () for st in self.steps]


def holes(log: LogRead, sweep_dir: str | Path, eval_steps: Iterable[int] = ()) -> list[Hole]:
    """Every hole of the log, named (kind, group, candidate, block, seeds, steps, where)."""
    root = Path(sweep_dir)
    grid = sorted(int(s) for s in eval_steps)

    def name(path: Path, n: int) -> str:
        with contextlib.suppress(ValueError):
            return f"{path.relative_to(root).as_posix()}:{n}"
        return f"{path}:{n}"

    out: list[Hole] = []
    torn: dict[Path, list[int]] = {}
    for path, n in log.torn:
        torn.setdefault(path, []).append(n)
    for path, lines in torn.items():
        group, cand, block, seed, start = file_identity(path)
        good = _record_lines(path)
        seeds = {s for _, _, ss in good for s in ss} or ({seed} if seed is not None else set())
        for n in lines:
            if n == 0:  # the file itself could not be read (a device, a dangling link)
                out.append(Hole("unreadable file", group, cand, block,
                                None if seed is None else (seed,), (), name(path, n)))
                continue
            lo = max([st for ln, st, _ in good if ln < n], default=start or 0)
            hi = min([st for ln, st, _ in good if ln > n], default=None)
            steps = tuple(s for s in grid if s > lo and (hi is None or s < hi))
            out.append(Hole("cut line", group, cand, block,
                            tuple(sorted(seeds)) if seeds else None, steps, name(path, n)))
    for path, n, kind, rec in log.bad:
        block = rec.get("block")
        rec_seeds = tuple(int(s["seed"]) for s in rec.get("seeds", [])
                          if isinstance(s, dict) and isinstance(s.get("seed"), int))
        step = rec.get("step")
        # The file names whose work it is (a damaged record may name another trial).
        f_group, f_cand, f_block, _, _ = file_identity(path)
        if f_block is not None or not isinstance(block, int):
            block = f_block
        out.append(Hole(kind, f_group, f_cand, block, rec_seeds,
                        (step,) if isinstance(step, int) else (), name(path, n)))
    if grid:
        got = compact_log(log)
        for (gk, cand, seed), gap in missing_steps(got.rows, grid).items():
            out.append(Hole("missing step", gk, cand, None, (seed,), tuple(gap)))
    return out


def _record_lines(path: Path) -> list[tuple[int, int, list[int]]]:
    """(line number, step, seeds) of each record that parses in a file."""
    try:
        text = path.read_text(errors="replace") if path.is_file() else ""
    except OSError:
        return []
    out = []
    for n, rec in parse_lines(text.splitlines()):
        if rec is not None:
            with contextlib.suppress(TypeError, ValueError, KeyError):
                out.append((n, int(rec["step"]), [int(s["seed"]) for s in rec["seeds"]]))
    return out


def drop_damaged_lines(log: LogRead) -> list[Path]:
    """Rewrite each file holding a hole (cut line, failed checksum or identity) with only its
    sound records, atomically; the file as it was is kept beside it (``.damaged``). The
    holes' work is re-trained (or restored from the table) after this. Returns the files."""
    damaged = sorted({p for p, n in log.torn if n > 0 and p.is_file()}
                     | {p for p, _, _, _ in log.bad})
    bad_lines = {(p, n) for p, n, _, _ in log.bad} | set(log.torn)
    for path in damaged:
        text = path.read_text(errors="replace")
        keep = [ln for i, ln in enumerate(text.splitlines(), 1)
                if ln.strip() and (path, i) not in bad_lines]
        tmp = path.with_name(path.name + ".tmp")
        with tmp.open("w") as f:
            f.write("".join(ln + "\n" for ln in keep))
            f.flush()
            os.fsync(f.fileno())
        (path.with_name(path.name + ".damaged")).write_text(text)
        os.replace(tmp, path)
    return damaged
