#!/usr/bin/env python3
"""The four evaluation maps pooled, from `rlga compare --maps ...,eval_corners,eval_corridors,eval_curved,eval_office`
rows directory (docs/LEARNING.md, "Learning in several maps"): per variant, the certified policies' fresh
proper runs on the four maps together (Wilson 95 %), all final policies' pooled fraction, and Mann–Whitney
against REF on the per-seed pooled fractions (all final policies; certified only).

    .venv/bin/python scripts/compare_eval_pooled.py DIR REF
"""

import collections
import glob
import json
import sys

from rlga_ros.core.assessment import wilson
from rlga_ros.experiments.stats import mann_whitney

d, ref = sys.argv[1], sys.argv[2]  # rows directory, reference variant
EV = ["eval_corners", "eval_corridors", "eval_curved", "eval_office"]
rows = collections.defaultdict(list)
for f in glob.glob(d + "/*-seed*.json"):
    r = json.load(open(f))
    rows[r["label"]].append(r)


def frac(r, maps):
    k = sum(x for m in maps for st in r["fresh"][m] for x in st)
    n = sum(len(st) for m in maps for st in r["fresh"][m])
    return k, n


for lab, rs in sorted(rows.items()):
    conv = [r for r in rs if r["converged"]]
    k = sum(frac(r, EV)[0] for r in conv)
    n = sum(frac(r, EV)[1] for r in conv)
    allf = [frac(r, EV)[0] / frac(r, EV)[1] for r in rs]
    ka = sum(frac(r, EV)[0] for r in rs)
    na = sum(frac(r, EV)[1] for r in rs)
    line = f"{lab:11s} certified {len(conv):2d}: eval pooled {k}/{n}"
    if n:
        line += f" = {k / n:.2f} ({wilson(k, n)[0]:.2f}-{wilson(k, n)[1]:.2f})"
    line += f"; all 30 finals: {ka}/{na} = {ka / na:.2f}"
    if lab != ref:
        refr = rows[ref]
        p_all = mann_whitney(allf, [frac(r, EV)[0] / frac(r, EV)[1] for r in refr])["p"]
        refc = [r for r in refr if r["converged"]]
        p_c = (
            mann_whitney(
                [frac(r, EV)[0] / frac(r, EV)[1] for r in conv], [frac(r, EV)[0] / frac(r, EV)[1] for r in refc]
            )["p"]
            if conv and refc
            else None
        )
        line += f"; MWU vs {ref}: all finals p={p_all:.3g}, certified only p={p_c if p_c is None else round(p_c, 3)}"
    print(line)
