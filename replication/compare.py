"""The paper's learner against the baselines and exact optima, on common eave paths.

All policies are scored by :func:`replication.baselines.score` on the same P eave paths (common
random numbers), drawn from ``SeedSequence(seed).spawn(3)[2]`` (children 0 and 1 of a root
seed are a training run's own streams, :func:`replication.train.seed_streams`).

**Learners** (:class:`Learner`). ``q_learning`` is Algorithm 1 with the run config as given.
``q_time_aware`` adds the slot index to the state (D10). ``q_secrecy_weighted`` weights R_sec by
``w`` in Eq. (17) next to the unchanged shaping terms (by default ``w`` is
:func:`matched_secrecy_weight`: the largest w R_sec equals the largest ζ/d_u). It is expressed
with the existing config fields, without touching the kernel: Q-learning (Eq. (15)), ξ-greedy
(Eq. (18)) and the greedy policy (Eq. (14)) are equivariant under scaling every reward and q0 by
the same positive factor, so ``w R_sec + r_au + r_f`` is learned exactly as
``R_sec + (r_au + r_f) / w``, i.e. with r_pen, r_f, ζ, η and q0 divided by w
(:func:`secrecy_weighted`). The Q-table comes out divided by w; trajectories are the same.
``q_time_aware_secrecy_weighted`` combines both changes.

**Exact columns.** ``exact_avg_secrecy_rate`` / ``exact_landing_rate`` are expectations over the
eave's walk without path sampling (:func:`replication.baselines.policy_expectation` and
:func:`~replication.baselines.trajectory_expectation`; per-seed means for learners); the
clairvoyant optimum has none (NaN).

**Intervals.** ``ci_low`` / ``ci_high`` are 95 % bootstrap intervals of the mean
(:func:`replication.analysis.bootstrap_ci`: ``scipy.stats.bootstrap``, BCa): over paths for the
baselines and for a learner trained with one seed; over the per-seed means (each over the same P
paths) for a learner trained with several seeds, so that the interval reflects the spread
between training runs (with few seeds, a rough one).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
from . import baselines as B
from .analysis import bootstrap_ci
from .config import ConfigError, RunConfig
from .mdp import Tables, build_tables, sample_eave_paths
from .train import rollout, train

BASELINES = ("straight_line", "fly_hover_fly", "open_loop_optimum", "online_optimum",
             "clairvoyant_optimum")
TABLE_COLUMNS = ("policy", "avg_secrecy_rate", "ci_low", "ci_high", "landing_rate",
                 "mean_landing_step", "gap_closed", "exact_avg_secrecy_rate",
                 "exact_landing_rate", "n_seeds", "n_paths")


@dataclass(frozen=True)
class Learner:
    """A Q-learning variant: Algorithm 1 with the run config changed as below."""

    name: str
    time_aware: bool = False
    """Slot index in the state (D10)."""
    secrecy_weight: float | None = 1.0
    """Weight w of R_sec in Eq. (17), realised by :func:`secrecy_weighted`; ``None``: the
    config-dependent :func:`matched_secrecy_weight`."""


LEARNERS: dict[str, Learner] = {
    "q_learning": Learner("q_learning"),
    "q_time_aware": Learner("q_time_aware", time_aware=True),
    "q_secrecy_weighted": Learner("q_secrecy_weighted", secrecy_weight=None),
    "q_time_aware_secrecy_weighted": Learner("q_time_aware_secrecy_weighted", time_aware=True,
                                             secrecy_weight=None),
}


def matched_secrecy_weight(cfg: RunConfig) -> float:
    """w = (ζ / H) / max R_sec: the weight that makes the largest secrecy reward w R_sec (Eq. (7))
    equal to the largest GU-distance reward ζ/d_u of Eq. (16) (directly above the GU, d_u = H),
    so that neither term swamps the other; 1 if that is below 1 (e.g. ζ = 0).

    Measured at the calibrated defaults (ζ = 2250, w ≈ 116), with 200,000 episodes the
    time-aware learner lands on 99 % of paths at w = 100, 82 % at w = 300 and 32 % at w = 1000,
    while w <= 30 leaves R_sec without influence; the time-free learner never lands for w >= 30.
    """
    top = float(build_tables(cfg).secrecy.max())
    w = cfg.reward.zeta / cfg.scenario.altitude_m / top if top > 0 else 1.0
    return max(1.0, w)


def secrecy_weighted(cfg: RunConfig, weight: float) -> RunConfig:
    """cfg whose Algorithm 1 learns the reward ``w R_sec + r_au + r_f`` of Eqs. (16)-(17).

    Implemented as r_pen, r_f, ζ, η and q0 divided by w (scale equivariance of Eqs. (14),
    (15), (18); see the module docstring). ``weight = 1`` returns cfg unchanged.
    """
    if not weight > 0:
        raise ConfigError(f"secrecy weight must be positive, got {weight}")
    if weight == 1.0:
        return cfg
    r, lc = cfg.reward, cfg.learning
    return cfg.replace(
        reward={"r_pen": r.r_pen / weight, "r_f": r.r_f / weight, "zeta": r.zeta / weight,
                "eta": r.eta / weight},
        learning={"q0": lc.q0 / weight})


def learner_config(cfg: RunConfig, learner: Learner, episodes: int | None = None,
                   seed: int | None = None) -> RunConfig:
    """The run config of one training run of ``learner`` (no periodic evaluations)."""
    learning: dict = {"time_aware": learner.time_aware}
    if episodes is not None:
        learning["episodes"] = int(episodes)
    experiment: dict = {"eval_every": 0, "run": learner.name}
    if seed is not None:
        experiment["seed"] = int(seed)
    w = learner.secrecy_weight
    return secrecy_weighted(cfg.replace(learning=learning, experiment=experiment),
                            matched_secrecy_weight(cfg) if w is None else w)


def train_learner(cfg: RunConfig, learner: Learner, episodes: int | None = None,
                  seed: int | None = None, progress: bool = False) -> np.ndarray:
    """Train one run of ``learner`` (:func:`replication.train.train`); returns its Q-table,
    (1, U, E, 5) or (N-1, U, E, 5) when time-aware."""
    return train(learner_config(cfg, learner, episodes, seed), progress=progress,
                 keep_summary=False).q


def learner_trajectories(cfg: RunConfig, learner: Learner, q: np.ndarray,
                         eave_paths: np.ndarray) -> np.ndarray:
    """(P, N) greedy trajectories (Eq. (14), ties per D12) of a trained Q-table along eave
    paths (P, N), by :func:`replication.train.rollout`."""
    lc = learner_config(cfg, learner)
    return rollout(lc, build_tables(lc), q, eave_paths).uav.astype(np.int64)


def training_seeds(cfg: RunConfig, seeds: int | Sequence[int]) -> list[int]:
    """``seeds`` as a list: an int K means cfg.experiment.seed + 0..K-1."""
    if isinstance(seeds, (int, np.integer)):
        if seeds < 1:
            raise ConfigError(f"need at least one training seed, got {seeds}")
        return [cfg.experiment.seed + k for k in range(int(seeds))]
    out = [int(s) for s in seeds]
    if not out or min(out) < 0:
        raise ConfigError(f"training seeds must be a non-empty list of integers >= 0, got {out}")
    return out


def comparison_paths(tables: Tables, n_paths: int, seed: int) -> np.ndarray:
    """(n_paths, N) common eave paths of a comparison (see the module docstring)."""
    if n_paths < 1:
        raise ConfigError(f"need at least one eave path, got {n_paths}")
    if seed < 0:
        raise ConfigError(f"seed must be >= 0, got {seed}")
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[2])
    return sample_eave_paths(tables, n_paths, rng)


@dataclass
class Comparison:
    """Everything :func:`run_comparison` computed; ``table`` is what :func:`compare` returns."""

    tables: Tables
    paths: np.ndarray  #: (P, N) common eave paths
    trajectories: dict[str, np.ndarray]  #: name -> (K, P, N) UAV trajectories (K = 1: baselines)
    scores: dict[str, list[B.Score]]  #: name -> one Score per training seed (one for baselines)
    exact: dict[str, list[tuple[float, float]]]  #: name -> per seed (E[Eq. (8)], P(9b))
    online: B.OnlinePlan
    table: pd.DataFrame
    seeds: list[int] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)  #: seconds per policy


def summarize(scores: Mapping[str, Sequence[B.Score]], seed: int = 0,
              n_resamples: int = 9999,
              exact: Mapping[str, Sequence[tuple[float, float]]] | None = None) -> pd.DataFrame:
    """One row per policy (columns :data:`TABLE_COLUMNS`) from per-seed scores.

    ``gap_closed = (policy - straight_line) / (online_optimum - straight_line)`` (sampled means,
    common paths) when both reference rows are present. ``seed`` seeds every row's bootstrap.
    ``exact[name]`` holds per-seed exact expectations (E[Eq. (8)], P(landed)) over the eave's
    walk, no path sampling (NaN if absent: the clairvoyant optimum has none in closed form).
    """
    exact = exact or {}
    rows = []
    for name, per_seed in scores.items():
        sec = np.stack([s.avg_secrecy for s in per_seed])  # (K, P)
        landed = np.stack([s.landed for s in per_seed])
        slot = np.stack([s.landing_slot for s in per_seed])
        sample = sec[0] if len(per_seed) == 1 else sec.mean(axis=1)
        _, lo, hi = bootstrap_ci(sample, n_resamples=n_resamples, seed=seed)
        ex = np.array(exact.get(name, [(np.nan, np.nan)]), dtype=float).reshape(-1, 2)
        rows.append({
            "exact_avg_secrecy_rate": float(ex[:, 0].mean()),
            "exact_landing_rate": float(ex[:, 1].mean()),
            "policy": name, "avg_secrecy_rate": float(sec.mean()), "ci_low": lo, "ci_high": hi,
            "landing_rate": float(landed.mean()),
            "mean_landing_step": float(slot[landed].mean()) if landed.any() else float("nan"),
            "n_seeds": len(per_seed), "n_paths": sec.shape[1]})
    df = pd.DataFrame(rows, columns=[c for c in TABLE_COLUMNS if c != "gap_closed"])
    ref = df.set_index("policy")["avg_secrecy_rate"]
    if {"straight_line", "online_optimum"} <= set(ref.index):
        span = ref["online_optimum"] - ref["straight_line"]
        df["gap_closed"] = (df["avg_secrecy_rate"] - ref["straight_line"]) / span
    else:
        df["gap_closed"] = np.nan
    return df[list(TABLE_COLUMNS)]


def resolve_learners(learners: Iterable[str | Learner]) -> list[Learner]:
    """Names of :data:`LEARNERS` or :class:`Learner` objects -> list of Learner."""
    out = []
    for item in learners:
        if isinstance(item, Learner):
            out.append(item)
        elif item in LEARNERS:
            out.append(LEARNERS[item])
        else:
            raise ConfigError(f"unknown learner '{item}' (choose from {', '.join(LEARNERS)})")
    return out


def run_comparison(cfg: RunConfig, n_paths: int = 1000, seed: int = 0,
                   learners: Iterable[str | Learner] = tuple(LEARNERS),
                   episodes: int | None = None, seeds: int | Sequence[int] = 1,
                   q_tables: Mapping[str, Sequence[np.ndarray]] | None = None,
                   n_resamples: int = 9999, progress: bool = False) -> Comparison:
    """Score the baselines of :mod:`replication.baselines` and the ``learners`` on n_paths
    common eave paths.

    Each learner is trained once per seed in ``seeds`` (:func:`training_seeds`) for
    ``episodes`` episodes (default ``cfg.learning.episodes``), unless its Q-tables are given in
    ``q_tables[name]`` (one per seed, e.g. from stored full-scale runs).
    """
    learners = resolve_learners(learners)
    seed_list = training_seeds(cfg, seeds)
    q_tables = dict(q_tables or {})
    tables = build_tables(cfg)
    paths = comparison_paths(tables, n_paths, seed)
    trajectories: dict[str, np.ndarray] = {}
    exact: dict[str, list[tuple[float, float]]] = {}
    timings: dict[str, float] = {}

    def timed(name, fn):
        t0 = time.perf_counter()
        out = fn()
        timings[name] = time.perf_counter() - t0
        return out

    p = len(paths)
    trajectories["straight_line"] = timed("straight_line", lambda: B.straight_line(tables, p))
    trajectories["fly_hover_fly"] = timed("fly_hover_fly", lambda: B.fly_hover_fly(tables, p))
    trajectories["open_loop_optimum"] = timed("open_loop_optimum",
                                              lambda: B.open_loop_optimum(tables, p))
    online = timed("online_optimum_plan", lambda: B.online_optimum(tables))
    trajectories["online_optimum"] = timed(
        "online_optimum", lambda: B.rollout_policy(tables, online.policy, paths))
    trajectories["clairvoyant_optimum"] = timed(
        "clairvoyant_optimum", lambda: B.clairvoyant_optimum(tables, paths)[0])
    for name in BASELINES:
        trajectories[name] = trajectories[name][None]
    for name in ("straight_line", "fly_hover_fly", "open_loop_optimum"):
        exact[name] = [(B.trajectory_expectation(tables, trajectories[name][0, 0]), 1.0)]
    exact["online_optimum"] = [B.policy_expectation(tables, online.policy)]
    for lr in learners:
        t0 = time.perf_counter()
        qs = q_tables.get(lr.name)
        if qs is None:
            qs = [train_learner(cfg, lr, episodes, s, progress=progress) for s in seed_list]
        trajectories[lr.name] = np.stack([learner_trajectories(cfg, lr, q, paths) for q in qs])
        exact[lr.name] = [B.policy_expectation(tables, B.greedy_policy(q)) for q in qs]
        timings[lr.name] = time.perf_counter() - t0
    scores = {name: [B.score(tables, tr, paths) for tr in trs]
              for name, trs in trajectories.items()}
    table = summarize(scores, seed, n_resamples, exact)
    return Comparison(tables=tables, paths=paths, trajectories=trajectories, scores=scores,
                      exact=exact, online=online, table=table, seeds=seed_list, timings=timings)


def compare(cfg: RunConfig, n_paths: int = 1000, seed: int = 0,
            learners: Iterable[str | Learner] = tuple(LEARNERS), episodes: int | None = None,
            seeds: int | Sequence[int] = 1, **kwargs) -> pd.DataFrame:
    """The comparison table of :func:`run_comparison` (one row per policy, columns
    :data:`TABLE_COLUMNS`): Eq. (8) average secrecy rate with its 95 % bootstrap interval,
    landing rate (9b), mean landing slot, and the gap to the online optimum closed."""
    return run_comparison(cfg, n_paths, seed, learners, episodes, seeds, **kwargs).table
