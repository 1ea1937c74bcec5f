"""Checkpoint and resume of a learning run by deterministic re-execution.

A learner is a Python generator (:mod:`.protocol`); its TTD window, GA loop position and local
variables live in the generator's frame, which cannot be pickled. But a run is deterministic from its
configuration and seed, so a checkpoint does not store the state: it stores what rebuilds it — the full
LearningConfig, the seed, the encoder's SHA-256, the number of commands answered — plus *digests* of
the state at that command: every array of ``Learner.state_dict()`` (Q, transition counts, GA population
and locks, …), the learner's RNG state (``bit_generator.state``), its stats, the session's robot steps,
per-step negative flags and convergence checks, the convergence check's call count, the next command,
the last observation (state, reinforcement, pose, ranges) and, headless, the simulator's noise RNG,
pose and step. :func:`resume` rebuilds the run, re-executes it headless to that command (all of it,
convergence checks included: as fast as learning itself), compares every digest bit for bit and
refuses with :class:`CheckpointError` if one differs (the code, a map, the SOM or the configuration
changed); then learning continues exactly where it was, so a run killed at any moment and resumed ends
with the same Q-table as a run never killed. ``checkpoint.json`` is a single small file replaced
atomically; it is independent of the artefact files (:mod:`.artifacts`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import artifacts
from .env import ControlEnv
from .errors import RlgaError
from .protocol import Observation

FORMAT = "rlga_checkpoint"
VERSION = 1
NAME = "checkpoint.json"


class CheckpointError(RlgaError, ValueError):
    """No usable checkpoint, or the rebuilt run differs from the checkpointed one."""


def _h(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def array_digest(a) -> str:
    a = np.ascontiguousarray(a)
    return _h(f"{a.dtype.str}{a.shape}".encode() + a.tobytes())


def rng_digest(gen: np.random.Generator) -> str:
    return _h(json.dumps(gen.bit_generator.state, sort_keys=True, default=str).encode())


def _json_digest(obj) -> str:
    return _h(json.dumps(obj, sort_keys=True, default=repr).encode())


def observation_digest(obs: Observation) -> str:
    """What the learner saw last (frame step/time excluded: the graph counts them from stamps)."""
    f = obs.frame
    head = repr(
        (
            int(obs.state),
            float(obs.reward),
            bool(obs.done),
            float(f.pose.x),
            float(f.pose.y),
            float(f.pose.theta),
            bool(f.bumper),
        )
    ).encode()
    return _h(head + np.ascontiguousarray(f.ranges, dtype=np.float64).tobytes())


def state_digest(run, last_obs: Observation | None = None, sim=None) -> dict[str, Any]:
    """Digests of everything the run's future depends on that is visible from outside the generator."""
    learner, session = run.learner, run.session
    d: dict[str, Any] = {f"learner.{k}": array_digest(v) for k, v in sorted(learner.state_dict().items())}
    d["learner.rng"] = rng_digest(learner.rng)
    d["learner.stats"] = _json_digest(dataclasses.asdict(learner.stats))
    if getattr(learner, "replay_buffer", None) is not None:  # experience replay on: its buffer too
        d["learner.replay_buffer"] = learner.replay_buffer.digest()
    d["session.robot_steps"] = int(session.robot_steps)
    d["session.negative_flags"] = _h(bytes(session.negative_flags))
    d["session.checks"] = _json_digest([dataclasses.asdict(c) for c in session.checks])
    d["session.finished"] = bool(session.finished)
    d["session.pending"] = repr(session.pending)
    if hasattr(run.check, "calls"):
        d["check.calls"] = int(run.check.calls)
    if last_obs is not None:
        d["observation"] = observation_digest(last_obs)
    if sim is not None:
        d["sim.rng"] = rng_digest(sim.noise_rng)
        p = sim.pose
        d["sim.pose"] = repr((float(p.x), float(p.y), float(p.theta)))
        d["sim.steps"] = int(sim.step_count)
        if len(run.worlds) > 1:  # several learning maps: the map the robot is in
            d["sim.map"] = sim.world.name
    return d


class Checkpointer:
    """Writes ``checkpoint.json`` every ``every`` answered commands (0: only when asked) and on :meth:`write`."""

    def __init__(
        self, run, directory: str | Path, every: int = 1000, sim=None, commands: int = 0, written_by: str = "headless"
    ):
        self.run, self.dir, self.every, self.sim = run, Path(directory), int(every), sim
        self.commands = commands
        self.last_obs: Observation | None = None
        self.written_by = written_by

    def observed(self, obs: Observation) -> None:
        """Call after every ``session.observe(obs)``."""
        self.commands += 1
        self.last_obs = obs
        if self.every and self.commands % self.every == 0:
            try:
                self.write()
            except OSError as e:  # a checkpoint that cannot be written must not stop learning
                self.every = 0
                print(
                    f"error: could not write {self.dir / NAME} ({e}): no more checkpoints in this run",
                    file=sys.stderr,
                    flush=True,
                )

    def document(self, finished: bool = False) -> dict:
        from .fields import to_mapping

        s = self.run.session
        return {
            "format": FORMAT,
            "version": VERSION,
            "run_id": self.run.run_id,
            "seed": self.run.seed,
            "config": to_mapping(self.run.cfg),
            "som": str(self.run.som_path),
            "som_sha256": artifacts.sha256(self.run.som_path),
            "commands": self.commands,
            "robot_steps": s.robot_steps,
            "robot_minutes": s.minutes,
            "finished": bool(finished),
            "converged": bool(s.converged),
            "written_by": self.written_by,
            "unix_time": time.time(),
            "digest": state_digest(self.run, self.last_obs, self.sim),
        }

    def write(self, finished: bool = False) -> Path:
        path = self.dir / NAME
        artifacts.atomic_write_bytes(
            path, (json.dumps(self.document(finished), indent=1, sort_keys=True) + "\n").encode()
        )
        return path


def finished_note(directory: str | Path, doc: dict) -> str:
    """What ``--resume`` of a run that already ended says (headless and graph alike): nothing to resume."""
    verdict = "converged" if doc.get("converged") else "did NOT converge"
    minutes = doc.get("robot_minutes", 0)
    return f"{directory}: this run already finished ({verdict} after {minutes:.1f} robot-minutes); nothing to resume"


def read(directory: str | Path) -> dict:
    """The checkpoint document of ``directory``; CheckpointError names the file and the problem."""
    path = Path(directory) / NAME
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise CheckpointError(
            f"{path}: no checkpoint (was the run started with `rlga learn --out "
            f"{directory}` or the learner node's out_dir?)"
        ) from None
    except (OSError, ValueError) as e:
        raise CheckpointError(f"{path}: unreadable ({type(e).__name__}: {e})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an rlga_ros checkpoint")
    if doc.get("version") != VERSION:
        raise CheckpointError(f"{path}: version {doc.get('version')!r}, this rlga_ros reads version {VERSION}")
    for key, typ in (("config", dict), ("seed", int), ("commands", int), ("digest", dict), ("som_sha256", str)):
        if not isinstance(doc.get(key), typ) or isinstance(doc.get(key), bool):
            raise CheckpointError(f"{path}: key {key!r} missing or not a {typ.__name__}")
    if doc["commands"] < 0:
        raise CheckpointError(f"{path}: commands must be >= 0, got {doc['commands']}")
    return doc


@dataclass
class Resumed:
    run: Any  # core.learning.LearningRun, at the checkpoint
    env: ControlEnv  # its headless environment, at the checkpoint
    doc: dict  # the checkpoint document
    last_obs: Observation | None
    replay_seconds: float  # wall time of the re-execution
    replay_cpu_seconds: float


def rebuild(doc: dict, where: str = NAME):
    """The LearningRun of a checkpoint document (its config and seed), its SOM checked."""
    from .config import ConfigError, learning_config_from_mapping
    from .learning import build_run

    try:
        cfg = learning_config_from_mapping(doc["config"], f"{where}: ")
        run = build_run(cfg, doc["seed"])
    except (ConfigError, ValueError, OSError) as e:
        raise CheckpointError(f"{where}: cannot rebuild the run: {e}") from None
    sha = artifacts.sha256(run.som_path)
    if sha != doc["som_sha256"]:
        raise CheckpointError(
            f"{where}: the state encoder {run.som_path} changed since the checkpoint "
            f"(SHA-256 {sha[:12]}…, checkpoint {doc['som_sha256'][:12]}…): cannot resume bit for bit"
        )
    return run


def replay(run, env: ControlEnv, commands: int, where: str = NAME) -> Observation | None:
    """Re-execute ``run`` headless in ``env`` for ``commands`` answered commands; the last observation."""
    session, last = run.session, None
    for i in range(commands):
        if session.pending is None or session.finished:
            raise CheckpointError(
                f"{where}: the rebuilt run ended after {i} commands, the checkpoint has "
                f"{commands}: the code or the configuration changed"
            )
        last = env.apply(session.pending)
        session.observe(last)
    return last


def verify(doc: dict, now: dict, where: str = NAME) -> None:
    """Every digest both sides have must be equal; else CheckpointError naming the differing ones."""
    diff = sorted(k for k, v in doc["digest"].items() if k in now and now[k] != v)
    if diff:
        raise CheckpointError(
            f"{where}: the re-executed run differs from the checkpoint at command "
            f"{doc['commands']} in {', '.join(diff)}: the code, a map or the configuration "
            f"changed since it was written; cannot resume bit for bit"
        )


def resume(directory: str | Path) -> Resumed:
    """Rebuild the run of ``directory/checkpoint.json``, re-execute it to the checkpoint, verify, return it."""
    where = str(Path(directory) / NAME)
    doc = read(directory)
    run = rebuild(doc, where)
    env = run.make_env()
    t0, c0 = time.perf_counter(), time.process_time()
    last = replay(run, env, doc["commands"], where)
    verify(doc, state_digest(run, last, env.sim), where)
    return Resumed(run, env, doc, last, time.perf_counter() - t0, time.process_time() - c0)


def _flat(d, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def differences(doc: dict, cfg, seed: int) -> list[str]:
    """Parameters (dotted) and ``seed`` in which ``cfg``/``seed`` differ from the checkpoint's run."""
    from .fields import to_mapping

    mine = _flat(json.loads(json.dumps(to_mapping(cfg), default=str)))
    theirs = _flat(doc["config"])
    diff = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
    return (["seed"] if seed != doc["seed"] else []) + diff
