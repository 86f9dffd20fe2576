"""Windows of sim time, as the nodes' fault.* and lockstep.horizon_gaps parameters give
them: a flat list [start, end, start, end, ...] in s (a ROS parameter cannot be a list of
pairs)."""
from __future__ import annotations

import math


def time_windows(name: str, value) -> tuple:
    """[start, end, ...] (s) -> ((start, end), ...); ValueError naming the parameter unless
    pairs of finite numbers with 0 <= start < end ([] = no window)."""
    v = list(value) if isinstance(value, (list, tuple)) else [value]
    ok = len(v) % 2 == 0 and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                                 for x in v)
    w = tuple((float(v[i]), float(v[i + 1])) for i in range(0, len(v), 2)) if ok else ()
    if not ok or any(not 0.0 <= a < b for a, b in w):
        raise ValueError(f"parameter '{name}' = {v}; allowed: [start, end, ...], pairs of s of sim time "
                         f"with 0 <= start < end ([] = off)")
    return w


def in_windows(t: float, windows) -> bool:
    """Is t in one of the windows [start, end) (1 us tolerance: stamps are on a tick grid)?"""
    for a, b in windows:
        if a - 1e-6 <= t < b - 1e-6:
            return True
    return False
