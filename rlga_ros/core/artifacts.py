"""What a learning run leaves behind, saved so that nothing learnt is ever half-written or lost.

An artefact directory holds:

- ``policy.npz`` — arrays: ``q`` (Q-table), ``policy`` (greedy action per state), transition counts and
  visits (the Markov chain), ``steady_vector`` χ, and for the RL-GA ``locked`` and ``population``;
- ``meta.json`` — format name and version, algorithm, task, seed, action set, the full LearningConfig,
  learning time and convergence, the state encoder's file name and SHA-256;
- ``som.npz`` — a copy of the state encoder, so the directory alone can drive a robot.

Every file is written to a temporary name in the same directory and moved into place with
``os.replace`` (atomic on POSIX), meta last, so a crash leaves either the old complete set or the new.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import RlgaError
from .safe_load import MAX_JSON_BYTES, load_json_file, load_npz

FORMAT = "rlga_policy"
VERSION = 1


class ArtifactError(RlgaError, ValueError):
    """A saved artefact is missing, from another version, or inconsistent."""


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@dataclass
class Artifact:
    arrays: dict[str, np.ndarray]
    meta: dict[str, Any]
    directory: Path

    @property
    def policy(self) -> np.ndarray:
        return self.arrays["policy"]

    @property
    def q(self) -> np.ndarray:
        return self.arrays["q"]

    @property
    def som_path(self) -> Path:
        return self.directory / "som.npz"


def save(directory: str | Path, arrays: dict[str, np.ndarray], meta: dict[str, Any],
         som_file: str | Path | None = None) -> Path:
    """Write an artefact directory atomically (file by file, meta last)."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    for k, v in arrays.items():
        a = np.asarray(v)
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise ArtifactError(f"refusing to save {d}: array {k!r} has NaN/inf values")
    meta = dict(meta, format=FORMAT, version=VERSION)
    if som_file is not None:
        som_file = Path(som_file)
        if som_file.resolve() != (d / "som.npz").resolve():
            atomic_write_bytes(d / "som.npz", som_file.read_bytes())
        meta["som_sha256"] = sha256(d / "som.npz")
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(d / "policy.npz", buf.getvalue())
    atomic_write_bytes(d / "meta.json", (json.dumps(meta, indent=2, sort_keys=True, default=_json_default) + "\n").encode())
    return d


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


#: caps on what ``load`` reads (a policy of 10^5 states is 4 MB; negative_flags of 10^8 steps 100 MB)
MAX_POLICY_FILE_BYTES = 256 << 20
MAX_STATES = 100_000
MAX_ACTIONS = 1_000


def load(directory: str | Path) -> Artifact:
    """Load and validate an artefact directory; ArtifactError names the directory and the problem.

    Every file is read through :mod:`safe_load` (byte caps; ``.npz`` headers checked before any array is
    read, no pickles; ``meta.json`` must be a JSON object) and every meta field the loaders use is
    checked here, so a hostile or damaged artefact is a one-line error, never a traceback later.
    """
    d = Path(directory)
    if not d.is_dir():
        raise ArtifactError(f"{d}: no such artefact directory")
    mp = d / "meta.json"
    if not mp.exists():
        raise ArtifactError(f"{d}: meta.json missing (not a saved policy, or the save was interrupted)")
    meta = load_json_file(mp, what="meta.json", expect=dict, max_bytes=MAX_JSON_BYTES, error=ArtifactError)
    if meta.get("format") != FORMAT:
        raise ArtifactError(f"{mp}: format {_short(meta.get('format'))}, expected {FORMAT!r}")
    if meta.get("version") != VERSION:
        raise ArtifactError(f"{mp}: version {_short(meta.get('version'))}, this rlga_ros reads version {VERSION}")
    _check_meta(meta, mp)
    pp = d / "policy.npz"
    if not pp.exists():
        raise ArtifactError(f"{pp}: missing")
    arrays = load_npz(pp, max_file_bytes=MAX_POLICY_FILE_BYTES, what="policy file", error=ArtifactError)
    for key in ("q", "policy"):
        if key not in arrays:
            raise ArtifactError(f"{pp}: array {key!r} missing")
    q, pol = arrays["q"], arrays["policy"]
    ns, na = meta["n_states"], meta["n_actions"]
    if q.shape != (ns, na):
        raise ArtifactError(f"{pp}: Q-table shape {q.shape} does not match meta.json n_states×n_actions = {ns}×{na}")
    if q.dtype.kind != "f":
        raise ArtifactError(f"{pp}: Q-table has dtype {q.dtype}, expected floating point")
    if pol.dtype.kind not in "iu":
        raise ArtifactError(f"{pp}: policy has dtype {pol.dtype}, expected integers")
    if pol.shape != (ns,) or pol.min() < 0 or pol.max() >= na:
        raise ArtifactError(f"{pp}: policy must hold {ns} actions in 0..{na - 1}")
    if not np.isfinite(q).all():
        raise ArtifactError(f"{pp}: Q-table has NaN/inf values")
    som = d / "som.npz"
    if "som_sha256" in meta and som.exists():
        from .som import MAX_FILE_BYTES as som_cap
        if som.stat().st_size > som_cap:
            raise ArtifactError(f"{som}: larger than {som_cap >> 20} MiB (refused)")
        if sha256(som) != meta["som_sha256"]:
            raise ArtifactError(f"{som}: SHA-256 differs from meta.json: the encoder does not belong to this policy")
    return Artifact(arrays=arrays, meta=meta, directory=d)


def require_meta(art: Artifact, *keys: str) -> None:
    """ArtifactError unless meta.json has every key (checked by ``load`` when present)."""
    missing = [k for k in keys if k not in art.meta]
    if missing:
        raise ArtifactError(f"{art.directory / 'meta.json'}: missing {', '.join(missing)} (not a policy a robot can run)")


def _short(v: Any, n: int = 60) -> str:
    r = repr(v)
    return r if len(r) <= n else r[:n] + "..."


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def _check_meta(meta: dict, mp: Path) -> None:
    """The meta fields that loaders and the executor read: present, of the right type, in range."""
    ns, na = meta.get("n_states"), meta.get("n_actions")
    if not _is_int(ns) or not 1 <= ns <= MAX_STATES:
        raise ArtifactError(f"{mp}: n_states must be an integer in [1, {MAX_STATES}], got {_short(ns)}")
    if not _is_int(na) or not 2 <= na <= MAX_ACTIONS:
        raise ArtifactError(f"{mp}: n_actions must be an integer in [2, {MAX_ACTIONS}], got {_short(na)}")
    if "actions" in meta:
        acts = meta["actions"]
        if not isinstance(acts, dict):
            raise ArtifactError(f"{mp}: actions must be an object {{angular_speeds: [...], linear_speed: v}}, "
                                f"got {_short(acts)}")
        w = acts.get("angular_speeds")
        if not isinstance(w, list) or len(w) != na or not all(_is_num(x) for x in w):
            raise ArtifactError(f"{mp}: actions.angular_speeds must be {na} finite numbers (n_actions), "
                                f"got {_short(w)}")
        if not _is_num(acts.get("linear_speed")) or not acts["linear_speed"] > 0:
            raise ArtifactError(f"{mp}: actions.linear_speed must be a finite number > 0, got "
                                f"{_short(acts.get('linear_speed'))}")
    if "config" in meta and not isinstance(meta["config"], dict):
        raise ArtifactError(f"{mp}: config must be an object (the learning parameters), got {_short(meta['config'])}")
    seed = meta.get("seed")
    if seed is not None and (not _is_int(seed) or not 0 <= seed < 2**63):
        raise ArtifactError(f"{mp}: seed must be a non-negative 64-bit integer, got {_short(seed)}")
    if "som_sha256" in meta and not isinstance(meta["som_sha256"], str):
        raise ArtifactError(f"{mp}: som_sha256 must be a string, got {_short(meta['som_sha256'])}")
    res = meta.get("result", {})
    if not isinstance(res, dict) or not isinstance(res.get("checks", []), list):
        raise ArtifactError(f"{mp}: result must be an object with a list of checks, got {_short(res)}")
