"""Reading files that may be hostile: YAML, JSON and ``.npz`` with caps checked *before* the cost.

Why: a 517-byte YAML file of nested aliases expanded to > 4 GiB in the code that walks it, and a 6 MB
``.npz`` whose header declares a huge array allocated 6 GiB in ``np.load``. Every reader here refuses
such files with one line naming the file and the limit, and never allocates more than a small multiple
of the caps below:

- YAML: a byte cap; the document is *composed* (libyaml, linear in the file's size, nesting limited to
  1000 by libyaml) and its node graph checked — at most ``max_aliases`` aliases, ``max_depth`` levels,
  ``max_nodes`` nodes *counted with every alias expanded*, no recursive anchors, no duplicate keys —
  before any Python object is built;
- JSON: a byte cap, UTF-8, nesting depth, and the expected top-level type (``meta.json`` holding a
  list is an error, not an ``AttributeError`` later);
- ``.npz``: at most ``max_members`` members; each member's ``.npy`` header (shape, dtype, byte order) is
  read from the zip stream and checked — no object dtype (so no pickles), numeric/bool/str kinds only,
  ``nbytes`` per array and in total under the caps, and equal to what the zip entry really holds — and
  only then is the array read (``allow_pickle=False``).

Errors are :class:`~rlga_ros.core.errors.InputError` unless the caller passes its own type (``error=``,
e.g. ``MapError``), so each loader keeps its error class. Pure core: no ROS.
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

from .errors import InputError

#: defaults, sized for this package's files (the largest shipped YAML is 3 KB, JSON 20 KB, .npz 200 KB)
MAX_YAML_BYTES = 1 << 20  # 1 MiB
MAX_YAML_NODES = 200_000  # after alias expansion; a 10,000-segment map has ~31,000
MAX_YAML_ALIASES = 100
MAX_YAML_DEPTH = 64
MAX_JSON_BYTES = 16 << 20  # 16 MiB (meta.json holds the full config and every convergence check)
MAX_JSON_DEPTH = 64
MAX_NPZ_FILE_BYTES = 256 << 20  # the .npz on disk
MAX_NPZ_ARRAY_BYTES = 128 << 20  # one array in memory (negative_flags of 10^8 steps would be 100 MB)
MAX_NPZ_TOTAL_BYTES = 256 << 20  # all arrays of one file in memory
MAX_NPZ_MEMBERS = 64
NPZ_KINDS = "biufU"  # bool, int, uint, float, unicode string (the SOM's JSON meta)

ErrorType = Callable[[str], Exception]

_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def read_capped(path: str | Path, max_bytes: int, what: str = "file", error: ErrorType = InputError) -> bytes:
    """The bytes of ``path``, refusing files larger than ``max_bytes`` without reading them whole."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise error(f"{path}: {what} is a directory, expected a file") from None
    except OSError as e:
        raise error(f"{path}: cannot read {what}: {e.strerror or e}") from None
    if len(data) > max_bytes:
        raise error(f"{path}: {what} is larger than {_size(max_bytes)} (refused)")
    return data


def _size(n: int) -> str:
    return f"{n >> 20} MiB" if n >= 1 << 20 else f"{n >> 10} KiB" if n >= 1 << 10 else f"{n} bytes"


def decode_utf8(data: bytes, source: str, error: ErrorType = InputError) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{source}: not UTF-8 text (byte {e.start})") from None


# -- YAML ---------------------------------------------------------------------------------------------


def compose_yaml(
    text: str,
    source: str,
    *,
    max_bytes: int = MAX_YAML_BYTES,
    max_nodes: int = MAX_YAML_NODES,
    max_aliases: int = MAX_YAML_ALIASES,
    max_depth: int = MAX_YAML_DEPTH,
    error: ErrorType = InputError,
    precheck: Callable[[yaml.Node, str], None] | None = None,
) -> yaml.Node | None:
    """The checked node graph of one YAML document (``None`` for an empty one).

    Syntax errors become ``error("source:line: YAML syntax error: ...")``. ``precheck(node, source)``
    runs first on the composed graph (cheap caller checks such as list lengths, which never expand aliases).
    """
    if len(text) > max_bytes:
        raise error(f"{source}: YAML document is larger than {_size(max_bytes)} (refused)")
    try:
        loader = _Loader(text)
        try:
            node = loader.get_single_node()
        finally:
            loader.dispose()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else 1
        raise error(f"{source}:{line}: YAML syntax error (not valid YAML): {_one_line(exc.problem or exc)}") from None
    except yaml.YAMLError as exc:
        raise error(f"{source}:1: YAML error: {_one_line(exc)}") from None
    except RecursionError:
        raise error(f"{source}: YAML nested too deeply (refused)") from None
    if node is not None:
        if precheck is not None:
            precheck(node, source)
        check_node_graph(node, source, max_nodes=max_nodes, max_aliases=max_aliases, max_depth=max_depth, error=error)
    return node


def _one_line(x: Any) -> str:
    return " ".join(str(x).split())


def check_node_graph(
    root: yaml.Node, source: str, *, max_nodes: int, max_aliases: int, max_depth: int, error: ErrorType = InputError
) -> int:
    """Refuse alias bombs: count aliases (nodes reached more than once), depth, recursion and the number
    of nodes with every alias expanded (memoised, so this costs one pass over the *composed* graph).
    Returns the expanded node count."""
    expanded: dict[int, int] = {}  # id(node) -> expanded size, once finished
    on_path: set[int] = set()
    seen: set[int] = set()
    aliases = 0
    seen.add(id(root))
    # iterative DFS: (node, depth, children iterator or None)
    stack: list[tuple[yaml.Node, int, list | None]] = [(root, 1, None)]
    while stack:
        node, depth, kids = stack.pop()
        nid = id(node)
        if kids is None:
            if nid in expanded:  # an alias of a finished node
                continue
            if nid in on_path:
                line = node.start_mark.line + 1
                raise error(f"{source}:{line}: recursive YAML alias (an anchor used inside itself) refused")
            if depth > max_depth:
                line = node.start_mark.line + 1
                raise error(f"{source}:{line}: YAML nested deeper than {max_depth} levels (refused)")
            on_path.add(nid)
            if isinstance(node, yaml.SequenceNode):
                children = list(node.value)
            elif isinstance(node, yaml.MappingNode):
                children = [x for kv in node.value for x in kv]
                keys = [k.value for k, _v in node.value if isinstance(k, yaml.ScalarNode) and k.value != "<<"]
                if len(set(keys)) != len(keys):
                    dup = next(k for i, k in enumerate(keys) if k in keys[:i])
                    line = next(
                        k.start_mark.line + 1
                        for k, _v in reversed(node.value)
                        if isinstance(k, yaml.ScalarNode) and k.value == dup
                    )
                    raise error(
                        f"{source}:{line}: duplicate key {dup[:80]!r} (the first value would be silently replaced)"
                    )
            else:
                children = []
            stack.append((node, depth, children))
            for ch in children:
                if id(ch) in seen:  # reached before: an alias (or a recursion, caught on pop)
                    aliases += 1
                    if aliases > max_aliases:
                        line = ch.start_mark.line + 1
                        raise error(
                            f"{source}:{line}: more than {max_aliases} YAML aliases (refused: "
                            f"alias expansion can blow up memory)"
                        )
                seen.add(id(ch))
                stack.append((ch, depth + 1, None))
            continue
        total = 1 + sum(expanded[id(ch)] for ch in kids)
        if total > max_nodes:
            line = node.start_mark.line + 1
            raise error(f"{source}:{line}: YAML document expands to more than {max_nodes} nodes (refused)")
        expanded[nid] = total
        on_path.discard(nid)
    return expanded[id(root)]


def construct_yaml(node: yaml.Node | None, source: str, error: ErrorType = InputError) -> Any:
    """Python data of a node graph checked by :func:`compose_yaml` (safe tags only)."""
    if node is None:
        return None
    constructor = yaml.SafeLoader("")
    try:
        return constructor.construct_document(node)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else 1
        raise error(f"{source}:{line}: YAML error: {_one_line(exc.problem or exc)}") from None
    except yaml.YAMLError as exc:
        raise error(f"{source}: YAML error: {_one_line(exc)}") from None
    except (ValueError, OverflowError) as exc:  # e.g. an integer of more than 4300 digits
        raise error(f"{source}: YAML value refused: {_one_line(exc)}") from None
    finally:
        constructor.dispose()


def load_yaml_text(text: str, source: str = "<string>", *, error: ErrorType = InputError, **limits) -> Any:
    """``yaml.safe_load`` with the caps of :func:`compose_yaml`."""
    return construct_yaml(compose_yaml(text, source, error=error, **limits), source, error=error)


def load_yaml_file(
    path: str | Path,
    *,
    what: str = "YAML file",
    expect: type | None = None,
    error: ErrorType = InputError,
    max_bytes: int = MAX_YAML_BYTES,
    **limits,
) -> Any:
    """A capped YAML file; ``expect=dict`` also requires a mapping at top level (empty file -> ``{}``)."""
    data = read_capped(path, max_bytes, what, error)
    text = decode_utf8(data, str(path), error)
    value = load_yaml_text(text, str(path), error=error, max_bytes=max_bytes, **limits)
    if expect is dict and value is None:
        return {}
    if expect is not None and not isinstance(value, expect):
        raise error(f"{path}: expected a {_type_name(expect)} at top level, got {_type_name(type(value))}")
    return value


def _type_name(t: type) -> str:
    return {
        dict: "mapping",
        list: "list",
        str: "string",
        int: "integer",
        float: "number",
        type(None): "empty document",
    }.get(t, t.__name__)


# -- JSON ---------------------------------------------------------------------------------------------


def load_json_text(
    text: str,
    source: str,
    *,
    expect: type | None = dict,
    max_depth: int = MAX_JSON_DEPTH,
    error: ErrorType = InputError,
) -> Any:
    """``json.loads`` that names ``source``, limits nesting and checks the top-level type."""
    if text.count("[") + text.count("{") > max_depth and _json_depth(text) > max_depth:
        raise error(f"{source}: JSON nested deeper than {max_depth} levels (refused)")
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise error(f"{source}: corrupt JSON: {e}") from None
    except (ValueError, RecursionError) as e:
        raise error(f"{source}: JSON refused: {_one_line(e)}") from None
    if expect is not None and not isinstance(value, expect):
        raise error(
            f"{source}: expected a JSON {'object' if expect is dict else _type_name(expect)} "
            f"at top level, got {_json_name(value)}"
        )
    return value


def _json_name(v: Any) -> str:
    return {
        dict: "an object",
        list: "an array",
        str: "a string",
        int: "a number",
        float: "a number",
        bool: "a boolean",
        type(None): "null",
    }.get(type(v), type(v).__name__)


def _json_depth(text: str) -> int:
    """Upper bound of the bracket nesting (brackets inside strings counted too: only ever too high)."""
    depth = best = 0
    for ch in text:
        if ch in "[{":
            depth += 1
            if depth > best:
                best = depth
        elif ch in "]}":
            depth -= 1
    return best


def load_json_file(
    path: str | Path,
    *,
    what: str = "JSON file",
    expect: type | None = dict,
    max_bytes: int = MAX_JSON_BYTES,
    error: ErrorType = InputError,
) -> Any:
    data = read_capped(path, max_bytes, what, error)
    return load_json_text(decode_utf8(data, str(path), error), str(path), expect=expect, error=error)


# -- .npz ---------------------------------------------------------------------------------------------


def npz_headers(
    path: str | Path,
    *,
    max_members: int = MAX_NPZ_MEMBERS,
    max_array_bytes: int = MAX_NPZ_ARRAY_BYTES,
    max_total_bytes: int = MAX_NPZ_TOTAL_BYTES,
    kinds: str = NPZ_KINDS,
    error: ErrorType = InputError,
) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """``{name: (shape, dtype)}`` of every array of an ``.npz``, checked without reading any array."""
    out: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    with _open_zip(path, error) as zf:
        _check_members(zf, path, max_members, error)
        total = 0
        for info in zf.infolist():
            name, shape, dtype, nbytes = _member_header(zf, info, path, max_array_bytes, kinds, error)
            total += nbytes
            if total > max_total_bytes:
                raise error(f"{path}: arrays hold more than {_size(max_total_bytes)} in total (refused)")
            out[name] = (shape, dtype)
    return out


def load_npz(
    path: str | Path,
    *,
    max_file_bytes: int = MAX_NPZ_FILE_BYTES,
    max_members: int = MAX_NPZ_MEMBERS,
    max_array_bytes: int = MAX_NPZ_ARRAY_BYTES,
    max_total_bytes: int = MAX_NPZ_TOTAL_BYTES,
    kinds: str = NPZ_KINDS,
    what: str = ".npz file",
    error: ErrorType = InputError,
) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` (``np.savez``/``savez_compressed``), each header checked before it is read."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except OSError as e:
        raise error(f"{path}: cannot read {what}: {e.strerror or e}") from None
    if not path.is_file():
        raise error(f"{path}: {what} is not a regular file")
    if size > max_file_bytes:
        raise error(f"{path}: {what} is larger than {_size(max_file_bytes)} (refused)")
    arrays: dict[str, np.ndarray] = {}
    with _open_zip(path, error) as zf:
        _check_members(zf, path, max_members, error)
        total = 0
        checked = []
        for info in zf.infolist():  # all headers first: nothing is allocated for a refused file
            name, shape, dtype, nbytes = _member_header(zf, info, path, max_array_bytes, kinds, error)
            total += nbytes
            if total > max_total_bytes:
                raise error(f"{path}: arrays hold more than {_size(max_total_bytes)} in total (refused)")
            checked.append((info, name))
        for info, name in checked:
            try:
                with zf.open(info) as fh:
                    arrays[name] = np.lib.format.read_array(fh, allow_pickle=False)
            except (ValueError, OSError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile) as e:
                raise error(f"{path}: array {name!r} unreadable ({type(e).__name__}: {_one_line(e)})") from None
    return arrays


def _open_zip(path: str | Path, error: ErrorType) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(path)
    except FileNotFoundError:
        raise error(f"{path}: not found") from None
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
        raise error(
            f"{path}: unreadable: not a readable .npz (zip) file ({type(e).__name__}: {_one_line(e)})"
        ) from None


def _check_members(zf: zipfile.ZipFile, path, max_members: int, error: ErrorType) -> None:
    infos = zf.infolist()
    if len(infos) > max_members:
        raise error(f"{path}: {len(infos)} members, more than {max_members} (refused)")
    names = [i.filename for i in infos]
    if len(set(names)) != len(names):
        raise error(f"{path}: duplicate member names")
    for i in infos:
        if not i.filename.endswith(".npy"):
            raise error(f"{path}: member {i.filename!r} is not a .npy array")


def _member_header(
    zf: zipfile.ZipFile, info: zipfile.ZipInfo, path, max_array_bytes: int, kinds: str, error: ErrorType
) -> tuple[str, tuple[int, ...], np.dtype, int]:
    name = info.filename[:-4]
    fmt = np.lib.format
    try:
        with zf.open(info) as fh:
            version = fmt.read_magic(fh)
            if version == (1, 0):
                shape, fortran, dtype = fmt.read_array_header_1_0(fh)
            elif version in ((2, 0), (3, 0)):
                shape, fortran, dtype = fmt.read_array_header_2_0(fh)
            else:
                raise ValueError(f"unsupported .npy version {version}")
            header_len = fh.tell()
    except (ValueError, OSError, EOFError, SyntaxError, TypeError, zipfile.BadZipFile, NotImplementedError) as e:
        raise error(f"{path}: array {name!r} has a bad header ({type(e).__name__}: {_one_line(e)})") from None
    if dtype.hasobject or dtype.kind not in kinds or dtype.fields is not None or dtype.subdtype is not None:
        raise error(
            f"{path}: array {name!r} has dtype {dtype.str!r}; only plain "
            f"bool/int/float/str arrays are read (no objects, no pickles)"
        )
    if not all(isinstance(n, int) and n >= 0 for n in shape) or len(shape) > 8:
        raise error(f"{path}: array {name!r} has an invalid shape {shape!r}")
    count = math.prod(shape)
    nbytes = count * dtype.itemsize
    if nbytes > max_array_bytes:
        raise error(
            f"{path}: array {name!r} of shape {shape} {dtype} needs {nbytes:,} bytes, more than the "
            f"{_size(max_array_bytes)} cap (refused before reading)"
        )
    if header_len + nbytes != info.file_size:
        raise error(
            f"{path}: array {name!r}: header says shape {shape} {dtype} ({nbytes:,} bytes), the file holds "
            f"{info.file_size - header_len:,} (truncated or forged)"
        )
    return name, tuple(shape), dtype, nbytes
