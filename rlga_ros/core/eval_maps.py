"""Evaluation-only maps: environments no learning run may see, to judge policies on unseen walls.

Why a naming rule and not a map key: the map format (``rlga_map/1``) stays as it is, and a name is
visible wherever a map is named (CLI, parameter files, artefacts). A map is evaluation-only when its
``name`` (inside the YAML) or its file name starts with ``eval_``; the shipped ones are
``config/maps/eval_*.yaml``. :func:`refuse_for_learning` is called where a learning run picks its maps
(:func:`~rlga_ros.core.learning.build_run`): neither the training map nor the convergence check's map
may be one, since the check decides when learning stops and so is part of learning.
"""

from __future__ import annotations

from pathlib import Path

from .fields import ConfigError
from .maps import WorldMap, available_maps

EVAL_PREFIX = "eval_"


def is_evaluation_only(world: WorldMap | str) -> bool:
    """True for a map (or a map name / path) reserved for evaluation."""
    if isinstance(world, WorldMap):
        return world.name.startswith(EVAL_PREFIX) or Path(world.source).name.startswith(EVAL_PREFIX)
    return Path(str(world)).name.startswith(EVAL_PREFIX)


def evaluation_maps() -> list[str]:
    """Names of the shipped evaluation-only maps (``config/maps/eval_*.yaml``), sorted."""
    return [m for m in available_maps() if m.startswith(EVAL_PREFIX)]


def refuse_for_learning(world: WorldMap, key: str) -> WorldMap:
    """Raise :class:`ConfigError` if ``world`` (the map of parameter ``key``) is evaluation-only."""
    if is_evaluation_only(world):
        raise ConfigError(
            f"{key}: map {world.name!r} ({world.source}) is evaluation-only (its name starts "
            f"with {EVAL_PREFIX!r}); learning never sees it — learn in e.g. 'training', judge "
            f"convergence in 'test', and assess on it with `rlga evaluate DIR --maps {world.name}`"
        )
    return world
