"""The paper's mug-grasping example (§V-B): a generative-model prior certified on real mugs.

A Franka Panda hand grasps mugs seen by an overhead depth camera (PyBullet) and must lift them
10 cm and hold them 2 s. The policy is the paper's: a convolutional network of the 128×128 depth
image and a latent z ∈ R¹⁰, its weights learned on generated hollow cylinders only and frozen
(``simulators.grasp.network``; their SHA-256 is in the certificate). The generative model D_gen
makes hollow cylinders; ES (algorithm A) trains one Gaussian over z on each of m synthetic
cylinder datasets, starting at the untrained latent prior's mean z = 0 with σ = 0.5; those m
Gaussians are the prior policies, frozen before any real mug is drawn. The "real" environments
are the shipped procedural mugs (500 by default). The posterior is a mixture of the Gaussian
priors, certified with the sampled PAC-Bayes bound (confidence 1 − δ − δ′), next to the
data-splitting baseline of Veer et al. 2020 and the failure rate on held-out mugs.

    python examples/grasp_generative_prior.py --preset smoke --out runs/grasp-smoke
    python examples/grasp_generative_prior.py --preset demo --out runs/grasp-demo      # ≤ 10 min
    python examples/grasp_generative_prior.py --preset laptop --out runs/grasp-laptop  # ≤ 45 min

is the same as ``pac-certify run --task grasp --preset laptop --out runs/grasp-laptop`` (which also
renders certificate.html / .md). Re-running the same command resumes an interrupted run. Needs the
``sim`` extra (pybullet, trimesh); the report picture needs ``report`` (matplotlib).
"""

from __future__ import annotations

import argparse
import sys
import time
from decimal import ROUND_CEILING, ROUND_FLOOR, Decimal

import simulators
from pac_certify import InvalidInputError, experiment_config, run_experiment


def up(x: float, decimals: int = 4) -> str:
    """An upper bound for print: rounded up, never down."""
    return f"{Decimal(repr(x)).quantize(Decimal(1).scaleb(-decimals), ROUND_CEILING):f}"


def down(x: float, decimals: int = 4) -> str:
    """A confidence level for print: rounded down."""
    return f"{Decimal(repr(x)).quantize(Decimal(1).scaleb(-decimals), ROUND_FLOOR):f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="smoke", help="smoke, demo, laptop, paper")
    parser.add_argument("--out", required=True, help="run folder (created, or resumed)")
    parser.add_argument("--backend", default="process", help="serial, process or dask")
    parser.add_argument("--workers", type=int, default=0, help="worker processes (0: all cores)")
    args = parser.parse_args(argv)

    config = experiment_config(
        "grasp",
        preset=args.preset,
        execution={"backend": args.backend, "workers": args.workers},
        resolve=simulators.resolve_task,
    )
    start = time.perf_counter()
    result = run_experiment(config, args.out, resolve=simulators.resolve_task)
    elapsed = time.perf_counter() - start

    cert = result.certificate
    split = cert.delta_split
    print(f"\ncertificate ({args.out}/certificate.json)")
    print(f"  {cert.guarantee}")
    print(
        f"  bound B = {up(cert.bound)} with probability ≥ {down(1 - cert.delta)} "
        f"(δ = {split['pac-bayes']:g} PAC-Bayes + δ′ = {split['sample-convergence']:g} "
        f"sample convergence over {cert.sampled['n_samples']} posterior draws)"
    )
    print(
        f"  N = {cert.n_envs} real mugs, m = {cert.m} Gaussian prior policies; "
        f"empirical cost {cert.emp_cost:.4f} (estimated), KL(q‖q0) = {cert.kl:.4f}"
    )
    print(f"  posterior weights q = [{', '.join(f'{w:.3f}' for w in cert.q)}]")
    network = cert.provenance.get("task_fingerprint", {}).get("grasp_network_sha256", "?")
    print(f"  grasp network weights sha256 {network}")

    base = cert.comparisons.get("data_splitting")
    if base:
        print("\ndata-splitting baseline (Veer et al. 2020), same N real mugs")
        print(
            f"  priors trained by ES on {base['n_envs_prior']} real mugs, bound on the other "
            f"{base['n_envs_bound']}: B = {up(base['bound'])}, held-out failure rate "
            f"{base['held_out_cost']:.4f}"
        )

    val = cert.validation
    if val:
        print(f"\nheld-out validation ({val['n_test']} fresh mugs, never used for the bound)")
        print(
            f"  failure rate {val['emp_cost']:.4f} (interval [{val['lower']:.3f}, "
            f"{val['upper']:.3f}]; {'consistent' if val['consistent'] else 'INCONSISTENT'} "
            "with the bound)"
        )
        priors = ", ".join(f"{c:.3f}" for c in result.prior_test_costs)
        print(
            f"  each prior policy: {priors}; the latent prior's mean z = 0: "
            f"{result.initial_test_cost:.3f}"
        )

    rate = result.rollouts_per_s
    print(
        f"\n{elapsed:.0f} s, {result.n_rollouts_computed:,} rollouts computed"
        + (f" ({rate:.1f}/s)" if rate else "")
        + (f"; pictures: {', '.join(result.figures)}" if result.figures else "")
    )
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except InvalidInputError as err:  # bad input: one line, exit 2 (as the CLI does)
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
