"""A trial's state saved and put back: checkpoints on disk and the agent's random streams.

On disk (:meth:`adrl.trial.loop.Trial.save` / ``Trial.restore``): a checkpoint is a directory
holding ``replay.npz`` (the replay's arrays) and ``trial.pt`` (configs, the agent's
``state_dict``, counters, records as plain dicts: no class of adrl's is pickled by its
path). It is written into a temp directory renamed into place, so a crash mid-save leaves the
previous checkpoint whole.

In memory (:func:`streams_put_back`): every numpy / torch generator an agent holds, saved and
restored around a side measurement (the random-delay evaluation, the plan's probe) so that
it draws nothing from the streams training and the constant-delay evaluation go on with.
"""

from __future__ import annotations

import os
import pickle
import shutil
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, cast

import numpy as np


def write_atomically(directory: Path, write: Callable[[Path], None]) -> Path:
    """Write the checkpoint directory ``directory`` atomically: ``write(tmp)`` fills a temp
    directory beside it, which is then renamed into place (an existing checkpoint is moved
    aside first and removed last).

    Returns:
        ``directory``.
    """
    tmp = directory.with_name(directory.name + f".tmp{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    write(tmp)
    old = directory.with_name(directory.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if directory.exists():
        directory.rename(old)
    tmp.rename(directory)
    shutil.rmtree(old, ignore_errors=True)
    return directory


def save_blob(path: Path, blob: dict[str, Any], tabular: bool) -> None:
    """A checkpoint's state: torch's format for torch agents, a plain pickle for the tabular
    learners (numpy only: importing torch to write it cost a tabular race worker ~2 s)."""
    if tabular:
        with path.open("wb") as f:
            pickle.dump(blob, f, protocol=pickle.HIGHEST_PROTOCOL)
        return
    import torch

    torch.save(blob, path)


def load_blob(path: Path, device: Any, tabular: bool) -> dict[str, Any]:
    """What :func:`save_blob` wrote (a tabular checkpoint written by torch, before the
    pickle, still loads)."""
    if tabular:
        with path.open("rb") as f:
            head = f.read(2)
            f.seek(0)
            if head != b"PK":  # torch's files are zip archives
                return cast(dict[str, Any], pickle.load(f))
    import torch

    return cast(dict[str, Any], torch.load(path, weights_only=False, map_location=device))


@contextmanager
def streams_put_back(agent: object) -> Iterator[None]:
    """Within the block, the agent may draw from its generators; on leaving it (even by an
    exception) every numpy / torch generator it holds is back in the state it had."""
    streams = list(_random_streams(agent))
    saved = _stream_states(streams)
    try:
        yield
    finally:
        _set_stream_states(streams, saved)


def _random_streams(agent: object) -> Iterator[np.random.Generator | Any]:
    """Every numpy / torch generator an agent holds (attributes, lists of them, sub-agents)."""
    # An agent holding a torch generator has imported torch; a tabular one need not pay for it.
    torch = sys.modules.get("torch")
    kinds = (np.random.Generator,) if torch is None else (np.random.Generator, torch.Generator)
    for value in vars(agent).values():
        items = value if isinstance(value, (list, tuple)) else [value]
        for item in items:
            if isinstance(item, kinds):
                yield item
            elif hasattr(item, "act") and hasattr(item, "update"):  # a per-seed sub-agent
                yield from _random_streams(item)


def _stream_states(streams: Sequence[Any]) -> list[Any]:
    return [g.bit_generator.state if isinstance(g, np.random.Generator) else g.get_state()
            for g in streams]


def _set_stream_states(streams: Sequence[Any], states: Sequence[Any]) -> None:
    for g, state in zip(streams, states, strict=True):
        if isinstance(g, np.random.Generator):
            g.bit_generator.state = state
        else:
            g.set_state(state)
