"""How big a run may be: the storage-type limits of every size in a config, the memory a run
would use (estimated from its config alone), and the limit it must stay under
(``$REPLICATION_MEMORY_LIMIT``, else half the physical memory).

This module sits below :mod:`replication.config` (it imports nothing of it): the config's field
declarations take their bounds from the constants here, :func:`replication.config.validate`
calls :func:`check_memory` after its other checks, and ``replication compare`` / the sweep call
it for the optimum's tables. ``cfg`` below is anything shaped like a
:class:`~replication.config.RunConfig` (``.scenario``, ``.learning``, ``.experiment``). Too large
a run is a one-line :class:`~replication.errors.ConfigError` naming the field that dominates.
"""

from __future__ import annotations

import math
import os
from typing import Any

from replication.errors import ConfigError, WorkTooLarge

# ------------------------------------------------------------------ storage-type limits
INT32_MAX = 2**31 - 1
UINT32_MAX = 2**32 - 1
#: Grid points per axis: U = K^2 point indices must fit the int32 buffers of the kernels.
MAX_AXIS_POINTS = math.isqrt(INT32_MAX)
#: Slots: landing_slot / steps are uint32 fields and int32 kernel buffers.
MAX_SLOTS = INT32_MAX
#: Episodes: the episode field is a uint32 (log_time = episode x 1e9 ns < 2^63 then holds too).
MAX_EPISODES = UINT32_MAX
MAX_EVAL_PATHS = UINT32_MAX  #: the evaluation path index is a uint32 field
MAX_SEED = 2**64 - 1  #: seeds feed numpy.random.SeedSequence and are stored as uint64

# ------------------------------------------------------------------ memory
CHUNK_EPISODES = 1000  #: episodes per kernel call (train(chunk_episodes=...))
MEMORY_ENV = "REPLICATION_MEMORY_LIMIT"


def memory_limit() -> int:
    """Bytes a run may plan to use: ``$REPLICATION_MEMORY_LIMIT`` (bytes, or with a K/M/G/T
    suffix), else half the physical memory."""
    text = os.environ.get(MEMORY_ENV, "").strip()
    if text:
        units = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
        mult = units.get(text[-1:].upper(), 1)
        digits = text[:-1] if mult > 1 else text
        try:
            value = float(digits) * mult
        except ValueError:
            value = float("nan")
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"{MEMORY_ENV}: expected a size such as 8G, got {text!r}")
        return int(value)
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2
    except (OSError, ValueError):  # pragma: no cover - not POSIX
        return 8 << 30


def _message_bytes(n_slots: int, eaves: int = 1) -> int:
    """Upper bound of one encoded Episode/Evaluation record (see
    :mod:`replication.io.dataset.codec`); a second eave adds two packed position arrays."""
    return (23 + 7 * 11 + 5 * (6 + 5 * n_slots) + 2 * (6 + 4 * n_slots)
            + (eaves - 1) * 2 * (6 + 5 * n_slots))


def memory_estimate(cfg: Any, optimum: bool = False,
                    paths: int | None = None) -> list[tuple[str, str, int]]:
    """(field, what, bytes) of every large table and buffer a run of cfg allocates, from the
    config alone (nothing is built). With ``optimum``, also the backward-induction tables of
    ``replication compare`` over ``paths`` eave paths."""
    s, l, e = cfg.scenario, cfg.learning, cfg.experiment
    k = int(round(s.plane_size_m / s.grid_spacing_m)) + 1
    eaves = getattr(s, "eave_count", 1)
    u, m = k * k, (s.eave_points * s.eave_points) ** eaves  # joint eave points (D35)
    n = s.n_slots
    t = n - 1 if l.time_aware else 1
    ep, p = l.episodes, e.eval_paths
    f_u, f_e, f_n = "scenario.grid_spacing_m", "scenario.eave_points", "scenario.flight_time_s"

    def largest(*pairs):  # the field whose factor dominates a product
        return max(pairs, key=lambda fp: fp[1])[0]

    q_field = largest((f_u, u), (f_e, m), ("learning.time_aware" if l.time_aware else f_u, t))
    # uav, eave int32 (a second eave's x and y int32 more); action int8; reward, secrecy float32
    per_slot = 4 + 4 + 1 + 4 + 4 + (eaves - 1) * 8
    evals = max(1, round(10_000 / e.eval_every)) if e.eval_every else 0
    out = [
        (q_field, f"Q-table ({t}, {u}, {m}, 5) float64, with its checkpoint and attachment "
                  "copies", 3 * t * u * m * 5 * 8),
        (largest((f_u, u), (f_e, m)), f"secrecy table ({u}, {m}) float64 and its temporaries",
         6 * u * m * 8),
        ("learning.episodes", f"per-episode summaries of {ep} episodes", 3 * ep * 41),
        (f_n, f"chunk buffers ({CHUNK_EPISODES}, {n})",
         CHUNK_EPISODES * (n * per_slot + _message_bytes(n, eaves))),
        ("experiment.eval_paths", f"evaluation buffers ({p}, {n}) x {max(evals, 1)} held",
         (p * n * (per_slot + 4 + 16) + evals * p * _message_bytes(n, eaves))
         if e.eval_every else 0),
    ]
    if optimum:
        pp = paths or 1
        out.append((largest((f_u, u), (f_e, m), (f_n, n)),
                     f"optimum tables ({n}, {u}, {m}) float64 + int8", n * u * m * 9))
        out.append(("--paths", f"clairvoyant tables ({pp} paths, {n}, {u})",
                    2 * n * u * 8 + pp * n * 8 * 4))
    return out


def check_memory(cfg: Any, optimum: bool = False, paths: int | None = None) -> int:
    """Raise ConfigError naming the dominant field if the estimate exceeds :func:`memory_limit`;
    return the estimate in bytes."""
    terms = memory_estimate(cfg, optimum, paths)
    total = sum(b for _, _, b in terms)
    limit = memory_limit()
    if total > limit:
        where, what, big = max(terms, key=lambda x: x[2])
        raise ConfigError(f"{where}: the run would need about {_size(total)} of memory "
                          f"({what}: {_size(big)}), more than the limit {_size(limit)} "
                          f"({MEMORY_ENV}, default half the physical memory)")
    return total


# ------------------------------------------------------------------ disk and total work
#: Bytes of a run's MCAP file, measured on ``replication train --no-rrd`` (zstd chunks) with
#: 20,000 episodes: per training episode (scalars and its evaluation's scalars) 22.7 bytes
#: (Sec. IV, 200 slots: 40,000 - 20,000 episodes with --log-steps none --eval-steps none),
#: per logged training slot 5.2 bytes (Sec. IV, --log-steps all - none; 4.5 on the 40-slot
#: small scenario), per stored evaluation slot 4.4 bytes (--eval-steps all - none); a fixed
#: part of 0.47 MB (config, tables, Q-table attachment). The constants round these up.
BYTES_PER_EPISODE = 32
BYTES_PER_LOGGED_SLOT = 8
BYTES_PER_EVAL_SLOT = 6
BYTES_FIXED = 1 << 20
#: a second eave (format version 3): two packed positions per logged or stored slot, at most
#: 5 bytes each before compression (an upper bound, not measured)
BYTES_PER_SLOT_EAVE2 = 10
#: A run may use at most this share of the free disk (the rest is the margin: the Rerun
#: recording, the partial folder's checkpoints, other writers).
DISK_SHARE = 0.8
#: A run estimated beyond either prints its estimate before it starts.
ANNOUNCE_BYTES = 1 << 30
#: The most tasks and slot-steps (episodes x (N - 1) of every training task) one ``replication
#: sweep`` or ``replication figures`` graph may hold without ``--allow-large``: the bundled
#: sweep has 165 tasks and 6.3e9 slot-steps, the full ``make figures`` about 3e10 slot-steps
#: (1e12 slot-steps is about 9 CPU-hours of the kernel, 33 ms per million slots).
MAX_TASKS = 10_000
MAX_SLOT_STEPS = 10**12


def dataset_bytes(cfg: Any, log_every: int, eval_steps: bool) -> int:
    """Estimated bytes of a run's dataset (see :data:`BYTES_PER_LOGGED_SLOT`): ``log_every``
    is the step-logging cadence K (0: none), ``eval_steps`` whether evaluations keep theirs."""
    e, n = cfg.learning.episodes, cfg.scenario.n_slots
    logged = -(-e // log_every) if log_every else 0
    every = cfg.experiment.eval_every
    evals = (e // every if every else 0) + 1
    eval_slots = evals * cfg.experiment.eval_paths * n if eval_steps else 0
    extra = BYTES_PER_SLOT_EAVE2 * (getattr(cfg.scenario, "eave_count", 1) - 1)
    return (BYTES_FIXED + e * BYTES_PER_EPISODE + logged * n * (BYTES_PER_LOGGED_SLOT + extra)
            + eval_slots * (BYTES_PER_EVAL_SLOT + extra))


def check_disk(estimate: int, free: int, where: str) -> None:
    """WorkTooLarge (one line, with the estimate) if ``estimate`` exceeds :data:`DISK_SHARE`
    of ``free`` bytes on the disk of ``where``."""
    if estimate > DISK_SHARE * free:
        raise WorkTooLarge(f"the run's dataset would take about {size_text(estimate)}, more "
                           f"than {DISK_SHARE:.0%} of the {size_text(free)} free on the disk "
                           f"of {where}; --allow-large runs it anyway")


def check_work(n_tasks: int, slot_steps: int, what: str) -> None:
    """WorkTooLarge (one line, with both numbers and their limits) beyond :data:`MAX_TASKS` or
    :data:`MAX_SLOT_STEPS`."""
    if n_tasks > MAX_TASKS or slot_steps > MAX_SLOT_STEPS:
        raise WorkTooLarge(f"{what} has {n_tasks} tasks (limit {MAX_TASKS}) and "
                           f"{slot_steps:.3g} slot-steps of training (limit "
                           f"{MAX_SLOT_STEPS:.3g}); --allow-large runs it anyway")


def size_text(b: int) -> str:
    """A byte count in words (``70 GB``)."""
    return _size(int(b))


def _size(b: int) -> str:
    for unit, k in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if b >= k:
            return f"{b / k:.3g} {unit}"
    return f"{b} bytes"
