#!/usr/bin/env python3
"""Audit of the RL-GA's χ (docs/LEARNING.md, "Markov filter"): every χ the reference learner computes in
``rlga learn --seed S --budget-minutes 60``, for each seed; prints how many χ calls saw an open trajectory
(Σstarts − Σends ≠ 0 once the virtual end, if any, is counted), how many left fewer active states than
visited ones (a collapse: a state never seen left absorbing χ), and max |D/ΣD − LU| on the balanced ones.

    .venv/bin/python scripts/chi_audit.py 1..12                               # the default (virtual end)
    .venv/bin/python scripts/chi_audit.py 1..12 rlga.markov_virtual_end=false # the behaviour before
"""

from __future__ import annotations

import os
import sys
import tempfile

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: single-threaded CPU figures

import numpy as np  # noqa: E402

from rlga_ros import cli  # noqa: E402
from rlga_ros.core import markov  # noqa: E402


def main() -> None:
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    spec = sys.argv[1]
    lo, _, hi = spec.partition("..")
    seeds = range(int(lo), int(hi) + 1) if hi else [int(x) for x in spec.split(",")]
    sets = sum((["--set", kv] for kv in sys.argv[2:]), [])
    orig = markov.TransitionModel.active_states
    rows: list[tuple] = []
    seed = [0]

    def audited(self, threshold=1e-6, relative=0.0, open_end=None):
        mask = orig(self, threshold, relative, open_end)
        seen = (self.visits > 0) | (self.starts > 0)
        d = self.balanced_flow(open_end)
        diff = np.nan if d is None else float(np.abs(d / d.sum() - self.steady_vector_solve(open_end)).max())
        rows.append((seed[0], self.starts.sum() - self._ends(open_end).sum(), int(seen.sum()), int(mask.sum()), diff))
        return mask

    markov.TransitionModel.active_states = audited
    with tempfile.TemporaryDirectory(prefix="chi_audit_") as out:
        for seed[0] in seeds:
            try:
                cli.main(["learn", "--seed", str(seed[0]), "--budget-minutes", "60", "--out", out, "--overwrite",
                          "--no-plot", *sets])  # fmt: skip
            except SystemExit:
                pass
    a = np.array(rows, dtype=float)
    coll = a[:, 3] < a[:, 2]
    diffs = a[np.isfinite(a[:, 4]), 4]
    print(
        f"seeds {spec} {sys.argv[2:]}: χ calls {len(a)}, with an open trajectory {int((a[:, 1] != 0).sum())}, "
        f"collapsed (active < visited) {int(coll.sum())} in {len(set(a[coll, 0].astype(int)))} seeds; "
        f"max |D/ΣD − LU| on the balanced ones {diffs.max() if len(diffs) else None}"
    )
    for r in a[coll]:
        print(f"  seed {int(r[0])}: visited {int(r[2])}, active {int(r[3])}")


if __name__ == "__main__":
    main()
