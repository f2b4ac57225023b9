"""NaN-safe comparisons and short number text, shared by every stability case."""
from __future__ import annotations

import math

import numpy as np


def rel_err(x, ref):
    """|x/ref - 1| as a float; inf if x is not finite (so a NaN can never look like agreement)."""
    x, ref = float(x), float(ref)
    if not math.isfinite(x):
        return math.inf
    return abs(x / ref - 1)


def nan_max(*xs):
    """max() that a NaN cannot hide in (Python's max(0.0, nan) is 0.0): NaN counts as inf."""
    vals = [float(x) for x in xs]
    return math.inf if any(math.isnan(v) for v in vals) else max(vals)


def short(x, d=3):
    """Short text of a number."""
    if x is None:
        return "-"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    return f"{x:.{d}g}"
