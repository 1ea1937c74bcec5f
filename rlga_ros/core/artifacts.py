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

FORMAT = "rlga_policy"
VERSION = 1


class ArtifactError(ValueError):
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


def load(directory: str | Path) -> Artifact:
    """Load and validate an artefact directory; ArtifactError names the directory and the problem."""
    d = Path(directory)
    if not d.is_dir():
        raise ArtifactError(f"{d}: no such artefact directory")
    mp = d / "meta.json"
    if not mp.exists():
        raise ArtifactError(f"{d}: meta.json missing (not a saved policy, or the save was interrupted)")
    try:
        meta = json.loads(mp.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ArtifactError(f"{mp}: corrupt JSON: {e}") from None
    if meta.get("format") != FORMAT:
        raise ArtifactError(f"{mp}: format {meta.get('format')!r}, expected {FORMAT!r}")
    if meta.get("version") != VERSION:
        raise ArtifactError(f"{mp}: version {meta.get('version')!r}, this rlga_ros reads version {VERSION}")
    pp = d / "policy.npz"
    try:
        with np.load(pp, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise ArtifactError(f"{pp}: missing") from None
    except Exception as e:  # zipfile.BadZipFile, ValueError, EOFError …
        raise ArtifactError(f"{pp}: unreadable ({type(e).__name__}: {e})") from None
    for key in ("q", "policy"):
        if key not in arrays:
            raise ArtifactError(f"{pp}: array {key!r} missing")
    q, pol = arrays["q"], arrays["policy"]
    ns, na = meta.get("n_states"), meta.get("n_actions")
    if q.shape != (ns, na):
        raise ArtifactError(f"{pp}: Q-table shape {q.shape} does not match meta n_states×n_actions = {ns}×{na}")
    if pol.shape != (ns,) or pol.min() < 0 or pol.max() >= na:
        raise ArtifactError(f"{pp}: policy must hold {ns} actions in 0..{na - 1}")
    if not np.isfinite(q).all():
        raise ArtifactError(f"{pp}: Q-table has NaN/inf values")
    som = d / "som.npz"
    if "som_sha256" in meta and som.exists() and sha256(som) != meta["som_sha256"]:
        raise ArtifactError(f"{som}: SHA-256 differs from meta.json: the encoder does not belong to this policy")
    return Artifact(arrays=arrays, meta=meta, directory=d)
