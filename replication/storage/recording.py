"""Rerun recordings (``.rrd``) of training runs, from their MCAP datasets.

:func:`write_run_recording` is a run's default recording (every episode's scalars, a sample of
training flights and evaluations); :func:`write_episodes_recording` shows exactly the chosen
training episodes. Entities, timelines and the blueprint: :mod:`.rerun_scene`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pandas as pd
import rerun as rr

from . import reader
from ..config import RunConfig
from ..errors import DatasetError
from .atomic import atomic_path
from .format import logged_episodes, parse_log_steps
from .rerun_scene import (Flights, blueprint, log_episode_scalars,
                          log_evaluation_flights, log_evaluation_scalars, log_scene,
                          log_training_flights, recording_id, APPLICATION_ID)

DEFAULT_EVERY = 1000
DEFAULT_PATHS = 5


# ----------------------------------------------------------------------------- files

@dataclass
class RecordingStats:
    path: Path
    episodes: int  #: rows of per-episode scalars
    training_flights: int
    evaluations: int
    bytes: int


def write_recording(rrd_path: str | Path, cfg: RunConfig, *, summary: pd.DataFrame,
                    training: tuple[Sequence[int], Flights] | None = None,
                    evaluations: Sequence[tuple[int, Flights]] = (),
                    eval_summary: pd.DataFrame | None = None,
                    selection: str = "", name: str | None = None) -> RecordingStats:
    """Write one ``.rrd`` (atomically): scene, per-episode scalars of ``summary``, the given
    training flights and evaluations, evaluation means from ``eval_summary`` (columns
    ``train_episode, return, avg_secrecy_rate, landing_rate``) and the default blueprint."""
    n = cfg.scenario.n_slots
    rrd_path = Path(rrd_path)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id(cfg, selection),
                             send_properties=False)
    with atomic_path(rrd_path) as tmp:
        rec.save(tmp, default_blueprint=blueprint(cfg))
        rec.send_recording_name(name or f"{cfg.experiment.name}/{cfg.experiment.run}"
                                + (f" [{selection}]" if selection else ""))
        log_scene(rec, cfg)
        rows = log_episode_scalars(rec, summary, n)
        if eval_summary is not None and len(eval_summary):
            log_evaluation_scalars(rec, eval_summary["train_episode"], eval_summary["episode_return"],
                                   eval_summary["avg_secrecy_rate"],
                                   eval_summary["landing_rate"], n)
        if training is not None and len(training[0]):
            log_training_flights(rec, cfg, *training)
        if evaluations:
            log_evaluation_flights(rec, cfg, evaluations)
        rec.flush()
        rec.disconnect()
    return RecordingStats(path=rrd_path, episodes=rows,
                          training_flights=0 if training is None else len(training[0]),
                          evaluations=len(evaluations), bytes=rrd_path.stat().st_size)


def sampled_episodes(total: int, every: int) -> np.ndarray:
    """Training episodes shown in a run's default recording: 0, K, 2K, ... and the last."""
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    eps = np.arange(0, total, every, dtype=np.int64)
    if total and eps[-1] != total - 1:
        eps = np.append(eps, total - 1)
    return eps


def sampled_evaluations(train_episodes: Iterable[int], every: int) -> list[int]:
    """Evaluations shown: those after a multiple of K episodes, and the last one."""
    eps = sorted(int(e) for e in train_episodes)
    keep = [e for e in eps if e % every == 0]
    if eps and (not keep or keep[-1] != eps[-1]):
        keep.append(eps[-1])
    return keep


def evaluation_means(per_path: pd.DataFrame) -> pd.DataFrame:
    """Per-evaluation means over paths (``train_episode, episode_return, avg_secrecy_rate,
    landing_rate``) from a per-(train_episode, path) table with ``landed``."""
    if per_path is None or len(per_path) == 0:
        return pd.DataFrame(columns=["train_episode", "episode_return", "avg_secrecy_rate",
                                     "landing_rate"])
    df = per_path.assign(landed=per_path["landed"].astype(np.float64))
    g = df.groupby("train_episode", sort=True)
    return pd.DataFrame({"train_episode": g.size().index.to_numpy(np.int64),
                         "episode_return": g["episode_return"].mean().to_numpy(),
                         "avg_secrecy_rate": g["avg_secrecy_rate"].mean().to_numpy(),
                         "landing_rate": g["landed"].mean().to_numpy()})


# ----------------------------------------------------------------------------- from MCAP

def default_rrd_path(mcap_path: str | Path) -> Path:
    return Path(mcap_path).with_suffix(".rrd")


def shown_episodes(total: int, log_steps: str, every: int) -> np.ndarray:
    """Training flights of the default recording: every ``every``-th episode among those with
    step arrays (thinned to the dataset's cadence), and the last of them."""
    k = parse_log_steps(log_steps)
    if not k or not total:
        return np.zeros(0, np.int64)
    if k == 1:
        return sampled_episodes(total, every)
    have = logged_episodes(total, log_steps)
    eps = have[::max(1, round(every / k))]
    return eps if eps[-1] == have[-1] else np.append(eps, have[-1])


def _run_meta(mcap_path: Path) -> tuple[RunConfig, int, str]:
    info = reader.run_info(mcap_path)
    cfg = reader.load_config(mcap_path)
    return cfg, int(info.get("episodes", cfg.learning.episodes)), str(info.get("log_steps", "all"))


def write_run_recording(mcap_path: str | Path, rrd_path: str | Path | None = None,
                        every: int = DEFAULT_EVERY, paths: int = DEFAULT_PATHS
                        ) -> RecordingStats:
    """The default recording of a run's MCAP dataset: every episode's scalars, the training
    flights of episodes 0, K, 2K, ... and the last (among those with step arrays), and the first
    ``paths`` eave paths of the evaluations after multiples of K episodes (and of the last one).
    Written next to the .mcap unless ``rrd_path`` is given."""
    mcap_path = Path(mcap_path)
    rrd_path = Path(rrd_path) if rrd_path is not None else default_rrd_path(mcap_path)
    cfg, total, log_steps = _run_meta(mcap_path)
    summary = reader.load_episodes(mcap_path)
    shown = shown_episodes(len(summary), log_steps, every)
    training = (shown, Flights.from_mapping(reader.load_steps(mcap_path, shown))) if len(shown) \
        else None
    per_path = reader.load_evaluations(mcap_path)
    evals = evaluation_flights(mcap_path, sampled_evaluations(
        per_path["train_episode"].unique(), every), paths)
    return write_recording(rrd_path, cfg, summary=summary, training=training,
                           evaluations=evals, eval_summary=evaluation_means(per_path))


def evaluation_flights(mcap_path: str | Path, train_episodes: Sequence[int],
                       paths: int) -> list[tuple[int, Flights]]:
    """The first ``paths`` eave paths of each listed evaluation, as Flights (metres)."""
    eps = sorted({int(e) for e in train_episodes})
    if not eps:
        return []
    found = reader.load_evaluation_steps_many(mcap_path, eps, paths=paths)
    return [(e, Flights.from_mapping(found[e])) for e in eps]


def write_episodes_recording(mcap_path: str | Path, rrd_path: str | Path, start: int, stop: int,
                             paths: int = DEFAULT_PATHS) -> RecordingStats:
    """A recording of training episodes ``start <= E < stop`` of a run: the scalars of exactly
    those episodes, the flights of those that have step arrays, and the evaluations made after
    them (``start < E <= stop``)."""
    mcap_path = Path(mcap_path)
    cfg, total, log_steps = _run_meta(mcap_path)
    if not 0 <= start < stop <= total:
        raise DatasetError(f"{mcap_path}: episodes {start}:{stop} are out of range (the "
                                f"run has episodes 0..{total - 1})")
    episodes = np.arange(start, stop, dtype=np.int64)
    summary = reader.load_episodes(mcap_path, episodes=episodes)
    with_steps = np.intersect1d(episodes, logged_episodes(total, log_steps))
    training = (with_steps, Flights.from_mapping(reader.load_steps(mcap_path, with_steps))) \
        if len(with_steps) else None
    per_path = reader.load_evaluations(mcap_path)
    per_path = per_path[(per_path["train_episode"] > start) & (per_path["train_episode"] <= stop)]
    evals = evaluation_flights(mcap_path, per_path["train_episode"].unique(), paths)
    return write_recording(rrd_path, cfg, summary=summary, training=training,
                           evaluations=evals, eval_summary=evaluation_means(per_path),
                           selection=f"episodes {start}:{stop}")
