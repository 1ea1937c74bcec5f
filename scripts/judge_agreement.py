#!/usr/bin/env python3
"""Do the two judge backends judge the same policies alike? (issue 12, docs/PERFORMANCE.md)

Takes saved learning rows (JSON files with a ``policy`` list: ``rlga compare --out`` or ``rlga
experiment --out DIR`` rows), and judges every policy in ``--seeds`` fresh 10-minute runs from every start
of ``--map`` twice: on the pymunk reference (``convergence.rollouts=pymunk``) and in the compiled kernels
(``compiled``), with the same run seeds (the noise *streams* differ by design). Prints per-policy proper
counts, the pooled proper fractions with Wilson intervals, an exact two-sided sign test on the per-policy
differences, and the CPU seconds of each backend.

    .venv/bin/python scripts/judge_agreement.py 'runs/compare-rollouts/ref-seed*.json' --seeds 3
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as rlga_ros does (CPU figures on shared cores)
import numpy as np  # noqa: E402


def sign_test(pos: int, neg: int) -> float:
    """Exact two-sided sign test p for ``pos`` positive and ``neg`` negative differences (ties dropped)."""
    n = pos + neg
    if n == 0:
        return 1.0
    k = min(pos, neg)
    return min(1.0, 2.0 * sum(math.comb(n, i) for i in range(k + 1)) / 2**n)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rows", nargs="+", help="row JSON files or glob patterns")
    ap.add_argument("--map", default="test")
    ap.add_argument("--seeds", type=int, default=3, help="fresh runs per start pose and backend")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--salt", type=int, default=12, help="selects the fresh run seeds (assessment salt)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    from rlga_ros.core.assessment import assess, reactive_config, wilson
    from rlga_ros.core.learning import resolve_som
    from rlga_ros.core.som import StateEncoder

    files = sorted({f for p in a.rows for f in glob.glob(p)})
    if not files:
        raise SystemExit(f"judge_agreement: no row files match {a.rows}")
    cfg = reactive_config()
    enc = StateEncoder.load(resolve_som(cfg.som))
    per, cpu = [], {"pymunk": 0.0, "compiled": 0.0}
    for f in files:
        row = json.loads(open(f).read())
        policy = np.asarray(row["policy"], dtype=np.int64)
        ks = {}
        for b in ("pymunk", "compiled"):
            c0 = time.process_time()
            res = assess(policy, [a.map], encoder=enc, cfg=cfg, seeds=a.seeds, steps=a.steps, salt=a.salt, rollouts=b)
            cpu[b] += time.process_time() - c0
            ks[b] = (res.total().k, res.total().n, sum(r.proper_steps for r in res.runs))
        per.append({"file": f, "converged": row.get("converged"), **{b: list(v) for b, v in ks.items()}})
        print(
            f"{f}: pymunk {ks['pymunk'][0]}/{ks['pymunk'][1]}, compiled {ks['compiled'][0]}/{ks['compiled'][1]}",
            flush=True,
        )
    out = {
        "map": a.map,
        "seeds_per_start": a.seeds,
        "steps": a.steps,
        "salt": a.salt,
        "policies": per,
        "cpu_seconds": cpu,
    }
    for b in ("pymunk", "compiled"):
        k, n = sum(p[b][0] for p in per), sum(p[b][1] for p in per)
        out[b] = {
            "proper": k,
            "runs": n,
            "fraction": k / n,
            "wilson95": wilson(k, n),
            "mean_proper_steps": sum(p[b][2] for p in per) / n,
        }
    diff = [p["compiled"][0] - p["pymunk"][0] for p in per]
    pos, neg = sum(d > 0 for d in diff), sum(d < 0 for d in diff)
    fp = np.array([p["pymunk"][0] for p in per], float)
    fc = np.array([p["compiled"][0] for p in per], float)
    out["sign_test"] = {
        "compiled_more": pos,
        "pymunk_more": neg,
        "ties": len(diff) - pos - neg,
        "p": sign_test(pos, neg),
    }
    out["correlation"] = float(np.corrcoef(fp, fc)[0, 1]) if fp.std() > 0 and fc.std() > 0 else None
    print(f"\n{len(per)} policies × {a.seeds} fresh runs per start of {a.map!r} per backend")
    for b in ("pymunk", "compiled"):
        o = out[b]
        print(
            f"  {b:<9} proper {o['proper']}/{o['runs']} = {o['fraction']:.3f} "
            f"(95 % {o['wilson95'][0]:.3f}–{o['wilson95'][1]:.3f}), mean proper steps {o['mean_proper_steps']:.0f}, "
            f"{cpu[b]:.1f} s CPU"
        )
    s = out["sign_test"]
    print(
        f"  per policy: compiled more proper in {s['compiled_more']}, pymunk in {s['pymunk_more']}, "
        f"ties {s['ties']}; sign test p = {s['p']:.3g}; correlation of per-policy counts "
        f"{out['correlation'] if out['correlation'] is None else round(out['correlation'], 3)}"
    )
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
