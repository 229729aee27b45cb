"""PyBullet, imported without the banner its C module prints.

``import pybullet`` writes "pybullet build time: …" to the process's standard error (file
descriptor 2, below Python's ``sys.stderr``), so a CLI error from a PyBullet task would print that
line before its one-line message. :func:`import_pybullet` sends descriptor 2 to the null device for
the duration of the first import only; later imports find the module in ``sys.modules``.
"""

from __future__ import annotations

import importlib
import os
import sys
from types import ModuleType

__all__ = ["import_pybullet"]


def import_pybullet() -> ModuleType:
    """The ``pybullet`` module, imported quietly on first use.

    Raises
    ------
    ImportError
        When pybullet is not installed (the ``sim`` extra); the caller names the extra.
    """
    module = sys.modules.get("pybullet")
    if module is not None:
        return module
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
            return importlib.import_module("pybullet")
    finally:
        os.dup2(saved, 2)
        os.close(saved)
