"""Every claim under every reading of D39: one table per claim (a column per reading dimension,
``statistic``, ``verdict``, ``primary``), decided by the rules of :mod:`.claims` and
:mod:`.claims_text`; counted by :mod:`replication.analysis.multiverse`.

:data:`DIMENSIONS` names each claim's dimensions, :data:`STATISTIC` what its statistic is and
:func:`bands` the statistic's ranges that decide a verdict (shaded in the specification curve).
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd

from replication.analysis import calibration
from replication.analysis.adaptation import GUESSES, HOVER
from replication.report import claims, claims_text
from replication.report.claims import NOT, PARTLY, REPRODUCED

C1_VICINITY = (10.0, 15.0, 20.0, 25.0, 30.0)
C1_LINGER = (25, 50, 75)
C1_LATE = (0.5, 0.6, 0.75, 0.9)
C1_APPROACH = (5.0, 10.0, 15.0)
C2_LANDING = (0.8, 0.9, 0.95)
TOLERANCE = (0.01, 0.02, 0.05)
C2_WINDOW = (5, 10, 20)
LATE_WINDOW = (5, 10, 20, 50)
C6_BUDGET = (1.0, 10.0, 60.0, 600.0)
C7_FEASIBLE = (0.95, 0.99, 0.999)
REPORTED = "reported (fig2 runs)"
REPORTED_C7 = "reported (fig3_fig4 runs)"

DIMENSIONS = {
    "C1": ["vicinity_m", "linger_slots", "late_fraction", "approach_m", "calibration"],
    "C2": ["landing_threshold", "tolerance", "window_blocks"],
    "C3": ["late_blocks"],
    "C4": ["late_blocks", "tolerance"],
    "C5": ["blind_guess", "hover"],
    "C6": ["budget_s"],
    "C7": ["feasible_landing", "margin", "hover", "calibration"],
}
STATISTIC = {
    "C1": "fraction of greedy flights showing the behaviour",
    "C2": "number of α that pass",
    "C3": "smallest lower end of the paired intervals (reward)",
    "C4": "smallest lower end of the paired intervals (secrecy rate)",
    "C5": "smallest lower end of greedy minus blind (bit/s/Hz)",
    "C6": "online optimum's time / budget",
    "C7": "best mean greedy E[Eq. (8)] − reference",
}


def bands(claim: str, n_alpha: int = 3) -> list[tuple[float, float, str]]:
    """(low, high, verdict) ranges of the statistic where the verdict follows from it alone
    (C1's partly band also needs half the seeds; interval rules: above 0 is reproduced)."""
    inf = np.inf
    return {"C1": [(-inf, claims.C1_PARTLY, NOT), (claims.C1_PARTLY, claims.C1_REPRODUCED, PARTLY),
                   (claims.C1_REPRODUCED, inf, REPRODUCED)],
            "C2": [(-inf, 0.5, NOT), (0.5, n_alpha - 0.5, PARTLY), (n_alpha - 0.5, inf, REPRODUCED)],
            "C6": [(-inf, 1.0, NOT), (1.0, inf, REPRODUCED)],
            }.get(claim, [(0.0, np.inf, REPRODUCED)])


def landing_settings(cal_rows: pd.DataFrame | None) -> dict[str, pd.DataFrame]:
    """{reading label: the setting's per-seed rows} for each calibration setting whose greedy
    policy lands on ≥ 95 % of its paths (mean over its seeds): the calibration-point readings
    of C1 (D39) and C7 (D48)."""
    if cal_rows is None or not len(cal_rows):
        return {}
    agg = calibration.aggregate(cal_rows)
    return {f"ζ={s.zeta:g}, η={s.eta:g}, q0={s.q0:g}":
            cal_rows[(cal_rows["zeta"] == s.zeta) & (cal_rows["eta"] == s.eta)
                     & (cal_rows["q0"] == s.q0)]
            for _, s in agg[agg["greedy_landing_rate"] >= calibration.MIN_LANDING].iterrows()}


def _c1_seed_fracs(paths: list[dict], vic, linger, late, approach) -> np.ndarray:
    out = []
    for r in paths:
        d = r["gu_distance"]
        ok = ((d.min(axis=1) <= approach) & ((d <= vic).sum(axis=1) >= linger)
              & r["landed"] & (r["landing_slot"] >= late * r["n_slots"]))
        out.append(ok.mean())
    return np.array(out)


def c1(paths: list[dict], cal_rows: pd.DataFrame | None) -> pd.DataFrame:
    """C1 readings: the threshold product on the fig2 runs, then each calibration setting that
    lands on ≥ 95 % of its greedy paths, at the primary thresholds (its stored rows)."""
    rows = []
    for vic, linger, late, appr in itertools.product(C1_VICINITY, C1_LINGER, C1_LATE,
                                                     C1_APPROACH):
        fr = _c1_seed_fracs(paths, vic, linger, late, appr)
        n_paths = np.array([len(r["landed"]) for r in paths])
        verdict, _, frac, _ = claims.c1_from_seeds(fr, float((fr * n_paths).sum() / n_paths.sum()))
        rows.append({"vicinity_m": vic, "linger_slots": linger, "late_fraction": late,
                     "approach_m": appr, "calibration": REPORTED, "statistic": frac,
                     "verdict": verdict,
                     "primary": (vic, linger, late, appr) == (15.0, 50, 0.75, 10.0)})
    for label, sub in landing_settings(cal_rows).items():
        verdict, _, frac, _ = claims.c1_from_seeds(sub["behaviour"].to_numpy())
        rows.append({"vicinity_m": 15.0, "linger_slots": 50, "late_fraction": 0.75,
                     "approach_m": 10.0, "calibration": label,
                     "statistic": frac, "verdict": verdict, "primary": False})
    return pd.DataFrame(rows)


def c2(curves: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for lt, tol, win in itertools.product(C2_LANDING, TOLERANCE, C2_WINDOW):
        res = claims.c2_passes(curves, lt, tol, win)
        k = sum(ok for *_, ok in res.values())
        rows.append({"landing_threshold": lt, "tolerance": tol, "window_blocks": win,
                     "statistic": float(k), "verdict": claims.count_verdict(k, len(res)),
                     "primary": (lt, tol, win) == (claims.C2_LANDING,
                                                   claims.CONVERGED_TOLERANCE, claims.LAND_BLOCKS)})
    return pd.DataFrame(rows)


def _lowest(diffs: dict) -> float:
    return claims_text.stat_or_nan(lo for _, lo, _ in diffs.values())


def c3(curves: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for w in LATE_WINDOW:
        c = claims.claim_c3(curves, blocks=w)
        rows.append({"late_blocks": w, "statistic": _lowest(c.values["diffs"]),
                     "verdict": c.verdict, "primary": w == claims.LATE_BLOCKS})
    return pd.DataFrame(rows)


def c4(curves: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for w, tol in itertools.product(LATE_WINDOW, TOLERANCE):
        verdict, _, diffs, _ = claims.c4_decide(curves, w, tol)
        rows.append({"late_blocks": w, "tolerance": tol, "statistic": _lowest(diffs),
                     "verdict": verdict,
                     "primary": (w, tol) == (claims.LATE_BLOCKS, claims.CONVERGED_TOLERANCE)})
    return pd.DataFrame(rows)


def c5(table: pd.DataFrame) -> pd.DataFrame:
    n = int(table.groupby("alpha")["seed"].nunique().min())
    rows = []
    for g, h in itertools.product(GUESSES, HOVER):
        diffs = claims_text.adaptation_diffs(table, g, hover=h)
        rows.append({"blind_guess": g, "hover": h, "statistic": _lowest(diffs),
                     "verdict": claims_text.c5_decide(diffs, n),
                     "primary": (g, h) == (GUESSES[0], "counted")})
    return pd.DataFrame(rows)


def c6(cost: dict) -> pd.DataFrame:
    return pd.DataFrame([{"budget_s": b, "statistic": cost["first_s"] / b,
                          "verdict": claims_text.c6_decide(cost["first_s"], b),
                          "primary": b == claims_text.C6_BUDGET_S} for b in C6_BUDGET])


def c7(table: pd.DataFrame, refs: dict, cal_rows: pd.DataFrame | None = None,
       cal_alpha: float = float("nan")) -> pd.DataFrame:
    """C7 readings (D48): feasibility threshold x margin x hover on the fig3_fig4 runs, then each
    calibration setting that lands on ≥ 95 % of its greedy paths (as C1's calibration readings),
    at the primary threshold and margin, D9's hover (its per-seed exact values; one α,
    ``cal_alpha``, so "for some α" is that α)."""
    rows = []
    for f, m, h in itertools.product(C7_FEASIBLE, claims_text.C7_MARGINS, HOVER):
        verdict, stat = claims_text.c7_decide(table, claims_text.c7_reference(refs, m, h), f,
                                              "exact_avg_secrecy_rate" + HOVER[h])
        rows.append({"feasible_landing": f, "margin": m, "hover": h, "calibration": REPORTED_C7,
                     "statistic": stat, "verdict": verdict,
                     "primary": (f, m, h) == (claims.FEASIBLE_LANDING, claims_text.C7_MARGINS[0],
                                              "counted")})
    for label, sub in landing_settings(cal_rows).items():
        verdict, stat = claims_text.c7_decide(sub.assign(alpha=cal_alpha), refs["straight_line"])
        rows.append({"feasible_landing": claims.FEASIBLE_LANDING,
                     "margin": claims_text.C7_MARGINS[0], "hover": "counted",
                     "calibration": label, "statistic": stat, "verdict": verdict,
                     "primary": False})
    return pd.DataFrame(rows)
