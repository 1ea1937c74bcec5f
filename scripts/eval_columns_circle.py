"""Can the columns of ``eval_office`` be followed at all? An open-loop constant turn says yes.

    .venv/bin/python scripts/eval_columns_circle.py [--radius 1.0] [--seeds 10]

Drives a constant angular speed ``-v / radius`` (mapped onto the five actions by error diffusion, as
the reactive controller does) from the two column starts of ``eval_office`` (5 and 6, centre 0.99 m
from the column's centre) and judges it with :func:`rlga_ros.core.assessment.assess` (same judge,
same fresh seeds as ``rlga baseline-reactive``). If it is proper, a failure there is the controller's,
not the map's (docs/LEARNING.md, "Evaluation maps and the reactive baseline").
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as rlga_ros does (CPU figures on shared cores)
import numpy as np  # noqa: E402

from rlga_ros.core.assessment import assess, reactive_config  # noqa: E402
from rlga_ros.core.learning import resolve_som  # noqa: E402
from rlga_ros.core.som import StateEncoder  # noqa: E402


class ConstantTurn:
    """A callable policy: always the same wanted angular speed, error-diffused onto the action set."""

    def __init__(self, w: float, speeds=(0.6, 0.3, 0.0, -0.3, -0.6)):
        self.w, self.speeds, self.carry = w, np.asarray(speeds), 0.0

    def reset(self) -> None:
        self.carry = 0.0

    def __call__(self, obs) -> int:
        w = self.w + self.carry
        a = int(np.argmin(np.abs(self.speeds - w)))
        self.carry = w - self.speeds[a]
        return a


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radius", type=float, default=1.0)
    ap.add_argument("--seeds", type=int, default=10)
    a = ap.parse_args()
    cfg = reactive_config()
    res = assess(
        ConstantTurn(-cfg.robot.linear_speed / a.radius),
        ["eval_office"],
        encoder=StateEncoder.load(resolve_som(cfg.som)),
        cfg=cfg,
        starts=[5, 6],
        seeds=a.seeds,
        label=f"constant turn, radius {a.radius:g} m",
    )
    print(res.table())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
