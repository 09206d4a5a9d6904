"""Scenario sweep: every policy of the comparison, one factor at a time around a base scenario.

A sweep spec is a TOML file (the bundled one: ``replication/experiments/sensitivity.toml``):

=====================  ==========================================================================
key                    meaning
=====================  ==========================================================================
``description``        one line
``seeds``              training seeds of every learner (non-empty list of integers >= 0)
``episodes``           training episodes per learner run
``paths``              sampled eave paths of the clairvoyant bound, per scenario
``path_seed``          root seed of those paths
``[base.<section>]``   overrides of the default :class:`~replication.config.RunConfig`
``[learners.<name>]``  ``preset = "paper"`` (``Variant()``) or ``"solver"`` (``SOLVER``), and
                       optional :class:`~replication.learning.variant.Variant` fields on top
``[factors.<name>]``   ``label``, ``levels`` and either ``key = "section.field"`` (levels are
                       values) or levels that are tables ``{"section.field" = value, ...}``;
                       optional ``x`` (one number per level, the plotted value)
``[quick]``            ``seeds``, ``episodes``, ``paths`` and ``[quick.factors.<name>]`` with
                       ``levels`` (and ``x``): only the factors named there run
=====================  ==========================================================================

Every level is a full RunConfig, validated before anything runs; an unknown key, an empty list
or an invalid scenario is a :class:`~replication.errors.ConfigError` (one line).

Tasks (run by :func:`replication.study.executor.run_tasks`, cached by digest): one per scenario
for the baselines (straight line, fly-hover-fly, open-loop and online optimum, exact; the
clairvoyant bound on ``paths`` sampled paths from ``path_seed``) and one per scenario x learner
x seed (trained, then scored exactly by :func:`~replication.learning.variant.exact_outcome`).
A scenario shared by several factors (the base) runs once.

The table (:data:`COLUMNS`) has one row per factor level x policy x seed (baselines: one row,
seed empty); the base scenario appears under every factor with the same numbers.
``gap_closed`` = (rate - straight line) / (online optimum - straight line) of its scenario.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..config import RunConfig, check_memory
from ..errors import ConfigError
from ..learning.variant import SOLVER, Variant, exact_outcome, train_variant
from ..model import optimum
from ..model.mdp import build_tables, sample_eave_paths
from ..storage.atomic import atomic_open
from .executor import run_tasks, spec_rng, versioned

BUNDLED = "sensitivity"
PRESETS = {"paper": Variant(), "solver": SOLVER}
BASELINES = ("straight_line", "fly_hover_fly", "open_loop_optimum", "online_optimum",
             "clairvoyant_optimum")
COLUMNS = ("factor", "factor_label", "level", "scenario", "base", "policy", "seed",
           "avg_secrecy_rate", "landing_probability", "gap_closed", "exact", "n_paths",
           "episodes", "n_slots")

_SPEC_KEYS = {"description", "seeds", "episodes", "paths", "path_seed", "base", "learners",
              "factors", "quick"}
_FACTOR_KEYS = {"label", "key", "levels", "x"}
_QUICK_KEYS = {"seeds", "episodes", "paths", "factors"}
_QUICK_FACTOR_KEYS = {"levels", "x"}
_SECTIONS = ("scenario", "reward", "learning")  # what a task's config holds


@dataclass(frozen=True)
class Scenario:
    label: str            # "base" or "<factor>=<x>"
    config: RunConfig
    changes: tuple        # (("section.field", value), ...) applied to the base


@dataclass(frozen=True)
class Level:
    factor: str
    factor_label: str
    x: float
    scenario: Scenario


@dataclass(frozen=True)
class SweepSpec:
    name: str
    description: str
    base: RunConfig
    levels: tuple[Level, ...]
    learners: tuple[tuple[str, Variant], ...]
    seeds: tuple[int, ...]
    episodes: int
    paths: int
    path_seed: int
    quick: bool

    @property
    def scenarios(self) -> list[Scenario]:
        """Distinct scenarios, first appearance order."""
        seen: dict[str, Scenario] = {}
        for lv in self.levels:
            seen.setdefault(lv.scenario.label, lv.scenario)
        return list(seen.values())

    @property
    def factors(self) -> list[str]:
        return list(dict.fromkeys(lv.factor for lv in self.levels))


# ------------------------------------------------------------------ loading and validation

def _config_dict(cfg: RunConfig) -> dict:
    d = cfg.to_dict()
    return {k: d[k] for k in _SECTIONS}


def _table(v, where: str) -> dict:
    if not isinstance(v, dict):
        raise ConfigError(f"{where}: expected a table, got {type(v).__name__}")
    return v


def _unknown(d: dict, known: set, where: str) -> None:
    for k in d:
        if k not in known:
            raise ConfigError(f"{where}: unknown key '{k}' (known: {', '.join(sorted(known))})")


def _int_list(v, where: str) -> tuple[int, ...]:
    if not isinstance(v, list) or not v:
        raise ConfigError(f"{where}: expected a non-empty list of integers, got {v!r}")
    for s in v:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ConfigError(f"{where}: expected integers >= 0, got {s!r}")
    if len(set(v)) != len(v):
        raise ConfigError(f"{where}: repeated values in {v!r}")
    return tuple(v)


def _positive_int(v, where: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise ConfigError(f"{where}: expected an integer >= 1, got {v!r}")
    return v


def _fmt(v) -> str:
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    return str(v)


def _learner(name: str, table: dict, where: str) -> Variant:
    table = dict(_table(table, where))
    preset = table.pop("preset", "paper")
    if preset not in PRESETS:
        raise ConfigError(f"{where}.preset: unknown preset {preset!r} (choose from "
                          f"{', '.join(PRESETS)})")
    if not table:
        return PRESETS[preset]
    base = {k: v for k, v in PRESETS[preset].to_dict().items() if v is not None}
    return Variant.from_dict({**base, **table}, where)


def _level_changes(factor: dict, level, where: str) -> tuple:
    if "key" in factor:
        if isinstance(level, dict):
            raise ConfigError(f"{where}: with 'key' a level is a value, got a table")
        return ((factor["key"], level),)
    if not isinstance(level, dict) or not level:
        raise ConfigError(f"{where}: without 'key' a level is a table "
                          "{\"section.field\" = value, ...}, got " + repr(level))
    return tuple(level.items())


def _apply(base: RunConfig, changes: tuple, where: str) -> RunConfig:
    d = base.to_dict()
    for key, value in changes:
        if not isinstance(key, str) or key.count(".") != 1:
            raise ConfigError(f"{where}: expected a 'section.field' key, got {key!r}")
        sec, fld = key.split(".")
        if sec not in _SECTIONS:
            raise ConfigError(f"{where}: unknown config section '{sec}' in '{key}' (a sweep "
                              f"varies {', '.join(_SECTIONS)})")
        if fld not in d[sec]:
            raise ConfigError(f"{where}: unknown config key '{key}'")
        d[sec][fld] = value
    try:
        return RunConfig.from_dict(d)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def parse_spec(doc: Any, name: str = "sweep", quick: bool = False) -> SweepSpec:
    """A :class:`SweepSpec` from a parsed TOML document; ConfigError (one line) if it is not a
    runnable sweep. Every scenario's RunConfig is built and validated here."""
    doc = _table(doc, name)
    _unknown(doc, _SPEC_KEYS, name)
    for k in ("seeds", "episodes", "paths", "path_seed", "learners", "factors"):
        if k not in doc:
            raise ConfigError(f"{name}: missing key '{k}'")
    seeds = _int_list(doc["seeds"], f"{name}.seeds")
    episodes = _positive_int(doc["episodes"], f"{name}.episodes")
    paths = _positive_int(doc["paths"], f"{name}.paths")
    path_seed = doc["path_seed"]
    if isinstance(path_seed, bool) or not isinstance(path_seed, int) or path_seed < 0:
        raise ConfigError(f"{name}.path_seed: expected an integer >= 0, got {path_seed!r}")
    factors = dict(_table(doc["factors"], f"{name}.factors"))
    if quick:
        q = _table(doc.get("quick", {}), f"{name}.quick")
        _unknown(q, _QUICK_KEYS, f"{name}.quick")
        seeds = _int_list(q["seeds"], f"{name}.quick.seeds") if "seeds" in q else seeds
        episodes = (_positive_int(q["episodes"], f"{name}.quick.episodes") if "episodes" in q
                    else episodes)
        paths = _positive_int(q["paths"], f"{name}.quick.paths") if "paths" in q else paths
        if "factors" in q:
            qf = _table(q["factors"], f"{name}.quick.factors")
            picked = {}
            for fname, over in qf.items():
                where = f"{name}.quick.factors.{fname}"
                if fname not in factors:
                    raise ConfigError(f"{where}: no factor '{fname}' in {name}.factors")
                over = _table(over, where)
                _unknown(over, _QUICK_FACTOR_KEYS, where)
                f = dict(_table(factors[fname], f"{name}.factors.{fname}"))
                f.update(over)
                if "levels" in over and "x" not in over:
                    f.pop("x", None)
                picked[fname] = f
            factors = picked
    elif "quick" in doc:
        _table(doc["quick"], f"{name}.quick")
    if not factors:
        raise ConfigError(f"{name}.factors: empty (a sweep needs at least one factor)")
    base_doc = _table(doc.get("base", {}), f"{name}.base")
    base_dict = RunConfig().to_dict()
    for sec, values in base_doc.items():
        if sec not in _SECTIONS:
            raise ConfigError(f"{name}.base: unknown config section '{sec}'")
        base_dict[sec].update(_table(values, f"{name}.base.{sec}"))
    base_dict["learning"]["episodes"] = episodes
    try:
        base = RunConfig.from_dict(base_dict)
    except ConfigError as exc:
        raise ConfigError(f"{name}.base: {exc}") from None
    learners_doc = _table(doc["learners"], f"{name}.learners")
    learners = tuple((ln, _learner(ln, t, f"{name}.learners.{ln}"))
                     for ln, t in learners_doc.items())
    for ln, _ in learners:
        if ln in BASELINES:
            raise ConfigError(f"{name}.learners.{ln}: the name of a baseline")

    levels = []
    base_key = json.dumps(_config_dict(base), sort_keys=True)
    for fname, f in factors.items():
        where = f"{name}.factors.{fname}"
        f = _table(f, where)
        _unknown(f, _FACTOR_KEYS, where)
        lv = f.get("levels")
        if not isinstance(lv, list) or not lv:
            raise ConfigError(f"{where}.levels: empty or missing (expected a non-empty list)")
        if "key" in f and not isinstance(f["key"], str):
            raise ConfigError(f"{where}.key: expected a 'section.field' string")
        xs = f.get("x")
        if xs is None:
            if "key" not in f:
                raise ConfigError(f"{where}: levels that are tables need 'x' (one number each)")
            xs = lv
        if (not isinstance(xs, list) or len(xs) != len(lv)
                or any(isinstance(v, bool) or not isinstance(v, (int, float))
                       or not math.isfinite(v) for v in xs)):
            raise ConfigError(f"{where}.x: expected {len(lv)} finite numbers, one per level")
        if len(set(xs)) != len(xs):
            raise ConfigError(f"{where}: repeated levels {xs!r}")
        label = f.get("label", fname)
        if not isinstance(label, str):
            raise ConfigError(f"{where}.label: expected a string")
        for i, (level, x) in enumerate(zip(lv, xs)):
            lwhere = f"{where} level {_fmt(x)}"
            changes = _level_changes(f, level, lwhere)
            cfg = _apply(base, changes, lwhere)
            try:
                check_memory(cfg, optimum=True, paths=paths)
            except ConfigError as exc:
                raise ConfigError(f"{lwhere}: {exc}") from None
            is_base = json.dumps(_config_dict(cfg), sort_keys=True) == base_key
            sc = Scenario("base" if is_base else f"{fname}={_fmt(x)}", cfg, changes)
            levels.append(Level(fname, label, float(x), sc))
    description = doc.get("description", "")
    return SweepSpec(name, str(description), base, tuple(levels), learners, seeds, episodes,
                     paths, path_seed, quick)


def load_spec(path: str | Path | None = None, quick: bool = False) -> SweepSpec:
    """The bundled spec (``path=None``) or a TOML file; ConfigError (one line) if invalid."""
    if path is None:
        text = resources.files("replication.experiments").joinpath(f"{BUNDLED}.toml").read_text()
        name = BUNDLED
    else:
        p = Path(path)
        try:
            with open(p, "rb") as f:
                raw = f.read((1 << 20) + 1)
        except OSError as exc:
            raise ConfigError(f"cannot read sweep spec {p}: {exc.strerror or exc}") from None
        if len(raw) > 1 << 20:
            raise ConfigError(f"sweep spec {p}: larger than 1 MiB")
        try:
            text = raw.decode()
        except UnicodeDecodeError:
            raise ConfigError(f"sweep spec {p}: not UTF-8 text") from None
        name = str(p)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"sweep spec {name}: cannot parse: {str(exc).splitlines()[0]}") from None
    return parse_spec(doc, name, quick)


# ------------------------------------------------------------------ tasks

@versioned("1")
def sweep_task(spec: dict) -> dict:
    """One task of the sweep (runs on any executor; seeded from ``spec`` only).

    ``{"task": "baselines", "config", "paths", "seed"}``: exact Eq. (8) values of the fixed
    baselines and the online optimum, and the clairvoyant bound on ``paths`` eave paths drawn
    from ``seed`` (per-path values in ``clairvoyant_paths``).
    ``{"task": "learner", "config", "variant", "episodes", "seed"}``: the learner trained from
    ``seed``, its greedy policy scored exactly (rate, landing probability).
    """
    cfg = RunConfig.from_dict(spec["config"])
    tables = build_tables(cfg)
    if spec["task"] == "baselines":
        out = {}
        for name, traj in (("straight_line", optimum.straight_line(tables)[0]),
                           ("fly_hover_fly", optimum.fly_hover_fly(tables)[0]),
                           ("open_loop_optimum", optimum.open_loop_optimum(tables)[0])):
            out[name] = optimum.trajectory_expectation(tables, traj)
            out[name + "_landed"] = float(traj[-1] == tables.landing)
        plan = optimum.online_optimum(tables)
        out["online_optimum"] = plan.expected_average(tables)
        out["online_optimum_landed"] = float(math.isfinite(out["online_optimum"]))
        paths = sample_eave_paths(tables, int(spec["paths"]), spec_rng(spec))
        traj, value = optimum.clairvoyant_optimum(tables, paths)
        out["clairvoyant_optimum"] = float(value.mean())
        out["clairvoyant_optimum_landed"] = float(np.mean(traj[:, -1] == tables.landing))
        out["clairvoyant_paths"] = value
        return out
    if spec["task"] == "learner":
        variant = Variant.from_dict({k: v for k, v in spec["variant"].items() if v is not None})
        q = train_variant(cfg, variant, int(spec["episodes"]), int(spec["seed"]), tables)
        rate, landed = exact_outcome(q, variant, tables)
        return {"avg_secrecy_rate": rate, "landing_probability": landed}
    raise ValueError(f"unknown task kind {spec['task']!r}")


def task_list(spec: SweepSpec) -> list[tuple[dict, dict]]:
    """(meta, task spec) per task, distinct scenarios only: baselines first per scenario."""
    out = []
    for sc in spec.scenarios:
        cfg = _config_dict(sc.config)
        out.append(({"scenario": sc.label, "policy": "baselines", "seed": None},
                    {"task": "baselines", "config": {"scenario": cfg["scenario"]},
                     "paths": spec.paths, "seed": spec.path_seed}))
    for sc in spec.scenarios:
        cfg = _config_dict(sc.config)
        for lname, variant in spec.learners:
            for seed in spec.seeds:
                out.append(({"scenario": sc.label, "policy": lname, "seed": seed},
                            {"task": "learner", "config": cfg, "variant": variant.to_dict(),
                             "episodes": spec.episodes, "seed": seed}))
    return out


# ------------------------------------------------------------------ the sweep

@dataclass
class SweepOutcome:
    table: pd.DataFrame
    failures: list[str]      # one line per failed task, naming its scenario
    computed: int
    cached: int
    seconds: float
    paths: dict = dataclasses.field(default_factory=dict)  # what was written


def build_table(spec: SweepSpec, metas: list[dict], results: list) -> pd.DataFrame:
    """The tidy table (:data:`COLUMNS`) from task results (None for a failed task)."""
    base_res, learn = {}, {}
    for meta, res in zip(metas, results):
        if res is None:
            continue
        if meta["policy"] == "baselines":
            base_res[meta["scenario"]] = res
        else:
            learn[(meta["scenario"], meta["policy"], meta["seed"])] = res
    rows = []
    for lv in spec.levels:
        sc = lv.scenario
        n_slots = sc.config.scenario.n_slots
        b = base_res.get(sc.label)
        lo = b["straight_line"] if b else math.nan
        hi = b["online_optimum"] if b else math.nan

        def gap(v):
            return (v - lo) / (hi - lo) if hi > lo else math.nan

        common = {"factor": lv.factor, "factor_label": lv.factor_label, "level": lv.x,
                  "scenario": sc.label, "base": sc.label == "base", "n_slots": n_slots}
        if b:
            for p in BASELINES:
                clair = p == "clairvoyant_optimum"
                rows.append({**common, "policy": p, "seed": pd.NA, "avg_secrecy_rate": b[p],
                             "landing_probability": b[p + "_landed"], "gap_closed": gap(b[p]),
                             "exact": not clair, "n_paths": spec.paths if clair else pd.NA,
                             "episodes": pd.NA})
        for lname, _ in spec.learners:
            for seed in spec.seeds:
                r = learn.get((sc.label, lname, seed))
                if r is None:
                    continue
                rows.append({**common, "policy": lname, "seed": seed,
                             "avg_secrecy_rate": r["avg_secrecy_rate"],
                             "landing_probability": r["landing_probability"],
                             "gap_closed": gap(r["avg_secrecy_rate"]), "exact": True,
                             "n_paths": pd.NA, "episodes": spec.episodes})
    t = pd.DataFrame(rows, columns=list(COLUMNS))
    for c in ("seed", "n_paths", "episodes", "n_slots"):
        t[c] = t[c].astype("Int64")
    t["base"] = t["base"].astype(bool)
    t["exact"] = t["exact"].astype(bool)
    return t


def means(table: pd.DataFrame) -> pd.DataFrame:
    """Per distinct scenario x policy: mean, sd, min, max over seeds (baselines: n = 1)."""
    t = table.drop_duplicates(["scenario", "policy", "seed"])
    g = t.groupby(["scenario", "policy"], sort=False)
    out = g.agg(n=("avg_secrecy_rate", "size"), avg_secrecy_rate=("avg_secrecy_rate", "mean"),
                sd=("avg_secrecy_rate", "std"), min=("avg_secrecy_rate", "min"),
                max=("avg_secrecy_rate", "max"),
                landing_probability=("landing_probability", "mean"),
                gap_closed=("gap_closed", "mean")).reset_index()
    return out


def means_json(table: pd.DataFrame, spec: SweepSpec | None = None) -> list[dict]:
    """:func:`means` as JSON-ready dicts (NaN -> None); with ``spec``, each scenario's changes."""
    changes = {sc.label: {k: v for k, v in sc.changes} for sc in spec.scenarios} if spec else {}
    rows = []
    for r in means(table).to_dict("records"):
        row = {}
        for k, v in r.items():
            if isinstance(v, (float, np.floating)):
                v = float(v) if math.isfinite(v) else None
            elif isinstance(v, np.integer):
                v = int(v)
            row[k] = v
        if spec:
            row["changes"] = {} if r["scenario"] == "base" else changes.get(r["scenario"], {})
        rows.append(row)
    return rows


def failure_line(meta: dict, error: str) -> str:
    who = meta["policy"] if meta["seed"] is None else f"{meta['policy']} seed {meta['seed']}"
    return f"sweep task failed: scenario {meta['scenario']}, {who}: {error}"


def run_sweep(spec: SweepSpec, out: Path | None = None, *, scheduler: str | None = None,
              jobs: int | None = None, progress: bool = True, task_fn=sweep_task,
              figures: bool = True) -> SweepOutcome:
    """Run every task of ``spec`` (cached under ``<out>/cache``), write ``<out>/table.csv``
    (and ``table.parquet`` if pyarrow is installed) and the figures; return the outcome.
    ``task_fn`` replaces :func:`sweep_task` (tests wrap it)."""
    t0 = time.perf_counter()
    tasks = task_list(spec)
    metas = [m for m, _ in tasks]
    res = run_tasks(task_fn, [s for _, s in tasks], scheduler=scheduler, jobs=jobs,
                    cache_dir=(Path(out) / "cache") if out is not None else None,
                    progress=progress, desc="sweep")
    failures = [failure_line(metas[f.index], f.error) for f in res.failures]
    table = build_table(spec, metas, res.results)
    outcome = SweepOutcome(table, failures, res.computed, res.cached, time.perf_counter() - t0)
    if out is not None:
        outcome.paths = write_outputs(table, Path(out), figures=figures)
    return outcome


def write_outputs(table: pd.DataFrame, out: Path, figures: bool = True) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    paths = {"table": out / "table.csv"}
    with atomic_open(paths["table"], "w") as f:
        table.to_csv(f, index=False)
    try:
        import pyarrow  # noqa: F401  (optional: not a dependency)
    except ImportError:
        pass
    else:
        paths["parquet"] = out / "table.parquet"
        table.to_parquet(paths["parquet"], index=False)
    if figures:
        paths.update(save_figures(table, out))
    return paths


def save_figures(table: pd.DataFrame, out_dir: Path) -> dict:
    import matplotlib.pyplot as plt

    from ..figures import save
    from ..figures.sweep import sweep_gap_closed, sweep_rate_vs_time

    paths = {}
    for name, fn in (("sweep_rate_vs_T", sweep_rate_vs_time), ("sweep_gap_closed",
                                                               sweep_gap_closed)):
        fig = fn(table)
        if fig is None:
            continue
        paths[name] = save(fig, out_dir, name)[0]
        plt.close(fig)
    return paths


def read_table(path: str | Path) -> pd.DataFrame:
    """``table.csv`` back as written (nullable integers, booleans)."""
    t = pd.read_csv(path, dtype={"seed": "Int64", "n_paths": "Int64", "episodes": "Int64",
                                 "n_slots": "Int64", "factor": str, "scenario": str,
                                 "policy": str, "factor_label": str})
    return t

