"""What a map at the caps costs (config/maps/README.md quotes this): parse time, sonar step, float32 error.

.venv/bin/python scripts/measure_map_caps.py
"""

from __future__ import annotations

import math
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as rlga_ros does (CPU figures on shared cores)
import numpy as np  # noqa: E402

from rlga_ros.core.maps import MAX_COORD, MAX_SEGMENTS, parse_map  # noqa: E402
from rlga_ros.core.sonar import SonarConfig, SonarRing  # noqa: E402


def ring_map(n: int, radius: float) -> str:
    pts = [
        [round(radius * math.cos(2 * math.pi * i / n), 4), round(radius * math.sin(2 * math.pi * i / n), 4)]
        for i in range(n)
    ]
    return f"format: rlga_map/1\nname: ring\nwalls:\n  - points: {pts}\n    closed: true\nstarts:\n  - [0.0, 0.0, 0]\n"


def main() -> None:
    for n in (12, 1000, MAX_SEGMENTS):
        text = ring_map(n, 0.9 * MAX_COORD)
        c, t = time.process_time(), time.perf_counter()
        m = parse_map(text, "ring.yaml")
        parse_cpu, parse_wall = time.process_time() - c, time.perf_counter() - t
        ring = SonarRing(m.segments, SonarConfig())
        rng = np.random.default_rng(0)
        reps = 200 if n <= 1000 else 20
        c = time.process_time()
        for _ in range(reps):
            ring.measure_xyt(0.0, 0.0, 0.0, rng)
        sonar_ms = (time.process_time() - c) / reps * 1e3
        print(
            f"{n:6d} segments ({len(text) / 1024:.0f} KiB): parse {parse_cpu:.2f} s CPU ({parse_wall:.2f} s wall), "
            f"sonar ring {sonar_ms:.2f} ms CPU per step"
        )
    for coord in (10.0, MAX_COORD, 1e6, 1e9):
        step = np.spacing(np.float32(coord))
        print(f"float32 spacing at |x| = {coord:g} m: {float(step):.2g} m")


if __name__ == "__main__":
    main()
