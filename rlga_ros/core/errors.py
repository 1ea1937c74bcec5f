"""One base class for every "your input is wrong" error, so callers can tell it from a bug.

``rlga`` (``cli.main``) turns an :class:`RlgaError` into a one-line message and exit code
:data:`EXIT_BAD_INPUT`; any other exception — a plain ``ValueError`` from a programming mistake
included — keeps its traceback. The specific types (``MapError``, ``ConfigError``, ``SomFileError``,
``ArtifactError``, ``BagError``, the nodes' ``ParamError``) derive from it *and* from ``ValueError``,
so code that already catches ``ValueError`` keeps working.
"""

from __future__ import annotations

#: process exit code for usage errors and bad input (files, parameters, arguments)
from .exit_codes import USAGE as EXIT_BAD_INPUT  # noqa: F401  (re-exported: = 2; the one table: core/exit_codes.py)


class RlgaError(Exception):
    """Bad input: the message names the file, key or parameter and the problem (one line)."""


class InputError(RlgaError, ValueError):
    """A file or value refused by a generic check (size caps, YAML aliases, .npz headers, ...)."""


class UsageError(RlgaError, ValueError):
    """A command-line argument is wrong (out of range, inconsistent with another one)."""
