"""The finite MDP of Sec. III-A/C, precomputed into dense tables.

**State.** (UAV grid point, eavesdropper grid point) plus the absorbing landing state s_L.
UAV points are indexed ``u = ix * K + iy`` on a K x K lattice (K = 21 for Sec. IV, D1);
eave points ``e = jx * M + jy`` on the M x M eave lattice (M = 5). With
``LearningConfig.time_aware`` the slot index is added (D10, not in the paper).

**Actions.** ``STATIC, LEFT, RIGHT, UP, DOWN`` = 0..4 (Sec. III-A): left/right move -/+x,
up/down move +/-y by one grid interval.

**Slots and rewards** (D6). Slot t = 1..N holds UAV position p_t and eave position e_t, with
p_1 the start (9a). The action taken in slot t (t <= N-1) moves the UAV to p_{t+1} while the
eave takes one random-walk step to e_{t+1}; the reward r_{t+1} (Eq. (17)) is evaluated at
(p_{t+1}, e_{t+1}) with the slot-t denominator of r_l, i.e. ``-η d_l / (N - t)``.

**Boundary.** A UAV move off the plane leaves it in place and adds r_pen (Sec. III-C, Eq. (16)).
An eave move off its area leaves it in place (D8).

**Landing.** Reaching the landing point pays r_f once and ends learning in s_L (D7, D9). For
the average secrecy rate of Eq. (8) the UAV then hovers at the landing point until slot N while
the eave keeps walking (D9).

**Episode end.** After slot N the episode is cut off; the last update bootstraps like every
other (D11).

**Reward.** :func:`reward` is Eqs. (16)-(17) for every caller: the numba kernels inline it, the
Gymnasium environment and the tests call it through :func:`step_reward`. Its weights
(:class:`Reward`) default to the paper's (:meth:`Reward.paper`); the ablation's learners change
them (:class:`replication.learning.variant.Variant`).

**Eavesdropper.** Uniform over the five moves each slot, independent of the UAV (Sec. IV), by
default; ``scenario.eave_model`` and ``scenario.eave_count`` choose another walk or two eaves
(D34-D35, :mod:`replication.model.mobility`). The eave axis of every table is then the joint
eave index, and ``eave_prob`` holds the move probabilities.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from replication.model import channel, feasibility, mobility
from replication.config import RunConfig, ScenarioConfig
from replication.errors import ConfigError

#: Rewards and secrecy rates are stored as float32; returns and Q values are float64 sums.
FLOAT32_MAX = float(np.finfo(np.float32).max)
RETURN_BOUND = 1e300  #: |Σ rewards| and |Q| must stay below this (far from float64 overflow)

STATIC, LEFT, RIGHT, UP, DOWN = 0, 1, 2, 3, 4
ACTION_NAMES = ("static", "left", "right", "up", "down")
N_ACTIONS = 5
#: (dx, dy) in grid steps per action.
MOVES = np.array([(0, 0), (-1, 0), (1, 0), (0, 1), (0, -1)], dtype=np.int64)


class Grid(NamedTuple):
    """A square lattice of n x n points with spacing ``spacing`` centred on the origin."""

    n: int
    spacing: float

    @property
    def size(self) -> int:
        return self.n * self.n

    @property
    def coords(self) -> np.ndarray:
        """Axis coordinates [m], ascending."""
        return (np.arange(self.n) - (self.n - 1) / 2) * self.spacing

    def index(self, x: float, y: float) -> int:
        ix = int(round(x / self.spacing + (self.n - 1) / 2))
        iy = int(round(y / self.spacing + (self.n - 1) / 2))
        if not (0 <= ix < self.n and 0 <= iy < self.n):
            raise ValueError(f"point ({x}, {y}) is outside the grid")
        return ix * self.n + iy

    def xy(self, idx) -> tuple[np.ndarray, np.ndarray]:
        """Coordinates [m] of point index (array-like)."""
        idx = np.asarray(idx)
        c = self.coords
        return c[idx // self.n], c[idx % self.n]

    def next_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(next[i, a], off[i, a]): the point after action a from i, and whether the move would
        leave the lattice (then next == i)."""
        ix, iy = np.divmod(np.arange(self.size), self.n)
        nx = ix[:, None] + MOVES[None, :, 0]
        ny = iy[:, None] + MOVES[None, :, 1]
        off = (nx < 0) | (nx >= self.n) | (ny < 0) | (ny >= self.n)
        nxt = np.where(off, np.arange(self.size)[:, None], nx * self.n + ny)
        return nxt.astype(np.int32), off


def uav_grid(s: ScenarioConfig) -> Grid:
    """The UAV lattice: plane_size / spacing + 1 points per axis (21 for Sec. IV, D1)."""
    return Grid(int(round(s.plane_size_m / s.grid_spacing_m)) + 1, s.grid_spacing_m)


def eave_grid(s: ScenarioConfig) -> Grid:
    """The eavesdropper lattice: eave_points per axis centred on the origin (Sec. IV)."""
    return Grid(s.eave_points, s.eave_spacing_m)


class Tables(NamedTuple):
    """The dense precomputed model: a named tuple of arrays and numbers, so that the numba
    kernels take it as it is (no copy, no second bundle of the same tables)."""

    uav_next: np.ndarray  #: (U, 5) int32 next UAV point
    uav_off: np.ndarray  #: (U, 5) bool, move would leave the plane
    eave_next: np.ndarray  #: (E, M) int32 next eave point of each move (stays at the edge, D8)
    secrecy: np.ndarray  #: (U, E) float64 R_sec, Eq. (7) (against the stronger eave, D35)
    r_d: np.ndarray  #: (U,) float64 ζ / d_u, Eq. (16)
    d_l: np.ndarray  #: (U,) float64 distance to the landing point [m], Eq. (16)
    steps_to_landing: np.ndarray  #: (U,) int32 grid steps to the landing point, (9b)
    allowed_bits: np.ndarray  #: (U, 3) int32 (9b) feasibility bits (:mod:`.feasibility`)
    start: int  #: UAV start point, (9a)
    landing: int  #: landing point, (9b)
    eave_start: int  #: eave start point
    n_slots: int  #: N
    uav: Grid
    eave: Grid  #: the lattice of one eave
    #: (1 or U, E, M) float64 move probabilities (D34, :mod:`.mobility`); read only when
    #: ``eave_uniform`` is False (the default placeholder serves hand-built tables of D8's walk)
    eave_prob: np.ndarray = np.zeros((1, 1, 1))
    eave_cum: np.ndarray = np.zeros((1, 1, 1))  #: cumulative sums over the moves (kernel draw)
    eave_uniform: bool = True  #: the paper's walk: every move 1/M whatever the UAV does (D8)
    eave_count: int = 1  #: number of eaves; E = eave.size ** eave_count joint points (D35)

    @property
    def n_uav(self) -> int:
        return self.uav.size

    @property
    def n_eave(self) -> int:
        """E: the joint eave points (one eave's lattice size for the paper's single eave)."""
        return self.eave_next.shape[0]

    @property
    def eave_follows_uav(self) -> bool:
        """The eave's move depends on the UAV's point (``pursuit``)."""
        return self.eave_prob.shape[0] > 1


def without_hover(tables: Tables) -> Tables:
    """The same tables with R_sec = 0 at the landing point: Eq. (8) then counts nothing from the
    landing slot on (still averaged over N), the reading "hover = 0" of D48 instead of D9's hover.
    With the landing point absorbing, the UAV is there only once it has landed."""
    sec = tables.secrecy.copy()
    sec[tables.landing, :] = 0.0
    return tables._replace(secrecy=sec)


def build_tables(cfg: RunConfig) -> Tables:
    """Precompute the MDP of Sec. III for one configuration."""
    s = cfg.scenario
    _check_radio(s)
    ug, eg = uav_grid(s), eave_grid(s)
    ux, uy = ug.xy(np.arange(ug.size))
    ex, ey = eg.xy(np.arange(eg.size))
    with np.errstate(all="ignore"):  # non-finite entries are refused by check_tables
        secrecy = mobility.joint_secrecy(channel.secrecy_rate_at(
            ux[:, None], uy[:, None], ex[None, :], ey[None, :], s), s.eave_count)
        d_u = channel.distance_uav_gu(ux, uy, s.altitude_m)
        fx, fy = s.landing_m
        d_l = np.hypot(ux - fx, uy - fy)
        r_d = cfg.reward.zeta / d_u
    uav_next, uav_off = ug.next_table()
    eave_next, _ = eg.next_table()  # D8: a move off the eave area leaves the eave in place
    walk = mobility.walk(s, (ux, uy), (ex, ey), eave_next, eg.index(*s.eave_start_m),
                         eg.index(*s.eave2_start_m) if s.eave_count == 2 else 0)
    landing = ug.index(*s.landing_m)
    steps = feasibility.steps_to_landing(ug.n, landing)
    tables = Tables(
        uav_next=uav_next,
        uav_off=uav_off,
        eave_next=walk.next,
        secrecy=np.ascontiguousarray(secrecy),
        r_d=r_d,
        d_l=d_l,
        steps_to_landing=steps,
        allowed_bits=feasibility.allowed_bits(uav_next, uav_off, steps),
        start=ug.index(*s.uav_start_m),
        landing=landing,
        eave_start=walk.start,
        n_slots=s.n_slots,
        uav=ug,
        eave=eg,
        eave_prob=walk.prob,
        eave_cum=walk.cum,
        eave_uniform=bool(walk.uniform),
        eave_count=int(s.eave_count),
    )
    check_tables(cfg, tables)
    return tables


def _check_radio(s: ScenarioConfig) -> None:
    """β0, P and σ² in linear units must be finite and positive (10^(dB/10) over/underflows)."""
    for name, v in (("beta0_db", channel.db_to_linear(s.beta0_db)),
                    ("tx_power_dbm", channel.dbm_to_watt(s.tx_power_dbm)),
                    ("noise_dbm", channel.dbm_to_watt(s.noise_dbm))):
        if not (np.isfinite(v) and v > 0):
            raise ConfigError(f"scenario.{name}: {getattr(s, name)} gives a linear value "
                              f"of {float(v)!r}, not a finite positive number")


def check_tables(cfg: RunConfig, tables: Tables) -> None:
    """Refuse (ConfigError naming the field) tables that are not finite, rewards that do not fit
    the float32 step arrays, and returns or Q values that may not be representable: every
    reward is bounded by |r_pen| + max ζ/d_u + η max d_l + max R_sec (or r_f), a return by N
    times that, a Q value by max(|q0|, bound / (1 - γ))."""
    s, r, lc = cfg.scenario, cfg.reward, cfg.learning
    _check_radio(s)
    with np.errstate(all="ignore"):
        if not np.all(np.isfinite(tables.secrecy)):
            culprit = "altitude_m" if s.altitude_m < 1e-3 else "tx_power_dbm"
            raise ConfigError(f"scenario.{culprit}: the secrecy rate table (Eq. (7)) is not "
                              f"finite (tx_power_dbm={s.tx_power_dbm}, noise_dbm={s.noise_dbm}, "
                              f"beta0_db={s.beta0_db}, altitude_m={s.altitude_m})")
        if not np.all(np.isfinite(tables.r_d)):
            raise ConfigError(f"reward.zeta: ζ/d_u (Eq. (16)) is not finite (zeta={r.zeta}, "
                              f"altitude_m={s.altitude_m})")
        terms = {"scenario.tx_power_dbm": float(tables.secrecy.max()),
                 "reward.zeta": float(np.abs(tables.r_d).max()),
                 "reward.eta": r.eta * float(tables.d_l.max()),
                 "reward.r_pen": abs(r.r_pen)}
        per_step = max(sum(terms.values()), abs(r.r_f))
        culprit = "reward.r_f" if abs(r.r_f) >= sum(terms.values()) else max(terms,
                                                                             key=terms.get)
        if not per_step <= FLOAT32_MAX:
            raise ConfigError(f"{culprit}: a reward may reach {per_step:.3g}, beyond the "
                              "float32 range of the stored step arrays")
        bound = per_step * tables.n_slots
        if not bound <= RETURN_BOUND:
            raise ConfigError(f"{culprit}: an episode return may reach {bound:.3g} "
                              f"({tables.n_slots} slots x {per_step:.3g}), beyond {RETURN_BOUND:g}")
        q_bound = max(abs(lc.q0), bound / (1.0 - lc.gamma) if lc.gamma < 1 else math.inf)
        if not q_bound <= RETURN_BOUND:
            where = "learning.q0" if abs(lc.q0) > RETURN_BOUND else culprit
            raise ConfigError(f"{where}: Q values may reach {q_bound:.3g}, beyond "
                              f"{RETURN_BOUND:g}")


class Reward(NamedTuple):
    """Weights of the reward, Eqs. (16)-(17) (``tables.r_d`` already holds ζ / d_u)."""

    w_sec: float  #: weight of R_sec, Eq. (7) (paper: 1)
    c_rd: float  #: weight of the GU-distance reward ζ/d_u (paper: 1)
    eta: float  #: η of the landing-distance penalty r_l
    r_pen: float  #: boundary penalty r_pen (Sec. III-C)
    r_f: float  #: one-time landing reward r_f (D7)
    c_pbs: float  #: weight of potential-based shaping γΦ(s') − Φ(s), Φ = ζ/d_u (paper: 0)

    @classmethod
    def paper(cls, cfg: RunConfig) -> "Reward":
        """The paper's weights with the config's η, r_pen and r_f."""
        r = cfg.reward
        return cls(w_sec=1.0, c_rd=1.0, eta=float(r.eta), r_pen=float(r.r_pen),
                   r_f=float(r.r_f), c_pbs=0.0)


class Terms(NamedTuple):
    """Which terms of :func:`reward` are computed: compile-time constants of the kernels. A term
    of weight 0 is skipped, which leaves every value unchanged (x + 0 = x)."""

    rd: bool  #: c_rd != 0
    rl: bool  #: η != 0
    pen: bool  #: r_pen != 0
    pbs: bool  #: c_pbs != 0
    land_sec: bool  #: the landing step also earns w_sec R_sec at the landing point (not D7)
    terminal: bool  #: reaching the landing point is the landing (D7, D9); False: ordinary point

    @classmethod
    def of(cls, w: Reward, land_sec: bool = False, terminal: bool = True) -> "Terms":
        return cls(w.c_rd != 0.0, w.eta != 0.0, w.r_pen != 0.0, w.c_pbs != 0.0, bool(land_sec),
                   bool(terminal))


@numba.njit(inline="always", cache=True, error_model="numpy")
def reward(secrecy, r_d, d_l, landing, n_slots, w, terms, gamma, u, un, en, off, s):
    """Eqs. (16)-(17): the reward of the move made in array slot s (slot t = s + 1, D6) from UAV
    point u to (un, en); returns (reward, landed).

    The tables are passed one by one (``Tables.secrecy``, ``.r_d``, ``.d_l``, ``.landing``,
    ``.n_slots``; a named tuple of arrays handed to an inlined function costs the numba kernels
    reference counting on every step). Landing (D7): r_f once, and the arrival is the landing.
    Otherwise, in this order (the kernels' floating-point order), w_sec R_sec[t+1]
    + c_rd ζ/d_u[t+1] − η d_l[t+1] / (N − t) + r_pen (if the move left the plane, D18)
    + c_pbs (γ Φ(un) − Φ(u)); ``w`` is a :class:`Reward`, ``terms`` a :class:`Terms`, γ enters
    only the shaping term.
    """
    if terms.terminal and un == landing:  # D7: I(t) = 1
        r = w.r_f
        if terms.land_sec:
            r += w.w_sec * secrecy[un, en]
        if terms.pbs:
            r -= w.c_pbs * r_d[u]  # Φ(s_L) = 0
        return r, True
    r = w.w_sec * secrecy[un, en]
    if terms.rd:
        r += w.c_rd * r_d[un]
    if terms.rl:
        r -= w.eta * d_l[un] / (n_slots - 1 - s)
    if terms.pen and off:
        r += w.r_pen
    if terms.pbs:
        r += w.c_pbs * (gamma * r_d[un] - r_d[u])
    return r, False


def step_reward(tables: Tables, cfg: RunConfig, u_next: int, e_next: int, off: bool, t: int):
    """The paper's reward (:func:`reward` with :meth:`Reward.paper`) for the move made in slot t
    (1-based) that arrives at (u_next, e_next); returns (reward, landed). Runs :func:`reward`
    in CPython (its ``py_func``: the same operations, so the same bits as the kernels)."""
    w = Reward.paper(cfg)
    # the start point of the move enters only potential-based shaping, which the paper lacks
    r, landed = reward.py_func(tables.secrecy, tables.r_d, tables.d_l, tables.landing,
                               tables.n_slots, w, Terms.of(w), 1.0, u_next, u_next, e_next,
                               bool(off), t - 1)
    return float(r), bool(landed)


def sample_eave_paths(tables: Tables, n_paths: int, rng: np.random.Generator) -> np.ndarray:
    """(n_paths, N) int32 eave point indices: random walks from the eave start (Sec. IV, D8).

    Draws one uniform per slot transition, ``move = floor(M u)`` for the paper's walk (the
    training kernel instead takes ten moves from the base-5 digits of one uniform, D13; both
    walks are uniform over the moves), the first move whose cumulative probability exceeds u
    for another model (D34). A pursuing eave (D34) has no paths of its own: its moves depend on
    the UAV's (ConfigError).
    """
    n = tables.n_slots
    if tables.eave_follows_uav:
        raise ConfigError("scenario.eave_model: a pursuing eave's path depends on the UAV's, so "
                          "fixed eave paths do not exist (set experiment.eval_every = 0 and "
                          "score exactly)")
    n_m = tables.eave_next.shape[1]
    x = rng.random((n_paths, n - 1))
    if tables.eave_uniform:
        moves = np.minimum((x * n_m).astype(np.int64), n_m - 1)
    else:
        moves = None
    paths = np.empty((n_paths, n), dtype=np.int32)
    paths[:, 0] = tables.eave_start
    for t in range(1, n):
        e = paths[:, t - 1]
        m = moves[:, t - 1] if moves is not None else np.minimum(
            (x[:, t - 1, None] >= tables.eave_cum[0, e]).sum(axis=1), n_m - 1)
        paths[:, t] = tables.eave_next[e, m]
    return paths
