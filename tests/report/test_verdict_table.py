"""The summary's verdict table: one row per claim, its counts taken from the claim's readings."""

from __future__ import annotations

from types import SimpleNamespace

from replication.analysis.multiverse import Spread
from replication.report.sections.summary import verdict_table


def test_one_row_per_claim_with_its_counts():
    robust = Spread(primary="reproduced", n=12, reproduced=12, partly=0, not_reproduced=0,
                    unresolved=0, agree=12, robust=True, flip="")
    shaky = Spread(primary="not reproduced", n=65, reproduced=44, partly=6, not_reproduced=15,
                   unresolved=0, agree=15, robust=False, flip="calibration flips it")
    decided = [SimpleNamespace(id="C4", figure="Fig. 4", verdict="reproduced", spread=robust),
               SimpleNamespace(id="C7", figure="Sec. V", verdict="not reproduced", spread=shaky)]
    lines = verdict_table(decided)
    assert lines[0].startswith("| claim | where | primary verdict |") and "≥ 90%" in lines[0]
    assert lines[2] == "| C4 | Fig. 4 | **reproduced** | 12 / 0 / 0 / 0 of 12 | 12 of 12 (100%): robust |"
    assert lines[3] == ("| C7 | Sec. V | **not reproduced** | 44 / 6 / 15 / 0 of 65 | 15 of 65 "
                        "(23%): not robust |")
    assert len(lines) == 4
