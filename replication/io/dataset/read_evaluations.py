"""Greedy evaluations as a run file stores them (``/evaluation``): one Evaluation message per
(training episodes E before it, eave path), with its scalars (:func:`load_evaluations`) and,
unless the run was written with ``eval_steps`` = none, its step arrays
(:func:`read_evaluation_steps`; otherwise :func:`replication.io.dataset.read.load_flights`
replays them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from replication.io.dataset.format import (EVALUATION_COLUMNS, NS_PER_EPISODE,
                                           TOPIC_EVALUATION, int_arrays)
from replication.io.dataset.runfile import (RunFile, alloc, check_eave_positions, open_run,
                                            run_decoder, scalar_columns)

_INT_COLUMNS = ("train_episode", "path", "landing_slot", "steps")


def evaluation_chunks(run: RunFile, times=None) -> list:
    """The chunks holding evaluations (at any of the log ``times``, if given); none if the run
    has no evaluation channel."""
    if TOPIC_EVALUATION not in run.topics:
        return []
    return run.chunks(TOPIC_EVALUATION, times)


def load_evaluations(path: str | Path) -> pd.DataFrame:
    """One row per greedy evaluation rollout, sorted by (train_episode, path): the
    :data:`EVALUATION_COLUMNS` (``path`` is the eave path's index)."""
    with open_run(path) as run:
        frames = []
        for ci in evaluation_chunks(run):
            data = run.chunk_data(ci)
            starts, lengths, _ = run.messages(data, TOPIC_EVALUATION)
            bufs = alloc(run, len(starts), False)
            run_decoder(run, data, starts, lengths, np.arange(len(starts)), False, bufs)
            frames.append(scalar_columns(bufs[0], bufs[1], ("train_episode", "path"), False))
    if not frames:
        return pd.DataFrame({c: np.zeros(0, np.int64 if c in _INT_COLUMNS
                                         else (bool if c == "landed" else np.float64))
                             for c in EVALUATION_COLUMNS})
    df = pd.DataFrame({c: np.concatenate([f[c] for f in frames]) for c in EVALUATION_COLUMNS})
    return df.sort_values(["train_episode", "path"], kind="stable").reset_index(drop=True)


def evaluation_episodes(path: str | Path) -> np.ndarray:
    """The training episode counts at which evaluations were logged."""
    df = load_evaluations(path)
    return np.unique(df["train_episode"].to_numpy())


def read_evaluation_steps(path, eps: list[int], n_paths: int | None) -> dict[int, dict]:
    """The stored arrays of the evaluations after ``eps`` episodes (their first ``n_paths``
    eave paths, default all): ``{E: {"train_episode": E, "path": (P,) eave path indices,
    step arrays (P, N)}}`` (:func:`.format.step_arrays`), rows by eave path."""
    times = np.asarray(eps, np.int64) * NS_PER_EPISODE
    parts: dict[int, list] = {e: [] for e in eps}
    with open_run(path) as run:
        int_names = int_arrays(run.n_eaves)
        for ci in (run.chunks(TOPIC_EVALUATION, times) if eps else []):
            _read_chunk(run, run.chunk_data(ci), times, n_paths, parts)
        for e in eps:
            if not parts[e]:
                raise run.error(f"no evaluation after {e} episodes")
    out = {}
    for e in eps:
        eave_path = np.concatenate([p[0] for p in parts[e]])
        order = np.argsort(eave_path, kind="stable")
        oi = np.concatenate([p[1] for p in parts[e]], axis=1)[:, order]
        of = np.concatenate([p[2] for p in parts[e]], axis=1)[:, order]
        out[e] = {"train_episode": e, "path": eave_path[order],
                  **{name: oi[j] for j, name in enumerate(int_names)},
                  "reward": of[0], "secrecy_rate": of[1]}
        check_eave_positions(run, out[e], f"the evaluation after {e} episodes, eave path",
                             out[e]["path"])
    return out


def _read_chunk(run: RunFile, chunk: np.ndarray, times: np.ndarray, n_paths: int | None,
                parts: dict[int, list]) -> None:
    """Append to ``parts[E]`` the (eave paths, int arrays, float bytes) of this chunk's
    evaluations at log ``times`` (two passes: the scalars, then the chosen rows' arrays)."""
    starts, lengths, ltimes = run.messages(chunk, TOPIC_EVALUATION)
    keep = np.isin(ltimes, times)
    starts, lengths = starts[keep], lengths[keep]
    if not len(starts):
        return
    head = alloc(run, len(starts), False)
    run_decoder(run, chunk, starts, lengths, np.arange(len(starts)), False, head)
    train_episode_of, eave_path_of = head[0][:, 1], head[0][:, 2]
    chosen = (np.flatnonzero(eave_path_of < n_paths) if n_paths is not None
              else np.arange(len(starts)))
    rows = np.full(len(starts), -1, np.int64)
    rows[chosen] = np.arange(len(chosen))
    bufs = alloc(run, len(chosen), True)
    run_decoder(run, chunk, starts, lengths, rows, True, bufs)
    ints, _, has, out_int, out_flt = bufs
    if not has.all():
        raise run.error(f"evaluation after {int(ints[~has][0, 1])} episodes has no step arrays")
    for e in np.unique(train_episode_of[chosen]):
        r = np.flatnonzero(ints[:, 1] == e)
        parts[int(e)].append((ints[r, 2], out_int[:, r], out_flt[:, r]))
