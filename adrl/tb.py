"""TensorBoard event files of evaluations and training diagnostics (tensorboardX).

One run directory per trial seed: ``adrl train`` writes ``<out>/tb/``; a sweep writes
``<sweep>/tb/<group>/dt<Δτ>-s<seed>/``, so ``tensorboard --logdir runs/sweeps/NAME`` shows one
run per (Δτ, seed). Tags: ``eval/return_mean``, ``eval/return_std`` and ``train/<name>`` for
every diagnostic an agent's ``metrics()`` names (losses, α, α^τ, Q means, ε, ...), all against
env steps. The event format is tensorboardX's; :func:`read_scalars` reads it back (tests, and
anyone who wants the numbers without TensorBoard).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from pathlib import Path

TB_DIR = "tb"


class ScalarWriter:
    """Scalars of one trial seed, flushed after every evaluation (a kill loses nothing)."""

    def __init__(self, logdir: str | Path):
        from tensorboardX import SummaryWriter

        self.logdir = Path(logdir)
        self.logdir.mkdir(parents=True, exist_ok=True)
        self._w = SummaryWriter(str(self.logdir), flush_secs=3600)

    def write(self, step: int, return_mean: float, return_std: float,
              metrics: Mapping[str, float]) -> None:
        self._w.add_scalar("eval/return_mean", float(return_mean), int(step))
        self._w.add_scalar("eval/return_std", float(return_std), int(step))
        for name, value in metrics.items():
            self._w.add_scalar(f"train/{name}", float(value), int(step))
        self._w.flush()

    def close(self) -> None:
        self._w.close()


def read_scalars(logdir: str | Path) -> dict[str, list[tuple[int, float]]]:
    """Every scalar in the event files under ``logdir``: tag → [(step, value)] in file order.

    Reads the TFRecord framing (length u64, crc u32, payload, crc u32) and parses each payload
    with tensorboardX's Event protobuf.
    """
    from tensorboardX.proto.event_pb2 import Event

    out: dict[str, list[tuple[int, float]]] = {}
    for path in sorted(Path(logdir).rglob("events.out.tfevents.*")):
        data = path.read_bytes()
        pos = 0
        while pos + 12 <= len(data):
            (length,) = struct.unpack("<Q", data[pos:pos + 8])
            payload = data[pos + 12: pos + 12 + length]
            pos += 12 + length + 4
            event = Event.FromString(payload)
            for v in event.summary.value:
                out.setdefault(v.tag, []).append((int(event.step), float(v.simple_value)))
    return out
