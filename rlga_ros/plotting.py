"""Figures: the greedy policy's trajectory with sonar hits (paper Figs. 5, 6, 9) and learning curves.

matplotlib is an extra (``pip install rlga_ros[plots]``); it is imported only when a figure is drawn,
with the non-interactive Agg backend so plotting works on a headless machine.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .core.maps import WorldMap
from .core.simulator import RobotConfig


def _plt():
    try:
        import matplotlib
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise RuntimeError("plots need matplotlib: pip install 'rlga_ros[plots]'") from e
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def sonar_hits(
    poses: np.ndarray, ranges: np.ndarray, max_range: float, mount_radius: float = 0.24, n: int = 16
) -> np.ndarray:
    """World (x, y) of every sonar echo shorter than ``max_range`` (the small dots of the paper's figures)."""
    ang = np.arange(n) * (2 * np.pi / n)
    th = poses[:, 2:3] + ang[None, :]
    d = ranges + mount_radius
    x = poses[:, 0:1] + d * np.cos(th)
    y = poses[:, 1:2] + d * np.sin(th)
    keep = ranges < max_range - 1e-6
    return np.stack([x[keep], y[keep]], axis=1)


def plot_trajectory(
    world: WorldMap,
    poses: np.ndarray,
    path: str | Path,
    ranges: np.ndarray | None = None,
    title: str = "",
    max_range: float = 6.5,
    failed_at: int | None = None,
) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 6))
    for x1, y1, x2, y2 in world.segments:
        ax.plot([x1, x2], [y1, y2], color="black", lw=2)
    if ranges is not None and len(ranges):
        hits = sonar_hits(poses, ranges, max_range)
        ax.scatter(hits[:, 0], hits[:, 1], s=0.5, color="tab:orange", alpha=0.3, label="sonar echoes")
    xy = poses[:, :2].astype(float)
    jumps = np.flatnonzero(np.hypot(*np.diff(xy, axis=0).T) > 0.5) + 1  # teleports between episodes
    xy = np.insert(xy, jumps, np.nan, axis=0)
    ax.plot(xy[:, 0], xy[:, 1], color="tab:blue", lw=1, label="robot centre")
    ax.plot(poses[0, 0], poses[0, 1], "go", label="start")
    if failed_at is not None and 0 <= failed_at < len(poses):
        ax.plot(poses[failed_at, 0], poses[failed_at, 1], "rx", ms=10, label="control failed")
    if world.door is not None:
        ax.plot(*world.door.center, "m+", ms=12, label="door")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_negatives(series: dict[str, np.ndarray], path: str | Path, window_minutes: float = 4.7) -> Path:
    """Negative reinforcements per window during learning (paper Fig. 7)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, counts in series.items():
        t = (np.arange(len(counts)) + 1) * window_minutes
        ax.plot(t, counts, marker="o", ms=3, label=label)
    ax.set_xlabel("learning time [min]")
    ax.set_ylabel(f"negative reinforcements per {window_minutes} min")
    ax.legend()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_learning_curve(
    runs: list[dict],
    path: str | Path,
    period: float = RobotConfig.control_period,
    window_minutes: float = 4.7,
    title: str = "",
) -> Path:
    """The learning curve of one or more runs against robot minutes, three panels sharing the x axis:

    1. negative reinforcements per ``window_minutes`` of robot time (the paper's Fig. 7 measure);
    2. the convergence checks: proper steps of the greedy policy in the test map (a filled marker = the
       check that converged; the dashed line = the steps a check needs);
    3. RL-GA's local problems and GA generations so far (``timeline``; TTD has neither).

    Each run is a dict with ``label``, ``negatives`` (counts per window), ``checks`` (``minutes``,
    ``proper_steps``, ``converged`` each), ``timeline`` (``[robot_steps, local_problems, generations]``),
    ``check_steps`` (steps a check needs) and ``converged``/``minutes``.
    """
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, run in enumerate(runs):
        col = colors[k % len(colors)]
        label = run.get("label", "")
        neg = np.asarray(run.get("negatives", []), dtype=float)
        if len(neg):
            end = run.get("minutes") or len(neg) * window_minutes
            t = np.minimum((np.arange(len(neg)) + 1) * window_minutes, end)
            full = len(neg) if end >= len(neg) * window_minutes - 1e-9 else len(neg) - 1
            axes[0].plot(t[:full], neg[:full], marker="o", ms=3, lw=1, color=col, label=label)
            if full < len(neg):  # the last window is shorter than the others: an open marker
                axes[0].plot(
                    t[full - 1 :] if full else t[full:], neg[full - 1 :] if full else neg[full:], ":", color=col, lw=1
                )
                axes[0].plot(
                    t[-1:], neg[-1:], "o", ms=5, mfc="none", color=col, label="last, partial window" if k == 0 else None
                )
        checks = run.get("checks", [])
        if checks:
            m = [c["minutes"] for c in checks]
            axes[1].plot(m, [c["proper_steps"] for c in checks], marker=".", lw=0.8, color=col, label=label)
            conv = [c for c in checks if c["converged"]]
            if conv:
                axes[1].plot([c["minutes"] for c in conv], [c["proper_steps"] for c in conv], "o", ms=8, color=col)
        tl = np.asarray(run.get("timeline", []), dtype=float).reshape(-1, 3)
        if len(tl):
            end = run.get("minutes", tl[-1, 0] * period / 60.0)
            mins = np.r_[0.0, tl[:, 0] * period / 60.0, end]
            axes[2].step(
                mins,
                np.r_[0, tl[:, 1], tl[-1, 1]],
                where="post",
                color=col,
                lw=1,
                label=f"{label} local problems".strip(),
            )
            axes[2].step(
                mins,
                np.r_[0, tl[:, 2], tl[-1, 2]],
                where="post",
                color=col,
                lw=1,
                ls="--",
                label=f"{label} GA generations".strip(),
            )
    need = max((r.get("check_steps", 0) for r in runs), default=0)
    if need:
        axes[1].axhline(need, color="0.5", ls="--", lw=0.8)
    axes[0].set_ylabel(f"negatives / {window_minutes:g} min")
    axes[1].set_ylabel("proper steps\n(convergence checks)")
    axes[2].set_ylabel("count so far")
    axes[2].set_xlabel("learning time [robot minutes]")
    if not any(len(r.get("timeline", [])) for r in runs):
        axes[2].text(
            0.5,
            0.5,
            "no local problems / GA generations (TTD)",
            transform=axes[2].transAxes,
            ha="center",
            va="center",
            color="0.4",
        )
    for ax in axes:
        ax.grid(alpha=0.3)
    for i, ax in enumerate(axes):
        handles, labels = ax.get_legend_handles_labels()
        if not handles or (len(runs) > 8 and i > 0):  # many seeds: the first panel's legend names them
            continue
        ax.legend(
            fontsize=6 if len(runs) > 8 else 7, loc="best", ncol=4 if len(runs) > 8 else (2 if len(runs) > 3 else 1)
        )
    fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def curve_of(
    metrics: dict,
    flags,
    period: float = RobotConfig.control_period,
    check_steps: int = 0,
    label: str = "",
    window_minutes: float = 4.7,
) -> dict:
    """A :func:`plot_learning_curve` run from a ``metrics.json`` dict and the per-step negative flags."""
    from .core.session import negatives_per_window

    return {
        "label": label,
        "negatives": negatives_per_window(flags, period, window_minutes).tolist(),
        "checks": metrics.get("checks", []),
        "timeline": metrics.get("timeline", []),
        "minutes": metrics.get("learning_minutes"),
        "converged": metrics.get("converged"),
        "check_steps": check_steps,
    }


def plot_run_curve(
    out: str | Path, metrics: dict, flags, period: float, check_steps: int, title: str, window_minutes: float = 4.7
) -> Path:
    """``out/learning_curve.png`` of one learning run (``metrics.json`` dict + per-step negative flags):
    what ``rlga learn``, ``rlga demo`` and the learner node leave beside the artefacts."""
    verdict = (
        f"converged after {metrics['learning_minutes']:.1f} robot-min"
        if metrics.get("converged")
        else f"not converged in {metrics.get('learning_minutes', 0):.1f} robot-min"
    )
    return plot_learning_curve(
        [curve_of(metrics, flags, period, check_steps, window_minutes=window_minutes)],
        Path(out) / "learning_curve.png",
        period,
        window_minutes,
        title=f"{title}: {verdict}",
    )


def plot_eval_run(out: str | Path, world: WorldMap, res, title: str) -> Path:
    """``out/trajectory_test.png``: a recorded greedy run ``res`` (an EvalResult) in ``world``, written
    atomically (temporary file + rename), with its proper steps in the title."""
    import os
    import secrets

    out = Path(out)
    tmp = out / f".trajectory_test.png.{secrets.token_hex(4)}.tmp.png"
    try:
        plot_trajectory(
            world,
            res.poses,
            tmp,
            res.ranges,
            title=f"{title} ({res.proper_steps} proper steps)",
            failed_at=res.proper_steps if res.failed else None,
        )
        os.replace(tmp, out / "trajectory_test.png")
    finally:
        tmp.unlink(missing_ok=True)
    return out / "trajectory_test.png"
