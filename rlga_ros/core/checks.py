"""Value checks the core's config dataclasses share (robot, sonar, learning parameters).

Why its own module: ``config`` imports ``simulator`` and ``sonar`` for their dataclasses, so the check
they all use cannot live in ``config`` without an import cycle.
"""
from __future__ import annotations

import math
from dataclasses import fields
from typing import Any


def is_finite_number(v: Any) -> bool:
    """An int or float (not a bool) that is neither NaN nor infinite."""
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def require_finite_fields(obj: Any) -> None:
    """Raise ``ValueError`` naming the first field of dataclass ``obj`` that is not a finite number."""
    for f in fields(obj):
        v = getattr(obj, f.name)
        if not is_finite_number(v):
            raise ValueError(f"{f.name}: expected a finite number, got {v!r}")
