"""A saved policy: what running, judging or replaying a learnt artefact needs, rebuilt from its directory.

Why one type: ``rlga evaluate``, the assessment, the demo's plots and the experiments all need the same
four things from ``meta.json`` + ``som.npz`` (greedy table, configuration, encoder, action set), and the
same task and convergence check rebuilt from them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .actions import ActionSet


@dataclass
class SavedPolicy:
    """An artefact directory (``policy.npz``, ``meta.json``, ``som.npz``) loaded and checked."""

    art: object  # core.artifacts.Artifact
    cfg: object  # core.config.LearningConfig the policy was learnt under
    encoder: object  # core.som.StateEncoder
    actions: ActionSet

    @classmethod
    def load(cls, directory: str | Path) -> "SavedPolicy":
        from . import artifacts
        from .config import learning_config_from_mapping
        from .som import StateEncoder

        art = artifacts.load(directory)
        artifacts.require_meta(art, "config", "actions", "seed")
        cfg = learning_config_from_mapping(art.meta["config"], f"{directory}/meta.json: ")
        acts = ActionSet(tuple(art.meta["actions"]["angular_speeds"]), art.meta["actions"]["linear_speed"])
        return cls(art, cfg, StateEncoder.load(art.som_path), acts)

    @property
    def policy(self) -> np.ndarray:
        return self.art.policy

    @property
    def meta(self) -> dict:
        return self.art.meta

    @property
    def label(self) -> str:
        m = self.meta
        return f"{m.get('algo', '?')} seed {m.get('seed', '?')}"

    def task(self, world):
        from .tasks import make_task

        return make_task(self.cfg.task, world, self.cfg)

    def convergence_check(self, record: bool = True):
        """(test world, EvalResult): the learner's last convergence check of the saved greedy policy,
        replayed with its seeds (for a converged run: the 2000 proper steps that ended learning)."""
        from .evaluation import ConvergenceCheck
        from .learning import seeds
        from .maps import load_map

        world = load_map(self.cfg.convergence.test_map)
        check = ConvergenceCheck.from_config(
            world, self.encoder, self.task(world), self.actions, self.cfg, seeds(int(self.art.meta["seed"]))[2]
        )
        check.calls = len(self.art.meta.get("result", {}).get("checks", []))
        return world, check.replay_last(self.art.policy, record=record)
