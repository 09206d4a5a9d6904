"""Every verdict rule of replication.report.claims on synthetic inputs whose verdict is known,
on both sides of each threshold (D22, with the paired statistics of D42 and C4 as stated, D40)."""

import numpy as np
import pandas as pd
import pytest

from replication.analysis import metrics
from replication.report import claims


# ------------------------------------------------------------------------------- C1

def behaviour(per_seed_all, n_paths=100, approach=True, landed=None):
    """per_seed_all[k] = number of paths of seed k passing all three tests."""
    rows = []
    for seed, k in enumerate(per_seed_all):
        for p in range(n_paths):
            ok = p < k
            rows.append({"seed": seed, "path": p, "all": ok, "approach": approach,
                         "linger": ok, "late_landing": ok,
                         "landed": ok if landed is None else landed, "landing_slot": 180 if ok else 0})
    return pd.DataFrame(rows)


C1_CASES = [
    # (paths of 100 showing it, per seed), expected verdict
    ([50] * 10, claims.REPRODUCED),                # exactly 0.5
    ([49] * 10, claims.PARTLY),                    # just below 0.5
    ([10] * 10, claims.PARTLY),                    # exactly 0.10, every seed
    ([9] * 10, claims.NOT),                        # just below 0.10
    ([1] + [0] * 9, claims.NOT),                   # one flight out of 1000
    ([100, 100] + [0] * 8, claims.NOT),            # 0.2 overall, carried by 2 of 10 seeds
    ([20] * 5 + [0] * 5, claims.PARTLY),           # half the seeds at 0.2: meets the seed share
    ([25] * 4 + [0] * 6, claims.NOT),              # 0.1 overall but only 4 of 10 seeds
]


@pytest.mark.parametrize("per_seed,verdict", C1_CASES)
def test_c1_rule(per_seed, verdict):
    assert claims.claim_c1(behaviour(per_seed)).verdict == verdict


def test_c1_approach_alone_and_landing_alone_earn_nothing():
    # every flight approaches (as the straight line does) and lands, none lingers: not reproduced
    b = behaviour([0] * 10, approach=True, landed=True)
    c = claims.claim_c1(b)
    assert c.verdict == claims.NOT and "0.000" in c.rule


# ------------------------------------------------------------------------------- curves

def curves(levels, landing=None, secrecy=None, n_blocks=40, seeds=6, rising=(), spread=1.0):
    """Block curves per (alpha, seed): constant ``levels[a]`` (+ seed spread), landing rate
    ``landing[a]``; alphas in ``rising`` keep rising to the end (not converged)."""
    landing = landing or {}
    secrecy = secrecy or {a: v / 1e4 for a, v in levels.items()}
    rows = []
    for a, lev in levels.items():
        for s in range(seeds):
            for b in range(n_blocks):
                ramp = (b / n_blocks) if a in rising else 1.0
                rows.append({"alpha": a, "seed": s, "episode": (b + 1) * 1000,
                             "episode_return": lev * ramp + spread * s,
                             "avg_secrecy_rate": secrecy[a] * ramp + 1e-5 * s,
                             "landing_rate": landing.get(a, 1.0), "landing_slot": 30.0})
    return pd.DataFrame(rows)


A = (0.01, 0.1, 0.3)


C2_CASES = [
    ({a: 1.0 for a in A}, (), claims.REPRODUCED),
    ({0.01: 0.9, 0.1: 0.9, 0.3: 0.9}, (), claims.REPRODUCED),  # exactly at the threshold
    ({0.01: 0.89, 0.1: 0.95, 0.3: 0.95}, (), claims.PARTLY),   # one α just below
    ({a: 0.89 for a in A}, (), claims.NOT),                    # converged everywhere, none lands enough
    ({a: 1.0 for a in A}, A, claims.NOT),                      # lands, but no α converged
    ({a: 1.0 for a in A}, (0.01, 0.1), claims.PARTLY),         # one α converged and lands
]


@pytest.mark.parametrize("landing,rising,verdict", C2_CASES)
def test_c2_rule(landing, rising, verdict):
    cv = curves({a: 3000.0 for a in A}, landing=landing, rising=rising)
    assert claims.claim_c2(cv).verdict == verdict


def test_c2_convergence_alone_earns_nothing():
    cv = curves({a: 3000.0 for a in A}, landing={a: 0.0 for a in A})
    c = claims.claim_c2(cv)
    assert c.verdict == claims.NOT and c.values["passed"] == 0


UNRESOLVED6 = claims.unresolved(6)

C3_CASES = [
    ({0.01: 3100.0, 0.1: 3000.0, 0.3: 2900.0}, claims.REPRODUCED),   # both clearly above
    ({0.01: 3100.0, 0.1: 3100.0, 0.3: 2900.0}, UNRESOLVED6),         # one contains 0: never partly
    ({0.01: 2800.0, 0.1: 3000.0, 0.3: 2700.0}, claims.NOT),          # one clearly below
    ({0.01: 3000.0, 0.1: 3000.0, 0.3: 3000.0}, UNRESOLVED6),         # all contain 0
]


def noisy(levels, noise):
    """curves() plus a per-(alpha, seed) offset ``noise[a][seed]`` on the reward."""
    c = curves(levels, spread=20.0)
    off = c.apply(lambda r: noise.get(r.alpha, [0.0] * 6)[int(r.seed)], axis=1)
    return c.assign(episode_return=c["episode_return"] + off)


@pytest.mark.parametrize("levels,verdict", C3_CASES)
def test_c3_rule(levels, verdict):
    assert claims.claim_c3(curves(levels, spread=20.0)).verdict == verdict


def test_c3_is_paired_and_gives_the_seeds_needed():
    # 0.01 beats 0.1 by 5 on average, differences 5 + (-6, 6, -6, 6, -6, 6)
    c = claims.claim_c3(noisy({0.01: 3005.0, 0.1: 3000.0, 0.3: 2900.0},
                              {0.01: [-6.0, 6.0, -6.0, 6.0, -6.0, 6.0]}))
    est, lo, hi = c.values["diffs"][0.1]
    assert est == pytest.approx(5.0) and lo < 0 < hi
    assert c.verdict == UNRESOLVED6
    d = 5.0 + np.array([-6.0, 6.0, -6.0, 6.0, -6.0, 6.0])
    need = metrics.seeds_needed(5.0, float(d.std(ddof=1)))
    assert any(f"{need} seeds would resolve it" in e for e in c.evidence)


def test_diff_verdict_table():
    assert claims.diff_verdict({1: (1, 0.1, 2), 2: (1, 0.01, 2)}, 5) == claims.REPRODUCED
    assert claims.diff_verdict({1: (1, 0.1, 2), 2: (0, -0.01, 2)}, 5) == "unresolved at 5 seeds"
    assert claims.diff_verdict({1: (1, 0.1, 2), 2: (-1, -2, -0.01)}, 5) == claims.NOT
    assert claims.diff_verdict({1: (0, -1, 1), 2: (0, -1, 1)}, 5) == "unresolved at 5 seeds"
    # an interval touching 0 is not above it
    assert claims.diff_verdict({1: (1, 0.0, 2)}, 5) == "unresolved at 5 seeds"


# ------------------------------------------------------------------------------- C4

def greedy(table):
    """table: alpha -> list of (exact_avg_secrecy_rate, exact_landing_probability) per seed."""
    return pd.DataFrame([{"alpha": a, "seed": s, "exact_avg_secrecy_rate": sec, "exact_landing_probability": land}
                         for a, rows in table.items() for s, (sec, land) in enumerate(rows)])


GOOD_CURVE = {0.01: 3100.0, 0.1: 3000.0, 0.3: 2900.0}  # secrecy = level / 1e4: 0.01 highest
BAD_CURVE = {0.01: 2900.0, 0.1: 3000.0, 0.3: 3100.0}
FEAS_OK = {0.01: [(0.10, 1.0), (0.101, 1.0), (0.099, 0.96)],
           0.1: [(0.08, 1.0), (0.081, 0.99), (0.079, 1.0)],
           0.3: [(0.07, 1.0), (0.071, 1.0), (0.069, 1.0)]}
NEVER_LANDS = {0.01: [(0.10, 0.0), (0.101, 0.0), (0.099, 0.0)],
               0.1: [(0.08, 1.0), (0.081, 0.99), (0.079, 1.0)],
               0.3: [(0.07, 1.0), (0.071, 1.0), (0.069, 1.0)]}
JUST_BELOW = {**FEAS_OK, 0.01: [(0.10, 1.0), (0.101, 0.989), (0.099, 0.989)]}  # 1 feasible seed
AT_THRESHOLD = {**FEAS_OK, 0.01: [(0.10, 0.99), (0.101, 0.99), (0.099, 0.2)]}  # 2 feasible
OTHERS_INFEASIBLE = {0.01: [(0.05, 1.0), (0.051, 1.0)], 0.1: [(0.08, 0.5)], 0.3: [(0.09, 0.0)]}
LOWER_AMONG_FEASIBLE = {**FEAS_OK, 0.01: [(0.06, 1.0), (0.061, 1.0), (0.059, 1.0)]}

C4_CASES = [
    # as stated: stable and the training curve's ranking; (9b) never enters the verdict
    (GOOD_CURVE, FEAS_OK, (), claims.REPRODUCED),
    (GOOD_CURVE, NEVER_LANDS, (), claims.REPRODUCED),
    (BAD_CURVE, FEAS_OK, (), claims.NOT),
    (GOOD_CURVE, FEAS_OK, A, claims.NOT),                  # nothing stabilised
    ({0.01: 3000.0, 0.1: 3000.0, 0.3: 2900.0}, FEAS_OK, (), claims.unresolved(6)),
]


@pytest.mark.parametrize("curve,table,rising,verdict", C4_CASES)
def test_c4_rule(curve, table, rising, verdict):
    c = claims.claim_c4(curves(curve, rising=rising), greedy(table))
    assert c.verdict == verdict, c.rule


FINDINGS = [(FEAS_OK, True), (NEVER_LANDS, False), (JUST_BELOW, False), (AT_THRESHOLD, True),
            (OTHERS_INFEASIBLE, True), (LOWER_AMONG_FEASIBLE, False)]


@pytest.mark.parametrize("table,holds", FINDINGS)
def test_c4_feasibility_finding(table, holds):
    assert claims.feasible_ranking(greedy(table))[0] == holds
    c = claims.claim_c4(curves(GOOD_CURVE), greedy(table))
    assert c.finding.startswith("α = 0.01 ranks highest" if holds else "the ranking does not hold")


def test_feasible_ranking_names_missing_feasible_seeds():
    holds, lines = claims.feasible_ranking(greedy(NEVER_LANDS))
    assert not holds and any("0 feasible seeds" in line for line in lines)


def test_peak_landing_line_reports_the_peak_and_the_end():
    rows = [{"alpha": 0.1, "seed": s, "episode": e, "landing_rate": r, "avg_secrecy_rate": 0.1}
            for s in (0, 1) for e, r in zip(range(1000, 8001, 1000),
                                            [0.2, 0.9 + 0.1 * s, 0.5, 0.4, 0.4, 0.4, 0.4, 0.4])]
    line = claims.peak_landing_line(pd.DataFrame(rows))
    # the seed mean peaks at (0.9 + 1.0) / 2 at episode 2000; the last five evaluations: 0.4
    assert line.endswith("α=0.1: 0.950 at episode 2,000, 0.400 over the last 5")
