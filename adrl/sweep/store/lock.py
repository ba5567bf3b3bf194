"""One sweep per directory: a file lock held from before Ray starts to the end of the sweep.

Two files in the sweep directory:

    sweep.lock        the ``filelock.FileLock`` target (``fcntl.flock`` on Unix); the kernel
                      releases it when its process dies, ``kill -9`` included
    sweep.lock.json   the holder's record: pid, host, boot id, the process's start time (so a
                      reused pid is not mistaken for the holder), UTC start and command line

The flock is the lock; the record names the holder in a refusal and guards the cases where
flock cannot be trusted. On a shared filesystem (NFS) flock may be local to each client, so a
record naming *another host* is never taken over (we cannot see its processes): the second
sweep is refused and told to delete the record if that sweep is gone. A record naming this
host whose process is gone (or whose pid now belongs to another process, or that predates a
reboot) is stale: it is taken over with a one-line warning. The record is created with
``O_EXCL``, which NFS honours, so two hosts that both got a local flock still cannot both
claim the directory.

``adrl report`` does not take the lock: it only reads the table, which is replaced
atomically, so reading it during a sweep is safe. The decisions are pure functions
(:func:`parse_holder`, :func:`classify`, :func:`refusal`), tested without any process.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import platform
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TextIO

from adrl.errors import ConfigError

LOCK_FILE = "sweep.lock"
HOLDER_FILE = "sweep.lock.json"


class SweepLocked(ConfigError):
    """Another sweep holds the directory (raised before Ray starts; one line)."""


@dataclass(frozen=True)
class Holder:
    """Who holds a sweep directory (the content of ``sweep.lock.json``).

    Attributes:
        pid: the sweep driver's process id.
        host: ``platform.node()`` of its machine.
        boot_id: the kernel's boot id there (a reboot makes every pid stale); "" if unknown.
        proc_start: the process's start time in clock ticks since boot (``/proc/<pid>/stat``
            field 22), telling a reused pid from the holder; None if unknown.
        started_utc: when it took the lock (ISO 8601).
        command: its command line, shown in a refusal.
    """

    pid: int
    host: str
    boot_id: str = ""
    proc_start: int | None = None
    started_utc: str = ""
    command: str = ""


def parse_holder(text: str) -> Holder | None:
    """The holder record, or None when it is not a readable record (torn, edited, empty)."""
    try:
        raw = json.loads(text)
        start = raw.get("proc_start")
        return Holder(pid=int(raw["pid"]), host=str(raw["host"]),
                      boot_id=str(raw.get("boot_id") or ""),
                      proc_start=None if start is None else int(start),
                      started_utc=str(raw.get("started_utc") or ""),
                      command=str(raw.get("command") or ""))
    except (ValueError, TypeError, KeyError, AttributeError):
        return None


def classify(holder: Holder | None, host: str, boot_id: str, start_now: int | None) -> str:
    """What a holder record means to a process on ``host`` that got the flock.

    Args:
        holder: the record (None: there is none, or it is unreadable).
        host, boot_id: this machine's name and boot id.
        start_now: the start time of the process that has ``holder.pid`` on this host now
            (None when there is none, or it is a zombie).

    Returns:
        ``"free"`` (no record), ``"elsewhere"`` (another host: never taken over),
        ``"stale"`` (this host, its process is gone) or ``"live"`` (this host, running).
    """
    if holder is None:
        return "free"
    if holder.host != host:
        return "elsewhere"
    if holder.boot_id and boot_id and holder.boot_id != boot_id:
        return "stale"
    if start_now is None:
        return "stale"
    if holder.proc_start is not None and start_now != holder.proc_start:
        return "stale"  # the pid was reused by another process
    return "live"


def describe(holder: Holder | None) -> str:
    """``pid 123 on host h, started 2026-…Z (adrl sweep …)`` — or that nobody is recorded."""
    if holder is None:
        return "a process that left no readable record"
    cmd = f" ({holder.command})" if holder.command else ""
    return f"pid {holder.pid} on host {holder.host}, started {holder.started_utc or '?'}{cmd}"


def refusal(sweep_dir: Path, holder: Holder | None, verdict: str) -> str:
    """The one line that refuses a second sweep."""
    who = describe(holder)
    if verdict == "elsewhere":
        what = (f"if no sweep runs there any more, delete {Path(sweep_dir) / HOLDER_FILE} "
                "and re-run")
    else:
        what = "wait for it to finish or stop it (Ctrl-C), then re-run to resume"
    return (f"sweep directory {sweep_dir} is in use by another sweep: {who}; {what} "
            f"(`adrl report {sweep_dir}` may read it meanwhile)")


# ---------------------------------------------------------------------------- this machine
def boot_id() -> str:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return ""


def process_start(pid: int) -> int | None:
    """Start time (clock ticks since boot) of a live, non-zombie process; None otherwise."""
    try:
        stat = Path(f"/proc/{int(pid)}/stat").read_text()
    except (OSError, ValueError):
        return None
    fields = stat.rsplit(")", 1)[-1].split()  # fields[0] is field 3 (the state)
    if not fields or fields[0] in ("Z", "X"):
        return None
    try:
        return int(fields[19])
    except (IndexError, ValueError):
        return None


def read_holder(sweep_dir: Path) -> Holder | None:
    try:
        return parse_holder((Path(sweep_dir) / HOLDER_FILE).read_text())
    except OSError:
        return None


def verdict_here(holder: Holder | None) -> str:
    """:func:`classify` for this process's machine."""
    start = process_start(holder.pid) if holder is not None and \
        holder.host == platform.node() else None
    return classify(holder, platform.node(), boot_id(), start)


def check_free(sweep_dir: Path) -> None:
    """Refuse early (before the heavy imports) when another sweep holds the directory.

    Only a probe: :class:`SweepLock` takes the lock for real (and decides again).

    Raises:
        SweepLocked: as :class:`SweepLock` would.
    """
    from filelock import FileLock, Timeout

    sweep_dir = Path(sweep_dir)
    if not (sweep_dir / LOCK_FILE).exists():
        return
    flock = FileLock(str(sweep_dir / LOCK_FILE), timeout=0)
    try:
        flock.acquire()
    except Timeout:
        raise SweepLocked(refusal(sweep_dir, read_holder(sweep_dir), "live")) from None
    try:
        holder = read_holder(sweep_dir)
        verdict = verdict_here(holder)
        if verdict in ("live", "elsewhere"):
            raise SweepLocked(refusal(sweep_dir, holder, verdict))
    finally:
        flock.release()


class SweepLock:
    """The lock of one sweep directory, as a context manager.

    Raises (on entry):
        SweepLocked: another live sweep holds it, or one on another host is recorded.
    """

    def __init__(self, sweep_dir: Path, stream: TextIO = sys.stderr):
        self.sweep_dir = Path(sweep_dir)
        self.stream = stream
        self._flock: object | None = None

    def __enter__(self) -> SweepLock:
        from filelock import FileLock, Timeout

        self.sweep_dir.mkdir(parents=True, exist_ok=True)
        flock = FileLock(str(self.sweep_dir / LOCK_FILE), timeout=0)
        try:
            flock.acquire()
        except Timeout:
            holder = read_holder(self.sweep_dir)
            raise SweepLocked(refusal(self.sweep_dir, holder, "live")) from None
        self._flock = flock
        try:
            self._claim()
        except BaseException:
            flock.release()
            self._flock = None
            raise
        return self

    def _claim(self) -> None:
        path = self.sweep_dir / HOLDER_FILE
        for _ in range(3):
            try:
                fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = read_holder(self.sweep_dir)
                verdict = verdict_here(holder)
                if verdict in ("live", "elsewhere"):
                    raise SweepLocked(refusal(self.sweep_dir, holder, verdict)) from None
                whose = ("an unreadable record" if holder is None
                         else f"{describe(holder)}, which is gone")
                print(f"[sweep] taking over the stale lock of {self.sweep_dir} ({whose})",
                      file=self.stream, flush=True)
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
                continue
            me = Holder(pid=os.getpid(), host=platform.node(), boot_id=boot_id(),
                        proc_start=process_start(os.getpid()),
                        started_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(
                            timespec="seconds"),
                        command=" ".join(["adrl", *sys.argv[1:]])[:300])
            with os.fdopen(fd, "w") as f:
                f.write(json.dumps(asdict(me)) + "\n")
                f.flush()
                os.fsync(f.fileno())
            return
        # Someone re-created the record each time we removed a stale one: not stale.
        raise SweepLocked(refusal(self.sweep_dir, read_holder(self.sweep_dir), "live"))

    def __exit__(self, *exc: object) -> None:
        # The record goes first: whoever gets the flock next finds no holder.
        with contextlib.suppress(FileNotFoundError):
            (self.sweep_dir / HOLDER_FILE).unlink()
        if self._flock is not None:
            self._flock.release()  # type: ignore[attr-defined]
            self._flock = None
