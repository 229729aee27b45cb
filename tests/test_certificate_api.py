"""The Certificate's Python API: save / to_html / to_markdown through the renderer entry point
(fault-isolated, with a clear message when missing), a compact repr, and the data warnings."""

from __future__ import annotations

import json
from importlib import metadata

import numpy as np
import pytest

import pac_certify
from pac_certify import _renderers, certify
from pac_certify._renderers import RendererUnavailableError

CREATED = "2026-01-01T00:00:00+00:00"


@pytest.fixture(scope="module")
def cert():
    rng = np.random.default_rng(0)
    costs = (rng.uniform(size=(40, 300)) < rng.uniform(0.05, 0.5, size=(40, 1))).astype(float)
    return certify(costs, delta=0.01, policy_names=[f"seed-{i}" for i in range(40)],
                   created=CREATED)  # fmt: skip


def test_repr_is_a_few_lines(cert):
    text = repr(cert)
    lines = text.splitlines()
    assert 2 <= len(lines) <= 4
    assert len(text) < 400
    assert lines[0].startswith("Certificate: B = ")
    assert "δ = 0.01, N = 300, m = 40" in lines[0]
    top = max(range(40), key=lambda i: cert.q[i])
    assert f"'seed-{top}'" in lines[1]
    assert "deploy:" in lines[2]


def test_save_writes_json_html_md_and_plots(cert, tmp_path):
    written = cert.save(tmp_path / "out")
    assert {"json", "html", "md"} <= set(written)
    assert any(k.startswith("svg:") for k in written)
    data = json.loads(written["json"].read_text())
    assert pac_certify.Certificate.from_dict(data) == cert
    assert written["html"].read_text() == cert.to_html(base_dir=tmp_path / "out")
    assert written["md"].read_text() == cert.to_markdown(base_dir=tmp_path / "out")
    assert cert.guarantee in written["md"].read_text().replace("\\", "")


def test_save_rejects_unknown_formats(cert, tmp_path):
    with pytest.raises(pac_certify.InvalidInputError, match="formats"):
        cert.save(tmp_path, formats=["pdf"])
    assert not list(tmp_path.iterdir())


def _fake_entry_points(*entries):
    def entry_points(group):
        assert group == _renderers.ENTRY_POINT_GROUP
        return [metadata.EntryPoint(name, value, group) for name, value in entries]

    return entry_points


def test_missing_renderer_names_the_report_extra(cert, tmp_path, monkeypatch):
    monkeypatch.setattr(_renderers.metadata, "entry_points", _fake_entry_points())
    with pytest.raises(RendererUnavailableError) as err:
        cert.to_html()
    assert isinstance(err.value, ImportError)
    assert "pip install 'pac-certify[report]'" in str(err.value)
    assert "no renderer is registered" in str(err.value)
    with pytest.raises(RendererUnavailableError):
        cert.save(tmp_path / "out")
    assert not (tmp_path / "out").exists()  # nothing half-written
    assert set(cert.save(tmp_path / "json", formats=["json"])) == {"json"}


def test_a_broken_renderer_plugin_is_isolated_and_quoted(cert, monkeypatch):
    monkeypatch.setattr(
        _renderers.metadata,
        "entry_points",
        _fake_entry_points(("aaa-broken", "no_such_module_h12"), ("reports", "reports.rendering")),
    )
    assert cert.to_markdown().startswith("# Generalization certificate")
    monkeypatch.setattr(
        _renderers.metadata, "entry_points", _fake_entry_points(("broken", "no_such_module_h12"))
    )
    with pytest.raises(
        RendererUnavailableError, match="broken \\(no_such_module_h12\\): No module"
    ):
        cert.to_markdown()


def test_the_installed_package_registers_the_reports_renderer():
    names = {e.value for e in metadata.entry_points(group=_renderers.ENTRY_POINT_GROUP)}
    assert "reports.rendering" in names


# --------------------------------------------------------------------------- data warnings


def _warnings(costs, **kwargs):
    return certify(costs, delta=0.01, created=CREATED, bound_vs_n=False, **kwargs).diagnostics[
        "warnings"
    ]


def test_transposed_and_tiny_n_are_warned():
    """The issue's cases: 400 × 12 and N = 8 were certified with "No warnings"."""
    rng = np.random.default_rng(1)
    transposed = (rng.uniform(size=(400, 12)) < 0.2).astype(float)
    found = _warnings(transposed)
    assert any("is the matrix transposed" in w for w in found)
    assert any("only N = 12 real environments" in w for w in found)
    tiny = _warnings((rng.uniform(size=(5, 8)) < 0.2).astype(float))
    floor = [w for w in tiny if "only N = 8" in w]
    assert floor
    # the stated floor is a true lower figure: a perfect matrix cannot beat it
    perfect = certify(np.zeros((5, 8)), delta=0.01, created=CREATED, bound_vs_n=False)
    stated = float(floor[0].split("below B = ")[1].split(" ")[0])
    assert stated <= perfect.bound


def test_rewards_given_as_costs_are_warned():
    rng = np.random.default_rng(2)
    successes = (rng.uniform(size=(6, 200)) < 0.9).astype(float)
    assert any("rewards or successes" in w for w in _warnings(successes))
    assert not any("rewards" in w for w in _warnings(1 - successes))


def test_duplicate_environments_are_warned():
    rng = np.random.default_rng(3)
    graded = rng.integers(0, 13, size=(10, 150)) / 12  # drone-like graded costs
    assert not any("same costs as another" in w for w in _warnings(graded))
    doubled = np.concatenate([graded, graded[:, :20]], axis=1)
    found = [w for w in _warnings(doubled) if "same costs as another" in w]
    assert found
    assert found[0].startswith("20 environment(s)")
    names = [f"e{j % 100}" for j in range(150)]  # 50 names used twice
    assert any("50 environment name(s) repeat" in w for w in _warnings(graded, env_names=names))
    # i.i.d. 0/1 environments repeat patterns by chance: no warning for those
    binary = (rng.uniform(size=(3, 300)) < 0.3).astype(float)
    assert not any("same costs" in w for w in _warnings(binary))


def test_an_ordinary_matrix_has_no_data_warning():
    rng = np.random.default_rng(4)
    costs = (rng.uniform(size=(20, 500)) < rng.uniform(0.05, 0.4, size=(20, 1))).astype(float)
    assert _warnings(costs) == []


def test_repr_of_single_and_sampled_certificates():
    one = certify(np.zeros((1, 50)), delta=0.05, policy_names=["only"], created=CREATED)
    assert repr(one).splitlines()[1] == "  single policy 'only': deploy it every time"
    rng = np.random.default_rng(5)
    sampled = pac_certify.certify_sampled(
        (rng.uniform(size=(20, 100)) < 0.1) * 1.0, kl=2.0, delta=0.009, delta_prime=0.001,
        created=CREATED,
    )  # fmt: skip
    lines = repr(sampled).splitlines()
    assert len(lines) == 3
    assert "20 sampled policies" in lines[1]
    assert "draw fresh parameters from P" in lines[2]
    with pytest.raises(pac_certify.InvalidInputError, match="continuous posterior"):
        sampled.sample(0)
