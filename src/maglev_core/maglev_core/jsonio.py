"""JSON that every reader parses: what the tool writes (summary.json, monitor_result.json,
``--json`` output, stats files) never holds a bare ``NaN`` or ``Infinity`` (not JSON): a
non-finite number is written as ``null``, numpy scalars and arrays as numbers and lists."""
from __future__ import annotations

import json
import math


def strict(obj):
    """``obj`` with every non-finite float replaced by None, numpy values made plain Python."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, (str, int, bool)) or obj is None:
        return obj
    if isinstance(obj, dict):
        return {k if isinstance(k, str) else str(k): strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    tolist = getattr(obj, "tolist", None)       # numpy scalars and arrays
    if callable(tolist):
        return strict(tolist())
    return obj                                  # left to the caller's ``default``


def dumps(obj, **kwargs) -> str:
    """``json.dumps`` of :func:`strict` ``(obj)``; refuses what is still not JSON."""
    return json.dumps(strict(obj), allow_nan=False, **kwargs)
