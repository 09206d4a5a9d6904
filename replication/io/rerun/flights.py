"""Flights drawn into the Rerun scene (:mod:`.scene`: entities, timelines, blueprint): a 3D
entity tree per training episode or evaluation, and the top-down copies of each kind.

:class:`FlightArrays` holds the step arrays of n flights in metres, as
:func:`replication.data.load_steps` and :func:`~replication.data.load_evaluation_steps` return
them; the slots go into ``send_columns`` as columns (a loop over flights, never over steps).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import rerun as rr

from replication.config import RunConfig
from replication.io.rerun.scene import (EAVE2_COLOR, EAVE_COLOR, PATH_COLORS, TOP, UAV_COLOR,
                                        evaluation_entity, time_column, training_entity)

#: The step arrays drawn (``action`` is not).
STEP_FIELDS = ("uav_x", "uav_y", "eave_x", "eave_y", "reward", "secrecy_rate")
#: The second eave's positions, drawn when a run has two eaves (D35).
EAVE2_FIELDS = ("eave2_x", "eave2_y")


@dataclass
class FlightArrays:
    """Step arrays of n flights of N slots each, all (n, N) in slot order (D6).

    Positions in metres (UAV at altitude H, eave on the ground); ``reward`` is r_t received on
    arriving in slot t (0 in slot 1), ``secrecy_rate`` is R_sec[t] of Eq. (7) [bit/s/Hz].
    ``eave2_x`` / ``eave2_y``: the second eave's positions (two eaves, D35), else None.
    """

    uav_x: np.ndarray
    uav_y: np.ndarray
    eave_x: np.ndarray
    eave_y: np.ndarray
    reward: np.ndarray
    secrecy_rate: np.ndarray
    eave2_x: np.ndarray | None = None
    eave2_y: np.ndarray | None = None

    def __post_init__(self):
        shape = np.shape(self.uav_x)
        if (self.eave2_x is None) != (self.eave2_y is None):
            raise ValueError("FlightArrays: eave2_x and eave2_y go together")
        for name in self.fields():
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.ndim != 2 or arr.shape != shape:
                raise ValueError(f"FlightArrays.{name}: expected shape {shape}, got {arr.shape}")
            setattr(self, name, arr)

    @property
    def two_eaves(self) -> bool:
        return self.eave2_x is not None

    def fields(self) -> tuple[str, ...]:
        """The arrays held: :data:`STEP_FIELDS` (+ :data:`EAVE2_FIELDS`)."""
        return STEP_FIELDS + (EAVE2_FIELDS if self.two_eaves else ())

    def __len__(self) -> int:
        return self.uav_x.shape[0]

    @property
    def n_slots(self) -> int:
        return self.uav_x.shape[1]

    def take(self, rows) -> "FlightArrays":
        return FlightArrays(**{k: getattr(self, k)[rows] for k in self.fields()})

    @classmethod
    def from_mapping(cls, data: Mapping[str, np.ndarray]) -> "FlightArrays":
        """From a mapping with the :data:`STEP_FIELDS` keys (e.g. ``data.load_steps``), and the
        :data:`EAVE2_FIELDS` when it has them."""
        missing = [k for k in STEP_FIELDS if k not in data]
        if missing:
            raise ValueError(f"step arrays lack {', '.join(missing)}")
        names = STEP_FIELDS + (EAVE2_FIELDS if EAVE2_FIELDS[0] in data else ())
        return cls(**{k: data[k] for k in names})


# ----------------------------------------------------------------------------- drawing
def _points(x: np.ndarray, y: np.ndarray, z: float | None) -> np.ndarray:
    """(N·P, 2 or 3) positions, row-major by slot (a row = one slot's P flights)."""
    x, y = x.T.reshape(-1), y.T.reshape(-1)
    if z is None:
        return np.column_stack([x, y])
    return np.column_stack([x, y, np.full(len(x), z)])


def _step_major(flights: FlightArrays, altitude: float | None):
    """(N·P, 2 or 3) positions of UAV, eave and (None for one eave) eave 2, row-major by slot;
    with ``altitude`` the UAV gets z = H and the eaves z = 0."""
    ground = None if altitude is None else 0.0
    eave2 = (_points(flights.eave2_x, flights.eave2_y, ground) if flights.two_eaves
             else None)
    return (_points(flights.uav_x, flights.uav_y, altitude),
            _points(flights.eave_x, flights.eave_y, ground), eave2)


def _paths(x: np.ndarray, y: np.ndarray, z: float | None) -> np.ndarray:
    """(P, N, 2 or 3) paths of P flights."""
    if z is None:
        return np.stack([x, y], axis=-1)
    return np.stack([x, y, np.full_like(x, z)], axis=-1)


def _strips(flights: FlightArrays, altitude: float | None) -> list[np.ndarray]:
    """The P UAV paths, the P eave paths, then (two eaves) the P eave-2 paths, each
    (N, 2 or 3)."""
    ground = None if altitude is None else 0.0
    out = [*_paths(flights.uav_x, flights.uav_y, altitude),
           *_paths(flights.eave_x, flights.eave_y, ground)]
    if flights.two_eaves:
        out += [*_paths(flights.eave2_x, flights.eave2_y, ground)]
    return out


def _strip_colors(flights: FlightArrays, colors) -> np.ndarray:
    """Colours of :func:`_strips`: the UAV colours, eave red, eave-2 magenta."""
    p = len(flights)
    parts = [colors, np.tile(np.asarray([EAVE_COLOR], np.uint8), (p, 1))]
    if flights.two_eaves:
        parts.append(np.tile(np.asarray([EAVE2_COLOR], np.uint8), (p, 1)))
    return np.concatenate(parts)


def _log_flight(rec, entity: str, episode: int, flights: FlightArrays, altitude: float,
                colors, clear_episode: int | None, clear: bool) -> None:
    """One 3D entity tree for P >= 1 flights that share episode E (P instances per row)."""
    p, n = flights.uav_x.shape
    step = np.arange(1, n + 1, dtype=np.int64)
    gstep = episode * n + step - 1
    flight_idx = [time_column("episode", np.full(n, episode)), time_column("step", step),
                  time_column("global_step", gstep)]
    scalar_idx = [time_column("step", step), time_column("global_step", gstep)]
    once_idx = [time_column("episode", [episode]), time_column("step", [1]),
                time_column("global_step", [gstep[0]])]
    lengths = np.full(n, p)
    uav3, eave3, eave2_3 = _step_major(flights, altitude)
    red = np.asarray([EAVE_COLOR], np.uint8)
    send = rec.send_columns  # radii come from the views' defaults (see blueprint)
    send(f"{entity}/uav", indexes=flight_idx, columns=rr.Points3D.columns(
        positions=uav3, colors=np.tile(colors, (n, 1))).partition(lengths))
    send(f"{entity}/eave", indexes=flight_idx, columns=rr.Points3D.columns(
        positions=eave3, colors=np.tile(red, (n * p, 1))).partition(lengths))
    if eave2_3 is not None:
        send(f"{entity}/eave2", indexes=flight_idx, columns=rr.Points3D.columns(
            positions=eave2_3, colors=np.tile(np.asarray([EAVE2_COLOR], np.uint8), (n * p, 1)))
            .partition(lengths))
    strips = _strips(flights, altitude)
    send(f"{entity}/path", indexes=once_idx, columns=rr.LineStrips3D.columns(
        strips=strips, colors=_strip_colors(flights, colors)).partition([len(strips)]))
    send(f"{entity}/reward", indexes=scalar_idx, columns=rr.Scalars.columns(
        scalars=flights.reward.T.reshape(-1)).partition(lengths))
    send(f"{entity}/secrecy_rate", indexes=scalar_idx, columns=rr.Scalars.columns(
        scalars=flights.secrecy_rate.T.reshape(-1)).partition(lengths))
    if clear:
        idx = [time_column("global_step", [gstep[-1] + 1])]
        if clear_episode is not None:
            idx.append(time_column("episode", [clear_episode]))
        send(entity, indexes=idx, columns=rr.Clear.columns(is_recursive=[True]))


def _log_top(rec, kind: str,
             flights: Sequence[tuple[int, FlightArrays, np.ndarray]]) -> None:
    """Top-down copies of one kind of flights (``training`` / ``evaluation``) in ONE entity
    per component, ``top/ground/<kind>/{uav,eave,path}`` (and ``eave2`` with two eaves): on
    the episode and global_step timelines latest-at shows the latest flight by itself (cleared
    on global_step where it ends, except the last); on ``step`` it shows the last flight.

    One entity per flight would overlay them on ``step`` as in 3D, but the viewer gives every
    2D entity its own depth offset, and under WebGL (no WebGPU) thousands of them visibly
    displace points (rerun-io/rerun#4787)."""
    if not flights:
        return
    root = f"{TOP}/{kind}"
    eps, steps, gsteps, lengths, uav, eave, eave2, ucol = [], [], [], [], [], [], [], []
    strips, scol, slen = [], [], []
    for ep, f, colors in flights:  # a loop over flights; slots go in as columns
        p, n = f.uav_x.shape
        u2, e2, e2b = _step_major(f, None)
        eps.append(np.full(n, ep))
        steps.append(np.arange(1, n + 1))
        gsteps.append(ep * n + np.arange(n))
        lengths.append(np.full(n, p))
        uav.append(u2)
        eave.append(e2)
        if e2b is not None:
            eave2.append(e2b)
        ucol.append(np.tile(colors, (n, 1)))
        one = _strips(f, None)
        strips += one
        scol.append(_strip_colors(f, colors))
        slen.append(len(one))
    lengths = np.concatenate(lengths)
    idx = [time_column("episode", np.concatenate(eps)), time_column("step", np.concatenate(steps)),
           time_column("global_step", np.concatenate(gsteps))]
    rec.send_columns(f"{root}/uav", indexes=idx, columns=rr.Points2D.columns(
        positions=np.concatenate(uav), colors=np.concatenate(ucol)).partition(lengths))
    for name, pts, color in (("eave", eave, EAVE_COLOR), ("eave2", eave2, EAVE2_COLOR)):
        if not pts:
            continue
        pts = np.concatenate(pts)
        rec.send_columns(f"{root}/{name}", indexes=idx, columns=rr.Points2D.columns(
            positions=pts, colors=np.tile(np.asarray([color], np.uint8), (len(pts), 1)))
            .partition(lengths))
    first = [(ep, f.n_slots) for ep, f, _ in flights]
    rec.send_columns(f"{root}/path", indexes=[
        time_column("episode", [ep for ep, _ in first]), time_column("step", np.ones(len(first))),
        time_column("global_step", [ep * n for ep, n in first])],
        columns=rr.LineStrips2D.columns(strips=strips, colors=np.concatenate(scol))
        .partition(slen))
    if len(first) > 1:
        ends = [(ep + 1) * n for ep, n in first[:-1]]
        rec.send_columns(root, indexes=[time_column("global_step", ends)],
                         columns=rr.Clear.columns(is_recursive=np.ones(len(ends), bool)))


def log_training_flights(rec, cfg: RunConfig, episodes: Sequence[int],
                         flights: FlightArrays) -> None:
    """Training flights: a 3D entity tree per episode (``training/episode_{E}``) and the
    top-down copies (``top/ground/training``). ``episodes`` (n,) ascending episode indices,
    ``flights`` their (n, N) step arrays."""
    episodes = np.asarray(episodes, dtype=np.int64)
    if len(episodes) != len(flights):
        raise ValueError(f"{len(episodes)} episode indices for {len(flights)} flights")
    color = np.asarray([UAV_COLOR], np.uint8)
    top = []
    for i, ep in enumerate(episodes):  # one loop over episodes; the steps go in as columns
        last = i == len(episodes) - 1
        one = flights.take([i])
        _log_flight(rec, training_entity(cfg, int(ep)), int(ep), one, cfg.scenario.altitude_m,
                    color, clear_episode=None if last else int(episodes[i + 1]), clear=not last)
        top.append((int(ep), one, color))
    _log_top(rec, "training", top)


def log_evaluation_flights(rec, cfg: RunConfig,
                           evaluations: Sequence[tuple[int, FlightArrays]]) -> None:
    """Greedy rollouts after E training episodes: a 3D entity tree per evaluation
    (``evaluation/ep_{E}``) holding its P paths as P instances (colours by path index), and
    the top-down copies (``top/ground/evaluation``)."""
    top = []
    for i, (ep, flights) in enumerate(evaluations):
        last = i == len(evaluations) - 1
        colors = PATH_COLORS[np.arange(len(flights)) % len(PATH_COLORS)]
        _log_flight(rec, evaluation_entity(cfg, int(ep)), int(ep), flights,
                    cfg.scenario.altitude_m, colors,
                    clear_episode=None if last else int(evaluations[i + 1][0]), clear=not last)
        top.append((int(ep), flights, colors))
    _log_top(rec, "evaluation", top)
