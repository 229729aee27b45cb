"""verify on pipeline run folders: the certificate re-derived by replaying the pipeline on the
folder, ``--deep`` re-running its work, and the run-folder half of the tamper suite — every file
of a run folder rewritten as a hostile auditee would (hashes, manifest lines and every derived
file regenerated, often by resuming the pipeline itself on the forged folder) must be rejected.

``test_every_kind_of_run_file_is_tampered`` keeps the table complete: every kind of file the two
tiny runs (fixed prior policies and Gaussian ones) hold is attacked by at least one forgery.
"""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import simulators
from pac_certify import certify, certify_sampled, experiment_config, run_experiment
from pac_certify.config import RunConfig, load_toml
from pac_certify.costs import file_sha256, load_costs
from pac_certify.store import RunStore
from reports.audit.run_folder import DeepPlan
from reports.verify import verify_certificate

TINY = {
    "prior": {"m": 3, "l": 3},
    "es": {"iterations": 2, "pairs": 2},
    "real": {"n_envs": 20, "n_test": 10},
    "sweep": {"n_envs": [10, 20]},
    "execution": {"chunk_size": 10, "backend": "serial"},
}
GAUSSIAN = {
    "prior": {"policy": "gaussian", "draws": 1},
    "certify": {"posterior_draws": 2, "validation_draws": 2},
}


def _merge(a, b):
    out = dict(a)
    for key, value in b.items():
        out[key] = _merge(out.get(key, {}), value) if isinstance(value, dict) else value
    return out


def _run(out: Path, overrides: dict) -> Path:
    config = experiment_config(
        "toy", preset="smoke", overrides=overrides, resolve=simulators.resolve_task
    )
    run_experiment(config, out, resolve=simulators.resolve_task, progress=False)
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    return {
        "point": _run(root / "point", TINY),
        "gaussian": _run(root / "gaussian", _merge(TINY, GAUSSIAN)),
    }


def _verify(folder: Path, deep: DeepPlan | None = None):
    return verify_certificate(
        folder / "certificate.json", resolve=simulators.resolve_task, deep=deep
    )


# --------------------------------------------------------------------------- untouched runs


@pytest.mark.parametrize("kind", ["point", "gaussian"])
def test_an_untouched_run_verifies_with_every_claim_re_derived(runs, kind):
    report = _verify(runs[kind])
    assert report.exit_status == 0, [c.line() for c in report.checks if not c.ok or c.asserted]
    names = {c.name for c in report.checks}
    expected = {"run config", "run files", "run frozen prior", "run order real"}
    expected |= {"run comparisons", "run provenance", "run result.json"}
    assert expected | {"prior fixed before the data"} <= names
    assert "run file costs.npy" in names
    if kind == "gaussian":  # the mixture's draws re-derived from q and the frozen prior
        assert {"run file sampled_costs.npy", "run file sampled_components.npz"} <= names


@pytest.mark.parametrize("kind", ["point", "gaussian"])
def test_deep_re_runs_every_unit_and_rebuilds_the_prior(runs, kind):
    report = _verify(runs[kind], DeepPlan(seed=0, everything=True))
    assert report.exit_status == 0, [c.line() for c in report.failures]
    (deep,) = [c for c in report.checks if c.name == "run deep"]
    total = sum(1 for line in (runs[kind] / "manifest.jsonl").open() if '"key":"file:' not in line)
    assert f"re-ran {total} of {total} stored units" in deep.detail
    rebuilt = [c.name for c in report.checks if "rebuilt from the seeds" in c.detail]
    assert rebuilt == ["run file prior/index.json", "run file envs/real.json",
                       "run file envs/test.json"]  # fmt: skip


def test_deep_samples_are_drawn_from_the_seed():
    keys = [f"costs/p0/real/{i}/0" for i in range(40)] + [f"prior/p0/es/{i}" for i in range(9)]
    a, b = DeepPlan(seed=1, sample=3).choose(keys), DeepPlan(seed=2, sample=3).choose(keys)
    assert a == DeepPlan(seed=1, sample=3).choose(keys)
    assert a != b
    assert {k for k in a if k.startswith("prior/")} == {f"prior/p0/es/{i}" for i in range(9)}
    assert len(a) == 9 + 3
    assert DeepPlan(seed=1, sample=0, units=frozenset({"costs/p0/real/7/0"})).choose(keys) >= {
        "costs/p0/real/7/0"
    }


def test_without_the_task_the_run_folder_is_only_asserted(runs, tmp_path):
    folder = Path(shutil.copytree(runs["point"], tmp_path / "run"))
    report = verify_certificate(folder / "certificate.json")  # "toy" needs the registry
    assert not report.failures
    assert {"run folder", "comparisons", "provenance"} <= {c.name for c in report.asserted_claims}


# --------------------------------------------------------------------------- the forger


class Forger:
    """Rewrites a run folder the way its author could: through ``RunStore`` (files, units and
    manifest lines exactly as the pipeline writes them), re-hashing what records a hash, and
    resuming the pipeline so that everything downstream is regenerated from the forgery."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.run = json.loads((root / "run.json").read_text())
        self.config = RunConfig(load_toml(root / "config.toml"))

    def store(self) -> RunStore:
        return RunStore(self.root, config_hash=self.run["config_hash"])

    def unit(self, key: str, change: Callable[[dict], None]) -> None:
        with self.store() as store:
            arrays = dict(store.load_unit(key))
            change(arrays)
            store.save_unit(key, arrays)

    def json(self, rel: str, change: Callable[[dict], None]) -> str:
        with self.store() as store:
            data = store.read_json(rel)
            change(data)
            return store.write_json(rel, data)

    def npy(self, rel: str, change: Callable[[np.ndarray], np.ndarray]) -> str:
        with self.store() as store:
            return store.write_npy(rel, change(np.load(self.root / rel)))

    def rechain(self) -> None:
        """The prior index re-hashed after its files changed, and the environments after it."""
        with self.store() as store:
            index = store.read_json("prior/index.json")
            for record in index["points"]:
                for kind in ("datasets", "params"):
                    record[f"{kind}_sha256"] = store.sha256_of(record[f"{kind}_file"])
            digest = store.write_json("prior/index.json", index)
            for name in ("real", "test"):
                envs = store.read_json(f"envs/{name}.json")
                store.write_json(f"envs/{name}.json", envs | {"prior_index_sha256": digest})

    def drop(self, pattern: str) -> None:
        """Delete stored units (their files), so that resuming recomputes them."""
        for path in (self.root / "units").rglob("*.npz"):
            if re.search(pattern, path.relative_to(self.root / "units").as_posix()):
                path.unlink()

    def resume(self) -> None:
        run_experiment(self.config, self.root, resolve=simulators.resolve_task, progress=False)

    def certificate(self, change: Callable[[dict], None]) -> None:
        path = self.root / "certificate.json"
        data = json.loads(path.read_text())
        change(data)
        with self.store() as store:
            store.write_file("certificate.json", (json.dumps(data, indent=2) + "\n").encode())


def _lower(arrays):
    arrays["costs"] = np.zeros_like(arrays["costs"])


def _recertify_point(f: Forger, costs: np.ndarray | None = None, test: np.ndarray | None = None):
    """The certificate regenerated from (forged) costs.npy / costs_test.npy, as the pipeline
    would: same settings, comparisons and provenance, the new file hashes."""
    old = json.loads((f.root / "certificate.json").read_text())
    costs = np.load(f.root / "costs.npy") if costs is None else costs
    test = np.load(f.root / "costs_test.npy") if test is None else test
    with f.store() as store:
        inputs = {
            "costs": {"path": "costs.npy", "sha256": store.write_npy("costs.npy", costs)},
            "validation_costs": {
                "path": "costs_test.npy",
                "sha256": store.write_npy("costs_test.npy", test),
            },
        }
    cert = certify(
        costs, policy_names=old["policy_names"], validation_costs=test, inputs=inputs,
        comparisons=old["comparisons"], provenance=old["provenance"], created=old["created"],
    )  # fmt: skip
    f.certificate(lambda d: (d.clear(), d.update(cert.to_dict())))


def _recertify_sampled(f: Forger, **changes):
    """The sampled certificate regenerated with forged claims (kl, q, prior, per_env_draws …)."""
    old = json.loads((f.root / "certificate.json").read_text())
    sampled = load_costs(f.root / "sampled_costs.npy").costs
    inputs = {
        key: entry | {"sha256": file_sha256(f.root / entry["path"])}
        for key, entry in old["inputs"].items()
        if key != "prior"
    }
    args = {"kl": old["kl"], "q": old["q"], "prior": old["prior"], "per_env_draws": True} | changes
    cert = certify_sampled(
        sampled, delta=old["settings"]["delta"], delta_prime=old["settings"]["delta_prime"],
        validation_costs=load_costs(f.root / "sampled_costs_test.npy").costs,
        inputs=inputs, comparisons=old["comparisons"], provenance=old["provenance"],
        created=old["created"], **args,
    )  # fmt: skip
    f.certificate(lambda d: (d.clear(), d.update(cert.to_dict())))


def _manifest_drop(f: Forger, key: str) -> None:
    lines = (f.root / "manifest.jsonl").read_text().splitlines()
    kept = [line for line in lines if json.loads(line)["key"] != key]
    (f.root / "manifest.jsonl").write_text("\n".join(kept) + "\n")


def _consistent_prior(f: Forger) -> None:
    """A forged ES unit and a frozen prior rewritten to match it, the prior index and the
    environments re-hashed, the costs of the new prior policy recomputed: a whole consistent
    world in which the prior policy is not what algorithm A trained."""
    f.unit("prior/p0/es/0", lambda arrays: arrays.update(mean=arrays["mean"] + 0.5))
    _params_only(f)
    f.drop(r"^costs/p0/|^posterior/|^draws/costs/p0/")
    f.resume()


def _easier_env(name: str) -> Callable[[Forger], None]:
    """A real (or held-out) environment replaced by an easier one, its hash updated, the costs
    on it recomputed."""

    def forge(f: Forger) -> None:
        from pac_certify.store import json_sha256

        def swap(envs):
            envs["specs"][0] = envs["specs"][1]
            envs["specs_sha256"] = json_sha256(envs["specs"])

        f.json(f"envs/{name}.json", swap)
        f.drop(f"/{name}/")
        f.resume()

    return forge


def _other_datasets(f: Forger) -> None:
    from pac_certify.store import json_sha256

    def swap(datasets):
        datasets[0][0] = datasets[0][1]

    f.json("prior/p0/datasets.json", swap)
    f.json("prior/index.json", lambda i: i["points"][0].update(
        datasets_content_sha256=json_sha256(
            json.loads((f.root / "prior/p0/datasets.json").read_text())
        )
    ))  # fmt: skip
    f.rechain()
    f.resume()


def _unit_forgery(pattern: str) -> Callable[[Forger], None]:
    """The first stored unit matching ``pattern`` made better (costs 0, or another ES mean),
    then the pipeline resumed on the forged folder."""

    def forge(f: Forger) -> None:
        keys = sorted(
            json.loads(line)["key"] for line in (f.root / "manifest.jsonl").read_text().split()
        )
        key = next(k for k in keys if re.search(pattern, k))

        def better(arrays):
            if "costs" in arrays:
                _lower(arrays)
            else:
                arrays["mean"] = arrays["mean"] + 0.5

        f.unit(key, better)
        f.resume()
        return {key}

    return forge


@dataclass(frozen=True)
class RunForgery:
    """``files``: the manifest key patterns (or folder files) it attacks; ``deep``: verify with
    --deep (re-running the forged unit) — the default replay cannot see it."""

    files: tuple[str, ...]
    name: str
    forge: Callable[[Forger], None]
    kind: str = "point"
    deep: bool = False
    expect: str = ""  # a fragment of the first failure's name


RUN_FORGERIES = [
    RunForgery(
        ("file:costs.npy",),
        "costs.npy lowered, the certificate re-certified from it",
        lambda f: _recertify_point(f, costs=np.zeros_like(np.load(f.root / "costs.npy"))),
        expect="run file costs.npy",
    ),
    RunForgery(
        ("file:costs_test.npy",),
        "held-out costs lowered, validation regenerated",
        lambda f: _recertify_point(f, test=np.zeros_like(np.load(f.root / "costs_test.npy"))),
        expect="run file",
    ),
    RunForgery(
        ("prior/pN/es/N",),
        "an ES unit changed after the prior was frozen (issue 13)",
        lambda f: f.unit("prior/p0/es/1", lambda a: a.update(mean=a["mean"] + 1.0)),
        expect="run frozen prior",
    ),
    RunForgery(
        ("prior/pN/es/N", "file:prior/pN/params.npz"),
        "an ES unit and the frozen prior rewritten to match, chain re-hashed, resumed",
        _consistent_prior,
        deep=True,
    ),
    RunForgery(
        ("file:prior/pN/params.npz",),
        "the frozen prior alone rewritten, re-hashed",
        lambda f: _params_only(f),
        expect="run frozen prior",
    ),
    RunForgery(
        ("file:prior/pN/datasets.json",),
        "a synthetic dataset rewritten, re-hashed",
        _other_datasets,
        deep=True,
    ),
    RunForgery(
        ("file:prior/index.json",),
        "the prior index says another seed, re-hashed",
        lambda f: (f.json("prior/index.json", lambda i: i.update(seed=7)), f.rechain()),
        expect="run",
    ),
    RunForgery(
        ("file:envs/real.json",),
        "a real environment made easier, costs recomputed",
        _easier_env("real"),
        deep=True,
    ),
    RunForgery(
        ("file:envs/test.json",),
        "a held-out environment made easier, recomputed",
        _easier_env("test"),
        deep=True,
    ),
    RunForgery(
        ("file:envs/real.json",),
        "the real environments dated before the prior",
        lambda f: f.json("envs/real.json", lambda e: e.update(created="2000-01-01")),
        expect="run order real",
    ),
    RunForgery(
        ("file:envs/real.json",),
        "the real environments not chained to the prior",
        lambda f: f.json("envs/real.json", lambda e: e.update(prior_index_sha256="0" * 64)),
        expect="run order real",
    ),
    RunForgery(
        ("run.json",),
        "another config hash in run.json",
        lambda f: (f.root / "run.json").write_text(json.dumps(f.run | {"config_hash": "0" * 64})),
        expect="run",
    ),
    RunForgery(
        ("run.json",),
        "the run said to begin after its prior froze",
        lambda f: (f.root / "run.json").write_text(json.dumps(f.run | {"created": "2999-01-01"})),
        expect="run",
    ),
    RunForgery(
        ("config.toml",),
        "config.toml says another δ",
        lambda f: (f.root / "config.toml").write_text(
            (f.root / "config.toml").read_text().replace("delta = 0.01", "delta = 0.001")
        ),
        expect="run config",
    ),
    RunForgery(
        ("manifest.jsonl",),
        "a unit's manifest line removed",
        lambda f: _manifest_drop(f, "costs/p0/real/0/0"),
        expect="run",
    ),
    RunForgery(
        ("manifest.jsonl",),
        "a garbage manifest line",
        lambda f: (f.root / "manifest.jsonl").open("a").write("{not json}\n"),
        expect="run manifest",
    ),
    RunForgery(
        ("file:result.json",),
        "result.json states a lower bound",
        lambda f: f.json("result.json", lambda r: r.update(bound=r["bound"] / 2)),
        expect="run result.json",
    ),
    RunForgery(
        ("file:certificate.json",),
        "a fabricated, self-consistent baseline",
        lambda f: f.certificate(
            lambda d: d["comparisons"]["data_splitting"].update(
                bound=d["comparisons"]["data_splitting"]["bound"] + 0.1
            )
        ),
        expect="run comparisons",
    ),
    RunForgery(
        ("file:certificate.json",),
        "provenance: other real environments' hash",
        lambda f: f.certificate(
            lambda d: d["provenance"]["real_envs"].update(specs_sha256="0" * 64)
        ),
        expect="run provenance",
    ),
    RunForgery(
        ("file:certificate.json",),
        "created rewritten",
        lambda f: f.certificate(lambda d: d.update(created="2020-01-01T00:00:00+00:00")),
        expect="run created",
    ),
    RunForgery(
        ("file:certificate.json",),
        "prior := q, kl := 0 (the issue's sampled forgery)",
        lambda f: _recertify_sampled(f, prior=_q(f), kl=0.0),
        kind="gaussian",
        expect="run",
    ),
    RunForgery(
        ("file:certificate.json",),
        "q dropped, kl := 0",
        lambda f: _recertify_sampled(f, q=None, prior=None, kl=0.0),
        kind="gaussian",
        expect="run",
    ),
    RunForgery(
        ("file:certificate.json",),
        "per_env_draws true → false",
        lambda f: _recertify_sampled(f, per_env_draws=False),
        kind="gaussian",
        expect="run",
    ),
    RunForgery(
        ("file:sampled_costs.npy",),
        "the posterior's draws lowered, re-certified",
        lambda f: (f.npy("sampled_costs.npy", np.zeros_like), _recertify_sampled(f)),
        kind="gaussian",
        expect="run file sampled_costs.npy",
    ),
    RunForgery(
        ("file:sampled_costs_test.npy",),
        "held-out draws lowered, re-certified",
        lambda f: (f.npy("sampled_costs_test.npy", np.zeros_like), _recertify_sampled(f)),
        kind="gaussian",
        expect="run file sampled_costs_test.npy",
    ),
    RunForgery(
        ("file:sampled_components.npz",),
        "the draws' components rewritten",
        lambda f: _components(f),
        kind="gaussian",
        expect="run file sampled_components.npz",
    ),
    RunForgery(
        ("posterior/pN/NN/real/N/N",),
        "a posterior draw said to come from another component",
        lambda f: f.unit(_first(f, "posterior/p0/"), _other_component),
        kind="gaussian",
        expect="run replay",
    ),
]
# every kind of stored unit made better, the pipeline resumed: only re-running it shows it
for _pattern, _files, _kind in (
    (r"^costs/p\d+/real/", "costs/pN/real/N/N", "point"),
    (r"^costs/p\d+/test/", "costs/pN/test/N/N", "point"),
    (r"^costs/initial/real/", "costs/initial/real/N/N", "point"),
    (r"^costs/initial/test/", "costs/initial/test/N/N", "point"),
    (r"^baseline/N\d+/es/", "baseline/NN/es/N", "point"),
    (r"^baseline/N\d+/real/", "baseline/NN/real/N/N", "point"),
    (r"^baseline/N\d+/test/", "baseline/NN/test/N/N", "point"),
    (r"^draws/costs/p\d+/real/", "draws/costs/pN/real/N/N", "gaussian"),
    (r"^draws/costs/p\d+/test/", "draws/costs/pN/test/N/N", "gaussian"),
    (r"^draws/baseline/N\d+/real/", "draws/baseline/NN/real/N/N", "gaussian"),
    (r"^posterior/p\d+/N\d+/real/", "posterior/pN/NN/real/N/N", "gaussian"),
    (r"^posterior/p\d+/N\d+/test/", "posterior/pN/NN/test/N/N", "gaussian"),
    (r"^posterior/baseline/N\d+/real/", "posterior/baseline/NN/real/N/N", "gaussian"),
    (r"^posterior/baseline/N\d+/test/", "posterior/baseline/NN/test/N/N", "gaussian"),
):
    RUN_FORGERIES.append(
        RunForgery(
            (_files,),
            f"a unit {_files} made better, resumed",
            _unit_forgery(_pattern),
            kind=_kind,
            deep=True,
        )
    )


def _q(f):
    return json.loads((f.root / "certificate.json").read_text())["q"]


def _first(f, prefix):
    keys = [json.loads(line)["key"] for line in (f.root / "manifest.jsonl").read_text().split()]
    return sorted(k for k in keys if k.startswith(prefix))[0]


def _other_component(arrays):
    arrays["components"] = (arrays["components"] + 1) % 3


def _components(f):
    with f.store() as store:
        from pac_certify.store import npz_bytes

        comp = dict(np.load(f.root / "sampled_components.npz"))
        comp["real"] = np.zeros_like(comp["real"])
        digest = store.write_file("sampled_components.npz", npz_bytes(comp))
    f.certificate(lambda d: d["provenance"]["sampled_posterior"].update(components_sha256=digest))


def _params_only(f):
    from pac_certify.store import npz_bytes

    with f.store() as store:
        params = {k: v.copy() for k, v in np.load(f.root / "prior/p0/params.npz").items()}
        params["mean"][0] += 0.5
        store.write_file("prior/p0/params.npz", npz_bytes(params))
    f.rechain()


def _kind_of(key: str) -> str:
    return re.sub(r"\d+", "N", key)


@pytest.mark.parametrize("forgery", RUN_FORGERIES, ids=lambda f: f"{f.kind}: {f.name}")
def test_a_forged_run_folder_is_rejected(runs, tmp_path, forgery):
    folder = Path(shutil.copytree(runs[forgery.kind], tmp_path / "run"))
    forged = forgery.forge(Forger(folder)) or set()
    # deep: the prior rebuilt, the environments re-sampled and the forged unit re-run (as it
    # would be when drawn into --deep's random sample; --deep all re-runs every unit)
    deep = DeepPlan(seed=0, sample=0, units=frozenset(forged)) if forgery.deep else None
    report = _verify(folder, deep)
    assert report.exit_status == 1, [c.line() for c in report.checks if c.asserted]
    if forgery.expect:
        assert any(c.name.startswith(forgery.expect) for c in report.failures), [
            c.line() for c in report.failures
        ]


def test_every_kind_of_run_file_is_tampered(runs):
    kinds = {"run.json", "config.toml", "manifest.jsonl"}
    for folder in runs.values():
        for line in (folder / "manifest.jsonl").read_text().split():
            kinds.add(_kind_of(json.loads(line)["key"]))
    covered = {_kind_of(k) for f in RUN_FORGERIES for k in f.files}
    assert kinds <= covered, sorted(kinds - covered)


# --------------------------------------------------------------------------- pre-registration


def test_a_run_s_prior_committed_before_its_real_environments_verifies(tmp_path):
    """run --until prior → commit-prior RUN → the rest of the run → verify --commitment."""
    from pac_certify.cli import main

    config = experiment_config(
        "toy", preset="smoke", overrides=TINY, resolve=simulators.resolve_task
    )
    out = tmp_path / "run"
    index = run_experiment(config, out, resolve=simulators.resolve_task, progress=False,
                           until="prior")  # fmt: skip
    assert index["points"]
    assert not (out / "envs").exists()  # no real environment drawn yet
    assert main(["keygen", str(tmp_path / "k")]) == 0
    commit = ["commit-prior", str(out), "--key", str(tmp_path / "k")]
    assert main([*commit, "--out", str(tmp_path / "commitment.json")]) == 0
    run_experiment(config, out, resolve=simulators.resolve_task, progress=False)
    assert main(["sign", str(out / "certificate.json"), "--key", str(tmp_path / "k")]) == 0
    anchors = {"public_key": tmp_path / "k.pub", "commitment": tmp_path / "commitment.json"}
    report = verify_certificate(out / "certificate.json", resolve=simulators.resolve_task,
                                **anchors)  # fmt: skip
    assert report.exit_status == 0, [c.line() for c in report.failures + report.asserted_claims]
    assert "from the run folder" in {c.name: c.detail for c in report.checks}["prior commitment"]
    # another run's prior (another prior seed) is not the one committed to
    other = experiment_config("toy", preset="smoke", overrides=_merge(TINY, {"prior": {"seed": 5}}),
                              resolve=simulators.resolve_task)  # fmt: skip
    run_experiment(other, tmp_path / "other", resolve=simulators.resolve_task, progress=False)
    report = verify_certificate(
        tmp_path / "other" / "certificate.json",
        resolve=simulators.resolve_task,
        commitment=anchors["commitment"],
    )
    assert [c.name for c in report.failures] == ["prior commitment"]
