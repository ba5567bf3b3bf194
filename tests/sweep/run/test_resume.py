"""Reliability: Ctrl-C / kill -9 of the driver then re-run; a 2-node cluster losing a node.

Slow tier (each test starts Ray two or three times): ``make test-slow``.
"""

from __future__ import annotations

import io
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

from adrl.results import read_table, results_path
from tests.sweep.conftest import check_storage_agrees_with_table

REPO = Path(__file__).resolve().parents[3]
SPEC = {"name": "resume", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [5],
        "aux_delays": [0, 1, 2, 3], "profile": "smoke",
        "profiles": {"smoke": {"total_steps": 3000, "eval_interval": 500, "eval_episodes": 1,
                               "seeds": 2}},
        # No pruner: the set of cells is then fixed, whatever the interruption timing.
        "pruner": "none"}
CELL = ["env", "delay", "aux_delay", "noise", "algo", "seed", "step", "trial_state"]


def _cli(spec_file: Path, out: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "adrl.cli", "sweep", "--spec", str(spec_file), "--out",
           str(out), "--workers", "2", "--no-probe", "--no-report"]
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def _cells(sweep_dir: Path) -> set[tuple]:
    df = read_table(sweep_dir)
    return set(df[CELL].astype(str).itertuples(index=False, name=None))


def _ray_leftovers(sweep_dir: Path) -> list[int]:
    """Live processes of this sweep's Ray sessions (by node id, as the reaper finds them)."""
    temp = (sweep_dir / "ray").resolve()
    nodes = {f.name.rsplit("_", 1)[-1] for f in temp.glob("session_*/gcs_server_port_*")}
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                env = (proc / "environ").read_bytes().decode(errors="replace")
            except OSError:
                continue
            if any(f"RAY_NODE_ID={n}" in env for n in nodes):
                stat = (proc / "stat").read_text()
                if stat.rsplit(")", 1)[-1].split()[0] != "Z":
                    pids.append(int(proc.name))
    return pids


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    base = tmp_path_factory.mktemp("ref")
    spec_file = base / "spec.yaml"
    spec_file.write_text(yaml.safe_dump(SPEC))
    proc = _cli(spec_file, base / "sweep")
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out
    return spec_file, _cells(base / "sweep")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["sigint", "sigkill"])
def test_interrupted_sweep_resumes_to_the_same_cells(reference, tmp_path, sig):
    spec_file, ref_cells = reference
    out = tmp_path / "sweep"
    proc = _cli(spec_file, out)
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline:  # wait until some, not all, results are in
        time.sleep(1.0)
        if results_path(out).exists():
            df = pd.read_parquet(results_path(out))
            if (df["step"] >= 1000).any():
                break
    proc.send_signal(sig)
    log, _ = proc.communicate(timeout=300)
    partial = read_table(out)
    assert partial["trial_state"].eq("RUNNING").any() or len(_cells(out)) < len(ref_cells)
    if sig == signal.SIGINT:
        assert proc.returncode == 130, log
        assert "re-run the same command to resume" in log
    rerun = _cli(spec_file, out)
    log2, _ = rerun.communicate(timeout=900)
    assert rerun.returncode == 0, log2
    assert "resuming" in log2
    assert _cells(out) == ref_cells
    check_storage_agrees_with_table(out, read_table(out), "toy-tradeoff_d5_p0_ad-ql")
    time.sleep(2)
    assert _ray_leftovers(out) == []


@pytest.mark.slow
def test_two_node_cluster_by_address_survives_losing_the_worker_node(tmp_path):
    from ray.cluster_utils import Cluster

    from adrl.sweep.run.runner import run_sweep
    from adrl.sweep.spec import parse_spec

    spec = parse_spec({**SPEC, "name": "cluster", "retries": 3,
                       "profiles": {"smoke": {"total_steps": 2000, "eval_interval": 250,
                                              "eval_episodes": 1, "seeds": 2}}})
    cluster = Cluster(initialize_head=True, head_node_args={
        "num_cpus": 1, "include_dashboard": False})
    worker = cluster.add_node(num_cpus=1)
    removed = threading.Event()
    out = tmp_path / "sweep"

    def remove_worker_when_busy() -> None:
        while not removed.is_set():
            time.sleep(0.5)
            if results_path(out).exists() and len(pd.read_parquet(results_path(out))) >= 4:
                cluster.remove_node(worker)
                removed.set()

    killer = threading.Thread(target=remove_worker_when_busy, daemon=True)
    killer.start()
    try:
        outcome = run_sweep(spec, out, address=cluster.address, probe=False,
                            stream=io.StringIO())
    finally:
        removed.set()
        cluster.shutdown()
    table = read_table(out)
    assert set(table["trial_state"]) == {"COMPLETE"}
    cells = table.groupby(["aux_delay", "seed"])["step"].apply(sorted)
    assert len(cells) == 4 * 2 and all(c == list(range(250, 2001, 250)) for c in cells)
    check_storage_agrees_with_table(out, table, spec.groups[0].key)
    assert outcome.best



@pytest.mark.slow
def test_two_group_race_on_a_two_node_cluster_equals_one_worker(tmp_path):
    # Per-group rounds on a cluster reached by address: a lone a-ql candidate (one round,
    # straight to the end) and an AD-QL race over Δτ (rung to rung, several rounds) share
    # the workers; the groups' rounds interleave, and the table is the 1-worker one value
    # for value.
    from ray.cluster_utils import Cluster

    from adrl.sweep.run.runner import run_sweep
    from adrl.sweep.spec import parse_spec

    raw = {k: v for k, v in SPEC.items() if k != "algo"}
    spec = parse_spec({**raw, "name": "cluster-race", "algos": ["a-ql", "ad-ql"],
                       "aux_delays": [0, 2, 3],
                       "profiles": {"smoke": {"total_steps": 2000, "eval_interval": 250,
                                              "eval_episodes": 1, "seeds": 4}},
                       "pruner": {"type": "race", "rungs": [0.5, 1.0], "confidence": 0.6,
                                  "seeds_min": 2, "seeds_step": 2, "epsilon": 0.0}})
    cluster = Cluster(initialize_head=True, head_node_args={
        "num_cpus": 1, "include_dashboard": False})
    cluster.add_node(num_cpus=1)
    log = io.StringIO()
    try:
        on_cluster = run_sweep(spec, tmp_path / "cluster", address=cluster.address,
                               probe=False, stream=log)
    finally:
        cluster.shutdown()
    alone = run_sweep(spec, tmp_path / "one", workers=1, probe=False, stream=io.StringIO())
    not_values = ["wall_s", "git_commit"]
    pd.testing.assert_frame_equal(read_table(tmp_path / "cluster").drop(columns=not_values),
                                  read_table(tmp_path / "one").drop(columns=not_values))
    assert on_cluster.answers == alone.answers and len(on_cluster.answers) == 2
    lone, raced = (g.key for g in spec.groups)
    lines = log.getvalue().splitlines()
    decided = [i for i, line in enumerate(lines) if f"{lone}: decided after 1 round" in line]
    later = [i for i, line in enumerate(lines) if f"{raced}: round " in line]
    # the lone candidate's group is done while the race still has rounds to run
    assert decided and len(later) >= 2 and decided[0] < later[-1], log.getvalue()
