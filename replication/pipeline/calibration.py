"""The calibration sweep of ``make figures`` (D3-D5): one task per (grid point, seed), then the
table ``<data>/calibration/sweep.csv`` (:mod:`replication.analysis.calibration`)."""

from __future__ import annotations

from pathlib import Path

from replication import experiments
from replication.analysis import calibration, columns
from replication.config import RunConfig
from replication.io.files import atomic_open
from replication.learning.train import train
from replication.pipeline.account import cpu_of_call, record_work
from replication.pipeline.tasks import Task, task
from replication.pipeline.training import cost, slot_transitions


@task("calibration.run", "2")
def calibration_run(spec: dict) -> dict:
    """Train one grid point/seed (``spec["config"]``) and score it: one row of the table."""
    cfg = RunConfig.from_dict(spec["config"])
    with cpu_of_call() as call:
        result = train(cfg, keep_summary=True)
    record_work(call.kernel_cpu(result.kernel_s), slot_transitions(cfg), result.compile_s)
    return calibration.score(cfg, result)


def write_table(out: Path, rows: list[dict]) -> None:
    with atomic_open(out, "w") as f:
        columns.to_stored(calibration.table(rows), "calibration").to_csv(f, index=False)


def tasks(data: Path, quick: bool) -> list[Task]:
    """The runs' tasks and, last, the driver step writing the table."""
    exp = experiments.load("calibration", quick=quick)
    runs = [Task(calibration_run, {"config": r.config.to_dict()}, group="calibration",
                 cost=cost(r.config), cache=Path(data) / "calibration" / "cache",
                 label=f"calibration/{r.name}") for r in exp.runs]
    out = Path(data) / "calibration" / "sweep.csv"
    write = Task(lambda spec, rows: write_table(out, rows), group="tables", after=tuple(runs),
                 on_driver=True, label="calibration table")
    return runs + [write]
