"""What several report sections read, loaded once per :class:`~replication.analysis.runs.Context`
(cached: a report is built from one set of data)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pandas as pd

from dataclasses import replace

from replication import experiments
from replication.analysis import adaptation, evidence, multiverse, runs
from replication.analysis.runs import Context
from replication.data import load_config
from replication.model import optimum
from replication.report import claims, claims_text, readings
from replication.report.sections import mobility


@lru_cache(maxsize=4)
def curves(ctx: Context) -> pd.DataFrame:
    return runs.learning_curves(ctx)


@lru_cache(maxsize=4)
def behaviour(ctx: Context) -> pd.DataFrame:
    return runs.fig2_behaviour(ctx)


@lru_cache(maxsize=4)
def comparison(ctx: Context) -> pd.DataFrame:
    return runs.comparison_table(ctx)


@lru_cache(maxsize=4)
def greedy(ctx: Context) -> pd.DataFrame:
    return runs.greedy_curves(ctx)


@lru_cache(maxsize=4)
def fig2_paths(ctx: Context) -> list[dict]:
    return runs.fig2_paths(ctx)


@lru_cache(maxsize=4)
def claim_readings(ctx: Context) -> dict[str, pd.DataFrame]:
    """Every claim's readings (D39), :mod:`replication.report.readings`."""
    cv, ad = curves(ctx), adaptation.adaptation_table(ctx)
    return {"C1": readings.c1(fig2_paths(ctx), runs.calibration_table(ctx)),
            "C2": readings.c2(cv), "C3": readings.c3(cv), "C4": readings.c4(cv),
            "C5": readings.c5(ad), "C6": readings.c6(adaptation.online_cost(ctx)),
            "C7": readings.c7(ad, adaptation.references(ctx), runs.calibration_table(ctx),
                              _calibration_alpha(ctx))}


def _calibration_alpha(ctx: Context) -> float:
    """The α every calibration run trains with (D3-D5)."""
    return float(experiments.load("calibration", quick=ctx.quick).runs[0].config.learning.alpha)


@lru_cache(maxsize=4)
def decided_claims(ctx: Context) -> tuple[claims.Claim, ...]:
    """C1-C7 decided by the rules of :mod:`replication.report.claims` and
    :mod:`replication.report.claims_text`, each with its verdicts over its readings."""
    cv, ge = curves(ctx), evidence.greedy_exact(ctx)
    ad, refs = adaptation.adaptation_table(ctx), adaptation.references(ctx)
    decided = (claims.claim_c1(behaviour(ctx)), claims.claim_c2(cv, ge, greedy(ctx)),
               claims.claim_c3(cv),
               claims.claim_c4(cv, ge), claims_text.claim_c5(ad, refs),
               claims_text.claim_c6(adaptation.online_cost(ctx)),
               claims_text.claim_c7(ad, refs))
    rd = claim_readings(ctx)
    c7_line = claims_text.c7_calibration_line(
        rd["C7"], readings.landing_settings(runs.calibration_table(ctx)), refs)
    c6_more = claims_text.c6_wrong_model_sentence(mobility.read(ctx)["verdicts"])
    out = []
    for c in decided:
        c = replace(c, spread=multiverse.spread(rd[c.id], readings.DIMENSIONS[c.id]))
        if c.id == "C6":
            c = replace(c, finding=f"{c.finding}; {c6_more}")
        if c.id == "C7":
            c = replace(c, evidence=c.evidence + [c7_line],
                        values={**c.values, "calibration_line": c7_line})
        out.append(c)
    return tuple(out)


def canonical_config(ctx: Context, name: str = "fig2"):
    """The stored config of experiment ``name``'s canonical run."""
    spec, p = next((s, p) for s, p in runs.experiment_runs(ctx, name) if s.canonical)
    return load_config(p)


@lru_cache(maxsize=4)
def geometry(ctx: Context) -> dict:
    """Expected R_sec (Eq. (7)) under the eave's stationary distribution above the GU and at the
    best grid point (the fly-hover-fly point), for the scenario stored in the fig2 runs."""
    t = evidence.tables_of(canonical_config(ctx))
    exp = optimum.expected_secrecy(t)
    best = optimum.hover_point(t)
    bx, by = t.uav.xy(best)
    # points whose expected R_sec equals the best up to rounding (the stationary law is symmetric)
    tied = np.flatnonzero(np.abs(exp - exp[best]) <= 1e-9 * exp[best])
    return {"above_gu": float(exp[t.uav.index(0.0, 0.0)]), "best": float(exp[best]),
            "best_xy": (float(bx), float(by)), "n_tied": int(len(tied))}


#: what the report reads of each experiment's data (see :func:`prepare`)
READS = {"fig2": (behaviour, geometry, fig2_paths),
         "fig3_fig4": (curves, greedy, evidence.greedy_exact, evidence.reward_terms,
                       evidence.greedy_occupancy, evidence.landing_move_q,
                       adaptation.adaptation_table, adaptation.references)}


def prepare(ctx: Context, experiment: str) -> None:
    """Load (and keep) what the report reads of ``experiment``'s datasets, so that a report
    written later in this process, when all the data is there, only renders."""
    for fn in READS[experiment]:
        fn(ctx)


def cache_clear() -> None:
    """Forget every cached input (and the evidence tables): the next report reads the data
    again."""
    for fn in (curves, behaviour, comparison, decided_claims, geometry, evidence.greedy_exact,
               evidence.reference_rates, evidence.reward_terms, evidence.greedy_occupancy,
               evidence.landing_move_q, fig2_paths, greedy, claim_readings,
               adaptation.adaptation_table, adaptation.references, adaptation.online_cost):
        fn.cache_clear()
