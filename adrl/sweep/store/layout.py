"""Sweep directory layout and the spec-compatibility guard.

    <sweep_dir>/
      sweep.json          the resolved spec identity (a re-run must match it) + provenance
      optuna.journal      Optuna JournalStorage: one study per group (optuna-dashboard reads it)
      results.parquet     the tidy results table (adrl.results schema), written atomically
      tune/<group key>/   the Ray Tune experiment of each group (trials, checkpoints)
      ray/                Ray's temp dir (a symlink to a short /tmp path when the sweep path
                          is too long for Ray's Unix sockets)
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import signal
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from adrl.errors import ConfigError
from adrl.results import journal_path
from adrl.sweep.spec import SweepSpec
from adrl.sweep.spec.design import replayable, trial_layer

SPEC_FILE = "sweep.json"
DONE_MARK = ".adrl-done"
# The race's Tune rounds (every unfinished group's segments in one experiment per round):
# <sweep_dir>/tune/_race/roundNNN. Not a group key (those never start with "_").
RACE_ROUNDS = "_race"
# Ray appends ~70 characters of session/socket names; Unix socket paths must stay < 108.
_MAX_TEMP_LEN = 36


def candidate_id(aux: int | None) -> str:
    """A candidate's id in the results table and on disk (one id over all its seed blocks)."""
    return f"dt{'-' if aux is None else aux}"


# Errors that mean "the disk cannot take more", not "this candidate is broken": the sweep
# stops (and resumes later) instead of recording the candidate as failed.
_STORAGE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS}


def storage_problem(err: BaseException | None) -> str | None:
    """The storage error behind ``err`` (a worker's, wrapped by Ray/Tune, or the driver's).

    Returns:
        ``"<strerror>: <file>"`` for a full disk / quota / read-only filesystem; else None.
    """
    seen: set[int] = set()
    stack: list[Any] = [err]
    while stack:
        e = stack.pop()
        if e is None or id(e) in seen:
            continue
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno in _STORAGE_ERRNOS:
            return f"{e.strerror or os.strerror(e.errno)}" + (f": {e.filename}"
                                                              if e.filename else "")
        stack.extend([getattr(e, "cause", None), e.__cause__, e.__context__])
    text = str(err) if err is not None else ""
    for code in _STORAGE_ERRNOS:  # only the text survived (a worker's traceback as a string)
        if f"[Errno {code}]" in text:
            return os.strerror(code)
    return None


def tune_root(sweep_dir: Path) -> Path:
    return sweep_dir / "tune"


def open_storage(sweep_dir: Path) -> Any:
    """The sweep's Optuna JournalStorage (file-locked, safe for concurrent writers)."""
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    return JournalStorage(JournalFileBackend(str(journal_path(sweep_dir))))


def ray_temp_dir(sweep_dir: Path) -> Path:
    """Ray's temp dir: ``<sweep_dir>/ray``, or a short /tmp path linked from there."""
    preferred = sweep_dir.resolve() / "ray"
    link = sweep_dir / "ray"
    if len(str(preferred)) <= _MAX_TEMP_LEN:
        if link.is_symlink():  # a directory copied from a longer path: its link is not ours
            link.unlink()
        preferred.mkdir(parents=True, exist_ok=True)
        return preferred
    digest = hashlib.sha1(str(sweep_dir.resolve()).encode()).hexdigest()[:10]
    short = Path("/tmp") / f"adrl-ray-{digest}"
    short.mkdir(parents=True, exist_ok=True)
    if link.is_symlink() and Path(os.readlink(link)) != short:
        link.unlink()  # copied from another path (or machine): point it at this one's
    if not link.is_symlink() and not link.exists():
        os.symlink(short, link)
    return short


def user_env_checks(spec: SweepSpec, checks: Mapping[str, Any] | None = None
                    ) -> dict[str, Any]:
    """The :class:`adrl.envs.EnvCheck` of the spec's user envs (``module:EnvId`` and the
    like; not adrl's toys nor gymnasium's own), from ``checks`` or checked here."""
    if checks is None:
        from adrl.envs import check_env, is_user_env

        checks = {env: check_env(env, dict(spec.env_kwargs))
                  for env in dict.fromkeys(g.env for g in spec.groups) if is_user_env(env)}
    return {env: c for env, c in checks.items() if c.user}


def sweep_identity(spec: SweepSpec, checks: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """What a sweep directory holds one of: the spec's identity and, for user envs only, each
    env's fingerprint under ``env_code`` (shipped envs' code is pinned by the versions, so
    their sweeps keep the identity they had before the key)."""
    identity = spec.identity()
    users = user_env_checks(spec, checks)
    if users:
        identity["env_code"] = {env: c.fingerprint for env, c in sorted(users.items())}
    return identity


def check_or_write_spec(sweep_dir: Path, spec: SweepSpec,
                        checks: Mapping[str, Any] | None = None) -> bool:
    """Record the spec identity in a new sweep dir, or refuse a different one.

    Args:
        checks: the driver's env checks by env name (:func:`adrl.sweep.run.cluster.env_checks`);
            by default the user envs are checked here.

    Returns:
        True if the directory already held this sweep (a resume).

    Raises:
        ConfigError: the directory holds a sweep with a different design, naming the keys,
            or a user env's code changed since it began.
    """
    from adrl.provenance import provenance

    path = sweep_dir / SPEC_FILE
    users = user_env_checks(spec, checks)
    identity = sweep_identity(spec, users)
    if path.exists():
        stored = json.loads(path.read_text()).get("identity", {})
        changed = [env for env, fp in identity.get("env_code", {}).items()
                   if env in stored.get("env_code", {}) and stored["env_code"][env] != fp]
        rest = {k: v for k, v in stored.items() if k != "env_code"}
        if changed and rest == {k: v for k, v in identity.items() if k != "env_code"}:
            env = changed[0]
            raise ConfigError(
                f"sweep directory {sweep_dir}: the code of env {env!r} changed since this "
                f"sweep began (fingerprint {stored['env_code'][env]}, now "
                f"{identity['env_code'][env]}: {users[env].code}); its results would mix two "
                "envs — use a new --out directory, or restore the env's code")
        if stored != identity:
            if stored.get("trial_values") != identity["trial_values"]:
                made = json.loads(path.read_text()).get("provenance", {}).get(
                    "versions", {}).get("adrl")
                raise ConfigError(
                    f"sweep directory {sweep_dir} was made by adrl {made or '(older)'}, whose "
                    f"trials compute other values (trial values "
                    f"v{stored.get('trial_values', 1)}, this adrl's v{identity['trial_values']}"
                    "); mixing them would corrupt its results — use a new --out directory, "
                    "or that adrl version to resume it")
            keys = sorted(k for k in set(stored) | set(identity)
                          if stored.get(k) != identity.get(k))
            trial_keys = sorted(k for k in set(stored) | set(identity)
                                if trial_layer(stored).get(k) != trial_layer(identity).get(k))
            if trial_keys or not (replayable(stored) and replayable(identity)):
                raise ConfigError(
                    f"sweep directory {sweep_dir} holds a sweep with a different design "
                    f"(differs in {trial_keys or keys}); mixing them would corrupt its results "
                    "— use another --out or the original spec" + (
                        "" if trial_keys else " (only a race's decisions can change)"))
            _record_design(path, identity, keys)
        return True
    sweep_dir.mkdir(parents=True, exist_ok=True)
    prov = provenance()
    if users:  # what made each user env: its module, version and files' hash
        prov["env_code"] = {env: c.code for env, c in sorted(users.items())}
    meta = {"name": spec.name, "identity": identity, "provenance": prov}
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(meta, indent=2) + "\n")
    os.replace(tmp, path)
    return False


def _record_design(path: Path, identity: dict[str, Any], keys: list[str]) -> None:
    """A race sweep's new design (its decision layer changed): the directory takes it, the
    designs before it listed under ``designs`` (the stored trials are replayed, and only the
    missing work trained: :func:`adrl.sweep.run.runner.repair_finished`)."""
    meta = json.loads(path.read_text())
    designs = list(meta.get("designs", []))
    designs.append({"identity": meta["identity"], "changed": keys})
    meta.update(identity=identity, designs=designs)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(meta, indent=2) + "\n")
    os.replace(tmp, path)


def design_changes(sweep_dir: Path) -> list[list[str]]:
    """The keys each earlier design of this directory changed, oldest first ([]: one design)."""
    path = sweep_dir / SPEC_FILE
    if not path.exists():
        return []
    return [d.get("changed", []) for d in json.loads(path.read_text()).get("designs", [])]


def reap_stale_ray(temp_dir: Path, grace_s: float = 3.0) -> list[int]:
    """Stop leftovers of this sweep's earlier local Ray sessions whose raylet is gone.

    After ``kill -9`` of a driver, Ray's reaper stops the raylet and GCS, but the node's
    dashboard / runtime-env agents can outlive it. They are found by the node ids recorded
    in ``<temp_dir>/session_*`` (``*_port_<node id>`` files) and their ``RAY_RAYLET_PID``,
    so only processes of this sweep's dead sessions are touched.

    Returns:
        The pids that were signalled.
    """
    nodes: set[str] = set()
    for f in Path(temp_dir).glob("session_*/gcs_server_port_*"):
        nodes.add(f.name.rsplit("_", 1)[-1])
    if not nodes:
        return []
    victims = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            env = dict(
                kv.split("=", 1) for kv in (proc / "environ").read_bytes().decode(
                    errors="replace").split("\0") if "=" in kv)
        except OSError:
            continue
        if env.get("RAY_NODE_ID") in nodes and not _alive(env.get("RAY_RAYLET_PID")):
            victims.append(int(proc.name))
    for pid in victims:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    while victims and time.monotonic() < deadline and any(_alive(str(p)) for p in victims):
        time.sleep(0.1)
    for pid in victims:
        if _alive(str(pid)):
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
    return victims


def _alive(pid: str | None) -> bool:
    if not pid or not pid.isdigit():
        return False
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[-1].split()[0] != "Z"  # a zombie is not alive


# ---------------------------------------------------------------------------- the race
_FAILED_FILE = "failed.json"


def race_root(sweep_dir: Path) -> Path:
    """The race's rung checkpoints: ``<sweep_dir>/race/<group>/dt<Δτ>/seed<s>/step<n>``."""
    return sweep_dir / "race"


def read_failed(group_root: Path) -> set[Any]:
    """Candidates whose training failed for good (they leave the race; kept across resumes)."""
    path = group_root / _FAILED_FILE
    return set(json.loads(path.read_text())) if path.exists() else set()


def write_failed(group_root: Path, failed: set[Any]) -> None:
    group_root.mkdir(parents=True, exist_ok=True)
    path = group_root / _FAILED_FILE
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(sorted(failed, key=lambda c: (c is None, c or 0))))
    os.replace(tmp, path)


def seeds_dir(seeds: Sequence[int]) -> str:
    """A checkpoint chain's directory name: its seed ids, runs of consecutive ids as
    ``a-b`` joined by ``_`` (``(0, 1, 2, 5)`` → ``seeds0-2_5``)."""
    ids = sorted(int(s) for s in seeds)
    runs: list[list[int]] = []
    for s in ids:
        if runs and s == runs[-1][1] + 1:
            runs[-1][1] = s
        else:
            runs.append([s, s])
    return "seeds" + "_".join(f"{a}" if a == b else f"{a}-{b}" for a, b in runs)


def chain_seeds(name: str) -> tuple[int, ...] | None:
    """The seeds of a chain directory named by :func:`seeds_dir` (None: another name)."""
    if not name.startswith("seeds"):
        return None
    out: list[int] = []
    try:
        for part in name[5:].split("_"):
            a, _, b = part.partition("-")
            out.extend(range(int(a), int(b or a) + 1))
    except ValueError:
        return None
    return tuple(out)


def checkpoint_chains(group_root: Path) -> list[tuple[str, tuple[int, ...], Path]]:
    """Every checkpoint chain of a group: (candidate id, its seeds, its directory)."""
    out = []
    for chain in sorted(group_root.glob("dt*/seeds*")):
        seeds = chain_seeds(chain.name)
        if seeds is not None and chain.is_dir():
            out.append((chain.parent.name, seeds, chain))
    return out


def chain_steps(chain: Path) -> list[int]:
    """The steps a chain holds a complete checkpoint at, ascending."""
    return sorted(int(p.parent.name[4:]) for p in chain.glob("step*/trial.pt")
                  if p.parent.name[4:].isdigit())


def prune_checkpoints(group_root: Path) -> None:
    """Keep only each chain's latest rung checkpoint (the race never goes back a rung).

    Called only after a round finished completely, so every checkpoint the next round may
    start from is the latest of its chain.
    """
    import shutil

    for _, _, chain in checkpoint_chains(group_root):
        steps = sorted((int(p.name[4:]), p) for p in chain.glob("step*")
                       if p.name[4:].isdigit())
        for _, path in steps[:-1]:
            shutil.rmtree(path, ignore_errors=True)


def drop_checkpoints(group_root: Path, keep: Callable[[str, tuple[int, ...]], bool]
                     = lambda cand, seeds: False) -> None:
    """A decided race's rung checkpoints (a replay buffer each) go, but for the chains
    ``keep(candidate id, seeds)`` names: those whose seeds stopped short of the budget (a
    dropped candidate), which an extended design may continue; each keeps its latest."""
    import shutil

    prune_checkpoints(group_root)
    for cand, seeds, chain in checkpoint_chains(group_root):
        if not keep(cand, seeds):
            shutil.rmtree(chain, ignore_errors=True)
    for cand_dir in group_root.glob("dt*"):
        if cand_dir.is_dir() and not any(cand_dir.iterdir()):
            cand_dir.rmdir()
