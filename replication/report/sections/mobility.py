"""The report section "Does being model-free pay?": every sentence is computed from the mobility
study's tables (``<data>/mobility/``, :mod:`replication.pipeline.mobility`).

The verdict rule is D38 (fixed before the study ran): a learner **beats** the mis-specified
planner when the 95 % bootstrap interval over seeds of its mean exact rate minus the planner's
lies above 0 and every seed lands with probability ≥ 0.999
(:func:`replication.analysis.mobility.verdicts` applies it; this module only words it).
"""

from __future__ import annotations

import json

import pandas as pd

from replication.analysis.runs import Context
from replication.errors import MissingDataError
from replication.report.markdown import rel

NAMES = {"online_optimum": "oracle", "planner_uniform": "planner_uniform",
         "straight_line": "straight line", "open_loop_optimum": "open-loop optimum",
         "q_learning": "paper's Q-learning", "q_solver": "SOLVER Q-learning",
         "q_no_shield": "shield-free Q-learning"}


def _name(p: str) -> str:
    return NAMES.get(p, p)


def _model(m: str) -> str:
    return m.replace("_", " ")


def read(ctx: Context) -> dict:
    """The study's tables; MissingDataError if the study has not run."""
    d = ctx.data / "mobility"
    if not (d / "table.csv").exists():
        raise MissingDataError(f"mobility table {d / 'table.csv'} is missing: run "
                               f"`{ctx.make_target}`")
    out = {n: pd.read_csv(d / f"{n}.csv") for n in ("table", "per_seed", "verdicts")}
    out["price"] = pd.read_csv(d / "price.csv") if (d / "price.csv").exists() else None
    out["baselines"] = json.loads((d / "baselines.json").read_text())
    return out


def _rate(r) -> str:
    if r["ci_over"] == "seeds":
        return f"{r['exact_avg_secrecy_rate']:.4f} [{r['ci_low']:.4f}, {r['ci_high']:.4f}]"
    return f"{r['exact_avg_secrecy_rate']:.4f}"


def results_table(table: pd.DataFrame) -> str:
    """Markdown: one row per policy, one column per model: exact rate and P(9b)."""
    models = list(dict.fromkeys(table["model"]))
    lines = ["| policy | " + " | ".join(_model(m) for m in models) + " |",
             "|---|" + "---|" * len(models)]
    for policy in dict.fromkeys(table["policy"]):
        cells = []
        for m in models:
            r = table[(table["model"] == m) & (table["policy"] == policy)]
            if r.empty:
                cells.append("")
                continue
            r = r.iloc[0]
            cells.append(f"{_rate(r)}, P(9b) {r['exact_landing_probability']:.3f}")
        lines.append(f"| {_name(policy)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def value_sentence(table: pd.DataFrame) -> str:
    """The value of knowing the model: oracle − planner_uniform per model."""
    t = table.set_index(["model", "policy"])["exact_avg_secrecy_rate"]
    models = list(dict.fromkeys(table["model"]))
    v = {m: t[(m, "online_optimum")] - t[(m, "planner_uniform")] for m in models}
    zero = [m for m in models if v[m] == 0]
    pos = sorted((m for m in models if v[m] != 0), key=lambda m: -v[m])
    parts = [f"{_model(m)} {v[m]:.4f} ({v[m] / t[(m, 'online_optimum')]:.1%} of the oracle)"
             for m in pos]
    text = ("The value of knowing the model (oracle − planner_uniform, exact): "
            + ("; ".join(parts) if parts else "nothing under any model") + ".")
    if zero:
        text += (" Under " + ", ".join(_model(m) for m in zero) + " the planner's model is the "
                 "true one and the two coincide exactly.")
    if "two_eaves" in pos:
        text += (f" Under {_model('two_eaves')} the planner also observes eave 1 only (D37), "
                 "while the learners observe both (D36): that value is the one of observing and "
                 "modelling the second eave, not of the walk model alone.")
    return text


def verdict_sentences(verdicts: pd.DataFrame) -> list[str]:
    """Per learner: where it beats the mis-specified planner (by how much), where not."""
    out = []
    for learner, g in verdicts.groupby("learner", sort=False):
        def listing(kind):
            rows = g[g["verdict"] == kind]
            return [f"{_model(r.model)} ({r.diff:+.4f} [{r.ci_low:+.4f}, {r.ci_high:+.4f}]"
                    + ("" if r.lands else ", violates (9b)") + ")" for r in rows.itertuples()]
        beats, short, same = listing("beats"), listing("falls short"), listing("no difference")
        text = f"{_name(learner)}: beats the mis-specified planner under "
        text += (", ".join(beats) if beats else f"none of the {len(g)} models")
        if short:
            text += "; falls short under " + ", ".join(short)
        if same:
            text += "; no difference under " + ", ".join(same)
        out.append(text + ".")
    return out


def premise_sentence(verdicts: pd.DataFrame) -> str:
    """What the study says about the paper's premise (model-free pays when the model is
    wrong)."""
    wrong = verdicts[verdicts["model"] != "uniform"]
    wins = wrong[wrong["verdict"] == "beats"]
    n = wrong["model"].nunique()
    if wins.empty:
        return (f"Under none of the {n} models whose eave does not walk as the planner assumes "
                "does a model-free learner, trained in the true environment, beat the planner "
                "whose model is wrong: at this training budget the premise that model-free "
                "learning pays when the movement pattern is unknown is not borne out.")
    where = ", ".join(f"{_name(r.learner)} under {_model(r.model)}" for r in wins.itertuples())
    return (f"A model-free learner beats the mis-specified planner in {len(wins)} of "
            f"{len(wrong)} (model, learner) cases with a wrong model ({where}): in these "
            "cases learning without the model did better than planning with the wrong one.")


def price_sentence(price: pd.DataFrame | None) -> str:
    if price is None or price.empty:
        return ""
    parts = []
    for r in price.itertuples():
        ci = "" if r.ci_low == r.ci_high else f" [{r.ci_low:.4f}, {r.ci_high:.4f}]"
        parts.append(f"{_name(r.policy)} {r.price:.4f}{ci}")
    return ("The price of a second eave (rate with one uniform eave − rate with two, exact; "
            "learners paired by seed, 95 % bootstrap interval over seeds): "
            + "; ".join(parts) + ".")


def mobility_markdown(tabs: dict, figure: str) -> str:
    table, verdicts = tabs["table"], tabs["verdicts"]
    n_seeds = int(table.loc[table["ci_over"] == "seeds", "n_seeds"].max()) if (
        table["ci_over"] == "seeds").any() else 0
    lines = ["## Does being model-free pay? Eaves that do not walk as assumed, and two",
             "",
             "Every policy is scored exactly under the true model (E[Eq. (8)] and P(9b), D37); "
             f"learners are trained in the true environment from {n_seeds} seeds (mean and 95 % "
             "bootstrap interval over seeds). planner_uniform is the online optimum of the "
             "paper's model (one eave on D8's walk) flown in the true one. Models and "
             "parameters: D34-D35; the verdict rule: D38."
             + (" Under pursuit the open-loop row is a lower bound on the open-loop optimum "
                "(the best of re-planned fixed trajectories, D37)."
                if "pursuit" in set(table["model"]) else ""),
             "", results_table(table), "", value_sentence(table), ""]
    lines += [f"- {s}" for s in verdict_sentences(verdicts)]
    lines += ["", premise_sentence(verdicts)]
    price = price_sentence(tabs["price"])
    if price:
        lines += ["", price]
    lines += ["", f"![policies x models]({figure})"]
    return "\n".join(lines)


def section(ctx: Context) -> str:
    return mobility_markdown(read(ctx), rel(ctx.figures / "mobility.png", ctx.out))
