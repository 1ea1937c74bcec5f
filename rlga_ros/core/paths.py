"""Where ``config/`` lives: the source tree when running from a checkout, else the installed share dir."""

from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE = "rlga_ros"


def config_dir() -> Path:
    """The package's ``config/`` directory.

    ``$RLGA_ROS_CONFIG`` if set; else the source checkout (``<repo>/config`` next to the package);
    else the installed share directory, found by walking up from this file to an ancestor that has
    ``share/rlga_ros/config`` — that is where both a colcon install (``install/rlga_ros/share``) and a
    wheel in a venv (``<venv>/share``) put it. No ament import, so the core stays ROS-free.
    """
    env = os.environ.get("RLGA_ROS_CONFIG")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    src = here.parents[2] / "config"
    if src.is_dir():
        return src
    for anc in here.parents:
        cand = anc / "share" / PACKAGE / "config"
        if cand.is_dir():
            return cand
    return Path(sys.prefix) / "share" / PACKAGE / "config"


def maps_dir() -> Path:
    """``config/maps``: the shipped map files."""
    return config_dir() / "maps"


def resolve_map(name_or_path: str | Path) -> Path:
    """A bare name (``"training"``) -> ``config/maps/training.yaml``; anything path-like is returned as is.

    Path-like means a ``Path``, or a string containing a path separator or ending in ``.yaml``/``.yml``.
    Existence is not checked here (``maps.load_map`` reports a missing file with the available maps).
    """
    if isinstance(name_or_path, Path):
        return name_or_path
    text = str(name_or_path)
    if "/" in text or "\\" in text or text.endswith((".yaml", ".yml")):
        return Path(text).expanduser()
    return maps_dir() / f"{text}.yaml"
