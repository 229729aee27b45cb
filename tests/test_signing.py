"""Signed certificates and pre-registered priors (Ed25519): keygen, sign, commit-prior, and
verify --public-key / --commitment, including what each rejects."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest
import report_certificates as rc
from conftest import _env

from pac_certify import signing
from pac_certify.cli import main
from pac_certify.costs import as_cost_matrix, save_costs
from reports.verify import verify_certificate

NAMES = [f"policy_{i}" for i in range(6)]
PRIOR = [0.3, 0.1, 0.1, 0.1, 0.1, 0.3]


@pytest.fixture(scope="module")
def keys(tmp_path_factory):
    root = tmp_path_factory.mktemp("keys")
    assert main(["keygen", str(root / "author")]) == 0
    assert main(["keygen", str(root / "other")]) == 0
    return root


@pytest.fixture(scope="module")
def made(keys, tmp_path_factory):
    """A certified folder, its prior committed to beforehand, the certificate signed."""
    tmp_path = tmp_path_factory.mktemp("signed")
    save_costs(tmp_path / "costs.npz", as_cost_matrix(rc.costs(), policy_names=NAMES))
    (tmp_path / "prior.json").write_text(json.dumps(dict(zip(NAMES, PRIOR, strict=True))))
    key = str(keys / "author")
    commit = ["commit-prior", str(tmp_path / "prior.json"), "--key", key, "--created", rc.CREATED]
    assert main([*commit, "--out", str(tmp_path / "commitment.json")]) == 0
    assert main(["certify", str(tmp_path / "costs.npz"), "--prior", str(tmp_path / "prior.json"),
                 "--out", str(tmp_path / "cert"), "--created", rc.CREATED]) == 0  # fmt: skip
    assert main(["sign", str(tmp_path / "cert" / "certificate.json"), "--key", key]) == 0
    return tmp_path


@pytest.fixture
def signed(made, tmp_path):
    """A private copy of the signed folder, free to tamper with."""
    return Path(shutil.copytree(made, tmp_path / "signed"))


def _verify(folder, keys, *, key="author", commitment=True, **kwargs):
    return verify_certificate(
        folder / "cert" / "certificate.json",
        public_key=keys / f"{key}.pub",
        commitment=folder / "commitment.json" if commitment else None,
        **kwargs,
    )


def test_keygen_writes_a_private_key_only_its_owner_reads_and_never_overwrites(keys, capsys):
    mode = stat.S_IMODE(os.stat(keys / "author").st_mode)
    assert mode == 0o600
    assert (keys / "author.pub").read_text().startswith("-----BEGIN PUBLIC KEY-----")
    assert main(["keygen", str(keys / "author")]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err


def test_a_signed_certificate_with_a_committed_prior_verifies_with_nothing_asserted(signed, keys):
    report = _verify(signed, keys)
    assert report.exit_status == 0, [c.line() for c in report.checks if not c.ok or c.asserted]
    names = {c.name for c in report.checks}
    assert {"signature", "prior commitment"} <= names
    assert not report.asserted_claims


def test_the_signature_covers_the_canonical_json_not_the_layout(signed, keys):
    cert = signed / "cert" / "certificate.json"
    data = json.loads(cert.read_text())
    cert.write_text(json.dumps(data, indent=7, sort_keys=True))  # same content, new bytes
    assert _verify(signed, keys).exit_status == 0


@pytest.mark.parametrize(
    "change",
    [
        lambda d: d.update(created="2020-01-01T00:00:00+00:00"),
        lambda d: d.update(bound=d["bound"] + 1e-3),
        lambda d: d["inputs"]["costs"].update(path="../elsewhere.npz"),
        lambda d: d["environment"].update(python="2.7"),  # not compared, but signed
    ],
)
def test_any_change_after_signing_is_caught(signed, keys, change):
    cert = signed / "cert" / "certificate.json"
    data = json.loads(cert.read_text())
    change(data)
    cert.write_text(json.dumps(data))
    report = _verify(signed, keys)
    failed = {c.name: c.detail for c in report.failures}
    assert "changed after signing" in failed["signature"]


def test_a_signature_by_another_key_or_an_edited_signature_is_rejected(signed, keys):
    report = _verify(signed, keys, key="other", commitment=False)
    assert "not by the given public key" in {c.name: c.detail for c in report.failures}["signature"]
    sig = signed / "cert" / "certificate.json.sig"
    data = json.loads(sig.read_text())
    data["statement"]["bound"] = 0.01  # the statement no longer matches its signature
    sig.write_text(json.dumps(data))
    detail = {c.name: c.detail for c in _verify(signed, keys).failures}["signature"]
    assert "changed after signing" in detail
    sig.unlink()
    detail = {c.name: c.detail for c in _verify(signed, keys).failures}["signature"]
    assert "no signature file" in detail


def test_without_the_signers_key_the_signature_is_only_asserted(signed):
    report = verify_certificate(signed / "cert" / "certificate.json")
    claims = {c.name: c.detail for c in report.asserted_claims}
    assert "whose key that is, nothing shows" in claims["signature"]
    assert "prior fixed before the data" in claims  # no commitment checked
    assert report.exit_status == 3


def test_a_prior_other_than_the_committed_one_is_rejected(signed, keys):
    """A prior changed after the commitment, everything downstream re-certified consistently."""
    prior = [0.25, 0.15, 0.1, 0.1, 0.1, 0.3]
    (signed / "prior.json").write_text(json.dumps(dict(zip(NAMES, prior, strict=True))))
    assert main(["certify", str(signed / "costs.npz"), "--prior", str(signed / "prior.json"),
                 "--out", str(signed / "cert"), "--created", rc.CREATED]) == 0  # fmt: skip
    assert main(["sign", str(signed / "cert" / "certificate.json"), "--key",
                 str(keys / "author")]) == 0  # fmt: skip
    report = _verify(signed, keys)
    assert [c.name for c in report.failures] == ["prior commitment"]
    assert "q0 of 'policy_0' is 0.25, committed 0.3" in report.failures[0].detail


def test_a_commitment_edited_or_signed_by_another_key_is_rejected(signed, keys):
    path = signed / "commitment.json"
    data = json.loads(path.read_text())
    data["statement"]["prior"][0] = 0.31
    path.write_text(json.dumps(data))
    detail = {c.name: c.detail for c in _verify(signed, keys).failures}["prior commitment"]
    assert "changed after signing" in detail
    assert main(["commit-prior", str(signed / "prior.json"), "--key", str(keys / "other"),
                 "--out", str(path)]) == 0  # fmt: skip
    detail = {c.name: c.detail for c in _verify(signed, keys).failures}["prior commitment"]
    assert "not by the given public key" in detail


def test_commit_prior_names_policies_from_a_file_or_the_prior(keys, tmp_path):
    (tmp_path / "names.txt").write_text("\n".join(NAMES) + "\n")
    out = tmp_path / "c.json"
    assert main(["commit-prior", "--uniform", "--policies", str(tmp_path / "names.txt"),
                 "--key", str(keys / "author"), "--out", str(out)]) == 0  # fmt: skip
    statement = signing.load_signed(out).statement
    assert statement["policies"] == NAMES
    assert statement["prior"] == [1 / 6] * 6
    assert (
        statement["policies_sha256"] == hashlib.sha256(signing.canonical_bytes(NAMES)).hexdigest()
    )
    assert signing.verify_signed(signing.load_signed(out)) is None
    (tmp_path / "p.npy").write_bytes(b"")
    assert main(["commit-prior", str(tmp_path / "names.txt"), "--key",
                 str(keys / "author"), "--out", str(out)]) == 2  # fmt: skip


def test_canonical_json_is_the_documented_serialisation():
    obj = {"b": 1, "a": [1.5, "é", None, 1e-05], "c": {"z": True, "y": 0.1}}
    assert signing.canonical_bytes(obj) == (
        b'{"a":[1.5,"\\u00e9",null,1e-05],"b":1,"c":{"y":0.1,"z":true}}'
    )


def test_the_report_says_whether_a_certificate_is_signed_and_its_prior_committed(signed):
    md = (signed / "cert" / "certificate.md").read_text()  # re-rendered by sign
    assert "| signature | certificate.json.sig: Ed25519, key " in md
    (signed / "cert" / "certificate.json.sig").unlink()
    from reports.rendering import render_string

    data = json.loads((signed / "cert" / "certificate.json").read_text())
    md = render_string(data, "md", base_dir=signed / "cert")
    assert "| signature | none: nothing attests who made this certificate" in md


def test_without_the_sign_extra_the_commands_say_what_to_install(tmp_path):
    blocker = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] == 'cryptography':\n"
        "            raise ImportError('blocked ' + name, name='cryptography')\n"
        "sys.meta_path.insert(0, Block())\n"
        "from pac_certify.cli import main\n"
        "sys.exit(main(['keygen', 'k']))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", blocker], capture_output=True, text=True, env=_env(),
        cwd=tmp_path, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "pac-certify: error: signing needs the 'sign' extra (the cryptography package): "
        "pip install 'pac-certify[sign]'"
    ]


def test_a_commitment_recorded_at_certify_time_is_checked_and_named_in_the_report(signed):
    cert = signed / "cert2"
    assert main(["certify", str(signed / "costs.npz"), "--prior", str(signed / "prior.json"),
                 "--commitment", str(signed / "commitment.json"), "--out", str(cert),
                 "--created", rc.CREATED]) == 0  # fmt: skip
    report = verify_certificate(cert / "certificate.json")
    checks = {c.name: c for c in report.checks}
    assert checks["prior commitment"].ok
    assert not checks["prior commitment"].asserted
    # the folder's own copy proves the prior matches, not that the auditor held it first
    assert "pass --commitment YOUR_COPY" in checks["prior fixed before the data"].detail
    assert checks["prior fixed before the data"].asserted
    md = (cert / "certificate.md").read_text()
    assert "| prior commitment | recorded: ../commitment.json (SHA-256 " in md
