"""Run configuration: frozen dataclasses by concern, with validation and TOML/JSON I/O.

Defaults are the values of the paper's Section IV unless a field's docstring says otherwise;
values the paper does not report are marked with their deviation-register entry (``D<n>``,
see ``paper/deviations.md``).

A run is fully described by one :class:`RunConfig`; its JSON form is stored inside every
dataset it produces.

Validation is declared here once: each field's type carries its range (``Annotated[float,
Meta(gt=0)]``; a float is always finite, see :mod:`replication.validation`), which checks every
table that becomes a config (unknown keys refused); :func:`validate` adds the relations between
fields (the grid, start and landing points, speeds and slots, the storage-type limits of
:mod:`replication.limits` and the memory estimate).
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import json
import math
import textwrap
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Annotated, Any, Literal, get_type_hints

import tomli_w

from replication.errors import ConfigError
from replication.limits import (INT32_MAX, MAX_AXIS_POINTS, MAX_EPISODES, MAX_EVAL_PATHS,
                                MAX_SEED, MAX_SLOTS, check_memory, memory_estimate,
                                memory_limit)
from replication.documents import MAX_DOCUMENT_BYTES, parse_document, read_document
from replication.validation import Meta, did_you_mean, fail, load_dataclass, short

__all__ = ["ConfigError", "ExperimentConfig", "FIELD_KEYS", "LearningConfig", "MOBILITY_FIELDS",
           "RewardConfig", "RunConfig", "ScenarioConfig", "check_memory", "field_docs",
           "load_config", "memory_estimate", "memory_limit", "parse_config_text", "save_config",
           "validate"]

# Field types with their ranges (checked by replication.validation; floats are finite).
Positive = Annotated[float, Meta(gt=0)]
NonNegative = Annotated[float, Meta(ge=0)]
Probability = Annotated[float, Meta(ge=0, le=1)]
Point = tuple[float, float]
FileName = Annotated[str, Meta(pattern=r"^(?!\.)[\w.\-]+\Z", max_length=200,
                               description="a non-empty file-name-safe string")]


@dataclass(frozen=True)
class ScenarioConfig:
    """Geometry, radio and timing of the system model (Sec. II-A and Sec. IV)."""

    plane_size_m: Positive = 100.0
    """Side of the square flight plane, centred on the GU at the origin [m] (Sec. IV)."""
    grid_spacing_m: Positive = 5.0
    """UAV grid interval Δd [m] (Sec. IV). The plane holds 21 x 21 points (D1)."""
    altitude_m: Positive = 50.0
    """UAV flight altitude H [m] (Sec. IV)."""
    uav_start_m: Point = (-30.0, -30.0)
    """UAV start (x_s, y_s) [m], constraint (9a) (Sec. IV)."""
    landing_m: Point = (30.0, 30.0)
    """Landing point (x_f, y_f) [m], constraint (9b) (Sec. IV)."""
    eave_start_m: Point = (-5.0, -5.0)
    """Eavesdropper start on the ground [m] (Sec. IV)."""
    eave_points: Annotated[int, Meta(ge=1, le=MAX_AXIS_POINTS,
                                    description="int32 eave point indices")] = 5
    """Eavesdropper area: eave_points x eave_points grid points centred on the origin (Sec. IV)."""
    eave_spacing_m: Positive = 5.0
    """Grid interval of the eavesdropper area [m] (Sec. IV)."""
    slot_s: Positive = 1.0
    """Slot length Δt [s] (Sec. IV)."""
    uav_speed_mps: Positive = 5.0
    """UAV speed V_u [m/s]; one move covers exactly one grid interval per slot (Sec. IV, D1)."""
    eave_speed_mps: Positive = 5.0
    """Eavesdropper speed V_e [m/s]; one move covers one eave-grid interval per slot (Sec. IV)."""
    tx_power_dbm: float = 30.0
    """UAV transmit power P [dBm] (Sec. IV)."""
    beta0_db: float = -30.0
    """Channel power gain at the 1 m reference distance β0 [dB] (Sec. IV)."""
    noise_dbm: float = -50.0
    """Thermal noise power σ² [dBm] (Sec. IV)."""
    flight_time_s: Positive = 200.0
    """Flight time T [s] (Sec. IV); N = T / Δt slots."""
    log_base: Annotated[float, Meta(gt=1)] = 2.0
    """Base of the logarithm in Eqs. (5)-(6); the paper writes log without a base (D2)."""
    eave_model: Literal["uniform", "lazy", "drift", "pursuit"] = "uniform"
    """How the eavesdropper moves (D34): ``uniform`` the paper's walk (D8); ``lazy`` stays put
    with probability eave_stay_p; ``drift`` takes the move eave_drift with probability
    eave_drift_bias; ``pursuit`` steps towards the UAV's ground projection with probability
    eave_pursuit_p; otherwise each moves as ``uniform``."""
    eave_stay_p: Probability = 0.5
    """``lazy``: probability that the eave stays put in a slot (D34)."""
    eave_drift: Literal["left", "right", "up", "down"] = "right"
    """``drift``: the direction of the drift (D34)."""
    eave_drift_bias: Probability = 0.5
    """``drift``: probability of the drift move in a slot (D34)."""
    eave_pursuit_p: Probability = 0.5
    """``pursuit``: probability of the step towards the UAV's ground projection (D34)."""
    eave_count: Annotated[int, Meta(ge=1, le=2, description="1 or 2 eavesdroppers")] = 1
    """Number of eavesdroppers; two walk independently, secrecy against the stronger (D35)."""
    eave2_start_m: Point = (5.0, 5.0)
    """Start of the second eavesdropper on the ground [m] (D35; used with eave_count = 2)."""

    @property
    def n_slots(self) -> int:
        """N = T / Δt (Sec. II-A)."""
        return int(round(self.flight_time_s / self.slot_s))


@dataclass(frozen=True)
class RewardConfig:
    """Reward shaping of Eqs. (16)-(17) (Sec. III-C and Sec. IV)."""

    r_pen: Annotated[float, Meta(le=0, description="a penalty")] = -100.0
    """Penalty for a move that would leave the plane (Sec. IV)."""
    r_f: NonNegative = 3000.0
    """One-time reward for reaching the landing point (Sec. IV; one-time per D7)."""
    zeta: NonNegative = 2250.0
    """Weight ζ of the GU-distance reward ζ/d_u in Eq. (16) [reward·m]. Not reported (D3); chosen
    by the calibration sweep (``replication.calibration``, rule in D3)."""
    eta: NonNegative = 30.0
    """Weight η of the landing-distance penalty in Eq. (16) [reward/m]. Not reported (D4)."""


@dataclass(frozen=True)
class LearningConfig:
    """Algorithm 1 hyperparameters (Sec. III-B/C and Sec. IV)."""

    alpha: Annotated[float, Meta(gt=0, le=1)] = 0.3
    """Learning rate α in Eq. (15) (Sec. IV, Fig. 2)."""
    gamma: Annotated[float, Meta(ge=0, lt=1)] = 0.99
    """Discount factor γ in Eq. (15) (Sec. IV)."""
    xi0: Probability = 1.0
    """Initial exploration probability ξ0 of Eq. (18)-(19) (Sec. IV)."""
    xi_f: Probability = 0.1
    """Lower bound ξ_f of the decay (19) (Sec. IV)."""
    q0: float = 3000.0
    """Initial Q value q0 of every state-action pair (Algorithm 1, line 1). The paper asks for a
    positive value but does not report it (D5); chosen by the calibration sweep."""
    episodes: Annotated[int, Meta(ge=1, le=MAX_EPISODES, description="the uint32 "
                                 "episode field of the logs")] = 200_000
    """Number of training episodes (Sec. IV: 180,000 for Fig. 2, 200,000 for Figs. 3-4)."""
    time_aware: bool = False
    """Add the slot index to the state (not in the paper; an extension, see D10)."""


@dataclass(frozen=True)
class ExperimentConfig:
    """Bookkeeping: names, root seed and evaluation cadence."""

    name: FileName = "default"
    """Experiment name; datasets go under ``data/runs/<name>/``."""
    run: FileName = "run"
    """Run name within the experiment (file stem of its dataset)."""
    seed: Annotated[int, Meta(ge=0)] = 0
    """Root seed of the run, fed to numpy.random.SeedSequence."""
    eval_every: Annotated[int, Meta(ge=0, le=MAX_EPISODES)] = 1000
    """Greedy evaluation cadence [episodes] (0 disables)."""
    eval_paths: Annotated[int, Meta(ge=1, le=MAX_EVAL_PATHS,
                                   description="the uint32 path field")] = 100
    """Number of fixed eavesdropper paths in each greedy evaluation."""


@dataclass(frozen=True)
class RunConfig:
    """Everything that defines one training run."""

    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    learning: LearningConfig = field(default_factory=LearningConfig)
    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)

    # ------------------------------------------------------------------ I/O
    def to_dict(self) -> dict[str, Any]:
        """The config as a JSON-ready dict. The eave-mobility fields (:data:`MOBILITY_FIELDS`)
        appear only when they differ from their defaults, so that a config of the paper's walk
        has the same dict (and stored form, task digest, dataset config) as before they
        existed."""
        d = json.loads(json.dumps(dataclasses.asdict(self)))
        for name, default in MOBILITY_DEFAULTS.items():
            if d["scenario"][name] == default:
                del d["scenario"][name]
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, data: Any) -> "RunConfig":
        """A validated RunConfig from a table (missing keys take the defaults); ConfigError (one
        line naming the key path) for an unknown key, a wrong type, a value out of range or
        fields that do not fit together."""
        cfg = load_dataclass(cls, data, root="config")
        _check_relations(cfg)
        return cfg

    def replace(self, **sections: dict[str, Any]) -> "RunConfig":
        """Return a copy with fields overridden, e.g. ``cfg.replace(learning={"alpha": 0.1})``."""
        d = self.to_dict()
        for sec, values in sections.items():
            if sec not in d:
                raise ConfigError(f"unknown config section {short(sec)}{did_you_mean(sec, d)}")
            d[sec].update(values)
        return RunConfig.from_dict(d)


SECTIONS = {f.name: f.type for f in fields(RunConfig)}
#: The scenario fields of the eave mobility models (D34-D35).
MOBILITY_FIELDS = ("eave_model", "eave_stay_p", "eave_drift", "eave_drift_bias",
                   "eave_pursuit_p", "eave_count", "eave2_start_m")
#: Their defaults in JSON form (the paper's single eave on the walk of D8).
MOBILITY_DEFAULTS = {name: json.loads(json.dumps(getattr(ScenarioConfig(), name)))
                     for name in MOBILITY_FIELDS}
#: Every ``"section.field"`` key of a RunConfig (the keys a grid, a sweep factor or a level use).
FIELD_KEYS = tuple(f"{sec}.{f.name}" for sec, tp in get_type_hints(RunConfig).items()
                   for f in fields(tp))


def field_key(key: Any, where: str = "", path: tuple = ()) -> tuple[str, str]:
    """(section, field) of a ``"section.field"`` key naming a RunConfig field; ConfigError
    ``<where>: <path>.<key>: unknown config key (did you mean ...?)`` otherwise."""
    if key not in FIELD_KEYS:
        raise fail(where, path + (key,), f"unknown config key{did_you_mean(key, FIELD_KEYS)}")
    sec, fld = key.split(".")
    return sec, fld


def _on_grid(v: float, spacing: float, half: float) -> bool:
    k = (v + half) / spacing
    if not math.isfinite(k):
        return False
    return abs(k - round(k)) < 1e-9 and -1e-9 <= v + half <= 2 * half + 1e-9


def validate(cfg: RunConfig) -> None:
    """Raise ConfigError (one line, naming the field) if cfg is not a runnable configuration:
    every field's declared type and range, then the relations between fields."""
    if not isinstance(cfg, RunConfig):
        raise ConfigError(f"config: expected a RunConfig, got {type(cfg).__name__}")
    load_dataclass(RunConfig, dataclasses.asdict(cfg), root="config")
    _check_relations(cfg)


def _check_relations(cfg: RunConfig) -> None:
    """The checks that involve more than one field's range (each field is already valid)."""
    s, l, e = cfg.scenario, cfg.learning, cfg.experiment

    def need(cond: bool, where: str, msg: str) -> None:
        if not cond:
            raise ConfigError(f"{where}: {msg}")

    k = s.plane_size_m / s.grid_spacing_m
    need(math.isfinite(k) and k + 1 <= MAX_AXIS_POINTS, "scenario.grid_spacing_m",
         f"plane_size_m / grid_spacing_m = {k:.4g} intervals per axis; at most "
         f"{MAX_AXIS_POINTS - 1} fit the int32 grid point indices")
    need(abs(k - round(k)) < 1e-9, "scenario.grid_spacing_m",
         f"must divide plane_size_m={s.plane_size_m} into whole intervals")
    need(s.plane_size_m / 2 <= INT32_MAX, "scenario.plane_size_m",
         f"positions are stored as sint32 metres; +-{s.plane_size_m / 2:.4g} m do not fit")
    need(abs(s.uav_speed_mps * s.slot_s - s.grid_spacing_m) < 1e-9, "scenario.uav_speed_mps",
         "V_u * slot_s must equal grid_spacing_m (one grid move per slot, D1)")
    need(abs(s.eave_speed_mps * s.slot_s - s.eave_spacing_m) < 1e-9, "scenario.eave_speed_mps",
         "V_e * slot_s must equal eave_spacing_m (one eave-grid move per slot)")
    n = s.flight_time_s / s.slot_s
    need(math.isfinite(n) and n <= MAX_SLOTS, "scenario.flight_time_s",
         f"flight_time_s / slot_s = {n:.4g} slots; at most {MAX_SLOTS} fit the uint32 "
         "landing_slot/steps fields and the int32 buffers")
    need(abs(n - round(n)) < 1e-9 and round(n) >= 2, "scenario.flight_time_s",
         "must be a whole number (>= 2) of slots")
    half = s.plane_size_m / 2
    for name in ("uav_start_m", "landing_m"):
        x, y = getattr(s, name)
        need(_on_grid(x, s.grid_spacing_m, half) and _on_grid(y, s.grid_spacing_m, half),
             f"scenario.{name}", f"({x}, {y}) is not a grid point of the plane")
    need((s.eave_points - 1) * s.eave_spacing_m / 2 <= INT32_MAX, "scenario.eave_spacing_m",
         "positions are stored as sint32 metres; the eave area does not fit")
    ehalf = (s.eave_points - 1) * s.eave_spacing_m / 2
    need(ehalf <= half + 1e-9, "scenario.eave_points",
         f"eave area (+-{ehalf} m) extends outside the plane (+-{half} m)")
    ex, ey = s.eave_start_m
    need(_on_grid(ex, s.eave_spacing_m, ehalf) and _on_grid(ey, s.eave_spacing_m, ehalf),
         "scenario.eave_start_m", f"({ex}, {ey}) is not a point of the eave area")
    if s.eave_count == 2:
        ex, ey = s.eave2_start_m
        need(_on_grid(ex, s.eave_spacing_m, ehalf) and _on_grid(ey, s.eave_spacing_m, ehalf),
             "scenario.eave2_start_m", f"({ex}, {ey}) is not a point of the eave area")
    sx, sy = s.uav_start_m
    fx, fy = s.landing_m
    moves = round((abs(fx - sx) + abs(fy - sy)) / s.grid_spacing_m)
    need(moves <= s.n_slots - 1, "scenario.flight_time_s",
         f"{s.n_slots} slots are too few to fly the {moves} grid moves from start to landing")
    need(l.xi_f <= l.xi0, "learning.xi0",
         f"need 0 <= xi_f <= xi0 <= 1, got xi0={l.xi0}, xi_f={l.xi_f}")
    need(e.seed <= MAX_SEED, "experiment.seed", f"must be in 0..2^64-1, got {short(e.seed)}")
    check_memory(cfg)


def load_config(path: str | Path) -> RunConfig:
    """Load a RunConfig from a .toml or .json file (missing keys take the defaults)."""
    p = Path(path)
    if p.suffix not in (".toml", ".json"):
        raise ConfigError(f"config file {p}: unsupported extension (use .toml or .json)")
    text = read_document(p, "config file", MAX_CONFIG_BYTES)
    return RunConfig.from_dict(parse_config_text(text, p.suffix, str(p)))


#: A config is a few hundred bytes; anything beyond this is refused before parsing.
MAX_CONFIG_BYTES = MAX_DOCUMENT_BYTES


def parse_config_text(text: bytes, suffix: str, where: str = "config") -> Any:
    """The dict of a .toml/.json config text; ConfigError (one line) for anything else,
    duplicate JSON keys, deep nesting and long dotted keys included (bounded before parsing,
    :func:`replication.documents.parse_document`)."""
    return parse_document(text, suffix, f"config file {where}")


def save_config(cfg: RunConfig, path: str | Path) -> None:
    """Write cfg as .toml or .json (by extension)."""
    p = Path(path)
    if p.suffix == ".toml":
        p.write_text(tomli_w.dumps(cfg.to_dict()))
    else:
        p.write_text(cfg.to_json() + "\n")


@functools.lru_cache(maxsize=None)
def field_docs(cls) -> dict[str, str]:
    """The docstring written under each field of a config dataclass (for CLI help); parsed from
    the source once per class (every ``replication`` command builds its parser anew)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for stmt, nxt in zip(body, body[1:]):
        if (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)
                and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)):
            docs[stmt.target.id] = " ".join(nxt.value.value.split())
    return docs
