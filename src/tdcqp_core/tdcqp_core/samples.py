"""A node's per-tick samples (compute times, latencies, horizon ages) in bounded memory.

A flight node appends a few numbers on every 1 kHz tick; kept in Python lists they grow by
~115 MB an hour each (a float object and a list slot per tick: 3.6e6 x 32 bytes, computed), and
their percentiles, taken for /diagnostics once a second in the thread
that runs the ticks, cost more the longer the flight (20 000 samples: ~1.5 ms per list, a late
tick in realtime).  `Samples` keeps the last `capacity` of them in a numpy ring (65 s at 1 kHz
by default: every scenario's whole flight) and gives percentiles over those or the most
recent few.
"""
from __future__ import annotations

import numpy as np

from tdcqp_core.metrics import percentiles

#: samples kept by default: 65.5 s at 1 kHz (the longest scenario flies 33 s)
CAPACITY = 1 << 16
#: the ticks a node's 1 Hz /diagnostics summarises while it flies (a few hundred µs of numpy)
RECENT_TICKS = 2000


class Samples:
    """The last `capacity` of the samples appended (and how many were, `count`)."""

    def __init__(self, capacity: int = CAPACITY):
        self._buf = np.empty(int(capacity))
        self.count = 0

    def append(self, x: float) -> None:
        self._buf[self.count % self._buf.size] = x
        self.count += 1

    def __len__(self) -> int:
        return min(self.count, self._buf.size)

    def values(self, recent: int | None = None) -> np.ndarray:
        """The kept samples (the last `recent` of them), oldest first (a copy)."""
        n = len(self) if recent is None else min(int(recent), len(self))
        if self.count <= self._buf.size:
            return self._buf[self.count - n:self.count].copy()
        return self._buf[np.arange(self.count - n, self.count) % self._buf.size]

    def percentiles(self, scale: float = 1.0, recent: int | None = None) -> dict:
        """{p50, p99, max} of the kept samples (the last `recent`) times `scale` (metrics.percentiles)."""
        return percentiles(self.values(recent), scale)
