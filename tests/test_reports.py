"""reports: schema validity, byte-identical rendering, self-contained and escaped documents,
numbers in the documents equal to the JSON, Markdown tables, figures, the CLI."""

from __future__ import annotations

import base64
import json
import re
import subprocess
import sys
import textwrap
from decimal import Decimal
from html.parser import HTMLParser
from pathlib import Path

import jinja2
import jsonschema
import numpy as np
import pytest
import report_certificates as rc
from conftest import _env
from hypothesis import given
from hypothesis import strategies as st

import reports
from pac_certify import Certificate, InvalidInputError
from pac_certify.certificate import guarantee_sentence
from pac_certify.costs import as_cost_matrix, save_costs
from reports import schema
from reports.formatting import format_number
from reports.rendering import environment, md_escape, render_string, template_context

# --------------------------------------------------------------------------- helpers


class Page(HTMLParser):
    """Everything the tests need from an HTML page, parsed (not grepped)."""

    def __init__(self, html: str):
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str]]] = []
        self.numbers: list[tuple[dict[str, str], str]] = []
        self.text: list[str] = []
        self.ids: list[str] = []
        self._skip = 0
        self._num: dict[str, str] | None = None
        self._num_text: list[str] = []
        self.feed(html)

    def handle_starttag(self, tag, attrs):
        attrs = {k: v or "" for k, v in attrs}
        self.tags.append((tag, attrs))
        if "id" in attrs:
            self.ids.append(attrs["id"])
        if tag in ("style", "title", "svg"):
            self._skip += 1
        if "data-value" in attrs:
            self._num, self._num_text = attrs, []

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)
        if tag in ("style", "title", "svg"):
            self._skip -= 1

    def handle_endtag(self, tag):
        if tag in ("style", "title", "svg"):
            self._skip -= 1
        if tag == "span" and self._num is not None:
            self.numbers.append((self._num, "".join(self._num_text)))
            self._num = None

    def handle_data(self, data):
        if self._num is not None:
            self._num_text.append(data)
        if not self._skip and data.strip():
            self.text.append(" ".join(data.split()))


def resolve(data, field: str):
    """The value at a JSON path like ``bounds.pac-bayes-kl.bound`` or ``per_policy.lower[3]``."""
    value = data
    for part in re.findall(r"[^.\[\]]+|\[\d+\]", field):
        value = value[int(part[1:-1])] if part.startswith("[") else value[part]
    return value


def upper_bound_field(field: str) -> bool:
    leaf = field.rsplit(".", 1)[-1].split("[")[0]
    return leaf in ("bound", "upper", "emp_cost_bound", "baseline_bound")


def lower_bound_field(field: str) -> bool:
    return field.rsplit(".", 1)[-1].split("[")[0] == "lower"


@pytest.fixture(scope="module")
def cert():
    return rc.cached("multi")


@pytest.fixture(scope="module")
def html(cert):
    return render_string(cert, "html")


@pytest.fixture(scope="module")
def markdown(cert):
    return render_string(cert, "md")


# --------------------------------------------------------------------------- schema


@pytest.mark.parametrize("kind", rc.KINDS)
def test_real_certificates_of_every_kind_match_the_schema(kind):
    data = json.loads(rc.cached(kind).to_json())
    jsonschema.Draft202012Validator(schema.load_schema()).validate(data)
    schema.validate(data)  # the package's own helper agrees


def test_the_schema_has_teeth(cert):
    good = cert.to_dict()
    for mutate in (
        lambda d: d.update(bound="0.2"),
        lambda d: d.update(schema_version="2.0"),
        lambda d: d.update(unexpected_field=1),
        lambda d: d.pop("guarantee"),
        lambda d: d["q"].__setitem__(0, 1.5),
        lambda d: d["inputs"]["costs"].update(sha256="xyz"),
        lambda d: d.update(delta=0.0),
    ):
        bad = json.loads(json.dumps(good))
        mutate(bad)
        with pytest.raises(InvalidInputError, match="schema"):
            schema.validate(bad)


def test_upgrade_path_reads_older_versions(cert):
    current = cert.to_dict()
    assert schema.upgrade(current) == current
    assert schema.upgrade(current) is not current
    # an older layout, and the one step that brings it to 1.0
    old = {k: v for k, v in current.items() if k != "n_envs"} | {"n": current["n_envs"]}
    old["schema_version"] = "0.9"

    def rename(d):
        d = dict(d)
        d["n_envs"] = d.pop("n")
        return d

    upgraded = schema.upgrade(old, steps={"0.9": ("1.0", rename)})
    assert upgraded == current
    assert Certificate.from_dict(upgraded) == cert
    for version in ("0.9", "2.0", None):
        with pytest.raises(InvalidInputError, match="schema_version"):
            schema.upgrade(current | {"schema_version": version})


# --------------------------------------------------------------------------- reproducible


@pytest.mark.parametrize("kind", ["multi", "comparisons", "sampled", "single"])
def test_rendering_twice_gives_byte_identical_files(kind, tmp_path):
    certificate = rc.cached(kind)
    first = reports.render(certificate, tmp_path / "a")
    second = reports.render(certificate, tmp_path / "b")
    assert set(first) == set(second)
    assert {"json", "html", "md"} <= set(first)
    for key in first:
        assert first[key].read_bytes() == second[key].read_bytes(), key
    assert first["json"].read_text() == certificate.to_json() + "\n"
    # the only timestamp in the documents is the certificate's own `created`
    stamps = set(re.findall(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d", first["html"].read_text()))
    assert stamps <= {"2026-01-01T00:00:00", "2025-12-31T23:00:00"}


# --------------------------------------------------------------------------- HTML


@pytest.mark.parametrize("kind", ["multi", "comparisons", "sampled", "large-m"])
def test_html_is_self_contained(kind, tmp_path):
    figure = tmp_path / "rollout.svg"
    figure.write_text(_matplotlib_svg())
    rollout = [{"title": "Rollout", "caption": "a drone", "path": "rollout.svg"}]
    certificate = rc.make(kind, figures=rollout) if kind == "comparisons" else rc.cached(kind)
    page_text = render_string(certificate, "html", base_dir=tmp_path)
    assert "http://" not in page_text
    assert "https://" not in page_text
    assert "<script" not in page_text.lower()
    page = Page(page_text)
    for tag, attrs in page.tags:
        assert tag not in ("script", "link", "iframe", "object", "embed", "base"), tag
        for name, value in attrs.items():
            assert not name.startswith("on"), (tag, name)
            if name in ("src", "href", "xlink:href", "action", "poster"):
                assert value.startswith(("#", "data:image/")), (tag, name, value[:60])
            assert "//" not in value or value.startswith("data:"), (tag, name, value[:60])
    for target in re.findall(r"url\(([^)]*)\)", page_text):
        assert target.startswith("#"), target
    assert "@import" not in page_text
    assert "@media print" in page_text
    assert len(page.ids) == len(set(page.ids)), "duplicate ids across inline SVGs"


def test_html_escapes_names_and_free_text(html, markdown):
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert "<script>alert(1)" not in html
    page = Page(html)
    assert "<script>alert(1)</script>" in " ".join(page.text)  # shown, as text
    assert not any(tag == "script" for tag, _ in page.tags)
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in markdown
    assert "<script" not in markdown
    assert r"b\|c" in markdown
    assert r"\$x\$" in markdown
    assert r"e\_f\*" in markdown
    assert r"\[www\.evil.example\](\#top)" in markdown  # no link, no autolink


def test_guarantee_sentence_and_bound_come_first(cert, html, markdown):
    page = Page(html)
    assert page.text[0] == "Generalization certificate"
    assert page.text[1] == "B ="
    assert page.text[2] == format_number(cert.bound, 4, "up")
    body = " ".join(page.text)
    sentence = " ".join(cert.guarantee.split())
    assert sentence in body
    assert body.index(sentence) < body.index("The numbers") < body.index("Assumptions")
    section_ids = [a["id"] for t, a in page.tags if t == "section"]
    assert section_ids[0] == "guarantee"
    lines = [line for line in markdown.splitlines() if line.strip()]
    assert lines[0] == "# Generalization certificate"
    assert lines[1].startswith(f"> **B = {format_number(cert.bound, 4, 'up')}**")
    assert markdown.index(md_escape(cert.guarantee)) < markdown.index("## The numbers")


def test_numbers_in_the_html_equal_the_json(cert, html):
    data = json.loads(cert.to_json())
    page = Page(html)
    fields = set()
    for attrs, text in page.numbers:
        shown = float(text.rstrip("%")) / (100 if text.endswith("%") else 1)
        if "data-field" in attrs:
            field = attrs["data-field"]
            value = resolve(data, field)
            fields.add(field)
        else:
            value = {"1 - bound": 1 - data["bound"], "1 - delta": 1 - data["delta"]}[
                attrs["data-derived"]
            ]
        assert float(attrs["data-value"]) == value, (attrs, value)
        # the text is the value rounded to at most 4 significant digits, in the safe direction
        assert abs(shown - value) <= 1e-3 * max(abs(value), 1e-300) + 1e-12, (attrs, text)
        if "data-field" in attrs and upper_bound_field(attrs["data-field"]):
            assert shown >= value, (attrs, text)
        if "data-field" in attrs and lower_bound_field(attrs["data-field"]):
            assert shown <= value, (attrs, text)
        if attrs.get("data-derived") == "1 - bound":
            assert shown <= value
    expected = {
        "bound", "emp_cost", "kl", "n_envs", "m", "delta", "bounds.kl.bound",
        "bounds.quadratic.bound", "bounds.mcallester.bound", "validation.lower",
        "validation.upper", "validation.emp_cost", "validation.n_test",
        "diagnostics.effective_policies",
    }  # fmt: skip
    found = {f.replace("pac-bayes-", "") for f in fields}
    assert expected <= found, expected - found


def _table(markdown: str, header: str) -> list[list[str]]:
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]])
    return rows


def test_numbers_in_the_markdown_equal_the_json(cert, markdown):
    rows = {r[0]: r[2] for r in _table(markdown, "| Quantity |")}
    bound = float(rows["Certified bound"])
    assert cert.bound <= bound <= cert.bound + 1e-4
    assert float(rows["Empirical cost"]) == pytest.approx(cert.emp_cost, rel=1e-3)
    assert float(rows["KL divergence"]) == pytest.approx(cert.kl, rel=1e-3)
    assert int(rows["Real environments"]) == cert.n_envs == 200
    assert int(rows["Policies"]) == cert.m == 6
    assert float(rows["Confidence parameter"]) == cert.delta
    success = Decimal(rows["Guaranteed success rate"].rstrip("%")) / 100
    assert 1 - Decimal(repr(cert.bound)) - Decimal("0.0001") <= success
    assert success <= 1 - Decimal(repr(cert.bound))
    validation = _table(markdown, "| Empirical cost | Interval")[0]
    lower, upper = (float(x) for x in validation[1].strip("[]").split(","))
    assert lower <= cert.validation["lower"]
    assert upper >= cert.validation["upper"]


@pytest.mark.parametrize("kind", ["multi", "comparisons", "sampled", "single", "family"])
def test_markdown_tables_are_well_formed(kind):
    text = render_string(rc.cached(kind), "md")
    lines = text.splitlines()
    tables, current = [], []
    for line in [*lines, ""]:
        if line.startswith("|"):
            current.append(line)
        elif current:
            tables.append(current)
            current = []
    assert len(tables) >= 3
    for table in tables:
        widths = [len(re.findall(r"(?<!\\)\|", row)) for row in table]
        assert len(set(widths)) == 1, table
        assert re.fullmatch(r"\|(\s*:?-{3,}:?\s*\|)+", table[1]), table[1]
        assert len(table) >= 3, table
        for row in table:
            assert row.endswith("|")
            assert "\n" not in row


def test_strict_undefined_a_missing_field_raises(cert, tmp_path):
    for fmt in ("html", "md"):
        context = template_context(cert, fmt)
        env = environment(fmt)
        assert env.undefined is jinja2.StrictUndefined
        assert env.autoescape is (fmt == "html")
        template = env.get_template(f"certificate.{fmt}.j2")
        assert template.render(context)  # the full context renders
        for key in ("validation", "headline", "reproducibility"):
            broken = dict(context)
            del broken[key]
            with pytest.raises(jinja2.UndefinedError):
                template.render(broken)
    data = cert.to_dict()
    del data["per_policy"]["method"]  # a nested field the document shows
    with pytest.raises(KeyError):
        render_string(data, "html")
    del data["guarantee"]
    with pytest.raises(InvalidInputError, match="guarantee"):
        reports.render(data, tmp_path)


# --------------------------------------------------------------------------- plots and figures


def test_plots_match_the_certificate(tmp_path):
    multi = rc.cached("multi")
    page = Page(render_string(multi, "html"))
    plots = [a for t, a in page.tags if t == "svg" and a.get("class") == "plot"]
    assert [p["aria-label"] for p in plots] == [
        "Posterior weights",
        "Per-policy empirical cost",
        "Bound vs number of real environments",
    ]
    large = Page(render_string(rc.cached("large-m"), "html"))
    labels = [a["aria-label"] for t, a in large.tags if t == "svg" and a.get("class") == "plot"]
    assert rc.cached("large-m").per_policy is None  # too many policies to list
    assert labels == ["Posterior weights", "Bound vs number of real environments"]
    sampled = Page(render_string(rc.cached("sampled"), "html"))
    assert not [a for t, a in sampled.tags if t == "svg"]
    written = reports.render(multi, tmp_path, formats=("md",))
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", written["md"].read_text())
    assert links == [p.name for k, p in written.items() if k.startswith("svg:")]
    for link in links:
        svg_text = (tmp_path / link).read_text()
        assert svg_text.lstrip().startswith("<?xml")
        assert "<svg" in svg_text


def test_sweep_figure_and_table():
    certificate = rc.cached("comparisons")
    text = render_string(certificate, "html")
    page = Page(text)
    labels = [a["aria-label"] for t, a in page.tags if t == "svg" and a.get("class") == "plot"]
    assert labels[-1] == "Bound vs generator parameter"
    rows = certificate.comparisons["sweep"]["rows"]
    shown = {a["data-field"]: float(a["data-value"]) for a, _ in page.numbers if "data-field" in a}
    for i, row in enumerate(rows):
        for key in ("bound", "baseline_bound", "held_out_cost", "baseline_held_out_cost"):
            assert shown[f"comparisons.sweep.rows[{i}].{key}"] == row[key]
    assert (
        shown["comparisons.data_splitting.bound"]
        == certificate.comparisons["data_splitting"]["bound"]
    )
    table = _table(render_string(certificate, "md"), "| n\\_obstacles |")
    assert len(table) == len(rows)
    assert [int(r[0]) for r in table] == sorted(r["value"] for r in rows)
    assert "data splitting" in text


def test_a_sweep_with_one_generator_setting_is_drawn_against_n():
    comparisons = rc.comparisons()
    rows = [r for r in comparisons["sweep"]["rows"] if r["value"] == 10]
    single = {"sweep": {"parameter": "n_obstacles", "rows": rows}}
    from pac_certify import certify

    certificate = certify(rc.costs(), comparisons=single, created=rc.CREATED)
    text = render_string(certificate, "html")
    page = Page(text)
    labels = [a["aria-label"] for t, a in page.tags if t == "svg" and a.get("class") == "plot"]
    assert labels[-1] == "Bound vs generator parameter"
    assert text == render_string(certificate, "html")
    assert len(_table(render_string(certificate, "md"), "| n\\_obstacles |")) == len(rows) == 2


def _matplotlib_svg() -> str:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 1))
    fig.add_subplot().plot([0, 1], [1, 0])
    import io

    buffer = io.StringIO()
    fig.savefig(buffer, format="svg", metadata={"Date": None})
    return buffer.getvalue()


def test_pipeline_figures_are_inlined_only_when_safe(tmp_path):
    good = _matplotlib_svg()
    (tmp_path / "figs").mkdir()
    (tmp_path / "figs" / "rollout.svg").write_text(good)
    (tmp_path / "script.svg").write_text(
        '<svg xmlns="http://www.w3.org/2000/svg"><script>alert(1)</script></svg>'
    )
    (tmp_path / "remote.svg").write_text(
        '<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink">'
        '<image xlink:href="https://example.com/a.png"/></svg>'
    )
    (tmp_path / "handler.svg").write_text(
        '<svg xmlns="http://www.w3.org/2000/svg"><rect onload="x()"/></svg>'
    )
    (tmp_path / "entity.svg").write_text(
        '<?xml version="1.0"?><!DOCTYPE svg [<!ENTITY a "b">]><svg '
        'xmlns="http://www.w3.org/2000/svg">&a;</svg>'
    )
    (tmp_path.parent / "outside.svg").write_text(good)
    figures = [
        {"title": "Rollout", "caption": "drone <b>run</b>", "path": "figs/rollout.svg"},
        {"title": "Scripted", "caption": "", "path": "script.svg"},
        {"title": "Remote", "caption": "", "path": "remote.svg"},
        {"title": "Handler", "caption": "", "path": "handler.svg"},
        {"title": "Entity", "caption": "", "path": "entity.svg"},
        {"title": "Outside", "caption": "", "path": "../outside.svg"},
        {"title": "Missing", "caption": "", "path": "missing.svg"},
    ]
    certificate = rc.make("comparisons", figures=figures)
    schema.validate(json.loads(certificate.to_json()))
    text = render_string(certificate, "html", base_dir=tmp_path)
    page = Page(text)
    images = [a for t, a in page.tags if t == "img"]
    assert len(images) == 1
    assert images[0]["alt"] == "Rollout"
    embedded = base64.b64decode(images[0]["src"].removeprefix("data:image/svg+xml;base64,"))
    assert b"<svg" in embedded
    assert b"DOCTYPE" not in embedded
    assert b"<metadata" not in embedded
    assert "drone &lt;b&gt;run&lt;/b&gt;" in text
    body = " ".join(page.text)
    for title, reason in (
        ("Scripted", "<script>"),
        ("Remote", "refers outside"),
        ("Handler", "event handler"),
        ("Entity", "DOCTYPE or entity"),
        ("Outside", "relative .svg path"),
        ("Missing", "does not exist"),
    ):
        assert re.search(f"Figure “{title}” .* is not shown: [^.]*{re.escape(reason)}", body), title
    md = render_string(certificate, "md", base_dir=tmp_path)
    assert "![Rollout](figs/rollout.svg)" in md
    assert "](script.svg)" not in md
    assert "*Figure “Scripted” (script.svg) is not shown" in md


# --------------------------------------------------------------------------- formatting


@given(st.floats(min_value=1e-12, max_value=1.0), st.sampled_from(["up", "down", "nearest"]))
def test_numbers_are_rounded_in_the_stated_direction(x, rounding):
    text = format_number(x, 4, rounding)
    shown, exact = Decimal(text), Decimal(repr(x))
    if rounding == "up":
        assert shown >= exact
    elif rounding == "down":
        assert shown <= exact
    assert abs(shown - exact) <= exact * Decimal("1e-3")


def test_guarantee_sentence_never_overstates():
    sentence = guarantee_sentence(
        bound=0.20921, delta=0.01, n_envs=980, binary=True, single_policy=False, sampled=False
    )
    assert "B = 0.2093" in sentence  # rounded up, not to the nearer 0.2092
    assert "at least 79.07%" in sentence  # 1 − B = 0.79079 rounded down
    assert "at least 0.99 " in sentence


# --------------------------------------------------------------------------- CLI


def test_cli_certify_writes_the_three_documents(run_cli, tmp_path):
    path = save_costs(tmp_path / "costs.npz", as_cost_matrix(rc.costs(), policy_names=rc.NAMES))
    out = tmp_path / "cert"
    proc = run_cli("certify", str(path), "--out", str(out), "--created", rc.CREATED)
    assert proc.returncode == 0, proc.stderr
    for name in ("certificate.json", "certificate.html", "certificate.md"):
        assert (out / name).is_file(), name
    data = json.loads((out / "certificate.json").read_text())
    assert render_string(data, "html", base_dir=out) == (out / "certificate.html").read_text()
    proc = run_cli("report", str(out / "certificate.json"), "--format", "md")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == (out / "certificate.md").read_text()
    proc = run_cli("report", str(out / "certificate.json"), "--format", "md", "--out",
                   str(tmp_path / "again" / "c.md"))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "again" / "certificate-posterior-weights.svg").is_file()
    (tmp_path / "bad.json").write_text("{")
    proc = run_cli("report", str(tmp_path / "bad.json"))
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1


_BLOCKER = textwrap.dedent(
    """
    import sys, importlib.abc
    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split('.')[0] in ('jinja2', 'matplotlib', 'markupsafe'):
                raise ImportError('blocked optional module ' + name, name=name.split('.')[0])
    sys.meta_path.insert(0, Block())
    """
)


def _blocked(code: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", _BLOCKER + code],
        capture_output=True,
        text=True,
        env=_env(),
        cwd=cwd,
        timeout=300,
    )


def test_without_the_report_extra_certify_writes_json_and_says_what_to_install(tmp_path):
    np.save(tmp_path / "costs.npy", rc.costs())
    proc = _blocked(
        "from pac_certify.cli import main\n"
        "rc = main(['certify', 'costs.npy', '--out', 'out'])\n"
        "rc2 = main(['verify', 'out/certificate.json', '--quiet'])\n"
        "print('codes', rc, rc2)\n",
        tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert "codes 0 3" in proc.stdout  # verified except asserted claims (.npy names, prior)
    assert (tmp_path / "out" / "certificate.json").is_file()
    assert not (tmp_path / "out" / "certificate.html").exists()
    notes = [line for line in proc.stderr.splitlines() if "pac-certify[report]" in line]
    assert len(notes) == 1
    assert "pip install 'pac-certify[report]'" in notes[0]


def test_verify_module_imports_no_rendering_dependency():
    proc = subprocess.run(
        [sys.executable, "-c", "import sys, reports.verify, reports.schema\n"
         "print(sorted({m.split('.')[0] for m in sys.modules} & {'jinja2', 'matplotlib', "
         "'markupsafe'}))"],
        capture_output=True, text=True, env=_env(), timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_only_an_occam_bound_paid_for_in_delta_is_shown_beside_the_bound():
    plain = rc.cached("multi")
    assert plain.occam is None
    for fmt in ("html", "md"):
        assert "Occam" not in render_string(plain, fmt)
        assert "Occam" in render_string(rc.cached("family"), fmt)  # δ split: a competitor
    forged = plain.to_dict()
    forged["occam"] = rc.cached("family").to_dict()["occam"]  # unpaid: never shown
    assert "Occam" not in render_string(forged, "md")
