"""Learner options: the one validator of a :class:`~replication.learning.variant.Variant`,
wherever its options come from (a TOML/JSON table of a sweep spec or the ablation plan, a task
spec, or code), with the run config's limits (:meth:`Variant.from_dict`, :meth:`Variant.check`
call it).

Three layers, each declared once:

* **each option's type and range** — the Variant field's type; an option that replaces a run
  config field (:data:`CONFIG_FIELD`: ``r_f`` for ``reward.r_f``...) takes that field's declared
  range, the others take :data:`OWN_LIMITS`; floats are finite;
* **relations between options** — γ = 1 needs a finite horizon;
* **against the config it trains on** (given ``config``) — the learner's effective run config
  (the config with the learner's replacements, ``time_aware`` included) passes the run config's
  validation, memory estimate included, and the tables' checks ``train`` applies
  (:func:`replication.model.mdp.check_tables`); the learner's own reward (its weights w_sec,
  c_rd, c_pbs, the landing step, the hover tail) keeps every return and Q value below
  :data:`~replication.model.mdp.RETURN_BOUND`, so that training cannot produce NaN or inf.

A Q-table that holds NaN or inf anyway is never scored (:func:`check_scoreable`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from typing import Annotated, Any, Literal

import numpy as np

from replication.config import RunConfig
from replication.errors import ConfigError, RunFailed
from replication.model.mdp import RETURN_BOUND, Tables, build_tables, check_tables
from replication.validation import Meta, load_dataclass

#: Options that replace a run-config field take its declared type and range.
CONFIG_FIELD = {"eta": "reward.eta", "r_pen": "reward.r_pen", "r_f": "reward.r_f",
                "q0": "learning.q0", "alpha": "learning.alpha", "xi_f": "learning.xi_f",
                "time_aware": "learning.time_aware"}
#: The largest slack resolution K (K + 2 rows of Q).
MAX_SLACK_LEVELS = 1000
#: The ranges of the other options (the types are the Variant's; floats are finite).
OWN_LIMITS = {
    "gamma": Annotated[float, Meta(ge=0, le=1)],
    "landing_mode": Literal[0, 1, 2],
    "alpha_mode": Literal[0, 1],
    "omega": Annotated[float, Meta(gt=0)],
    "xi_step": Annotated[float, Meta(ge=0)],
    "xi_mult": Annotated[float, Meta(gt=0, le=1)],
    "slack_levels": Annotated[int, Meta(ge=0, le=MAX_SLACK_LEVELS)],
    "deadline": Literal[0, 1, 2],
    "deadline_penalty": Annotated[float, Meta(ge=0)],
}


def _config_type(key: str) -> Any:
    sec, fld = key.split(".")
    section = typing.get_type_hints(RunConfig)[sec]
    return typing.get_type_hints(section, include_extras=True)[fld]


@functools.lru_cache(maxsize=None)
def _types(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    out = {}
    for name in {**CONFIG_FIELD, **OWN_LIMITS}:
        tp = _config_type(CONFIG_FIELD[name]) if name in CONFIG_FIELD else OWN_LIMITS[name]
        optional = type(None) in typing.get_args(hints[name])
        out[name] = typing.Optional[tp] if optional else tp
    return out


def from_dict(cls: type, data: Any, where: str = "learner", config: RunConfig | None = None,
              episodes: int | None = None):
    """A ``cls`` (Variant) from a table: unknown keys, wrong types and values out of range are
    one-line ConfigErrors naming ``<where>.<option>``; then :func:`check`."""
    variant = load_dataclass(cls, data, types=_types(cls), root=where, prefix=where)
    _check_relations(variant, where)
    if config is not None:
        check_against(variant, config, where, episodes=episodes)
    return variant


def check(variant: Any, where: str = "learner", config: RunConfig | None = None,
          tables: Tables | None = None, episodes: int | None = None) -> None:
    """Refuse (one-line ConfigError) a Variant however it was built: its options' ranges and
    relations, and with ``config`` the limits of the run it would train (see the module
    docstring); ``tables`` are ``config``'s if already built, ``episodes`` the most episodes it
    trains (default the config's)."""
    load_dataclass(type(variant), dataclasses.asdict(variant), types=_types(type(variant)),
                   root=where, prefix=where)
    _check_relations(variant, where)
    if config is not None:
        check_against(variant, config, where, tables, episodes)


def _check_relations(v: Any, where: str) -> None:
    if not (v.gamma is None or v.gamma < 1 or not v.end_bootstrap or v.time_aware or v.mask):
        raise ConfigError(f"{where}.gamma: γ = 1 needs a finite horizon (time_aware, mask, or "
                          "end_bootstrap = false)")
    if v.slack_levels and v.time_aware:
        raise ConfigError(f"{where}.slack_levels: the slack feature replaces the slot axis; "
                          "it cannot be combined with time_aware")


def effective_config(v: Any, config: RunConfig) -> RunConfig:
    """``config`` with the learner's replacements (the fields of :data:`CONFIG_FIELD` it sets, and
    γ where below 1: a run config's γ is in [0, 1)); a ConfigError names the option."""
    changes: dict[str, dict] = {}
    for name, key in {**CONFIG_FIELD, "gamma": "learning.gamma"}.items():
        value = getattr(v, name)
        if value is not None and not (name == "gamma" and value >= 1):
            sec, fld = key.split(".")
            changes.setdefault(sec, {})[fld] = value
    return config.replace(**changes)


def _renamed(exc: ConfigError, where: str) -> ConfigError:
    """A run-config message ``reward.r_f: ...`` as the learner's ``<where>.r_f: ...``."""
    msg = str(exc)
    for name, key in {**CONFIG_FIELD, "gamma": "learning.gamma"}.items():
        if msg.startswith(key + ":"):
            return ConfigError(f"{where}.{name}{msg[len(key):]}")
    return ConfigError(f"{where}: {msg}")


def check_against(v: Any, config: RunConfig, where: str = "learner",
                  tables: Tables | None = None, episodes: int | None = None) -> None:
    """The limits of training ``v`` on ``config`` (see the module docstring)."""
    try:
        eff = effective_config(v, config)
    except ConfigError as exc:
        if v.time_aware and _fits(dataclasses.replace(v, time_aware=False), config):
            # the slot axis is what does not fit (the estimate names the largest factor)
            raise ConfigError(f"{where}.time_aware: {str(exc).split(': ', 1)[1]}") from None
        raise _renamed(exc, where) from None
    try:
        tables = tables if tables is not None else build_tables(config)
        check_tables(eff, tables)
    except ConfigError as exc:
        raise _renamed(exc, where) from None
    _check_bounds(v, eff, tables, where, episodes or eff.learning.episodes)


def _fits(v: Any, config: RunConfig) -> bool:
    try:
        effective_config(v, config)
    except ConfigError:
        return False
    return True


def _check_bounds(v: Any, cfg: RunConfig, tables: Tables, where: str, episodes: int) -> None:
    """Every return and Q value of the learner's reward stays below RETURN_BOUND: a reward is
    bounded by the sum of its terms' bounds (Eqs. (16)-(17) with the learner's weights; the
    landing step pays r_f, with land_sec w_sec R_sec, with shaping −c_pbs Φ), a return by N
    rewards, a Q value by max(|q0|, target / (1 − γ)) for γ < 1 and by |q0| + target x updates
    for any γ (one update moves it by at most α target), where a target is one reward (N with
    the hover tail of landing mode 1)."""
    r, n = cfg.reward, tables.n_slots
    gamma = cfg.learning.gamma if v.gamma is None else v.gamma
    q0 = cfg.learning.q0
    with np.errstate(all="ignore"):
        sec = float(tables.secrecy.max())
        rd = float(np.abs(tables.r_d).max())
        dl = float(tables.d_l.max())
        terms = {"w_sec": abs(v.w_sec) * sec, "c_rd": abs(v.c_rd) * rd,
                 "c_pbs": abs(v.c_pbs) * (1 + gamma) * rd, "eta": r.eta * dl,
                 "r_pen": abs(r.r_pen),
                 "deadline_penalty": abs(v.deadline_penalty) if v.deadline else 0.0}
        landing = {"r_f": abs(r.r_f), "w_sec": abs(v.w_sec) * sec if v.land_sec else 0.0,
                   "c_pbs": abs(v.c_pbs) * rd}
        step, land = math.fsum(terms.values()), math.fsum(landing.values())
        per_step = max(step, land)
        culprit = max(landing, key=landing.get) if land > step else max(terms, key=terms.get)
        ret = per_step * n
        if not ret <= RETURN_BOUND:
            raise ConfigError(f"{where}.{culprit}: an episode return may reach {ret:.3g} "
                              f"({n} slots x {per_step:.3g}), beyond {RETURN_BOUND:g}")
        target = ret if v.landing_mode == 1 else per_step
        bounds = [abs(q0) + target * float(episodes) * (n - 1)]
        if gamma < 1:
            bounds.append(max(abs(q0), target / (1.0 - gamma)))
        q_bound = min(bounds)
        if not q_bound <= RETURN_BOUND:
            name = "q0" if abs(q0) > RETURN_BOUND else culprit
            raise ConfigError(f"{where}.{name}: Q values may reach {q_bound:.3g}, beyond "
                              f"{RETURN_BOUND:g}")


def check_scoreable(q: np.ndarray) -> None:
    """RunFailed if a trained Q-table holds NaN or inf (its greedy policy would be an artefact of
    the overflow, not of learning): it is not scored."""
    if not np.isfinite(q).all():
        bad = int(q.size - np.isfinite(q).sum())
        raise RunFailed(f"the trained Q-table holds {bad} NaN or infinite entries: not scored "
                        "(a learner option beyond the limits of its config?)")
