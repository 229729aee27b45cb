"""The example certificate shipped in reports/examples/ is current: it verifies from its shipped
inputs, the CLI command it records regenerates it, and re-rendering gives the same documents."""

from __future__ import annotations

import importlib.util
import json
import re
import shlex

from conftest import REPO

import reports
from reports.verify import TOLERANCE, differences

EXAMPLE = REPO / "reports" / "examples"
DOCUMENTS = ("certificate.html", "certificate.md")


def _stored() -> dict:
    return json.loads((EXAMPLE / "certificate.json").read_text(encoding="utf-8"))


def _matplotlib_version(svg: str) -> str:
    return re.search(r"Matplotlib v([\w.]+)", svg).group(1)


def test_example_verifies_from_its_shipped_inputs(run_cli):
    proc = run_cli("verify", str(EXAMPLE / "certificate.json"))
    # every number re-derived; that the prior predates the data is the author's word
    assert proc.returncode == 3, proc.stdout + proc.stderr
    claims = [line.split(":")[0] for line in proc.stdout.splitlines() if line.startswith("ASS")]
    assert claims == ["ASSERTED  prior fixed before the data"]
    assert "input costs: file costs.csv" in proc.stdout


def _script():
    """reports/examples/regenerate.py, imported from its path (it is not a package module)."""
    spec = importlib.util.spec_from_file_location("regenerate_example", EXAMPLE / "regenerate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_example_regenerates_from_the_command_it_records(tmp_path):
    script = _script()
    stored = _stored()
    assert shlex.split(stored["provenance"]["command"]) == ["pac-certify", *script.COMMAND]
    script.regenerate(tmp_path)
    fresh = json.loads((tmp_path / "certificate.json").read_text(encoding="utf-8"))
    # numbers to verify's tolerance, since another CVXPY/Clarabel release may change last bits
    mismatches = script.mismatches(stored, fresh)
    assert not mismatches, "\n".join(mismatches)
    changed = script.mismatches(stored, stored | {"bound": stored["bound"] + 1e-6})
    assert [m.split(":")[0] for m in changed] == ["certificate.bound"]


def test_example_comparison_catches_a_changed_number():
    stored = _stored()
    changed = json.loads(json.dumps(stored))
    changed["bound"] += 10 * TOLERANCE
    assert [where for where, _, _ in differences(stored, changed, "c", TOLERANCE) if where] == [
        "c.bound"
    ]


def test_example_documents_rerender_identically(tmp_path):
    written = reports.render(_stored(), tmp_path, formats=("html", "md"), base_dir=EXAMPLE)
    plots = {k: p for k, p in written.items() if k.startswith("svg:")}
    assert plots, "the example has plots"
    same_matplotlib = all(
        _matplotlib_version(p.read_text()) == _matplotlib_version((EXAMPLE / p.name).read_text())
        for p in plots.values()
    )
    for name in DOCUMENTS:
        new, old = (tmp_path / name).read_text(), (EXAMPLE / name).read_text()
        if not same_matplotlib:  # glyph paths change with matplotlib; the rest must not
            new, old = (re.sub(r"<svg .*?</svg>", "<svg/>", t, flags=re.S) for t in (new, old))
        assert new == old, name
    if same_matplotlib:
        for path in plots.values():
            assert path.read_bytes() == (EXAMPLE / path.name).read_bytes(), path.name
