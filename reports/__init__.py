"""Certificate documents (HTML, Markdown, JSON) rendered from a ``pac_certify.Certificate``.

>>> import reports
>>> paths = reports.render(certificate, "out/")       # doctest: +SKIP
>>> paths["html"]                                     # doctest: +SKIP
PosixPath('out/certificate.html')

``render``/``render_string`` need the ``report`` extra (jinja2, matplotlib) and import it only when
called; ``reports.verify`` and ``reports.schema`` need only the core, so ``pac-certify verify``
works without the extra.
"""

from __future__ import annotations

import importlib
from typing import Any

# public name -> submodule that defines it (imported on first access: keeps jinja2/matplotlib
# out of `import reports.verify`)
_LAZY = {
    "render": "rendering",
    "render_string": "rendering",
    "FORMATS": "rendering",
    "build_context": "context",
    "verify_certificate": "verify",
    "VerificationReport": "verify",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'reports' has no attribute {name!r}")
    return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)


def __dir__() -> list[str]:
    return sorted(__all__)
