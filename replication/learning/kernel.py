"""Numba kernels: Algorithm 1 training episodes and greedy evaluation rollouts.

Both are plain functions over the dense arrays of :class:`replication.model.mdp.Tables`, passed
in as the named tuples below (so that an argument in the wrong place fails to compile instead
of running); :func:`replication.learning.twin.python_twin` gives the same code run by CPython,
used by the equivalence tests and the speed baseline. ``# Alg. 1, l. n`` marks line n of the
paper's Algorithm 1.

Random numbers come only from the ``numpy.random.Generator`` passed in, one uniform double at a
time (numba and CPython share its bit generator, so both twins draw the same stream):

* exploration, Eq. (18): one uniform ``x``; if ``x < ξ`` the action is ``floor(5 x / ξ)``
  (conditionally uniform), else the greedy action, Eq. (14);
* greedy ties: one more uniform picks among the tied actions (D12), only when there is a tie;
* the eavesdropper's walk: one uniform ``u`` yields ten moves, the base-5 digits of
  ``floor(u 5^10)`` (bias below 2e-9 per move; D13). The digit buffer restarts every episode, so
  results do not depend on how episodes are grouped into chunks.

Slot convention (D6): array position ``s = t - 1`` for slot t = 1..N. ``action[s]`` is the action
taken in slot t (-1 where none: the last slot and after landing), ``reward[s]`` the reward received
on arriving in slot t (0 in slot 1), ``secrecy_rate[s]`` is R_sec[t] of Eq. (7).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np


class Model(NamedTuple):
    """The MDP tables the kernels read (:class:`replication.model.mdp.Tables` as plain arrays)."""

    uav_next: np.ndarray  #: (U, 5) int32 UAV point after each action
    uav_off: np.ndarray  #: (U, 5) bool, the move would leave the plane
    eave_next: np.ndarray  #: (E, 5) int32 eave point after each move (D8)
    secrecy: np.ndarray  #: (U, E) float64 R_sec, Eq. (7)
    r_d: np.ndarray  #: (U,) float64 ζ / d_u, Eq. (16)
    d_l: np.ndarray  #: (U,) float64 distance to the landing point [m], Eq. (16)
    start: int  #: UAV start point, (9a)
    landing: int  #: landing point, (9b)
    eave_start: int  #: eave start point
    n_slots: int  #: N


class Reward(NamedTuple):
    """Weights of Eqs. (16)-(17) not already folded into :class:`Model` (r_d holds ζ)."""

    eta: float  #: η of the landing-distance penalty r_l
    r_pen: float  #: boundary penalty
    r_f: float  #: one-time landing reward (D7)


class Schedule(NamedTuple):
    """Step size, discount and exploration decay of Eqs. (15) and (19)."""

    alpha: float  #: α
    gamma: float  #: γ
    xi_step: float  #: 2 ξ0 / episodes, Eq. (19)
    xi_f: float  #: lower bound of ξ


class Episodes(NamedTuple):
    """Per-episode outputs of :func:`train_chunk`, rows 0..n-1; step arrays (n, N)."""

    uav: np.ndarray  #: UAV point index per slot
    eave: np.ndarray  #: eave point index per slot
    action: np.ndarray  #: action taken in each slot, -1 none
    reward: np.ndarray  #: reward on arriving in each slot, Eq. (17)
    secrecy_rate: np.ndarray  #: R_sec[t], Eq. (7)
    xi: np.ndarray  #: (n,) ξ of the episode, Eq. (18)
    episode_return: np.ndarray  #: (n,) undiscounted sum of rewards
    avg_secrecy_rate: np.ndarray  #: (n,) Eq. (8)
    landed: np.ndarray  #: (n,) bool
    landing_slot: np.ndarray  #: (n,) 1-based slot of arrival, 0 if none
    steps: np.ndarray  #: (n,) decisions taken (Q updates)


class Flights(NamedTuple):
    """Per-path outputs of :func:`greedy_rollouts`, layout as :class:`Episodes`."""

    uav: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    secrecy_rate: np.ndarray
    episode_return: np.ndarray
    avg_secrecy_rate: np.ndarray
    landed: np.ndarray
    landing_slot: np.ndarray


N_ACT = 5
# error_model="numpy": no zero-division checks in the hot loop (no divisor here can be zero:
# x / ξ only runs when x < ξ, and N - 1 - s >= 1); the arithmetic itself is unchanged.
JIT = dict(cache=True, error_model="numpy")
EAVE_DIGITS = 10
EAVE_BASE_POW = 5 ** EAVE_DIGITS


# The helpers take (Q, t, u, e) and index scalars: slicing Q[t, u, e] would create an array view,
# whose reference counting costs more than the rest of a step.

@numba.njit(**JIT)
def _row_stats(Q, t, u, e):
    """(max_a Q(s, a), first argmax, number of maximal actions) of one row: the bootstrap term
    of Eq. (15) and the greedy choice of Eq. (14). Written without data-dependent branches
    (max and selects), which mispredict on learned Q values; N_ACT = 5 is unrolled."""
    q0 = Q[t, u, e, 0]
    q1 = Q[t, u, e, 1]
    q2 = Q[t, u, e, 2]
    q3 = Q[t, u, e, 3]
    q4 = Q[t, u, e, 4]
    best = max(max(max(q0, q1), max(q2, q3)), q4)
    arg = 4
    arg = 3 if q3 == best else arg
    arg = 2 if q2 == best else arg
    arg = 1 if q1 == best else arg
    arg = 0 if q0 == best else arg
    count = (int(q0 == best) + int(q1 == best) + int(q2 == best) + int(q3 == best)
             + int(q4 == best))
    return best, arg, count


@numba.njit(**JIT)
def _pick_tied(Q, t, u, e, best, count, rng):
    """Eq. (14) ties: one of the ``count`` actions whose Q equals ``best``, uniformly (D12)."""
    k = min(int(rng.random() * count), count - 1)
    for a in range(N_ACT):
        if Q[t, u, e, a] == best:
            if k == 0:
                return a
            k -= 1
    return 0  # unreachable


@numba.njit(**JIT)
def _argmax_first(Q, t, u, e):
    """Eq. (14) with ties to the lowest action index (evaluation, D12)."""
    return _row_stats(Q, t, u, e)[1]


@numba.njit(**JIT)
def arrival_reward(model, reward, un, en, off, s):
    """Eqs. (16)-(17) for a non-landing arrival in array slot s+1 (paper slot t+1 = s+2).

    r = R_sec[t+1] + r_pen·off + ζ/d_u[t+1] - η d_l[t+1] / (N + 1 - (t+1)), D6.
    """
    r = model.secrecy[un, en] + model.r_d[un] - reward.eta * model.d_l[un] / (
        model.n_slots - 1 - s)
    if off:
        r += reward.r_pen
    return r


@numba.njit(**JIT)
def train_chunk(Q, model, reward, schedule, xi, rng, n_episodes, out):
    """Run ``n_episodes`` of Algorithm 1, updating Q in place; returns ξ after the last decay.

    Q has shape (T_q, U, E, 5): T_q = 1 for the paper's time-free state, N - 1 when the slot
    index is part of the state (D10). ``model`` is a :class:`Model`, ``reward`` a
    :class:`Reward`, ``schedule`` a :class:`Schedule`; per-episode outputs are written into the
    :class:`Episodes` ``out`` at rows 0..n_episodes-1.
    """
    uav_next, uav_off, eave_next, secrecy = (model.uav_next, model.uav_off, model.eave_next,
                                             model.secrecy)
    start, landing, eave_start, n_slots = (model.start, model.landing, model.eave_start,
                                           model.n_slots)
    alpha, gamma, xi_step, xi_f = schedule.alpha, schedule.gamma, schedule.xi_step, schedule.xi_f
    r_f = reward.r_f
    time_aware = Q.shape[0] > 1
    for ep in range(n_episodes):  # Alg. 1, l. 2
        u = start  # Alg. 1, l. 3: UAV and eave back to their starts
        e = eave_start
        ret = 0.0
        sr = secrecy[u, e]
        sec_sum = sr
        landed = False
        landing_slot = 0
        steps = 0
        out.uav[ep, 0] = u
        out.eave[ep, 0] = e
        out.reward[ep, 0] = 0.0
        out.secrecy_rate[ep, 0] = sr
        out.action[ep, n_slots - 1] = -1
        digits = 0
        left = 0
        # Row statistics of the state just entered, computed for the bootstrap; the next greedy
        # decision reuses them unless the update changed that very row (a stay in place).
        cached = False
        c_best = 0.0
        c_arg = 0
        c_count = 0
        for s in range(n_slots - 1):  # Alg. 1, l. 4 (N - 1 decisions, D6)
            if left == 0:  # D13: ten eave moves per uniform draw
                digits = min(int(rng.random() * EAVE_BASE_POW), EAVE_BASE_POW - 1)
                left = EAVE_DIGITS
            move = digits % N_ACT
            digits //= N_ACT
            left -= 1
            if landed:  # D9: hover at the landing point, the eave keeps walking
                e = eave_next[e, move]
                sr = secrecy[u, e]
                sec_sum += sr
                out.uav[ep, s + 1] = u
                out.eave[ep, s + 1] = e
                out.action[ep, s] = -1
                out.reward[ep, s + 1] = 0.0
                out.secrecy_rate[ep, s + 1] = sr
                continue
            tq = s if time_aware else 0
            # Alg. 1, l. 5: ξ-greedy action, Eq. (18)
            x = rng.random()
            if x < xi:
                a = min(int(x / xi * N_ACT), N_ACT - 1)
            else:
                if not cached:
                    c_best, c_arg, c_count = _row_stats(Q, tq, u, e)
                a = c_arg if c_count == 1 else _pick_tied(Q, tq, u, e, c_best, c_count, rng)
            # Alg. 1, l. 6: reward (17) and next state
            un = uav_next[u, a]
            off = uav_off[u, a]
            en = eave_next[e, move]
            cached = False
            if un == landing:  # D7: one-time r_f, I = 1, then s_L
                r = r_f
                target = r
                landed = True
                landing_slot = s + 2
            else:
                r = arrival_reward(model, reward, un, en, off, s)
                if time_aware and s + 1 == n_slots - 1:
                    target = r  # finite horizon: slot N has no decision
                else:
                    tn = s + 1 if time_aware else 0
                    c_best, c_arg, c_count = _row_stats(Q, tn, un, en)
                    target = r + gamma * c_best  # D11: the time-free learner's time-out bootstraps
                    cached = tn != tq or un != u or en != e
            # Alg. 1, l. 7: Eq. (15)
            Q[tq, u, e, a] += alpha * (target - Q[tq, u, e, a])
            ret += r
            steps += 1
            u = un  # Alg. 1, l. 8
            e = en
            sr = secrecy[u, e]
            sec_sum += sr
            out.uav[ep, s + 1] = u
            out.eave[ep, s + 1] = e
            out.action[ep, s] = a
            out.reward[ep, s + 1] = r
            out.secrecy_rate[ep, s + 1] = sr
        out.xi[ep] = xi
        out.episode_return[ep] = ret
        out.avg_secrecy_rate[ep] = sec_sum / n_slots  # Eq. (8)
        out.landed[ep] = landed
        out.landing_slot[ep] = landing_slot
        out.steps[ep] = steps
        xi = max(xi_f, xi - xi_step)  # Alg. 1, l. 10: Eq. (19)
    return xi


@numba.njit(**JIT)
def greedy_rollouts(Q, model, reward, eave_paths, out):
    """Follow the greedy policy (14) of Q (ties to the lowest action, D12) along given eave paths.

    ``eave_paths`` is (P, N) of eave point indices; outputs go into the :class:`Flights` ``out``,
    laid out like :func:`train_chunk`'s. No randomness and no learning.
    """
    uav_next, uav_off, secrecy = model.uav_next, model.uav_off, model.secrecy
    start, landing, n_slots = model.start, model.landing, model.n_slots
    time_aware = Q.shape[0] > 1
    for p in range(eave_paths.shape[0]):
        u = start
        ret = 0.0
        landed = False
        landing_slot = 0
        sec_sum = secrecy[u, eave_paths[p, 0]]
        out.uav[p, 0] = u
        out.reward[p, 0] = 0.0
        out.secrecy_rate[p, 0] = sec_sum
        out.action[p, n_slots - 1] = -1
        for s in range(n_slots - 1):
            e = eave_paths[p, s]
            en = eave_paths[p, s + 1]
            if landed:
                a = -1
                r = 0.0
            else:
                a = _argmax_first(Q, s if time_aware else 0, u, e)
                un = uav_next[u, a]
                if un == landing:
                    r = reward.r_f
                    landed = True
                    landing_slot = s + 2
                else:
                    r = arrival_reward(model, reward, un, en, uav_off[u, a], s)
                u = un
            ret += r
            sr = secrecy[u, en]
            sec_sum += sr
            out.uav[p, s + 1] = u
            out.action[p, s] = a
            out.reward[p, s + 1] = r
            out.secrecy_rate[p, s + 1] = sr
        out.episode_return[p] = ret
        out.avg_secrecy_rate[p] = sec_sum / n_slots
        out.landed[p] = landed
        out.landing_slot[p] = landing_slot
