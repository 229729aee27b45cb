"""A base network for algorithm A's warm start: imitation of a privileged planner on D_gen only.

Everything here sees generated environments only (``sample_environment`` with the generator's
N_O and fixed seeds), never the real distribution D.

- **Planner** (privileged: it knows the obstacles the network can only see in the image), one
  of two (``planner``). ``"search"`` (the shipped networks', ``planner.plan_values``): a
  depth-first search over primitive sequences ranks each of the 25 first primitives by the
  widest safety margin (obstacles grown by 0.2 … 1.2 m) at which some sequence starting with it
  reaches the horizon, then by how far it gets without a margin. ``"rollout"``: it flies each
  primitive and then follows the current policy to the end of the episode, and ranks them by
  how far the drone gets (one step of rollout-based policy improvement; weak where the current
  policy is: with it, the networks trained on dense generators were the worse ones). The
  *good* primitives of a state are those ranked first.
- **DAgger** (Ross et al. 2011): the states come from rolling out the current network policy,
  so it is trained on the states it actually reaches; the dataset grows by one round of
  rollouts per iteration.
- **Learning**: the network (``policy``, the original architecture with the fixed DepthFilter
  added) is fitted, with Adam in numpy (BLAS float64) from a seeded initialisation, by
  cross-entropy of the softmax of score/T against the set of good primitives (``target =
  "set"``: −log of the probability the policy gives to any good one; ``"label"``: the good one
  the current policy scores highest). With ``validation_envs`` the network kept is the one
  with the lowest cost on that many further D_gen environments (their own seeds), checked
  after every epoch: early stopping on generated data.

A run is a deterministic function of its arguments on one machine (numpy's BLAS threads pinned
to 1 give the same sums).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pac_certify.errors import InvalidInputError

from .envs import build_scenes, parse_environment, sample_environment
from .episode import LIBRARY, run_rollouts
from .planner import plan_values
from .policy import C1B, C1W, C2B, C2W, F1B, F1W, F2B, F2W, N_PARAMS, filter_scores
from .world import HORIZON

__all__ = ["ImitationConfig", "label_states", "train_base_network"]


TARGETS = ("set", "label")
LR_SCHEDULES = ("constant", "cosine")
PLANNERS = ("rollout", "search")


@dataclass(frozen=True)
class ImitationConfig:
    """The recipe of a base network (stored with it). ``envs_per_round`` environments of
    D_gen(``n_obstacles``) per DAgger round, ``epochs`` passes over the aggregated states per
    round, Adam steps ``learning_rate`` on minibatches of ``batch`` (``lr_schedule =
    "cosine"``: the step decays from ``learning_rate`` towards 0 along each round's epochs,
    restarting every round), softmax temperature ``temperature`` (score units: metres of
    depth), ``target``, ``validation_envs`` and ``planner`` as in the module docstring."""

    n_obstacles: int = 30
    seed: int = 0
    envs_per_round: int = 200
    rounds: int = 4
    epochs: int = 30
    batch: int = 64
    learning_rate: float = 1e-3
    temperature: float = 20.0
    target: str = "set"
    validation_envs: int = 0
    lr_schedule: str = "constant"
    planner: str = "rollout"

    def __post_init__(self) -> None:
        for name, choices in (
            ("target", TARGETS), ("lr_schedule", LR_SCHEDULES), ("planner", PLANNERS)
        ):  # fmt: skip
            if getattr(self, name) not in choices:
                raise InvalidInputError(
                    f"{name} must be one of {choices}, got {getattr(self, name)!r}"
                )


def _prim_to_index(prim: np.ndarray) -> np.ndarray:
    """Score index k = 5r + c of a primitive (prim = |r − 4| + 5c)."""
    c = prim // 5
    r = 4 - prim % 5
    return 5 * r + c


def _progress(step: np.ndarray, way: np.ndarray) -> np.ndarray:
    """How far an episode got: waypoints flown before the first contact (all if none)."""
    n_way = LIBRARY.n_waypoints
    return np.where(step < 0, HORIZON * n_way, step * n_way + way)


def label_states(theta, scene, env_idx, positions, steps):
    """Planner values (n, 25) of states (env, position, step) under policy θ: how far the
    episode gets (``_progress``) flying each primitive first, then θ; and the depth image
    (n, 50, 50) the drone sees there."""
    n = len(env_idx)
    rep_env = np.repeat(env_idx, 25)
    rep_pos = np.repeat(positions, 25, axis=0)
    rep_step = np.repeat(steps, 25)
    forced = np.tile(np.arange(25), n)
    out = run_rollouts(theta[None], np.zeros(len(rep_env), np.int64), rep_env, scene,
                       starts=rep_pos, first_step=rep_step, forced=forced,
                       record_depth=True)  # fmt: skip
    value = _progress(out["step"], out["waypoint"]).reshape(n, 25)  # by primitive
    return value, out["first_depth"][::25]


def _views(scene, env_idx, positions) -> np.ndarray:
    """The depth images (n, 50, 50) the level drone sees at ``positions`` (the image depends on
    the position only): the first image of a one-step rollout from each."""
    n = len(env_idx)
    out = run_rollouts(np.zeros((1, N_PARAMS)), np.zeros(n, np.int64), env_idx, scene,
                       horizon=1, starts=positions, record_depth=True)  # fmt: skip
    return out["first_depth"]


def _forward(theta, x, f):
    """Batched forward pass (B, 50, 50) → scores and the cache for backprop."""
    w1 = theta[C1W:C1B].reshape(2, 4, 4)
    b1 = theta[C1B:C2W]
    w2 = theta[C2W:C2B].reshape(2, 2, 2)
    b2 = theta[C2B]
    fw1 = theta[F1W:F1B].reshape(25, 529)
    fb1 = theta[F1B:F2W]
    fw2 = theta[F2W:F2B].reshape(25, 25)
    fb2 = theta[F2B:N_PARAMS]
    win = np.lib.stride_tricks.sliding_window_view(x, (4, 4), axis=(1, 2))[:, ::2, ::2]
    a1 = np.einsum("bijkl,ckl->bcij", win, w1) + b1[None, :, None, None]
    h1 = np.where(a1 > 0, a1, np.expm1(np.minimum(a1, 0)))
    win2 = np.lib.stride_tricks.sliding_window_view(h1, (2, 2), axis=(2, 3))
    a2 = np.einsum("bcijkl,ckl->bij", win2, w2) + b2
    h2 = np.where(a2 > 0, a2, np.expm1(np.minimum(a2, 0))).reshape(len(x), 529)
    a3 = h2 @ fw1.T + fb1
    h3 = np.where(a3 > 0, a3, np.expm1(np.minimum(a3, 0)))
    a4 = h3 @ fw2.T + fb2
    th = np.tanh(a4)
    scores = 1000.0 * th + f
    return scores, (x, win, a1, h1, win2, a2, h2, a3, h3, th)


def _backward(theta, cache, dscores):
    x, win, a1, h1, win2, a2, h2, a3, h3, th = cache
    w2 = theta[C2W:C2B].reshape(2, 2, 2)
    fw1 = theta[F1W:F1B].reshape(25, 529)
    fw2 = theta[F2W:F2B].reshape(25, 25)
    g = np.zeros(N_PARAMS)
    da4 = dscores * 1000.0 * (1.0 - th * th)
    g[F2W:F2B] = (da4.T @ h3).ravel()
    g[F2B:N_PARAMS] = da4.sum(0)
    da3 = (da4 @ fw2) * np.where(a3 > 0, 1.0, np.exp(np.minimum(a3, 0)))
    g[F1W:F1B] = (da3.T @ h2).ravel()
    g[F1B:F2W] = da3.sum(0)
    flat2 = a2.reshape(len(x), 529)
    da2 = ((da3 @ fw1) * np.where(flat2 > 0, 1.0, np.exp(np.minimum(flat2, 0)))).reshape(a2.shape)
    g[C2W:C2B] = np.einsum("bij,bcijkl->ckl", da2, win2).ravel()
    g[C2B] = da2.sum()
    dh1 = np.zeros_like(h1)
    for a in range(2):
        for b in range(2):
            dh1[:, :, a : a + 23, b : b + 23] += da2[:, None] * w2[None, :, a, b, None, None]
    da1 = dh1 * np.where(a1 > 0, 1.0, np.exp(np.minimum(a1, 0)))
    g[C1W:C1B] = np.einsum("bcij,bijkl->ckl", da1, win).ravel()
    g[C1B:C2W] = da1.sum(axis=(0, 2, 3))
    return g


def _init(rng: np.random.Generator) -> np.ndarray:
    theta = np.zeros(N_PARAMS)
    theta[C1W:C1B] = rng.normal(0, 0.01, C1B - C1W)  # raw depth input (metres, sky ≈ 999)
    theta[C2W:C2B] = rng.normal(0, 0.5, C2B - C2W)
    theta[F1W:F1B] = rng.normal(0, 1.0 / math.sqrt(529), F1B - F1W)
    theta[F2W:F2B] = rng.normal(0, 0.01, F2B - F2W)
    return theta


#: score index k = 5r + c → primitive |r − 4| + 5c (``policy.score_to_primitive``)
_PRIM_OF_INDEX = np.array([abs(k // 5 - 4) + 5 * (k % 5) for k in range(25)])


def _envs(config: ImitationConfig, key: int, count: int):
    specs = [
        sample_environment(
            np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(key, i))),
            config.n_obstacles,
        )
        for i in range(count)
    ]
    return build_scenes([parse_environment(spec) for spec in specs])


def _cost(theta: np.ndarray, scene) -> float:
    """Mean cost 1 − k/K of θ on the environments of ``scene``."""
    n = scene.n_envs
    out = run_rollouts(theta[None], np.zeros(n, np.int64), np.arange(n), scene)
    return float((1.0 - np.where(out["step"] < 0, HORIZON, out["step"]) / HORIZON).mean())


def _softmax(scores: np.ndarray, temperature: float) -> np.ndarray:
    z = scores / temperature
    z = z - z.max(axis=1, keepdims=True)
    p = np.exp(z)
    return p / p.sum(axis=1, keepdims=True)


def _loss_gradient(scores, good, temperature) -> tuple[float, np.ndarray]:
    """−mean log P(good) under softmax(score/T) and its gradient with respect to the scores;
    ``good`` (B, 25) marks the targets (one per row for ``target = "label"``)."""
    p = _softmax(scores, temperature)
    mass = (p * good).sum(axis=1, keepdims=True)
    grad = (p - p * good / mass) / (temperature * len(scores))
    return float(-np.log(mass).mean()), grad


_VALIDATION_KEY = 0x7A11D  # spawn key of the validation environments (not a training round)


def train_base_network(config: ImitationConfig, log=print) -> tuple[np.ndarray, dict]:
    """DAgger on D_gen(config.n_obstacles); returns θ and a record of what was done."""
    rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(0xB45E,)))
    theta = np.zeros(N_PARAMS)  # round 0: the DepthFilter policy collects the first states
    validation = _envs(config, _VALIDATION_KEY, config.validation_envs)
    best = (_cost(theta, validation), theta, "filter") if config.validation_envs else None
    xs, fs, goods = [], [], []
    adam_m = np.zeros(N_PARAMS)
    adam_v = np.zeros(N_PARAMS)
    t_adam = 0
    history = []
    for rnd in range(config.rounds):
        scene = _envs(config, rnd, config.envs_per_round)
        n = scene.n_envs
        out = run_rollouts(theta[None], np.zeros(n, np.int64), np.arange(n), scene)
        reached = np.where(out["step"] < 0, HORIZON - 1, out["step"])
        env_idx = np.concatenate([np.full(k + 1, e) for e, k in enumerate(reached)])
        step_idx = np.concatenate([np.arange(k + 1) for k in reached])
        pos = out["positions"][env_idx, step_idx]
        if config.planner == "search":
            value, depth = plan_values(scene, env_idx, pos, step_idx), _views(scene, env_idx, pos)
        else:
            value, depth = label_states(theta, scene, env_idx, pos, step_idx)
        f = np.empty((len(depth), 25))
        for i in range(len(depth)):
            filter_scores(depth[i], f[i])
        good = value[:, _PRIM_OF_INDEX] == value.max(axis=1, keepdims=True)  # by score index
        if config.target == "label":  # the good primitive the current policy prefers
            cur, _ = _forward(theta, depth, f)
            label = np.argmax(np.where(good, cur, -np.inf), axis=1)
            good = np.zeros_like(good)
            good[np.arange(len(label)), label] = True
        cost = 1.0 - np.where(out["step"] < 0, HORIZON, out["step"]) / HORIZON
        row = {"round": rnd, "policy_cost_on_dgen": float(cost.mean()), "states": len(depth)}
        history.append(row)
        log(f"round {rnd}: policy cost on D_gen {cost.mean():.3f}, {len(depth)} states")
        xs.append(depth)
        fs.append(f)
        goods.append(good.astype(np.float64))
        if rnd == 0:
            theta = _init(rng)
        x, fa, g = np.concatenate(xs), np.concatenate(fs), np.concatenate(goods)
        for epoch in range(config.epochs):
            rate = config.learning_rate
            if config.lr_schedule == "cosine":  # from the full rate down, again every round
                rate *= 0.5 * (1.0 + math.cos(math.pi * epoch / config.epochs))
            order = rng.permutation(len(x))
            for start in range(0, len(x), config.batch):
                b = order[start : start + config.batch]
                scores, cache = _forward(theta, x[b], fa[b])
                _, dscores = _loss_gradient(scores, g[b], config.temperature)
                grad = _backward(theta, cache, dscores)
                t_adam += 1
                adam_m = 0.9 * adam_m + 0.1 * grad
                adam_v = 0.999 * adam_v + 0.001 * grad * grad
                step = (adam_m / (1 - 0.9**t_adam)) / (np.sqrt(adam_v / (1 - 0.999**t_adam)) + 1e-8)
                theta = theta - rate * step
            if best is not None:
                held = _cost(theta, validation)
                if held < best[0]:
                    best = (held, theta, f"round {rnd}, epoch {epoch}")
        scores, _ = _forward(theta, x, fa)
        loss, _ = _loss_gradient(scores, g, config.temperature)
        acc = float(g[np.arange(len(g)), scores.argmax(1)].mean())
        row.update(train_loss=loss, train_accuracy=acc)
        if best is not None:
            row["validation_cost"] = _cost(theta, validation)
        log(
            f"  trained on {len(x)} states: loss {loss:.3f}, a good primitive first {acc:.3f}"
            + (f", validation cost {row['validation_cost']:.3f}" if best is not None else "")
        )
    record: dict = {"history": history}
    if best is not None:
        theta = best[1]
        record.update(validation_cost=best[0], selected=best[2])
        log(f"kept {best[2]}: validation cost {best[0]:.3f}")
    return theta, record
