"""What a viewer sees in a bag, without ROS: the TF tree check and ``rlga bag render``.

- :func:`tf_report` answers "can RViz / Foxglove place every sensor reading?": for every
  ``sensor_msgs/Range`` and every marker, a chain of ``/tf_static`` and ``/tf`` transforms from its
  ``frame_id`` to ``odom`` at its ``header.stamp`` (dynamic transforms at exactly that stamp, as the
  recorder writes one per odometry message; static ones at any time).
- :func:`read_run` gathers walls (``/map_markers``, else a map file), the odometry trajectory, the
  16 ranges per cycle and the commands; :func:`render` animates them with matplotlib (GIF with Pillow,
  MP4 with ffmpeg when it is on PATH).
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import bags
from ..core import contract, frames


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


# --------------------------------------------------------------------------------------------------
# TF


def tf_report(path, root: str = frames.ODOM) -> dict:
    """Counts of placed / unplaced Range messages and markers, and the first few problems."""
    static: dict[str, str] = {}  # child -> parent
    dynamic: dict[tuple[str, int], str] = {}  # (child, stamp) -> parent
    stamped: list[tuple[str, str, int]] = []  # (what, frame, stamp)
    counts = {"ranges": 0, "markers": 0, "map_markers": 0, "tf": 0, "tf_static": 0}
    r = bags.open_reader(path)
    try:
        for c, _t, raw in r.messages():
            if c.msgtype == bags.TF:
                m = r.deserialize(raw, c.msgtype)
                key = "tf_static" if c.topic.endswith("tf_static") else "tf"
                counts[key] += 1
                for tr in m.transforms:
                    if key == "tf_static":
                        static[tr.child_frame_id] = tr.header.frame_id
                    else:
                        dynamic[(tr.child_frame_id, contract.stamp_ns(tr.header.stamp))] = tr.header.frame_id
            elif c.msgtype == bags.RANGE:
                m = r.deserialize(raw, c.msgtype)
                counts["ranges"] += 1
                stamped.append((c.topic, m.header.frame_id, contract.stamp_ns(m.header.stamp)))
            elif c.msgtype == bags.MARKERS:
                m = r.deserialize(raw, c.msgtype)
                counts["map_markers" if c.topic.endswith("map_markers") else "markers"] += 1
                for mk in m.markers:
                    # latched map markers have no meaningful stamp: frame only
                    stamped.append(
                        (
                            c.topic,
                            mk.header.frame_id,
                            -1 if c.topic.endswith("map_markers") else contract.stamp_ns(mk.header.stamp),
                        )
                    )
    finally:
        r.close()

    def placed(frame: str, ns: int) -> bool:
        seen = set()
        while frame != root:
            if frame in seen:
                return False
            seen.add(frame)
            if frame in static:
                frame = static[frame]
            elif ns >= 0 and (frame, ns) in dynamic:
                frame = dynamic[(frame, ns)]
            else:
                return False
        return True

    bad = [(w, f, ns) for w, f, ns in stamped if not placed(f, ns)]
    return {
        **counts,
        "checked": len(stamped),
        "unplaced": len(bad),
        "examples": bad[:5],
        "frames": sorted(set(static) | {k[0] for k in dynamic} | {root}),
    }


# --------------------------------------------------------------------------------------------------
# Reading a run


@dataclass
class Run:
    walls: np.ndarray  # (S, 4) x1 y1 x2 y2 in odom
    stamps: np.ndarray  # (N,) ns, one per odometry message
    poses: np.ndarray  # (N, 3) x y yaw
    twist: np.ndarray  # (N, 2) v w (the command the period was driven with)
    ranges: np.ndarray  # (N, 16) [m], NaN where missing
    max_range: float = 6.5
    fov: float = math.radians(25.0)
    mounts: list = field(default_factory=list)  # frames.Mount per transducer


def _index(frame: str, order: dict[str, int]) -> int | None:
    if frame in order:
        return order[frame]
    m = re.search(r"(\d+)$", frame)
    return int(m.group(1)) if m and int(m.group(1)) < contract.N_SONARS else None


def read_run(path, map_name: str | None = None) -> Run:
    """The recorded run (walls, trajectory, ranges, commands); BagError when the bag has no odometry."""
    walls = None
    odom: dict[int, tuple] = {}
    ranges: dict[int, np.ndarray] = {}
    mounts: dict[str, frames.Mount] = {}
    max_range, fov = 6.5, math.radians(25.0)
    r = bags.open_reader(path)
    try:
        for c, _t, raw in r.messages():
            if c.msgtype == bags.MARKERS and c.topic.endswith("map_markers") and walls is None:
                m = r.deserialize(raw, c.msgtype)
                for mk in m.markers:
                    if mk.ns == "walls" and len(mk.points) >= 2:
                        p = np.array([[q.x, q.y] for q in mk.points])
                        walls = p.reshape(-1, 4)
            elif c.msgtype == bags.TF and c.topic.endswith("tf_static"):
                for tr in r.deserialize(raw, c.msgtype).transforms:
                    t, q = tr.transform.translation, tr.transform.rotation
                    mounts[tr.child_frame_id] = frames.Mount(tr.header.frame_id, tr.child_frame_id, t.x, t.y, _yaw(q))
            elif c.msgtype == bags.ODOM:
                m = r.deserialize(raw, c.msgtype)
                p, q = m.pose.pose.position, m.pose.pose.orientation
                tw = m.twist.twist
                odom[contract.stamp_ns(m.header.stamp)] = (p.x, p.y, _yaw(q), tw.linear.x, tw.angular.z)
            elif c.msgtype == bags.RANGE and "bumper" not in c.topic:
                m = r.deserialize(raw, c.msgtype)
                i = _index(m.header.frame_id, {})
                if i is None:
                    continue
                max_range, fov = float(m.max_range), float(m.field_of_view)
                row = ranges.setdefault(contract.stamp_ns(m.header.stamp), np.full(contract.N_SONARS, np.nan))
                row[i] = float(m.range)
    finally:
        r.close()
    if not odom:
        raise bags.BagError(f"{path}: no nav_msgs/msg/Odometry in the bag: nothing to draw")
    if walls is None:
        if map_name is None:
            raise bags.BagError(f"{path}: no /map_markers in the bag (recorded before they existed): pass --map NAME")
        from ..core.maps import load_map

        walls = load_map(map_name).segments
    stamps = np.array(sorted(odom), dtype=np.int64)
    arr = np.array([odom[s] for s in stamps], dtype=float)
    rng = np.array([ranges.get(s, np.full(contract.N_SONARS, np.nan)) for s in stamps])
    order = sorted(
        (m for m in mounts.values() if _index(m.child, {}) is not None and "sonar" in m.child),
        key=lambda m: _index(m.child, {}),
    )
    if len(order) != contract.N_SONARS:
        order = frames.sonar_mounts(frames_default_sonar(), contract.sonar_frame_ids())
    return Run(np.asarray(walls, float), stamps, arr[:, :3], arr[:, 3:5], rng, max_range, fov, order)


def frames_default_sonar():
    from ..core.sonar import SonarConfig

    return SonarConfig()


# --------------------------------------------------------------------------------------------------
# Rendering


def _cone_polygon(mount: frames.Mount, pose, r: float, fov: float, n: int = 6) -> np.ndarray:
    x, y, th = pose
    cx = x + mount.x * math.cos(th) - mount.y * math.sin(th)
    cy = y + mount.x * math.sin(th) + mount.y * math.cos(th)
    a = th + mount.yaw + np.linspace(-fov / 2, fov / 2, n)
    return np.vstack([[cx, cy], np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1)])


class _GifSink:
    """Frames → an animated GIF with Pillow (the first frame's 64-colour palette for all, no dithering:
    the colours are the same few in every frame, and a per-frame palette cost 2x the time and size)."""

    def __init__(self, path: Path, fps: float):
        self.path, self.fps, self.frames = path, fps, []
        self.palette = None

    def add(self, rgba: np.ndarray) -> None:
        from PIL import Image

        im = Image.fromarray(rgba[..., :3].copy())
        if self.palette is None:
            self.palette = im.quantize(colors=64, method=Image.Quantize.MEDIANCUT)
        self.frames.append(im.quantize(palette=self.palette, dither=Image.Dither.NONE))

    def close(self) -> None:
        first, *rest = self.frames
        first.save(self.path, format="GIF", save_all=True, append_images=rest, duration=int(1000 / self.fps), loop=0)

    def abort(self) -> None:
        self.frames = []


class _FfmpegSink:
    """Frames → H.264 MP4 through an ``ffmpeg`` process reading raw RGBA on stdin."""

    def __init__(self, path: Path, fps: float, width: int, height: int):
        self.proc = subprocess.Popen(
            [
                "ffmpeg",
                "-y",
                "-loglevel",
                "error",
                "-f",
                "rawvideo",
                "-pix_fmt",
                "rgba",
                "-s",
                f"{width}x{height}",
                "-r",
                str(fps),
                "-i",
                "-",
                "-vf",
                "pad=ceil(iw/2)*2:ceil(ih/2)*2",
                "-pix_fmt",
                "yuv420p",
                "-f",
                "mp4",
                str(path),
            ],
            stdin=subprocess.PIPE,
        )

    def add(self, rgba: np.ndarray) -> None:
        self.proc.stdin.write(np.ascontiguousarray(rgba).tobytes())

    def close(self) -> None:
        self.proc.stdin.close()
        if self.proc.wait() != 0:
            raise bags.BagError(f"ffmpeg failed with exit code {self.proc.returncode}")

    def abort(self) -> None:
        self.proc.kill()
        self.proc.wait()


def render(
    path,
    out,
    map_name: str | None = None,
    fps: float = 10.0,
    every: int = 1,
    dpi: int = 80,
    radius: float = 0.24,
    stream=None,
) -> dict:
    """Animate the bag into ``out`` (.gif or .mp4); returns frames, size. Progress on ``stream``."""
    from ..plotting import _plt
    from ..progress import ProgressLine

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise bags.BagError(f"--out {out}: expected a .gif or .mp4 file name")
    plt = _plt()
    from matplotlib.patches import Circle, Polygon

    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise bags.BagError(f"--out {out}: .mp4 needs ffmpeg on PATH (not found); write a .gif instead")
    run = read_run(path, map_name)
    idx = np.arange(0, len(run.stamps), max(1, int(every)))
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    for x1, y1, x2, y2 in run.walls:
        ax.plot([x1, x2], [y1, y2], color="black", lw=1.5)
    pad = 0.5
    ax.set_xlim(run.walls[:, [0, 2]].min() - pad, run.walls[:, [0, 2]].max() + pad)
    ax.set_ylim(run.walls[:, [1, 3]].min() - pad, run.walls[:, [1, 3]].max() + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (odom)")
    ax.set_ylabel("y [m]")
    cones = [ax.add_patch(Polygon(np.zeros((3, 2)), closed=True, alpha=0.25, lw=0)) for _ in range(16)]
    body = ax.add_patch(Circle((0, 0), radius, fill=False, color="tab:blue", lw=1.5))
    (heading,) = ax.plot([], [], color="tab:blue", lw=1.5)
    (trail,) = ax.plot([], [], color="tab:blue", lw=0.8, alpha=0.6)
    title = ax.set_title("")
    xy = run.poses[:, :2]
    step = np.r_[0.0, np.hypot(*np.diff(xy, axis=0).T)]
    jump = (step > 0.5) | ((run.twist[:, 0] == 0.0) & (step > 0.01))  # teleports (not driven): break the trail
    progress = ProgressLine(len(idx), "frames", stream=stream or sys.stderr)

    def draw(k: int):
        i = idx[k]
        x, y, th = run.poses[i]
        for j, (patch, m) in enumerate(zip(cones, run.mounts)):
            r = run.ranges[i, j]
            echo = math.isfinite(r) and r < run.max_range - 1e-6
            rr = r if echo else run.max_range
            patch.set_xy(_cone_polygon(m, (x, y, th), rr, run.fov))
            patch.set_color(
                "tab:red" if echo and r < 0.5 else "tab:orange" if echo and r < 1.5 else "tab:green" if echo else "0.85"
            )
            patch.set_alpha(0.35 if echo else 0.12)
        body.center = (x, y)
        heading.set_data([x, x + radius * math.cos(th)], [y, y + radius * math.sin(th)])
        start = int(np.flatnonzero(jump[: i + 1])[-1]) if jump[: i + 1].any() else 0
        trail.set_data(xy[start : i + 1, 0], xy[start : i + 1, 1])
        v, w = run.twist[i]
        title.set_text(
            f"t = {run.stamps[i] * 1e-9:7.1f} s   v = {v:.3f} m/s   w = {w:+.2f} rad/s"
            + ("   (teleport)" if jump[i] else "")
        )
        return [*cones, body, heading, trail, title]

    # blitting by hand: the walls and axes are drawn once, each frame only restores that background and
    # draws the moving artists (about 5x faster than FuncAnimation.save, which redraws the whole figure)
    dynamic = draw(0)
    for a in dynamic:
        a.set_animated(True)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    width, height = fig.canvas.get_width_height()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".part" + out.suffix)
    sink = _GifSink(tmp, fps) if suffix == ".gif" else _FfmpegSink(tmp, fps, width, height)
    try:
        for k in range(len(idx)):
            fig.canvas.restore_region(background)
            for a in draw(k):
                (ax if a is not title else fig).draw_artist(a)
            sink.add(np.asarray(fig.canvas.buffer_rgba()))
            progress.update(k + 1, out.name)
        sink.close()
    except BaseException:
        sink.abort()
        tmp.unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)
    tmp.replace(out)
    progress.close(
        f"wrote {out} ({len(idx)} frames, {out.stat().st_size / 1024:.0f} KiB)",
    )
    return {"frames": int(len(idx)), "bytes": out.stat().st_size}
