"""Every script under scripts/ pins OpenBLAS to one thread before numpy is loaded.

Why: ``rlga_ros/__init__.py`` sets ``OPENBLAS_NUM_THREADS=1`` before numpy, but a script that imports numpy
first gets OpenBLAS's default thread pool; on the 2 shared cores its threads spin and contend on the
Markov filter's small solves, inflating the CPU figures the docs quote. A script passes when, at module
level, an ``os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")`` (as ``scripts/calibrate_certificates.py``
does) or an import of ``rlga_ros`` comes before its first import of a numpy-loading module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SCRIPTS = sorted((Path(__file__).resolve().parents[1] / "scripts").glob("*.py"))
#: top-level packages that load numpy (and with it OpenBLAS) on import
NUMPY_LOADERS = {"numpy", "scipy", "matplotlib", "numba", "minisom", "pandas", "sklearn", "torch"}


def _imported_roots(node: ast.stmt) -> set[str]:
    if isinstance(node, ast.Import):
        return {a.name.split(".")[0] for a in node.names}
    if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
        return {node.module.split(".")[0]}
    return set()


def _pins_openblas(node: ast.stmt) -> bool:
    """``os.environ.setdefault("OPENBLAS_NUM_THREADS", ...)`` or ``os.environ["OPENBLAS_NUM_THREADS"] = ...``."""
    if isinstance(node, ast.Expr) and isinstance(node.value, ast.Call):
        call = node.value
        return (
            ast.unparse(call.func) == "os.environ.setdefault"
            and bool(call.args)
            and isinstance(call.args[0], ast.Constant)
            and call.args[0].value == "OPENBLAS_NUM_THREADS"
        )
    if isinstance(node, ast.Assign):
        return any(ast.unparse(t) == "os.environ['OPENBLAS_NUM_THREADS']" for t in node.targets)
    return False


def first_unpinned_numpy_import(source: str) -> int | None:
    """Line of the first module-level numpy-loading import not preceded by the pin or by rlga_ros; None if safe."""
    for node in ast.parse(source).body:
        if _pins_openblas(node) or "rlga_ros" in _imported_roots(node):
            return None
        if _imported_roots(node) & NUMPY_LOADERS:
            return node.lineno
    return None


def test_the_check_tells_pinned_from_unpinned():
    assert first_unpinned_numpy_import("import os\nimport numpy as np\n") == 2
    assert first_unpinned_numpy_import("from scipy import stats\n") == 1
    pinned = 'import os\nos.environ.setdefault("OPENBLAS_NUM_THREADS", "1")\nimport numpy as np\n'
    assert first_unpinned_numpy_import(pinned) is None
    assert first_unpinned_numpy_import("import rlga_ros\nimport numpy\n") is None
    assert first_unpinned_numpy_import("from rlga_ros.core import som\nimport numpy\n") is None


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_script_pins_openblas_before_numpy(script):
    line = first_unpinned_numpy_import(script.read_text())
    assert line is None, (
        f"{script.name}:{line}: imports numpy before rlga_ros without "
        f'os.environ.setdefault("OPENBLAS_NUM_THREADS", "1") (see scripts/calibrate_certificates.py)'
    )
