"""The attribution part that opens the report section "What it takes for Q-learning to solve
problem (9)": the Shapley values of the six changes from the paper's learner to SOLVER, the
pairwise interactions that matter and the chain P0 -> P5 as one order among all of them
(:mod:`replication.analysis.attribution`; rules fixed in ``paper/deviations.md``, D32-D33).

Every sentence is computed from the attribution tables: a factor, interaction or chain step
*matters* when its magnitude exceeds :data:`~replication.analysis.attribution.NEGLIGIBLE` and
its interval excludes 0; a factor is called the *largest* only when every paired interval of
the difference between its Shapley value and another's lies above 0
(:func:`~replication.analysis.attribution.largest`).
"""

from __future__ import annotations

from math import factorial

import pandas as pd

from replication.analysis.attribution import NEGLIGIBLE, largest
from replication.experiments.attribution import FACTORS

_UNIT = {"gap": ("gap closed", "{:+.1%}"), "landing": ("P(9b)", "{:+.3f}")}


def _fmt(game: str, x: float) -> str:
    return _UNIT[game][1].format(0.0 if abs(x) < 1e-12 else x)


def _ci(game: str, r, key: str) -> str:
    return f"{_fmt(game, r[key])} [{_fmt(game, r['ci_low'])}, {_fmt(game, r['ci_high'])}]"


def attribution_table(shapley: pd.DataFrame, chain: pd.DataFrame) -> str:
    """One row per factor: its Shapley values (both games) and its chain credit, with intervals."""
    s = {g: shapley[shapley["game"] == g].set_index("factor") for g in _UNIT}
    c = {g: chain[chain["game"] == g].set_index("factor") for g in _UNIT}
    lines = ["| factor | the change | Shapley value, gap closed [95 % CI] | its step in the "
             "chain P0 → P5 | Shapley value, P(9b) [95 % CI] | its step in the chain, P(9b) |",
             "|---|---|---|---|---|---|"]
    for f in FACTORS:
        lines.append(f"| {f.name} | {f.what} | {_ci('gap', s['gap'].loc[f.name], 'shapley')} | "
                     f"{_ci('gap', c['gap'].loc[f.name], 'credit')} | "
                     f"{_ci('landing', s['landing'].loc[f.name], 'shapley')} | "
                     f"{_ci('landing', c['landing'].loc[f.name], 'credit')} |")
    return "\n".join(lines)


def _intro(shapley: pd.DataFrame, chain: pd.DataFrame, episodes: int) -> str:
    n = len(FACTORS)
    seeds = int(shapley["n_seeds"].max())
    g = chain[chain["game"] == "gap"]
    none, every = g["value_before"].iloc[0], g["value_after"].iloc[-1]
    total = shapley[shapley["game"] == "gap"]["shapley"].sum()
    return (f"**Credit for each change, over every order.** The {n} changes from the paper's "
            f"learner (P0) to SOLVER (P5) are factors; each of the 2^{n} = {1 << n} "
            f"combinations trains from {seeds} seeds × {episodes:,} episodes and its final "
            "greedy policy is scored exactly (`replication/experiments/attribution.py`, D32). A "
            "factor's Shapley value is its gain in the mean exact gap closed, averaged over "
            f"all {factorial(n)} orders of switching the factors on; the values sum to "
            f"{total:.1%}, the gap closed with all six ({every:.1%}) minus with none "
            f"({none:.1%}). The same for P(9b). Intervals: 95 % paired percentile bootstrap "
            f"over the {seeds} seeds, the {1 << n} combinations of a seed resampled together "
            f"(D33). A value *matters* when it exceeds {NEGLIGIBLE:g} in magnitude and its "
            "interval excludes 0.")


def _factor_sentences(shapley: pd.DataFrame, game: str) -> str:
    g = shapley[shapley["game"] == game].sort_values("shapley", ascending=False)
    name = _UNIT[game][0]
    mat = g[g["matters"]]
    out = (f"For the {name}, the factors that matter, highest first: "
           + ", ".join(f"{r.factor} ({_fmt(game, r.shapley)})" for r in mat.itertuples())
           + "." if len(mat) else f"For the {name}, no factor matters by this rule.")
    rest = [f.name for f in FACTORS if f.name in set(g[~g["matters"]]["factor"])]
    if rest and len(mat):
        out += " Not measurably different from 0: " + ", ".join(rest) + "."
    top, unresolved = largest(shapley, game)
    if not len(mat):
        pass
    elif not unresolved:
        out += (f" **{top}** is the largest: the paired interval of its Shapley value minus "
                "each other factor's lies above 0.")
    else:
        out += (f" The highest Shapley value is {top}'s, but its paired interval of the "
                "difference to " + ", ".join(unresolved) + " reaches 0, so no factor is called "
                "the largest.")
    return out


def _interaction_sentence(interactions: pd.DataFrame, game: str) -> str:
    g = interactions[(interactions["game"] == game) & interactions["matters"]]
    name = _UNIT[game][0]
    if not len(g):
        return f"No pairwise interaction matters for the {name}."
    g = g.reindex(g["interaction"].abs().sort_values(ascending=False).index)
    return (f"Pairwise interactions (Shapley interaction index; > 0: the two gain more together "
            f"than apart) that matter for the {name}: " + "; ".join(
                f"{r.factor_i} × {r.factor_j} {_fmt(game, r.interaction)} "
                f"[{_fmt(game, r.ci_low)}, {_fmt(game, r.ci_high)}]"
                for r in g.itertuples()) + ".")


def _chain_sentence(shapley: pd.DataFrame, chain: pd.DataFrame) -> str:
    s = shapley[shapley["game"] == "gap"].set_index("factor")
    c = chain[chain["game"] == "gap"].set_index("factor")
    steps = "; ".join(f"{f.name} {_fmt('gap', c.loc[f.name, 'credit'])}" for f in FACTORS)
    off = [f"{f.name} ({_fmt('gap', c.loc[f.name, 'minus_shapley'])} "
           f"[{_fmt('gap', c.loc[f.name, 'minus_shapley_ci_low'])}, "
           f"{_fmt('gap', c.loc[f.name, 'minus_shapley_ci_high'])}])"
           for f in FACTORS if c.loc[f.name, "order_matters"]]
    seeds = int(shapley["n_seeds"].max())
    out = (f"The ablation's chain P0 → P5 is one of the {factorial(len(FACTORS))} orders "
           f"({', '.join(f.name for f in FACTORS)}; P4 is its step size and q0 steps together). "
           f"Its steps credit, on the attribution's {seeds} seeds: {steps}.")
    if off:
        out += (" Its credit minus the Shapley value (paired interval) matters for "
                + ", ".join(off) + ": for these factors the chain's credit is the order's.")
    else:
        out += " No step's credit differs from its factor's Shapley value by the rule above."
    return out


def attribution_markdown(tables: dict, figure: str) -> str:
    """The attribution part (Markdown) from :func:`replication.analysis.runs.attribution_tables`;
    ``figure`` is the attribution figure's link."""
    shapley, chain, inter = tables["shapley"], tables["chain"], tables["interactions"]
    episodes = int(tables["per_seed"]["episodes"].max())
    out = [_intro(shapley, chain, episodes), ""]
    for game in _UNIT:
        out.append(f"- {_factor_sentences(shapley, game)} {_interaction_sentence(inter, game)}")
    out.append(f"- {_chain_sentence(shapley, chain)}")
    out += ["", attribution_table(shapley, chain), "", f"![attribution]({figure})", ""]
    return "\n".join(out)
