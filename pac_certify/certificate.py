"""The ``Certificate``: one JSON-serialisable object that reports, documents and ``verify`` share.

A certificate states a number B and the guarantee it comes with, in plain words, next to every
number needed to re-check it: the inputs' hashes, δ and how it was split, the posterior, every
bound kind, the solver and its status, diagnostics, validation evidence, and provenance.
``Certificate.to_dict()`` gives JSON-native types (numbers as numbers); ``from_dict`` reads any
schema version this package knows.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from decimal import ROUND_CEILING, ROUND_FLOOR, Decimal, localcontext
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._json import json_native
from .errors import InvalidInputError

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "SCHEMA_VERSION",
    "Certificate",
    "bound_text",
    "confidence_text",
    "guarantee_for",
    "guarantee_sentence",
    "load_certificate",
    "read_certificate_json",
]

SCHEMA_VERSION = "1.0"
KNOWN_SCHEMA_VERSIONS = ("1.0",)


def _one_minus(x: float, decimals: int) -> str:
    """1 − x rounded *down* to ``decimals`` decimals, computed exactly from the digits JSON
    stores for x (its repr). Decimal's default 28 digits would round 1 − 1e-320 to 1; repr has
    at most 17 significant digits and an exponent ≥ −324, so 400 digits are exact."""
    with localcontext() as ctx:
        ctx.prec = 400
        return _decimal_text(Decimal(1) - Decimal(repr(float(x))), decimals, ROUND_FLOOR)


def confidence_text(delta: float) -> str:
    """The confidence 1 − δ as stated to a reader, never above the true value.

    ``0.99`` for δ = 0.01 (rounded down, six significant digits at least); for δ < 10⁻⁶, where
    they would hide δ, ``1 − 2.5e-7`` with δ rounded *up* to three significant digits:
    δ = 1e-320 reads ``1 − 1e-320``, never "1".
    """
    if delta >= 1e-6:
        return _one_minus(delta, max(6, 5 - Decimal(repr(1.0 - delta)).adjusted()))
    exact = Decimal(repr(float(delta)))
    shown = exact.quantize(Decimal(1).scaleb(exact.adjusted() - 2), rounding=ROUND_CEILING)
    return f"1 − {shown.normalize():e}"


def guarantee_sentence(
    *,
    bound: float,
    delta: float,
    n_envs: int,
    binary: bool,
    single_policy: bool,
    sampled: bool,
    policy_name: str | None = None,
) -> str:
    """The guarantee in one plain-words sentence (the MAPIE / Model Card style).

    A posterior over several policies is a *randomised* policy: the sentence says B holds on
    average over the draw of a policy from q for each deployment. A single certified policy
    (``single_policy``, named by ``policy_name``) is covered when deployed every time. B is
    rounded up, 1 − δ and the success rate down, from the decimal digits the JSON stores.

    Examples
    --------
    >>> from pac_certify.certificate import guarantee_sentence
    >>> print(guarantee_sentence(bound=0.20921, delta=0.01, n_envs=980, binary=True,
    ...                          single_policy=True, sampled=False, policy_name="ppo-3"))
    With probability at least 0.99 (δ = 0.01) over the draw of the N = 980 real environments, \
deploying the policy 'ppo-3' every time has expected cost at most B = 0.2093 on a new \
environment from the same distribution, i.e. a success rate of at least 79.07%.
    """
    if single_policy:
        who = (
            "deploying the certified policy every time"
            if policy_name is None
            else f"deploying the policy {policy_name!r} every time"
        )
        average = ""
    else:
        posterior = "P" if sampled else "q"
        who = (
            f"deploying a policy drawn at random from the posterior {posterior}, afresh for each "
            "deployment,"
        )
        average = (
            f" (on average over the random draw of a policy from {posterior} for each deployment)"
        )
    confidence = confidence_text(delta)
    sentence = (
        f"With probability at least {confidence} (δ = {delta:.3g}) over the draw of the "
        f"N = {n_envs} real environments, {who} has expected cost at most B = "
        f"{bound_text(bound)} on a new environment from the same distribution{average}"
    )
    if sampled:
        sentence += " (the empirical cost being estimated from sampled policies, as stated below)"
    if binary and bound < 1.0:
        success = Decimal(_one_minus(bound, 4)) * 100  # exact: 1 − B has ≤ 4 decimals here
        sentence += f", i.e. a success rate of at least {success:.2f}%"
    if bound >= 1.0:
        sentence += "; this bound is vacuous (B ≥ 1): it guarantees nothing"
    return sentence + "."


def guarantee_for(d: Mapping[str, Any]) -> str:
    """The guarantee sentence a certificate dict (``to_dict()`` output) must carry.

    Derived from its own fields only, so ``verify`` can check the sentence against the numbers.
    """
    sampled = d.get("sampled") is not None
    single = not sampled and (d["m"] == 1 or d["bound_kind"] == "occam")
    deployment = d.get("deployment") or {}
    if deployment.get("mode") == "single":
        single, name = True, deployment.get("policy_name")
    elif d["bound_kind"] == "occam":
        name = (d.get("occam") or {}).get("policy_name")
    else:
        name = d["policy_names"][0] if single and d.get("policy_names") else None
    bound = d["bound"]
    return guarantee_sentence(
        bound=float("inf") if bound is None else bound,
        delta=d["delta"],
        n_envs=d["n_envs"],
        binary=d["costs_binary"],
        single_policy=single,
        sampled=sampled,
        policy_name=name,
    )


def bound_text(bound: float) -> str:
    """B as the guarantee states it: four decimals, rounded up (``∞`` when not finite)."""
    if not math.isfinite(bound):
        return "∞"
    return _decimal_text(Decimal(repr(bound)), 4, ROUND_CEILING)


def _decimal_text(value: Decimal, decimals: int, rounding: str) -> str:
    """``value`` with at most ``decimals`` decimals, rounded in the direction ``rounding``."""
    text = f"{value.quantize(Decimal(1).scaleb(-decimals), rounding=rounding):f}"
    return text.rstrip("0").rstrip(".") if "." in text else text


@dataclass(frozen=True, repr=False)
class Certificate:
    """A PAC-Bayes (or test-set) certificate of generalization: B, its guarantee, its evidence.

    Made by :func:`pac_certify.certify` (or ``certify_sampled``, or a pipeline run) and read
    back by :func:`load_certificate`; every field is JSON-native data (see the module
    docstring and ``reports/schema/certificate.schema.json``).

    Attributes
    ----------
    guarantee : str
        The guarantee in plain words.
    bound : float
        B, the certified upper bound on the expected cost on a new environment.
    bound_kind, theorem : str
        Which bound B is and the theorem it rests on.
    delta : float
        δ: the guarantee holds with probability ≥ 1 − δ over the draw of the environments.
    n_envs, m : int
        N real environments, m policies.
    emp_cost, kl : float
        Ĉ (the certified policy's empirical cost) and KL(q‖q0).
    q, prior : tuple of float
        The posterior and the prior over the m policies.
    policy_names : tuple of str
        The policies' names, in row order.
    deployment : dict or None
        How to deploy what is certified: ``mode`` (``"mixture"``: draw from q per deployment;
        ``"single"``: always the named policy; ``"sampled"``), its ``statement`` and, for a
        mixture, the best single policy's own bound on the same event (``best_single``).

    Examples
    --------
    >>> import numpy as np, pac_certify
    >>> rng = np.random.default_rng(0)
    >>> costs = (rng.uniform(size=(5, 400)) < [[0.1], [0.12], [0.2], [0.3], [0.5]]) * 1.0
    >>> cert = pac_certify.certify(costs, delta=0.01, created="2026-01-01T00:00:00+00:00")
    >>> print(cert)  # doctest: +ELLIPSIS
    Certificate: B = 0.1605 (pac-bayes-kl), δ = 0.01, N = 400, m = 5
      posterior q on 5 of 5 policies; top weights '1' 0.997, '0' 0.00312, '2' ...
      deploy: draw a policy from q for each deployment (B), or always '1' (B_i = 0.1605)
    >>> cert.sample(rng=1, size=3)  # doctest: +ELLIPSIS
    [...]
    """

    guarantee: str
    bound: float
    bound_kind: str
    theorem: str
    vacuous: bool
    delta: float
    delta_split: Mapping[str, float]
    n_envs: int
    m: int
    objective: str
    xi: str
    family: tuple[str, ...]
    costs_binary: bool
    emp_cost: float
    kl: float
    q: tuple[float, ...]
    prior: tuple[float, ...]
    policy_names: tuple[str, ...]
    bounds: Mapping[str, Mapping[str, Any]]
    solver: Mapping[str, Any]
    diagnostics: Mapping[str, Any]
    created: str
    inputs: Mapping[str, Any] = field(default_factory=dict)
    occam: Mapping[str, Any] | None = None
    per_policy: Mapping[str, Any] | None = None
    validation: Mapping[str, Any] | None = None
    sampled: Mapping[str, Any] | None = None
    bound_vs_n: tuple[Mapping[str, Any], ...] = ()
    comparisons: Mapping[str, Any] = field(default_factory=dict)
    settings: Mapping[str, Any] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)
    environment: Mapping[str, Any] = field(default_factory=dict)
    deployment: Mapping[str, Any] | None = None
    schema_version: str = SCHEMA_VERSION

    def __repr__(self) -> str:
        """A few lines: B, δ, N, m, what is certified and the top weights (not 8 KB of fields)."""
        head = (
            f"Certificate: B = {bound_text(self.bound)} ({self.bound_kind}), "
            f"δ = {self.delta:.3g}, N = {self.n_envs}, m = {self.m}"
        )
        deployment = self.deployment or {}
        mode = deployment.get("mode")
        names = self._names()
        if self.sampled is not None:
            drawn = self.sampled.get("n_sampled_policies", self.sampled.get("n_samples"))
            return (
                f"{head}\n  continuous posterior P, its empirical cost estimated from {drawn} "
                "sampled policies\n  deploy: draw fresh parameters from P for each deployment"
            )
        if mode == "single" or (mode is None and self.m == 1):
            name = deployment.get("policy_name", names[0] if self.m == 1 else "?")
            return head + f"\n  single policy {name!r}: deploy it every time"
        order = sorted(range(len(self.q)), key=lambda i: -self.q[i])
        top = ", ".join(f"{names[i]!r} {self.q[i]:.3g}" for i in order[:3] if self.q[i] > 0)
        support = sum(1 for w in self.q if w > 0)
        lines = [head, f"  posterior q on {support} of {len(self.q)} policies; top weights {top}"]
        best = deployment.get("best_single")
        if mode == "mixture" and best:
            lines.append(
                f"  deploy: draw a policy from q for each deployment (B), or always "
                f"{best['policy_name']!r} (B_i = {bound_text(best['bound'])})"
            )
        return "\n".join(lines)

    def _names(self) -> tuple[str, ...]:
        """One name per entry of q (a sampled posterior's components are numbered)."""
        if len(self.policy_names) == len(self.q):
            return tuple(self.policy_names)
        return tuple(f"component_{i}" for i in range(len(self.q)))

    def sample(
        self,
        rng: np.random.Generator | int | None = None,
        size: int | None = None,
        *,
        as_index: bool = False,
    ) -> Any:
        """Draw the policy (or policies) to deploy from the certified posterior q.

        B holds on average over a fresh draw from q *for each deployment*: call this once per
        deployment (or draw ``size`` deployments at once) and run the policy drawn.

        Parameters
        ----------
        rng : numpy.random.Generator or int, optional
            The randomness (a Generator, or a seed for ``numpy.random.default_rng``); default
            fresh OS entropy.
        size : int, optional
            Number of independent draws; default one draw, returned as a scalar.
        as_index : bool
            Return row indices into the cost matrix instead of policy names.

        Returns
        -------
        str, int or list
            A policy name (or index) for ``size=None``, else a list of ``size`` of them.

        Examples
        --------
        >>> import numpy as np, pac_certify
        >>> cert = pac_certify.certify(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]), delta=0.1,
        ...                            policy_names=["left", "right"])
        >>> len(cert.sample(rng=0, size=4))
        4
        >>> cert.sample(rng=0) in ("left", "right")
        True
        """
        import numpy as np

        weights = np.asarray(self.q, dtype=np.float64)
        if self.sampled is not None and weights.size == 1:
            raise InvalidInputError(
                "this certificate is about a continuous posterior P: draw policy parameters "
                "θ ∼ P with the pipeline that made it (sample() draws among finitely many "
                "policies)"
            )
        generator = np.random.default_rng(rng)
        if size is not None and (isinstance(size, bool) or int(size) != size or size < 0):
            raise InvalidInputError(f"size must be a non-negative integer, got {size!r}")
        drawn = generator.choice(weights.size, size=size, p=weights / weights.sum())
        names = self._names()
        if size is None:
            return int(drawn) if as_index else names[int(drawn)]
        return [int(i) if as_index else names[int(i)] for i in drawn]

    def to_html(self, *, base_dir: str | Path | None = None) -> str:
        """The certificate as one self-contained HTML page (needs the ``report`` extra).

        ``base_dir`` is the certificate's folder, where pipeline figures it lists are read
        from. The renderer is found through the entry-point group ``pac_certify.renderers``.
        """
        from ._renderers import renderer

        return renderer("html").render_string(self, "html", base_dir=base_dir)

    def to_markdown(self, *, base_dir: str | Path | None = None) -> str:
        """The certificate as GitHub-flavoured Markdown (needs the ``report`` extra).

        Its plots are linked as ``certificate-<plot>.svg`` next to it: :meth:`save` writes them.
        """
        from ._renderers import renderer

        return renderer("md").render_string(self, "md", base_dir=base_dir)

    def save(
        self, folder: str | Path, *, formats: Sequence[str] = ("json", "html", "md")
    ) -> dict[str, Path]:
        """Write ``certificate.json`` (and ``.html``, ``.md`` with its plots) into ``folder``.

        Parameters
        ----------
        folder : str or Path
            Created if needed. Every file is written atomically.
        formats : sequence of {"json", "html", "md"}
            HTML and Markdown need the ``report`` extra; without it nothing is written and
            ``RendererUnavailableError`` (an ImportError) says what to install.

        Returns
        -------
        dict
            Path of each file written, keyed by format (plots as ``"svg:<plot>"``).

        Examples
        --------
        >>> import tempfile, numpy as np, pac_certify
        >>> cert = pac_certify.certify(np.eye(3), delta=0.1)
        >>> written = cert.save(tempfile.mkdtemp(), formats=["json"])
        >>> pac_certify.load_certificate(written["json"]) == cert
        True
        """
        from ._files import write_text_atomic

        wanted = tuple(dict.fromkeys(formats))
        unknown = [f for f in wanted if f not in ("json", "html", "md")]
        if unknown or not wanted:
            raise InvalidInputError(f"formats must be chosen from json, html, md, got {formats!r}")
        documents = tuple(f for f in wanted if f != "json")
        render = None
        if documents:
            from ._renderers import renderer

            render = renderer(documents[0]).render  # fails before anything is written
        out = Path(folder)
        out.mkdir(parents=True, exist_ok=True)
        written: dict[str, Path] = {}
        if "json" in wanted:
            written["json"] = write_text_atomic(out / "certificate.json", self.to_json() + "\n")
        if render is not None:
            written.update(render(self, out, formats=documents))
        return written

    @property
    def success_rate(self) -> float | None:
        """1 − B for 0/1 costs (a guaranteed success rate), else None."""
        return 1.0 - self.bound if self.costs_binary else None

    @property
    def effective_policies(self) -> float:
        return float(self.diagnostics.get("effective_policies", float("nan")))

    def to_dict(self) -> dict[str, Any]:
        """JSON-native dict (key order fixed, so serialisation is byte-reproducible)."""
        return json_native(asdict(self))

    def to_json(self, path: str | Path | None = None, *, indent: int = 2) -> str:
        """Serialise; write to ``path`` when given. Same certificate → same bytes."""
        text = json.dumps(self.to_dict(), indent=indent, allow_nan=False, ensure_ascii=False)
        if path is not None:
            Path(path).write_text(text + "\n", encoding="utf-8")
        return text

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Certificate:
        """Rebuild from ``to_dict()`` output of any known schema version."""
        version = str(data.get("schema_version", ""))
        if version not in KNOWN_SCHEMA_VERSIONS:
            raise InvalidInputError(
                f"certificate schema_version {version!r} is not one this pac-certify reads "
                f"({', '.join(KNOWN_SCHEMA_VERSIONS)})"
            )
        names = {f.name for f in fields(cls)}
        missing = [f.name for f in fields(cls) if f.name not in data and _required(f)]
        if missing:
            raise InvalidInputError(f"certificate is missing the field(s) {', '.join(missing)}")
        kwargs = {k: v for k, v in data.items() if k in names}
        for key in ("family", "q", "prior", "policy_names", "bound_vs_n"):
            if key in kwargs and kwargs[key] is not None:
                kwargs[key] = tuple(kwargs[key])
        for key in ("bound", "delta", "emp_cost", "kl"):
            if kwargs.get(key) is None:
                kwargs[key] = float("inf") if key in ("bound", "kl") else float("nan")
        return cls(**kwargs)


def _required(f: Any) -> bool:
    from dataclasses import MISSING

    return f.default is MISSING and f.default_factory is MISSING


def read_certificate_json(path: str | Path) -> dict[str, Any]:
    """The JSON object of a ``certificate.json`` file, not yet checked against any schema.

    A missing file, bad JSON or a non-object raise ``InvalidInputError`` with a one-line message.
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"certificate file {str(path)!r} does not exist")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise InvalidInputError(f"certificate file {path.name!r} is not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise InvalidInputError(f"certificate file {path.name!r} must hold a JSON object")
    return data


def load_certificate(path: str | Path) -> Certificate:
    """Read a ``certificate.json`` (any schema version this package knows).

    Parameters
    ----------
    path : str or Path
        The file, e.g. written by :meth:`Certificate.save` or ``pac-certify certify --out``.

    Returns
    -------
    Certificate

    Raises
    ------
    InvalidInputError
        A missing file, bad JSON, an unknown schema version or a missing field.

    Examples
    --------
    >>> import tempfile, numpy as np, pac_certify
    >>> cert = pac_certify.certify(np.eye(4), delta=0.1)
    >>> path = cert.save(tempfile.mkdtemp(), formats=["json"])["json"]
    >>> pac_certify.load_certificate(path).bound == cert.bound
    True
    """
    return Certificate.from_dict(read_certificate_json(path))
