"""Do the wall-following states see what the reinforcement needs? (issue: the SOM inputs checked)

For readings of the scripted wall-following wanderer (``core/sonar_dataset.py``) in the training and the
test map, under the simulator's current sonar model, each reading has a reinforcement class from the
task's own rule: ok, too close (a front/right sonar < d_min) or too far (every right sonar > d_max). A
state that mixes classes cannot tell the learner whether its action was right. Printed per encoder
layout: states used, the conditional entropy H(class | state) in bits (0 = the state decides the class)
and the share of readings in states whose majority class differs from the reading's own.

    .venv/bin/python scripts/som_input_check.py [--steps 20000]

The shipped layout is compared with other clip ranges and sonar groups, each trained the same way
(``rlga train-som`` recipe: 30,000 readings of the training map, seed 0).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as rlga_ros does (CPU figures on shared cores)
import numpy as np  # noqa: E402

from rlga_ros.core.config import WallFollowingParams  # noqa: E402
from rlga_ros.core.learning import resolve_som  # noqa: E402
from rlga_ros.core.maps import load_map  # noqa: E402
from rlga_ros.core.som import StateEncoder, train_encoder  # noqa: E402
from rlga_ros.core.sonar import SonarConfig  # noqa: E402
from rlga_ros.core.sonar_dataset import ENCODER_PRESETS, wander_readings  # noqa: E402

LAYOUTS = {
    "shipped (front 14,15,0,1; right 10-13; clip 1.2 m)": None,
    "clip 0.9 m": {"clip_range": 0.9},
    "clip 2.0 m": {"clip_range": 2.0},
    "right 9-13": {"right_sonars": (9, 10, 11, 12, 13)},
    "front 13-2": {"front_sonars": (13, 14, 15, 0, 1, 2)},
    "inverse transform": {"transform": "inverse"},
    "first layers 8x8": {"first_shape": (8, 8)},
}


def classes(r: np.ndarray, p: WallFollowingParams) -> np.ndarray:
    close = r[:, list(p.close_sonars)].min(axis=1) < p.d_min
    far = r[:, list(p.side_sonars)].min(axis=1) > p.d_max
    return np.where(close, 1, np.where(far, 2, 0))


def score(enc: StateEncoder, r: np.ndarray, c: np.ndarray) -> tuple[int, float, float]:
    s = np.array([enc.encode(x) for x in r])
    h, wrong = 0.0, 0
    for st in np.unique(s):
        cs = c[s == st]
        counts = np.bincount(cs, minlength=3)
        p = counts[counts > 0] / len(cs)
        h += len(cs) / len(c) * float(-(p * np.log2(p)).sum())
        wrong += len(cs) - counts.max()
    return len(np.unique(s)), h, wrong / len(c)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args()
    t0, c0 = time.perf_counter(), time.process_time()
    p = WallFollowingParams()
    sonar = {"sonar": SonarConfig()}
    data = {m: wander_readings(load_map(m), args.steps, 5, sim_kwargs=sonar) for m in ("training", "test")}
    train = wander_readings(load_map("training"), 30000, 0)
    print(
        "| layout | states used (training / test) | H(class | state) bits, training / test | "
        "readings against their state's majority, training / test |\n|---|---|---|---|"
    )
    base_h = {
        m: float(-sum(q * math.log2(q) for q in np.bincount(classes(r, p), minlength=3) / len(r) if q > 0))
        for m, r in data.items()
    }
    for name, change in LAYOUTS.items():
        enc = (
            StateEncoder.load(resolve_som("wall_following"))
            if change is None
            else train_encoder(train, dataclasses.replace(ENCODER_PRESETS["wall_following"], **change))
        )
        res = {m: score(enc, r, classes(r, p)) for m, r in data.items()}
        print(
            f"| {name} | {res['training'][0]} / {res['test'][0]} | {res['training'][1]:.3f} / "
            f"{res['test'][1]:.3f} | {100 * res['training'][2]:.1f} % / {100 * res['test'][2]:.1f} % |"
        )
    print(
        f"\nH(class) without states: training {base_h['training']:.3f}, test {base_h['test']:.3f} bits; "
        f"{time.perf_counter() - t0:.0f} s wall, {time.process_time() - c0:.0f} s CPU"
    )


if __name__ == "__main__":
    main()
