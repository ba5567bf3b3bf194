"""Run every benchmark (``benchmarks/bench_*.py``, each with a ``main() -> bool``).

Each benchmark prints its figures and returns whether its targets were met; this script exits
non-zero if any target was missed. Benchmarks are timing-sensitive: run them on a quiet machine.
Pass names to run a subset: ``python benchmarks/run.py replay sac``.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    here = Path(__file__).resolve().parent
    files = sorted(here.glob("bench_*.py"))
    if argv:
        files = [f for f in files if f.stem.removeprefix("bench_") in argv]
    failed = []
    for path in files:
        print(f"=== {path.stem} ===", flush=True)
        spec = importlib.util.spec_from_file_location(path.stem, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        if not module.main():
            failed.append(path.stem)
    print("all targets met" if not failed else f"targets missed: {failed}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
