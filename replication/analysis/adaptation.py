"""The numbers behind the claims of the paper's text (C5-C7, D40): does the learned policy use
the eave's position, and what does solving (9) exactly cost.

* :func:`adaptation_table`: per fig3_fig4 run, the final greedy policy's exact E[Eq. (8)] and
  P(9b), the same for its blind versions (:mod:`replication.model.adaptation`, one per guess of
  :data:`GUESSES`), and the occupancy-weighted share of slots where its action depends on the
  eave;
* :func:`references`: the exact straight line and open-loop optimum of the runs' scenario;
* :func:`time_online_optimum`: the exact online optimum timed, with what it reads (run as a
  task of ``make figures``; :func:`online_cost` reads what it stored).
"""

from __future__ import annotations

import json
import time
from functools import lru_cache

import numpy as np
import pandas as pd

from replication.analysis.evidence import tables_of
from replication.analysis.runs import Context, experiment_runs
from replication.data import load_config, load_qtable
from replication.errors import MissingDataError
from replication.model import adaptation, optimum
from replication.model.mdp import without_hover

#: the blind policy's eave guesses (D39: the first is the primary reading)
GUESSES = ("most_likely", "start", "stationary")
#: how Eq. (8) scores the slots at the landing point (D48): counted (D9, primary) or 0; the
#: suffix of the columns holding each reading's values
HOVER = {"counted": "", "zero": "_hover0"}


@lru_cache(maxsize=8)
def adaptation_table(ctx: Context, name: str = "fig3_fig4") -> pd.DataFrame:
    """One row per run: alpha, seed, exact_avg_secrecy_rate, exact_landing_probability of the
    greedy policy; blind_<guess>_rate and blind_<guess>_landing per guess; eave_dependence; and
    the rates under the hover = 0 reading of D48 (suffix ``_hover0``; landing unchanged)."""
    rows = []
    for spec, p in experiment_runs(ctx, name):
        cfg = load_config(p)
        t = tables_of(cfg)
        t0 = without_hover(t)
        pol = optimum.greedy_policy(load_qtable(p))
        sec, land = optimum.policy_expectation(t, pol)
        row = {"alpha": float(cfg.learning.alpha), "seed": spec.seed,
               "exact_avg_secrecy_rate": sec, "exact_landing_probability": land,
               "exact_avg_secrecy_rate_hover0": optimum.policy_expectation(t0, pol)[0],
               "eave_dependence": adaptation.eave_dependence(t, pol)}
        for g in GUESSES:
            blind = adaptation.blind_policy(pol, adaptation.guesses(t, g))
            b_sec, b_land = optimum.policy_expectation(t, blind)
            row[f"blind_{g}_rate"], row[f"blind_{g}_landing"] = b_sec, b_land
            row[f"blind_{g}_rate_hover0"] = optimum.policy_expectation(t0, blind)[0]
        rows.append(row)
    return pd.DataFrame(rows)


def _canonical_tables(ctx: Context, name: str):
    spec, p = next(((s, p) for s, p in experiment_runs(ctx, name) if s.canonical),
                   experiment_runs(ctx, name)[0])
    return tables_of(load_config(p))


@lru_cache(maxsize=8)
def references(ctx: Context, name: str = "fig3_fig4") -> dict:
    """Exact E[Eq. (8)] of the straight line, the open-loop and the online optimum (all land,
    P = 1), under D9 (``straight_line``, ...) and under the hover = 0 reading of D48
    (``straight_line_hover0``, ...; the optima re-optimised for it)."""
    t = _canonical_tables(ctx, name)
    out = {}
    for suffix, tab in (("", t), ("_hover0", without_hover(t))):
        out["straight_line" + suffix] = optimum.trajectory_expectation(
            tab, optimum.straight_line(tab)[0])
        out["open_loop_optimum" + suffix] = optimum.trajectory_expectation(
            tab, optimum.open_loop_optimum(tab)[0])
        out["online_optimum" + suffix] = optimum.online_optimum(tab).expected_average(tab)
    straight = optimum.straight_line(t)[0]
    out["straight_landing_slot"] = int(np.argmax(straight == t.landing)) + 1  # 1-based
    return out


def time_online_optimum(tables) -> dict:
    """The exact online optimum of (9) computed twice (the first call includes the kernel's
    compilation or cache load): wall seconds of each, its exact E[Eq. (8)], and the size of what
    it reads (the walk model and the secrecy table, not an eave path)."""
    walls = []
    for _ in range(2):
        t0 = time.perf_counter()
        plan = optimum.online_optimum(tables)
        walls.append(time.perf_counter() - t0)
    return {"first_s": walls[0], "wall_s": walls[1], "value": plan.expected_average(tables),
            "states": int(tables.n_slots * tables.n_uav * tables.n_eave),
            "n_eave": int(tables.n_eave), "n_moves": int(tables.eave_next.shape[1])}


@lru_cache(maxsize=8)
def online_cost(ctx: Context) -> dict:
    """What :func:`time_online_optimum` measured in the pipeline's task
    (``<data>/claims/online_cost.json``, :mod:`replication.pipeline.claims`)."""
    p = ctx.data / "claims" / "online_cost.json"
    if not p.exists():
        raise MissingDataError(f"timing of the online optimum {p} is missing: run "
                               f"`{ctx.make_target}`")
    return json.loads(p.read_text())
