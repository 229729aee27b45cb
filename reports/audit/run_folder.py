"""A certificate in a pac-certify run folder, re-derived by **replaying the pipeline** on it.

The run folder is evidence: its config (``config.toml``, whose hash is the folder's identity in
``run.json``), the frozen prior (``prior/``), the environments (``envs/``) and every stored work
unit (``units/``), each file checked against its SHA-256 in ``manifest.jsonl``. ``replay`` runs
``pac_certify.pipeline.run_pipeline`` itself on a ``ReplayStore``: a read-only stand-in for the
folder's ``RunStore`` that serves the stored files and units, computes nothing (``NoCompute``) and
writes nothing — each file the pipeline would write (``costs.npy``, ``sampled_costs.npy``,
``sampled_components.npz``, the task's figures, ``result.json``, the certificate) is instead
compared with the one the folder holds. So every number of the certificate — q, the KL against
the frozen uniform prior, the mixture components and draws of a sampled posterior (``n_samples``,
``per_env_draws``), the comparisons (the baseline at every N, the sweep cells), the provenance
(the prior frozen before the real environments were drawn, their hashes and order) — is
re-derived from the stored evidence by the very code that made it, never taken from the
certificate. A unit the config implies but the folder lacks (or holds changed) fails.

``deep`` re-runs work instead of trusting the stored units (``DeepPlan``): the frozen prior is
rebuilt from its seeds — the synthetic datasets regenerated, a sample (or all) of the ES units of
algorithm A re-trained — the real and held-out environments re-sampled, and a sample of the
rollout units re-run; every recomputed unit must equal the stored one bit for bit (the pipeline
is deterministic), and the rebuilt prior must be the frozen one. An ES unit or a rollout changed
after the prior was frozen is found if it is in the sample; ``deep="all"`` re-runs every unit.
The sample is drawn from ``deep_seed`` (fresh entropy by default, printed so the audit can be
repeated): a forger cannot know which units will be re-run.

JSON files that record when they were written (the prior index, the environments) are compared
without their timestamps, and the stored file is then used as written, so hashes downstream stay
those of the folder.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pac_certify.errors import InvalidInputError
from pac_certify.executors import Executor, SerialExecutor
from pac_certify.run_folder import RunFolder
from pac_certify.store import RunStore, StoreStats, npz_bytes, sha256_bytes

from .checks import Check, asserted, shown
from .compare import compare_field

__all__ = ["DeepPlan", "NoCompute", "ReplayStore", "Replayed", "replay", "run_folder_of"]

# files whose content records when it was written: compared without these keys
TIMESTAMP_KEYS = frozenset({"created", "frozen"})
# result.json: a run summary; these keys describe the session, not the evidence
SESSION_KEYS = frozenset(
    {"run_dir", "timings", "n_rollouts_computed", "rollouts_per_s", "units", "elapsed"}
)
# what deep hides so that the pipeline rebuilds it: the frozen prior's index and the
# environments (their consumers are then recomputed from the seeds)
REBUILT = ("prior/index.json", "envs/real.json", "envs/test.json")


def run_folder_of(certificate_path: Path) -> Path | None:
    """The run folder a ``certificate.json`` lives in (it has run.json and a manifest), if any."""
    from pac_certify.run_folder import is_run_folder

    folder = certificate_path.resolve().parent
    return folder if is_run_folder(folder) else None


class ReplayFailed(Exception):
    """The replay could not go on: a unit the config implies is missing, changed or (deep)
    recomputes to other numbers; or a file the pipeline writes differs from the folder's."""

    def __init__(self, name: str, detail: str) -> None:
        super().__init__(detail)
        self.check = Check(name, False, detail)


class NoCompute(Executor):
    """An executor that refuses work: every unit must be in the run folder already."""

    name = "none (replay)"

    def __init__(self) -> None:
        super().__init__(workers=1)

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        if items:
            keys = [getattr(u, "key", "?") for u in items]
            raise ReplayFailed(
                "run replay",
                f"{len(keys)} unit(s) the config implies are missing from the run folder or "
                f"differ from what the config implies, e.g. {', '.join(keys[:3])}",
            )
        return iter(())


@dataclass(frozen=True)
class DeepPlan:
    """Which stored units ``deep`` re-runs: a random ``sample`` per phase, or ``everything``."""

    seed: int
    sample: int = 8
    everything: bool = False
    units: frozenset[str] = frozenset()  # re-run these too (e.g. units an auditor suspects)

    def choose(self, keys: Sequence[str]) -> frozenset[str]:
        """The unit keys to re-run among ``keys`` (ES units all when few: they are the prior)."""
        if self.everything:
            return frozenset(keys)
        chosen: set[str] = set(self.units) & set(keys)
        groups: dict[str, list[str]] = {}
        for key in sorted(keys):
            groups.setdefault(_phase(key), []).append(key)
        rng = np.random.default_rng(self.seed)
        for phase, members in sorted(groups.items()):
            take = len(members) if phase == "prior" and len(members) <= 16 else self.sample
            picks = rng.choice(len(members), size=min(take, len(members)), replace=False)
            chosen |= {members[i] for i in picks.tolist()}
        return frozenset(chosen)


def _phase(key: str) -> str:
    """The kind of unit a key names: ``prior`` (ES of the prior), ``baseline``, ``costs``, …"""
    parts = key.split("/")
    if parts[0] in ("prior", "baseline") and "es" in parts:
        return parts[0]
    return "/".join(parts[:2])


def _without(obj: Any, keys: frozenset[str]) -> Any:
    if isinstance(obj, Mapping):
        return {k: _without(v, keys) for k, v in obj.items() if k not in keys}
    if isinstance(obj, list):
        return [_without(v, keys) for v in obj]
    return obj


class ReplayStore(RunStore):
    """A ``RunStore`` over a read-only ``RunFolder`` (see module docstring).

    ``hidden`` keys (manifest keys: ``file:<path>`` or a unit key) read as absent, so the
    pipeline recomputes them; what it then writes is compared with the stored version.
    """

    def __init__(self, view: RunFolder, hidden: frozenset[str] = frozenset()) -> None:
        # deliberately not RunStore.__init__: no lock, no manifest repair, nothing written
        self.root = view.root
        self.view = view
        self.hidden = set(hidden)
        self.session = "verify"
        self.stats = StoreStats()
        self.created = str(view.run.get("created", ""))
        self.config_hash = str(view.run.get("config_hash", ""))
        self._entries = {k: dict(v) for k, v in view.entries.items()}
        self._lock = None
        self.findings: list[Check] = []
        self.written: dict[str, Any] = {}  # certificate.json and result.json, parsed
        self.recomputed: list[str] = []  # units recomputed (deep) and found equal

    # ------------------------------------------------------------ reads

    def sha256_of(self, relpath: str) -> str | None:
        if f"file:{relpath}" in self.hidden:
            return None
        return self.view.sha256_of(relpath)

    def read_file(self, relpath: str) -> bytes | None:
        if f"file:{relpath}" in self.hidden:
            return None
        return self.view.read_file(relpath)

    def load_unit(self, key: str) -> dict[str, np.ndarray] | None:
        if key in self.hidden:
            return None
        arrays = self.view.load_unit(key)
        if arrays is not None:
            self.stats.reused += 1
        return arrays

    def manifest(self) -> dict[str, dict[str, Any]]:
        return {k: dict(v) for k, v in self._entries.items()}

    # ------------------------------------------------------------ writes: compared, not made

    def save_unit(self, key: str, arrays: Mapping[str, np.ndarray]) -> str:
        digest = sha256_bytes(npz_bytes(arrays))
        recorded = self.view.entries.get(key, {}).get("sha256")
        self.stats.computed.append(key)
        if recorded != digest:
            raise ReplayFailed(
                f"run unit {key}",
                "re-run, it gives other results than the stored unit "
                + ("(which is not in the manifest)" if recorded is None else "(changed since)"),
            )
        self.recomputed.append(key)
        return digest

    def write_file(self, relpath: str, data: bytes) -> str:
        key = f"file:{relpath}"
        recorded = self.view.entries.get(key, {}).get("sha256")
        digest = sha256_bytes(data)
        self.hidden.discard(key)  # from now on the pipeline reads the stored version
        if relpath in ("certificate.json", "result.json"):
            self.written[relpath] = json.loads(data)
            return recorded or digest
        if recorded == digest:
            self.findings.append(Check(f"run file {relpath}", True, "the pipeline's replay "
                                       "writes it bit for bit"))  # fmt: skip
            return digest
        if recorded is not None and relpath.endswith(".json"):
            stored = self.view.read_json(relpath)
            if stored is not None and _without(stored, TIMESTAMP_KEYS) == _without(
                json.loads(data), TIMESTAMP_KEYS
            ):
                self.findings.append(Check(f"run file {relpath}", True, "rebuilt from the seeds: "
                                           "equal up to its timestamps"))  # fmt: skip
                return recorded
        raise ReplayFailed(
            f"run file {relpath}",
            "not in the run folder's manifest"
            if recorded is None
            else "the pipeline's replay writes other content than the folder holds",
        )

    def close(self) -> None:
        return None


@dataclass
class Replayed:
    """What the replay re-derived, and the checks it made."""

    checks: list[Check] = field(default_factory=list)
    certificate: dict[str, Any] | None = None
    evidence: dict[str, Any] = field(default_factory=dict)
    identities: list[str] | None = None  # the frozen prior policies' (for a commitment)


def _identity_checks(view: RunFolder, d: Mapping[str, Any]) -> tuple[list[Check], Any]:
    """config.toml is the run's config: its hash is the folder's identity and the certificate's."""
    from pac_certify.config import RunConfig, load_toml

    checks = []
    for problem in view.problems:
        checks.append(Check("run manifest", False, problem))
    # which files and presets the config was merged from is a record, not evidence: taken from
    # the certificate (shown), so that the replayed provenance can match it
    sources = d["provenance"].get("config_sources", [])
    try:
        config = RunConfig(load_toml(view.root / "config.toml"), tuple(map(str, sources)))
    except (InvalidInputError, OSError, TypeError) as exc:
        return [*checks, Check("run config", False, f"config.toml is unreadable: {exc}")], None
    checks.append(shown("provenance.config_sources", repr(list(sources))))
    recorded = d["provenance"].get("config_hash")
    same = recorded == config.hash
    checks.append(
        Check(
            "run config",
            same,
            f"config.toml hashes to {config.hash[:16]}…, "
            + ("the certificate's config_hash" if same else f"the certificate says {recorded}"),
        )
    )
    return checks, config


def _order_checks(view: RunFolder) -> list[Check]:
    """The prior was frozen, and hashed, before the real environments were drawn."""
    index_sha = view.sha256_of("prior/index.json")
    index = view.read_json("prior/index.json")
    frozen = str(index.get("frozen", "")) if isinstance(index, Mapping) else ""
    order = {key: i for i, key in enumerate(view.order)}
    started = str(view.run.get("created", ""))
    checks = [
        Check(
            "run order prior",
            bool(frozen) and started <= frozen,
            f"the run began at {started} and froze its prior at {frozen}",
        )
    ]
    for name in ("real", "test"):
        rel = f"envs/{name}.json"
        record = view.read_json(rel)
        if not isinstance(record, Mapping):
            checks.append(Check(f"run order {name}", False, f"{rel} is missing or damaged"))
            continue
        chained = record.get("prior_index_sha256") == index_sha and index_sha is not None
        first = order.get("file:prior/index.json", 1 << 60) < order.get(f"file:{rel}", -1)
        first = first and bool(frozen) and frozen < str(record.get("created", ""))
        checks.append(
            Check(
                f"run order {name}",
                chained and first,
                f"{rel} records the frozen prior's SHA-256 and was written after it (manifest "
                f"order and times: frozen {frozen}, drawn {record.get('created')})"
                if chained and first
                else f"{rel} does not follow the frozen prior (its prior_index_sha256 "
                f"{str(record.get('prior_index_sha256'))[:16]}…, index "
                f"{str(index_sha)[:16]}…; written {'after' if first else 'before'} it)",
            )
        )
    return checks


def _frozen_prior_checks(view: RunFolder, config: Any) -> list[Check]:
    """The frozen prior is the config's — seed, algorithm A's settings, task, generator points,
    m and l — and ``prior/p*/params.npz`` is the stack of its stored ES units: an ES unit
    changed after the prior was frozen, manifest rewritten or not, no longer matches (``deep``
    re-trains them from the datasets)."""
    from pac_certify.pipeline import es_config

    index = view.read_json("prior/index.json")
    if not isinstance(index, Mapping) or not isinstance(index.get("points"), list):
        return [Check("run frozen prior", False, "prior/index.json is missing or damaged")]
    prior, task = config["prior"], index.get("task") or {}
    expected = {
        "seed": (index.get("seed"), prior["seed"]),
        "es": (index.get("es"), es_config(config).to_dict()),
        "task": ((task.get("name"), task.get("params")), (config["task"], config["task_params"])),
        "generators": ([r.get("generator") for r in index["points"]], config.generator_points()),
        "m, l": (
            [(r.get("m"), r.get("l")) for r in index["points"]],
            [(prior["m"], prior["l"])] * len(index["points"]),
        ),
    }
    wrong = [name for name, (found, wanted) in expected.items() if found != wanted]
    if wrong:
        detail = f"prior/index.json records another {', '.join(wrong)} than config.toml"
        return [Check("run frozen prior", False, detail)]
    bad, count = [], 0
    for p, record in enumerate(index["points"]):
        params = view.read_npz(str(record.get("params_file")))
        if params is None or view.sha256_of(record["params_file"]) != record.get("params_sha256"):
            bad.append(f"{record.get('params_file')} does not match the index")
            continue
        for i in range(int(record.get("m", 0))):
            unit = view.load_unit(f"prior/p{p}/es/{i}")
            count += 1
            same = unit is not None and all(
                name in unit and np.array_equal(unit[name], params[name][i]) for name in params
            )
            if not same:
                bad.append(f"ES unit prior/p{p}/es/{i}")
    if bad:
        detail = f"the frozen prior is not the stack of its stored ES units: {', '.join(bad[:3])}"
        return [Check("run frozen prior", False, detail)]
    detail = f"the frozen prior is the stack of its {count} stored ES units"
    return [Check("run frozen prior", True, detail)]


def _integrity_checks(view: RunFolder) -> list[Check]:
    """Every file the manifest lists is there with its recorded SHA-256."""
    bad = []
    for entry in view.entries.values():
        path = view.root / str(entry["file"])
        try:
            ok = sha256_bytes(path.read_bytes()) == entry["sha256"]
        except OSError:
            ok = False
        if not ok:
            bad.append(str(entry["file"]))
    if bad:
        return [Check("run files", False, f"{len(bad)} file(s) missing or changed since the "
                      f"run wrote them: {', '.join(bad[:4])}")]  # fmt: skip
    return [Check("run files", True, f"all {len(view.entries)} files of the manifest match")]


def replay(
    d: Mapping[str, Any],
    folder: Path,
    *,
    task_factory: Callable[[Mapping[str, Any]], Any],
    tolerance: float,
    deep: DeepPlan | None = None,
    workers: int = 1,
) -> Replayed:
    """Re-derive the run folder's certificate by replaying the pipeline (module docstring).

    ``task_factory(config)`` gives the task factory of the run's config (the CLI resolves the
    registered task; reports never imports simulators).
    """
    out = Replayed()
    view = RunFolder.open(folder)
    checks, config = _identity_checks(view, d)
    out.checks += checks + _integrity_checks(view) + _order_checks(view)
    out.checks += _frozen_prior_checks(view, config)
    if config is None:
        return out
    try:
        factory = task_factory(config)
    except (ImportError, InvalidInputError) as exc:
        out.checks.append(asserted("run folder", f"the run's task cannot be built ({exc}): the "
                                   "run was not replayed"))  # fmt: skip
        return out
    units = [k for k in view.entries if not k.startswith("file:")]
    if deep is None:
        out.checks.append(
            Check(
                "run units",
                True,
                f"the {len(units)} stored work units (ES trainings, rollouts) are the evidence "
                "the certificate is re-derived from; they were not re-run (--deep re-runs them)",
            )
        )
    else:  # first re-run work; then replay on the (now re-derived) evidence
        hidden = deep.choose(units) | {f"file:{rel}" for rel in REBUILT}
        store = ReplayStore(view, hidden)
        if not _run(config, factory, _executor(workers), store, out):
            return out
        out.checks.append(_deep_summary(deep, store, len(units)))
    store = ReplayStore(view)
    if not _run(config, factory, NoCompute(), store, out):
        return out
    fresh = store.written.get("certificate.json")
    out.certificate = fresh
    out.checks += _compare_certificate(d, fresh, tolerance)
    out.checks += _compare_summary(view, store.written.get("result.json"), tolerance)
    if fresh is not None and all(c.ok for c in out.checks):
        out.evidence = _evidence(fresh)
        out.identities = _identities(view)
    return out


def _run(config: Any, factory: Any, executor: Executor, store: ReplayStore, out: Replayed) -> bool:
    """``run_pipeline`` on the replay store; False (with the reason in ``out``) if it stops."""
    from pac_certify.pipeline import run_pipeline

    try:
        with executor:
            run_pipeline(config, task_factory=factory, executor=executor, store=store)
    except ReplayFailed as exc:
        out.checks += [*store.findings, exc.check]
        return False
    except (InvalidInputError, KeyError, ValueError, TypeError) as exc:
        out.checks += store.findings
        out.checks.append(Check("run replay", False, f"the pipeline cannot be replayed: {exc}"))
        return False
    seen = {c.name for c in out.checks}
    out.checks += [c for c in store.findings if c.name not in seen]
    return True


def _identities(view: RunFolder) -> list[str] | None:
    from pac_certify.run_folder import frozen_prior_identities

    index = view.read_json("prior/index.json")
    params = (
        None if not isinstance(index, Mapping) else view.read_npz(index["points"][0]["params_file"])
    )
    return None if params is None else frozen_prior_identities(params)


def _executor(workers: int) -> Executor:
    if workers <= 1:
        return SerialExecutor()
    from pac_certify.executors import make_executor

    return make_executor("process", workers=workers)


def _deep_summary(deep: DeepPlan, store: ReplayStore, total: int) -> Check:
    n = len(store.recomputed)
    how = "every unit" if deep.everything else f"a random sample (deep seed {deep.seed})"
    return Check(
        "run deep",
        True,
        f"re-ran {n} of {total} stored units ({how}), the frozen prior rebuilt from its seeds "
        "and the environments re-sampled: all equal to the stored ones, bit for bit",
    )


def _compare_certificate(
    d: Mapping[str, Any], fresh: Mapping[str, Any] | None, tolerance: float
) -> list[Check]:
    from .files import NOT_COMPARED, OPTIMISER_FIELDS

    if fresh is None:
        return [Check("run replay", False, "the replay wrote no certificate")]
    checks = []
    for key in sorted(set(d) | set(fresh)):
        if key in NOT_COMPARED:
            continue
        found = compare_field(
            key, d.get(key), fresh.get(key), tolerance,
            one_sided=key not in OPTIMISER_FIELDS,
        )  # fmt: skip
        checks.append(Check(f"run {key}", found.ok, f"replayed: {found.detail}"))
    return checks


def _compare_summary(
    view: RunFolder, fresh: Mapping[str, Any] | None, tolerance: float
) -> list[Check]:
    """result.json (a summary for people and scripts) says what the replay says."""
    stored = view.read_json("result.json")
    if stored is None or fresh is None:
        return [Check("run result.json", stored is None and "file:result.json" not in
                      view.entries, "no result.json to compare")]  # fmt: skip
    found = compare_field(
        "result.json", _without(stored, SESSION_KEYS), _without(fresh, SESSION_KEYS), tolerance,
        one_sided=False,
    )  # fmt: skip
    return [Check("run result.json", found.ok, found.detail)]


def _evidence(fresh: Mapping[str, Any]) -> dict[str, Any]:
    """The replayed certificate's claims, as evidence for re-running certify on the files."""
    evidence: dict[str, Any] = {
        key: fresh[key] for key in ("comparisons", "provenance", "created", "prior")
    }
    evidence["policy_names"] = list(fresh["policy_names"])
    if fresh["sampled"] is not None:
        evidence["kl"] = fresh["kl"]
        evidence["per_env_draws"] = fresh["sampled"]["per_env_draws"]
        if len(fresh["q"]) > 1:
            evidence["mixture"] = {"q": fresh["q"], "prior": fresh["prior"]}
    return evidence
