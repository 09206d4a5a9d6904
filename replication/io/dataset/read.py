"""Reading the run datasets written by :mod:`.write`: the whole reading API, public as
:mod:`replication.data`.

Every function takes the path of one run's ``.mcap`` file and raises :class:`DatasetError`
(one line naming the file and the problem) for a missing, empty, truncated, corrupt or foreign
file. Step arrays are decoded by numba (:mod:`.codec`) straight from the decompressed MCAP
chunks; summaries and evaluations live in chunks of their own, so reading them never touches
the step arrays. What a file stores only as summaries is replayed exactly (:mod:`.replay`).

=============================  ====================================================
module                         reads
=============================  ====================================================
:mod:`.read_episodes`          ``load_episodes``; stored training step arrays
:mod:`.read_evaluations`       ``load_evaluations``, ``evaluation_episodes``; stored
                               evaluation step arrays
:mod:`.metadata`               ``load_config``, ``load_qtable``, ``run_info``
this module                    ``load_steps``, ``load_evaluation_steps(_many)``,
                               ``load_flights``: stored or replayed; ``steps_frame``
=============================  ====================================================

Column dtypes: episode/landing_slot/steps int64, landed bool, the rest float64; positions and
actions int32, reward and secrecy_rate float32 (as stored). A run with two eavesdroppers (D35,
format version 3) has the step arrays ``eave2_x``, ``eave2_y`` too (``eave_x``, ``eave_y`` are
eave 1's). ``path`` in the evaluation tables
and arrays is the eave path's index (its stored field name).
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numba
import numpy as np
import pandas as pd

from replication import __version__
from replication.errors import DatasetError
from replication.io.dataset import replay
from replication.io.dataset.format import EAVE2_ARRAYS, NS_PER_EPISODE, STEP_ARRAYS
from replication.io.dataset.metadata import (load_config, load_qtable, q_shape_of, qtable_names,
                                             run_info)
from replication.io.dataset.read_episodes import load_episodes, read_episode_steps
from replication.io.dataset.read_evaluations import (evaluation_chunks, evaluation_episodes,
                                                     load_evaluations, read_evaluation_steps)
from replication.io.dataset.runfile import RunFile, episode_list, open_run

__all__ = ["evaluation_episodes", "load_config", "load_episodes", "load_evaluation_steps",
           "load_evaluation_steps_many", "load_evaluations", "load_flights", "load_qtable",
           "load_steps", "q_shape_of", "run_info", "steps_frame"]


def load_steps(path: str | Path, episodes: slice | Iterable[int] | None = None, *,
               progress: bool = False) -> dict:
    """Per-slot arrays of the requested training episodes (default: every episode whose arrays
    the file stores), rows in the order requested. Episodes logged without their arrays are
    replayed exactly from the stored config and seed (:mod:`.replay`, one replay up to the
    largest of them, each replayed episode checked against its stored summary); ``progress``
    shows a progress line on stderr when that takes more than a moment."""
    return load_flights(path, episodes, None, progress=progress)[0]


def load_evaluation_steps(path: str | Path, train_episode: int | None = None, *,
                          progress: bool = False) -> dict:
    """Per-slot arrays (P, N) of the evaluation after ``train_episode`` episodes (default: the
    last one), plus ``path`` (P,) (eave path indices) and ``train_episode``; replayed exactly
    if the file stores evaluations without their arrays (see
    :func:`load_evaluation_steps_many`)."""
    if train_episode is None:
        with open_run(path) as run:
            chunks = evaluation_chunks(run)
            if not chunks:
                raise run.error("the run has no evaluations")
            train_episode = max(ci.message_end_time for ci in chunks) // NS_PER_EPISODE
    return load_evaluation_steps_many(path, [int(train_episode)],
                                      progress=progress)[int(train_episode)]


def load_evaluation_steps_many(path: str | Path, train_episodes: Iterable[int],
                               n_paths: int | None = None, *,
                               progress: bool = False) -> dict[int, dict]:
    """:func:`load_evaluation_steps` for several evaluations in one pass over the file:
    ``{train_episode: arrays}``, each holding the first ``n_paths`` eave paths (default all).
    A file written with ``eval_steps="none"`` stores the evaluations' scalars only: their arrays
    are replayed exactly (:mod:`.replay`, one replay up to the last requested evaluation,
    checked against the stored scalars and summaries)."""
    return load_flights(path, [], train_episodes, n_paths, progress=progress)[1]


def load_flights(path: str | Path, episodes: slice | Iterable[int] | None = None,
                 train_episodes: Iterable[int] | None = None, n_paths: int | None = None, *,
                 progress: bool = False) -> tuple[dict, dict[int, dict]]:
    """:func:`load_steps` of ``episodes`` and :func:`load_evaluation_steps_many` of
    ``train_episodes`` (None: none) together, with **one** replay for whatever of both the file
    does not store (up to the largest requested episode or evaluation)."""
    steps = _StepsRequest(path, episodes)
    evals = _EvalsRequest(path, train_episodes, n_paths) if train_episodes is not None else None
    replay_evals = evals is not None and evals.read is None and bool(evals.eps)
    rep = None
    if steps.origin is not None or replay_evals:
        origin = steps.origin or evals.origin
        summary = load_episodes(path, episodes=slice(0, max(
            steps.summary_stop, evals.train_to if replay_evals else 0)))
        rep = replay.replay(
            load_config(path), summary, episodes=steps.sel[~steps.stored],
            evaluations=evals.eps if replay_evals else (),
            stored_evaluations=evals.stored if replay_evals else None, n_paths=n_paths,
            qtables=evals.qtables if replay_evals else None, progress=progress,
            **origin.kwargs)
    found = {} if evals is None else (evals.read if evals.read is not None else
                                      {e: rep.evaluations[e] for e in evals.eps})
    return steps.result(rep), found


class _StepsRequest:
    """What :func:`load_flights` needs for training episodes: the requested rows, the arrays the
    file stores, and which rows are left to replay."""

    def __init__(self, path, episodes):
        with open_run(path) as run:
            n_total = run.episodes
            k = run.log_every  # validated when the file was opened
            if episodes is None and k != 1:
                sel = np.arange(0, n_total, k, dtype=np.int64) if k else np.zeros(0, np.int64)
            else:
                sel = episode_list(episodes, n_total, run)
            if len(np.unique(sel)) != len(sel):
                raise ValueError("episodes must not repeat")
            self.sel = sel
            self.stored = (sel % k == 0) if k else np.zeros(len(sel), np.bool_)
            self.read = read_episode_steps(run, sel[self.stored])
            self.origin = None if self.stored.all() else _Origin(run)
        self.summary_stop = int(sel[~self.stored].max()) + 1 if self.origin else 0

    def result(self, rep: "replay.Replay | None") -> dict:
        if self.origin is None:
            return self.read
        out = {}
        for name, v in self.read.items():
            full = np.empty((len(self.sel),) + v.shape[1:], v.dtype)
            full[self.stored] = v
            full[~self.stored] = rep.steps[name]
            out[name] = full
        return out


class _EvalsRequest:
    """What :func:`load_flights` needs for evaluations: their arrays read from the file
    (``read``), or, for a file without them, what a replay needs (the stored scalars, the
    stored Q-tables that spare training, and how far training must be replayed)."""

    def __init__(self, path, train_episodes, n_paths):
        self.eps = eps = sorted({int(e) for e in train_episodes})
        with open_run(path) as run:
            if not evaluation_chunks(run):
                raise run.error("the run has no evaluations")
            mode = run.meta.get("eval_steps", "all")
            if mode not in ("all", "none"):
                raise run.error(f"invalid eval_steps {mode!r} in the run metadata")
            self.origin = _Origin(run) if mode == "none" else None
            have_q = qtable_names(run) if mode == "none" else {}
            total = int(run.meta.get("episodes", -1))
        self.read, self.stored, self.qtables, self.train_to = None, None, {}, 0
        if mode == "all":
            self.read = read_evaluation_steps(path, eps, n_paths)
            return
        self.stored = load_evaluations(path)
        have = set(self.stored["train_episode"].unique().tolist())
        for e in eps:
            if e not in have:
                raise DatasetError(f"{path}: no evaluation after {e} episodes")
        # stored Q-tables: those rollouts need no training replay
        self.qtables = {e: load_qtable(path, None if e == total else e) for e in eps
                        if e in have_q or (e == total and None in have_q)}
        self.train_to = max([e for e in eps if e not in self.qtables], default=0)


class _Origin:
    """The file and versions named by a replay's error messages."""

    def __init__(self, run: RunFile):
        m = run.meta
        self.kwargs = {
            "where": str(run.path),
            "written_by": (f"replication {m.get('replication_version', '?')}, numba "
                           f"{m.get('numba', '?')}, numpy {m.get('numpy', '?')}"),
            "running": f"replication {__version__}, numba {numba.__version__}, numpy "
                       f"{np.__version__}"}


def steps_frame(steps: dict) -> pd.DataFrame:
    """A tidy DataFrame of the per-slot arrays returned by :func:`load_steps` (or
    :func:`load_evaluation_steps`): one row per (episode, slot) — or (path, slot), ``path``
    the eave path's index — with ``slot`` 1-based (D6) and the :data:`STEP_ARRAYS` columns
    (and ``eave2_x``, ``eave2_y`` for a run with two eaves)."""
    key = "episode" if "episode" in steps else "path"
    ids = np.asarray(steps[key], np.int64)
    n = steps["uav_x"].shape[1] if ids.size else 0
    cols = {key: np.repeat(ids, n), "slot": np.tile(np.arange(1, n + 1, dtype=np.int64),
                                                     ids.size)}
    for name in STEP_ARRAYS + (EAVE2_ARRAYS if EAVE2_ARRAYS[0] in steps else ()):
        cols[name] = np.asarray(steps[name]).reshape(-1)
    if "train_episode" in steps:
        cols = {"train_episode": np.full(ids.size * n, int(steps["train_episode"])), **cols}
    return pd.DataFrame(cols)
