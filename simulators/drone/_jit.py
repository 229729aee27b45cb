"""``njit``: numba's compiler when numba is installed, else the plain Python function.

The drone's kernels are written once, in the subset of Python that numba compiles (loops over
float64 arrays, ``math`` functions, no numpy reductions), so the compiled and the interpreted
versions perform the same IEEE-754 operations in the same order and agree bit for bit (a test
checks it). numba comes with the ``sim`` extra; without it everything still runs, much slower.
Set ``PAC_CERTIFY_NO_JIT=1`` to force the interpreted path.

numba's on-disk cache is invalidated only when the decorated function's own file changes, not
when a function it calls (compiled into it) or a constant it reads changes in another module:
an edit to ``policy.py`` would leave ``episode._rollouts`` running the old forward pass. So
every function compiled here is cached under a stamp of all the Python files of its package
(``_package_digest``): any edit there recompiles its kernels.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["JIT_ENABLED", "njit"]

try:  # pragma: no cover - exercised by whichever environment runs the tests
    if os.environ.get("PAC_CERTIFY_NO_JIT"):
        raise ImportError("disabled by PAC_CERTIFY_NO_JIT")
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None

JIT_ENABLED = _numba is not None


def njit(
    fn: Callable[..., Any] | None = None, *, error_model: str = "python"
) -> Callable[..., Any]:
    """Compile ``fn`` with ``numba.njit(cache=True)`` (no fastmath: IEEE semantics, no FMA
    contraction) when numba is available; the original stays reachable as ``fn.py_func``.

    ``@njit(error_model="numpy")`` drops the zero-division check, so that loops whose
    divisions are guarded by a select (``num / den if den < 0.0 else inf``) can be vectorised;
    only for code that never divides by zero when interpreted (where Python would raise).
    """
    if fn is None:
        return lambda f: njit(f, error_model=error_model)
    if _numba is None:
        fn.py_func = fn  # type: ignore[attr-defined]
        return fn
    dispatcher = _numba.njit(cache=True, nogil=True, error_model=error_model)(fn)
    try:  # where numba (0.68) keeps the stamp its cache index must match
        index = dispatcher._cache._cache_file
        index._source_stamp = (index._source_stamp, _package_digest(inspect.getfile(fn)))
    except AttributeError:  # pragma: no cover - another numba: compile in every process
        dispatcher = _numba.njit(cache=False, nogil=True, error_model=error_model)(fn)
    return dispatcher


@functools.cache
def _package_digest_of(folder: str) -> str:
    digest = hashlib.sha256()
    for path in sorted(Path(folder).glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _package_digest(source_file: str) -> str:
    """SHA-256 of the names and contents of the Python files beside ``source_file``."""
    return _package_digest_of(str(Path(source_file).resolve().parent))
