"""A claim under every declared reading (D39): counting the verdicts, robustness, which choice
flips the primary one.

A claim's readings are a table, one row per reading: a column per reading dimension (its value
in that reading), ``statistic`` (the number the specification-curve figure plots), ``verdict``
and ``primary`` (True on exactly one row, the D21/D22 rule). The functions here only count;
the verdict of each reading is decided by the claim's rule (:mod:`replication.report.claims`).
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

ROBUST_SHARE = 0.9  #: D39: robust when at least this share of the readings agrees with the primary
REPRODUCED, PARTLY, NOT = "reproduced", "partly", "not reproduced"
UNRESOLVED = "unresolved"  #: prefix of "unresolved at n seeds" (D42)


@dataclass(frozen=True)
class Spread:
    """The verdicts of one claim over its readings."""

    primary: str
    n: int
    reproduced: int
    partly: int
    not_reproduced: int
    unresolved: int
    agree: int  #: readings whose verdict equals the primary one
    robust: bool
    flip: str  #: the dimension that flips the primary verdict most ('' when robust)

    def line(self) -> str:
        """The summary line, in the words of D39 (read by scripts)."""
        out = (f"reproduced in {self.reproduced} of {self.n} readings, partly in {self.partly}, "
               f"not reproduced in {self.not_reproduced}")
        if self.unresolved:
            out += f", unresolved in {self.unresolved}"
        return out

    @property
    def share(self) -> float:
        """The share of the readings that agree with the primary verdict."""
        return self.agree / self.n if self.n else 0.0

    def robustness(self) -> str:
        share = self.share
        if self.robust:
            return (f"robust over its declared readings: {self.agree} of {self.n} readings ({share:.0%}) agree with the "
                    f"primary verdict (≥ {ROBUST_SHARE:.0%} required)")
        return (f"not robust over its declared readings: only {self.agree} of {self.n} readings ({share:.0%}) agree with "
                f"the primary verdict (≥ {ROBUST_SHARE:.0%} required); {self.flip}")


def _kind(verdict: str) -> str:
    return UNRESOLVED if verdict.startswith(UNRESOLVED) else verdict


def spread(rows: pd.DataFrame, dims: list[str]) -> Spread:
    """Count ``rows``' verdicts; robust and flip per D39."""
    if int(rows["primary"].sum()) != 1:
        raise ValueError(f"readings need exactly one primary row, got {int(rows['primary'].sum())}")
    kinds = rows["verdict"].map(_kind)
    primary = rows.loc[rows["primary"], "verdict"].iloc[0]
    agree = int((rows["verdict"] == primary).sum())
    n = len(rows)
    robust = agree >= ROBUST_SHARE * n
    return Spread(primary=primary, n=n, reproduced=int((kinds == REPRODUCED).sum()),
                  partly=int((kinds == PARTLY).sum()), not_reproduced=int((kinds == NOT).sum()),
                  unresolved=int((kinds == UNRESOLVED).sum()), agree=agree, robust=robust,
                  flip="" if robust else flip_sentence(rows, dims))


#: values of the flipping dimension named in the sentence; the rest are counted
FLIP_VALUES_SHOWN = 5


def flip_scores(rows: pd.DataFrame, dims: list[str]) -> pd.DataFrame:
    """Per dimension: among readings where it takes a non-primary value, the share whose
    verdict differs from the primary one, and those values (with the verdicts they give)."""
    prim = rows.loc[rows["primary"]].iloc[0]
    out = []
    for d in dims:
        other = rows[rows[d].astype(str) != str(prim[d])]
        if not len(other):
            continue
        diff = other[other["verdict"] != prim["verdict"]]
        values = sorted({str(v) for v in diff[d]}, key=lambda v: list(map(str, rows[d])).index(v))
        out.append({"dimension": d, "share": len(diff) / len(other), "n": len(other),
                    "values": values})
    return pd.DataFrame(out, columns=["dimension", "share", "n", "values"])


def flip_sentence(rows: pd.DataFrame, dims: list[str]) -> str:
    """Which choice flips the primary verdict most (computed by :func:`flip_scores`)."""
    s = flip_scores(rows, dims)
    if not len(s) or s["share"].max() == 0:
        return "no single dimension flips it"
    top = s.sort_values("share", ascending=False, kind="stable").iloc[0]
    prim = rows.loc[rows["primary"]].iloc[0]
    shares = ", ".join(f"{r.dimension} {r.share:.0%} of {r.n}" for r in s.itertuples())
    values = list(top["values"])
    sep = "; " if any("," in v for v in values) else ", "
    shown = sep.join(values[:FLIP_VALUES_SHOWN]) + (
        f"{sep}and {len(values) - FLIP_VALUES_SHOWN} more"
        if len(values) > FLIP_VALUES_SHOWN else "")
    return (f"the choice that flips it most is {top.dimension} (primary {prim[top.dimension]}): "
            f"{top.share:.0%} of the {top.n} readings with another value disagree "
            f"(values that flip it: {shown}; disagreeing share per dimension: {shares})")
