"""Numba kernels: Algorithm 1 training episodes and greedy evaluation rollouts.

Both are plain functions over the dense arrays of :class:`replication.mdp.Tables`; each jitted
function's ``.py_func`` is the same code run by CPython, used by the equivalence tests.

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
on arriving in slot t (0 in slot 1), ``secrecy[s]`` is R_sec[t] of Eq. (7).
"""

from __future__ import annotations

import numba
import numpy as np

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
def _arrival_reward(un, en, off, s, secrecy, r_d, d_l, n_slots, eta, r_pen):
    """Eqs. (16)-(17) for a non-landing arrival in array slot s+1 (paper slot t+1 = s+2).

    r = R_sec[t+1] + r_pen·off + ζ/d_u[t+1] - η d_l[t+1] / (N + 1 - (t+1)), D6.
    """
    r = secrecy[un, en] + r_d[un] - eta * d_l[un] / (n_slots - 1 - s)
    if off:
        r += r_pen
    return r


@numba.njit(**JIT)
def train_chunk(Q, uav_next, uav_off, eave_next, secrecy, r_d, d_l,
                start, landing, eave_start, n_slots,
                alpha, gamma, eta, r_pen, r_f, xi, xi_step, xi_f,
                rng, n_episodes,
                out_uav, out_eave, out_action, out_reward, out_secrecy,
                out_xi, out_return, out_avg_secrecy, out_landed, out_landing_slot, out_steps):
    """Run ``n_episodes`` of Algorithm 1, updating Q in place; returns ξ after the last decay.

    Q has shape (T_q, U, E, 5): T_q = 1 for the paper's time-free state, N - 1 when the slot
    index is part of the state (D10). Per-episode outputs are written at rows 0..n_episodes-1.
    """
    time_aware = Q.shape[0] > 1
    for ep in range(n_episodes):
        u = start
        e = eave_start
        ret = 0.0
        sr = secrecy[u, e]
        sec_sum = sr
        landed = False
        landing_slot = 0
        steps = 0
        out_uav[ep, 0] = u
        out_eave[ep, 0] = e
        out_reward[ep, 0] = 0.0
        out_secrecy[ep, 0] = sr
        out_action[ep, n_slots - 1] = -1
        digits = 0
        left = 0
        # Row statistics of the state just entered, computed for the bootstrap; the next greedy
        # decision reuses them unless the update changed that very row (a stay in place).
        cached = False
        c_best = 0.0
        c_arg = 0
        c_count = 0
        for s in range(n_slots - 1):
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
                out_uav[ep, s + 1] = u
                out_eave[ep, s + 1] = e
                out_action[ep, s] = -1
                out_reward[ep, s + 1] = 0.0
                out_secrecy[ep, s + 1] = sr
                continue
            tq = s if time_aware else 0
            # Eq. (18): ξ-greedy
            x = rng.random()
            if x < xi:
                a = min(int(x / xi * N_ACT), N_ACT - 1)
            else:
                if not cached:
                    c_best, c_arg, c_count = _row_stats(Q, tq, u, e)
                a = c_arg if c_count == 1 else _pick_tied(Q, tq, u, e, c_best, c_count, rng)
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
                r = _arrival_reward(un, en, off, s, secrecy, r_d, d_l, n_slots, eta, r_pen)
                if time_aware and s + 1 == n_slots - 1:
                    target = r  # finite horizon: slot N has no decision
                else:
                    tn = s + 1 if time_aware else 0
                    c_best, c_arg, c_count = _row_stats(Q, tn, un, en)
                    target = r + gamma * c_best  # D11: the time-free learner's time-out bootstraps
                    cached = tn != tq or un != u or en != e
            # Eq. (15)
            Q[tq, u, e, a] += alpha * (target - Q[tq, u, e, a])
            ret += r
            steps += 1
            u = un
            e = en
            sr = secrecy[u, e]
            sec_sum += sr
            out_uav[ep, s + 1] = u
            out_eave[ep, s + 1] = e
            out_action[ep, s] = a
            out_reward[ep, s + 1] = r
            out_secrecy[ep, s + 1] = sr
        out_xi[ep] = xi
        out_return[ep] = ret
        out_avg_secrecy[ep] = sec_sum / n_slots  # Eq. (8)
        out_landed[ep] = landed
        out_landing_slot[ep] = landing_slot
        out_steps[ep] = steps
        xi = max(xi_f, xi - xi_step)  # Eq. (19)
    return xi


@numba.njit(**JIT)
def greedy_rollouts(Q, uav_next, uav_off, eave_next, secrecy, r_d, d_l,
                    start, landing, n_slots, eta, r_pen, r_f, eave_paths,
                    out_uav, out_action, out_reward, out_secrecy,
                    out_return, out_avg_secrecy, out_landed, out_landing_slot):
    """Follow the greedy policy (14) of Q (ties to the lowest action, D12) along given eave paths.

    ``eave_paths`` is (P, N) of eave point indices; outputs are per path, laid out like
    :func:`train_chunk`'s. No randomness and no learning.
    """
    time_aware = Q.shape[0] > 1
    for p in range(eave_paths.shape[0]):
        u = start
        ret = 0.0
        landed = False
        landing_slot = 0
        sec_sum = secrecy[u, eave_paths[p, 0]]
        out_uav[p, 0] = u
        out_reward[p, 0] = 0.0
        out_secrecy[p, 0] = sec_sum
        out_action[p, n_slots - 1] = -1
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
                    r = r_f
                    landed = True
                    landing_slot = s + 2
                else:
                    r = _arrival_reward(un, en, uav_off[u, a], s, secrecy, r_d, d_l, n_slots,
                                        eta, r_pen)
                u = un
            ret += r
            sr = secrecy[u, en]
            sec_sum += sr
            out_uav[p, s + 1] = u
            out_action[p, s] = a
            out_reward[p, s + 1] = r
            out_secrecy[p, s + 1] = sr
        out_return[p] = ret
        out_avg_secrecy[p] = sec_sum / n_slots
        out_landed[p] = landed
        out_landing_slot[p] = landing_slot
