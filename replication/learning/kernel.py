"""The Q-learning kernel factory: Algorithm 1 in numba, with every design choice of the ablation
compiled in, and the greedy evaluation rollouts of its Q-tables.

:func:`compiled` builds, for one :class:`Structure` (the choices that change which code runs),
a training kernel and a rollout kernel in which those choices are constants (numba freezes the
variables of a closure), so a learner pays only for the branches and reward terms it uses; the
numbers (reward weights, γ, α, the ξ schedule) are arguments (:class:`Params`). The paper's
learner is one structure among them (:data:`replication.learning.variant.PAPER`), and so is the
learner that solves problem (9) (:data:`replication.learning.variant.SOLVER`). Every kernel
reads the model as :class:`replication.model.mdp.Tables`, computes the reward with
:func:`replication.model.mdp.reward` and the (9b) mask with
:func:`replication.model.feasibility.action_bits` (both inlined), and has a pure-Python twin
(:func:`replication.learning.twin.python_twin`) that the equivalence tests run against it.
``# Alg. 1, l. n`` marks line n of the paper's Algorithm 1.

Random numbers come only from the ``numpy.random.Generator`` passed in (PCG64), one uniform double
at a time, :func:`replication.learning.pcg.uniform`: the jitted kernels compute numpy's PCG64 step
and double inline on the generator's own state, the twin calls ``Generator.random()`` (the
same stream, which the twin tests check):

* exploration, Eq. (18): one uniform ``x``; if ``x < ξ`` the action is the ``floor(n x / ξ)``-th
  of the n allowed actions (n = 5 without the mask: the paper's ``floor(5 x / ξ)``), else the
  greedy action, Eq. (14);
* greedy ties: one more uniform picks among the tied actions (D12), only when there is a tie;
* the eavesdropper's walk: one uniform ``u`` yields ten moves, the base-5 digits of
  ``floor(u 5^10)`` (bias below 2e-9 per move; D13). The digit buffer restarts every episode, so
  results do not depend on how episodes are grouped into chunks. Two eaves on the paper's walk
  take two digits per slot (eave 1 first); any other model of
  :mod:`replication.model.mobility` draws one uniform per slot and takes the first joint move
  whose cumulative probability (``tables.eave_cum``, the row of the current UAV point for a
  pursuing eave) exceeds it (D36).

Slot convention (D6): array position ``s = t - 1`` for slot t = 1..N. ``action[s]`` is the action
taken in slot t (-1 where none: the last slot and after landing), ``reward[s]`` the reward received
on arriving in slot t (0 in slot 1), ``secrecy_rate[s]`` is R_sec[t] of Eq. (7).

Choices (:class:`replication.learning.variant.Variant` documents each): the (9b) feasibility mask
on the actions taken, and on the bootstrap max of Eq. (15) (``mask_boot``); the landing mode (0
terminal, the UAV then hovers, D9; 1 terminal with the observed discounted R_sec of the hover
slots as the landing step's target; 2 not terminal); the step size (0 constant α, 1
``max(α, n^-ω)`` over the visits n of the state-action pair, counted in ``NV`` and tabulated in
``alpha_tab``); the slot index in the state (Q of shape (N-1, U, E, 5) instead of (1, U, E, 5),
D10); the slack feature (``slack_levels`` = K > 0: Q of shape (K+2, U, E, 5), the row the slack
bucket of :func:`replication.model.feasibility.slack_bucket`, eave index 0 in the buckets
slack <= 0, D29); the deadline penalty (``deadline``: 1 subtracts ``Params.penalty`` and ends the
episode on the move after which the landing point is out of reach, the UAV then staying where
it is; 2 subtracts it on the move into slot N unless that move reaches the landing point, D30);
whether the move into slot N bootstraps (D11); the reward terms; and whether the per-slot
arrays are recorded (``record``; the per-episode summary is always written). The rollout kernel
follows the greedy row of the slack bucket too, and ignores the deadline (it scores, it does
not learn).

Point indices are unsigned inside the kernels (``np.uint32`` of the int32 tables): numba then
indexes without the negative-index correction, which sat on every step's critical path. The
eave's move digits are unsigned too (``np.uint64``): ``%`` and ``//`` then need no sign
correction. The training kernel reads and updates Q and the visit counts (uint16 where the
step-size table allows, :func:`replication.learning.qrow.visit_dtype`) through flat views, a row
by its unsigned offset (:func:`replication.learning.qrow.row_start`). With the visit-count step
size, the bootstrap of each step prefetches the visit counts of the state entered, which the
next step's update reads (:func:`replication.learning.qrow.prefetch_row`, a hint: no value
changes); with the slot index in the state and the paper's walk, also the Q rows of the five
states the next bootstrap may read (the eave's next move is the next digit:
:func:`replication.learning.qrow.prefetch_successors`). numba caches each kernel on disk and
checks only this file's timestamp; the kernels also inline helpers of :mod:`replication.model`
(the reward, the feasibility bits) and of :mod:`replication.learning.qrow` and
:mod:`replication.learning.pcg` (the row statistics, the k-th action, the update, the draw), so
the digest of those modules' source is part of every kernel's name (:func:`_tag`): editing them
compiles anew instead of running a stale cached kernel.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
from typing import Callable, NamedTuple

import numba
import numpy as np

from replication.learning.pcg import uniform
from replication.learning.qrow import (ALL_ACTIONS, JIT, nth_action, prefetch_row,
                                       prefetch_successors, q_update, row_start, row_stats,
                                       row_stats_at)
from replication.model.feasibility import action_bits, slack_bucket
from replication.model.mdp import N_ACTIONS, Reward, Terms, reward

EAVE_DIGITS = 10
EAVE_BASE_POW = 5 ** EAVE_DIGITS
_MOVES = np.uint64(N_ACTIONS)  # unsigned digits: no sign corrections of % and //


class Params(NamedTuple):
    """The numbers of one learner (:meth:`replication.learning.variant.Variant.params`)."""

    reward: Reward  #: weights of Eqs. (16)-(17)
    gamma: float  #: γ of Eq. (15)
    alpha: float  #: constant step size α of Eq. (15), or the floor of the visit-count schedule
    alpha_tab: np.ndarray  #: step size by visit count (step-size mode 1)
    xi_step: float  #: linear ξ decrement per episode, Eq. (19): 2 ξ0 / episodes
    xi_mult: float  #: multiplicative ξ decay per episode (1: none, the paper)
    xi_f: float  #: lower bound of ξ
    penalty: float = 0.0  #: subtracted when (9b) is missed (:attr:`Structure.deadline`)


class Structure(NamedTuple):
    """The choices that change the kernels' code; each combination is compiled once."""

    time_aware: bool  #: Q has a slot axis (T = N - 1, D10)
    mask: bool  #: (9b) as a feasibility mask on the actions taken
    mask_boot: bool  #: the bootstrap max of Eq. (15) over the allowed actions only (needs mask)
    landing_mode: int  #: 0 terminal, 1 terminal + observed hover tail, 2 not terminal
    alpha_mode: int  #: 0 constant α, 1 max(α, n^-ω)
    end_bootstrap: bool  #: the time-free learner's move into slot N bootstraps (D11)
    terms: Terms  #: the reward terms computed (:class:`replication.model.mdp.Terms`)
    record: bool  #: write the per-slot arrays of every episode
    eave_walk: int = 0
    """How the eave moves (:func:`eave_walk`): 0 the paper's walk (D13 digits), 1 two eaves on
    it (two digits per slot), 2 a model's table, 3 a table row per UAV point (pursuit, D34)."""
    slack_levels: int = 0  #: K > 0: the slack bucket is the leading Q axis (K + 2 rows)
    deadline: int = 0  #: 0 no deadline penalty, 1 penalty and episode end at slack < 0, 2 at N


def eave_walk(tables) -> int:
    """The :attr:`Structure.eave_walk` of a model's tables (set by the chunk driver)."""
    if tables.eave_uniform:
        return 0 if tables.eave_count == 1 else 1
    return 3 if tables.eave_follows_uav else 2


class Episodes(NamedTuple):
    """Outputs of the training kernel, rows 0..n-1 (the arrays of a
    :class:`replication.learning.train.EpisodeChunk`); per-slot arrays (n, N), only with
    ``record``."""

    uav: np.ndarray  #: UAV point index per slot
    eave: np.ndarray  #: eave point index per slot
    action: np.ndarray  #: action taken in each slot, -1 none
    reward: np.ndarray  #: reward on arriving in each slot, Eq. (17)
    secrecy_rate: np.ndarray  #: R_sec[t], Eq. (7)
    xi: np.ndarray  #: (n,) ξ of the episode, Eq. (18)
    episode_return: np.ndarray  #: (n,) undiscounted sum of rewards
    avg_secrecy_rate: np.ndarray  #: (n,) Eq. (8)
    landed: np.ndarray  #: (n,) bool: the flight ends at the landing point
    landing_slot: np.ndarray  #: (n,) 1-based slot of the landing, 0 if none (and landing mode 2)
    n_decisions: np.ndarray  #: (n,) decisions taken (Q updates)


class Rollouts(NamedTuple):
    """Greedy rollouts of one Q-table along P eave paths, arrays (P, N) / (P,) laid out like
    :class:`Episodes` (``eave`` holds the paths)."""

    uav: np.ndarray
    eave: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    secrecy_rate: np.ndarray
    episode_return: np.ndarray
    avg_secrecy_rate: np.ndarray
    landed: np.ndarray
    landing_slot: np.ndarray


class Kernels(NamedTuple):
    """The two kernels of one :class:`Structure`."""

    train: Callable  #: (Q, NV, tables, params, rng, ξ, n_episodes, out: Episodes) -> ξ
    rollouts: Callable  #: (Q, tables, params, eave_paths, out: Rollouts) -> None


def _inlined_source_digest() -> str:
    """Digest of the source files of the helpers the kernels inline from other modules."""
    h = hashlib.sha256()
    for path in dict.fromkeys(inspect.getsourcefile(getattr(fn, "py_func", fn))
                              for fn in (reward, action_bits, slack_bucket, row_stats, uniform)):
        with open(path, "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:10]


_INLINED = _inlined_source_digest()


def _tag(st: Structure) -> str:
    """A name for the kernels of ``st``: numba names its cache files after the qualified name,
    and specialisations sharing one index can, when two processes compile different ones at
    once, leave an index entry pointing at another's code. The digest of the inlined helpers'
    source (:data:`_INLINED`) keeps a cached kernel from outliving an edit of them."""
    flat = list(st[:6]) + list(st.terms) + [st.record, st.eave_walk]
    extra = f"s{st.slack_levels}d{st.deadline}" if st.slack_levels or st.deadline else ""
    return "".join(str(int(v)) for v in flat) + extra + "_" + _INLINED


# The kernels unpack the tables once and hand the helpers single arrays (never a named tuple of
# arrays, nor the generator: reference counting on every step) and draw every random number
# themselves.

def _make_train(st: Structure):
    time_aware, use_mask, landing_mode, alpha_mode = st.time_aware, st.mask, st.landing_mode, \
        st.alpha_mode
    mask_boot, terms, record = st.mask and st.mask_boot, st.terms, st.record
    walk = st.eave_walk
    end_boot = st.end_bootstrap and not time_aware and not mask_boot
    levels, deadline = st.slack_levels, st.deadline
    # a Q plane per slot waits on main memory: prefetch the rows the next bootstrap may read
    ahead = walk == 0 and time_aware and not levels

    def train(Q, NV, tables, par, rng, xi, n_episodes, out):
        """Alg. 1: ``n_episodes`` episodes for the choices ``st``; returns ξ after the last
        decay. Q (T, U, E, 5) and NV (visit counts of Q's shape, used by step-size mode 1; C
        order, as the flat views need) change in place;
        outputs go to rows 0..n_episodes-1 of the :class:`Episodes` ``out``."""
        uav_next, uav_off, eave_next = tables.uav_next, tables.uav_off, tables.eave_next
        secrecy, r_d, d_l, cum = tables.secrecy, tables.r_d, tables.d_l, tables.eave_cum
        steps, bits, landing, n_slots = (tables.steps_to_landing, tables.allowed_bits,
                                         tables.landing, tables.n_slots)
        w, gamma, alpha, alpha_tab = par.reward, par.gamma, par.alpha, par.alpha_tab
        Qf, NVf = Q.reshape(Q.size), NV.reshape(NV.size)  # flat views (C order): rows by offset
        line, plane = np.uint64(Q.shape[2] * N_ACTIONS), np.uint64(Q.size // Q.shape[0])  # u, t
        for ep in range(n_episodes):  # Alg. 1, l. 2
            u, e = np.uint32(tables.start), np.uint32(tables.eave_start)  # Alg. 1, l. 3
            sr = secrecy[u, e]
            # the Q row of the first decision; every later decision's row is the one the
            # previous step bootstrapped from (r_n)
            t0 = slack_bucket(steps, u, n_slots - 1, levels) if levels else 0
            r_q = r_n = row_start(t0, u, e if t0 >= 2 or not levels else np.uint32(0), plane,
                                  line)
            sec_sum, ret, landed, landing_slot, n_dec, left_d = sr, 0.0, False, 0, 0, 0
            digits, move = np.uint64(0), np.uint64(0)
            failed = False  # deadline 1: the landing point went out of reach, the episode ended
            # row statistics of the state just entered, computed for the bootstrap; the next
            # greedy decision reuses them unless the update changed that very row
            cached, c_best, c_arg, c_count, c_ties = False, 0.0, 0, 0, 0
            tail, tail_target, disc = np.uint64(0), 0.0, 1.0  # mode 1: offset, target
            if record:
                out.uav[ep, 0], out.eave[ep, 0], out.reward[ep, 0] = u, e, 0.0
                out.secrecy_rate[ep, 0], out.action[ep, n_slots - 1] = sr, -1
            for s in range(n_slots - 1):  # Alg. 1, l. 4 (N - 1 decisions, D6)
                if walk <= 1:
                    if left_d == 0:  # D13: ten eave moves per uniform draw
                        digits = np.uint64(min(int(uniform(rng) * EAVE_BASE_POW),
                                               EAVE_BASE_POW - 1))
                        left_d = EAVE_DIGITS
                    move = digits % _MOVES
                    digits //= _MOVES
                    left_d -= 1
                    if walk == 1:  # the second eave's move (D36)
                        if left_d == 0:
                            digits = np.uint64(min(int(uniform(rng) * EAVE_BASE_POW),
                                                   EAVE_BASE_POW - 1))
                            left_d = EAVE_DIGITS
                        move = move * _MOVES + digits % _MOVES
                        digits //= _MOVES
                        left_d -= 1
                else:  # D36: invert the model's cumulative move probabilities
                    xe = uniform(rng)
                    row = u if walk == 3 else 0
                    move = np.uint64(0)
                    while xe >= cum[row, e, move]:
                        move += np.uint64(1)
                a, r = -1, 0.0
                if landed or failed:  # D9: hover at the landing point, the eave keeps walking
                    e = np.uint32(eave_next[e, move])
                    if landing_mode == 1 and landed:
                        disc *= gamma
                        tail_target += disc * w.w_sec * secrecy[u, e]
                else:
                    left = n_slots - 2 - s
                    b = action_bits(steps, bits, u, left) if use_mask else ALL_ACTIONS
                    x = uniform(rng)  # Alg. 1, l. 5: the ξ-greedy action, Eq. (18)
                    if x < xi:
                        a = (nth_action(b, x / xi) if use_mask
                             else min(int(x / xi * N_ACTIONS), N_ACTIONS - 1))
                    else:
                        if not cached:
                            c_best, c_arg, c_count, c_ties = row_stats_at(Qf, r_q, b)
                        # D12: one more uniform picks among tied greedy actions
                        a = c_arg if c_count == 1 else nth_action(c_ties, uniform(rng))
                    ia = np.uint64(a)  # unsigned: no negative-index correction
                    un = np.uint32(uav_next[u, ia])  # Alg. 1, l. 6: next state, reward (17)
                    en = np.uint32(eave_next[e, move])
                    r, landed = reward(secrecy, r_d, d_l, landing, n_slots, w, terms, gamma, u,
                                       un, en, uav_off[u, ia], s)
                    cached = False
                    if deadline == 1 and not landed and steps[un] > left:
                        r -= par.penalty  # slack < 0: (9b) is lost, the episode ends
                        failed = True
                    elif deadline == 2 and s == n_slots - 2 and un != landing:
                        r -= par.penalty  # (9b) missed at slot N
                    landing_slot = s + 2 if landed else 0  # D7: then s_L, no bootstrap
                    if landed and landing_mode == 1:
                        tail, tail_target, disc = r_q + ia, r, 1.0
                    else:
                        target = r
                        if not (landed or failed) and (s < n_slots - 2 or end_boot):  # D11
                            # without mask_boot the bootstrap still skips off-plane moves: the
                            # deadline part of the mask is dropped (column 0 of the bits)
                            tn, enq = (s + 1 if time_aware else 0), en
                            if levels:  # the slack bucket is the row; slack <= 0: one eave
                                tn = slack_bucket(steps, un, left, levels)
                                enq = en if tn >= 2 else np.uint32(0)
                            bn = ALL_ACTIONS
                            if use_mask:
                                bn = (action_bits(steps, bits, un, left - 1) if mask_boot
                                      else bits[un, 0])
                            r_n = row_start(tn, un, enq, plane, line)
                            if alpha_mode == 1:  # the next update's visit count
                                prefetch_row(NVf, r_n)
                            if ahead and left_d > 0 and left > 1:  # the next bootstrap's row
                                prefetch_successors(Qf, uav_next, un,
                                                    np.uint32(eave_next[en, digits % _MOVES]),
                                                    tn + 1, plane, line)
                            c_best, c_arg, c_count, c_ties = row_stats_at(Qf, r_n, bn)
                            target = r + gamma * c_best
                            # with the deadline-free bootstrap the row is also the masked
                            # decision row whenever the deadline does not bind next slot
                            cached = r_n != r_q and (
                                mask_boot == use_mask or steps[un] + 2 - left <= 0)
                        q_update(Qf, NVf, r_q + ia, target, alpha, alpha_tab,
                                 alpha_mode)  # Alg. 1, l. 7: Eq. (15)
                    ret += r
                    n_dec += 1
                    u, e, r_q = un, en, r_n  # Alg. 1, l. 8
                sr = secrecy[u, e]
                sec_sum += sr
                if record:
                    out.uav[ep, s + 1], out.eave[ep, s + 1], out.action[ep, s] = u, e, a
                    out.reward[ep, s + 1], out.secrecy_rate[ep, s + 1] = r, sr
            if landed and landing_mode == 1:
                q_update(Qf, NVf, tail, tail_target, alpha, alpha_tab, alpha_mode)
            out.xi[ep], out.episode_return[ep], out.avg_secrecy_rate[ep] = (
                xi, ret, sec_sum / n_slots)  # Eq. (8)
            out.landed[ep] = landed if terms.terminal else u == landing
            out.landing_slot[ep], out.n_decisions[ep] = landing_slot, n_dec
            xi = max(par.xi_f, xi * par.xi_mult - par.xi_step)  # Alg. 1, l. 10: Eq. (19)
        return xi

    train.__qualname__ = "train_" + _tag(st)
    return numba.njit(**JIT)(train)


def _make_rollouts(st: Structure):
    time_aware, use_mask, terms, levels = st.time_aware, st.mask, st.terms, st.slack_levels

    def rollouts(Q, tables, par, eave_paths, out):
        """Follow the greedy policy (14) of Q (ties to the lowest action, D12; the masked argmax
        under the mask) along the eave paths (P, N); outputs into the :class:`Rollouts` out.
        No randomness and no learning."""
        uav_next, uav_off, secrecy, r_d, d_l = (tables.uav_next, tables.uav_off,
                                                tables.secrecy, tables.r_d, tables.d_l)
        steps, bits, landing, n_slots = (tables.steps_to_landing, tables.allowed_bits,
                                         tables.landing, tables.n_slots)
        w, gamma = par.reward, par.gamma
        for p in range(eave_paths.shape[0]):
            u = np.uint32(tables.start)
            ret, landed, landing_slot = 0.0, False, 0
            sec_sum = secrecy[u, eave_paths[p, 0]]
            out.uav[p, 0], out.reward[p, 0], out.secrecy_rate[p, 0] = u, 0.0, sec_sum
            out.action[p, n_slots - 1] = -1
            for s in range(n_slots - 1):
                e, en = eave_paths[p, s], eave_paths[p, s + 1]
                a, r = -1, 0.0
                if not landed:
                    tq, eq = (s if time_aware else 0), e
                    if levels:
                        tq = slack_bucket(steps, u, n_slots - 1 - s, levels)
                        eq = e if tq >= 2 else np.uint32(0)
                    b = (action_bits(steps, bits, u, n_slots - 2 - s) if use_mask
                         else ALL_ACTIONS)
                    a = row_stats(Q, tq, u, eq, b)[1]
                    un = np.uint32(uav_next[u, a])
                    r, landed = reward(secrecy, r_d, d_l, landing, n_slots, w, terms, gamma, u,
                                       un, en, uav_off[u, a], s)
                    landing_slot = s + 2 if landed else 0
                    u = un
                ret += r
                sr = secrecy[u, en]
                sec_sum += sr
                out.uav[p, s + 1], out.action[p, s] = u, a
                out.reward[p, s + 1], out.secrecy_rate[p, s + 1] = r, sr
            out.episode_return[p], out.avg_secrecy_rate[p] = ret, sec_sum / n_slots
            out.landed[p] = landed if terms.terminal else u == landing
            out.landing_slot[p] = landing_slot

    rollouts.__qualname__ = "rollouts_" + _tag(st)
    return numba.njit(**JIT)(rollouts)


@functools.lru_cache(maxsize=None)
def _rollout_kernel(st: Structure):
    return _make_rollouts(st)


@functools.lru_cache(maxsize=None)
def compiled(st: Structure) -> Kernels:
    """The training and rollout kernels of ``st`` (the rollout kernel is shared by every
    structure with the same slot axis, mask and reward terms)."""
    plain = Structure(st.time_aware, st.mask, False, 0, 0, True, st.terms, True, eave_walk=0,
                      slack_levels=st.slack_levels)
    return Kernels(_make_train(st), _rollout_kernel(plain))
