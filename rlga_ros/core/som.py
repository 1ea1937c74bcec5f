"""Two-layer Kohonen state encoder: 16 sonar readings -> one of ``n_states`` discrete states.

The paper (RL-GA with dynamic states) uses "a set of two-layered Kohonen networks [to]
translate the situations that the ultrasound sensors located on the front and right side of the
robot may detect into a finite set of 220 neurones - states".  This module implements that
encoder.

Design
------
Layer 1 - one self-organising map (SOM) per sonar group:
    ``front`` (default transducers 14, 15, 0, 1: the front / front-right arc) and ``right``
    (default 10, 11, 12, 13: the right side).  Each group's readings are clipped to
    ``[min_range, clip_range]`` (anything beyond ``clip_range`` is the same "far") and
    transformed to ``[0, 1]`` (``linear``: ``r / clip_range``; ``inverse``: ``min_range / r``
    rescaled, which spends resolution on near obstacles).  A small map per group
    (``first_shape``, 6 x 6 by default) compresses that side's geometry - distance and orientation
    of the wall - into a topologically ordered grid, independently of what the other side sees.

Layer 2 - one SOM over the *situations*:
    its input is the concatenation of the first-layer winners' normalised grid coordinates
    ``(row / (rows - 1), col / (cols - 1))`` of each group (4 numbers for two groups).  The second
    map (``second_shape``; default None = most square factorisation of ``n_states``, 220 ->
    20 x 11) learns which combinations of "front
    geometry" and "right geometry" actually occur, and how often, and spends its nodes on them.
    Its winner's row-major index is the state, ``0 .. n_states - 1``.  Using grid *coordinates*
    rather than raw readings keeps layer 2 small (4-D) and makes neighbouring layer-1 nodes -
    similar geometries - close in layer-2 input space, so the state map stays topological.

Training uses MiniSom, seeded (``numpy.random.SeedSequence(seed)`` gives one seed per map), so the
same data and config give identical weights.  Inference does not use MiniSom: the layer-1 winner
search is one (block-diagonal, both groups at once) matrix-vector product against precomputed
``-2 w`` / ``||w||^2`` terms (squared Euclidean distance, argmin; the reading transform is folded
into them), and because layer 2 only ever sees one of ``P ** 2`` discrete inputs
(``P`` = nodes per first-layer map), its winner for every combination of layer-1 winners is
precomputed into a lookup table (exactly the brute-force layer-2 winner).  ``encode`` therefore
costs a clip, one small product, an argmin and a list index: about 5 us per call.

Pure core: numpy + MiniSom only, no ROS imports.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import RlgaError
from .fields import ConfigError, param, validate
from .safe_load import load_json_text, load_npz

__all__ = [
    "EncoderConfig",
    "SomFileError",
    "StateEncoder",
    "auto_grid_shape",
    "train_encoder",
    "transform_groups",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "GROUPS",
]

FORMAT_NAME = "rlga_som"
FORMAT_VERSION = 1
#: Sonar groups of the first layer, in the order their coordinates enter the second layer.
GROUPS = ("front", "right")
_TRANSFORMS = ("linear", "inverse")
_INITS = ("pca", "random")
_BATCH_CHUNK = 65536
#: largest encoder file and array read (the shipped ones are ~30 KB; a 1000 x 1000 map of 16-D
#: weights would be 128 MB)
MAX_FILE_BYTES = 64 << 20
#: largest first-layer map and state count read from a file (the layer-2 lookup has nodes² entries)
MAX_FIRST_NODES = 1024
MAX_STATES = 100_000


class SomFileError(RlgaError, ValueError):
    """An encoder file is missing, unreadable or inconsistent; the message names the file."""


def auto_grid_shape(n: int) -> tuple[int, int]:
    """The most square ``(rows, cols)`` with ``rows * cols == n`` and ``rows >= cols``.

    220 -> (20, 11).  A prime ``n`` gives a 1-D map ``(n, 1)``.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n <= 0:
        raise ValueError(f"n_states: must be a positive integer, got {n!r}")
    n = int(n)
    for cols in range(math.isqrt(n), 0, -1):
        if n % cols == 0:
            return n // cols, cols
    raise AssertionError("unreachable")  # pragma: no cover


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


@dataclass(frozen=True)
class EncoderConfig:
    """Parameters of the two-layer encoder (all immutable; lists are turned into tuples)."""

    front_sonars: tuple[int, ...] = param(
        (14, 15, 0, 1),
        "transducers of the front group (i points at i * 22.5 deg CCW from the front; 12 = right)",
        0,
        63,
    )
    right_sonars: tuple[int, ...] = param((10, 11, 12, 13), "transducers of the right group", 0, 63)
    n_sonars: int = param(16, "length of a reading vector", 1, 64)
    min_range: float = param(
        0.15, "shortest reading the sonar reports [m]; readings are clipped up to it", 0.0, 10.0, lo_open=True
    )
    clip_range: float = param(1.2, "readings above this [m] all encode as the same 'far'", 0.0, 50.0, lo_open=True)
    transform: str = param(
        "linear",
        "'linear': x = r / clip_range; 'inverse': x = min_range / r rescaled to [0, 1] (1 = near)",
        choices=_TRANSFORMS,
    )
    first_shape: tuple[int, int] = param((6, 6), "(rows, cols) of each first-layer map (one per group)", 1, 1000)
    n_states: int = param(220, "number of states = nodes of the second-layer map", 2, MAX_STATES)
    second_shape: tuple[int, int] | None = param(
        None, "(rows, cols) of the second-layer map; None -> auto_grid_shape(n_states) (220 -> (20, 11))", 1, MAX_STATES
    )
    init: str = param(
        "pca",
        "MiniSom weight initialisation: 'pca' (deterministic) or 'random' (samples from the data)",
        choices=_INITS,
    )
    first_iterations: int = param(
        5000, "training iterations (one sample each, random order) of each first-layer map", 1, 10**8
    )
    second_iterations: int = param(10000, "training iterations of the second-layer map", 1, 10**8)
    first_sigma: float = param(
        1.5, "initial neighbourhood radius of the first-layer maps (decays to a third)", 0.0, 1000.0, lo_open=True
    )
    second_sigma: float = param(3.0, "initial neighbourhood radius of the second-layer map", 0.0, 1000.0, lo_open=True)
    learning_rate: float = param(0.5, "initial learning rate (all maps; decays to a third)", 0.0, 100.0, lo_open=True)
    seed: int = param(0, "training seed (non-negative integer)", 0, 2**63 - 1)

    def __post_init__(self) -> None:
        for name in ("front_sonars", "right_sonars", "first_shape", "second_shape"):
            value = getattr(self, name)
            if isinstance(value, (list, np.ndarray)):
                items = value.tolist() if isinstance(value, np.ndarray) else value
                object.__setattr__(self, name, tuple(items))

    # -- derived -------------------------------------------------------------------------------
    @property
    def second_grid(self) -> tuple[int, int]:
        """The second-layer map shape actually used."""
        if self.second_shape is None:
            return auto_grid_shape(self.n_states)
        return (int(self.second_shape[0]), int(self.second_shape[1]))

    @property
    def first_nodes(self) -> int:
        """Nodes per first-layer map."""
        return int(self.first_shape[0]) * int(self.first_shape[1])

    def group_sonars(self) -> dict[str, tuple[int, ...]]:
        """``{'front': (...), 'right': (...)}`` in ``GROUPS`` order."""
        return {"front": tuple(self.front_sonars), "right": tuple(self.right_sonars)}

    # -- validation ----------------------------------------------------------------------------
    def validate(self) -> EncoderConfig:
        """Raise ``ValueError`` (a ConfigError) naming the offending field: each field against its
        :func:`~.fields.param` range, then the relations between fields; return ``self`` when valid."""
        validate(self)
        for name in ("front_sonars", "right_sonars"):
            sonars = getattr(self, name)
            bad = [i for i in sonars if not 0 <= i < self.n_sonars]
            if bad:
                raise ConfigError(f"{name}: sonar index {bad[0]!r} is not an integer in [0, {self.n_sonars - 1}]")
            if len(set(sonars)) != len(sonars):
                raise ConfigError(f"{name}: duplicate sonar indices in {sonars!r}")
            if self.init == "pca" and len(sonars) < 2:
                raise ConfigError(f"{name}: init='pca' needs at least 2 sonars per group")
        if self.clip_range <= self.min_range:
            raise ConfigError(f"clip_range: must be a number > min_range ({self.min_range}), got {self.clip_range!r}")
        for name in ("first_shape", "second_shape"):
            shape = getattr(self, name)
            if shape is None and name == "second_shape":
                continue
            if not isinstance(shape, tuple) or len(shape) != 2 or not all(_is_int(v) for v in shape):
                raise ConfigError(f"{name}: must be two positive integers (rows, cols), got {shape!r}")
        if self.first_nodes < 2:
            raise ConfigError(f"first_shape: a map needs at least 2 nodes, got {self.first_shape!r}")
        if self.second_shape is not None and self.second_shape[0] * self.second_shape[1] != self.n_states:
            raise ConfigError(
                f"second_shape: {self.second_shape!r} has "
                f"{self.second_shape[0] * self.second_shape[1]} nodes but n_states is {self.n_states}"
            )
        return self

    # -- (de)serialisation ---------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (tuples become lists)."""
        d = dataclasses.asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = [int(x) for x in v]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EncoderConfig:
        """Inverse of ``to_dict``; unknown keys raise ``ValueError``.  Does not validate."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown encoder config field(s): {', '.join(unknown)}")
        return cls(**d)


# ---------------------------------------------------------------------------------------------
# Reading transform (shared by training, inference and tests)
# ---------------------------------------------------------------------------------------------
def _affine(config: EncoderConfig) -> tuple[float, float]:
    """``x = a * f(r) + b`` with ``f`` identity ('linear') or reciprocal ('inverse')."""
    m, c = float(config.min_range), float(config.clip_range)
    if config.transform == "linear":
        return 1.0 / c, 0.0
    # inverse: x = (m / r - m / c) / (1 - m / c): 0 at clip_range, 1 at min_range
    span = 1.0 - m / c
    return m / span, -(m / c) / span


def transform_groups(readings: np.ndarray, config: EncoderConfig) -> tuple[np.ndarray, ...]:
    """Transformed inputs of each first-layer map, in ``GROUPS`` order: arrays ``(N, k_group)``.

    ``readings`` is ``(N, n_sonars)`` (or ``(n_sonars,)``, treated as N = 1); values are clipped
    to ``[min_range, clip_range]`` before the transform.  No validation beyond shape.
    """
    r = np.atleast_2d(np.asarray(readings, dtype=np.float64))
    r = np.clip(r, config.min_range, config.clip_range)
    a, b = _affine(config)
    f = r if config.transform == "linear" else 1.0 / r
    x = a * f + b
    return tuple(x[:, list(s)] for s in config.group_sonars().values())


def _grid_coords(shape: tuple[int, int]) -> np.ndarray:
    """Normalised ``(row / (rows-1), col / (cols-1))`` of every node, row-major, ``(M, 2)``."""
    rows, cols = shape
    rr, cc = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    return np.stack([rr.ravel() / max(rows - 1, 1), cc.ravel() / max(cols - 1, 1)], axis=1).astype(np.float64)


def _winners(x: np.ndarray, w_flat: np.ndarray) -> np.ndarray:
    """Row-major winner index of each row of ``x`` (``(N, d)``) against ``w_flat`` (``(M, d)``)."""
    d = (w_flat * w_flat).sum(axis=1)[None, :] - 2.0 * (x @ w_flat.T)
    return d.argmin(axis=1)


# ---------------------------------------------------------------------------------------------
# The encoder
# ---------------------------------------------------------------------------------------------
class StateEncoder:
    """A trained two-layer encoder.  Build it with ``train_encoder`` or ``StateEncoder.load``.

    ``weights`` maps ``'front'``, ``'right'`` -> ``(rows, cols, k_group)`` and ``'second'`` ->
    ``(rows2, cols2, 2 * len(GROUPS))`` arrays (MiniSom layout: ``w[i, j]`` is node
    ``i * cols + j``).
    """

    def __init__(
        self, config: EncoderConfig, weights: dict[str, np.ndarray], metadata: dict[str, Any] | None = None
    ) -> None:
        config.validate()
        self._config = config
        self._metadata = dict(metadata or {})
        groups = config.group_sonars()
        expected = {g: (*config.first_shape, len(s)) for g, s in groups.items()}
        expected["second"] = (*config.second_grid, 2 * len(GROUPS))
        if set(weights) != set(expected):
            raise ValueError(f"weights: expected keys {sorted(expected)}, got {sorted(weights)}")
        self._weights: dict[str, np.ndarray] = {}
        for name, shape in expected.items():
            w = np.array(weights[name], dtype=np.float64)  # private copy
            if w.shape != tuple(shape):
                raise ValueError(f"weights[{name!r}]: shape {w.shape} does not match the config {tuple(shape)}")
            if not np.isfinite(w).all():
                raise ValueError(f"weights[{name!r}]: contains NaN or inf")
            w.setflags(write=False)
            self._weights[name] = w
        self._prepare()

    # -- precomputation ----------------------------------------------------------------------
    def _prepare(self) -> None:
        cfg = self._config
        groups = cfg.group_sonars()
        p = cfg.first_nodes
        sel = np.concatenate([np.asarray(s, dtype=np.intp) for s in groups.values()])
        a, b = _affine(cfg)
        # score_j = ||w_j||^2 - 2 w_j . (a f(r) + b) = c_j + m_j . f(r), block-diagonal over groups
        m1 = np.zeros((len(GROUPS) * p, sel.size))
        c1 = np.empty(len(GROUPS) * p)
        col = 0
        for gi, g in enumerate(GROUPS):
            w = self._weights[g].reshape(p, -1)
            k = w.shape[1]
            m1[gi * p : (gi + 1) * p, col : col + k] = -2.0 * a * w
            c1[gi * p : (gi + 1) * p] = (w * w).sum(axis=1) - 2.0 * b * w.sum(axis=1)
            col += k
        self._sel = sel
        self._m1 = np.ascontiguousarray(m1)
        self._c1 = c1
        self._p = p
        self._lo, self._hi = float(cfg.min_range), float(cfg.clip_range)
        self._inverse = cfg.transform == "inverse"
        self._in_shape = (int(cfg.n_sonars),)
        # layer 2: winner for every combination of layer-1 winners (front-major), P**2 entries
        coords = _grid_coords(tuple(cfg.first_shape))
        w2 = self._weights["second"].reshape(-1, 2 * len(GROUPS))
        table = np.empty(p ** len(GROUPS), dtype=np.int64)
        combos = np.arange(table.size)
        for start in range(0, table.size, _BATCH_CHUNK):
            idx = combos[start : start + _BATCH_CHUNK]
            z = np.concatenate([coords[idx // p], coords[idx % p]], axis=1)
            table[start : start + idx.size] = _winners(z, w2)
        table.setflags(write=False)
        self._table = table
        self._table_list = table.tolist()  # python ints: cheapest lookup in encode()
        self._coords = coords

    # -- properties ----------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        return int(self._config.n_states)

    @property
    def config(self) -> EncoderConfig:
        return self._config

    @property
    def metadata(self) -> dict[str, Any]:
        """Training facts (copy): samples, quantisation errors, states used, seed, versions."""
        return json.loads(json.dumps(self._metadata))

    @property
    def weights(self) -> dict[str, np.ndarray]:
        """Read-only weight arrays of each map (see class docstring)."""
        return dict(self._weights)

    @property
    def second_shape(self) -> tuple[int, int]:
        """(rows, cols) of the state map; state ``s`` is node ``divmod(s, cols)``."""
        return self._config.second_grid

    # -- inference -----------------------------------------------------------------------------
    def encode(self, readings: np.ndarray) -> int:
        """State (``0 .. n_states-1``) of one reading vector ``(n_sonars,)`` in metres."""
        x = np.asarray(readings, dtype=np.float64)
        if x.shape != self._in_shape:
            raise ValueError(f"encode: readings must have shape {self._in_shape}, got {x.shape}")
        if not np.isfinite(x).all():
            raise ValueError("encode: readings contain NaN or inf")
        r = x[self._sel].clip(self._lo, self._hi)
        if self._inverse:
            r = 1.0 / r
        s = self._m1 @ r
        s += self._c1
        w = s.reshape(len(GROUPS), self._p).argmin(axis=1)
        return self._table_list[int(w[0]) * self._p + int(w[1])]

    def first_layer_winners(self, readings: np.ndarray) -> np.ndarray:
        """Row-major first-layer winner per group: ``(N, len(GROUPS))`` int64."""
        x = self._check_batch(readings, "first_layer_winners")
        out = np.empty((x.shape[0], len(GROUPS)), dtype=np.int64)
        for start in range(0, x.shape[0], _BATCH_CHUNK):
            r = x[start : start + _BATCH_CHUNK][:, self._sel].clip(self._lo, self._hi)
            if self._inverse:
                r = 1.0 / r
            s = r @ self._m1.T
            s += self._c1
            s = s.reshape(r.shape[0], len(GROUPS), self._p)
            out[start : start + r.shape[0]] = s.argmin(axis=2)
        return out

    def encode_batch(self, readings: np.ndarray) -> np.ndarray:
        """States ``(N,)`` int64 of ``(N, n_sonars)`` readings; equal to ``encode`` row by row."""
        w = self.first_layer_winners(readings)
        return self._table[w[:, 0] * self._p + w[:, 1]]

    def state_usage(self, readings: np.ndarray) -> np.ndarray:
        """How many of the ``(N, n_sonars)`` readings fall in each state: ``(n_states,)``."""
        return np.bincount(self.encode_batch(readings), minlength=self.n_states).astype(np.int64)

    def _check_batch(self, readings: np.ndarray, who: str) -> np.ndarray:
        x = np.asarray(readings, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self._in_shape[0]:
            raise ValueError(f"{who}: readings must have shape (N, {self._in_shape[0]}), got {x.shape}")
        if not np.isfinite(x).all():
            bad = int(np.flatnonzero(~np.isfinite(x).all(axis=1))[0])
            raise ValueError(f"{who}: readings contain NaN or inf (first bad row {bad})")
        return x

    # -- persistence ---------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write one ``.npz`` (weights + JSON ``meta``) at exactly ``path``, atomically.

        The data goes to a temporary file in the same directory, is fsync'ed, then
        ``os.replace``d over ``path``: a crash leaves either the old file or the new one.
        """
        path = Path(path)
        meta = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "config": self._config.to_dict(),
            "metadata": self._metadata,
        }
        arrays = {f"w_{name}": w for name, w in self._weights.items()}
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent if str(path.parent) else ".")
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
            raise
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> StateEncoder:
        """Read a file written by ``save``; any problem raises ``SomFileError`` naming the file."""
        path = Path(path)

        def fail(problem: str) -> SomFileError:
            return SomFileError(f"{path}: {problem}")

        if not path.is_file():
            raise fail("no such encoder file")
        # headers (shape, dtype, size) checked before any array is read; no pickles (safe_load)
        contents = load_npz(
            path,
            max_file_bytes=MAX_FILE_BYTES,
            max_array_bytes=MAX_FILE_BYTES,
            max_total_bytes=MAX_FILE_BYTES,
            what="encoder file",
            error=SomFileError,
        )
        if "meta" not in contents:
            raise fail("no 'meta' field: not an rlga_som encoder file")
        raw = contents.pop("meta")
        if raw.dtype.kind != "U" or raw.shape != ():
            raise fail(f"'meta' must be one JSON string, got a {raw.dtype} array of shape {raw.shape}")
        meta = load_json_text(str(raw[()]), f"{path}: 'meta'", expect=dict, error=SomFileError)
        if meta.get("format") != FORMAT_NAME:
            raise fail(
                f"format is {meta.get('format') if isinstance(meta, dict) else None!r}, expected {FORMAT_NAME!r}"
            )
        if meta.get("version") != FORMAT_VERSION:
            raise fail(f"unsupported version {meta.get('version')!r} (this code reads version {FORMAT_VERSION})")
        try:
            config = EncoderConfig.from_dict(dict(meta.get("config") or {})).validate()
        except (TypeError, ValueError) as e:
            raise fail(f"invalid config: {e}") from e
        if config.first_nodes > MAX_FIRST_NODES or config.n_states > MAX_STATES:
            raise fail(
                f"invalid config: first_shape {tuple(config.first_shape)} ({config.first_nodes} nodes) / "
                f"n_states {config.n_states}: at most {MAX_FIRST_NODES} / {MAX_STATES} are read (the "
                f"lookup table grows with the square of the nodes)"
            )
        weights = {}
        for key, w in contents.items():
            if not key.startswith("w_"):
                raise fail(f"unexpected field {key!r}")
            if not np.issubdtype(w.dtype, np.floating):
                raise fail(f"{key}: weights have dtype {w.dtype}, expected floating point")
            weights[key[2:]] = w
        try:
            return cls(config, weights, meta.get("metadata") or {})
        except ValueError as e:
            raise fail(str(e)) from e

    def __repr__(self) -> str:
        c = self._config
        return (
            f"StateEncoder(n_states={c.n_states}, second_shape={c.second_grid}, "
            f"first_shape={tuple(c.first_shape)}, transform={c.transform!r})"
        )


# ---------------------------------------------------------------------------------------------
# Training
# ---------------------------------------------------------------------------------------------
def _check_training_data(readings: np.ndarray, config: EncoderConfig) -> np.ndarray:
    x = np.asarray(readings)
    if x.ndim != 2 or x.shape[1] != config.n_sonars:
        raise ValueError(f"readings: must have shape (N, {config.n_sonars}), got {x.shape}")
    if not np.issubdtype(x.dtype, np.number) or np.issubdtype(x.dtype, np.complexfloating):
        raise ValueError(f"readings: must be real numbers, got dtype {x.dtype}")
    x = x.astype(np.float64)
    finite = np.isfinite(x)
    if not finite.all():
        row = int(np.flatnonzero(~finite.all(axis=1))[0])
        raise ValueError(f"readings: {int((~finite).sum())} NaN/inf value(s) (first in row {row})")
    if (x < 0).any():
        row = int(np.flatnonzero((x < 0).any(axis=1))[0])
        raise ValueError(f"readings: {int((x < 0).sum())} negative value(s) (first in row {row})")
    need = max(config.first_nodes, config.n_states)
    if x.shape[0] < need:
        raise ValueError(f"readings: {x.shape[0]} samples is fewer than the {need} nodes of the largest map")
    return x


def _train_map(
    data: np.ndarray, shape: tuple[int, int], sigma: float, config: EncoderConfig, iterations: int, seed: int
) -> tuple[np.ndarray, float]:
    from minisom import MiniSom  # training-only dependency

    som = MiniSom(
        int(shape[0]),
        int(shape[1]),
        data.shape[1],
        sigma=float(sigma),
        learning_rate=float(config.learning_rate),
        random_seed=int(seed),
    )
    if config.init == "pca":
        som.pca_weights_init(data)
    else:
        som.random_weights_init(data)
    som.train(data, int(iterations), random_order=True)
    weights = np.array(som.get_weights(), dtype=np.float64)
    return weights, float(som.quantization_error(data))


def train_encoder(readings: np.ndarray, config: EncoderConfig | None = None) -> StateEncoder:
    """Train both layers on ``(N, n_sonars)`` readings [m]; deterministic given data and config.

    Raises ``ValueError`` for an invalid config or bad data (wrong shape, NaN/inf, negative
    readings, fewer samples than nodes).
    """
    config = (config or EncoderConfig()).validate()
    x = _check_training_data(readings, config)
    seeds = np.random.SeedSequence(int(config.seed)).generate_state(len(GROUPS) + 1)
    inputs = transform_groups(x, config)
    weights: dict[str, np.ndarray] = {}
    qe: dict[str, float] = {}
    for gi, g in enumerate(GROUPS):
        weights[g], qe[g] = _train_map(
            inputs[gi], tuple(config.first_shape), config.first_sigma, config, config.first_iterations, int(seeds[gi])
        )
    coords = _grid_coords(tuple(config.first_shape))
    p = config.first_nodes
    z = np.concatenate([coords[_winners(inputs[gi], weights[g].reshape(p, -1))] for gi, g in enumerate(GROUPS)], axis=1)
    weights["second"], qe["second"] = _train_map(
        z, config.second_grid, config.second_sigma, config, config.second_iterations, int(seeds[-1])
    )
    encoder = StateEncoder(config, weights)
    usage = encoder.state_usage(x)
    encoder._metadata = {
        "trained_samples": int(x.shape[0]),
        "quantization_error": qe,
        "states_used": int((usage > 0).sum()),
        "distinct_first_layer_pairs": int(np.unique(z, axis=0).shape[0]),
        "seed": int(config.seed),
        "minisom_version": _version("minisom"),
        "numpy_version": np.__version__,
    }
    return encoder


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover
        return "unknown"
