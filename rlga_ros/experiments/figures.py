"""Tables and figures of the experiments: Table I in Markdown, Fig. 4 (learning times), the χ plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .runs import STRATEGIES


def _f(x, fmt="{:.1f}"):
    return "–" if x is None else fmt.format(x)


def table1_markdown(agg: dict) -> str:
    b = agg["budget_minutes"]
    lines = [
        f"| strategy | n | converged ≤ {b:g} min | mean ± σ (min, converged) | median (converged) | "
        f"median (all, censored at {b:g}) | not converged | converged policies proper in fresh runs |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for k, s in agg["strategies"].items():
        ms = f"{s['mean_min']:.1f} ± {s['sd_min']:.1f}" if s["sd_min"] is not None else _f(s["mean_min"])
        med_all = _f(s["median_censored_min"]) if s["median_censored_min"] is not None else f"> {b:g}"
        lines.append(
            f"| {k} | {s['n']} | {s['converged']}/{s['n']} | {ms} | {_f(s['median_min'])} | {med_all} | "
            f"{s['not_converged']} | {s['rejudged_proper']}/{s['rejudged']} |"
        )
    if "reactive" in agg:
        r = agg["reactive"]
        lines.append(
            f"| reactive wall follower (hand-coded, nothing learnt) | {r['n']} | passes the check in "
            f"{r['certified']}/{r['n']} | – | – | – | – | {r['fresh_proper']}/{r['fresh_runs']} |"
        )
    lines += ["", "| a | b | Mann–Whitney U | z | p (two-sided) | log-rank χ² | p |", "|---|---|---|---|---|---|---|"]
    for t in agg["tests"]:
        mw, lr = t["mann_whitney"], t["log_rank"]
        lines.append(
            f"| {t['a']} | {t['b']} | {_f(mw['U'])} | {_f(mw['z'], '{:.2f}')} | {_f(mw['p'], '{:.3f}')} | "
            f"{lr['chi2']:.2f} | {lr['p']:.3f} |"
        )
    return "\n".join(lines) + "\n"


def _plt():
    from ..plotting import _plt as p

    return p()


def plot_fig4(rows: list[dict], budget: float, path: Path) -> Path:
    """Fig. 4: histogram of learning times per strategy (10-min bins; non-converged runs in a '>budget' bar),
    plus a box plot of the converged times."""
    plt = _plt()
    labels = [k for k in STRATEGIES if any(r["label"] == k for r in rows)]
    fig, axes = plt.subplots(1, len(labels) + 1, figsize=(3.2 * (len(labels) + 1), 3.0), sharey=False)
    bins = np.arange(0, budget + 10, 10)
    for ax, k in zip(axes, labels):
        rs = [r for r in rows if r["label"] == k]
        conv = [r["minutes"] for r in rs if r["converged"]]
        ax.hist(conv, bins=bins, color="tab:blue")
        ax.bar(budget + 10, len(rs) - len(conv), width=9, color="tab:red", label="not converged")
        ax.set_title(f"{k} ({len(conv)}/{len(rs)})", fontsize=9)
        ax.set_xlabel("learning time [min]", fontsize=8)
        ax.set_xlim(0, budget + 16)
        ax.tick_params(labelsize=7)
    axes[0].set_ylabel("runs", fontsize=8)
    axes[0].legend(fontsize=7)
    data = [[r["minutes"] for r in rows if r["label"] == k and r["converged"]] or [np.nan] for k in labels]
    axes[-1].boxplot(data, tick_labels=[k.replace("-", "\n") for k in labels])
    axes[-1].set_title("converged runs", fontsize=9)
    axes[-1].tick_params(labelsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_chi(rows: list[dict], radii: dict, path: Path) -> Path:
    plt = _plt()
    labels = [k for k in radii]
    fig, axes = plt.subplots(len(labels), 1, figsize=(8, 1.8 * len(labels)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, k in zip(axes, labels):
        chis = np.array([r["chi"] for r in rows if r["label"] == k and r["converged"]])
        if len(chis):
            for c in chis:
                ax.plot(c, lw=0.5, color="gray", alpha=0.6)
            ax.plot(chis.mean(axis=0), lw=1.2, color="tab:blue")
        ax.set_title(f"{k}: {len(chis)} converged policies, radius {_f(radii[k], '{:.3f}')}", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[-1].set_xlabel("state", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
