"""The training experiments of ``make figures`` (``fig2``, ``fig3_fig4``, ``extensions``): one
task per run, writing its MCAP dataset (and, for the canonical run, its ``.rrd``).

Each run of :mod:`replication.experiments` is a ``training.record`` task that writes
``<data>/runs/<experiment>/<run>.mcap`` with :func:`~replication.io.dataset.write.record_run`,
without checkpoints: a task that did not finish starts over (``force``), so none would be read.
Footprint: only the canonical run of an experiment stores per-slot arrays (of the episodes its
experiment's ``canonical_log_steps`` names, and of every evaluation) and a ``.rrd``; the other
runs store summaries and evaluation scalars. Any episode or evaluation a dataset does not store
is replayed exactly when read (:mod:`replication.io.dataset.replay`).

The task's cache entry (``<data>/runs/cache/``) is bound to the files it wrote (their SHA-256):
a dataset that was replaced or changed is recomputed. A dataset that is already there without an
entry (written by an earlier version of the pipeline) is adopted when its stored config and
storage layout (log_steps, eval_steps) are the experiment's; otherwise it is recomputed.
"""

from __future__ import annotations

import sys
from pathlib import Path

from replication import experiments
from replication.analysis.runs import run_path
from replication.config import RunConfig
from replication.data import load_config, run_info
from replication.errors import DatasetError
from replication.io.dataset.write import record_run
from replication.learning.train import variant_run_measured
from replication.learning.variant import Variant
from replication.model.mdp import Tables
from replication.pipeline.account import cpu_of_call, record_work
from replication.pipeline.tasks import Task, task

EXPERIMENTS = ("fig2", "fig3_fig4", "extensions")
#: result fields of record_run kept in the task's result (paths and timings are not)
RESULT_FIELDS = ("episodes", "final_window", "mean_return", "landing_rate", "avg_secrecy_rate",
                 "mean_landing_slot", "steps")
#: CPU-seconds of one core per 10^6 slots of a time-free learner, by what the task does beyond
#: training (``record``: write a dataset; ``every``/``all``: with the per-slot arrays of some or
#: all episodes), and the slowdown of a time-aware learner (its Q-table is N-1 times larger).
#: Measured roughly at the paper's scale; they only order the tasks, nothing depends on them.
S_PER_MSLOT = {"train": 0.033, "record": 0.063, "every": 0.18, "all": 0.45}
TIME_AWARE_SLOWDOWN = 5.0


def _paths(spec: dict, data: str) -> tuple[RunConfig, Path, Path | None]:
    cfg = RunConfig.from_dict(spec["config"])
    mcap = run_path(Path(data), cfg)
    return cfg, mcap, mcap.with_suffix(".rrd") if spec["rrd"] else None


def adopt(spec: dict, data: str) -> dict | None:
    """A dataset already at the run's path counts as this task's result when its stored config
    and layout are the experiment's (see the module docstring)."""
    cfg, mcap, _ = _paths(spec, data)
    try:
        info = run_info(mcap)
        layout = (info.get("log_steps"), info.get("eval_steps"))
        if load_config(mcap) == cfg and layout == (spec["log_steps"], spec["eval_steps"]):
            result = info.get("result") or {}
            return {k: result[k] for k in RESULT_FIELDS if k in result}
        print(f"[figures] {mcap}: stored config or layout {layout} differs from the experiment "
              f"definition; recomputing", file=sys.stderr)
    except DatasetError as exc:
        print(f"[figures] {mcap}: unreadable ({exc}); recomputing", file=sys.stderr)
    return None


@task("training.record", "1", adopt=adopt)
def record(spec: dict, data: str) -> dict:
    """Train one run and write its dataset (``spec``: config, log_steps, eval_steps, rrd)."""
    cfg, mcap, _ = _paths(spec, data)
    with cpu_of_call() as call:
        out = record_run(cfg, mcap.parent, log_steps=spec["log_steps"],
                         eval_steps=spec["eval_steps"], force=True, rrd=spec["rrd"],
                         checkpoints=False)
    record_work(call.kernel_cpu(out["kernel_s"]), slot_transitions(cfg), out["compile_s"])
    return {k: out[k] for k in RESULT_FIELDS if k in out}


def train_variant_recorded(cfg: RunConfig, variant: Variant, episodes: int, seed: int,
                           tables: Tables | None = None):
    """:func:`~replication.learning.train.train_variant`, its kernels' CPU-seconds, the slot
    transitions it simulated and the seconds compiling its kernel recorded for the compute
    account."""
    state, effort = variant_run_measured(cfg, variant, episodes, seed, tables)
    record_work(effort.kernel_cpu_s, effort.slots, effort.compile_s)
    return state.q


def slot_transitions(cfg: RunConfig) -> int:
    """Slot transitions a training run of ``cfg`` simulates: N - 1 per episode, hover slots
    included (D9), as :func:`~replication.learning.train.drive` counts them."""
    return int(cfg.learning.episodes) * (cfg.scenario.n_slots - 1)


def run_spec(run: experiments.RunSpec) -> dict:
    return {"config": run.config.to_dict(), "log_steps": run.log_steps,
            "eval_steps": "all" if run.canonical else "none", "rrd": run.canonical}


def cost(cfg: RunConfig, episodes: int | None = None, time_aware: bool | None = None,
         kind: str = "train") -> float:
    """A training task's estimated CPU-seconds (see :data:`S_PER_MSLOT`)."""
    episodes = cfg.learning.episodes if episodes is None else episodes
    time_aware = cfg.learning.time_aware if time_aware is None else time_aware
    mslots = episodes * (cfg.scenario.n_slots - 1) / 1e6
    return mslots * S_PER_MSLOT[kind] * (TIME_AWARE_SLOWDOWN if time_aware else 1.0)


def record_kind(run: experiments.RunSpec) -> str:
    """What a record task writes, for :func:`cost`."""
    if not run.canonical or run.log_steps == "none":
        return "record"
    return "all" if run.log_steps == "all" else "every"


def tasks(data: Path, quick: bool) -> dict[str, list[Task]]:
    """experiment name -> one ``training.record`` task per run, in the experiment's order."""
    out = {}
    for name in EXPERIMENTS:
        exp = experiments.load(name, quick=quick)
        out[name] = []
        for run in exp.runs:
            spec = run_spec(run)
            _, mcap, rrd = _paths(spec, str(data))
            out[name].append(Task(record, spec, group=name, cache=Path(data) / "runs" / "cache",
                                  cost=cost(run.config, kind=record_kind(run)),
                                  slot_steps=run.config.learning.episodes
                                  * (run.config.scenario.n_slots - 1),
                                  outputs=(mcap,) + ((rrd,) if rrd else ()),
                                  args={"data": str(data)}, label=f"{name}/{run.name}"))
    return out
