"""The package's data files: copies of the top-level specs and report template, byte for byte.

The top-level ``sweeps/*.yaml`` and ``dashboards/*`` are the files to read and edit; the
package carries copies under ``adrl/data/`` so that a wheel install has them. When this test
fails, an edit reached only one side: edit the top-level file and run ``make sync-data``.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import pytest

from adrl.report.build import TEMPLATE_DIR
from adrl.sweep.command import SPEC_DIR

REPO = Path(__file__).resolve().parents[1]
PACKAGED = Path(str(resources.files("adrl") / "data"))
MIRRORED = {"sweeps": ("*.yaml",), "dashboards": ("*.html", "*.css")}


def _files(root: Path, patterns: tuple[str, ...]) -> set[str]:
    return {p.name for pattern in patterns for p in root.glob(pattern) if p.is_file()}


@pytest.mark.parametrize("folder", sorted(MIRRORED))
def test_packaged_copies_are_identical_to_the_top_level_files(folder: str) -> None:
    top, packaged = REPO / folder, PACKAGED / folder
    names = _files(top, MIRRORED[folder])
    assert names, f"no files in {top}"
    assert _files(packaged, MIRRORED[folder]) == names, (
        f"adrl/data/{folder}/ and {folder}/ hold different files: run `make sync-data` "
        "(and delete packaged copies whose top-level file was removed)")
    stale = [n for n in sorted(names) if (top / n).read_bytes() != (packaged / n).read_bytes()]
    assert not stale, (f"adrl/data/{folder}/{{{','.join(stale)}}} differ from {folder}/: edit "
                       f"the top-level files, then run `make sync-data`")


def test_the_code_reads_the_packaged_copies() -> None:
    # Not the top-level folders, which a wheel install does not have.
    assert SPEC_DIR == PACKAGED / "sweeps"
    assert Path(str(TEMPLATE_DIR)) == PACKAGED / "dashboards"


def test_pyproject_ships_every_mirrored_pattern() -> None:
    import tomllib

    data = tomllib.loads((REPO / "pyproject.toml").read_text())
    shipped = set(data["tool"]["setuptools"]["package-data"]["adrl"])
    for folder, patterns in MIRRORED.items():
        for pattern in patterns:
            assert f"data/{folder}/{pattern}" in shipped


def _copy_sources(dst: Path) -> Path:
    """What a wheel is built from (pyproject, README, the package), without the top-level data.

    Building from a copy keeps build/ and *.egg-info out of the checkout, and leaves out
    sweeps/ and dashboards/ so the wheel can only work if it carries its own copies.
    """
    import shutil

    src = dst / "src"
    shutil.copytree(REPO / "adrl", src / "adrl",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, src / name)
    return src


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_wheel_install_sweeps_and_reports_from_an_empty_directory(tmp_path: Path) -> None:
    """pip wheel → fresh venv → `adrl sweep --spec toy` + `adrl report` outside the checkout.

    The venv reaches the heavy dependencies (torch, ray, ...) through a .pth line naming this
    environment's site-packages, added only after the wheel is installed (so pip never sees the
    editable adrl); a .pth line adds a directory without running the editable install's hook,
    so adrl itself can only come from the wheel, which the test checks.
    """
    import os
    import site
    import subprocess
    import sys

    def run(cmd: list[str], cwd: Path, timeout: float = 600) -> str:
        proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                              timeout=timeout)
        assert proc.returncode == 0, f"{cmd}: {proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
        return proc.stdout

    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["OMP_NUM_THREADS"] = "1"
    src = _copy_sources(tmp_path)
    dist = tmp_path / "dist"
    run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
         "-w", str(dist), str(src)], cwd=tmp_path)
    (wheel,) = dist.glob("adrl-*.whl")

    venv = tmp_path / "venv"
    run([sys.executable, "-m", "venv", str(venv)], cwd=tmp_path)
    py, cli = venv / "bin" / "python", venv / "bin" / "adrl"
    run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
        cwd=tmp_path)
    purelib = Path(run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                       cwd=tmp_path).strip())
    (purelib / "zz_adrl_test_deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"

    work = tmp_path / "empty"
    work.mkdir()
    where = run([str(py), "-c", "import adrl, adrl.sweep.command as c, adrl.report.build as b; "
                 "print(adrl.__file__); print(c.SPEC_DIR); print(b.TEMPLATE_DIR)"], cwd=work)
    for line in where.split():
        assert Path(line).resolve().is_relative_to(venv.resolve()), where

    run([str(cli), "sweep", "--spec", "toy", "--profile", "smoke", "--workers", "2",
         "--no-report"], cwd=work)
    sweep = work / "runs" / "sweeps" / "toy-smoke"
    assert (sweep / "results.parquet").is_file()
    out = run([str(cli), "report", str(sweep)], cwd=work)
    assert "Δτ_best" in out
    page = (sweep / "report" / "index.html").read_text()
    assert "adrl sweep report: toy" in page and "data:image/png;base64," in page
