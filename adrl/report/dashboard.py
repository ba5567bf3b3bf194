"""Where a sweep keeps its Optuna storage, and how to open optuna-dashboard on it (localhost).

The journal's file name is defined once, in :mod:`adrl.results`; ``make dashboard SWEEP=…`` asks
this module for the path::

    python -m adrl.report.dashboard SWEEP_DIR     # prints the journal path (exit 2 if missing)
"""

from __future__ import annotations

import sys
from pathlib import Path

from adrl.report.load import ReportError
from adrl.results import JOURNAL_FILE
from adrl.results import journal_path as _journal_file

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080


def journal_path(sweep_dir: str | Path) -> Path:
    """The sweep's Optuna journal file.

    Raises:
        ReportError: the directory or its journal does not exist.
    """
    sweep = Path(sweep_dir)
    if not sweep.is_dir():
        raise ReportError(f"{sweep} is not a directory; give the sweep directory")
    path = _journal_file(sweep)
    if not path.is_file():
        raise ReportError(f"{sweep} holds no Optuna journal {JOURNAL_FILE} "
                          "(not a sweep directory, or the sweep has not started)")
    return path


def dashboard_command(sweep_dir: str | Path, host: str = DEFAULT_HOST,
                      port: int = DEFAULT_PORT) -> list[str]:
    """The optuna-dashboard command line for a sweep (what ``make dashboard`` runs)."""
    return ["optuna-dashboard", "--host", host, "--port", str(port),
            "--storage-class", "JournalFileStorage", str(journal_path(sweep_dir))]


def serve(sweep_dir: str | Path, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT) -> None:
    """Run optuna-dashboard in this process until interrupted (blocks).

    Raises:
        ReportError: no journal, or optuna-dashboard is not installed (``pip install -e
            '.[dashboard]'``).
    """
    path = journal_path(sweep_dir)
    try:
        from optuna_dashboard import run_server
    except ImportError as err:
        raise ReportError("optuna-dashboard is not installed: pip install -e '.[dashboard]'") \
            from err
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    print(f"optuna-dashboard on http://{host}:{port}/ for {path} (Ctrl-C stops it)")
    run_server(JournalStorage(JournalFileBackend(str(path))), host=host, port=port)


def main(argv: list[str] | None = None) -> int:
    """Print the journal path of ``argv[0]`` (the Makefile's helper)."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m adrl.report.dashboard SWEEP_DIR", file=sys.stderr)
        return 2
    try:
        print(journal_path(args[0]))
    except ReportError as err:
        print(f"adrl: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
