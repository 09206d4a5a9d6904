"""The Rerun scene of a training run: timelines, entities, the blueprint, the static geometry
and the learning curves. Flights are drawn into it by :mod:`.flights`; :mod:`.recording` writes
the ``.rrd`` files from a run's MCAP dataset.

The functions here take plain numpy arrays (positions in metres) and a :class:`RunConfig`.
Everything is sent with ``send_columns``, one call per entity (never a per-step ``log``); only
the static scene uses ``log``.

**Timelines.**

=============== ============================================================================
``episode``     training episode index E (0-based); an evaluation ``ep_E`` sits at E, the
                number of training episodes before it
``step``        slot t = 1..N of a flight (D6)
``global_step`` E·N + t - 1: monotone over a run, so a latest-at query sees one flight at a
                time; an evaluation after E episodes shares the window of training episode E
=============== ============================================================================

**Entities** (metres, z up; ``{E}`` zero-padded to six digits; P = evaluation paths shown):

========================================== =============== ===================== ==========
entity                                     archetype       timelines             rows
========================================== =============== ===================== ==========
``world/plane/{boundary,grid}``            LineStrips3D    static                1
``world/{gu,start,landing,eave_area}``     Points3D        static                1
``episodes/{return,avg_secrecy_rate,xi,    Scalars         episode, global_step  1/episode
landed,steps}``
``evaluations/{return,avg_secrecy_rate,    Scalars         episode, global_step  1/eval.
landing_rate}`` (means over all paths)
``training/episode_{E}/{uav,eave}``        Points3D        episode, step,        N
                                                           global_step
``training/episode_{E}/path``              LineStrips3D    same                  1
(UAV path at H, eave path on the ground)
``training/episode_{E}/{reward,            Scalars         step, global_step     N
secrecy_rate}``
``evaluation/ep_{E}/...``                  as training, P instances per row (one per path)
``top/ground/world/...``                   2D copy         static                1
``top/ground/{training,evaluation}/        Points2D,       episode, step,        N/flight
{uav,eave,path}`` (one entity per kind)    LineStrips2D    global_step
========================================== =============== ===================== ==========

A run with two eavesdroppers (D35) adds ``.../eave2`` next to every ``.../eave`` (the second
eave, magenta; the first stays red), its paths in the same ``path`` entities (after the first
eave's), and the labelled starts ``world/{eave_start,eave2_start}`` ("eave 1", "eave 2", also
under ``top/ground/world``); a one-eave run's recording has none of them.

3D flight entities are cleared (recursive ``Clear``) at global_step (E+1)·N and, on the episode
timeline, where the next shown flight of the same kind starts, so scrubbing shows one flight;
the last training flight and the last evaluation are never cleared. On the ``step`` timeline
all shown flights overlay in 3D, while the top-down view shows the last one (see
:mod:`.flights`). On the episode timeline a flight's UAV and eave show their final (slot N)
positions, on step / global_step the positions in that slot.

**Blueprint** (:func:`blueprint`): 3D scene over the top-down view (``top/``, y flipped by a
static transform on ``top/ground`` so north is up) on the left; on the right two tabs of time
series, "per episode" (return, Eq. (8) secrecy rate, ξ / landed / landing rate, decisions) and
"per step" (r_t, R_sec[t]); the time panel opens on ``episode``.

**Ids.** Recording ids are uuid5 of the run's name/run/seed (and the episode selection), so
two recordings of the same data compare equal with ``rerun rrd compare``; the bytes differ
(chunk ids are time-based).
"""

from __future__ import annotations

import uuid

import numpy as np
import pandas as pd

import rerun as rr
import rerun.blueprint as rrb

from replication.config import RunConfig
from replication.model.mdp import eave_grid, uav_grid

APPLICATION_ID = "secure-uav-qlearning"
#: Namespace of the deterministic recording ids (uuid5 of the run's name, run and seed).
RECORDING_NAMESPACE = uuid.UUID("6f3c1d2e-5b7a-4c89-9e0f-2a1b3c4d5e6f")

#: entity name under ``episodes/`` -> summary column (:data:`.format.SUMMARY_COLUMNS`)
EPISODE_SCALARS = {"return": "episode_return", "avg_secrecy_rate": "avg_secrecy_rate", "xi": "xi",
                   "landed": "landed", "steps": "steps"}
EVAL_SCALARS = ("return", "avg_secrecy_rate", "landing_rate")  #: entities under evaluations/

UAV_COLOR = (31, 119, 180)
EAVE_COLOR = (214, 39, 40)
EAVE2_COLOR = (230, 0, 230)  #: the second eave (two eaves, D35): magenta
GU_COLOR = (44, 160, 44)
LANDING_COLOR = (148, 103, 189)
START_COLOR = (127, 127, 127)
GRID_COLOR = (190, 190, 190)
#: Per-path colours of evaluation flights (tab10 without the UAV blue and eave red).
PATH_COLORS = np.array([(255, 127, 14), (148, 103, 189), (23, 190, 207), (140, 86, 75),
                        (227, 119, 194), (188, 189, 34), (44, 160, 44), (127, 127, 127)],
                       dtype=np.uint8)
POINT_RADIUS, LINE_RADIUS = 1.4, 0.35  # [m], view defaults for flights


# ----------------------------------------------------------------------------- naming

def recording_id(cfg: RunConfig, selection: str = "") -> str:
    """Deterministic recording id: uuid5 of ``name/run/seed`` (plus a selection tag)."""
    e = cfg.experiment
    key = f"{e.name}/{e.run}/seed={e.seed}" + (f"/{selection}" if selection else "")
    return str(uuid.uuid5(RECORDING_NAMESPACE, key))


def _digits(cfg: RunConfig) -> int:
    return max(6, len(str(cfg.learning.episodes)))


def training_entity(cfg: RunConfig, episode: int) -> str:
    return f"training/episode_{episode:0{_digits(cfg)}d}"


def evaluation_entity(cfg: RunConfig, train_episode: int) -> str:
    return f"evaluation/ep_{train_episode:0{_digits(cfg)}d}"


TOP = "top/ground"  # 2D copies; the y-flip transform lives on this entity


# ----------------------------------------------------------------------------- blueprint

def blueprint(cfg: RunConfig):
    """Default layout: 3D scene and top-down view on the left, time series on the right
    (per-episode curves and per-step series in two tabs); the time panel starts on
    ``episode``."""
    s = cfg.scenario
    half = s.plane_size_m / 2
    h = s.altitude_m
    scene3d = rrb.Spatial3DView(
        name="3D scene", origin="/",
        contents=["+ /world/**", "+ /training/**", "+ /evaluation/**"],
        eye_controls=rrb.EyeControls3D(position=(-1.5 * half, -2.3 * half, 1.8 * h),
                                       look_target=(0.0, 0.1 * half, 0.3 * h),
                                       eye_up=(0.0, 0.0, 1.0)),
        line_grid=rrb.LineGrid3D(visible=False),
        defaults=[rr.Points3D.from_fields(radii=POINT_RADIUS),
                  rr.LineStrips3D.from_fields(radii=LINE_RADIUS)])
    margin = 0.08 * half
    top = rrb.Spatial2DView(
        name="top-down (x right, y up)", origin="/top",
        visual_bounds=rrb.VisualBounds2D(x_range=(-half - margin, half + margin),
                                         y_range=(-half - margin, half + margin)),
        defaults=[rr.Points2D.from_fields(radii=POINT_RADIUS),
                  rr.LineStrips2D.from_fields(radii=LINE_RADIUS)])

    whole = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                  end=rrb.TimeRangeBoundary.infinite()))

    def series(name, *contents, axis_x=None, legend=False):
        return rrb.TimeSeriesView(name=name, origin="/", contents=[f"+ /{c}" for c in contents],
                                  plot_legend=rrb.PlotLegend(visible=legend), axis_x=axis_x)

    per_episode = rrb.Vertical(
        series("episodic return", "episodes/return", "evaluations/return", axis_x=whole,
               legend=True),
        series("average secrecy rate Eq. (8) [bit/s/Hz]", "episodes/avg_secrecy_rate",
               "evaluations/avg_secrecy_rate", axis_x=whole, legend=True),
        series("ξ, landed, landing rate", "episodes/xi", "episodes/landed",
               "evaluations/landing_rate", axis_x=whole, legend=True),
        series("decisions per episode", "episodes/steps", axis_x=whole),
        name="per episode")
    per_step = rrb.Vertical(
        series("reward r_t", "training/**/reward", "evaluation/**/reward"),
        series("secrecy rate R_sec[t] [bit/s/Hz]", "training/**/secrecy_rate",
               "evaluation/**/secrecy_rate"),
        name="per step")
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(scene3d, top, row_shares=[3, 2]),
                       rrb.Tabs(per_episode, per_step), column_shares=[3, 2]),
        rrb.TimePanel(timeline="episode", state="collapsed"),  # the streams tree of
        # thousands of flight entities costs the viewer more than it shows
        collapse_panels=True)


# ----------------------------------------------------------------------------- static scene

def log_scene(rec, cfg: RunConfig) -> None:
    """Static geometry (Sec. II, IV): the plane and its grid, GU, start, landing, eave area."""
    s = cfg.scenario
    half, h = s.plane_size_m / 2, s.altitude_m
    coords = uav_grid(s).coords
    ecoords = eave_grid(s).coords
    square = np.array([(-half, -half), (half, -half), (half, half), (-half, half), (-half, -half)])
    lines = [np.array([(c, -half), (c, half)]) for c in coords] + [
        np.array([(-half, c), (half, c)]) for c in coords]
    eave_area = np.array([(x, y) for x in ecoords for y in ecoords])
    start, landing = np.array(s.uav_start_m), np.array(s.landing_m)

    def z(a, height):
        a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
        return np.column_stack([a, np.full(len(a), height)])

    rr.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True, recording=rec)
    rr.log("world/plane/boundary",
           rr.LineStrips3D([z(square, 0.0), z(square, h)], colors=[(90, 90, 90), GRID_COLOR],
                           radii=0.3, show_labels=False,
                           labels=["ground plane 100 m x 100 m", f"flight plane H = {h:g} m"]),
           static=True, recording=rec)
    rr.log("world/plane/grid", rr.LineStrips3D([z(l, 0.0) for l in lines], colors=GRID_COLOR,
                                               radii=0.08), static=True, recording=rec)
    rr.log("world/gu", rr.Points3D([(0.0, 0.0, 0.0)], colors=GU_COLOR, radii=2.0, labels="GU"),
           static=True, recording=rec)
    rr.log("world/start", rr.Points3D(z(start, h), colors=START_COLOR, radii=1.6, labels="start"),
           static=True, recording=rec)
    rr.log("world/landing", rr.Points3D(z(landing, h), colors=LANDING_COLOR, radii=2.0,
                                        labels="landing"), static=True, recording=rec)
    rr.log("world/eave_area", rr.Points3D(z(eave_area, 0.0), colors=(240, 150, 150), radii=0.5),
           static=True, recording=rec)
    eave_starts = [] if s.eave_count == 1 else [
        ("eave_start", s.eave_start_m, EAVE_COLOR, "eave 1"),
        ("eave2_start", s.eave2_start_m, EAVE2_COLOR, "eave 2")]
    for name, at, color, label in eave_starts:
        rr.log(f"world/{name}", rr.Points3D(z(at, 0.0), colors=color, radii=1.2, labels=label),
               static=True, recording=rec)

    # Top-down copies. 2D views draw y downwards: flip it once on TOP (hover shows true metres).
    rr.log(TOP, rr.Transform3D(mat3x3=[[1, 0, 0], [0, -1, 0], [0, 0, 1]]), static=True,
           recording=rec)
    rr.log(f"{TOP}/world/plane/boundary", rr.LineStrips2D([square], colors=(90, 90, 90), radii=0.3,
                                                           draw_order=1.0),
           static=True, recording=rec)
    rr.log(f"{TOP}/world/plane/grid", rr.LineStrips2D(lines, colors=GRID_COLOR, radii=0.08,
                                                       draw_order=0.0),
           static=True, recording=rec)
    rr.log(f"{TOP}/world/gu", rr.Points2D([(0.0, 0.0)], colors=GU_COLOR, radii=2.0, labels="GU",
                                          draw_order=40.0), static=True, recording=rec)
    rr.log(f"{TOP}/world/start", rr.Points2D([start], colors=START_COLOR, radii=1.6,
                                             labels="start", draw_order=40.0),
           static=True, recording=rec)
    rr.log(f"{TOP}/world/landing", rr.Points2D([landing], colors=LANDING_COLOR, radii=2.0,
                                               labels="landing", draw_order=40.0),
           static=True, recording=rec)
    rr.log(f"{TOP}/world/eave_area", rr.Points2D(eave_area, colors=(240, 150, 150), radii=0.5,
                                                 draw_order=2.0), static=True, recording=rec)
    for name, at, color, label in eave_starts:
        rr.log(f"{TOP}/world/{name}", rr.Points2D([at], colors=color, radii=1.2, labels=label,
                                                  draw_order=40.0), static=True, recording=rec)
    _log_series_styles(rec)


def _log_series_styles(rec) -> None:
    """Names, colours and aggregation of the learning curves (static)."""
    train, greedy = UAV_COLOR, tuple(int(c) for c in PATH_COLORS[0])  # blue / orange
    for entity, name, color in [
            ("episodes/return", "return", train), ("evaluations/return", "greedy return", greedy),
            ("episodes/avg_secrecy_rate", "R_sec avg", train),
            ("evaluations/avg_secrecy_rate", "greedy R_sec avg", greedy),
            ("episodes/xi", "ξ", (127, 127, 127)), ("episodes/landed", "landed", train),
            ("evaluations/landing_rate", "greedy landing rate", greedy),
            ("episodes/steps", "decisions", train)]:
        # where episodes outnumber pixels, plot their mean (a moving average, cf. Figs. 3-4)
        # rather than the default (min+max)/2, which turns the 0/1 'landed' into a flat 0.5
        rr.log(entity, rr.SeriesLines(names=name, colors=color, aggregation_policy="average"),
               static=True, recording=rec)


# ----------------------------------------------------------------------------- scalars

def time_column(name: str, values) -> object:
    """The index column of timeline ``name`` (a sequence timeline) for ``send_columns``."""
    return rr.TimeColumn(name, sequence=np.asarray(values, dtype=np.int64))


def log_episode_scalars(rec, summary: pd.DataFrame, n_slots: int) -> int:
    """Per-episode scalars (:data:`EPISODE_SCALARS`) of every row of ``summary`` on the
    ``episode`` and ``global_step`` timelines: one ``send_columns`` per scalar. Returns rows."""
    if len(summary) == 0:
        return 0
    ep = summary["episode"].to_numpy(np.int64)
    indexes = [time_column("episode", ep), time_column("global_step", ep * n_slots)]
    for name, column in EPISODE_SCALARS.items():
        values = summary[column].to_numpy().astype(np.float64)
        rec.send_columns(f"episodes/{name}", indexes=indexes,
                         columns=rr.Scalars.columns(scalars=values))
    return len(ep)


def log_evaluation_scalars(rec, train_episode, ret, avg_secrecy_rate, landing_rate,
                           n_slots: int) -> None:
    """Greedy-evaluation means (over all paths) at episode E = ``train_episode`` (arrays)."""
    ep = np.asarray(train_episode, dtype=np.int64)
    if ep.size == 0:
        return
    indexes = [time_column("episode", ep), time_column("global_step", ep * n_slots)]
    for name, values in zip(EVAL_SCALARS, (ret, avg_secrecy_rate, landing_rate)):
        rec.send_columns(f"evaluations/{name}", indexes=indexes,
                         columns=rr.Scalars.columns(scalars=np.asarray(values, np.float64)))
