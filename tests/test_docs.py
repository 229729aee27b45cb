"""Documentation that runs: the public API's docstring examples (doctest) and their sections."""

from __future__ import annotations

import doctest
import importlib
import io

import pytest

import pac_certify

# the modules of the public API whose docstring examples are run
DOCTESTED = (
    "pac_certify",
    "pac_certify.bounds",
    "pac_certify.certificate",
    "pac_certify.certification",
    "pac_certify.costs",
    "pac_certify.deployment",
    "pac_certify.posterior",
    "pac_certify._data_checks",
)
# public callables that must have numpydoc Parameters/Returns/Examples sections
DOCUMENTED = (
    "certify",
    "optimize_posterior",
    "load_costs",
    "as_cost_matrix",
    "load_certificate",
    "Certificate.sample",
    "Certificate.save",
)


@pytest.mark.parametrize("name", DOCTESTED)
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    out = io.StringIO()
    for test in doctest.DocTestFinder().find(module, name):
        runner.run(test, out=out.write)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, out.getvalue()
    assert result.attempted > 0, f"{name} has no docstring example"


@pytest.mark.parametrize("name", DOCUMENTED)
def test_public_api_docstrings_have_numpydoc_sections(name):
    obj = pac_certify
    for part in name.split("."):
        obj = getattr(obj, part)
    doc = obj.__doc__ or ""
    for section in ("Parameters", "Returns", "Examples"):
        assert f"\n    {section}\n    ----" in doc or f"\n        {section}\n        ----" in doc, (
            f"{name}: no {section} section"
        )
