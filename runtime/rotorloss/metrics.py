"""Flight metrics on sampled signals: pure functions of arrays (no simulator)."""
from __future__ import annotations

import numpy as np


def settled_after(t, inside):
    """First time from which the boolean series ``inside`` holds to the end:
    t[0] if it always holds, None if it does not hold at the end."""
    outside = np.where(~np.asarray(inside))[0]
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return None
    return float(t[outside[-1] + 1])
