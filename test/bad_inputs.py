"""The bad-input corpus: hundreds of generated hostile or broken inputs, each of which must be refused cleanly.

A *case* is a callable that feeds one bad input to the real loader / command / node, the exception types
that count as a clean refusal, and the strings its message must contain (the file, key or parameter).
:func:`run_cases` runs cases and sorts each outcome into one of:

- ``clean``      the expected error type, one line, naming what it must name, memory under the cap;
- ``traceback``  any other exception (what a user would see as a traceback);
- ``accepted``   no error at all: a silent wrong result;
- ``message``    the right type but a message that is multi-line, too long or names the wrong thing;
- ``memory``     peak traced memory (tracemalloc: Python objects and numpy buffers) over the cap;
- ``hang``       more than ``CPU_LIMIT_S`` CPU seconds (ITIMER_PROF: CPU time, so a busy machine does
                 not make a case "hang").

Run as a script (the tests do, in a subprocess with RLIMIT_AS set), one group per process::

    python test/bad_inputs.py core --work DIR --json OUT      # files, --set, rlga options (no ROS)
    python test/bad_inputs.py ros --work DIR --json OUT       # node parameters at start-up and at runtime,
                                                              # malformed messages (rclpy, one process)

The numbers in docs/BAD_INPUT.md come from ``test/test_bad_input_corpus.py`` (it prints the table).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import math
import os
import resource
import signal
import sys
import time
import tracemalloc
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

MEMORY_CAP = 500 << 20  # bytes, per case
CPU_LIMIT_S = 60.0  # per case: a "hang" (CPU time, immune to a busy machine)
MAX_MESSAGE = 700  # characters of a one-line error


@dataclass
class Case:
    kind: str
    name: str
    fn: Callable[[], Any]
    expect: tuple[type, ...]
    needles: tuple = ()  # each must be in the message; a tuple element: one of its strings must


@dataclass
class Outcome:
    kind: str
    name: str
    result: str
    detail: str = ""
    peak_bytes: int = 0
    cpu_s: float = 0.0


class Hang(BaseException):
    """Raised by the CPU-time alarm."""


class CliError(Exception):
    """``rlga`` returned 2 with a one-line error: the message is its stderr."""


class Accepted(Exception):
    """The bad input was taken as if it were good (a silent wrong result)."""


class Rejected(Exception):
    """A node refused a runtime parameter change or dropped a malformed message (message: the reason)."""


def _alarm(_sig, _frame):
    raise Hang()


def run_cases(cases: list[Case]) -> list[Outcome]:
    """Run every case in this process, measuring traced memory and CPU time per case."""
    signal.signal(signal.SIGPROF, _alarm)
    if not tracemalloc.is_tracing():
        tracemalloc.start()
    out = []
    for c in cases:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        t0 = time.process_time()
        signal.setitimer(signal.ITIMER_PROF, CPU_LIMIT_S)
        result, detail = "accepted", "no error"
        try:
            c.fn()
        except Hang:
            result, detail = "hang", f"more than {CPU_LIMIT_S} s CPU"
        except Accepted as e:
            result, detail = "accepted", str(e)
        except c.expect as e:
            msg = str(e)
            missing = [n for n in c.needles if not (any(x in msg for x in n) if isinstance(n, tuple) else n in msg)]
            if "\n" in msg.strip() or len(msg) > MAX_MESSAGE or not msg.strip():
                result, detail = "message", f"not one line of <= {MAX_MESSAGE} characters: {msg[:300]!r}"
            elif missing:
                result, detail = "message", f"does not name {missing}: {msg[:300]}"
            elif "Traceback" in msg:
                result, detail = "traceback", msg[:300]
            else:
                result, detail = "clean", msg
        except BaseException as e:  # noqa: BLE001 - the point is to catch what a user would see
            if isinstance(e, KeyboardInterrupt):
                raise
            result, detail = "traceback", f"{type(e).__name__}: {str(e)[:300]}"
        finally:
            signal.setitimer(signal.ITIMER_PROF, 0)
        peak = tracemalloc.get_traced_memory()[1] - base
        if result == "clean" and peak > MEMORY_CAP:
            result, detail = "memory", f"peak {peak / 2**20:.0f} MB"
        out.append(Outcome(c.kind, c.name, result, detail[:400], int(peak), time.process_time() - t0))
    return out


# ================================================================================================
# Inputs shared by the generators

GOOD_MAP = """\
format: rlga_map/1
name: box
walls:
  - points: [[0, 0], [8, 0], [8, 6], [0, 6]]
    closed: true
  - points: [[0, 3], [3.5, 3]]
  - points: [[4.5, 3], [8, 3]]
door: {center: [4.0, 3.0], width: 1.0, normal_deg: 90}
start_region: [[3, 1], [5, 1], [5, 2], [3, 2]]
starts:
  - [1.0, 1.0, 0]
  - [6.0, 4.5, 180]
"""

BILLION_LAUGHS = "a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n" + "".join(
    f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 9)}]\n" for i in range(8)
)

BIG_INT = "9" * 400


def _write(path: Path, data: str | bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, str):
        path.write_text(data)
    else:
        path.write_bytes(data)
    return path


def _sparse(path: Path, size: int) -> Path:
    """A file of ``size`` bytes that takes no disk space (a size cap must refuse it without reading it)."""
    with open(path, "wb") as fh:
        fh.truncate(size)
    return path


# ================================================================================================
# Maps


def map_cases(work: Path) -> list[Case]:
    from rlga_ros.core.maps import MapError, load_map, parse_map

    cases: list[Case] = []

    def text(name: str, t: str, *needles: str) -> None:
        cases.append(
            Case("map", name, lambda t=t: parse_map(t, "/maps/bad.yaml"), (MapError,), ("bad.yaml",) + needles)
        )

    def file(name: str, data: str | bytes, *needles: str) -> None:
        p = _write(work / "maps" / f"{name}.yaml", data)
        cases.append(Case("map", name, lambda p=p: load_map(p), (MapError,), (p.name,) + needles))

    g = GOOD_MAP
    parse_map(g, "good.yaml")  # the base must be good, or every case below is meaningless
    # document level
    for name, t in [("empty", ""), ("list", "- 1\n- 2\n"), ("scalar", "hello\n"), ("number", "42\n"), ("null", "~\n")]:
        text(f"doc-{name}", t, "document")
    blocks = {
        "format": "format: rlga_map/1\n",
        "name": "name: box\n",
        "walls": g[g.index("walls:") : g.index("door:")],
        "starts": g[g.index("starts:") :],
    }
    for key, block in blocks.items():
        text(f"missing-{key}", g.replace(block, ""), key)
    text("unknown-key", g + "colour: red\n", "colour")
    text("format-v2", g.replace("rlga_map/1", "rlga_map/2"), "rlga_map/2")
    text("format-number", g.replace("rlga_map/1", "1"), "format")
    text("name-empty", g.replace("name: box", "name: ''"), "name")
    text("name-list", g.replace("name: box", "name: [a, b]"), "name")
    text("description-number", g.replace("name: box", "name: box\ndescription: 5"), "description")
    text("wall_side-up", g + "wall_side: up\n", "wall_side")
    text("spread-200", g + "start_heading_spread_deg: 200\n", "start_heading_spread_deg")
    # walls structure
    text("walls-scalar", g.replace(g[g.index("walls:") : g.index("door:")], "walls: 5\n"), "walls")
    text("walls-empty", g.replace(g[g.index("walls:") : g.index("door:")], "walls: []\n"), "walls")
    text("wall-scalar", g.replace("  - points: [[0, 3], [3.5, 3]]", "  - 7"), "walls.1")
    text("wall-no-points", g.replace("  - points: [[0, 3], [3.5, 3]]", "  - closed: false"), "points")
    text(
        "wall-unknown-key",
        g.replace("  - points: [[0, 3], [3.5, 3]]", "  - points: [[0, 3], [3.5, 3]]\n    height: 2"),
        "height",
    )
    text("wall-closed-yes", g.replace("    closed: true", "    closed: 'yes'"), "closed")
    text("points-scalar", g.replace("[[0, 3], [3.5, 3]]", "3"), "points")
    text("points-one", g.replace("[[0, 3], [3.5, 3]]", "[[0, 3]]"), "at least 2")
    text(
        "closed-two-points",
        g.replace("  - points: [[0, 3], [3.5, 3]]", "  - points: [[1, 4], [2, 4]]\n    closed: true"),
        "at least 3",
    )
    text("zero-length", g.replace("[[0, 3], [3.5, 3]]", "[[1, 3], [1, 3], [3.5, 3]]"), "zero-length")
    # coordinates: every place a coordinate appears x every kind of bad number
    places = {
        "outer": ("[8, 0]", "[{v}, 0]", "walls.0.points.1"),
        "inner": ("[3.5, 3]", "[{v}, 3]", "walls.1.points.1"),
        "start": ("[1.0, 1.0, 0]", "[{v}, 1.0, 0]", "starts.0"),
        "door": ("center: [4.0, 3.0]", "center: [{v}, 3.0]", "door.center"),
        "region": ("[[3, 1], [5, 1]", "[[{v}, 1], [5, 1]", "start_region.0"),
    }
    values = {
        "nan": ".nan",
        "inf": ".inf",
        "-inf": "-.inf",
        "text": "abc",
        "null": "~",
        "bool": "true",
        "list": "[1]",
        "1e300": "1.0e+300",
        "-2000": "-2000.0",
        "1001": "1001",
        "bigint": BIG_INT,
        "1e400": "1.0e+400",
        "map": "{x: 1}",
    }
    for pname, (old, new, where) in places.items():
        for vname, v in values.items():
            text(f"coord-{pname}-{vname}", g.replace(old, new.format(v=v)), where)
    text("point-3d", g.replace("[8, 0]", "[8, 0, 1]"), "walls.0.points.1")
    text("point-1d", g.replace("[8, 0]", "[8]"), "walls.0.points.1")
    text("start-2-values", g.replace("[1.0, 1.0, 0]", "[1.0, 1.0]"), "starts.0")
    text("start-heading-huge", g.replace("[1.0, 1.0, 0]", "[1.0, 1.0, 1.0e+6]"), "starts.0")
    # outer boundary
    text("outer-open", g.replace("    closed: true\n", "", 1), "walls.0", "closed")
    text(
        "outer-bowtie",
        g.replace("[[0, 0], [8, 0], [8, 6], [0, 6]]", "[[0, 0], [8, 6], [8, 0], [0, 6]]"),
        "walls.0",
        "crosses itself",
    )
    text(
        "outer-fold-back",
        g.replace("[[0, 0], [8, 0], [8, 6], [0, 6]]", "[[0, 0], [8, 0], [4, 0], [8, 6], [0, 6]]"),
        "walls.0",
        "crosses itself",
    )
    text(
        "outer-figure-8",
        g.replace("[[0, 0], [8, 0], [8, 6], [0, 6]]", "[[0, 0], [4, 3], [8, 0], [8, 6], [4, 3], [0, 6]]"),
        "walls.0",
        "crosses itself",
    )
    text(
        "outer-overlap",
        g.replace(
            "[[0, 0], [8, 0], [8, 6], [0, 6]]", "[[0, 0], [8, 0], [8, 6], [2, 6], [2, 0.0], [1, 0.0], [1, 6], [0, 6]]"
        ),
        "walls.0",
        "crosses itself",
    )
    text("outer-collinear", g.replace("[[0, 0], [8, 0], [8, 6], [0, 6]]", "[[0, 0], [4, 0], [8, 0]]"), "walls.0")
    text("inner-outside", g.replace("[[0, 3], [3.5, 3]]", "[[9, 3], [12, 3]]"), "walls.1", "outside the outer wall")
    text(
        "inner-half-outside",
        g.replace("[[0, 3], [3.5, 3]]", "[[0, 3], [-3.5, 3]]"),
        "walls.1",
        "outside the outer wall",
    )
    # starts
    text("starts-empty", g[: g.index("starts:")] + "starts: []\n", "starts")
    text("starts-scalar", g[: g.index("starts:")] + "starts: 3\n", "starts")
    text("start-outside", g.replace("[1.0, 1.0, 0]", "[20.0, 1.0, 0]"), "starts.0", "outside")
    text("start-far-outside", g.replace("[1.0, 1.0, 0]", "[100.0, 100.0, 0]"), "starts.0", "outside")
    text("start-in-wall", g.replace("[1.0, 1.0, 0]", "[0.1, 1.0, 0]"), "starts.0", "inside a wall")
    text("start-on-inner-wall", g.replace("[1.0, 1.0, 0]", "[2.0, 3.0, 0]"), "starts.0", "inside a wall")
    text("starts-1001", g[: g.index("starts:")] + "starts:\n" + "  - [1.0, 1.0, 0]\n" * 1001, "starts", "1000")
    # door and region
    text("door-scalar", g.replace("door: {center: [4.0, 3.0], width: 1.0, normal_deg: 90}", "door: 1"), "door")
    text("door-no-width", g.replace("width: 1.0, ", ""), "door", "width")
    text("door-width-0", g.replace("width: 1.0", "width: 0"), "door.width")
    text("door-width-negative", g.replace("width: 1.0", "width: -1.0"), "door.width")
    text("door-width-huge", g.replace("width: 1.0", "width: 1.0e+9"), "door.width")
    text("door-not-on-gap", g.replace("width: 1.0", "width: 0.6"), "door", "not on a wall gap")
    text("door-blocked", g.replace("door:", "  - points: [[4.0, 2.5], [4.0, 3.5]]\ndoor:"), "door", "crosses")
    text("door-normal-text", g.replace("normal_deg: 90", "normal_deg: up"), "door.normal_deg")
    text("region-2-points", g.replace("[[3, 1], [5, 1], [5, 2], [3, 2]]", "[[3, 1], [5, 1]]"), "start_region")
    text("region-zero-area", g.replace("[[3, 1], [5, 1], [5, 2], [3, 2]]", "[[3, 1], [4, 1], [5, 1]]"), "start_region")
    text("region-wrong-side", g.replace("[[3, 1], [5, 1], [5, 2], [3, 2]]", "[[3, 4], [5, 4], [5, 5]]"), "start_region")
    text(
        "region-outside",
        g.replace("[[3, 1], [5, 1], [5, 2], [3, 2]]", "[[3, -1], [5, -1], [5, 2], [3, 2]]"),
        "start_region.0",
        "outside",
    )
    text(
        "region-1001",
        g.replace("[[3, 1], [5, 1], [5, 2], [3, 2]]", str([[3 + i / 1000, 1 + (i % 2)] for i in range(1001)])),
        "start_region",
        "1000",
    )
    # size caps
    n = 10_001
    ring = [
        [round(400 * math.cos(2 * math.pi * i / n), 5), round(300 * math.sin(2 * math.pi * i / n), 5)] for i in range(n)
    ]
    text("segments-10001", g.replace("[[0, 0], [8, 0], [8, 6], [0, 6]]", json.dumps(ring)), "walls", "10000")
    text(
        "walls-10001",
        g.replace(g[g.index("walls:") : g.index("door:")], "walls:\n" + "  - points: [[1, 1], [2, 2]]\n" * 10_001),
        "walls",
        "10000",
    )
    file(
        "walls-1e6",
        "format: rlga_map/1\nname: big\nwalls:\n" + "  - {points: [[1, 1], [2, 2]]}\n" * 60_000,
        "larger than",
    )
    file("padded-2MB", g + "#" * (2 << 20) + "\n", "larger than")
    big = work / "maps" / "sparse-1GB.yaml"
    big.parent.mkdir(parents=True, exist_ok=True)
    _sparse(big, 1 << 30)
    cases.append(Case("map", "sparse-1GB", lambda: load_map(big), (MapError,), ("sparse-1GB.yaml", "larger than")))
    # YAML-level attacks
    text("alias-billion-laughs", BILLION_LAUGHS, "expands to more than")
    text("alias-wide", "a: &a [1, 2]\nb: [" + ", ".join(["*a"] * 101) + "]\n", "aliases")
    text("alias-recursive", "a: &a [1, *a]\n", "recursive")
    text("alias-recursive-map", "a: &a {b: *a}\n", "recursive")
    text(
        "alias-merge-bomb",
        "a: &a {x: 1, y: 2}\n"
        + "".join(
            f"m{i}: &m{i} {{<<: [*{'a' if i == 0 else 'm' + str(i - 1)}]," + f" z{i}: {i}}}\n" for i in range(200)
        ),
        "refused",
    )
    text(
        "alias-517-bytes",
        "a: &a [x,x,x,x,x,x,x,x,x,x]\n"
        + "".join(f"{c}: &{c} [{','.join(['*' + p] * 10)}]\n" for p, c in zip("abcdefgh", "bcdefghi")),
        "expands to more than",
    )
    text("nesting-100", "walls: " + "[" * 100 + "]" * 100 + "\n", "nested")
    text("nesting-5000", "walls: " + "[" * 5000 + "]" * 5000 + "\n", "bad.yaml")
    text("nesting-block-200", "".join("  " * i + f"k{i}:\n" for i in range(200)) + "  " * 200 + "v\n", "nested")
    text("syntax-unclosed", g.replace("[8, 0]", "[8, 0"), "YAML syntax")
    text("syntax-tab", g.replace("  - points: [[0, 3]", "\t- points: [[0, 3]"), "YAML")
    text("duplicate-key", g + "name: other\n", "duplicate key")
    text("python-tag", "!!python/object/apply:os.system ['echo pwned']\n", "bad.yaml")
    text("binary-tag", g.replace("name: box", "name: !!binary aGVsbG8="), "name")
    text("timestamp-name", g.replace("name: box", "name: 2001-12-14"), "name")
    text("set-tag", g.replace("name: box", "name: !!set {a, b}"), "name")
    file("not-utf8", g.encode().replace(b"box", b"b\xff\xfex"), "UTF-8")
    file("nul-bytes", b"\x00" * 64)
    file("random-bytes", bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8)), "random-bytes")
    cases.append(
        Case(
            "map",
            "missing-file",
            lambda: load_map(work / "maps" / "nope.yaml"),
            (MapError,),
            ("nope.yaml", "not found"),
        )
    )
    cases.append(
        Case("map", "directory", lambda: load_map(_dir(work / "maps" / "dir.yaml")), (MapError,), ("dir.yaml",))
    )
    cases.append(Case("map", "unknown-name", lambda: load_map("no_such_map"), (MapError,), ("no_such_map", "training")))
    return cases


def _dir(p: Path) -> Path:
    p.mkdir(parents=True, exist_ok=True)
    return p


# ================================================================================================
# Parameter files (every leaf of LearningConfig, data-driven: a new key gets its cases automatically)


def _leaves(obj: Any, prefix: str = "") -> list[tuple[str, type, dataclasses.Field, Any]]:
    import typing

    out = []
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            out += _leaves(v, prefix + f.name + ".")
        else:
            out.append((prefix + f.name, type(obj), f, typing.get_type_hints(type(obj))[f.name]))
    return out


FILE_STRINGS = {"train_map", "som", "convergence.test_map"}  # checked when the run is built (cli cases)


def bad_values(cls: type, f: dataclasses.Field, tp: Any) -> list[tuple[str, Any]]:
    """Bad values for one field: wrong types, out of its declared range, non-finite, huge."""
    import typing

    try:
        from rlga_ros.core.config import DEFAULT_ABS_LIMIT, field_meta
    except ImportError:  # an older rlga_ros (the corpus run against main, for the "before" counts)
        DEFAULT_ABS_LIMIT, field_meta = None, lambda _cls, f: dict(f.metadata or {})  # noqa: N806
    md = field_meta(cls, f)
    lo, hi, choices = md.get("lo"), md.get("hi"), md.get("choices")
    if lo is None and hi is None and choices is None and DEFAULT_ABS_LIMIT is not None:
        lo, hi = -DEFAULT_ABS_LIMIT, DEFAULT_ABS_LIMIT
    origin = typing.get_origin(tp)
    out: list[tuple[str, Any]] = []
    if tp is bool:
        out += [("text", "maybe"), ("int", 1), ("list", [True])]
    elif tp in (int, float):
        out += [("text", "abc"), ("list", [1]), ("bigint", int(BIG_INT))]
        if tp is float:
            out += [("nan", float("nan")), ("inf", float("inf"))]
        else:
            out += [("fraction", 1.5), ("bool", True)]
        if lo is not None:
            out.append(("below", lo if md.get("lo_open") else (lo - 1 if tp is int else lo - max(abs(lo) * 0.5, 1e-3))))
        if hi is not None:
            out.append(("above", hi + 1 if tp is int else hi + max(abs(hi) * 0.5, 1e-3)))
    elif tp is str:
        out += [("number", 5), ("list", ["a"]), ("long", "x" * 5000)]
        if choices:
            out.append(("choice", "bogus"))
    elif origin is tuple:
        elem = typing.get_args(tp)[0]
        out += [("empty", []), ("scalar", 5), ("long", [0] * 1001)]
        if elem in (int, float):
            out += [("element-text", ["a"])]
            if hi is not None:
                out.append(("element-above", [hi + 1]))
            if lo is not None:
                out.append(("element-below", [lo - 1]))
    return out


def _yaml_dump(data: Any) -> str:
    import yaml

    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=1 << 20)


def params_cases(work: Path) -> list[Case]:
    from rlga_ros.core.config import ConfigError, LearningConfig, load_learning_config

    cases: list[Case] = []
    d = work / "params"
    d.mkdir(parents=True, exist_ok=True)

    def file(name: str, content: str | bytes, *needles: str) -> None:
        p = _write(d / f"{name}.yaml", content)
        cases.append(
            Case("params_file", name, lambda p=p: load_learning_config([p]), (ConfigError,), (p.name,) + needles)
        )

    for dotted, cls, f, tp in _leaves(LearningConfig()):
        if dotted in FILE_STRINGS:
            continue
        for vname, v in bad_values(cls, f, tp):
            head, _, tail = dotted.partition(".")
            data = {head: {tail: v}} if tail else {dotted: v}
            if isinstance(v, float) and not math.isfinite(v):
                text = _yaml_dump({head: {tail: 0.0}} if tail else {dotted: 0.0}).replace(
                    "0.0", ".nan" if math.isnan(v) else ".inf"
                )
            else:
                text = _yaml_dump(data)
            file(f"{dotted}-{vname}", text, dotted)
    # whole-file problems
    file("invalid-yaml", "ttd:\n  beta: [0.3\n", "YAML syntax")
    file("top-list", "- ttd\n- rlga\n", "mapping")
    file("top-scalar", "hello\n", "mapping")
    file("section-scalar", "ttd: 5\n", "ttd")
    file("section-list", "ttd: [1, 2]\n", "ttd")
    file("unknown-top", "tdd: {beta: 0.3}\n", "tdd")
    file("unknown-nested", "ttd: {betta: 0.3}\n", "betta")
    file("int-key", "ttd: {1: 0.3}\n", "ttd")
    file("duplicate", "ttd: {beta: 0.3}\nttd: {lam: 0.5}\n", "duplicate key")
    file("alias-bomb", BILLION_LAUGHS, "expands to more than")
    file("alias-recursive", "ttd: &a {beta: *a}\n", "recursive")
    file("huge-4300-digit-int", "ttd: {m: " + "9" * 5000 + "}\n", "params")
    file("not-utf8", b"ttd: {beta: \xff}\n", "UTF-8")
    file("padded-2MB", "ttd: {beta: 0.3}\n" + "#" * (2 << 20) + "\n", "larger than")
    file("python-tag", "ttd: !!python/object/apply:os.system ['echo pwned']\n", "params")
    file("d_min-above-d_max", "wall_following: {d_min: 0.8, d_max: 0.5}\n", "d_min")
    file("population-min-above-max", "rlga: {population_min: 15, population_max: 10}\n", "population_min")
    file("substeps-too-few", "robot: {linear_speed: 1.5, substeps: 1}\n", "substeps")
    file("sonar-max-below-min", "sonar: {min_range: 2.0, max_range: 1.0}\n", "max_range")
    cases.append(
        Case(
            "params_file",
            "missing-file",
            lambda: load_learning_config([d / "nope.yaml"]),
            (ConfigError,),
            ("nope.yaml", "not found"),
        )
    )
    cases.append(
        Case(
            "params_file",
            "unknown-set",
            lambda: load_learning_config(["no_such_set"]),
            (ConfigError,),
            ("no_such_set",),
        )
    )
    big = _sparse(d / "sparse-1GB.yaml", 1 << 30)
    cases.append(
        Case(
            "params_file",
            "sparse-1GB",
            lambda: load_learning_config([big]),
            (ConfigError,),
            ("sparse-1GB.yaml", "larger than"),
        )
    )
    return cases


# ================================================================================================
# The rlga command: --set, options, artefacts (in-process cli.main: exit code 2 and one line on stderr)


def _cli(argv: list[str]) -> None:
    from rlga_ros import cli

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main(argv)
        except SystemExit as e:  # argparse: usage line + error line, exit 2
            code = e.code
    text = err.getvalue().strip()
    if code == 2 and "Traceback" not in text:
        lines = text.splitlines()
        if len(lines) >= 2 and lines[0].startswith("usage:") and ": error: " in lines[-1]:
            text = lines[-1]  # argparse's own form: the usage, then one error line
        raise CliError(text)
    if "Traceback" in text:
        raise AssertionError(f"exit code {code}, stderr {text[-300:]!r}")
    raise Accepted(f"exit code {code}, stderr {text[:300]!r}")


def cli_cases(work: Path, good_policy: Path) -> list[Case]:
    cases: list[Case] = []
    out = str(work / "cli-out")

    def cli(kind: str, name: str, argv: list[str], *needles: str) -> None:
        cases.append(Case(kind, name, lambda argv=argv: _cli(argv), (CliError,), needles))

    learn = ["learn", "--no-plot", "--out", out, "--budget-minutes", "0.5"]
    sets = [
        ("ttd.beta=abc", "ttd.beta"),
        ("ttd.beta=7", "ttd.beta"),
        ("ttd.beta=0", "ttd.beta"),
        ("ttd.beta=nan", "ttd.beta"),
        ("ttd.m=1.5", "ttd.m"),
        (f"ttd.m={BIG_INT}", "ttd.m"),
        ("ttd.m=-3", "ttd.m"),
        ("ttd=5", "ttd"),
        ("ttd.beta.x=1", "beta.x"),
        ("nope=1", "nope"),
        ("ttd.nope=1", "nope"),
        ("ttd.beta=[0.3", "--set ttd.beta"),
        ("ttd.beta", "key=value"),
        ("=3", "override"),
        ("robot.control_period=1e-9", "robot.control_period"),
        ("robot.control_period=0", "robot.control_period"),
        ("robot.control_period=-0.3", "robot.control_period"),
        ("robot.radius=100", "robot.radius"),
        ("sonar.rays_per_cone=100000", "sonar.rays_per_cone"),
        ("sonar.max_range=1e12", "sonar.max_range"),
        ("wall_following.close_sonars=[]", "close_sonars"),
        ("wall_following.close_sonars=[99]", "close_sonars"),
        ("wall_following.d_min=0.9", "d_min"),
        ("rlga.population_min=50", "population_min"),
        ("convergence.steps=0", "convergence.steps"),
        ("convergence.test_start=99", "test_start"),
        ("train_map=nope", "nope"),
        ("train_map=training,nope", "nope"),
        ("train_map=training,eval_office", "evaluation-only"),
        ("train_map=training,training", "twice"),
        ("som=nope", "nope"),
        ("convergence.test_map=/nonexistent/m.yaml", "m.yaml"),
        ("task=door_traversal", "door"),
        ("algo=sarsa", "algo"),
        ("task=juggling", "task"),
        ("rlga.mutation_rule=random", "mutation_rule"),
        ("ttd.beta=!!python/object/apply:os.system [ls]", "ttd.beta"),
        ("ttd.beta=&a [*a]", "recursive"),
    ]
    for s, needle in sets:
        cli("set", s[:40], learn + ["--set", s], needle)
    # the option --budget-minutes would override this --set (the option wins), so none here
    cli(
        "set",
        "convergence.budget_minutes=-1.0",
        ["learn", "--no-plot", "--out", out, "--set", "convergence.budget_minutes=-1.0"],
        "budget_minutes",
    )
    bad_map = _write(
        work / "cli" / "bowtie.yaml",
        GOOD_MAP.replace("[[0, 0], [8, 0], [8, 6], [0, 6]]", "[[0, 0], [8, 6], [8, 0], [0, 6]]"),
    )
    cli(
        "set", "train_map=self-intersecting", learn + ["--set", f"train_map={bad_map}"], "bowtie.yaml", "crosses itself"
    )
    cli(
        "set",
        "params=invalid-yaml",
        learn + ["--params", str(_write(work / "cli" / "bad.yaml", "ttd: [\n"))],
        "bad.yaml",
    )
    # options
    opts = [
        ("evaluate-steps--5", ["evaluate", str(good_policy), "--steps", "-5"], "--steps"),
        ("evaluate-steps-0", ["evaluate", str(good_policy), "--steps", "0"], "--steps"),
        ("evaluate-steps-1e8", ["evaluate", str(good_policy), "--steps", "100000000"], "--steps"),
        ("evaluate-steps-text", ["evaluate", str(good_policy), "--steps", "many"], "--steps"),
        ("evaluate-start-99", ["evaluate", str(good_policy), "--start", "99"], "--start"),
        ("evaluate-start--1", ["evaluate", str(good_policy), "--start", "-1"], "--start"),
        ("evaluate-seed--1", ["evaluate", str(good_policy), "--seed", "-1"], "--seed"),
        ("evaluate-map-nope", ["evaluate", str(good_policy), "--map", "nope"], "nope"),
        ("evaluate-map-bowtie", ["evaluate", str(good_policy), "--map", str(bad_map)], "bowtie.yaml"),
        ("evaluate-missing-dir", ["evaluate", str(work / "nope")], "nope"),
        ("evaluate-seeds-0", ["evaluate", str(good_policy), "--maps", "test", "--seeds", "0"], "--seeds"),
        ("evaluate-starts-99", ["evaluate", str(good_policy), "--maps", "test", "--starts", "99"], "99"),
        ("evaluate-maps-nope", ["evaluate", str(good_policy), "--maps", "nope"], "nope"),
        ("reactive-steps-0", ["baseline-reactive", "--maps", "test", "--steps", "0"], "--steps"),
        ("reactive-set-x", ["baseline-reactive", "--maps", "test", "--set", "gain=2"], "gain"),
        ("learn-seed--1", learn + ["--seed", "-1"], "--seed"),
        ("learn-seed-bigint", learn + ["--seed", BIG_INT], "--seed"),
        ("learn-seed-text", learn + ["--seed", "x"], "--seed"),
        ("learn-budget--1", ["learn", "--budget-minutes", "-1"], "--budget-minutes"),
        ("learn-budget-0", ["learn", "--budget-minutes", "0"], "--budget-minutes"),
        ("learn-budget-nan", ["learn", "--budget-minutes", "nan"], "--budget-minutes"),
        ("learn-budget-inf", ["learn", "--budget-minutes", "inf"], "--budget-minutes"),
        ("learn-task-x", ["learn", "--task", "x"], "--task"),
        ("learn-params-missing", learn + ["--params", str(work / "nope.yaml")], "nope.yaml"),
        ("train-som-states-1", ["train-som", "--states", "1", "--out", out + "/s.npz"], "--states"),
        ("train-som-states-1e9", ["train-som", "--states", "1000000000", "--out", out + "/s.npz"], "--states"),
        ("train-som-steps-0", ["train-som", "--steps", "0", "--out", out + "/s.npz"], "--steps"),
        ("train-som-map-bowtie", ["train-som", "--map", str(bad_map), "--out", out + "/s.npz"], "bowtie.yaml"),
        ("bench-steps-0", ["bench", "--steps", "0"], "--steps"),
        ("seeds-text", ["seeds", "--seeds", "x", "--out", out], "seeds"),
        ("seeds-reversed", ["seeds", "--seeds", "5..1", "--out", out], "seeds"),
        ("seeds-huge", ["seeds", "--seeds", "1..999999999", "--out", out], "seeds"),
        ("seeds-jobs-0", ["seeds", "--jobs", "0", "--out", out], "--jobs"),
        ("bag-info-missing", ["bag", "info", str(work / "nobag")], "nobag"),
        ("learn-offline-missing", ["learn-offline", "--bag", str(work / "nobag"), "--out", out], "nobag"),
    ]
    bad_yaml = str(_write(work / "cli" / "launch-bad.yaml", "/**:\n  ros__parameters:\n    seed: [1, 2\n"))
    bomb = str(_write(work / "cli" / "launch-bomb.yaml", BILLION_LAUGHS))
    listed = str(_write(work / "cli" / "launch-list.yaml", "- 1\n"))
    opts += [
        ("launch-params-invalid-yaml", ["launch", "learn", "--params-file", bad_yaml, "--out", out], "launch-bad.yaml"),
        ("launch-params-alias-bomb", ["launch", "learn", "--params-file", bomb, "--out", out], "expands"),
        ("launch-params-list", ["launch", "learn", "--params-file", listed, "--out", out], "mapping"),
        ("launch-params-missing", ["launch", "learn", "--params-file", str(work / "nope.yaml")], "nope.yaml"),
        ("launch-remap-bad", ["launch", "learn", "--remap", "cmd_vel", "--out", out], "--remap"),
        ("launch-execute-no-policy", ["launch", "execute"], "--policy"),
    ]
    for name, argv, needle in opts:
        cli("cli_option", name, argv, needle)
    return cases


# ================================================================================================
# SOM files, policy.npz, meta.json


def _npz_bytes(arrays: dict[str, np.ndarray], compressed: bool = False) -> bytes:
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **arrays)
    return buf.getvalue()


def _forged_npy(shape: tuple, dtype: str = "<f8", payload: bytes = b"") -> bytes:
    """A .npy member whose header declares ``shape`` but holds ``payload``."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": dtype, "fortran_order": False, "shape": shape})
    return buf.getvalue() + payload


def _zip(members: dict[str, bytes], deflate: bool = True) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED if deflate else zipfile.ZIP_STORED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return buf.getvalue()


def _zip_stream(name: str, header: bytes, zeros: int) -> bytes:
    """A deflated member of ``header`` + ``zeros`` zero bytes, written in chunks (a small zip bomb)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        with z.open(name, "w", force_zip64=True) as fh:
            fh.write(header)
            chunk = bytes(1 << 20)
            left = zeros
            while left > 0:
                fh.write(chunk[: min(left, len(chunk))])
                left -= len(chunk)
    return buf.getvalue()


def _npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, a, allow_pickle=True)
    return buf.getvalue()


def file_format_cases(work: Path, som_path: Path, good_policy: Path) -> list[Case]:
    from rlga_ros.core import artifacts
    from rlga_ros.core.som import SomFileError, StateEncoder

    cases: list[Case] = []
    good = dict(np.load(som_path, allow_pickle=False))
    meta = json.loads(str(good["meta"]))
    sdir = work / "som"
    sdir.mkdir(parents=True, exist_ok=True)

    def som(name: str, data: bytes, *needles: str) -> None:
        p = _write(sdir / f"{name}.npz", data)
        cases.append(Case("som_file", name, lambda p=p: StateEncoder.load(p), (SomFileError,), (p.name,) + needles))

    def with_meta(m: Any) -> bytes:
        return _npz_bytes({**{k: v for k, v in good.items() if k != "meta"}, "meta": np.array(json.dumps(m))})

    w = {k: v for k, v in good.items() if k.startswith("w_")}
    m2 = lambda **kv: {**meta, "config": {**meta["config"], **kv}}  # noqa: E731
    som("garbage", b"not a zip file" * 100)
    som("empty", b"")
    som("truncated", som_path.read_bytes()[: som_path.stat().st_size // 2])
    som("no-meta", _npz_bytes(w), "meta")
    som("meta-list", with_meta([1, 2]), "meta")
    som("meta-string", with_meta("x"), "meta")
    som("meta-not-json", _npz_bytes({**w, "meta": np.array("{not json")}), "meta")
    som("meta-number-array", _npz_bytes({**w, "meta": np.arange(3)}), "meta")
    som("meta-deep", _npz_bytes({**w, "meta": np.array("[" * 10000 + "]" * 10000)}), "meta")
    som("format-other", with_meta({**meta, "format": "other"}), "format")
    som("version-9", with_meta({**meta, "version": 9}), "version")
    som("config-list", with_meta({**meta, "config": [1]}), "config")
    som("config-unknown", with_meta(m2(colour=1)), "colour")
    som("n_states-string", with_meta(m2(n_states="220")), "n_states")
    som("n_states-huge", with_meta(m2(n_states=10**7, second_shape=None)), "n_states")
    som("first-shape-huge", with_meta(m2(first_shape=[5000, 5000])), "first_shape")
    som("sonar-index-99", with_meta(m2(front_sonars=[99, 1])), "front_sonars")
    som("weights-nan", _npz_bytes({**good, "w_front": np.full_like(good["w_front"], np.nan)}), "NaN")
    som("weights-int", _npz_bytes({**good, "w_front": good["w_front"].astype(np.int64)}), "w_front")
    som("weights-shape", _npz_bytes({**good, "w_front": good["w_front"][:2]}), "shape")
    som("weights-missing", _npz_bytes({k: v for k, v in good.items() if k != "w_second"}), "weights")
    som("extra-member", _npz_bytes({**good, "x": np.zeros(3)}), "x")
    som(
        "object-pickle",
        _zip({"meta.npy": _npy(good["meta"]), "w_front.npy": _npy(np.array([{"a": 1}], dtype=object))}),
        "w_front",
        "dtype",
    )
    som(
        "header-6GiB",
        _zip({"meta.npy": _npy(good["meta"]), "w_front.npy": _forged_npy((20000, 20000, 2), payload=bytes(6 << 20))}),
        "w_front",
        "cap",
    )
    som(
        "header-lies",
        _zip({"meta.npy": _npy(good["meta"]), "w_front.npy": _forged_npy((10, 10, 4), payload=bytes(16))}),
        "w_front",
        "truncated or forged",
    )
    som("header-negative", _zip({"meta.npy": _npy(good["meta"]), "w_front.npy": _forged_npy((-1, 4))}), "w_front")
    som(
        "header-garbage",
        _zip({"meta.npy": _npy(good["meta"]), "w_front.npy": b"\x93NUMPY\x01\x00\x10\x00{'descr': os}   \n"}),
        "w_front",
    )
    som(
        "members-100",
        _zip({**{f"w_{i}.npy": _npy(np.zeros(1)) for i in range(100)}, "meta.npy": _npy(good["meta"])}),
        "members",
    )
    som("not-npy-member", _zip({"meta.npy": _npy(good["meta"]), "evil.sh": b"rm -rf /"}), "evil.sh")
    som(
        "structured-dtype",
        _zip({"meta.npy": _npy(good["meta"]), "w_front.npy": _npy(np.zeros(3, dtype=[("a", "<f8"), ("b", "<i4")]))}),
        "w_front",
    )
    som("zip-bomb-256MiB", _zip_stream("w_front.npy", _forged_npy((1 << 25,)), 1 << 28), "w_front")
    sp = _sparse(sdir / "sparse-1GB.npz", 1 << 30)
    cases.append(
        Case("som_file", "sparse-1GB", lambda: StateEncoder.load(sp), (SomFileError,), ("sparse-1GB.npz", "larger"))
    )
    cases.append(
        Case("som_file", "missing", lambda: StateEncoder.load(sdir / "nope.npz"), (SomFileError,), ("nope.npz",))
    )

    # --- policy.npz and meta.json: copies of a good artefact, one thing broken in each
    src_meta = json.loads((good_policy / "meta.json").read_text())
    src_arrays = dict(np.load(good_policy / "policy.npz", allow_pickle=False))
    ns, na = src_meta["n_states"], src_meta["n_actions"]

    def artefact(
        kind: str,
        name: str,
        meta_obj: Any = None,
        arrays: dict | None = None,
        raw_meta: bytes | None = None,
        raw_policy: bytes | None = None,
        *needles: str,
    ) -> None:
        d = work / kind / name
        d.mkdir(parents=True, exist_ok=True)
        _write(d / "som.npz", (good_policy / "som.npz").read_bytes())
        if raw_meta is not None:
            _write(d / "meta.json", raw_meta)
        else:
            _write(d / "meta.json", json.dumps(src_meta if meta_obj is None else meta_obj))
        if raw_policy is not None:
            _write(d / "policy.npz", raw_policy)
        else:
            _write(d / "policy.npz", _npz_bytes(src_arrays if arrays is None else arrays, compressed=True))
        cases.append(Case(kind, name, lambda d=d: artifacts.load(d), (artifacts.ArtifactError,), needles))

    def pol(name: str, arrays: dict | None = None, raw: bytes | None = None, *needles: str) -> None:
        artefact("policy_file", name, None, arrays, None, raw, "policy.npz", *needles)

    q, p = src_arrays["q"], src_arrays["policy"]
    pol("q-shape", {**src_arrays, "q": q[:-1]}, None, "shape")
    pol("q-transposed", {**src_arrays, "q": q.T.copy()}, None, "shape")
    pol("q-int", {**src_arrays, "q": q.astype(np.int64)}, None, "dtype")
    pol("q-nan", {**src_arrays, "q": np.full_like(q, np.nan)}, None, "NaN")
    pol("q-inf", {**src_arrays, "q": np.full_like(q, np.inf)}, None, "NaN")
    pol("q-missing", {k: v for k, v in src_arrays.items() if k != "q"}, None, "'q'")
    pol("policy-missing", {k: v for k, v in src_arrays.items() if k != "policy"}, None, "'policy'")
    pol("policy-range", {**src_arrays, "policy": np.full_like(p, na)}, None, "policy")
    pol("policy-negative", {**src_arrays, "policy": np.full_like(p, -1)}, None, "policy")
    pol("policy-float", {**src_arrays, "policy": p.astype(np.float64)}, None, "policy")
    pol("policy-short", {**src_arrays, "policy": p[:-3]}, None, "policy")
    pol("garbage", None, b"\x00garbage" * 50, "unreadable")
    pol("empty", None, b"", "unreadable")
    good_pol = (good_policy / "policy.npz").read_bytes()
    pol("truncated", None, good_pol[: len(good_pol) // 2], "policy.npz")
    pol("object-pickle", None, _zip({"q.npy": _npy(q), "policy.npy": _npy(np.array([print], dtype=object))}), "dtype")
    pol(
        "header-6GiB",
        None,
        _zip({"q.npy": _forged_npy((1 << 19, 1 << 11), payload=bytes(6 << 20)), "policy.npy": _npy(p)}),
        "cap",
    )
    pol("header-lies", None, _zip({"q.npy": _forged_npy((ns, na), payload=bytes(8)), "policy.npy": _npy(p)}), "forged")
    pol("zip-bomb-256MiB", None, _zip_stream("q.npy", _forged_npy((1 << 25,)), 1 << 28), "q")
    pol("members-65", None, _zip({f"a{i}.npy": _npy(np.zeros(1)) for i in range(65)}), "members")
    pol("member-not-npy", None, _zip({"q.npy": _npy(q), "policy.npy": _npy(p), "x.txt": b"hi"}), "x.txt")
    pol("big-endian-complex", {**src_arrays, "q": q.astype(np.complex128)}, None, "dtype")
    pol("string-array", {**src_arrays, "policy": np.array(["a"] * ns)}, None, "policy")
    d_sp = work / "policy_file" / "sparse-1GB"
    d_sp.mkdir(parents=True, exist_ok=True)
    _write(d_sp / "meta.json", json.dumps(src_meta))
    _sparse(d_sp / "policy.npz", 1 << 30)
    cases.append(
        Case(
            "policy_file",
            "sparse-1GB",
            lambda: artifacts.load(d_sp),
            (artifacts.ArtifactError,),
            ("policy.npz", "larger"),
        )
    )

    def meta_case(name: str, meta_obj: Any = None, raw: bytes | None = None, *needles: str) -> None:
        artefact("meta_json", name, meta_obj, None, raw, None, "meta.json", *needles)

    m = src_meta
    meta_case("list", [1, 2, 3], None, "object")
    meta_case("string", "policy", None, "object")
    meta_case("number", 42, None, "object")
    meta_case("null", None, b"null", "object")
    meta_case("true", None, b"true", "object")
    meta_case("invalid", None, b'{"format": ', "JSON")
    meta_case("not-utf8", None, b'{"format": "\xff"}', "UTF-8")
    meta_case("deep", None, b"[" * 100000 + b"]" * 100000, "nested")
    meta_case("bigint-5000-digits", None, b'{"n_states": ' + b"9" * 5000 + b"}", "meta.json")
    meta_case("format-missing", {k: v for k, v in m.items() if k != "format"}, None, "format")
    meta_case("format-other", {**m, "format": "other"}, None, "format")
    meta_case("version-2", {**m, "version": 2}, None, "version")
    meta_case("version-text", {**m, "version": "1"}, None, "version")
    meta_case("n_states-missing", {k: v for k, v in m.items() if k != "n_states"}, None, "n_states")
    meta_case("n_states-negative", {**m, "n_states": -1}, None, "n_states")
    meta_case("n_states-text", {**m, "n_states": "220"}, None, "n_states")
    meta_case("n_states-bigint", {**m, "n_states": int(BIG_INT)}, None, "n_states")
    meta_case("n_states-float", {**m, "n_states": 220.0}, None, "n_states")
    meta_case("n_states-mismatch", {**m, "n_states": ns + 1}, None, "n_states")
    meta_case("n_actions-1", {**m, "n_actions": 1}, None, "n_actions")
    meta_case("n_actions-bool", {**m, "n_actions": True}, None, "n_actions")
    meta_case("actions-list", {**m, "actions": [1, 2]}, None, "actions")
    meta_case(
        "actions-short",
        {**m, "actions": {**m["actions"], "angular_speeds": m["actions"]["angular_speeds"][:-1]}},
        None,
        "angular_speeds",
    )
    meta_case(
        "actions-nan",
        None,
        json.dumps({**m, "actions": {**m["actions"], "angular_speeds": [float("nan")] * na}}).encode(),
        "angular_speeds",
    )
    meta_case(
        "actions-text", {**m, "actions": {**m["actions"], "angular_speeds": ["left"] * na}}, None, "angular_speeds"
    )
    meta_case("linear-speed-0", {**m, "actions": {**m["actions"], "linear_speed": 0}}, None, "linear_speed")
    meta_case(
        "linear-speed-missing",
        {**m, "actions": {"angular_speeds": m["actions"]["angular_speeds"]}},
        None,
        "linear_speed",
    )
    meta_case("config-list", {**m, "config": [1]}, None, "config")
    meta_case("seed-negative", {**m, "seed": -1}, None, "seed")
    meta_case("seed-float", {**m, "seed": 1.5}, None, "seed")
    meta_case("sha-number", {**m, "som_sha256": 5}, None, "som_sha256")
    meta_case("sha-mismatch", {**m, "som_sha256": "0" * 64}, None, "SHA-256")
    meta_case("result-list", {**m, "result": []}, None, "result")
    meta_case("checks-number", {**m, "result": {"checks": 5}}, None, "result")
    d_big = work / "meta_json" / "sparse-17MB"
    d_big.mkdir(parents=True, exist_ok=True)
    _sparse(d_big / "meta.json", 17 << 20)
    cases.append(
        Case(
            "meta_json",
            "sparse-17MB",
            lambda: artifacts.load(d_big),
            (artifacts.ArtifactError,),
            ("meta.json", "larger"),
        )
    )
    # meta.json whose stored config is bad: refused when the policy is evaluated (the config loader names the file)
    for key, val in [("ttd", {"beta": 7}), ("robot", {"control_period": 1e-9}), ("task", "juggling"), ("ttd", 5)]:
        name = f"config-{key}-{str(val)[:20]}"
        d = work / "meta_json" / name.replace(" ", "").replace("'", "").replace(":", "=")
        d.mkdir(parents=True, exist_ok=True)
        for f in ("som.npz", "policy.npz"):
            _write(d / f, (good_policy / f).read_bytes())
        cfg = dict(m["config"])
        cfg[key] = {**cfg[key], **val} if isinstance(val, dict) and isinstance(cfg.get(key), dict) else val
        _write(d / "meta.json", json.dumps({**m, "config": cfg}))
        cases.append(
            Case(
                "meta_json",
                name,
                lambda d=d: _cli(["evaluate", str(d), "--steps", "10"]),
                (CliError,),
                ("meta.json", key),
            )
        )
    return cases


# ================================================================================================
# Bags


def bag_cases(work: Path, repo: Path) -> list[Case]:
    from rlga_ros.bags import BagError, bag_info
    from rlga_ros.offline import learn_offline

    cases: list[Case] = []
    src = repo / "bags" / "learn_lockstep"

    def bag(name: str, build: Callable[[Path], None], *needles: str, offline: bool = False) -> None:
        d = work / "bags" / name
        d.mkdir(parents=True, exist_ok=True)
        build(d)
        if offline:
            from rlga_ros.core.config import LearningConfig

            fn = lambda d=d: learn_offline(LearningConfig(), [d], work / "bags-out" / name, seed=1)  # noqa: E731
        else:
            fn = lambda d=d: bag_info(d)  # noqa: E731
        cases.append(Case("bag", name, fn, (BagError,), (name,) + needles))

    md = (src / "metadata.yaml").read_text()
    mcap = (src / "learn_lockstep.mcap").read_bytes()

    def copy(meta: str | bytes = md, data: bytes | None = mcap):
        def b(d: Path) -> None:
            _write(d / "metadata.yaml", meta)
            if data is not None:
                _write(d / "learn_lockstep.mcap", data)

        return b

    bag("no-metadata", lambda d: _write(d / "learn_lockstep.mcap", mcap), "metadata")
    bag("metadata-alias-bomb", copy(BILLION_LAUGHS), "expands to more than")
    bag("metadata-list", copy("- 1\n- 2\n"), "mapping")
    bag("metadata-invalid", copy("rosbag2_bagfile_information: [\n"), "YAML")
    bag("metadata-info-list", copy("rosbag2_bagfile_information: [1]\n"), "metadata")
    bag("metadata-not-utf8", copy(b"\xff\xfe\x00"), "UTF-8")
    bag("metadata-2MB", copy(md + "#" * (2 << 20) + "\n"), "larger than")
    bag("mcap-garbage", copy(md, b"\x00garbage" * 100), "unreadable")
    bag("mcap-truncated", copy(md, mcap[: len(mcap) // 3]), "bag")
    bag("mcap-missing", copy(md, None), "bag")
    bag("mcap-empty", copy(md, b""), "bag")
    bag("offline-garbage", copy(md, b"\x00garbage" * 100), "bag", offline=True)
    bag("offline-truncated", copy(md, mcap[:4096]), "bag", offline=True)
    bag("offline-alias-bomb", copy(BILLION_LAUGHS), "expands", offline=True)
    cases.append(Case("bag", "missing", lambda: bag_info(work / "bags" / "nope"), (BagError,), ("nope",)))
    return cases


# ================================================================================================
# ROS node parameters (start-up and runtime) and malformed messages: rclpy in this process


def ros_param_specs(bad_map: Path, bad_som: Path, bad_policy: Path) -> dict[str, list[tuple[str, dict[str, Any], str]]]:
    """Per node: (case name, parameter overrides, the parameter the error must name)."""
    big = int(BIG_INT[:30])  # beyond int64: the ROS layer itself refuses it
    sim = [
        ("robot.control_period-1e-9", {"robot.control_period": 1e-9}, "robot.control_period"),
        ("robot.control_period-0", {"robot.control_period": 0.0}, "robot.control_period"),
        ("robot.control_period-100", {"robot.control_period": 100.0}, "robot.control_period"),
        ("robot.control_period-text", {"robot.control_period": "fast"}, "robot.control_period"),
        ("control_period-renamed", {"control_period": 0.2}, "renamed robot.control_period"),
        ("map-nope", {"map": "nope"}, "map"),
        ("map-bowtie", {"map": str(bad_map)}, "map"),
        ("map-empty", {"map": ""}, "map"),
        ("start_index-99", {"start_index": 99}, "start_index"),
        ("start_index--1", {"start_index": -1}, "start_index"),
        ("seed--1", {"seed": -1}, "seed"),
        ("seed-float", {"seed": 1.5}, "seed"),
        ("mode-x", {"mode": "turbo"}, "mode"),
        ("layout-x", {"sonar_layout": "ring"}, "sonar_layout"),
        ("qos-x", {"sensor_qos": "fast"}, "sensor_qos"),
        ("republish--1", {"republish_s": -1.0}, "republish_s"),
        ("robot.radius-0", {"robot.radius": 0.0}, "robot.radius"),
        ("robot.radius-100", {"robot.radius": 100.0}, "robot.radius"),
        ("robot.radius-int", {"robot.radius": 1}, "robot.radius"),
        ("robot.substeps-0", {"robot.substeps": 0}, "robot.substeps"),
        ("robot.linear_speed-100", {"robot.linear_speed": 100.0}, "robot.linear_speed"),
        ("sonar.max_range-0.1", {"sonar.max_range": 0.1}, "sonar.max_range"),
        ("sonar.max_range-1e12", {"sonar.max_range": 1e12}, "sonar.max_range"),
        ("sonar.rays-0", {"sonar.rays_per_cone": 0}, "sonar.rays_per_cone"),
        ("sonar.rays-1e6", {"sonar.rays_per_cone": 10**6}, "sonar.rays_per_cone"),
        ("sonar.n-8", {"sonar.n_transducers": 8}, "sonar.n_transducers"),
        ("sonar.fov-200", {"sonar.field_of_view_deg": 200.0}, "sonar.field_of_view_deg"),
        ("sonar.noise--1", {"sonar.noise_sigma_m": -1.0}, "sonar.noise_sigma_m"),
        ("sonar.p_miss-2", {"sonar.p_specular_miss": 2.0}, "sonar.p_specular_miss"),
    ]
    enc = [
        ("som-nope", {"som": "nope"}, "som"),
        ("som-garbage", {"som": str(bad_som)}, "som"),
        ("som-empty", {"som": ""}, "som"),
        ("robot.control_period-1e-9", {"robot.control_period": 1e-9}, "robot.control_period"),
        ("control_period-renamed", {"control_period": 0.3}, "renamed robot.control_period"),
        ("frame_ids-3", {"sonar_frame_ids": ["a", "b", "c"]}, "sonar_frame_ids"),
        ("frame_ids-dup", {"sonar_frame_ids": ["a"] * 16}, "sonar_frame_ids"),
        ("frame_format-%d%d", {"sonar_frame_format": "%d%d"}, "sonar_frame_format"),
        ("frame_format-%s-x", {"sonar_frame_format": "sonar"}, "sonar_frame_format"),
        ("topic-space", {"sonar_topic": "bad topic"}, "sonar_topic"),
        ("topic-digit", {"sonar_topic": "1sonar"}, "sonar_topic"),
        ("report--1", {"report_every_s": -1.0}, "report_every_s"),
        ("mode-x", {"mode": "x"}, "mode"),
    ]
    ex = [
        ("policy_dir-empty", {"policy_dir": ""}, "policy_dir"),
        ("policy_dir-nope", {"policy_dir": "/nonexistent"}, "policy_dir"),
        ("policy_dir-bad-meta", {"policy_dir": str(bad_policy)}, "policy_dir"),
        ("robot.control_period-1e-9", {"robot.control_period": 1e-9}, "robot.control_period"),
        ("robot.control_period-1000", {"robot.control_period": 1000.0}, "robot.control_period"),
        ("control_period-renamed", {"control_period": 0.3}, "renamed robot.control_period"),
        ("max_linear--1", {"max_linear_speed": -1.0}, "max_linear_speed"),
        ("max_angular-1e9", {"max_angular_speed": 1e9}, "max_angular_speed"),
        ("stale--1", {"stale_after_s": -1.0}, "stale_after_s"),
        ("bumper-bool-stamp", {"bumper_type": "bool", "bumper_sync": "stamp"}, "bumper_sync"),
        ("bumper_type-x", {"bumper_type": "laser"}, "bumper_type"),
        ("bumper_topic-bad", {"bumper_topic": "bump er"}, "bumper_topic"),
        ("sonar_topic-bad", {"sonar_topic": "~~"}, "sonar_topic"),
        ("frame_ids-dup", {"sonar_frame_ids": ["s"] * 16}, "sonar_frame_ids"),
        ("frame_format-bad", {"sonar_frame_format": "%q"}, "sonar_frame_format"),
    ]
    le = [
        ("ttd.beta-7", {"ttd.beta": 7.0}, "ttd.beta"),
        ("ttd.beta-0", {"ttd.beta": 0.0}, "ttd.beta"),
        ("ttd.m-0", {"ttd.m": 0}, "ttd.m"),
        ("ttd.m-1e6", {"ttd.m": 10**6}, "ttd.m"),
        ("ttd.m-float", {"ttd.m": 3.5}, "ttd.m"),
        ("algo-sarsa", {"algo": "sarsa"}, "algo"),
        ("task-x", {"task": "juggling"}, "task"),
        ("train_map-nope", {"train_map": "nope"}, "train_map"),
        ("train_map-list", {"train_map": "training,learn_tloop"}, "train_map"),  # the graph learns in one map
        ("train_map-bowtie", {"train_map": str(bad_map)}, "train_map"),
        ("test_map-nope", {"convergence.test_map": "nope"}, "convergence.test_map"),
        ("test_start-99", {"convergence.test_start": 99}, "convergence.test_start"),
        ("som-nope", {"som": "nope"}, "som"),
        ("som-garbage", {"som": str(bad_som)}, "som"),
        ("task-door-in-training", {"task": "door_traversal"}, "door"),
        ("robot.control_period-1e-9", {"robot.control_period": 1e-9}, "robot.control_period"),
        ("close_sonars-99", {"wall_following.close_sonars": [99]}, "close_sonars"),
        ("d_min-above-d_max", {"wall_following.d_min": 0.9}, "d_min"),
        ("population_min-50", {"rlga.population_min": 50}, "population_min"),
        ("steps-0", {"convergence.steps": 0}, "convergence.steps"),
        ("budget-0", {"convergence.budget_minutes": 0.0}, "convergence.budget_minutes"),
        ("budget-inf", {"convergence.budget_minutes": float("inf")}, "convergence.budget_minutes"),
        ("budget-nan", {"convergence.budget_minutes": float("nan")}, "convergence.budget_minutes"),
        ("seed--1", {"seed": -1}, "seed"),
        ("seed-big", {"seed": big}, "seed"),
        ("status-0", {"status_every_s": 0.0}, "status_every_s"),
        ("frame_format-bad", {"sonar_frame_format": "%d%d"}, "sonar_frame_format"),
        ("sonar_topic-bad", {"sonar_topic": "a b"}, "sonar_topic"),
        (
            "offline_passes-moved",
            {"offline_passes": 0},
            "offline_passes: offline learning from bags is the offline_learner",
        ),
        ("mutation-x", {"rlga.mutation_rule": "random"}, "mutation_rule"),
        ("sonar.max_range-1e12", {"sonar.max_range": 1e12}, "sonar.max_range"),
    ]
    return {"sim": sim, "encoder": enc, "executor": ex, "learner": le}


WRONG_TYPE_CASES = {"robot.control_period-text", "seed-float", "robot.radius-int", "ttd.m-float"}


def ros_cases(work: Path, som_path: Path, good_policy: Path, domain_id: int) -> tuple[list[Case], Callable[[], None]]:
    """Start-up cases (a node constructed with the bad overrides must raise ParamError naming the
    parameter), runtime cases (the same values set on a running node must be refused, naming it) and
    malformed messages fed to the nodes' callbacks. Returns the cases and a cleanup function."""
    import rclpy
    from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState, Range

    from rlga_ros.core import contract
    from rlga_ros.nodes import parameters
    from rlga_ros.nodes.encoder_node import EncoderNode
    from rlga_ros.nodes.executor_node import ExecutorNode
    from rlga_ros.nodes.learner_node import LearnerNode
    from rlga_ros.nodes.sim_node import SimNode

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    bad_map = _write(
        work / "ros" / "bowtie.yaml",
        GOOD_MAP.replace("[[0, 0], [8, 0], [8, 6], [0, 6]]", "[[0, 0], [8, 6], [8, 0], [0, 6]]"),
    )
    bad_som = _write(work / "ros" / "garbage.npz", b"not a zip" * 10)
    bad_policy = work / "ros" / "bad_policy"
    bad_policy.mkdir(parents=True, exist_ok=True)
    for f in ("som.npz", "policy.npz"):
        _write(bad_policy / f, (good_policy / f).read_bytes())
    _write(bad_policy / "meta.json", "[1, 2]")
    classes = {"sim": SimNode, "encoder": EncoderNode, "executor": ExecutorNode, "learner": LearnerNode}
    base = {
        "sim": {},
        "encoder": {"som": str(som_path)},
        "executor": {"policy_dir": str(good_policy)},
        "learner": {"som": str(som_path)},
    }
    nodes: dict[str, Any] = {}

    def params(d: dict[str, Any]) -> list:
        return [Parameter(k, value=v) for k, v in d.items()]

    def start(node: str, overrides: dict[str, Any]) -> None:
        n = classes[node](context=ctx, parameter_overrides=params({**base[node], **overrides}))
        n.destroy_node()

    def runtime(node: str, overrides: dict[str, Any]) -> None:
        n = nodes.get(node)
        if n is None:
            n = nodes[node] = classes[node](context=ctx, parameter_overrides=params(base[node]))
        try:
            res = n.set_parameters_atomically(params(overrides))
        except Exception as e:  # rclpy refuses some values itself (type, range): that is a refusal too
            from rclpy.exceptions import ParameterException

            if isinstance(e, (ParameterException, TypeError)):
                raise Rejected(f"{' '.join(str(e).split())}") from None
            raise
        if res.successful:
            raise Accepted(f"runtime change {overrides} accepted")
        raise Rejected(" ".join(res.reason.split()))

    cases: list[Case] = []
    for node, specs in ros_param_specs(bad_map, bad_som, bad_policy).items():
        for name, ov, needle in specs:
            cases.append(
                Case(
                    "ros_start",
                    f"{node}:{name}",
                    lambda node=node, ov=ov: start(node, ov),
                    (parameters.ParamError,),
                    (needle,),
                )
            )
            # a value of the wrong ROS type is refused by rclpy itself, whose reason does not name the
            # parameter (the caller of set_parameters knows it): that reason is what must appear then;
            # a parameter that only takes effect at start-up is read-only (rclpy names it)
            first = "Wrong parameter type" if name in WRONG_TYPE_CASES else needle
            alternatives = (first,) + tuple(f"read-only parameter: {k}" for k in ov)
            cases.append(
                Case(
                    "ros_runtime",
                    f"{node}:{name}",
                    lambda node=node, ov=ov: runtime(node, ov),
                    (Rejected,),
                    (alternatives,),
                )
            )

    # malformed messages, fed to the callbacks of live nodes (what a bad publisher can send)
    def sim() -> Any:
        if "sim" not in nodes:
            nodes["sim"] = SimNode(context=ctx, parameter_overrides=params({"mode": "lockstep"}))
        return nodes["sim"]

    def teleport(x: float, y: float, qz: float = 0.0, qw: float = 1.0) -> None:
        s = sim()
        before = (s.rejected, s.teleports)
        m = PoseWithCovarianceStamped()
        m.pose.pose.position.x, m.pose.pose.position.y = x, y
        m.pose.pose.orientation.z, m.pose.pose.orientation.w = qz, qw
        s.on_initialpose(m)
        if s.rejected == before[0] + 1 and s.teleports == before[1]:
            raise Rejected(f"initialpose ({x}, {y}) rejected")
        raise Accepted(f"initialpose ({x}, {y}) accepted: robot at {s.sim.sense().pose}")

    for name, pose in [
        ("teleport-100-100", (100.0, 100.0)),
        ("teleport-negative", (-5.0, 2.0)),
        ("teleport-1e308", (1e308, 1e308)),
        ("teleport-nan", (float("nan"), 1.0)),
        ("teleport-inf", (float("inf"), 1.0)),
        ("teleport-in-wall", (0.05, 2.0)),
        ("teleport-just-outside", (12.01, 4.0)),
        ("teleport-room-wall", (9.1, 6.0)),
    ]:
        cases.append(Case("message", name, lambda pose=pose: teleport(*pose), (Rejected,), ("rejected",)))
    cases.append(
        Case(
            "message",
            "teleport-nan-quaternion",
            lambda: teleport(1.5, 2.24, float("nan"), float("nan")),
            (Rejected,),
            ("rejected",),
        )
    )

    def cmd(v: float, w: float) -> None:
        s = sim()
        before = (s.rejected, s.k)
        m = Twist()
        m.linear.x, m.angular.z = v, w
        s.on_cmd_vel(m)
        if s.rejected == before[0] + 1 and s.k == before[1]:
            raise Rejected("cmd_vel rejected")
        raise Accepted(f"cmd_vel ({v}, {w}) accepted")

    for name, vw in [
        ("cmd_vel-nan", (float("nan"), 0.0)),
        ("cmd_vel-inf", (0.0, float("inf"))),
        ("cmd_vel--inf", (float("-inf"), 0.0)),
    ]:
        cases.append(Case("message", name, lambda vw=vw: cmd(*vw), (Rejected,), ("rejected",)))

    def encoder() -> Any:
        if "encoder_msg" not in nodes:
            nodes["encoder_msg"] = EncoderNode(context=ctx, parameter_overrides=params(base["encoder"]))
        return nodes["encoder_msg"]

    def sonar_cycle(value: float, stamp_s: int) -> None:
        e = encoder()
        before = (e.invalid, e.cycles.complete)
        for i in range(16):
            m = Range()
            m.header.stamp.sec = stamp_s
            m.header.frame_id = f"sonar_{i:02d}"
            m.min_range, m.max_range = 0.15, 6.5
            m.range = value if i == 3 else 1.0
            e.on_reading(contract.stamp_ns(m.header.stamp), i, contract.reading(m))  # as subscribe_sonars does
        if e.invalid == before[0] + 1:
            raise Rejected(f"cycle with range {value} dropped")
        raise Accepted(f"cycle with range {value} encoded")

    cases.append(Case("message", "sonar-nan", lambda: sonar_cycle(float("nan"), 11), (Rejected,), ("dropped",)))

    def state(positions: list[float], names: list[str]) -> None:
        m = JointState()
        m.position, m.name = positions, names
        if contract.state_of(m) is None:
            raise Rejected("state rejected")
        raise Accepted(f"state {positions} {names} accepted as {contract.state_of(m)}")

    for name, pn in [
        ("state-nan", ([float("nan")], ["som_state"])),
        ("state-negative", ([-1.0], ["som_state"])),
        ("state-fraction", ([2.5], ["som_state"])),
        ("state-two", ([1.0, 2.0], ["som_state"])),
        ("state-empty", ([], [])),
        ("state-wrong-name", ([1.0], ["elbow"])),
        ("state-inf", ([float("inf")], ["som_state"])),
    ]:
        cases.append(Case("message", name, lambda pn=pn: state(*pn), (Rejected,), ("rejected",)))

    def cleanup() -> None:
        for n in nodes.values():
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)

    return cases, cleanup


# ================================================================================================
# Assets and the script entry point


def make_good_policy(work: Path, som_path: Path) -> Path:
    """A structurally valid artefact (untrained Q-table) on the given encoder: what the bad copies start from."""
    from rlga_ros.core import artifacts
    from rlga_ros.core.actions import ActionSet
    from rlga_ros.core.config import LearningConfig, to_mapping
    from rlga_ros.core.som import StateEncoder

    enc = StateEncoder.load(som_path)
    acts = ActionSet()
    q = -np.random.default_rng(0).random((enc.n_states, acts.n))
    meta = {
        "algo": "ttd",
        "task": "wall_following",
        "seed": 1,
        "n_states": enc.n_states,
        "n_actions": acts.n,
        "actions": {"angular_speeds": list(acts.angular_speeds), "linear_speed": acts.linear_speed},
        "config": to_mapping(LearningConfig()),
        "result": {"checks": []},
    }
    out = work / "good_policy"
    artifacts.save(out, {"q": q, "policy": q.argmax(1)}, meta, som_file=som_path)
    artifacts.load(out)
    return out


def core_cases(work: Path, repo: Path, som_path: Path) -> list[Case]:
    good = make_good_policy(work, som_path)
    return (
        map_cases(work)
        + params_cases(work)
        + cli_cases(work, good)
        + file_format_cases(work, som_path, good)
        + bag_cases(work, repo)
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("group", choices=("core", "ros"))
    ap.add_argument("--work", required=True)
    ap.add_argument("--json", required=True)
    ap.add_argument("--som", default=None)
    ap.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    args = ap.parse_args(argv)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    repo = Path(__file__).resolve().parents[1]
    from rlga_ros.core.learning import resolve_som

    som_path = Path(args.som) if args.som else resolve_som("wall_following")
    t0, c0 = time.monotonic(), time.process_time()
    cleanup = None
    if args.group == "core":
        cases = core_cases(work, repo, som_path)
    else:
        good = make_good_policy(work, som_path)
        cases, cleanup = ros_cases(work, som_path, good, args.domain_id)
    gen_wall, gen_cpu = time.monotonic() - t0, time.process_time() - c0
    outcomes = run_cases(cases)
    if cleanup is not None:
        cleanup()
    usage = resource.getrusage(resource.RUSAGE_SELF)
    Path(args.json).write_text(
        json.dumps(
            {
                "group": args.group,
                "generate_wall_s": gen_wall,
                "generate_cpu_s": gen_cpu,
                "wall_s": time.monotonic() - t0,
                "cpu_s": time.process_time() - c0,
                "max_rss_kb": usage.ru_maxrss,
                "outcomes": [dataclasses.asdict(o) for o in outcomes],
            },
            indent=1,
        )
    )
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.exit(main())
