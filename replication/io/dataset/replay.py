"""Exact replay: the per-slot arrays of training episodes and greedy evaluations that a dataset
stores only as summaries, regenerated from the run's stored config and seed.

Training is deterministic and chunk-independent (:mod:`replication.learning.train`): one root
seed, the same episodes whatever the chunking, greedy evaluations that draw no random numbers.
So episode E of any run is regenerated exactly by training episodes 0..E again from the start,
and the evaluation after E episodes by rolling out the greedy policy of the Q-table after E
episodes along the run's fixed evaluation eave paths; where the file stores that Q-table (a
snapshot, or the final one) the rollout starts from it and no training is replayed. Several
requested episodes and evaluations cost one replay, up to the largest of them.

Every replayed episode (all of 0..E, not only the requested ones) is compared bit for bit with
the summary the file stores for it (ξ, return, Eq. (8) average secrecy rate, landed, landing
slot, steps), and every replayed evaluation with its stored scalars. A difference, for example a
file written by another version of the kernel, numba or numpy, is a one-line
:class:`~replication.errors.DatasetError`, never silently different data.

Used by :mod:`.read` (``load_steps``, ``load_evaluation_steps_many``) for what the file does
not hold; ``benchmarks/bench_replay.py`` measures it against the run's training time.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pandas as pd
from tqdm import tqdm

from replication.config import RunConfig
from replication.errors import DatasetError
from replication.learning.train import (EpisodeChunk, drive, evaluation_paths, initial_state,
                                        paper_learner, rollout)
from replication.model.mdp import build_tables
from replication.io.dataset.format import int_arrays
from replication.io.dataset.metadata import metre_tables

#: Episodes per kernel call during a replay (chunking does not change the episodes).
REPLAY_CHUNK = 2000
#: The progress line appears once a replay has taken this long [s].
PROGRESS_DELAY_S = 0.5

#: Summary fields compared with the stored ones, and how (bits of floats, values of the rest).
_CHECKED = ("xi", "episode_return", "avg_secrecy_rate", "landed", "landing_slot", "steps")
#: The chunk attribute of each checked summary column (``steps`` is ``n_decisions``).
_SOURCE = {**{k: k for k in _CHECKED}, "steps": "n_decisions"}


@dataclass
class Replay:
    """What one replay produced: ``steps`` as :func:`.read.load_steps` returns it (rows in
    the order requested), ``evaluations`` as :func:`.read.load_evaluation_steps_many`."""

    steps: dict
    evaluations: dict[int, dict] = field(default_factory=dict)
    episodes_replayed: int = 0


def _same(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Element-wise bit-for-bit equality (floats by their IEEE bits: NaN == NaN, -0.0 != 0.0)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype.kind == "f":
        return a.astype(np.float64).view(np.uint64) == b.astype(np.float64).view(np.uint64)
    return a.astype(np.int64) == b.astype(np.int64)


class _Mismatch:
    """Builds the one-line error of a replay that does not reproduce the file."""

    def __init__(self, where: str, written_by: str, running: str):
        self.where, self.written_by, self.running = where, written_by, running

    def __call__(self, what: str, name: str, got, stored) -> DatasetError:
        return DatasetError(
            f"{self.where}: replay of {what} does not reproduce the stored {name} "
            f"({got!r} replayed, {stored!r} stored); the file was written by {self.written_by}, "
            f"this is {self.running}, so its steps cannot be replayed exactly")


def replay(cfg: RunConfig, stored_summary: pd.DataFrame, *,
           episodes: Sequence[int] | np.ndarray = (),
           evaluations: Sequence[int] = (),
           stored_evaluations: pd.DataFrame | None = None,
           n_paths: int | None = None, qtables: dict[int, np.ndarray] | None = None,
           where: str = "run", written_by: str = "unknown",
           running: str = "unknown", progress: bool = False) -> Replay:
    """Replay ``cfg``'s training up to the largest requested episode or evaluation.

    ``stored_summary``: the file's per-episode summary (``load_episodes`` columns), covering at
    least every replayed episode. ``episodes``: training episodes whose step arrays to return
    (any order, no repeats). ``evaluations``: training episode counts E after which to roll out
    the first ``n_paths`` evaluation paths (default all), checked against ``stored_evaluations``
    (``load_evaluations`` columns); ``qtables`` maps some of those E to the stored Q-table after
    E episodes, rolled out directly. ``where`` / ``written_by`` / ``running`` name the file and
    the versions in error messages; ``progress`` shows a progress line on stderr once the
    replay takes longer than :data:`PROGRESS_DELAY_S`.
    """
    eps = np.asarray(episodes, np.int64).reshape(-1)
    if len(np.unique(eps)) != len(eps):
        raise ValueError("episodes must not repeat")
    qtables = qtables or {}
    evals = sorted({int(e) for e in evaluations})
    direct = [e for e in evals if e in qtables]
    evals = [e for e in evals if e not in qtables]
    stop = max(int(eps.max()) + 1 if len(eps) else 0, evals[-1] if evals else 0)
    mismatch = _Mismatch(where, written_by, running)
    tables = build_tables(cfg)
    luts = metre_tables(cfg, tables)
    n_slots = tables.n_slots
    if len(stored_summary) < stop or (stop and not np.array_equal(
            stored_summary["episode"].to_numpy()[:stop], np.arange(stop))):
        raise DatasetError(f"{where}: the stored summaries do not cover episodes 0..{stop - 1}; "
                           "cannot replay")
    stored = {k: stored_summary[k].to_numpy() for k in _CHECKED}

    out = {"episode": eps.copy(),
           **{name: np.zeros((len(eps), n_slots), np.int32)
              for name in int_arrays(tables.eave_count)},
           "reward": np.zeros((len(eps), n_slots), np.float32),
           "secrecy_rate": np.zeros((len(eps), n_slots), np.float32)}
    order = np.argsort(eps, kind="stable")
    sorted_eps = eps[order]
    eval_paths = evaluation_paths(cfg, tables)[:n_paths] if evals or direct else None
    result = Replay(steps=out)
    for e in direct:
        result.evaluations[e] = _evaluate(cfg, tables, luts, e, qtables[e], eval_paths,
                                          stored_evaluations, mismatch)

    state = initial_state(cfg, tables)
    structure, params = paper_learner(cfg)

    def check_and_keep(chunk: EpisodeChunk, _state) -> None:
        e0, n = chunk.first_episode, len(chunk)
        _verify_chunk(chunk, stored, e0, mismatch)
        lo, hi = np.searchsorted(sorted_eps, [e0, e0 + n])
        if hi > lo:
            rows, local = order[lo:hi], sorted_eps[lo:hi] - e0
            _fill(out, rows, luts, chunk.uav[local], chunk.eave[local], chunk.action[local],
                  chunk.reward[local], chunk.secrecy_rate[local])
        bar.update(n)

    def evaluate(e: int) -> None:
        result.evaluations[e] = _evaluate(cfg, tables, luts, e, state.q, eval_paths,
                                          stored_evaluations, mismatch)

    with tqdm(total=stop, desc=f"replaying {where}", unit="ep", unit_scale=True,
              delay=PROGRESS_DELAY_S, leave=False, file=sys.stderr,
              disable=not progress) as bar:
        drive(tables, structure, params, state, stop, chunk_episodes=REPLAY_CHUNK, stops=evals,
              on_chunk=check_and_keep, on_stop=evaluate)
    result.episodes_replayed = stop
    return result


def _evaluate(cfg, tables, luts, e: int, q: np.ndarray, eval_paths: np.ndarray,
              stored: pd.DataFrame | None, mismatch: "_Mismatch") -> dict:
    """The greedy rollouts of q after e episodes, checked against the stored scalars."""
    ro = rollout(cfg, tables, q, eval_paths)
    _verify_evaluation(e, ro, stored, mismatch)
    flights = {"train_episode": e, "path": np.arange(len(eval_paths), dtype=np.int64)}
    _fill(flights, None, luts, ro.uav, ro.eave, ro.action, ro.reward, ro.secrecy_rate)
    return flights


def _fill(out: dict, rows, luts, uav, eave, action, reward, secrecy) -> None:
    """Step arrays as stored: positions in whole metres (int32), action int32, float32 rates;
    eave 2's positions too when its tables are not empty (two eaves, :func:`.metre_tables`)."""
    ux, uy, ex, ey, e2x, e2y = luts
    values = {"uav_x": ux[uav], "uav_y": uy[uav], "eave_x": ex[eave], "eave_y": ey[eave],
              "action": action.astype(np.int32), "reward": reward.astype(np.float32),
              "secrecy_rate": secrecy.astype(np.float32)}
    if len(e2x):
        values.update(eave2_x=e2x[eave], eave2_y=e2y[eave])
    for name, v in values.items():
        if rows is None:
            out[name] = v
        else:
            out[name][rows] = v


def _verify_chunk(chunk: EpisodeChunk, stored: dict, e0: int, mismatch: _Mismatch) -> None:
    n = len(chunk)
    for name in _CHECKED:
        got = getattr(chunk, _SOURCE[name])
        ref = stored[name][e0:e0 + n]
        ok = _same(got, ref)
        if not ok.all():
            i = int(np.argmin(ok))
            raise mismatch(f"episode {e0 + i}", name, got[i].item(), ref[i].item())


def _verify_evaluation(e: int, ro, stored: pd.DataFrame | None, mismatch: _Mismatch) -> None:
    p = len(ro.episode_return)
    if stored is None:
        raise ValueError("stored_evaluations are needed to replay evaluations")
    ref = stored[(stored["train_episode"] == e) & (stored["path"] < p)].sort_values("path")
    if not np.array_equal(ref["path"].to_numpy(), np.arange(p)):
        raise mismatch(f"the evaluation after {e} episodes", "path list",
                       p, len(ref))
    got = {"episode_return": ro.episode_return, "avg_secrecy_rate": ro.avg_secrecy_rate,
           "landed": ro.landed, "landing_slot": ro.landing_slot,
           "steps": (ro.action >= 0).sum(axis=1)}
    for name, values in got.items():
        r = ref[name].to_numpy()
        ok = _same(values, r)
        if not ok.all():
            i = int(np.argmin(ok))
            raise mismatch(f"the evaluation after {e} episodes (path {i})", name,
                           values[i].item(), r[i].item())
