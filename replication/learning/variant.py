"""A learner: the paper's Algorithm 1 with its design choices as parameters, and the presets.

:class:`Variant` names every choice (its fields are documented below, each with the paper's
value); ``None`` takes the value from the run's :class:`~replication.config.RunConfig`. Presets:
:data:`PAPER` (``Variant()``, the paper's learner, which :func:`replication.learning.train.train`
runs), :data:`SOLVER`, the learner that solves problem (9), model-free with respect to the
eavesdropper but with a known-kinematics feasibility shield (see the report's "What it takes"
section and ``paper/deviations.md``, D23-D28), and :data:`NO_SHIELD`, the learner that learns
(9b) through its state and reward, with no shield (D29-D31). A variant becomes the kernel's compile-time
:class:`~replication.learning.kernel.Structure` and run-time
:class:`~replication.learning.kernel.Params` (:meth:`Variant.structure`, :meth:`Variant.params`);
its training is :func:`replication.learning.train.train_variant`, its greedy policy is scored
exactly by :func:`exact_outcome`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numba
import numpy as np

from replication.config import RunConfig
from replication.learning import options
from replication.learning.kernel import Params, Structure
from replication.model import optimum
from replication.model.feasibility import allowed_actions, slack_buckets
from replication.model.mdp import Reward, Tables, Terms

#: the options a learner without slack feature and deadline penalty leaves at these values
UNUSED_DEFAULTS = {"slack_levels": 0, "deadline": 0, "deadline_penalty": 100.0}
#: largest visit count tabulated for the step-size schedule ``max(α, n^-ω)``
MAX_VISIT_TABLE = 10_000_000


@dataclass(frozen=True)
class Variant:
    """Design choices of one tabular Q-learner; the defaults are the paper's (Eqs. (14)-(19))."""

    w_sec: float = 1.0
    """Weight of R_sec (Eq. (7)) in the reward (paper: 1, Eq. (17))."""
    c_rd: float = 1.0
    """Weight of the GU-distance reward ζ/d_u of Eq. (16) (paper: 1; 0 drops it)."""
    c_pbs: float = 0.0
    """Weight of potential-based shaping F = γΦ(s') − Φ(s) with Φ = ζ/d_u (Ng, Harada & Russell
    1999: it cannot change the optimal policy). Paper: 0."""
    eta: float | None = None
    """η of the landing-distance penalty r_l, Eq. (16) (None: the config's; 0 drops r_l)."""
    r_pen: float | None = None
    """Boundary penalty r_pen (None: the config's)."""
    r_f: float | None = None
    """Landing reward r_f (None: the config's; 0 drops it)."""
    land_sec: bool = False
    """The landing step also earns w_sec R_sec at the landing point (the objective counts the
    slot of arrival; the paper's Eq. (17) pays r_f only, D7)."""
    mask: bool = False
    """Constraint (9b) as a feasibility mask: only moves that keep the landing point reachable
    in the slots left are allowed (paper: (9b) only through the rewards r_l and r_f)."""
    landing_mode: int = 0
    """0: reaching the landing point is terminal (the paper's s_L, D9); 1: terminal, with the
    observed hover slots' R_sec as its return; 2: not terminal."""
    end_bootstrap: bool = True
    """The move into slot N bootstraps like any other (the paper's time-free learner, D11)."""
    mask_boot: bool = True
    """With the mask, the max of Eq. (15) runs over the allowed actions of the next slot."""
    time_aware: bool = False
    """The slot index is part of the state (D10; Q has N−1 times more entries)."""
    gamma: float | None = None
    """Discount factor γ of Eq. (15) (None: the config's, 0.99)."""
    alpha: float | None = None
    """Step size α of Eq. (15), or the floor of the visit-count schedule (None: the config's)."""
    alpha_mode: int = 0
    """0: constant α (paper); 1: α_n = max(α, n^-ω) with n the visits of (s, a)."""
    omega: float = 1.0
    """Exponent ω of the visit-count schedule."""
    q0: float | None = None
    """Initial Q value (None: the config's q0)."""
    xi_step: float | None = None
    """Linear decrement of ξ per episode (None: Eq. (19), 2 ξ0 / episodes)."""
    xi_mult: float = 1.0
    """Multiplicative decay of ξ per episode (1: none, the paper)."""
    xi_f: float | None = None
    """Lower bound ξ_f (None: the config's)."""
    slack_levels: int = 0
    """K > 0: the state holds the slack (moves left minus grid steps to the landing point,
    :func:`replication.model.feasibility.slack_bucket`) in K + 2 buckets {< 0, 0, 1, ..., K-1,
    >= K} as the leading Q axis instead of the slot index; the buckets slack <= 0 keep one eave
    row (there the only feasible plan is to fly home). 0: no such feature (paper)."""
    deadline: int = 0
    """How (9b) enters the reward: 0 not at all (paper: through r_l and r_f only); 1 −penalty
    and the episode ends when the landing point goes out of reach (slack < 0); 2 −penalty on
    the move into slot N if it does not reach the landing point."""
    deadline_penalty: float = 100.0
    """The penalty of ``deadline`` (positive, subtracted)."""

    def replace(self, **changes) -> "Variant":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """The fields as a dict; the options of the slack feature and the deadline penalty are
        left out while all three hold their defaults, so the dict (a task's spec, its cache key)
        of a learner without them is what it was before they existed."""
        d = dataclasses.asdict(self)
        if all(d[k] == UNUSED_DEFAULTS[k] for k in UNUSED_DEFAULTS):
            for k in UNUSED_DEFAULTS:
                del d[k]
        return d

    @classmethod
    def from_dict(cls, data: dict, where: str = "learner", config: RunConfig | None = None,
                  episodes: int | None = None) -> "Variant":
        """A Variant from a TOML/JSON table: unknown keys, wrong types and values out of range
        are one-line ConfigErrors naming ``<where>.<option>``; with ``config``, also the limits
        of training on it (:mod:`replication.learning.options`, the one validator)."""
        return options.from_dict(cls, data, where, config, episodes)

    def check(self, where: str = "learner", config: RunConfig | None = None,
              tables: Tables | None = None, episodes: int | None = None) -> None:
        """ConfigError (one line) unless every option is valid, and with ``config`` (its
        ``tables`` if built) trainable on it for ``episodes`` (:func:`options.check`)."""
        options.check(self, where, config, tables, episodes)

    def params(self, cfg: RunConfig, episodes: int) -> Params:
        """The kernel's :class:`~replication.learning.kernel.Params` for a run of ``episodes``."""
        r, lc = cfg.reward, cfg.learning
        alpha = lc.alpha if self.alpha is None else self.alpha
        if self.alpha_mode == 1:
            n_max = int(min(MAX_VISIT_TABLE, alpha ** (-1.0 / self.omega) + 2))
            n = np.arange(n_max + 1, dtype=np.float64)
            n[0] = 1.0
            tab = np.maximum(alpha, n ** (-self.omega))
            tab[-1] = alpha
        else:
            tab = np.full(1, alpha)
        weights = Reward(
            w_sec=float(self.w_sec), c_rd=float(self.c_rd),
            eta=float(r.eta if self.eta is None else self.eta),
            r_pen=float(r.r_pen if self.r_pen is None else self.r_pen),
            r_f=float(r.r_f if self.r_f is None else self.r_f), c_pbs=float(self.c_pbs))
        return Params(
            reward=weights, gamma=float(lc.gamma if self.gamma is None else self.gamma),
            alpha=float(alpha), alpha_tab=tab,
            xi_step=float(2.0 * lc.xi0 / episodes if self.xi_step is None else self.xi_step),
            xi_mult=float(self.xi_mult), xi_f=float(lc.xi_f if self.xi_f is None else self.xi_f),
            penalty=float(self.deadline_penalty if self.deadline else 0.0))

    def structure(self, params: Params, record: bool = False) -> Structure:
        """The kernel's compile-time :class:`~replication.learning.kernel.Structure` (reward
        terms of weight 0 in ``params`` are left out; ``record``: write per-slot arrays)."""
        return Structure(
            time_aware=bool(self.time_aware), mask=bool(self.mask),
            mask_boot=bool(self.mask and self.mask_boot), landing_mode=int(self.landing_mode),
            alpha_mode=int(self.alpha_mode), end_bootstrap=bool(self.end_bootstrap),
            terms=Terms.of(params.reward, land_sec=self.land_sec,
                           terminal=self.landing_mode != 2),
            record=bool(record), slack_levels=int(self.slack_levels),
            deadline=int(self.deadline))

    def initial_q(self, cfg: RunConfig, tables: Tables) -> np.ndarray:
        """Q filled with q0 (Alg. 1, l. 1), (1, U, E, 5), (N-1, U, E, 5) with the slot axis, or
        (K+2, U, E, 5) with the slack feature."""
        t = tables.n_slots - 1 if self.time_aware else 1
        t = self.slack_levels + 2 if self.slack_levels else t
        q0 = cfg.learning.q0 if self.q0 is None else self.q0
        return np.full((t, tables.n_uav, tables.n_eave, 5), float(q0))


#: The paper's learner: Eqs. (14)-(19), the reward (16)-(17) with the run config's values.
PAPER = Variant()

#: The learner that solves problem (9), model-free with respect to the eavesdropper (no walk model,
#: no channel) with a known-kinematics feasibility shield (the mask uses the UAV's own motion
#: and the clock, which its time-free state does not hold): the objective itself as the reward
#: (R_sec per slot,
#: the landing slot included; no ζ/d_u, r_l, r_f or r_pen), (9b) as a feasibility mask on the
#: actions taken (the bootstrap max of Eq. (15) runs over every on-plane action), landing
#: terminal, the paper's time-free state, γ = 0.85, the step size max(0.01, n^-1/2) and q0 = 0.
#: The ξ schedule is the paper's Eq. (19). The ablation measures each choice.
SOLVER = Variant(w_sec=1.0, c_rd=0.0, eta=0.0, r_pen=0.0, r_f=0.0, land_sec=True, mask=True,
                 mask_boot=False, landing_mode=0, end_bootstrap=True, gamma=0.85, q0=0.0,
                 alpha=0.01, alpha_mode=1, omega=0.5)

#: The learner that learns (9b) itself: no mask, no shield, nothing overriding its greedy action.
#: State (slack bucket, UAV, eave) with K = 4 (:attr:`Variant.slack_levels`); the reward is R_sec
#: of the slot arrived in, the landing slot included, with the paper's boundary handling (r_pen,
#: stay); −100 and the end of the episode when the landing point goes out of reach: the
#: constraint as a budget in the state whose exhaustion is penalised, as in Sauté RL (Sootla et
#: al., "Sauté RL: Almost Surely Safe Reinforcement Learning Using State Augmentation", ICML
#: 2022). γ = 0.9, step size max(0.01, n^-1/2), q0 = 0, ξ down to 0.02, landing terminal, no
#: bootstrap past slot N (the horizon is the clock's).
NO_SHIELD = Variant(w_sec=1.0, c_rd=0.0, eta=0.0, r_pen=None, r_f=0.0, land_sec=True,
                    mask=False, landing_mode=0, end_bootstrap=False, gamma=0.9, q0=0.0,
                    alpha=0.01, alpha_mode=1, omega=0.5, xi_f=0.02, slack_levels=4, deadline=1,
                    deadline_penalty=100.0)


def greedy_policy(q: np.ndarray, variant: Variant, tables: Tables) -> np.ndarray:
    """Greedy actions of a trained Q (Eq. (14), ties to the lowest index, D12): (T, U, E) for a
    variant without mask or slack feature; else per slot, (N-1, U, E) int8: the masked argmax, and
    with the slack feature the row of the slot's slack bucket (a function of the slot and the
    UAV point, so the policy is a time-indexed policy on (slot, UAV, eave)). The per-slot case is
    numpy's ``argmax`` over the allowed actions (masked ones as -inf), in numba
    (:func:`_slot_argmax`)."""
    if not (variant.mask or variant.slack_levels):
        return np.argmax(q, axis=-1)
    n, n_u, n_a = tables.n_slots, q.shape[1], q.shape[3]
    rows = np.empty((n - 1, n_u), np.int64)
    bits = np.full((n - 1, n_u), (1 << n_a) - 1, np.int64)
    for s in range(n - 1):
        if variant.slack_levels:
            rows[s] = slack_buckets(tables, s, variant.slack_levels)
        else:
            rows[s] = s if q.shape[0] > 1 else 0
        if variant.mask:
            bits[s] = allowed_actions(tables, s) @ (1 << np.arange(n_a))
    return _slot_argmax(np.ascontiguousarray(q), rows, bits, bool(variant.slack_levels))


@numba.njit(cache=True)
def _slot_argmax(q, rows, bits, slack):
    """(N-1, U, E) int8: for each slot s and state (u, e), ``np.argmax`` of Q's row
    (rows[s, u], u, e) with the actions not set in ``bits[s, u]`` (bit a: action a) as -inf:
    the first maximum, the first NaN if any, 0 if every value is -inf. ``slack``: rows below 2
    (slack <= 0) have one eave row, index 0. Where (row, bits) of UAV point u are those of the
    slot before, so are its actions (copied, not recomputed)."""
    n_s, n_u = rows.shape
    n_e, n_a = q.shape[2], q.shape[3]
    out = np.empty((n_s, n_u, n_e), np.int8)
    for s in range(n_s):
        for u in range(n_u):
            t, b = rows[s, u], bits[s, u]
            if s > 0 and t == rows[s - 1, u] and b == bits[s - 1, u]:
                out[s, u, :] = out[s - 1, u, :]
                continue
            for e in range(n_e):
                eq = 0 if slack and t < 2 else e
                best, arg = -np.inf, 0
                for a in range(n_a):
                    v = q[t, u, eq, a] if (b >> a) & 1 else -np.inf
                    if v != v:  # NaN: numpy's argmax returns the first one
                        arg = a
                        break
                    if v > best:
                        best, arg = v, a
                out[s, u, e] = arg
    return out


def exact_outcome(q: np.ndarray, variant: Variant, tables: Tables) -> tuple[float, float]:
    """(E[Eq. (8)], P(9b)) of the greedy policy, by exact policy evaluation over the eave's
    random walk (:func:`replication.model.optimum.policy_expectation`). A Q-table holding NaN
    or inf is not scored (RunFailed)."""
    options.check_scoreable(q)
    return optimum.policy_expectation(tables, greedy_policy(q, variant, tables))

