"""Training runs: the one chunk driver of the kernels, the paper's run, a variant's run, rollouts.

:func:`drive` advances a :class:`TrainState` chunk by chunk with the training kernel of one
:class:`~replication.learning.kernel.Structure`, never across a stop (an evaluation point); every
training loop of the package runs through it: :func:`train` (Algorithm 1 as the run config gives
it, with greedy evaluations at a fixed cadence), :func:`train_variant` (a learner of the ablation)
and the exact replay of a dataset (:func:`replication.io.dataset.replay.replay`).

One root seed per run: ``SeedSequence(cfg.experiment.seed)`` spawns two children, one for the
training generator (ξ-greedy draws and the eavesdropper's walk) and one for the fixed set of
evaluation eave paths. Every consumer of episode data (summary tables, MCAP logging, progress
bars) receives whole chunks through ``on_chunk`` / ``on_eval`` callbacks: nothing runs per step in
Python.

Names: ``n_decisions`` is the number of decisions (Q updates) of an episode; datasets and
summary DataFrames store it in the column ``steps`` (:data:`SUMMARY_FIELDS`,
:meth:`EpisodeChunk.summary`: the one place the two names meet).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields
from typing import Callable, Iterable, NamedTuple

import numba
import numpy as np
import pandas as pd
from tqdm import tqdm

from replication.config import RunConfig
from replication.learning.kernel import (Episodes, Kernels, Params, Rollouts, Structure, compiled,
                                         eave_walk)
from replication.learning.pcg import check_generator
from replication.learning.qrow import visit_dtype
from replication.learning.variant import PAPER, Variant
from replication.model.mdp import N_ACTIONS, Tables, build_tables, sample_eave_paths

#: Columns of the per-episode summary table, from the kernel to the DataFrame (``steps``: the
#: chunk's ``n_decisions``).
SUMMARY_FIELDS = ("episode", "xi", "episode_return", "avg_secrecy_rate", "landed", "landing_slot",
                  "steps")


@dataclass
class EpisodeChunk:
    """Per-episode outputs of one kernel call; step arrays are (n, N) in slot order (D6), or
    (0, N) for a chunk trained without recording them.

    Fields are those of :class:`replication.learning.kernel.Episodes`; ``uav`` / ``eave`` hold
    grid point indices (see :mod:`replication.model.mdp`).
    """

    first_episode: int
    uav: np.ndarray
    eave: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    secrecy_rate: np.ndarray
    xi: np.ndarray
    episode_return: np.ndarray
    avg_secrecy_rate: np.ndarray
    landed: np.ndarray
    landing_slot: np.ndarray
    n_decisions: np.ndarray

    @classmethod
    def allocate(cls, n: int, n_slots: int, record: bool = True) -> "EpisodeChunk":
        m = n if record else 0
        return cls(
            first_episode=0,
            uav=np.zeros((m, n_slots), np.int32),
            eave=np.zeros((m, n_slots), np.int32),
            action=np.zeros((m, n_slots), np.int8),
            reward=np.zeros((m, n_slots), np.float32),
            secrecy_rate=np.zeros((m, n_slots), np.float32),
            xi=np.zeros(n, np.float64),
            episode_return=np.zeros(n, np.float64),
            avg_secrecy_rate=np.zeros(n, np.float64),
            landed=np.zeros(n, np.bool_),
            landing_slot=np.zeros(n, np.int32),
            n_decisions=np.zeros(n, np.int32),
        )

    def __len__(self) -> int:
        return len(self.episode_return)

    def kernel_out(self) -> Episodes:
        return Episodes(*(getattr(self, f) for f in Episodes._fields))

    def head(self, n: int) -> "EpisodeChunk":
        """The first n episodes (views)."""
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        return EpisodeChunk(**{k: (v[:n] if isinstance(v, np.ndarray) else v)
                               for k, v in kw.items()})

    def summary_arrays(self) -> dict[str, np.ndarray]:
        """The columns of :meth:`summary` (:data:`SUMMARY_FIELDS`), as copies."""
        return {
            "episode": np.arange(self.first_episode, self.first_episode + len(self),
                                 dtype=np.int64),
            "xi": self.xi.copy(), "episode_return": self.episode_return.copy(),
            "avg_secrecy_rate": self.avg_secrecy_rate.copy(), "landed": self.landed.copy(),
            "landing_slot": self.landing_slot.astype(np.int64),
            "steps": self.n_decisions.astype(np.int64),
        }

    def summary(self) -> pd.DataFrame:
        return pd.DataFrame(self.summary_arrays())


@dataclass
class TrainState:
    """Everything needed to continue a run exactly: Q, generator state, episode index, ξ (and
    the visit counts of the step-size schedule ``max(α, n^-ω)``, if the learner uses it)."""

    q: np.ndarray
    rng: np.random.Generator
    episode: int
    xi: float
    visits: np.ndarray | None = None


@dataclass
class TrainResult:
    config: RunConfig
    q: np.ndarray
    summary: pd.DataFrame
    wall_s: float
    kernel_s: float
    n_decisions: int
    evaluations: list = field(default_factory=list)
    kernel_cpu_s: float = 0.0
    compile_s: float = 0.0  #: CPU-seconds compiling the kernel or loading it from numba's cache


class Effort(NamedTuple):
    """What one :func:`drive` call cost: kernel wall and CPU seconds, decisions, slots, and the
    CPU-seconds spent compiling the kernel (or loading it from numba's cache) before the first
    chunk, which the kernel seconds leave out."""

    kernel_s: float
    kernel_cpu_s: float
    n_decisions: int
    slots: int  #: simulated slot transitions, N - 1 per episode (hover slots included, D9)
    compile_s: float = 0.0


def drive(tables: Tables, structure: Structure, params: Params, state: TrainState, until: int, *,
          chunk_episodes: int, stops: Iterable[int] = (),
          on_chunk: Callable[[EpisodeChunk, TrainState], None] | None = None,
          on_stop: Callable[[int], None] | None = None,
          kernels: Kernels | None = None) -> Effort:
    """Advance ``state`` to episode ``until`` with the training kernel of ``structure``.

    Chunks hold at most ``chunk_episodes`` episodes and end at every stop in ``stops``;
    ``on_chunk(chunk, state)`` follows each chunk (its arrays are reused by the next one) and
    ``on_stop(episode)`` each stop reached. ``kernels`` replaces the compiled ones (the
    pure-Python twin, :func:`replication.learning.twin.python_twin`). Chunking changes no
    episode. The generator ``state.rng`` must be PCG64 (:func:`check_generator`).
    """
    structure = structure._replace(eave_walk=eave_walk(tables))  # the model's walk (D36)
    check_generator(state.rng)
    train_fn = (kernels or compiled(structure)).train
    # without counts (constant α) a placeholder of the dtype variant_run allocates: one kernel
    # specialisation for both callers
    visits = (state.visits if state.visits is not None
              else np.zeros((1, 1, 1, 1), visit_dtype(params.alpha_tab)))
    if not (state.q.flags.c_contiguous and visits.flags.c_contiguous):
        raise ValueError("Q and the visit counts must be C-contiguous (the kernels' flat views)")
    pending = sorted(s for s in set(stops) if s > state.episode)
    buf = EpisodeChunk.allocate(max(1, min(chunk_episodes, until - state.episode)),
                                tables.n_slots, structure.record)
    wall = cpu = compile_s = 0.0
    n_decisions = slots = 0
    if kernels is None and state.episode < until:  # compile (or load) before any chunk is timed
        c0 = time.process_time()
        train_fn.compile(tuple(numba.typeof(a) for a in (
            state.q, visits, tables, params, state.rng, state.xi, 1, buf.kernel_out())))
        compile_s = time.process_time() - c0
    while state.episode < until:
        n = min(len(buf), until - state.episode)
        if pending:
            n = min(n, pending[0] - state.episode)
        t0, c0 = time.perf_counter(), time.process_time()
        state.xi = train_fn(state.q, visits, tables, params, state.rng, state.xi, n,
                            buf.kernel_out())
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        chunk = buf.head(n)
        chunk.first_episode = state.episode
        state.episode += n
        n_decisions += int(chunk.n_decisions.sum())
        slots += n * (tables.n_slots - 1)
        if on_chunk is not None:
            on_chunk(chunk, state)
        if pending and state.episode == pending[0]:
            pending.pop(0)
            if on_stop is not None:
                on_stop(state.episode)
    return Effort(wall, cpu, n_decisions, slots, compile_s)


def q_shape(cfg: RunConfig, tables: Tables) -> tuple[int, int, int, int]:
    tq = tables.n_slots - 1 if cfg.learning.time_aware else 1
    return (tq, tables.n_uav, tables.n_eave, N_ACTIONS)


def seed_streams(cfg: RunConfig) -> tuple[np.random.Generator, np.random.Generator]:
    """(training generator, evaluation-path generator) from the run's single root seed."""
    train_ss, eval_ss = np.random.SeedSequence(cfg.experiment.seed).spawn(2)
    return np.random.default_rng(train_ss), np.random.default_rng(eval_ss)


def paper_variant(cfg: RunConfig) -> Variant:
    """The learner :func:`train` runs: :data:`~replication.learning.variant.PAPER`, with the slot
    index in the state iff ``cfg.learning.time_aware`` (D10)."""
    return PAPER.replace(time_aware=bool(cfg.learning.time_aware))


def paper_learner(cfg: RunConfig, record: bool = True) -> tuple[Structure, Params]:
    """The kernel structure and parameters of :func:`paper_variant` for a run of ``cfg``."""
    variant = paper_variant(cfg)
    params = variant.params(cfg, cfg.learning.episodes)
    return variant.structure(params, record), params


def initial_state(cfg: RunConfig, tables: Tables | None = None) -> TrainState:
    tables = tables or build_tables(cfg)
    q = np.full(q_shape(cfg, tables), cfg.learning.q0, dtype=np.float64)  # Alg. 1, l. 1
    return TrainState(q=q, rng=seed_streams(cfg)[0], episode=0, xi=cfg.learning.xi0)


def evaluation_paths(cfg: RunConfig, tables: Tables | None = None) -> np.ndarray:
    """The run's fixed evaluation eave paths, (eval_paths, N)."""
    tables = tables or build_tables(cfg)
    return sample_eave_paths(tables, cfg.experiment.eval_paths, seed_streams(cfg)[1])


def rollout(cfg: RunConfig, tables: Tables, q: np.ndarray, eave_paths: np.ndarray, fn=None,
            variant: Variant | None = None) -> Rollouts:
    """Greedy rollouts of q along the given eave paths (the trajectory of Fig. 2), by the
    rollout kernel of ``variant`` (default :func:`paper_variant`); ``fn`` replaces it."""
    p, n = eave_paths.shape
    if n != tables.n_slots:
        raise ValueError(f"eave paths have {n} slots, the scenario has {tables.n_slots}")
    paths = np.ascontiguousarray(eave_paths, dtype=np.int32)
    out = Rollouts(
        uav=np.zeros((p, n), np.int32), eave=paths.copy(),
        action=np.zeros((p, n), np.int8), reward=np.zeros((p, n), np.float32),
        secrecy_rate=np.zeros((p, n), np.float32), episode_return=np.zeros(p),
        avg_secrecy_rate=np.zeros(p), landed=np.zeros(p, np.bool_),
        landing_slot=np.zeros(p, np.int32))
    variant = variant or paper_variant(cfg)
    params = variant.params(cfg, cfg.learning.episodes)
    (fn or compiled(variant.structure(params)).rollouts)(q, tables, params, paths, out)
    return out


def train(cfg: RunConfig, *, chunk_episodes: int = 1000,
          on_chunk: Callable[[EpisodeChunk, TrainState], None] | None = None,
          on_eval: Callable[[int, Rollouts], None] | None = None,
          state: TrainState | None = None,
          progress: bool = False, keep_summary: bool = True) -> TrainResult:
    """Train one run of Algorithm 1 (:func:`paper_variant`), recording every episode's arrays.

    Chunks never straddle an evaluation point, so ``on_eval(episode, rollouts)`` is called after
    exactly ``episode`` training episodes (and once at the end). ``state`` resumes a run.
    """
    t0 = time.perf_counter()
    tables = build_tables(cfg)
    state = state or initial_state(cfg, tables)
    total, every = cfg.learning.episodes, cfg.experiment.eval_every
    structure, params = paper_learner(cfg)
    paths = evaluation_paths(cfg, tables) if every else None
    stops = [*range(every, total + 1, every), total] if every else []
    summaries, evaluations = [], []
    bar = tqdm(total=total, initial=state.episode, unit="ep", unit_scale=True,
               desc=f"{cfg.experiment.name}/{cfg.experiment.run}", leave=False,
               disable=not progress)

    def chunk_done(chunk: EpisodeChunk, st: TrainState) -> None:
        if keep_summary:  # copies: the chunk's arrays are reused by the next chunk
            summaries.append(chunk.summary_arrays())
        if on_chunk is not None:
            on_chunk(chunk, st)
        bar.update(len(chunk))

    def evaluate(episode: int) -> None:
        ro = rollout(cfg, tables, state.q, paths)
        evaluations.append((episode, ro))
        if on_eval is not None:
            on_eval(episode, ro)

    with bar:
        effort = drive(tables, structure, params, state, total, chunk_episodes=chunk_episodes,
                       stops=stops, on_chunk=chunk_done, on_stop=evaluate)
    summary = pd.DataFrame({k: np.concatenate([part[k] for part in summaries])
                            for k in SUMMARY_FIELDS}) if summaries else pd.DataFrame(
        columns=list(SUMMARY_FIELDS))
    return TrainResult(config=cfg, q=state.q, summary=summary,
                       wall_s=time.perf_counter() - t0, kernel_s=effort.kernel_s,
                       n_decisions=effort.n_decisions, evaluations=evaluations,
                       kernel_cpu_s=effort.kernel_cpu_s, compile_s=effort.compile_s)


def run_chunk(cfg: RunConfig, tables: Tables, state: TrainState, n: int,
              kernels: Kernels | None = None) -> EpisodeChunk:
    """The next ``n`` episodes of ``cfg``'s run (:func:`paper_learner`) as one chunk."""
    structure, params = paper_learner(cfg)
    got = []
    drive(tables, structure, params, state, state.episode + n, chunk_episodes=n,
          on_chunk=lambda chunk, _: got.append(chunk), kernels=kernels)
    return got[0]


def variant_run(cfg: RunConfig, variant: Variant, episodes: int, seed: int,
                tables: Tables | None = None, chunk: int = 10_000,
                on_chunk: Callable[[EpisodeChunk, TrainState], None] | None = None,
                progress: bool = False) -> TrainState:
    """Train ``variant`` for ``episodes`` from root seed ``seed`` (the training stream of
    :func:`seed_streams`), without per-slot arrays; returns the final state."""
    return variant_run_measured(cfg, variant, episodes, seed, tables, chunk, on_chunk,
                                progress)[0]


def variant_run_measured(cfg: RunConfig, variant: Variant, episodes: int, seed: int,
                         tables: Tables | None = None, chunk: int = 10_000,
                         on_chunk: Callable[[EpisodeChunk, TrainState], None] | None = None,
                         progress: bool = False) -> tuple[TrainState, Effort]:
    """:func:`variant_run` and what its kernels cost (:class:`Effort`)."""
    tables = tables or build_tables(cfg)
    params = variant.params(cfg, episodes)
    q = variant.initial_q(cfg, tables)
    visits = np.zeros(q.shape if variant.alpha_mode == 1 else (1, 1, 1, 1),
                      visit_dtype(params.alpha_tab))
    rng = seed_streams(cfg.replace(experiment={"seed": int(seed)}))[0]
    state = TrainState(q=q, rng=rng, episode=0, xi=cfg.learning.xi0, visits=visits)
    with tqdm(total=episodes, unit="ep", unit_scale=True, leave=False,
              disable=not progress) as bar:

        def chunk_done(chunk: EpisodeChunk, st: TrainState) -> None:
            if on_chunk is not None:
                on_chunk(chunk, st)
            bar.update(len(chunk))

        effort = drive(tables, variant.structure(params), params, state, episodes,
                       chunk_episodes=chunk, on_chunk=chunk_done)
    return state, effort


def train_variant(cfg: RunConfig, variant: Variant, episodes: int, seed: int,
                  tables: Tables | None = None, chunk: int = 10_000,
                  progress: bool = False) -> np.ndarray:
    """:func:`variant_run`'s Q-table, (1 or N-1, U, E, 5)."""
    return variant_run(cfg, variant, episodes, seed, tables, chunk, progress=progress).q


def final_metrics(summary: pd.DataFrame, last: int = 1000) -> dict:
    """Means over the final ``last`` episodes: return, landing rate, Eq. (8) secrecy rate."""
    tail = summary.tail(last)
    landed = tail["landed"].astype(bool)
    return {
        "episodes": int(len(summary)),
        "final_window": int(len(tail)),
        "mean_return": float(tail["episode_return"].mean()),
        "landing_rate": float(landed.mean()),
        "avg_secrecy_rate": float(tail["avg_secrecy_rate"].mean()),
        "mean_landing_slot": float(tail.loc[landed, "landing_slot"].mean()) if landed.any()
        else float("nan"),
    }
