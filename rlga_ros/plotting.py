"""Figures: the greedy policy's trajectory with sonar hits (paper Figs. 5, 6, 9) and learning curves.

matplotlib is an extra (``pip install rlga_ros[plots]``); it is imported only when a figure is drawn,
with the non-interactive Agg backend so plotting works on a headless machine.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .core.maps import WorldMap


def _plt():
    try:
        import matplotlib
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise RuntimeError("plots need matplotlib: pip install 'rlga_ros[plots]'") from e
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def sonar_hits(poses: np.ndarray, ranges: np.ndarray, max_range: float, mount_radius: float = 0.24,
               n: int = 16) -> np.ndarray:
    """World (x, y) of every sonar echo shorter than ``max_range`` (the small dots of the paper's figures)."""
    ang = np.arange(n) * (2 * np.pi / n)
    th = poses[:, 2:3] + ang[None, :]
    d = ranges + mount_radius
    x = poses[:, 0:1] + d * np.cos(th)
    y = poses[:, 1:2] + d * np.sin(th)
    keep = ranges < max_range - 1e-6
    return np.stack([x[keep], y[keep]], axis=1)


def plot_trajectory(world: WorldMap, poses: np.ndarray, path: str | Path, ranges: np.ndarray | None = None,
                    title: str = "", max_range: float = 6.5, failed_at: int | None = None) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 6))
    for x1, y1, x2, y2 in world.segments:
        ax.plot([x1, x2], [y1, y2], color="black", lw=2)
    if ranges is not None and len(ranges):
        hits = sonar_hits(poses, ranges, max_range)
        ax.scatter(hits[:, 0], hits[:, 1], s=0.5, color="tab:orange", alpha=0.3, label="sonar echoes")
    xy = poses[:, :2].astype(float)
    jumps = np.flatnonzero(np.hypot(*np.diff(xy, axis=0).T) > 0.5) + 1     # teleports between episodes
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
