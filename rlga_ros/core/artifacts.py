"""What a learning run leaves behind, saved so that nothing learnt is ever half-written or lost.

An artefact directory holds:

- ``policy.npz`` — arrays: ``q`` (Q-table), ``policy`` (greedy action per state), transition counts and
  visits (the Markov chain), ``steady_vector`` χ, and for the RL-GA ``locked`` and ``population``;
- ``meta.json`` — format name and version, algorithm, task, seed, action set, the full LearningConfig,
  learning time and convergence, the state encoder's file name and SHA-256;
- ``som.npz`` — a copy of the state encoder, so the directory alone can drive a robot.

A save is one atomic unit (``metrics.json``, ``negatives.csv`` and other extra files included), by a
manifest with roll-forward: (1) every new file is written to a temporary ``.NAME.XXXXXXXX.tmp`` and
fsynced; (2) ``manifest.json`` is replaced atomically, naming every file with its SHA-256 and the
temporary it comes from — the commit point; (3) the temporaries are renamed into place. A kill before
(2) leaves the old set (its manifest still matches the old files); a kill during (3) leaves files of
both saves, and the loader then reads the committed temporaries named by the manifest, so a mix is
never loaded; the next save (or :func:`recover`) finishes the renames and deletes stale temporaries.
Saves take an exclusive ``flock`` on the directory, loads a shared one. Files are created with mode
0666 minus the umask, as ``open`` does. :func:`check_replace` keeps a save from replacing a converged or
better policy with a worse one unless asked (``overwrite``). Artefacts without a manifest (older
versions) still load, unverified.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import io
import json
import math
import os
import re
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import RlgaError
from .safe_load import MAX_JSON_BYTES, load_json_file, load_npz

FORMAT = "rlga_policy"
VERSION = 1


MANIFEST = "manifest.json"
MANIFEST_FORMAT = "rlga_manifest"
#: a temporary of this module (or of the mkstemp-based saves before it): ``.NAME.XXXXXXXX.tmp``
_TEMP = re.compile(r"^\..+\.[A-Za-z0-9_]{8}\.tmp(\.png)?$")
_NAME = re.compile(r"^(?!\.\.?$)[^/\\\x00]{1,255}$")
_MAX_HASHED = 1 << 30  # larger files are not hashed; the loader's own size caps refuse them


class ArtifactError(RlgaError, ValueError):
    """A saved artefact is missing, from another version, or inconsistent."""


class ArtifactRefused(ArtifactError):
    """A save would replace a converged or better policy with a worse one (pass ``overwrite``)."""


def _write_temp(directory: Path, name: str, data: bytes) -> Path:
    """``data`` in a new fsynced temporary next to ``name``; mode 0666 minus the umask (as ``open``)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    while True:
        tmp = directory / f".{name}.{secrets.token_hex(4)}.tmp"
        try:
            fd = os.open(tmp, flags, 0o666)
            break
        except FileExistsError:  # pragma: no cover - 32 random bits
            continue
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Replace one file atomically (temporary + fsync + rename); mode 0666 minus the umask."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _write_temp(path.parent, path.name, data)
    try:
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def sha256(path: Path) -> str:
    """SHA-256 of a file, read in 1 MiB chunks (bounded memory whatever its size)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@contextlib.contextmanager
def _locked(directory: Path, shared: bool):
    """flock on the directory itself: one saver at a time, no load while a save renames files."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # not a directory / not readable: the caller reports it
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_SH if shared else fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _read_manifest(d: Path) -> dict | None:
    mp = d / MANIFEST
    try:
        if mp.stat().st_size > MAX_JSON_BYTES:
            raise ArtifactError(f"{mp}: larger than {MAX_JSON_BYTES} bytes (refused)")
        m = json.loads(mp.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as e:
        raise ArtifactError(f"{mp}: unreadable ({type(e).__name__}: {e})") from None
    if not isinstance(m, dict) or m.get("format") != MANIFEST_FORMAT or not isinstance(m.get("files"), dict):
        raise ArtifactError(f"{mp}: not an rlga_ros manifest")
    pending = m.get("pending") or {}
    plain = lambda n: isinstance(n, str) and _NAME.match(n) is not None  # noqa: E731
    if (
        not all(plain(n) and isinstance(h, str) for n, h in m["files"].items())
        or not isinstance(pending, dict)
        or not all(plain(n) and plain(t) and _TEMP.match(t) for n, t in pending.items())
    ):
        raise ArtifactError(f"{mp}: file names must be plain names in the directory, with SHA-256 strings")
    return m


def _resolve(d: Path, m: dict) -> tuple[dict[str, Path], list[str]]:
    """name → the path holding the committed content of ``name`` (the file, or its committed temporary),
    and the names whose content matches neither (those map to the file itself)."""
    out, bad, pending = {}, [], m.get("pending") or {}
    for name, digest in m["files"].items():
        cands = [d / name] + ([d / pending[name]] if isinstance(pending.get(name), str) else [])
        out[name] = next(
            (p for p in cands if p.is_file() and p.stat().st_size <= _MAX_HASHED and sha256(p) == digest), None
        )
        if out[name] is None:
            out[name] = d / name
            bad.append(name)
    return out, bad


def _mismatch(d: Path, bad: list[str]) -> ArtifactError:
    return ArtifactError(
        f"{d / bad[0]}: does not match {MANIFEST} (SHA-256): the directory mixes two saves, or "
        f"the file was changed after it was saved"
    )


def committed_files(directory: str | Path) -> dict[str, Path] | None:
    """The files of the last committed save, verified against the manifest (None: no manifest)."""
    d = Path(directory)
    m = _read_manifest(d)
    if m is None:
        return None
    files, bad = _resolve(d, m)
    if bad:
        raise _mismatch(d, bad)
    return files


def _recover_locked(d: Path) -> None:
    try:
        m = _read_manifest(d)
    except ArtifactError:
        m = None
    if m is not None:
        for name, tmp in (m.get("pending") or {}).items():
            src = d / str(tmp)
            if src.is_file() and name in m["files"] and sha256(src) == m["files"][name]:
                os.replace(src, d / name)
    for p in d.iterdir():
        if _TEMP.match(p.name) and p.is_file():
            p.unlink(missing_ok=True)


def recover(directory: str | Path) -> None:
    """Finish an interrupted save (renames the committed temporaries) and delete stale temporaries."""
    d = Path(directory)
    if d.is_dir():
        with _locked(d, shared=False):
            _recover_locked(d)


def _score(meta: dict) -> tuple[bool, int]:
    """How good a saved policy is: converged first, then the proper steps of its last check."""
    res = meta.get("result") if isinstance(meta.get("result"), dict) else {}
    checks = res.get("checks") if isinstance(res.get("checks"), list) else []
    last = checks[-1] if checks and isinstance(checks[-1], dict) else {}
    proper = last.get("proper_steps", 0)
    ok = isinstance(proper, (int, float)) and math.isfinite(proper)
    return bool(res.get("converged", False)), int(proper) if ok else 0


def _steps(meta: dict) -> int:
    res = meta.get("result") if isinstance(meta.get("result"), dict) else {}
    n = res.get("learning_steps", 0)
    return int(n) if isinstance(n, (int, float)) and math.isfinite(n) else 0


def _describe(meta: dict) -> str:
    conv, proper = _score(meta)
    what = "a converged policy" if conv else f"a policy whose last check had {proper} proper steps"
    return f"{what} ({meta.get('algo', '?')}, seed {meta.get('seed', '?')}, {_steps(meta)} robot steps)"


def _saved_meta(d: Path) -> dict | None:
    try:
        files = committed_files(d)
        mp = files.get("meta.json") if files is not None else d / "meta.json"
        meta = json.loads(mp.read_text()) if mp is not None else None
    except (OSError, ValueError):
        return None  # nothing loadable there: nothing to protect
    return meta if isinstance(meta, dict) and meta.get("format") == FORMAT else None


def check_replace(directory: str | Path, meta: dict, overwrite: bool = False, starting: bool = False) -> None:
    """Raise :class:`ArtifactRefused` if saving ``meta``'s policy in ``directory`` would replace a better one.

    Allowed: nothing loadable there; ``overwrite``; a new policy at least as good (converged beats not
    converged, then more proper steps in the last check); or a later state of the same run (same
    ``run_id``, at least as many robot steps) — a run's own periodic saves and resumes. ``starting``:
    the check before learning, where the same run may start again (it is deterministic: its saves are
    refused until it has caught up with the saved one, then it saves the same policy).
    """
    d = Path(directory)
    old = _saved_meta(d) if d.is_dir() else None
    if old is None or overwrite:
        return
    same_run = old.get("run_id") is not None and old.get("run_id") == meta.get("run_id")
    if _score(meta) >= _score(old) or (same_run and (starting or _steps(meta) >= _steps(old))):
        return
    raise ArtifactRefused(
        f"{d}: holds {_describe(old)}{' of this same run' if same_run else ''}; refusing to "
        f"replace it with {_describe(meta)} (use --resume to continue that run, "
        f"--overwrite / overwrite:=true to replace it, or another output directory)"
    )


@dataclass
class Artifact:
    arrays: dict[str, np.ndarray]
    meta: dict[str, Any]
    directory: Path
    files: dict[str, Path] | None = None  # committed paths from the manifest (None: no manifest)

    @property
    def policy(self) -> np.ndarray:
        return self.arrays["policy"]

    @property
    def q(self) -> np.ndarray:
        return self.arrays["q"]

    @property
    def som_path(self) -> Path:
        return (self.files or {}).get("som.npz", self.directory / "som.npz")


def save(
    directory: str | Path,
    arrays: dict[str, np.ndarray],
    meta: dict[str, Any],
    som_file: str | Path | None = None,
    extra_files: dict[str, bytes] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write an artefact directory as one atomic unit (see the module docstring); ``extra_files``
    (e.g. ``metrics.json``) are part of it. Raises :class:`ArtifactRefused` (nothing written) if it
    would replace a better policy, unless ``overwrite``."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    for k, v in arrays.items():
        a = np.asarray(v)
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise ArtifactError(f"refusing to save {d}: array {k!r} has NaN/inf values")
    meta = dict(meta, format=FORMAT, version=VERSION)
    files: dict[str, bytes] = {}
    with _locked(d, shared=False):
        _recover_locked(d)
        check_replace(d, meta, overwrite)
        try:
            previous = set((_read_manifest(d) or {}).get("files", {}))
        except ArtifactError:
            previous = set()
        if som_file is not None:
            som_file = Path(som_file)
            files["som.npz"] = som_file.read_bytes()
            meta["som_sha256"] = hashlib.sha256(files["som.npz"]).hexdigest()
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        files["policy.npz"] = buf.getvalue()
        files["meta.json"] = (json.dumps(meta, indent=2, sort_keys=True, default=_json_default) + "\n").encode()
        for name, data in (extra_files or {}).items():
            if name in files or name == MANIFEST or "/" in name or name.startswith("."):
                raise ArtifactError(f"refusing to save {d}: bad extra file name {name!r}")
            files[name] = data
        temps = {}
        try:
            for name, data in files.items():
                temps[name] = _write_temp(d, name, data)
            digests = {name: hashlib.sha256(data).hexdigest() for name, data in files.items()}
            manifest = {
                "format": MANIFEST_FORMAT,
                "version": 1,
                "files": digests,
                "pending": {name: t.name for name, t in temps.items()},
            }
            atomic_write_bytes(d / MANIFEST, (json.dumps(manifest, indent=2) + "\n").encode())  # commit
        except BaseException:
            for t in temps.values():
                t.unlink(missing_ok=True)
            raise
        for name, t in temps.items():
            os.replace(t, d / name)
        for name in previous - set(files):  # files of the replaced unit that this one does not have
            if "/" not in name and name != MANIFEST:
                (d / name).unlink(missing_ok=True)
        _fsync_dir(d)
        del manifest["pending"]
        atomic_write_bytes(d / MANIFEST, (json.dumps(manifest, indent=2) + "\n").encode())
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
    with _locked(d, shared=True):
        return _load(d)


def _load(d: Path) -> Artifact:
    m = _read_manifest(d)  # None: an artefact from before manifests, read unverified
    files, bad = _resolve(d, m) if m is not None else (None, [])
    path = lambda name: (files or {}).get(name, d / name)  # noqa: E731
    mp = path("meta.json")
    if not mp.exists():
        raise ArtifactError(f"{d}: meta.json missing (not a saved policy, or the save was interrupted)")
    meta = load_json_file(mp, what="meta.json", expect=dict, max_bytes=MAX_JSON_BYTES, error=ArtifactError)
    if meta.get("format") != FORMAT:
        raise ArtifactError(f"{mp}: format {_short(meta.get('format'))}, expected {FORMAT!r}")
    if meta.get("version") != VERSION:
        raise ArtifactError(f"{mp}: version {_short(meta.get('version'))}, this rlga_ros reads version {VERSION}")
    _check_meta(meta, mp)
    pp = path("policy.npz")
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
    som = path("som.npz")
    if "som_sha256" in meta and som.exists():
        from .som import MAX_FILE_BYTES as som_cap

        if som.stat().st_size > som_cap:
            raise ArtifactError(f"{som}: larger than {som_cap >> 20} MiB (refused)")
        if sha256(som) != meta["som_sha256"]:
            raise ArtifactError(f"{som}: SHA-256 differs from meta.json: the encoder does not belong to this policy")
    if bad:  # readable, but not what was saved together
        raise _mismatch(d, bad)
    return Artifact(arrays=arrays, meta=meta, directory=d, files=files)


def require_meta(art: Artifact, *keys: str) -> None:
    """ArtifactError unless meta.json has every key (checked by ``load`` when present)."""
    missing = [k for k in keys if k not in art.meta]
    if missing:
        raise ArtifactError(
            f"{art.directory / 'meta.json'}: missing {', '.join(missing)} (not a policy a robot can run)"
        )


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
            raise ArtifactError(
                f"{mp}: actions must be an object {{angular_speeds: [...], linear_speed: v}}, got {_short(acts)}"
            )
        w = acts.get("angular_speeds")
        if not isinstance(w, list) or len(w) != na or not all(_is_num(x) for x in w):
            raise ArtifactError(
                f"{mp}: actions.angular_speeds must be {na} finite numbers (n_actions), got {_short(w)}"
            )
        if not _is_num(acts.get("linear_speed")) or not acts["linear_speed"] > 0:
            raise ArtifactError(
                f"{mp}: actions.linear_speed must be a finite number > 0, got {_short(acts.get('linear_speed'))}"
            )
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
