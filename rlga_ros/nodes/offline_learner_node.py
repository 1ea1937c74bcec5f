"""``offline_learner``: a Q-table by TTD(λ,m) from recorded bags, with the learner's parameters; no graph.

    ros2 run rlga_ros offline_learner --ros-args -p "bag:=['bags/learn_lockstep']" -p out_dir:=runs/offline \\
        [-p passes:=3] [-p train_som:=true] [--params-file config/nodes/learner.yaml]

The same :func:`rlga_ros.offline.learn_offline` as ``rlga learn-offline``. Why a node of its own: the
learner node drives a live graph and must not carry the bag tools; this one is a node only for its
parameters (every ``LearningConfig`` field, dotted, as the learner's, so a learner's parameter file works
here too). It saves to ``out_dir`` and exits 0; a bad bag exits 2 naming the bag, nothing written.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from ..bags import BagError
from ..core import contract
from ..core.config import LearningConfig, learning_config_from_mapping, param
from ..offline import learn_offline
from . import parameters, spinning


@dataclass(frozen=True)
class OfflineLearnerParams:
    """The offline learner's own parameters (the learning ones are every LearningConfig field, dotted)."""

    bag: tuple[str, ...] = param(("",), "recorded bags (rosbag2 directories) to learn from; required")
    out_dir: str = param("runs/offline", "artefact directory (policy.npz, meta.json, som.npz, metrics.json)")
    seed: int = param(1, "seed of the initial Q-table (and of train_som)", 0, 2**63 - 1)
    passes: int = param(3, "replays of the recorded data through TTD", 1, 1000)
    train_som: bool = param(False, "train a new SOM from the recorded sonar first")
    sonar_frame_format: str = param(contract.SONAR_FRAME_FORMAT, "frame_id of transducer i, as a %-format of i")
    overwrite: bool = param(False, "replace a converged or better policy in out_dir")


class OfflineLearnerNode(spinning.ShellNode):
    def __init__(self, **kwargs):
        super().__init__("offline_learner", **kwargs)
        lspecs = parameters.declare_config(self, LearningConfig(), runtime=())
        nspecs = parameters.declare_config(self, OfflineLearnerParams(), runtime=())
        p = parameters.read_config(self, nspecs, lambda d: parameters.config_from_nested(OfflineLearnerParams, d))
        cfg = parameters.read_config(self, lspecs, learning_config_from_mapping)  # maps/SOM: checked when used
        bags = [b for b in p.bag if b]
        if not bags:
            raise parameters.ParamError("parameter bag: required (the recorded bags to learn from)")
        try:
            res = learn_offline(
                cfg,
                bags,
                Path(p.out_dir),
                seed=p.seed,
                passes=p.passes,
                train_som=p.train_som,
                frame_format=p.sonar_frame_format,
                overwrite=p.overwrite,
            )
        except (BagError, ValueError, OSError) as e:
            raise parameters.ParamError(f"bag: offline learning failed: {e}") from None
        self.get_logger().info(f"learnt from {res['learning_steps']} recorded transitions -> {p.out_dir}")
        self.finish(0)


def main(args=None) -> int:
    return spinning.spin_main(lambda: OfflineLearnerNode(), args, prog="offline_learner")


if __name__ == "__main__":
    sys.exit(main())
