"""Provenance: versions of the packages that decide a result, the checkout's commit, the time."""

from __future__ import annotations

import datetime as _dt
import platform
import subprocess
from pathlib import Path

import adrl
from adrl import provenance as prov


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=repo,
                          capture_output=True, text=True, check=True).stdout.strip()


def test_package_versions_name_each_package_and_none_for_an_absent_one(monkeypatch):
    versions = prov.package_versions()
    assert list(versions) == list(prov._PACKAGES)
    assert versions["adrl"] == adrl.__version__
    assert all(isinstance(v, str) and v for v in versions.values())
    monkeypatch.setattr(prov, "_PACKAGES", ("numpy", "adrl-no-such-package"))
    assert prov.package_versions()["adrl-no-such-package"] is None


def test_git_commit_is_head_with_dirty_only_for_changed_tracked_files(tmp_path):
    assert prov.git_commit(tmp_path) is None  # not a git checkout
    _git(tmp_path, "init", "-q")
    (tmp_path / "f.txt").write_text("a\n")
    _git(tmp_path, "add", "f.txt")
    _git(tmp_path, "commit", "-q", "-m", "one")
    head = _git(tmp_path, "rev-parse", "HEAD")
    assert prov.git_commit(tmp_path) == head
    (tmp_path / "untracked.txt").write_text("x\n")
    assert prov.git_commit(tmp_path) == head  # untracked files do not change a result
    (tmp_path / "f.txt").write_text("b\n")
    assert prov.git_commit(tmp_path) == f"{head}+dirty"


def test_provenance_is_json_ready_with_a_utc_time():
    import json

    p = prov.provenance()
    assert json.loads(json.dumps(p)) == p
    assert p["python"] == platform.python_version() and p["host"] == platform.node()
    assert p["versions"] == prov.package_versions()
    created = _dt.datetime.fromisoformat(p["created_utc"])
    assert created.utcoffset() == _dt.timedelta(0)
    assert abs((_dt.datetime.now(_dt.timezone.utc) - created).total_seconds()) < 60
