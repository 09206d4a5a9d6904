"""The rules of C5-C7 (D40) and the C1 readings (D39) on hand-made tables."""

import numpy as np
import pandas as pd
import pytest

from replication.report import claims, claims_text, readings


def adapt(gains, landing=1.0):
    """gains[a] = per-seed greedy minus blind E[Eq. (8)]; the greedy rate is 0.1 + gain."""
    rows = []
    for a, gs in gains.items():
        for s, g in enumerate(gs):
            rows.append({"alpha": a, "seed": s, "exact_avg_secrecy_rate": 0.1 + g,
                         "exact_landing_probability": landing, "eave_dependence": 0.5,
                         **{f"blind_{k}_rate": 0.1 for k in ("most_likely", "start", "stationary")},
                         **{f"blind_{k}_landing": 1.0 for k in ("most_likely", "start", "stationary")}})
    return pd.DataFrame(rows)


REFS = {"straight_line": 0.09, "open_loop_optimum": 0.105}


@pytest.mark.parametrize("gains,verdict", [
    ({0.01: [0.01, 0.012, 0.011], 0.1: [0.02, 0.021, 0.019]}, claims.REPRODUCED),
    ({0.01: [0.01, 0.012, 0.011], 0.1: [-0.02, -0.021, -0.019]}, claims.NOT),  # one below
    ({0.01: [0.0, 0.0, 0.0], 0.1: [0.0, 0.0, 0.0]}, claims.NOT),               # blind is as good
    ({0.01: [0.01, 0.012, 0.011], 0.1: [0.02, -0.03, 0.01]}, "unresolved at 3 seeds"),
])
def test_c5_rule(gains, verdict):
    c = claims_text.claim_c5(adapt(gains), REFS)
    assert c.verdict == verdict, c.rule


def test_c5_finding_uses_feasible_seeds_only():
    c = claims_text.claim_c5(adapt({0.01: [0.01, 0.012]}, landing=0.5), REFS)
    assert c.finding.endswith("no seed of any α")


def test_c6_rule_and_budget():
    cost = {"first_s": 2.0, "wall_s": 1.0, "value": 0.12, "states": 100, "n_eave": 25,
            "n_moves": 5}
    assert claims_text.claim_c6(cost).verdict == claims.NOT
    assert claims_text.claim_c6({**cost, "first_s": 61.0}).verdict == claims.REPRODUCED
    r = readings.c6(cost)
    assert r["verdict"].tolist() == [claims.REPRODUCED, claims.NOT, claims.NOT, claims.NOT]


@pytest.mark.parametrize("landing,verdict", [(1.0, claims.REPRODUCED), (0.98, claims.PARTLY)])
def test_c7_rule(landing, verdict):
    assert claims_text.claim_c7(adapt({0.01: [0.01, 0.01]}, landing), REFS).verdict == verdict


def test_c7_below_the_straight_line_is_not_reproduced():
    t = adapt({0.01: [-0.02, -0.02]})
    assert claims_text.claim_c7(t, REFS).verdict == claims.NOT


def one_seed(dist_rows, landed, slot, n_slots=10):
    return {"seed": 0, "gu_distance": np.array(dist_rows, float), "landed": np.array(landed),
            "landing_slot": np.array(slot), "n_slots": n_slots}


def test_c1_readings_count_by_hand():
    # path 0: 6 slots at 12 m (min 12), lands at slot 8; path 1: passes at 4 m, lands at slot 5
    p0 = [20, 12, 12, 12, 12, 12, 12, 20, 30, 30]
    p1 = [20, 4, 20, 30, 30, 30, 30, 30, 30, 30]
    r = readings.c1([one_seed([p0, p1], [True, True], [8, 5])], None)
    assert len(r) == 5 * 3 * 4 * 3 and r["primary"].sum() == 1
    def at(v, l, f, a):
        return r[(r.vicinity_m == v) & (r.linger_slots == l) & (r.late_fraction == f)
                 & (r.approach_m == a)].iloc[0]
    # path 0 lingers 6 slots (< 25): no reading counts it; primary fraction 0
    assert at(15.0, 50, 0.75, 10.0).statistic == 0.0
    assert r["statistic"].max() == 0.0
    assert r["verdict"].eq(claims.NOT).all()


def test_c1_readings_with_a_lingering_path():
    n = 100
    d = np.full(n, 40.0)
    d[20:60] = 12.0  # 40 slots at 12 m, closest 12 m
    r = readings.c1([one_seed([d], [True], [80], n_slots=n)], None)
    ok = r[r.statistic == 1.0]
    # passes iff vicinity ≥ 15 (12 m), linger ≤ 40 slots (25 only), late ≤ 0.75, approach 15
    assert set(ok.vicinity_m) == {15.0, 20.0, 25.0, 30.0} and set(ok.linger_slots) == {25}
    assert set(ok.late_fraction) == {0.5, 0.6, 0.75} and set(ok.approach_m) == {15.0}
    assert len(ok) == 4 * 1 * 3 * 1
    assert (ok.verdict == claims.REPRODUCED).all()


def flat_curves(levels, seeds=4, n_blocks=30):
    rows = [{"alpha": a, "seed": s, "episode": (b + 1) * 1000,
             "episode_return": lev + 3.0 * s + (0.5 if (s + b) % 2 else -0.5),
             "avg_secrecy_rate": lev / 1e4, "landing_rate": 0.92, "landing_slot": 30.0}
            for a, lev in levels.items() for s in range(seeds) for b in range(n_blocks)]
    return pd.DataFrame(rows)


def test_readings_of_c2_to_c4_have_one_primary_matching_the_rule():
    cv = flat_curves({0.01: 3100.0, 0.1: 3000.0, 0.3: 2900.0})
    r2, r3, r4 = readings.c2(cv), readings.c3(cv), readings.c4(cv)
    assert (len(r2), len(r3), len(r4)) == (27, 4, 12)
    assert all(r["primary"].sum() == 1 for r in (r2, r3, r4))
    assert r2.loc[r2.primary, "verdict"].item() == claims.claim_c2(cv).verdict == claims.REPRODUCED
    # landing rate 0.92: the 0.95 readings fail every α
    assert set(r2.loc[r2.landing_threshold == 0.95, "verdict"]) == {claims.NOT}
    assert r3.loc[r3.primary, "verdict"].item() == claims.claim_c3(cv).verdict
    assert r4.loc[r4.primary, "verdict"].item() == claims.claim_c4(cv, pd.DataFrame(
        columns=["alpha", "seed", "exact_avg_secrecy_rate", "exact_landing_probability"])).verdict


REFS_D48 = {"straight_line": 0.09, "open_loop_optimum": 0.105, "online_optimum": 0.19,
            "straight_line_hover0": 0.01, "open_loop_optimum_hover0": 0.104,
            "online_optimum_hover0": 0.189, "straight_landing_slot": 25}


def test_c7_references_per_margin_and_hover():
    assert claims_text.c7_reference(REFS_D48) == 0.09
    assert claims_text.c7_reference(REFS_D48, "gap_5pct") == pytest.approx(0.09 + 0.05 * 0.10)
    assert claims_text.c7_reference(REFS_D48, "open_loop_optimum", "zero") == 0.104
    assert claims_text.c7_reference(REFS_D48, "gap_5pct", "zero") == pytest.approx(
        0.01 + 0.05 * 0.179)


def test_c7_readings_cover_threshold_margin_hover_and_calibration():
    # greedy 0.1 (D9) and 0.05 (hover = 0), every seed lands: above the straight line under
    # both readings, below the open-loop optimum under both, above straight + 5 % gap (0.095)
    t = adapt({0.01: [0.0, 0.0]}).assign(exact_avg_secrecy_rate_hover0=0.05)
    other = {"greedy_avg_secrecy_rate": 0.09, "behaviour": 0.0, "approach": 1.0, "linger": 0.0,
             "late_landing": 0.0, "train_landing_rate": 1.0, "train_return": 3000.0}
    cal = pd.DataFrame([
        {"zeta": 300.0, "eta": 3.0, "q0": 30.0, "seed": s, "greedy_landing_rate": 1.0,
         "greedy_landing_slot": 25.0, "exact_avg_secrecy_rate": 0.0902,
         "exact_landing_probability": 1.0, **other} for s in (100, 101)] + [
        {"zeta": 3000.0, "eta": 3.0, "q0": 30.0, "seed": s, "greedy_landing_rate": 0.2,
         "greedy_landing_slot": 90.0, "exact_avg_secrecy_rate": 0.2,
         "exact_landing_probability": 0.2, **other} for s in (100, 101)])
    r = readings.c7(t, REFS_D48, cal, 0.3)
    fig = r[r["calibration"] == readings.REPORTED_C7]
    assert len(fig) == 18 and fig["primary"].sum() == 1
    v = fig.set_index(["feasible_landing", "margin", "hover"])["verdict"]
    assert v[(0.99, "straight_line", "counted")] == claims.REPRODUCED
    assert v[(0.99, "gap_5pct", "counted")] == claims.REPRODUCED
    assert v[(0.99, "open_loop_optimum", "counted")] == claims.NOT
    assert v[(0.99, "open_loop_optimum", "zero")] == claims.NOT
    assert v[(0.99, "straight_line", "zero")] == claims.REPRODUCED
    cal_rows = r[r["calibration"] != readings.REPORTED_C7]  # only the setting that lands
    assert cal_rows["calibration"].tolist() == ["ζ=300, η=3, q0=30"]
    assert cal_rows["verdict"].tolist() == [claims.REPRODUCED]
    assert cal_rows["statistic"].iloc[0] == pytest.approx(0.0002)
    line = claims_text.c7_calibration_line(r, readings.landing_settings(cal), REFS_D48)
    assert line.startswith("1 of 1 calibration readings reproduce C7")
    assert "mean slot 25 to 25" in line and "0.0150 above the straight line" in line


@pytest.mark.parametrize("stable,curve,feasible,start", [
    (True, True, True, "reproduced"),
    (True, True, False, "partly (only for the ξ-greedy training curve as plotted)"),
    (True, False, True, "partly (only among feasible greedy policies)"),
    (False, True, True, "not reproduced"),
    (True, False, False, "not reproduced"),
])
def test_c4_under_d22_as_first_written(stable, curve, feasible, start):
    text = claims.c4_as_first_written(stable, curve, feasible)
    assert f"P(9b) ≥ 0.95 part of the verdict) it is {start};" in text


def test_c5_hover_reading_uses_the_hover0_columns():
    t = adapt({0.01: [0.01, 0.012, 0.011]})
    for k in ("most_likely", "start", "stationary"):
        t[f"blind_{k}_rate_hover0"] = 0.2
    t["exact_avg_secrecy_rate_hover0"] = 0.1
    r = readings.c5(t).set_index(["blind_guess", "hover"])
    assert r.loc[("most_likely", "counted"), "verdict"] == claims.REPRODUCED
    assert r.loc[("most_likely", "zero"), "verdict"] == claims.NOT
    assert r.loc[("most_likely", "zero"), "statistic"] == pytest.approx(-0.1)


def test_c5_power_line_for_an_interval_containing_zero():
    from replication.analysis import metrics
    t = adapt({0.1: [0.01, -0.005, 0.02]})
    diffs = claims_text.adaptation_diffs(t)
    (line,) = claims_text.c5_power_lines(t, diffs)
    d = np.array([0.01, -0.005, 0.02])
    need = metrics.seeds_needed(d.mean(), d.std(ddof=1))
    assert need is not None and need > 3
    assert line == (f"α=0.1 greedy minus blind: mean +0.0083, spread 0.0126 over 3 seeds → "
                    f"{need} seeds would resolve it (paired t-test, 5 %, power 0.8)")
    resolved = adapt({0.1: [0.01, 0.011, 0.012]})
    assert claims_text.c5_power_lines(resolved, claims_text.adaptation_diffs(resolved)) == []


def test_c6_wrong_model_sentence_counts_only_wrong_models():
    v = pd.DataFrame([{"model": m, "learner": l, "verdict": verdict}
                      for m, l, verdict in [("uniform", "a", "beats"), ("lazy", "a", "beats"),
                                            ("lazy", "b", "falls short"),
                                            ("drift", "a", "no difference"),
                                            ("drift", "b", "beats")]])
    assert claims_text.c6_wrong_model_sentence(v).endswith(
        "2 models), a model-free learner beats it in 2 of 4 (model, learner) cases")


def test_calibration_scope_names_the_claims_with_calibration_readings():
    from replication.report.sections.claims import calibration_scope
    text = calibration_scope()
    assert text.startswith("Readings at other calibration points exist for C1, C7 only")
    assert "so C2, C3, C4, C5, C6 are robust or not" in text
