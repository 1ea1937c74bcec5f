"""Pool the cached rows of several `rlga compare --out` directories over a range of seeds and print
`rlga compare`'s table (the same counts and tests: Fisher / log-rank / fresh Mann–Whitney against the
first label), the certified policies' fresh runs per start and how many of them pass >= 90 %, and per
label the mean fresh proper fraction of all final policies (certified or not: what the fresh Mann–Whitney
compares) and the learning CPU a run. Why: a screen, a 30-seed run and a
confirmation live in separate directories, and a claim such as "over every seed the screen did not see"
needs their rows together, recomputed, not summed by hand.

    .venv/bin/python scripts/pool_compare_rows.py --seeds 11..60 --labels base,lam08 \
        /work/runs/replay/compare /work/runs/replay/confirm
    # across learners: LABEL@ALGO picks the rows of one learner (the RL-GA against TTD, say)
    .venv/bin/python scripts/pool_compare_rows.py --seeds 1..30 --labels base@ttd,lam08@rlga \
        /work/runs/replay/ttd /work/runs/replay/compare
"""

from __future__ import annotations

import argparse
import glob
import json
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as rlga_ros does (CPU figures on shared cores)

from rlga_ros.compare import _fresh_fraction, format_table, summarise  # noqa: E402
from rlga_ros.seeds import parse_range  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+", help="rlga compare --out directories")
    ap.add_argument("--seeds", required=True, help="'A..B' or 'a,b,c'")
    ap.add_argument(
        "--labels",
        required=True,
        help="variant labels, comma separated, LABEL or LABEL@ALGO; the first is the reference",
    )
    ap.add_argument("--budget-minutes", type=float, default=120.0)
    ap.add_argument("--maps", default="test")
    ap.add_argument("--algo", default=None, help="only rows of this learner (rlga, ttd) where a label names none")
    a = ap.parse_args()
    seeds, maps = set(parse_range(a.seeds)), a.maps.split(",")
    labels = a.labels.split(",")
    want = {lab: (lab.partition("@")[0], lab.partition("@")[2] or a.algo) for lab in labels}
    rows = {}
    for d in a.dirs:
        for f in sorted(glob.glob(os.path.join(d, "*-seed*.json"))):
            with open(f) as fh:
                r = json.load(fh)
            if r["seed"] not in seeds:
                continue
            for lab, (name, algo) in want.items():
                if r["label"] == name and (algo is None or r["algo"] == algo):
                    if (lab, r["seed"]) in rows and rows[(lab, r["seed"])]["job"] != r["job"]:
                        raise SystemExit(f"{f}: another job for {lab} seed {r['seed']} than a row already read")
                    rows[(lab, r["seed"])] = dict(r, label=lab)
    missing = sorted((lab, s) for lab in labels for s in seeds if (lab, s) not in rows)
    if missing:
        raise SystemExit(f"no row for {len(missing)} (label, seed) pairs, e.g. {missing[:3]}")
    print(f"{len(rows)} rows, seeds {a.seeds}, from {', '.join(a.dirs)}")
    summary = summarise(list(rows.values()), labels, a.budget_minutes, maps)
    print(format_table(summary, a.budget_minutes, maps))
    for lab in labels:  # the certified policies' fresh runs per start, and how many pass >= 90 % of theirs
        conv = [r for (k, _), r in rows.items() if k == lab and r["converged"]]
        for m in maps:
            f = summary[lab]["fresh"][m]
            high = sum(_fresh_fraction(r, m) >= 0.9 for r in conv)
            print(
                f"{lab} {m}: per start {', '.join(map(str, f['per_start']))} of {f['per_start_runs']}; "
                f"certified policies >= 90 %: {high}/{len(conv)}"
            )
    for lab in labels:  # what the table leaves out: every final policy's fresh runs, learning CPU
        rs = [r for (k, _), r in rows.items() if k == lab]
        fresh = ", ".join(f"{m} {sum(_fresh_fraction(r, m) for r in rs) / len(rs):.3f}" for m in maps)
        cpu = sum(r.get("learn_cpu_seconds", float("nan")) for r in rs) / len(rs)  # rows of before lack it
        print(
            f"{lab}: mean fresh proper fraction of all {len(rs)} final policies: {fresh}; "
            f"learning {cpu:.2f} s CPU a run"
        )


if __name__ == "__main__":
    main()
