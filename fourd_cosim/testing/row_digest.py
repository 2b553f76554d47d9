"""An observer that fingerprints a run: a running SHA-256 over every step's time and values row.

Two runs gave identical results up to step k exactly when their digests at k are equal (used to show
that a flight under MAVLink fuzz, where nothing valid was accepted, is bit-identical to the same flight
without MAVLink)."""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np


class RowDigest:
    """Observer: ``digests[k]`` = SHA-256 of rows 0..k (time and values as float64), ``times[k]`` = time."""

    decimation = 1

    def __init__(self) -> None:
        self._h = hashlib.sha256()
        self.times: list[float] = []
        self.digests: list[bytes] = []

    def start(self, run: Any) -> None:
        self._h.update("\n".join(run.columns).encode())

    def step(self, time: float, values: np.ndarray) -> None:
        self._h.update(np.float64(time).tobytes())
        self._h.update(np.ascontiguousarray(values, dtype=np.float64).tobytes())
        self.times.append(float(time))
        self.digests.append(self._h.digest())

    def stop(self, reason: str) -> None:
        pass

    def until(self, t: float) -> bytes | None:
        """The digest of every row up to and including time ``t`` (None before the first row)."""
        k = next((i for i in range(len(self.times) - 1, -1, -1) if self.times[i] <= t + 1e-9), None)
        return None if k is None else self.digests[k]
