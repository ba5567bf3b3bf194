"""SIGTERM is a stop: a driver handles it as it handles Ctrl-C, then exits 143.

SIGTERM is what SLURM, Kubernetes and a spot-instance reclaim send. Without a handler of our
own, Ray's runs: at ``ray.init`` its core worker installs abseil's failure-signal handler for
SIGTERM, which prints a native dump ("*** SIGTERM received … PC: @ …"), chains to Ray's Python
handler and aborts three seconds later (exit 134), with the sweep's local Ray half torn down.

While :func:`sigterm_as_stop` is active, SIGTERM is handed to whatever handles SIGINT at that
moment, and remembered:

* during a Tune experiment that is Tune's own handler (``ray.tune.tune._setup_signal_catching``):
  the experiment stops and saves its state exactly as on Ctrl-C, ``Tuner.fit`` returns, and the
  sweep raises :class:`~adrl.sweep.run.rounds.SweepInterrupted`;
* elsewhere it is Python's (``KeyboardInterrupt``).

The command then prints one line and exits :data:`EXIT_SIGTERM` (128 + 15) instead of 130. A
second SIGTERM acts as a second Ctrl-C. Ray replaces the handler at ``ray.init`` (both at the
Python and at the OS level), so :func:`reinstall` is called right after it.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType
from typing import Any

__all__ = ["EXIT_SIGTERM", "received", "reinstall", "sigterm_as_stop", "stopped_line"]

EXIT_SIGTERM = 128 + int(signal.SIGTERM)  # 143, what a shell reports for a SIGTERM'd process

_active: list[Any] = []  # one saved SIGTERM handler per open sigterm_as_stop()
_received: list[int] = []  # signals turned into a stop since the outermost one opened


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    """Remember the signal, then do what SIGINT does now (Tune's stop, or KeyboardInterrupt)."""
    _received.append(signum)
    handler = signal.getsignal(signal.SIGINT)
    if callable(handler):
        handler(signal.SIGINT, frame)
    else:  # SIGINT ignored (a background job of a script) or the OS default
        raise KeyboardInterrupt


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def sigterm_as_stop() -> Iterator[None]:
    """SIGTERM acts as Ctrl-C inside the block (main thread only; elsewhere a no-op).

    The previous handler is put back on leaving; :func:`received` still answers after.
    """
    if not _main_thread():
        yield
        return
    if not _active:
        _received.clear()
    _active.append(signal.signal(signal.SIGTERM, _on_sigterm))
    try:
        yield
    finally:
        previous = _active.pop()
        signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)


def reinstall() -> None:
    """Put the handler back after something replaced it (``ray.init``), if a block is open.

    Always set anew: Python's record may still name ours while the OS-level handler is
    abseil's (set by Ray's C++ core worker); ``signal.signal`` re-installs Python's at the OS
    level too.
    """
    if _active and _main_thread():
        signal.signal(signal.SIGTERM, _on_sigterm)


def received() -> int | None:
    """The signal that stopped the last :func:`sigterm_as_stop` block, or None (none did)."""
    return _received[0] if _received else None


def stopped_line(where: str, then: str = "re-run the same command to resume") -> str:
    """The one line a command stopped by SIGTERM ends with."""
    return f"stopped by SIGTERM; {where} — {then}"
