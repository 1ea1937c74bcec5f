"""Ranges of the ``rlga`` command-line numbers, checked after parsing (one table, every sub-command).

Why a table and not argparse ``type=`` functions: the parser lines stay as they are, and a new option
gets its range by adding one row. A value outside its range is a :class:`~rlga_ros.core.errors.UsageError`
(one line, exit code 2), never a run with a silently wrong meaning (``rlga evaluate --steps -5`` used to
report PROPER after zero steps).
"""

from __future__ import annotations

import math
from typing import Any

from .core.errors import UsageError

SEED_MAX = 2**63 - 1
LEARN_LIKE = ("learn", "demo")

#: (sub-commands, option dest) -> (lo, hi); inclusive; None = unbounded on that side
RANGES: dict[tuple[tuple[str, ...], str], tuple[float | None, float | None]] = {
    (LEARN_LIKE, "seed"): (0, SEED_MAX),
    (LEARN_LIKE + ("seeds",), "budget_minutes"): (1e-3, 1e6),
    (LEARN_LIKE, "domain_id"): (0, 232),
    (("evaluate", "baseline-reactive"), "steps"): (1, 10**7),
    (("evaluate", "baseline-reactive"), "seeds"): (1, 100_000),
    (("evaluate", "baseline-reactive"), "salt"): (0, SEED_MAX),
    (("evaluate",), "start"): (0, 1000),
    (("evaluate",), "seed"): (0, SEED_MAX),
    (("train-som",), "steps"): (1, 10**7),
    (("train-som",), "states"): (2, 100_000),
    (("train-som",), "seed"): (0, SEED_MAX),
    (("bench",), "steps"): (1, 10**7),
    (("bench",), "loop_steps"): (1, 10**7),
    (("seeds",), "rejudge"): (0, 1000),
    (("seeds",), "jobs"): (1, 256),
}


def check(args: Any) -> None:
    """UsageError naming the first option of ``args`` (an argparse namespace) outside its range."""
    cmd = getattr(args, "cmd", None)
    for (cmds, dest), (lo, hi) in RANGES.items():
        if cmd not in cmds:
            continue
        v = getattr(args, dest, None)
        if v is None or isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        option = "--" + dest.replace("_", "-")
        if isinstance(v, float) and not math.isfinite(v):
            raise UsageError(f"{option}: must be a finite number, got {v}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            shown = (
                v
                if abs(v) < 10**30
                else (f"an integer of {len(str(abs(v)))} digits" if isinstance(v, int) else f"{v:.3g}")
            )
            raise UsageError(f"{option}: must be in [{lo}, {hi}], got {shown}")
