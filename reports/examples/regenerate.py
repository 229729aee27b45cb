"""Regenerate the example certificate in this folder from its shipped inputs, or check it.

    python reports/examples/regenerate.py           # rewrite certificate.json/.html/.md and plots
    python reports/examples/regenerate.py --check   # regenerate elsewhere; exit 1 if out of date

Regenerating runs the command the certificate records (``COMMAND``) with the installed
``pac-certify``, in this folder, so the shipped files are exactly what a user would get. The
check regenerates into a temporary folder and compares the new ``certificate.json`` with the
shipped one field by field, numbers to ``verify``'s tolerance (a newer CVXPY or Clarabel release
may change last digits; nothing else may change), leaving out where it was made (``environment``).
``tests/test_reports_example.py`` runs the check.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
INPUTS = ("costs.csv", "prior.json", "validation.csv")
CREATED = "2026-01-01T00:00:00+00:00"
COMMAND = (
    "certify", "costs.csv", "--prior", "prior.json", "--validation", "validation.csv",
    "--out", ".", "--created", CREATED,
)  # fmt: skip
NOT_COMPARED = ("environment",)  # Python, platform, package versions, git commit


def regenerate(folder: Path = HERE) -> subprocess.CompletedProcess:
    """Run ``pac-certify`` + ``COMMAND`` in ``folder`` (the inputs are copied there first when it
    is not this folder). Returns the finished process (``check=True``: a failure raises)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if folder.resolve() != HERE:
        for name in INPUTS:
            shutil.copy(HERE / name, folder / name)
    return subprocess.run(
        [sys.executable, "-m", "pac_certify", *COMMAND],
        cwd=folder,
        check=True,
        capture_output=True,
        text=True,
    )


def mismatches(shipped: dict, fresh: dict) -> list[str]:
    """Where ``fresh`` differs from ``shipped`` beyond ``verify``'s tolerance."""
    from reports.verify import TOLERANCE, differences

    def compared(d: dict) -> dict:
        return {k: v for k, v in d.items() if k not in NOT_COMPARED}

    # two-sided: the fresh certificate is another computation of the same numbers, not an audit
    # of the shipped one (``verify`` does that, one-sided), and its last bits may fall on either
    # side (numpy's SIMD loops differ between CPUs; solvers between releases)
    found = differences(
        compared(shipped), compared(fresh), "certificate", TOLERANCE, one_sided=False
    )
    return [f"{where}: {text}" for where, text, _ in found if where]


def check() -> list[str]:
    """Regenerate into a temporary folder and return the mismatches with the shipped files."""
    shipped = json.loads((HERE / "certificate.json").read_text(encoding="utf-8"))
    with tempfile.TemporaryDirectory() as tmp:
        regenerate(Path(tmp))
        fresh = json.loads((Path(tmp) / "certificate.json").read_text(encoding="utf-8"))
    return mismatches(shipped, fresh)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check; write nothing here")
    args = parser.parse_args(argv)
    if args.check:
        found = check()
        print("\n".join(found) if found else "the example is up to date")
        return 1 if found else 0
    print(regenerate().stdout, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
