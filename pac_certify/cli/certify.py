"""``pac-certify certify COSTS``: certify the best posterior over the policies in a cost file."""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from pathlib import Path

from ._documents import write_documents
from ._numbers import parse_cost_grid
from ._output import emit_json, fmt, fmt_directed, percent_floor


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "certify",
        help="certify the best posterior over m policies from their m×N cost matrix",
        description="Find the posterior over the policies (rows) with the smallest PAC-Bayes "
        "bound on the real environments (columns) and print the certificate.",
    )
    parser.add_argument("costs", help="cost matrix: .npy, .npz, .csv (wide or long) or .parquet")
    parser.add_argument(
        "--long",
        metavar="POLICY,ENV,COST",
        help="the policy, environment and cost columns of a long CSV/Parquet table (default: "
        "found by name, e.g. policy/seed/model, env/env_id/episode/task, cost/loss/failure)",
    )
    parser.add_argument(
        "--orient", choices=("policies", "envs"), default="policies",
        help="what the rows of a wide table are (default policies; envs: rows are environments)",
    )  # fmt: skip
    parser.add_argument("--prior", help="prior q0 (.npy, .csv or .json); default uniform")
    parser.add_argument("--delta", type=float, default=0.01, help="confidence δ (default 0.01)")
    parser.add_argument(
        "--objective", default="kl", choices=("kl", "quadratic", "mcallester"),
        help="the bound the posterior minimises (default kl)",
    )  # fmt: skip
    parser.add_argument("--solver", default="exact", choices=("exact", "rep"))
    parser.add_argument(
        "--xi", default="2sqrtn", choices=("2sqrtn", "maurer"),
        help="log(ξ/δ) term: the paper's 2√N (default) or Maurer's exact ξ(N)",
    )  # fmt: skip
    parser.add_argument(
        "--family",
        help="bound families to choose from, comma-separated: pac-bayes, occam, split-kl, "
        "bernstein, or auto (pac-bayes alone for 0/1 costs, else with split-kl and bernstein); "
        "δ is split evenly across them. Default: auto with --cost-grid, else pac-bayes",
    )  # fmt: skip
    parser.add_argument(
        "--cost-grid", metavar="GRID",
        help="the values a cost can take, known before the data: binary, uniform:L "
        "(0, 1/L, …, 1) or a list 0,0.5,1; used by split-kl and auto (without it they infer "
        "the grid from the data and record that assumption)",
    )  # fmt: skip
    parser.add_argument(
        "--validation", help="held-out cost matrix (same policies, fresh environments)"
    )
    parser.add_argument(
        "--trials",
        help="outcomes of trials of the deployed posterior, e.g. hardware (one row of 0/1 or "
        "[0, 1] costs: .csv or .npy); reported with their own interval",
    )
    parser.add_argument(
        "--commitment",
        help="the signed prior commitment made before the data (pac-certify commit-prior): "
        "recorded among the inputs, so the report and verify name it",
    )
    parser.add_argument(
        "--out",
        "--report",
        dest="out",
        help="folder to write certificate.json, .html and .md into (inputs are referenced by "
        "paths relative to it, so `pac-certify verify` works on the folder as shipped)",
    )
    parser.add_argument("--created", help="timestamp to record (default: now, UTC)")
    parser.add_argument("--json", action="store_true", help="print the certificate as JSON")
    parser.set_defaults(handler=run)


def _relative(path: str, out: Path | None) -> str:
    if out is None:
        return str(Path(path))
    return os.path.relpath(Path(path).resolve(), out.resolve())


def _long_columns(text: str | None) -> tuple[str, ...] | None:
    from ..errors import InvalidInputError

    if text is None:
        return None
    columns = tuple(c.strip() for c in text.split(","))
    if len(columns) != 3 or not all(columns):
        raise InvalidInputError(f"--long must name 3 columns POLICY,ENV,COST, got {text!r}")
    return columns


def run(args: argparse.Namespace) -> int:
    return certify_file(
        args.costs,
        long=_long_columns(args.long),
        orient=args.orient,
        prior=args.prior,
        validation=args.validation,
        trials=args.trials,
        commitment=args.commitment,
        out=args.out,
        delta=args.delta,
        objective=args.objective,
        solver=args.solver,
        xi=args.xi,
        family=None
        if args.family is None
        else [f.strip() for f in args.family.split(",") if f.strip()],
        cost_grid=None
        if args.cost_grid is None
        else parse_cost_grid(args.cost_grid, "--cost-grid"),
        created=args.created,
        as_json=args.json,
    )


def certify_file(
    costs: str | Path,
    *,
    prior: str | Path | None = None,
    validation: str | Path | None = None,
    trials: str | Path | None = None,
    commitment: str | Path | None = None,
    out: str | Path | None = None,
    delta: float = 0.01,
    objective: str = "kl",
    solver: str = "exact",
    xi: str = "2sqrtn",
    family: list[str] | None = None,
    cost_grid: list[float] | None = None,
    created: str | None = None,
    as_json: bool = False,
    long: tuple[str, ...] | None = None,
    orient: str = "policies",
) -> int:
    """Certify a cost file, print the summary (or JSON), write the certificate into ``out``.

    ``long``/``orient`` describe the costs file and the ``validation`` file alike."""
    from ..certification import certify
    from ..costs import file_sha256, load_costs, load_prior

    table = {"long": long, "orient": orient}
    matrix = load_costs(costs, **table)
    out_dir = Path(out) if out else None
    inputs: dict[str, dict[str, object]] = {
        "costs": {"path": _relative(str(costs), out_dir), "sha256": file_sha256(costs)}
    }
    prior_vec = None
    if prior:
        prior_vec = load_prior(prior, m=matrix.m, policy_names=matrix.policy_names)
        inputs["prior"] = {"path": _relative(str(prior), out_dir), "sha256": file_sha256(prior)}
    held_out = None
    outcomes = None
    if trials:
        outcomes = load_costs(trials)
        inputs["validation_trials"] = {
            "path": _relative(str(trials), out_dir),
            "sha256": file_sha256(trials),
        }
    if validation:
        held_out = load_costs(validation, **table)
        inputs["validation"] = {
            "path": _relative(str(validation), out_dir),
            "sha256": file_sha256(validation),
        }
    if commitment:
        inputs["prior_commitment"] = {
            "path": _relative(str(commitment), out_dir),
            "sha256": file_sha256(commitment),
        }
    started = time.perf_counter()
    command = shlex.join(["pac-certify", *sys.argv[1:]]) if sys.argv else "pac-certify certify"
    cert = certify(
        matrix,
        prior=prior_vec,
        delta=delta,
        objective=objective,
        solver=solver,
        xi=xi,
        family=family,
        cost_grid=cost_grid,
        validation_costs=held_out,
        validation_trials=None if outcomes is None else outcomes.costs,
        inputs=inputs,
        provenance={"command": command},
        created=created,
    )
    elapsed = time.perf_counter() - started
    written: list[Path] = []
    if out_dir is not None:
        written = write_documents(cert, out_dir)
    if as_json:
        emit_json(cert.to_dict())
        return 0
    print(summary(cert, elapsed))
    if written:
        print(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def summary(cert, elapsed: float | None = None) -> str:
    """A short human-readable account of a certificate."""
    lines = [
        f"bound B = {fmt_directed(cert.bound, 5, 'up')}  ({cert.bound_kind}, "
        f"δ = {fmt(cert.delta, 3)}, N = {cert.n_envs}, m = {cert.m})",
        f"empirical cost {fmt(cert.emp_cost, 5)}   KL(q‖q0) {fmt(cert.kl, 5)}   "
        f"effective policies 1/Σq² {fmt(cert.effective_policies, 4)}",
    ]
    if cert.costs_binary and not cert.vacuous:
        lines.append(f"guaranteed success rate ≥ {percent_floor(1 - cert.bound)}")
    others = ", ".join(
        f"{k.removeprefix('pac-bayes-')} {fmt_directed(v['bound'], 5, 'up')}"
        for k, v in cert.bounds.items()
    )
    lines.append(f"all bounds at q: {others}")
    families = cert.diagnostics.get("families")
    if families and len(families.get("optima", {})) > 1:
        found = ", ".join(
            f"{name} {fmt_directed(o['bound'], 5, 'up')}" for name, o in families["optima"].items()
        )
        lines.append(
            f"each family's own optimum (δ/{len(families['resolved'])} each): {found}; "
            f"certified: {families['certified_family']}"
        )
    if cert.occam is not None:
        o = cert.occam
        covered = "occam" in cert.delta_split
        lines.append(
            f"best single policy (Occam, {o['role']}): {o['policy_name']} "
            f"bound {fmt_directed(o['bound'], 5, 'up')}"
            + ("" if covered else " (not covered by this certificate: --family pac-bayes,occam)")
        )
    weights = sorted(enumerate(cert.q), key=lambda t: -t[1])[:5]
    top = ", ".join(f"{cert.policy_names[i]}: {w:.3f}" for i, w in weights if w > 0)
    lines.append(f"top policies: {top}")
    lines += _deployment_lines(cert.deployment or {})
    if cert.validation:
        v = cert.validation
        lines.append(
            f"held-out cost {fmt(v['emp_cost'], 5)} on {v['n_test']} envs "
            f"[{fmt_directed(v['lower'], 4, 'down')}, {fmt_directed(v['upper'], 4, 'up')}]"
            + ("" if v["consistent"] else "  INCONSISTENT with the bound")
        )
    solver = cert.solver
    runtime = "" if elapsed is None else f" in {elapsed * 1e3:.0f} ms"
    lines.append(f"solver {solver['name']} ({solver['status']}){runtime}")
    for warning in cert.diagnostics.get("warnings", []):
        lines.append(f"warning: {warning}")
    lines.append(cert.guarantee)
    return "\n".join(lines)


def _deployment_lines(dep: dict) -> list[str]:
    """How to deploy, in two or three lines (the certificate's ``deployment`` entry)."""
    if dep.get("mode") == "single":
        return [f"deploy: policy {dep['policy_name']!r} every time (B covers it)"]
    if dep.get("mode") != "mixture":
        return []
    best = dep["best_single"]
    lines = [
        "deploy: draw a policy from q for each deployment (B; `pac-certify sample CERT`), or "
        f"always {best['policy_name']!r} (its own bound {fmt_directed(best['bound'], 5, 'up')} "
        "on the same event, no extra δ)"
    ]
    if dep.get("warning"):
        lines.append(f"note: {dep['warning']}")
    return lines
