"""Keeping numba's on-disk cache of the kernels honest across edits of the files they depend on.

A module of its own (no numba import, no other core import) so that every kernel module can call it at
import time without an import cycle.
"""

from __future__ import annotations


def refresh_cache(module, deps) -> None:
    """Forget ``module``'s cached kernels when a file they were compiled from changed.

    Why: numba's cache checks only the source file of each kernel, but a kernel also freezes what it
    calls in other modules (the judge's simulator kernels) and the layout constants it reads; after an
    edit of one of those, a stale machine-code copy would load silently. A SHA-256 of the ``deps``
    files is kept beside the cache; when it differs, every cached kernel of ``module`` is flushed and
    compiles afresh. An unwritable cache directory is left alone (numba then compiles in memory)."""
    import hashlib
    from pathlib import Path

    kernels_ = [f for f in vars(module).values() if getattr(f, "_cache", None) is not None and hasattr(f, "py_func")]
    if not kernels_:
        return
    digest = hashlib.sha256(b"".join(Path(d.__file__).read_bytes() for d in deps)).hexdigest()
    stamp = Path(kernels_[0]._cache._cache_path) / f"{Path(module.__file__).stem}.deps.sha256"
    try:
        if stamp.read_text() == digest:
            return
    except OSError:
        pass
    try:
        for f in kernels_:
            f._cache.flush()
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        pass
