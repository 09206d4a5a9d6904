"""Training speed of Algorithm 1: the numba kernel against its pure-Python twin.

Setting: the paper's Fig. 2 run (Sec. IV scenario, α = 0.3, γ = 0.99, 180,000 episodes), trained
as :func:`replication.learning.train.train` trains it (the paper's kernel of
:func:`replication.learning.kernel.compiled`, recording every slot, driven by
:func:`replication.learning.train.drive`) in chunks of 1000 episodes, without greedy
evaluations. The twin (:func:`replication.learning.twin.python_twin`, the same code run by
CPython) trains the first ``--twin-episodes`` episodes of the same run.

Two step counts:

* decision steps: Q-updates of Eq. (15), ``EpisodeChunk.n_decisions`` (stop at landing);
* simulated slots: slot transitions, N - 1 = 199 per episode whatever happens, including the
  hover slots after landing (D9).

Early episodes explore (ξ near 1) and rarely land, so nearly every slot is a decision; late ones
land early. The ratio is therefore taken on simulated slots per second for both, and the
kernel's speed on exactly the twin's episodes is printed too. The last line is machine-readable:
``kernel_steps_per_s=<float> python_steps_per_s=<float> ratio=<float> solver_steps_per_s=<float>
solver_vs_kernel=<float> no_shield_steps_per_s=<float> no_shield_vs_solver=<float>``
(simulated slots/s). The learner that solves problem (9)
(:data:`replication.learning.variant.SOLVER`, its kernel from the same factory, no per-slot
recording, as :func:`replication.learning.train.train_variant` runs it) is timed on the same
episodes, in the same run, next to the paper's kernel: the two are timed in turns,
``--repeat`` times each, and the fastest of each counts; so is the learner that learns (9b)
itself (:data:`replication.learning.variant.NO_SHIELD`: no mask, the slack bucket as the leading
Q axis, the deadline penalty), whose episodes end early while it still misses (9b) (its slots
count N - 1 per episode all the same). Last, SOLVER with the slot index in the
state (ablation row S10) against the paper's time-aware kernel, on ``--episodes / 9`` episodes.

Usage: ``python benchmarks/bench_training.py [--episodes N] [--twin-episodes N] [--repeat R]``
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from replication.config import RunConfig
from replication.learning.kernel import Kernels, compiled
from replication.learning.qrow import visit_dtype
from replication.learning.train import TrainState, drive, initial_state, paper_learner
from replication.learning.twin import python_twin
from replication.learning.variant import NO_SHIELD, SOLVER, Variant
from replication.model.mdp import build_tables

KERNEL_TARGET = 30e6  # simulated slots / s
RATIO_TARGET = 100.0
CHUNK = 1000


def fig2_config(episodes: int) -> RunConfig:
    return RunConfig().replace(learning={"alpha": 0.3, "episodes": episodes},
                               experiment={"eval_every": 0})


def time_training(cfg, tables, n_episodes, kernels=None, chunk=CHUNK):
    """Train n_episodes of cfg's run from a fresh state (``kernels``: the twin instead).

    Returns (wall seconds in the kernel calls, decision steps, final state, CPU seconds of this
    process in the same calls); the CPU time excludes time the scheduler gave to other processes.
    """
    state = initial_state(cfg, tables)
    structure, params = paper_learner(cfg)
    effort = drive(tables, structure, params, state, n_episodes, chunk_episodes=chunk,
                   kernels=kernels)
    return effort.kernel_s, effort.n_decisions, state, effort.kernel_cpu_s


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=180_000, help="kernel episodes (Fig. 2)")
    ap.add_argument("--twin-episodes", type=int, default=300, help="pure-Python twin episodes")
    ap.add_argument("--repeat", type=int, default=5,
                    help="timings of each kernel, taken in turns; the fastest counts")
    args = ap.parse_args(argv)

    cfg = fig2_config(args.episodes)
    tables = build_tables(cfg)
    slots_per_ep = tables.n_slots - 1
    print(f"Fig. 2 setting: {tables.uav.n}x{tables.uav.n} UAV grid, {tables.eave.n}x"
          f"{tables.eave.n} eave area, N = {tables.n_slots} slots, alpha = "
          f"{cfg.learning.alpha}, gamma = {cfg.learning.gamma}, {args.episodes} episodes, "
          f"chunks of {CHUNK}")
    print("steps: 'decision' = one Q-update of Eq. (15) (chunk.n_decisions); 'slot' = one "
          "simulated "
          f"slot transition, N - 1 = {slots_per_ep} per episode incl. post-landing hover (D9)")
    print("the summary line and the ratio use simulated slots/s for both implementations")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {os.cpu_count()} CPUs, 1-min load average {load:.2f} (timings are "
          "single-threaded; a loaded machine slows them)")

    # warm-up: compile (or load numba's cache) before any timing
    time_training(cfg, tables, 10)

    # the paper's kernel and SOLVER's are timed in turns (kernel, solver, kernel, ...), so that a
    # slow spell of the machine falls on both; the fastest of each counts
    runs, solver_runs, no_shield_runs = [], [], []
    for _ in range(args.repeat):
        runs.append(time_training(cfg, tables, args.episodes))
        solver_runs.append(time_variant(cfg, tables, SOLVER, args.episodes, 1))
        no_shield_runs.append(time_variant(cfg, tables, NO_SHIELD, args.episodes, 1))
    k_s, k_dec, k_state, k_cpu = min(runs, key=lambda r: r[0])
    k_slots = args.episodes * slots_per_ep
    print(f"kernel : {args.episodes} episodes in {k_s:.3f} s (best of "
          f"{args.repeat}: {', '.join(f'{r[0]:.3f}' for r in runs)} s); "
          f"{k_dec / args.episodes:.1f} decisions/episode")
    print(f"kernel : {k_dec / k_s / 1e6:.2f} M decision steps/s, "
          f"{k_slots / k_s / 1e6:.2f} M simulated slots/s (wall clock; per CPU second of this "
          f"process: {k_dec / k_cpu / 1e6:.2f} M and {k_slots / k_cpu / 1e6:.2f} M)")

    n_tw = args.twin_episodes
    same = [time_training(cfg, tables, n_tw) for _ in range(max(args.repeat, 5))]
    s_s, s_dec, s_state, _ = min(same, key=lambda r: r[0])
    print(f"kernel : first {n_tw} episodes (the twin's work): {s_dec / s_s / 1e6:.2f} M decision "
          f"steps/s, {n_tw * slots_per_ep / s_s / 1e6:.2f} M simulated slots/s")

    paper = compiled(paper_learner(cfg)[0])
    twin = Kernels(python_twin(paper.train), python_twin(paper.rollouts))
    p_s, p_dec, p_state, p_cpu = time_training(cfg, tables, n_tw, kernels=twin)
    p_slots = n_tw * slots_per_ep
    print(f"python : {n_tw} episodes in {p_s:.3f} s; {p_dec / n_tw:.1f} decisions/episode")
    print(f"python : {p_dec / p_s / 1e3:.1f} k decision steps/s, "
          f"{p_slots / p_s / 1e3:.1f} k simulated slots/s (wall clock; per CPU second: "
          f"{p_dec / p_cpu / 1e3:.1f} k and {p_slots / p_cpu / 1e3:.1f} k)")
    identical = (p_state.q.tobytes() == s_state.q.tobytes()
                 and p_state.rng.bit_generator.state == s_state.rng.bit_generator.state)
    print(f"python twin's Q-table after {n_tw} episodes identical to the kernel's: {identical}")

    kernel_sps = k_slots / k_s
    python_sps = p_slots / p_s
    ratio = kernel_sps / python_sps
    dec_ratio = (k_dec / k_s) / (p_dec / p_s)
    print(f"ratio (decision steps/s, full kernel run vs twin): {dec_ratio:.0f}x; "
          f"same episodes: {(s_dec / s_s) / (p_dec / p_s):.0f}x")
    print(f"ratio (simulated slots/s, full kernel run vs twin): {ratio:.0f}x; same episodes: "
          f"{(n_tw * slots_per_ep / s_s) / python_sps:.0f}x; per CPU second: "
          f"{(k_slots / k_cpu) / (p_slots / p_cpu):.0f}x")
    print(f"targets: kernel >= {KERNEL_TARGET / 1e6:.0f} M slots/s: "
          f"{'met' if kernel_sps >= KERNEL_TARGET else 'MISSED'}; ratio >= {RATIO_TARGET:.0f}x: "
          f"{'met' if ratio >= RATIO_TARGET else 'MISSED'}")
    v_s, v_cpu, v_dec = min(solver_runs)
    solver_sps = k_slots / v_s
    print(f"solver : {args.episodes} episodes of SOLVER (objective reward, mask, visit-count "
          f"step) in {v_s:.3f} s (best of {args.repeat}: "
          f"{', '.join(f'{r[0]:.3f}' for r in solver_runs)} s): "
          f"{solver_sps / 1e6:.2f} M slots/s wall ({v_dec / args.episodes:.1f} decisions/episode, "
          f"{v_dec / v_s / 1e6:.2f} M decision steps/s), "
          f"{k_slots / v_cpu / 1e6:.2f} M per CPU second; {solver_sps / kernel_sps:.2f}x the "
          f"paper's kernel; target >= {KERNEL_TARGET / 1e6:.0f} M slots/s: "
          f"{'met' if solver_sps >= KERNEL_TARGET else 'MISSED'}")
    n_s, n_cpu, n_dec = min(no_shield_runs)
    no_shield_sps = k_slots / n_s
    print(f"no_shield: {args.episodes} episodes of NO_SHIELD (no mask, slack bucket in the "
          f"state, deadline penalty) in {n_s:.3f} s (best of {args.repeat}: "
          f"{', '.join(f'{r[0]:.3f}' for r in no_shield_runs)} s): "
          f"{no_shield_sps / 1e6:.2f} M slots/s wall ({n_dec / args.episodes:.1f} "
          f"decisions/episode, {n_dec / n_s / 1e6:.2f} M decision steps/s), "
          f"{k_slots / n_cpu / 1e6:.2f} M per CPU second; "
          f"{no_shield_sps / solver_sps:.2f}x SOLVER, {no_shield_sps / kernel_sps:.2f}x the "
          f"paper's kernel (same run); target >= {KERNEL_TARGET / 1e6:.0f} M slots/s: "
          f"{'met' if no_shield_sps >= KERNEL_TARGET else 'MISSED'}")
    # the slot index in the state (ablation S10; the paper's time-aware extension for the
    # paper's kernel): a Q-table N - 1 times larger, timed the same way, in turns
    n_ta = max(1, args.episodes // 9)
    cfg_ta = cfg.replace(learning={"time_aware": True, "episodes": n_ta})
    ta_runs, ta_ref = [], []
    for _ in range(2):
        ta_runs.append(time_variant(cfg_ta, tables, SOLVER.replace(time_aware=True), n_ta, 1)[0])
        ta_ref.append(time_training(cfg_ta, tables, n_ta)[0])
    ta_sps, ta_ref_sps = n_ta * slots_per_ep / min(ta_runs), n_ta * slots_per_ep / min(ta_ref)
    q_mb = (tables.n_slots - 1) * tables.n_uav * tables.n_eave * 5 * 8 / 1e6
    print(f"time-aware ({n_ta} episodes, Q-table {q_mb:.0f} MB instead of "
          f"{q_mb / (tables.n_slots - 1):.2f} MB): SOLVER with the slot index (ablation S10) "
          f"{ta_sps / 1e6:.2f} M slots/s, the paper's time-aware kernel {ta_ref_sps / 1e6:.2f} M "
          f"slots/s ({ta_sps / ta_ref_sps:.2f}x); target >= {KERNEL_TARGET / 1e6:.0f} M slots/s: "
          f"{'met' if ta_sps >= KERNEL_TARGET else 'MISSED'}")
    print("summary (simulated slots per wall-clock second):")
    print(f"kernel_steps_per_s={kernel_sps:.1f} python_steps_per_s={python_sps:.1f} "
          f"ratio={ratio:.2f} solver_steps_per_s={solver_sps:.1f} "
          f"solver_vs_kernel={solver_sps / kernel_sps:.3f} "
          f"no_shield_steps_per_s={no_shield_sps:.1f} "
          f"no_shield_vs_solver={no_shield_sps / solver_sps:.3f}")


def time_variant(cfg, tables, variant: Variant, n_episodes: int, repeat: int):
    """Best-of-``repeat`` (wall seconds, CPU seconds, decision steps) of ``variant``'s kernel
    (no per-slot recording) on ``n_episodes`` from Q = 0."""
    params = variant.params(cfg, n_episodes)
    structure = variant.structure(params)
    q = np.zeros(variant.initial_q(cfg, tables).shape)
    nv = np.zeros(q.shape, visit_dtype(params.alpha_tab))  # as variant_run allocates them
    warm = TrainState(q=q.copy(), rng=np.random.default_rng(0), episode=0, xi=1.0,
                      visits=nv.copy())
    drive(tables, structure, params, warm, 2, chunk_episodes=2)  # compile or load the cache
    best = (float("inf"), float("inf"), 0)
    for _ in range(repeat):
        q[:] = 0.0
        nv[:] = 0
        state = TrainState(q=q, rng=np.random.default_rng(0), episode=0, xi=cfg.learning.xi0,
                           visits=nv)
        effort = drive(tables, structure, params, state, n_episodes, chunk_episodes=CHUNK)
        best = min(best, (effort.kernel_s, effort.kernel_cpu_s, effort.n_decisions))
    return best


if __name__ == "__main__":
    main()
