"""The paper's claims C1-C4 (its figures) and the rules that decide their verdicts (D21, D22,
D39-D43); the claims of its text, C5-C7, are in :mod:`.claims_text`.

**Provenance (D41, from git).** D21's thresholds were fixed before any reported run was scored
(they are also the calibration's objective, D3-D5, so ζ, η, q0 were chosen to maximise C1's
fraction on the calibration seeds); D22's verdict thresholds were fixed after the first
full-scale report on the same seeds 0-9 had been generated and read, so they are not blind to
its numbers; the readings, paired statistics and C5-C7 rules of D39-D43 were committed before
they were computed on any data, but after that report (and the C1 readings recomputed from it)
had been read, and D48's after a referee had read the next one. Each rule is a pure function of tables that can be built by
hand (``tests/report/test_claims.py`` puts synthetic inputs on both sides of every threshold).
The report only renders what these functions return. Constraint (9b) (the UAV is at the
landing point in slot N) is part of every rule: a flight that does not land is infeasible.

**C1** (Fig. 2: fly to the GU, look for better secrecy near it, reach the landing point at the
end). Per greedy flight, the D21 test of :func:`.metrics.path_behaviour`: approach (≤ 10 m of
the GU), linger (≥ 50 slots within 15 m) and late landing (lands, at slot ≥ 0.75 N); these are
the primary reading, the others are D39's. With f = fraction of all greedy flights (seeds x
evaluation paths) passing all three: *reproduced* when f ≥ ``C1_REPRODUCED`` = 0.5; *partly*
when f ≥ ``C1_PARTLY`` = 0.10 **and** at least half of the seeds show it on ≥ 0.10 of their
own paths; *not reproduced* otherwise.

**C2** (Fig. 3: for every α training converges and earns high reward by reaching s_L). Per α:
converged (:func:`.metrics.converged`: the last two 10,000-episode windows of the seed-mean
curve within 2 %) **and** the ξ-greedy training episodes land at rate ≥ ``C2_LANDING`` = 0.9
(mean over seeds, last 10,000 episodes). *Reproduced* when every α passes, *partly* when at
least one does, *not reproduced* when none does.

**C3** (Fig. 3: α = 0.01 earns the highest late reward). Late reward = mean episodic reward over
the last 20,000 episodes, one value per seed. Runs of different α with the same seed share
their training and evaluation random streams (``seed_streams``), so the comparison is paired
(D42): per seed, α = 0.01 minus the other α, with a 95 % Student-t interval over the seeds
(:func:`.metrics.paired_t_ci`). *Reproduced* when both intervals lie above 0; *not reproduced*
when one lies below 0; otherwise *unresolved at n seeds* (never "partly" from an interval that
contains 0), with the seeds a paired t-test would need (:func:`.metrics.seeds_needed`).

**C4 as stated** (Fig. 4: the secrecy rate stabilises, and α = 0.01 reaches the highest): the
seed-mean secrecy curve of every α converged (as C2) and the late ξ-greedy training secrecy
rate (as plotted) ranks α = 0.01 highest (paired, as C3). Not stable: *not reproduced*. The
**(9b) finding** is separate (D40): each seed's final greedy policy evaluated exactly
(:func:`replication.model.optimum.policy_expectation`), feasible when P(9b) ≥
``FEASIBLE_LANDING`` = 0.99 (D43), and the ranking among feasible policies. The rule also
states the verdict of D22 as first written (:func:`c4_as_first_written`, D48: the feasible
ranking, at P(9b) ≥ 0.95, part of the verdict), since D40's split came after D22's report.
"""


from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from replication.analysis import metrics, multiverse

C1_REPRODUCED = 0.5
C1_PARTLY = 0.10
C1_SEED_SHARE = 0.5
C2_LANDING = 0.9
CONVERGED_TOLERANCE = 0.02
LAND_BLOCKS = 10  # last 10,000 episodes (1000-episode blocks, D19)
LATE_BLOCKS = 20  # last 20,000 episodes
FEASIBLE_LANDING = 0.99  # D43
D22_FEASIBLE = 0.95  # C4's feasibility threshold in D22 as first written (D48)
MIN_FEASIBLE_SEEDS = 2
LAST_EVALUATIONS = 5  # D43: sampled greedy metrics over the last K stored evaluations
BEST_ALPHA = 0.01

REPRODUCED, PARTLY, NOT = "reproduced", "partly", "not reproduced"


def unresolved(n_seeds: int) -> str:
    """The verdict of an interval rule whose intervals contain 0 (D42)."""
    return f"unresolved at {n_seeds} seeds"


@dataclass
class Claim:
    """One claim's verdict, the rule branch that decided it and the numbers behind it."""

    id: str
    figure: str
    statement: str
    verdict: str
    rule: str  #: which branch of the rule fired, with its threshold
    evidence: list[str] = field(default_factory=list)  #: measured facts, one per item
    values: dict = field(default_factory=dict)  #: the numbers, for tests and other sections
    finding: str = ""  #: the separate (9b) finding, where one applies (D40)
    spread: multiverse.Spread | None = None  #: the verdicts over its readings (D39)


def fmt_ci(ci, digits=3) -> str:
    est, lo, hi = ci
    return f"{est:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


# ------------------------------------------------------------------------------------ C1

def c1_decide(behaviour: pd.DataFrame) -> tuple[str, str, float, int]:
    """(verdict, rule, fraction, seeds showing it) from a (seed, path) table with column all."""
    return c1_from_seeds(behaviour.groupby("seed")["all"].mean().to_numpy(),
                         float(behaviour["all"].mean()))


def c1_from_seeds(per_seed: np.ndarray, frac: float | None = None) -> tuple[str, str, float, int]:
    """The C1 rule from each seed's fraction of flights showing the behaviour (``frac``: the
    fraction over all flights; the mean of ``per_seed`` when every seed has as many paths)."""
    per_seed = np.asarray(per_seed, float)
    frac = float(per_seed.mean()) if frac is None else frac
    seeds_showing = int((per_seed >= C1_PARTLY).sum())
    n_seeds = len(per_seed)
    if frac >= C1_REPRODUCED:
        return REPRODUCED, f"fraction of flights showing it {frac:.3f} ≥ {C1_REPRODUCED}", \
            frac, seeds_showing
    if frac >= C1_PARTLY and seeds_showing >= C1_SEED_SHARE * n_seeds:
        return PARTLY, (f"{C1_PARTLY} ≤ fraction {frac:.3f} < {C1_REPRODUCED}, and "
                        f"{seeds_showing} of {n_seeds} seeds show it on ≥ {100 * C1_PARTLY:.0f} "
                        "% of their paths"), frac, seeds_showing
    rule = (f"fraction {frac:.3f} < {C1_PARTLY}" if frac < C1_PARTLY else
            f"fraction {frac:.3f} ≥ {C1_PARTLY} but only {seeds_showing} of {n_seeds} seeds "
            f"show it on ≥ {100 * C1_PARTLY:.0f} % of their paths (< half)")
    return NOT, rule, frac, seeds_showing


def claim_c1(behaviour: pd.DataFrame) -> Claim:
    """behaviour: one row per (seed, path), boolean columns approach, linger, late_landing, all,
    landed, and landing_slot (as :func:`replication.analysis.runs.fig2_behaviour`)."""
    cols = ["all", "approach", "linger", "late_landing", "landed"]
    per_seed = behaviour.groupby("seed")[cols].mean()
    ci = {c: metrics.bootstrap_ci(per_seed[c].to_numpy()) for c in cols}
    verdict, rule, frac, seeds_showing = c1_decide(behaviour)
    n_seeds = len(per_seed)
    n_paths = int(behaviour.groupby("seed").size().iloc[0])
    slots = behaviour.loc[behaviour["landed"].astype(bool), "landing_slot"]
    ev = [f"{n_seeds} seeds x {n_paths} eave paths (95 % BCa bootstrap CI over seeds)",
          f"all three parts: {fmt_ci(ci['all'], 2)}; seeds showing it on ≥ {100 * C1_PARTLY:.0f} % of "
          f"paths: {seeds_showing} of {n_seeds}",
          f"approach ≤ {metrics.APPROACH_M:g} m: {fmt_ci(ci['approach'], 2)}",
          f"linger ≥ {metrics.LINGER_SLOTS} slots within {metrics.VICINITY_M:g} m: "
          f"{fmt_ci(ci['linger'], 2)}",
          f"land at slot ≥ {metrics.LATE_FRACTION:g} N: {fmt_ci(ci['late_landing'], 2)}",
          f"land at all (9b): {fmt_ci(ci['landed'], 2)}"
          + (f", mean landing slot {slots.mean():.1f}" if len(slots) else "")]
    return Claim("C1", "Fig. 2", "the agent flies toward the GU, stays in its vicinity where "
                 "secrecy is better, and reaches the landing point by the end of the flight",
                 verdict, rule, ev, {"fraction": frac, "seeds_showing": seeds_showing,
                                     "landed": float(behaviour["landed"].mean())})


# ------------------------------------------------------------------------------------ C2

def last_evaluations_lines(greedy: pd.DataFrame, k: int = LAST_EVALUATIONS) -> list[str]:
    """Per α: the sampled greedy landing rate and secrecy rate over the last ``k`` stored
    evaluations (mean over seeds and evaluations, and the range of the seed-mean over those
    ``k``, D43). greedy: :func:`replication.analysis.runs.greedy_curves`."""
    out = []
    for a, sub in greedy.groupby("alpha"):
        eps = sorted(sub["episode"].unique())[-k:]
        per = sub[sub["episode"].isin(eps)].groupby("episode")[["landing_rate",
                                                                 "avg_secrecy_rate"]].mean()
        out.append(f"α={a:g}, last {len(eps)} greedy evaluations (episodes {eps[0]:,}-"
                   f"{eps[-1]:,}, sampled paths): landing rate {per['landing_rate'].mean():.3f} "
                   f"(range {per['landing_rate'].min():.3f}-{per['landing_rate'].max():.3f}), "
                   f"secrecy rate {per['avg_secrecy_rate'].mean():.4f} (range "
                   f"{per['avg_secrecy_rate'].min():.4f}-{per['avg_secrecy_rate'].max():.4f})")
    return out


def late(curves: pd.DataFrame, value: str, blocks: int) -> pd.DataFrame:
    """Per (alpha, seed): mean of ``value`` over the last ``blocks`` 1000-episode blocks."""
    last = curves.sort_values("episode").groupby(["alpha", "seed"]).tail(blocks)
    return last.groupby(["alpha", "seed"], as_index=False)[value].mean()


def converged_alpha(curves: pd.DataFrame, alpha: float, value: str, window: int = 10,
                    tolerance: float = CONVERGED_TOLERANCE) -> bool:
    c = curves[np.isclose(curves["alpha"], alpha)].groupby("episode")[value].mean()
    return metrics.converged(c.sort_index().to_numpy(), window, tolerance)


def c2_passes(curves: pd.DataFrame, landing: float = C2_LANDING,
              tolerance: float = CONVERGED_TOLERANCE, window: int = LAND_BLOCKS) -> dict:
    """{α: (converged, landing-rate CI over seeds, passes)} under one C2 reading."""
    land = late(curves, "landing_rate", window)
    out = {}
    for a in sorted(curves["alpha"].unique()):
        conv = converged_alpha(curves, a, "episode_return", window, tolerance)
        lr = metrics.bootstrap_ci(land.loc[np.isclose(land["alpha"], a), "landing_rate"])
        out[a] = (conv, lr, conv and lr[0] >= landing)
    return out


def peak_landing_line(greedy: pd.DataFrame) -> str:
    """Per α, the highest seed-mean greedy landing rate over the stored evaluations (sampled
    paths) and where it was, against the last K evaluations' mean: learned, then lost?"""
    parts = []
    for a, sub in greedy.groupby("alpha"):
        curve = sub.groupby("episode")["landing_rate"].mean()
        last = curve.iloc[-LAST_EVALUATIONS:].mean()
        parts.append(f"α={a:g}: {curve.max():.3f} at episode {int(curve.idxmax()):,}, "
                     f"{last:.3f} over the last {LAST_EVALUATIONS}")
    return ("highest seed-mean greedy landing rate over the stored evaluations (sampled paths) "
            "against the end of training: " + "; ".join(parts))


def count_verdict(k: int, n: int) -> str:
    return REPRODUCED if k == n else PARTLY if k else NOT


def claim_c2(curves: pd.DataFrame, greedy_exact: pd.DataFrame | None = None,
             greedy: pd.DataFrame | None = None) -> Claim:
    """curves: block means per (alpha, seed, episode) with episode_return, landing_rate;
    greedy_exact (optional, evidence only): per (alpha, seed) exact_landing_probability;
    greedy (optional, evidence only): the stored greedy evaluations (last K of them)."""
    res = c2_passes(curves)
    ev = []
    for a, (conv, lr, ok) in res.items():
        txt = (f"α={a:g}: converged {'yes' if conv else 'no'}, ξ-greedy training landing rate "
               f"(last 10,000 episodes, BCa CI over seeds) {fmt_ci(lr)}")
        if greedy_exact is not None:
            g = greedy_exact[np.isclose(greedy_exact["alpha"], a)]
            txt += (f"; final greedy policy lands with probability {g['exact_landing_probability'].mean():.3f}"
                    " (exact, mean over seeds)")
        ev.append(txt + (" → passes" if ok else " → fails"))
    if greedy is not None:
        ev += last_evaluations_lines(greedy)
        ev.append(peak_landing_line(greedy))
    k = sum(ok for *_, ok in res.values())
    rule = (f"{k} of {len(res)} α pass (converged and training landing rate ≥ {C2_LANDING}); "
            "convergence alone passes nothing")
    return Claim("C2", "Fig. 3", "for all three α training converges and the agent earns high "
                 "episodic reward by reaching s_L", count_verdict(k, len(res)), rule, ev,
                 {"passed": k})


# ------------------------------------------------------------------------------------ C3

def paired_differences(values: pd.DataFrame, value: str, other: float,
                       best: float = BEST_ALPHA) -> np.ndarray:
    """Per seed present for both α: ``value`` of α = ``best`` minus that of α = ``other``
    (the runs share their random streams, D42)."""
    a = values[np.isclose(values["alpha"], best)].set_index("seed")[value]
    b = values[np.isclose(values["alpha"], other)].set_index("seed")[value]
    common = a.index.intersection(b.index).sort_values()
    return (a.loc[common] - b.loc[common]).to_numpy(float)


def compare_best(values: pd.DataFrame, value: str, best: float = BEST_ALPHA) -> dict:
    """{other α: (mean paired difference, low, high)} of ``value`` (one row per alpha, seed),
    best minus other, 95 % t-interval over seeds (D42)."""
    return {o: metrics.paired_t_ci(paired_differences(values, value, o, best))
            for o in sorted(values["alpha"].unique()) if not np.isclose(o, best)}


def power_lines(values: pd.DataFrame, value: str, diffs: dict, digits: int) -> list[str]:
    """For each comparison whose interval contains 0: the seeds a paired t-test (5 %, power
    0.8) would need at the observed mean and spread of the differences."""
    out = []
    for o, (est, lo, hi) in diffs.items():
        if lo <= 0 <= hi:
            d = paired_differences(values, value, o)
            need = metrics.seeds_needed(est, float(d.std(ddof=1)) if len(d) > 1 else 0.0)
            out.append(f"α={BEST_ALPHA:g} minus α={o:g}: mean {est:.{digits}f}, spread "
                       f"{d.std(ddof=1) if len(d) > 1 else 0:.{digits}f} over {len(d)} seeds → "
                       + (f"{need} seeds would resolve it (paired t-test, 5 %, power 0.8)"
                          if need else "no finite number of seeds resolves a zero difference"))
    return out


def diff_verdict(diffs: dict, n_seeds: int) -> str:
    """Reproduced when every interval lies above 0, not reproduced when one lies below 0,
    otherwise unresolved at n seeds (D42)."""
    if diffs and all(lo > 0 for _, lo, _ in diffs.values()):
        return REPRODUCED
    if any(hi < 0 for _, _, hi in diffs.values()):
        return NOT
    return unresolved(n_seeds)


def _diff_text(diffs: dict, digits: int) -> str:
    return "; ".join(f"α={BEST_ALPHA:g} minus α={o:g}: {fmt_ci(d, digits)}"
                     for o, d in diffs.items())


def _n_seeds(values: pd.DataFrame) -> int:
    return int(values.groupby("alpha")["seed"].nunique().min())


def claim_c3(curves: pd.DataFrame, blocks: int = LATE_BLOCKS) -> Claim:
    lr = late(curves, "episode_return", blocks)
    diffs = compare_best(lr, "episode_return")
    verdict = diff_verdict(diffs, _n_seeds(lr))
    means = lr.groupby("alpha")["episode_return"].mean()
    above = [o for o, (_, lo, _) in diffs.items() if lo > 0]
    rule = (f"paired intervals above 0 for {len(above)} of {len(diffs)} comparisons"
            + ("; at least one lies below 0" if any(hi < 0 for *_, hi in diffs.values()) else
               "; the others contain 0" if len(above) < len(diffs) else ""))
    ev = ["late reward (last 20,000 episodes, mean over seeds): "
          + ", ".join(f"α={a:g}: {m:.1f}" for a, m in means.items()),
          _diff_text(diffs, 1) + " (paired per seed, 95 % t-interval over seeds)",
          *power_lines(lr, "episode_return", diffs, 1)]
    return Claim("C3", "Fig. 3", "α = 0.01 earns higher episodic reward late in training than "
                 "α = 0.1 and 0.3", verdict, rule, ev, {"diffs": diffs})


# ------------------------------------------------------------------------------------ C4

def feasible_ranking(greedy_exact: pd.DataFrame, best: float = BEST_ALPHA,
                     threshold: float = FEASIBLE_LANDING) -> tuple[bool, list]:
    """Does α = ``best`` rank highest in exact E[Eq. (8)] among greedy policies that satisfy
    (9b) (P ≥ ``threshold``)? greedy_exact: one row per (alpha, seed) with
    exact_avg_secrecy_rate, exact_landing_probability. Paired over the seeds feasible for both
    α (t-interval, D42). Returns (holds, evidence lines)."""
    g = greedy_exact.assign(feasible=greedy_exact["exact_landing_probability"] >= threshold)
    lines = []
    for a, sub in g.groupby("alpha"):
        f = sub[sub["feasible"]]
        lines.append(f"α={a:g}: {len(f)} of {len(sub)} seeds feasible (P(9b) ≥ "
                     f"{threshold}, mean P(9b) {sub['exact_landing_probability'].mean():.3f}), "
                     f"exact E[Eq. (8)] {sub['exact_avg_secrecy_rate'].mean():.4f} over all seeds"
                     + (f", {f['exact_avg_secrecy_rate'].mean():.4f} over feasible ones" if len(f) else ""))
    feas = g[g["feasible"]]
    mine = feas[np.isclose(feas["alpha"], best)]
    if len(mine) < MIN_FEASIBLE_SEEDS:
        lines.append(f"α={best:g} has {len(mine)} feasible seeds (< {MIN_FEASIBLE_SEEDS}): "
                     "no ranking among feasible policies")
        return False, lines
    holds = True
    for o in sorted(g["alpha"].unique()):
        if np.isclose(o, best):
            continue
        other = feas[np.isclose(feas["alpha"], o)]
        if len(other) == 0:
            lines.append(f"α={o:g} has no feasible seed: beaten")
            continue
        d = paired_differences(feas, "exact_avg_secrecy_rate", o, best)
        if len(d) < MIN_FEASIBLE_SEEDS:
            lines.append(f"α={best:g} and α={o:g} share {len(d)} feasible seeds: not ranked")
            holds = False
            continue
        ci = metrics.paired_t_ci(d)
        holds &= ci[1] > 0
        lines.append(f"feasible α={best:g} minus α={o:g} (paired over {len(d)} seeds): "
                     f"{fmt_ci(ci, 4)}")
    return holds, lines


def c4_decide(curves: pd.DataFrame, blocks: int = LATE_BLOCKS,
              tolerance: float = CONVERGED_TOLERANCE) -> tuple[str, dict, dict, pd.DataFrame]:
    """(verdict as stated, stabilised per α, paired differences, late values) for one reading."""
    alphas = sorted(curves["alpha"].unique())
    conv = {a: converged_alpha(curves, a, "avg_secrecy_rate", 10, tolerance) for a in alphas}
    ls = late(curves, "avg_secrecy_rate", blocks)
    diffs = compare_best(ls, "avg_secrecy_rate")
    verdict = diff_verdict(diffs, _n_seeds(ls)) if all(conv.values()) else NOT
    return verdict, conv, diffs, ls


def c4_as_first_written(stable: bool, curve_rank: bool, feasible_rank: bool) -> str:
    """C4's verdict under D22 before D40 split off the (9b) part (D48): reproduced when stable
    and both rankings hold, partly when stable and one holds, else not reproduced."""
    if stable and curve_rank and feasible_rank:
        v = REPRODUCED
    elif stable and (curve_rank or feasible_rank):
        v = PARTLY + (" (only for the ξ-greedy training curve as plotted)" if curve_rank
                      else " (only among feasible greedy policies)")
    else:
        v = NOT
    return (f"under D22 as first written (the ranking among greedy policies with P(9b) ≥ "
            f"{D22_FEASIBLE} part of the verdict) it is {v}; D40 moved the (9b) part out of the "
            "verdict after D22's report had been read (D41)")


def claim_c4(curves: pd.DataFrame, greedy_exact: pd.DataFrame) -> Claim:
    verdict, conv, diffs, ls = c4_decide(curves)
    if not all(conv.values()):
        rule = "not every α's secrecy curve stabilised"
    elif verdict == REPRODUCED:
        rule = "stable, and α = 0.01 highest on the ξ-greedy training curve (paired intervals above 0)"
    elif verdict == NOT:
        rule = "stable, but α = 0.01 is below another α on the training curve (an interval below 0)"
    else:
        rule = "stable; the training-curve ranking is not resolved (an interval contains 0)"
    feas_rank, feas_lines = feasible_ranking(greedy_exact)
    rule += "; " + c4_as_first_written(all(conv.values()), verdict == REPRODUCED,
                                       feasible_ranking(greedy_exact, threshold=D22_FEASIBLE)[0])
    means = ls.groupby("alpha")["avg_secrecy_rate"].mean()
    ev = ["stabilised: " + ", ".join(f"α={a:g}: {'yes' if c else 'no'}" for a, c in conv.items()),
          "late ξ-greedy training secrecy rate (last 20,000 episodes, as plotted) [bit/s/Hz]: "
          + ", ".join(f"α={a:g}: {m:.4f}" for a, m in means.items()),
          _diff_text(diffs, 4) + " (paired per seed, 95 % t-interval over seeds)",
          *power_lines(ls, "avg_secrecy_rate", diffs, 4)]
    finding = (("α = 0.01 ranks highest" if feas_rank else "the ranking does not hold")
               + f" among final greedy policies that satisfy (9b) (exact P(9b) ≥ "
               f"{FEASIBLE_LANDING}): " + "; ".join(feas_lines))
    return Claim("C4", "Fig. 4", "the average secrecy rate stabilises by the end of training, "
                 "and α = 0.01 reaches the highest", verdict, rule, ev,
                 {"stable": all(conv.values()), "curve_rank": verdict == REPRODUCED,
                  "feasible_rank": feas_rank}, finding)
