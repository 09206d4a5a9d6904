"""Numba kernel of the generalised tabular Q-learner: Algorithm 1 with every design choice of
the ablation (reward terms, the landing constraint (9b) as a feasibility mask, landing terminal
or not, slot index in the state, γ, step size, exploration schedule) as a parameter.

Model-free: the learner sees the reward and whether its own moves are feasible (the grid, the
landing point and the slots left), never the eavesdropper's law or the optimum's tables. The
choices are documented on :class:`replication.learning.variant.Variant`; with the paper's
choices the kernel reproduces :func:`replication.learning.kernel.train_chunk`'s Q-table bit for
bit (a test checks it).

Random numbers follow the paper kernel's conventions (D12, D13): one uniform ``x`` per decision
(explore if ``x < ξ``, then the ``floor(n x / ξ)``-th of the n allowed actions — n = 5 without the
mask, the paper's ``floor(5 x / ξ)``); one more uniform among tied greedy actions; ten eave
moves from the base-5 digits of one uniform, the buffer restarted each episode.

**Mask** (9b as feasibility): in array slot s (the decision of slot t = s + 1) action a is
allowed iff the move stays on the plane and the landing point stays reachable,
``steps[next(u, a)] <= N - 2 - s`` (grid steps to the landing point vs the slots left after the
move). ``mbits[u, k]`` precomputes the allowed actions as bits for slack ``1 - k``.

**Landing modes** (``landing_mode``): 0 terminal (the landing step's target is its reward, no
bootstrap; the UAV then hovers, D9); 1 terminal, target = landing reward plus the observed
discounted R_sec of the hover slots until N (a Monte-Carlo tail); 2 not terminal (the landing
point is an ordinary point).

**Step size** (``alpha_mode``): 0 constant α; 1 ``max(α, n^-ω)`` with n the visits of the
state-action pair (counts in ``NV``), tabulated in ``alpha_tab``.

**Specialisation**: the choices that change which code runs (the mask, the landing mode, the
step-size mode, the slot axis, which reward terms have a non-zero weight; :class:`Structure`)
are compile-time constants of one kernel per combination (:func:`compiled`), so a learner does not
pay for branches and terms it does not use; the numbers (weights, γ, α, the ξ schedule) stay
arguments. Every specialisation computes the same values as the kernel with every term present
(a test checks it). ``benchmarks/bench_training.py`` times SOLVER's against the paper's kernel.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numba
import numpy as np

N_ACT = 5
EAVE_DIGITS = 10
EAVE_BASE_POW = 5 ** EAVE_DIGITS
JIT = dict(cache=True, error_model="numpy")


class Env(NamedTuple):
    """The MDP tables plus what the feasibility mask needs."""

    uav_next: np.ndarray  #: (U, 5) uint32 (unsigned: see the kernel)
    uav_off: np.ndarray  #: (U, 5) bool
    eave_next: np.ndarray  #: (E, 5) uint32
    secrecy: np.ndarray  #: (U, E) R_sec, Eq. (7)
    r_d: np.ndarray  #: (U,) ζ / d_u, Eq. (16)
    d_l: np.ndarray  #: (U,) distance to the landing point [m]
    steps: np.ndarray  #: (U,) int32 grid steps to the landing point
    mbits: np.ndarray  #: (U, 3) int32 allowed-action bits by slack (see the module docstring)
    start: int
    landing: int
    eave_start: int
    n_slots: int


class Params(NamedTuple):
    """Scalars of one learner (:meth:`replication.learning.variant.Variant.params`)."""

    w_sec: float  #: weight of R_sec in the reward
    c_rd: float  #: weight of ζ/d_u (1: the paper's Eq. (16))
    c_pbs: float  #: weight of the potential-based shaping γΦ(s') - Φ(s), Φ = ζ/d_u
    eta: float  #: η of r_l
    r_pen: float  #: boundary penalty
    r_f: float  #: landing reward
    land_sec: bool  #: the landing step also earns w_sec R_sec at the landing point
    mask: bool  #: (9b) as a feasibility mask on actions
    landing_mode: int  #: 0 terminal, 1 terminal + hover tail, 2 not terminal
    end_bootstrap: bool  #: the move into slot N bootstraps (the paper, D11)
    gamma: float
    alpha: float  #: constant step size, or the floor of the visit-count schedule
    alpha_mode: int  #: 0 constant, 1 max(α, n^-ω)
    omega: float
    xi_step: float  #: linear ξ decrement per episode, Eq. (19)
    xi_mult: float  #: multiplicative ξ decay per episode (1: none)
    xi_f: float  #: lower bound of ξ
    mask_boot: bool  #: the bootstrap max of Eq. (15) runs over the allowed actions only
    alpha_tab: np.ndarray  #: step size by visit count (alpha_mode 1)


def make_env(tables) -> Env:
    """:class:`Env` from :class:`replication.model.mdp.Tables`."""
    n = tables.uav.n
    lx, ly = divmod(int(tables.landing), n)
    ix, iy = np.divmod(np.arange(tables.n_uav), n)
    steps = (np.abs(ix - lx) + np.abs(iy - ly)).astype(np.int32)
    # mbits[u, k]: bit a set iff action a is allowed when (slots left) - steps[u] = 1 - k: k = 0
    # any slack >= 1 (all on-plane moves), k = 1 no slack (moves that do not increase the
    # distance), k = 2 behind schedule (moves toward the landing point only)
    nsteps = steps[tables.uav_next]
    mbits = np.zeros((tables.n_uav, 3), np.int32)
    for k in range(3):
        ok = (~tables.uav_off) & (nsteps <= steps[:, None] + 1 - k)
        mbits[:, k] = (ok * (1 << np.arange(5))[None, :]).sum(axis=1)
    return Env(np.ascontiguousarray(tables.uav_next, np.uint32),
               np.ascontiguousarray(tables.uav_off, np.bool_),
               np.ascontiguousarray(tables.eave_next, np.uint32),
               np.ascontiguousarray(tables.secrecy, np.float64),
               np.ascontiguousarray(tables.r_d, np.float64),
               np.ascontiguousarray(tables.d_l, np.float64),
               steps, mbits, int(tables.start), int(tables.landing), int(tables.eave_start),
               int(tables.n_slots))


@numba.njit(inline="always", **JIT)
def _bits(mbits, st, u, left):
    k = st[u] + 1 - left
    k = 0 if k < 0 else k
    k = 2 if k > 2 else k
    return mbits[u, k]


@numba.njit(inline="always", **JIT)
def _row(Q, t, u, e, mbits, st, use_mask, left):
    """(best, first argmax, count of maxima) over the allowed actions of row (t, u, e); 'left'
    = slots left after the move. Branch-free selects, N_ACT = 5 unrolled."""
    q0 = Q[t, u, e, 0]
    q1 = Q[t, u, e, 1]
    q2 = Q[t, u, e, 2]
    q3 = Q[t, u, e, 3]
    q4 = Q[t, u, e, 4]
    if use_mask:
        b = _bits(mbits, st, u, left)
        q0 = q0 if b & 1 else -np.inf
        q1 = q1 if b & 2 else -np.inf
        q2 = q2 if b & 4 else -np.inf
        q3 = q3 if b & 8 else -np.inf
        q4 = q4 if b & 16 else -np.inf
    best = max(max(max(q0, q1), max(q2, q3)), q4)
    arg = 4
    arg = 3 if q3 == best else arg
    arg = 2 if q2 == best else arg
    arg = 1 if q1 == best else arg
    arg = 0 if q0 == best else arg
    cnt = (int(q0 == best) + int(q1 == best) + int(q2 == best) + int(q3 == best)
           + int(q4 == best))
    return best, arg, cnt


@numba.njit(inline="always", **JIT)
def _kth(Q, t, u, e, mbits, st, use_mask, left, k, tied, best):
    """The k-th (0-based) allowed action, or the k-th allowed action with Q == best if tied."""
    b = _bits(mbits, st, u, left) if use_mask else 31
    for a in range(N_ACT):
        if not (b >> a) & 1:
            continue
        if tied and Q[t, u, e, a] != best:
            continue
        if k == 0:
            return a
        k -= 1
    return 0


class Structure(NamedTuple):
    """The choices of a learner that change the kernel's code rather than its numbers: each
    combination is compiled once, with these as constants (numba freezes a closure's variables),
    so a learner pays only for the branches and terms it uses. The reward terms are skipped when
    their weight is 0, which leaves every value unchanged (x + 0 = x)."""

    time_aware: bool  #: Q has a slot axis (T = N - 1)
    mask: bool
    mask_boot: bool
    landing_mode: int
    alpha_mode: int
    land_sec: bool
    end_bootstrap: bool
    has_rd: bool  #: c_rd != 0
    has_pbs: bool  #: c_pbs != 0
    has_rl: bool  #: eta != 0
    has_pen: bool  #: r_pen != 0


def structure(par: Params, time_aware: bool) -> Structure:
    """The compile-time choices of ``par`` (for a Q-table with a slot axis iff ``time_aware``)."""
    return Structure(bool(time_aware), bool(par.mask), bool(par.mask and par.mask_boot),
                     int(par.landing_mode), int(par.alpha_mode), bool(par.land_sec),
                     bool(par.end_bootstrap), par.c_rd != 0.0, par.c_pbs != 0.0,
                     par.eta != 0.0, par.r_pen != 0.0)


@functools.lru_cache(maxsize=None)
def compiled(st: Structure):
    """The kernel specialised to ``st`` (see :class:`Structure`); numba caches it on disk."""
    time_aware, use_mask, mask_boot, landing_mode, alpha_mode, land_sec = st[:6]
    has_rd, has_pbs, has_rl, has_pen = st.has_rd, st.has_pbs, st.has_rl, st.has_pen
    # mask_boot: the bootstrap max of Eq. (15) runs over the allowed actions of the next slot
    # (True) or over all on-plane actions (False: Q estimates the untimed problem; the mask
    # only constrains acting)
    end_boot = st.end_bootstrap and not time_aware and not mask_boot

    def kernel(Q, NV, env, par, rng, xi, n_episodes, out_avg, out_landed, out_steps):
        """:func:`train_variant_chunk` for the choices ``st``."""
        n_slots = env.n_slots
        gamma = par.gamma
        uav_next = env.uav_next
        uav_off = env.uav_off
        eave_next = env.eave_next
        secrecy = env.secrecy
        r_d = env.r_d
        d_l = env.d_l
        landing = env.landing
        steps_l = env.steps
        mbits = env.mbits
        alpha_tab = par.alpha_tab
        n_tab = alpha_tab.shape[0] - 1
        w_sec = par.w_sec
        c_rd = par.c_rd
        c_pbs = par.c_pbs
        eta = par.eta
        r_pen = par.r_pen
        r_f = par.r_f
        alpha = par.alpha
        for ep in range(n_episodes):
            # point indices are unsigned (as are the next-point tables): numba then indexes
            # without the negative-index correction, which sat on every step's critical path
            u = np.uint32(env.start)
            e = np.uint32(env.eave_start)
            sec_sum = secrecy[u, e]
            landed = False
            steps = 0
            digits = 0
            left_d = 0
            cached = False
            c_best = 0.0
            c_arg = 0
            c_cnt = 0
            # landing mode 1: deferred update
            l_t = 0
            l_u = np.uint32(0)
            l_e = np.uint32(0)
            l_a = 0
            l_target = 0.0
            disc = 1.0
            for s in range(n_slots - 1):
                if left_d == 0:
                    digits = min(int(rng.random() * EAVE_BASE_POW), EAVE_BASE_POW - 1)
                    left_d = EAVE_DIGITS
                move = digits % N_ACT
                digits //= N_ACT
                left_d -= 1
                if landed:
                    e = eave_next[e, move]
                    sr = secrecy[u, e]
                    sec_sum += sr
                    if landing_mode == 1:
                        disc *= gamma
                        l_target += disc * w_sec * sr
                    continue
                tq = s if time_aware else 0
                left = n_slots - 2 - s
                x = rng.random()
                if x < xi:
                    if use_mask:
                        b = _bits(mbits, steps_l, u, left)
                        nal = ((b & 1) + ((b >> 1) & 1) + ((b >> 2) & 1) + ((b >> 3) & 1)
                               + ((b >> 4) & 1))
                        a = _kth(Q, tq, u, e, mbits, steps_l, use_mask, left,
                                 min(int(x / xi * nal), nal - 1), False, 0.0)
                    else:
                        a = min(int(x / xi * N_ACT), N_ACT - 1)
                else:
                    if not cached:
                        c_best, c_arg, c_cnt = _row(Q, tq, u, e, mbits, steps_l, use_mask,
                                                    left)
                    if c_cnt == 1:
                        a = c_arg
                    else:
                        k = min(int(rng.random() * c_cnt), c_cnt - 1)
                        a = _kth(Q, tq, u, e, mbits, steps_l, use_mask, left, k, True, c_best)
                un = uav_next[u, a]
                off = uav_off[u, a]
                en = eave_next[e, move]
                cached = False
                boot = True
                if un == landing and landing_mode != 2:
                    r = r_f
                    if land_sec:
                        r += w_sec * secrecy[un, en]
                    if has_pbs:
                        r -= c_pbs * r_d[u]  # Phi(terminal) = 0
                    landed = True
                    boot = False
                else:
                    r = w_sec * secrecy[un, en]  # Eqs. (16)-(17) with the variant's weights
                    if has_rd:
                        r += c_rd * r_d[un]
                    if has_rl:
                        r -= eta * d_l[un] / (n_slots - 1 - s)
                    if has_pen and off:
                        r += r_pen
                    if has_pbs:
                        r += c_pbs * (gamma * r_d[un] - r_d[u])
                    if s == n_slots - 2:  # the move into slot N
                        boot = end_boot
                if landed and landing_mode == 1:
                    l_t = tq
                    l_u = u
                    l_e = e
                    l_a = a
                    l_target = r
                    disc = 1.0
                else:
                    if boot:
                        tn = s + 1 if time_aware else 0
                        # unmasked bootstrap still skips off-plane moves (never taken under the
                        # mask, their entries keep q0): the deadline part of the mask is dropped
                        c_best, c_arg, c_cnt = _row(Q, tn, un, en, mbits, steps_l, use_mask,
                                                    left - 1 if mask_boot else 1 << 30)
                        target = r + gamma * c_best
                        # the bootstrap row is the next decision's row unless Eq. (15) changes that
                        # very row; with the deadline-free bootstrap (on-plane mask) it is also the
                        # masked decision row whenever the deadline does not bind next slot
                        cached = (tn != tq or un != u or en != e) and (
                            mask_boot == use_mask or steps_l[un] + 1 - (left - 1) <= 0)
                    else:
                        target = r
                    if alpha_mode == 1:
                        nv = min(NV[tq, u, e, a] + 1, n_tab)
                        NV[tq, u, e, a] = nv
                        al = alpha_tab[nv]
                    else:
                        al = alpha
                    Q[tq, u, e, a] += al * (target - Q[tq, u, e, a])
                steps += 1
                u = un
                e = en
                sec_sum += secrecy[u, e]
            if landed and landing_mode == 1:
                if alpha_mode == 1:
                    nv = min(NV[l_t, l_u, l_e, l_a] + 1, n_tab)
                    NV[l_t, l_u, l_e, l_a] = nv
                    al = alpha_tab[nv]
                else:
                    al = alpha
                Q[l_t, l_u, l_e, l_a] += al * (l_target - Q[l_t, l_u, l_e, l_a])
            out_avg[ep] = sec_sum / n_slots
            out_landed[ep] = u == landing
            out_steps[ep] = steps
            xi = max(par.xi_f, xi * par.xi_mult - par.xi_step)
        return xi

    # numba names its cache files after the qualified name: one name per Structure gives each
    # specialisation files of its own (specialisations sharing one index can, when two processes
    # compile different ones at once, leave an index entry pointing at another's code)
    kernel.__qualname__ = "kernel_" + "".join(str(int(v)) for v in st)
    return numba.njit(**JIT)(kernel)


def train_variant_chunk(Q, NV, env, par, rng, xi, n_episodes, out_avg, out_landed, out_steps):
    """n_episodes of generalised Q-learning, updating Q (T, U, E, 5) in place (T = 1: time-free,
    T = N-1: slot index in the state). NV: visit counts, same shape (used if alpha_mode == 1).
    Returns xi after the last schedule step. Runs the kernel compiled for ``par``'s
    :class:`Structure`."""
    kern = compiled(structure(par, Q.shape[0] > 1))
    return kern(Q, NV, env, par, rng, xi, n_episodes, out_avg, out_landed, out_steps)


def allowed_actions(env: Env, s: int) -> np.ndarray:
    """(U, 5) bool: the mask in array slot s (on the plane and the landing point reachable)."""
    return (~env.uav_off) & (env.steps[env.uav_next] <= env.n_slots - 2 - s)


def greedy_table(q: np.ndarray, env: Env, mask: bool) -> np.ndarray:
    """Greedy actions (ties to the lowest index, D12): the masked argmax per slot, (N-1, U, E),
    with the mask; else the plain argmax of Eq. (14), (T, U, E)."""
    if not mask:
        return np.argmax(q, axis=-1)
    n = env.n_slots
    out = np.empty((n - 1, q.shape[1], q.shape[2]), dtype=np.int64)
    for s in range(n - 1):
        qs = q[s if q.shape[0] > 1 else 0]
        out[s] = np.argmax(np.where(allowed_actions(env, s)[:, None, :], qs, -np.inf), axis=-1)
    return out
