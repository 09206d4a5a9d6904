"""The compute account: what a run of tasks simulated and where its time went.

Inside a task, :func:`record_work` adds what the task measured of its own training kernels:
``kernel_s`` (CPU-seconds inside the kernels), ``slot_steps`` (slot transitions simulated,
i.e. decisions) and ``compile_s`` (CPU-seconds compiling the kernels or loading them from
numba's cache, which the kernel seconds leave out: on a fresh clone every kernel is compiled
once). Where the learner reports its kernels' wall time (``train``, ``record_run``: their
``kernel_s``) it is turned into CPU-seconds with the call's CPU/wall ratio
(:class:`cpu_of_call`); the chunk driver of ``train_variant`` reports its kernels' CPU-seconds
(:func:`replication.learning.train.variant_run_measured`). The runner adds each task's CPU-seconds and wall-seconds (measured around the
task in the process that ran it) and whether it was computed or taken from the cache, and
:class:`Account` sums them per group (one group per experiment) for the closing lines of
``make figures``:

* **efficiency** = kernel CPU-seconds / (cores x wall-seconds of the whole run): the share of
  the machine that went into the training kernels;
* per group: computed and cached tasks, task CPU-seconds, kernel CPU-seconds, slot-steps, and
  the wall-clock span from its first task's start to its last task's end.
"""

from __future__ import annotations

import os
import resource
import threading
import time
from dataclasses import dataclass, field

_LOCAL = threading.local()


def record_work(kernel_s: float = 0.0, slot_steps: int | None = None,
                compile_s: float = 0.0) -> None:
    """Add ``kernel_s`` CPU-seconds inside training kernels, ``slot_steps`` simulated slot
    transitions and ``compile_s`` CPU-seconds compiling (or loading) kernels to the task running
    in this thread (a no-op outside a task)."""
    work = getattr(_LOCAL, "work", None)
    if work is None:
        return
    work["kernel_s"] += float(kernel_s)
    work["compile_s"] += float(compile_s)
    if slot_steps is None:
        work["unreported"] += 1
    else:
        work["slot_steps"] += int(slot_steps)


def kernel_clock() -> float:
    """The clock :func:`record_work`'s ``kernel_s`` is measured with (this thread's CPU time)."""
    return time.thread_time()


class cpu_of_call:
    """Around a call whose learner reports its kernels' *wall* time (``train``,
    ``record_run``): :meth:`kernel_cpu` turns that into CPU-seconds with the call's own CPU/wall
    ratio (on a machine shared with other work a wall second is less than a CPU second)."""

    def __enter__(self):
        self.cpu0, self.wall0 = kernel_clock(), time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.cpu, self.wall = kernel_clock() - self.cpu0, time.perf_counter() - self.wall0
        return False

    def kernel_cpu(self, kernel_wall: float) -> float:
        return kernel_wall * min(1.0, self.cpu / self.wall) if self.wall > 0 else 0.0


class measured:
    """Context manager around one task's call: CPU and wall seconds, and its recorded work.

    CPU is the process's (a worker process runs one task at a time), or with ``thread`` only
    this thread's (a task run in a thread of the driver)."""

    def __init__(self, thread: bool = False):
        self.clock = time.thread_time if thread else time.process_time

    def __enter__(self):
        _LOCAL.work = {"kernel_s": 0.0, "compile_s": 0.0, "slot_steps": 0, "unreported": 0}
        self.cpu0, self.wall0 = self.clock(), time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.work = {**_LOCAL.work, "cpu_s": self.clock() - self.cpu0,
                     "wall_s": time.perf_counter() - self.wall0}
        _LOCAL.work = None
        return False


def machine_busy_s() -> float | None:
    """CPU-seconds every process of this machine has used since it booted (Linux), or None."""
    try:
        with open("/proc/stat") as f:
            user, nice, system, _idle, _iowait, irq, softirq, steal = (
                int(x) for x in f.readline().split()[1:9])
        return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError):
        return None


def own_cpu_s() -> float:
    """CPU-seconds of this process and of its children that have ended (pool workers,
    notebook kernels)."""
    me, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


class MachineShare:
    """How much of the machine a run had: the CPU-seconds of every process on it during the
    run, and of the run's own processes (with a local pool they are children of this one; the
    workers of a Dask cluster are not, so then this is not measured)."""

    def __init__(self):
        self.busy0, self.own0 = machine_busy_s(), own_cpu_s()
        self.busy = self.own = None

    def close(self) -> None:
        if self.busy0 is not None:
            self.busy, self.own = machine_busy_s() - self.busy0, own_cpu_s() - self.own0

    @property
    def others_s(self) -> float | None:
        """CPU-seconds other processes used during the run."""
        return None if self.busy is None else max(0.0, self.busy - self.own)


#: the fields of :class:`Group` that add up over tasks and groups
_SUMMED = ("computed", "cached", "failed", "cpu_s", "kernel_s", "compile_s", "slot_steps",
           "unreported")


@dataclass
class Group:
    """The account of one group of tasks (an experiment, or a driver step)."""

    computed: int = 0
    cached: int = 0
    failed: int = 0
    cpu_s: float = 0.0
    kernel_s: float = 0.0
    compile_s: float = 0.0  #: CPU-seconds compiling or loading kernels (not in kernel_s)
    slot_steps: int = 0
    unreported: int = 0  #: training calls whose slot-steps the learner does not report
    start: float | None = None
    end: float | None = None

    def absorb(self, other: "Group") -> None:
        """Add ``other``'s counts and seconds to this group's (the span is left alone)."""
        for f in _SUMMED:
            setattr(self, f, getattr(self, f) + getattr(other, f))

    @property
    def span_s(self) -> float:
        return 0.0 if self.start is None else self.end - self.start


@dataclass
class Account:
    """Per-group sums over a run of tasks, and the run's wall time and cores; ``timeline``
    holds one record per task run (label, group, start and end in seconds since the start,
    CPU-seconds, kernel CPU-seconds)."""

    groups: dict[str, Group] = field(default_factory=dict)
    cores: int = 1
    started: float = field(default_factory=time.perf_counter)
    wall_s: float | None = None
    timeline: list[dict] = field(default_factory=list)
    machine: MachineShare | None = None  #: set by the caller (a local run), closed by close()

    def group(self, name: str) -> Group:
        return self.groups.setdefault(name, Group())

    def cached(self, name: str) -> None:
        self.group(name).cached += 1

    def add(self, name: str, work: dict | None, start: float, end: float,
            failed: bool = False, label: str = "") -> None:
        """A task of group ``name`` ran from ``start`` to ``end`` (perf_counter, this process)."""
        self.timeline.append({"label": label, "group": name, "start": start, "end": end,
                              "cpu_s": (work or {}).get("cpu_s", 0.0),
                              "kernel_s": (work or {}).get("kernel_s", 0.0),
                              "compile_s": (work or {}).get("compile_s", 0.0),
                              "failed": failed})
        g = self.group(name)
        if failed:
            g.failed += 1
        else:
            g.computed += 1
        g.start = start if g.start is None else min(g.start, start)
        g.end = end if g.end is None else max(g.end, end)
        if work:
            g.cpu_s += work.get("cpu_s", 0.0)
            g.kernel_s += work.get("kernel_s", 0.0)
            g.compile_s += work.get("compile_s", 0.0)
            g.slot_steps += work.get("slot_steps", 0)
            g.unreported += work.get("unreported", 0)

    def merge(self, other: "Account") -> None:
        for name, o in other.groups.items():
            g = self.group(name)
            g.absorb(o)
            if o.start is not None:
                g.start = o.start if g.start is None else min(g.start, o.start)
                g.end = o.end if g.end is None else max(g.end, o.end)

    def close(self) -> None:
        self.wall_s = time.perf_counter() - self.started
        if self.machine is not None:
            self.machine.close()

    def timeline_records(self) -> list[dict]:
        """:attr:`timeline` with times in seconds since the run started, in start order."""
        return sorted(({**r, "start": round(r["start"] - self.started, 3),
                        "end": round(r["end"] - self.started, 3)} for r in self.timeline),
                      key=lambda r: r["start"])

    @property
    def totals(self) -> Group:
        t = Group()
        for g in self.groups.values():
            t.absorb(g)
        return t

    @property
    def efficiency(self) -> float:
        wall = self.wall_s if self.wall_s is not None else time.perf_counter() - self.started
        return self.totals.kernel_s / (self.cores * wall) if wall > 0 else 0.0

    def lines(self) -> list[str]:
        """The account as text lines: one per group, then the totals."""
        out = []
        for name, g in self.groups.items():
            part = f"{name}: {g.computed} computed, {g.cached} cached"
            if g.failed:
                part += f", {g.failed} failed"
            if g.computed or g.failed:
                part += f"; {g.span_s:.1f} s wall, {g.cpu_s:.1f} CPU-s"
                if g.kernel_s:
                    part += f", kernels {g.kernel_s:.1f} CPU-s, {_steps(g)} slot-steps"
                if g.compile_s >= 0.05:
                    part += f", compiling kernels {g.compile_s:.1f} CPU-s"
            out.append(part)
        t = self.totals
        wall = self.wall_s if self.wall_s is not None else time.perf_counter() - self.started
        out.append(f"compute account: {_steps(t)} slot-steps simulated, kernels {t.kernel_s:.1f} "
                   f"CPU-s (compiling them {t.compile_s:.1f} CPU-s more), tasks {t.cpu_s:.1f} "
                   f"CPU-s, wall {wall:.1f} s on {self.cores} "
                   f"cores, efficiency {self.efficiency:.2f} (kernel CPU-s / (cores x wall))")
        m = self.machine
        if m is not None and m.others_s is not None:
            free = self.cores * wall - m.others_s
            out.append(f"machine: this run's processes used {m.own:.1f} CPU-s, other processes "
                       f"{m.others_s:.1f} CPU-s of the {self.cores * wall:.1f} core-s; "
                       f"efficiency on the share left to this run "
                       f"{t.kernel_s / free if free > 0 else 0.0:.2f} "
                       "(kernel CPU-s / (cores x wall - others' CPU-s))")
        return out


def _steps(g: Group) -> str:
    text = f"{g.slot_steps:,}"
    if g.unreported:
        text += f" (+ {g.unreported} training calls that do not report theirs)"
    return text
