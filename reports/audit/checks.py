"""A ``Check`` (one thing verified, or one claim listed as asserted) and the ``VerificationReport``.

Three outcomes per check: ``ok`` (re-derived from evidence and matching), ``FAIL`` (a mismatch,
a missing input, a malformed part) and ``ASSERTED`` (a claim of the certificate that verify
cannot re-derive from any evidence it has: it is listed, not proven). The report's exit status:

====  ==========================================================================================
0     verified: every check passed and no claim is only asserted (or ``accept_asserted``)
1     not verified: at least one check failed
2     unreadable: not a certificate (bad JSON, unknown schema version), or a bad argument
3     verified except asserted claims: every check passed, but some claims could not be
      re-derived (listed); the auditor may accept them with ``--accept-asserted``
====  ==========================================================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "EXIT_ASSERTED",
    "EXIT_FAILED",
    "EXIT_UNREADABLE",
    "EXIT_VERIFIED",
    "Check",
    "VerificationReport",
    "asserted",
    "shown",
]

EXIT_VERIFIED, EXIT_FAILED, EXIT_UNREADABLE, EXIT_ASSERTED = 0, 1, 2, 3


@dataclass(frozen=True)
class Check:
    """One thing verified: its name, whether it passed, and what was found.

    ``asserted`` marks a claim verify could not re-derive (``ok`` is then True: nothing
    contradicts it, but nothing proves it either).
    """

    name: str
    ok: bool
    detail: str
    asserted: bool = False

    def line(self) -> str:
        tag = "FAIL" if not self.ok else ("ASSERTED" if self.asserted else "ok  ")
        return f"{tag}  {self.name}: {self.detail}"


def asserted(name: str, detail: str) -> Check:
    """A claim of the certificate that no evidence available to verify re-derives."""
    return Check(name, True, detail, asserted=True)


def shown(name: str, detail: str) -> Check:
    """A record shown for the auditor's information, not a claim the guarantee rests on."""
    return Check(name, True, f"{detail} (shown, not verifiable)")


@dataclass(frozen=True)
class VerificationReport:
    """Every check made on one certificate (see module docstring for the exit statuses)."""

    path: Path
    mode: str
    tolerance: float
    checks: tuple[Check, ...]
    accept_asserted: bool = False

    @property
    def failures(self) -> tuple[Check, ...]:
        return tuple(c for c in self.checks if not c.ok)

    @property
    def asserted_claims(self) -> tuple[Check, ...]:
        return tuple(c for c in self.checks if c.ok and c.asserted)

    @property
    def ok(self) -> bool:
        """Verified: at least one check, none failed, no unaccepted asserted claim."""
        return (
            bool(self.checks)
            and not self.failures
            and (self.accept_asserted or not self.asserted_claims)
        )

    @property
    def exit_status(self) -> int:
        if not self.checks or self.failures:
            return EXIT_FAILED
        return EXIT_VERIFIED if self.ok else EXIT_ASSERTED

    def summary(self) -> str:
        rule = (
            f"floats to |Δ| ≤ {self.tolerance:g} absolute, bounds one-sided (never below the "
            "recomputed bound); integers, strings, booleans exactly"
        )
        claims = self.asserted_claims
        names = ", ".join(dict.fromkeys(c.name for c in claims))
        if self.failures or not self.checks:
            first = self.failures[0] if self.failures else Check("checks", False, "none made")
            return (
                f"NOT verified ({self.mode}): {len(self.failures)} of {len(self.checks)} checks "
                f"failed ({rule}); first: {first.name}: {first.detail}"
            )
        if claims and not self.accept_asserted:
            return (
                f"verified except asserted claims ({self.mode}): {len(self.checks) - len(claims)}"
                f" checks passed ({rule}); {len(claims)} claim(s) could not be re-derived and are"
                f" only asserted: {names}; review them and pass --accept-asserted to accept"
            )
        accepted = f"; {len(claims)} asserted claim(s) accepted: {names}" if claims else ""
        return (
            f"verified ({self.mode}): all {len(self.checks) - len(claims)} checks passed "
            f"({rule}){accepted}"
        )
