"""Where ``config/`` lives: the source tree when running from a checkout, else the installed share dir."""
from __future__ import annotations

import sys
from pathlib import Path

PACKAGE = "rlga_ros"


def config_dir() -> Path:
    """The package's ``config/`` directory.

    Source checkout first (``<repo>/config`` next to the ``rlga_ros`` package), then the ament share
    directory if ``ament_index_python`` knows the package, else ``<sys.prefix>/share/rlga_ros/config``.
    """
    src = Path(__file__).resolve().parents[2] / "config"
    if src.is_dir():
        return src
    try:  # optional: only present in a sourced ROS 2 environment (not a ROS client library)
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            return Path(get_package_share_directory(PACKAGE)) / "config"
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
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
