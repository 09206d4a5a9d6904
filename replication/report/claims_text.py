"""The claims of the paper's text, not of its figures (D40), and the rules that decide them.

**C5** (abstract, Sec. I: "learns to adapt its trajectory to roaming attackers"). Per run of
fig3_fig4 (each α, each seed) the final greedy policy's exact E[Eq. (8)] minus that of the same
policy made blind to the eave (:func:`replication.model.adaptation.blind_policy`: in slot s the
action it takes with the eave at its most likely slot-s position). Paired per seed (the same
policy), 95 % t-interval over seeds (D42). *Reproduced* when the interval lies above 0 for every
α; *not reproduced* when it lies below 0 for some α or its upper end is ≤ 0 for every α;
otherwise *unresolved at n seeds*. Evidence: the open-loop optimum (the best plan that ignores
the eave) and the share of slots where the greedy action changes with the eave's position. The
(9b) finding repeats the difference over the seeds whose greedy policy has P(9b) ≥ 0.99.

**C6** (Sec. II: solving (9) needs the eave's path in advance and is computationally
intensive). The exact online optimum of (9) (backward induction over slot, UAV and eave
position, :func:`replication.model.optimum.online_optimum`) is timed by a task of the
pipeline that produced the data (:mod:`replication.pipeline.claims`); it reads the
walk model (D8) and observes the current eave position, never the path. *Not reproduced* when
its slower (first) call takes at most ``C6_BUDGET_S`` = 60 s; *reproduced* otherwise. The
finding says what it needs that Q-learning does not.

**C7** (Sec. V: the agent learns a trajectory that optimises the secrecy rate and completes its
flight task). *Reproduced* when for some α the mean over seeds of the final greedy policies'
exact E[Eq. (8)] exceeds the exact straight line and every seed has P(9b) ≥ 0.99 (D43);
*partly* when some α exceeds the straight line only with a seed violating (9b); *not
reproduced* otherwise.

**Readings of D48** (:mod:`.readings`): C5 and C7 are also decided with the slots at the landing
point counted 0 in Eq. (8) (``hover = "zero"``, :func:`replication.model.mdp.without_hover`,
every reference re-optimised for it); C7's reference is also the straight line plus 5 % of the
gap to the online optimum, or the open-loop optimum (:data:`C7_MARGINS`); and each calibration
setting that lands is a C7 reading of its own.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from replication.analysis import metrics
from replication.analysis.adaptation import HOVER
from replication.report.claims import (FEASIBLE_LANDING, NOT, PARTLY, REPRODUCED, Claim,
                                       fmt_ci, unresolved)

C6_BUDGET_S = 60.0
#: what "optimises the secrecy rate" must exceed (D48; the first is the primary reading)
C7_MARGINS = ("straight_line", "gap_5pct", "open_loop_optimum")
C7_GAP_SHARE = 0.05


def c7_reference(refs: dict, margin: str = "straight_line", hover: str = "counted") -> float:
    """The exact value C7's greedy policies must exceed under one reading (D48)."""
    sfx = HOVER[hover]
    straight = refs["straight_line" + sfx]
    if margin == "gap_5pct":
        return straight + C7_GAP_SHARE * (refs["online_optimum" + sfx] - straight)
    return refs[margin + sfx]


def adaptation_diffs(table: pd.DataFrame, guess: str = "most_likely",
                     min_landing: float | None = None, hover: str = "counted") -> dict:
    """{α: (mean of greedy minus blind E[Eq. (8)] over seeds, low, high)}, paired t (D42);
    only seeds with P(9b) ≥ ``min_landing`` when it is given (α without such seeds left out);
    ``hover``: how Eq. (8) scores the slots at the landing point (D48)."""
    sfx = HOVER[hover]
    out = {}
    for a, sub in table.groupby("alpha"):
        if min_landing is not None:
            sub = sub[sub["exact_landing_probability"] >= min_landing]
        if len(sub):
            out[float(a)] = metrics.paired_t_ci(
                (sub["exact_avg_secrecy_rate" + sfx] - sub[f"blind_{guess}_rate" + sfx]).to_numpy())
    return out


def c5_decide(diffs: dict, n_seeds: int) -> str:
    if diffs and all(lo > 0 for _, lo, _ in diffs.values()):
        return REPRODUCED
    if any(hi < 0 for *_, hi in diffs.values()) or all(hi <= 0 for *_, hi in diffs.values()):
        return NOT
    return unresolved(n_seeds)


def c5_power_lines(table: pd.DataFrame, diffs: dict, guess: str = "most_likely") -> list[str]:
    """D42 for C5: per α whose interval contains 0, the seeds a paired t-test (5 %, power 0.8)
    would need at the observed mean and spread of greedy minus blind."""
    out = []
    for a, (est, lo, hi) in diffs.items():
        if lo > 0 or hi < 0:
            continue
        sub = table[np.isclose(table["alpha"], a)]
        d = (sub["exact_avg_secrecy_rate"] - sub[f"blind_{guess}_rate"]).to_numpy(float)
        need = metrics.seeds_needed(float(d.mean()), float(d.std(ddof=1)))
        out.append(f"α={a:g} greedy minus blind: mean {d.mean():+.4f}, spread {d.std(ddof=1):.4f} "
                   f"over {len(d)} seeds → " + (f"{need} seeds would resolve it (paired t-test, "
                                                 "5 %, power 0.8)" if need else
                                                 "no number of seeds resolves a zero mean"))
    return out


def claim_c5(table: pd.DataFrame, refs: dict) -> Claim:
    """table: :func:`replication.analysis.adaptation.adaptation_table`; refs: its references."""
    n = int(table.groupby("alpha")["seed"].nunique().min())
    diffs = adaptation_diffs(table)
    verdict = c5_decide(diffs, n)
    above = sum(lo > 0 for _, lo, _ in diffs.values())
    rule = (f"greedy minus blind E[Eq. (8)] (paired per seed, 95 % t-interval): above 0 for "
            f"{above} of {len(diffs)} α")
    means = table.groupby("alpha").mean(numeric_only=True)
    ev = [f"α={a:g}: greedy {r.exact_avg_secrecy_rate:.4f} (P(9b) "
          f"{r.exact_landing_probability:.3f}), blind {r.blind_most_likely_rate:.4f} (P(9b) "
          f"{r.blind_most_likely_landing:.3f}); greedy minus blind {fmt_ci(diffs[a], 4)}; the "
          f"greedy action differs between the eave positions it can meet in "
          f"{r.eave_dependence:.1%} of its slots before landing" for a, r in means.iterrows()]
    ev.append(f"open-loop optimum (the best plan blind to the eave, lands) "
              f"{refs['open_loop_optimum']:.4f}, straight line {refs['straight_line']:.4f} "
              f"(exact); {sum(means['exact_avg_secrecy_rate'] > refs['open_loop_optimum'])} of "
              f"{len(means)} α's greedy policies beat the open-loop optimum on average")
    ev += c5_power_lines(table, diffs)
    feas = adaptation_diffs(table, min_landing=FEASIBLE_LANDING)
    n_feas = table[table["exact_landing_probability"] >= FEASIBLE_LANDING].groupby("alpha").size()
    finding = ("over the seeds whose greedy policy satisfies (9b) (P ≥ "
               f"{FEASIBLE_LANDING}): " + ("; ".join(
                   f"α={a:g} ({int(n_feas[a])} seeds): {fmt_ci(d, 4)}" for a, d in feas.items())
                   if feas else "no seed of any α"))
    return Claim("C5", "abstract, Sec. I", "the agent learns to adapt its trajectory to roaming "
                 "attackers", verdict, rule, ev, {"diffs": diffs}, finding)


def c6_decide(first_s: float, budget: float = C6_BUDGET_S) -> str:
    return REPRODUCED if first_s > budget else NOT


def claim_c6(cost: dict) -> Claim:
    """cost: :func:`replication.analysis.adaptation.online_cost`."""
    verdict = c6_decide(cost["first_s"])
    rule = (f"the exact online optimum took {cost['first_s']:.2f} s (first call) "
            + ("≤" if verdict == NOT else ">") + f" {C6_BUDGET_S:g} s")
    ev = [f"backward induction over {cost['states']:,} (slot, UAV, eave) states: "
          f"{cost['first_s']:.2f} s on its first call (compilation or cache load included), "
          f"{cost['wall_s']:.2f} s on the second (wall time, measured by the pipeline's "
          "timing task of this data, one core)",
          f"its exact E[Eq. (8)] {cost['value']:.4f} bit/s/Hz",
          f"it reads the eave's walk model ({cost['n_eave']} positions, {cost['n_moves']} "
          "equally likely moves, D8) and the current eave position, never the eave's path"]
    finding = ("(9) is solved exactly online without the eave's path, but with its walk model; "
               "Q-learning needs neither, so the motivation holds only for an unknown walk model")
    return Claim("C6", "Sec. II", "solving (9) needs the eave's path in advance and is too "
                 "costly, hence Q-learning", verdict, rule, ev, dict(cost), finding)


def c6_wrong_model_sentence(verdicts: pd.DataFrame) -> str:
    """The other half of C6's motivation (D40): with a wrong walk model (the mobility study,
    D37-D38), where model-free learning beat the mis-specified planner."""
    wrong = verdicts[verdicts["model"] != "uniform"]
    wins = wrong[wrong["verdict"] == "beats"]
    return (f"when the planner's walk model is wrong (section \"Does being model-free pay?\", "
            f"{wrong['model'].nunique()} models), a model-free learner beats it in {len(wins)} "
            f"of {len(wrong)} (model, learner) cases")


def c7_decide(table: pd.DataFrame, straight: float,
              min_landing: float = FEASIBLE_LANDING,
              rate: str = "exact_avg_secrecy_rate") -> tuple[str, float]:
    """(verdict, largest mean greedy E[Eq. (8)] minus the reference ``straight`` over α);
    ``rate``: the column holding the policies' exact values under the reading."""
    g = table.groupby("alpha").agg(rate=(rate, "mean"),
                                   worst=("exact_landing_probability", "min"))
    above = g[g["rate"] > straight]
    stat = float((g["rate"] - straight).max())
    if (above["worst"] >= min_landing).any():
        return REPRODUCED, stat
    return (PARTLY if len(above) else NOT), stat


def claim_c7(table: pd.DataFrame, refs: dict) -> Claim:
    verdict, stat = c7_decide(table, refs["straight_line"])
    g = table.groupby("alpha").agg(rate=("exact_avg_secrecy_rate", "mean"),
                                   worst=("exact_landing_probability", "min"),
                                   feasible=("exact_landing_probability",
                                             lambda p: int((p >= FEASIBLE_LANDING).sum())),
                                   n=("seed", "nunique"))
    rule = (f"largest mean greedy E[Eq. (8)] minus the straight line {stat:+.4f}"
            + {REPRODUCED: ", with every seed of that α satisfying (9b)",
               PARTLY: ", but only with seeds violating (9b)",
               NOT: ": no α beats flying straight"}[verdict])
    ev = [f"α={a:g}: {r.rate:.4f} bit/s/Hz, {int(r.feasible)} of {int(r.n)} seeds with P(9b) ≥ "
          f"{FEASIBLE_LANDING} (lowest P(9b) {r.worst:.3f})" for a, r in g.iterrows()]
    ev.append(f"straight line {refs['straight_line']:.4f} (exact, lands)")
    if "exact_avg_secrecy_rate_hover0" in table:
        h0 = table.groupby("alpha")["exact_avg_secrecy_rate_hover0"].mean()
        ev.append("with the slots at the landing point counted 0 (hover = 0, D48): "
                  + ", ".join(f"α={a:g}: {v:.4f}" for a, v in h0.items())
                  + f"; straight line {refs['straight_line_hover0']:.4f}, open-loop optimum "
                  f"{refs['open_loop_optimum_hover0']:.4f}, online optimum "
                  f"{refs['online_optimum_hover0']:.4f} (exact, re-optimised for it)")
    return Claim("C7", "Sec. V", "the agent learns a trajectory that optimises the secrecy "
                 "rate and completes its flight task", verdict, rule, ev, {"statistic": stat})


def c7_calibration_line(rows: pd.DataFrame, settings: dict[str, pd.DataFrame],
                        refs: dict) -> str:
    """What C7's calibration readings that reproduce are (D48): their margin over the straight
    line, where their greedy flights land (sampled) and how far the open-loop optimum is;
    ``settings``: each reading's per-seed calibration rows by label
    (:func:`replication.report.readings.landing_settings`)."""
    cal = rows[~rows["calibration"].str.startswith("reported")]
    won = cal[cal["verdict"] == REPRODUCED]
    if not len(won):
        return f"no calibration reading reproduces C7 (of {len(cal)})"
    slots = [float(settings[label]["greedy_landing_slot"].mean()) for label in won["calibration"]]
    return (f"{len(won)} of {len(cal)} calibration readings reproduce C7: they beat the straight "
            f"line by {won['statistic'].min():.5f} to {won['statistic'].max():.5f} bit/s/Hz "
            f"(exact), their greedy flights land at mean slot {min(slots):.0f} to "
            f"{max(slots):.0f} (sampled; the straight line lands at slot "
            f"{refs['straight_landing_slot']}), while the open-loop optimum is "
            f"{refs['open_loop_optimum'] - refs['straight_line']:.4f} above the straight line")


def stat_or_nan(values) -> float:
    v = np.asarray(list(values), float)
    return float(v.min()) if len(v) else float("nan")
