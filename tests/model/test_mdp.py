"""The precomputed MDP of Sec. III: transition tables, Eqs. (16)-(17), eave walks, Eq. (19)."""

import math

import numpy as np
import pytest

from replication.model import mdp
from replication.config import RunConfig
from replication.model.mdp import DOWN, LEFT, RIGHT, STATIC, UP
from replication.learning.train import train

# Sec. IV values; the unreported weights are pinned to round numbers (zeta = 50, eta = 1) so the
# hand arithmetic below stays readable (the calibrated defaults are D3-D4 in paper/deviations.md).
CFG = RunConfig().replace(reward=dict(zeta=50.0, eta=1.0))
TABLES = mdp.build_tables(CFG)
K = 21  # D1: 21 x 21 UAV points
M = 5  # 5 x 5 eave points
ALL_ACTIONS = [STATIC, LEFT, RIGHT, UP, DOWN]
#: action -> displacement [m] (Sec. III-A; left/right = -/+x, up/down = +/-y, see mdp docstring)
STEP_M = {STATIC: (0.0, 0.0), LEFT: (-5.0, 0.0), RIGHT: (5.0, 0.0), UP: (0.0, 5.0),
          DOWN: (0.0, -5.0)}


def uav_point(x, y):
    return TABLES.uav.index(x, y)


# ----------------------------------------------------------------- lattice (D1)
def test_uav_lattice_is_21_by_21_from_minus_50_to_50():
    assert TABLES.uav.n == K
    assert TABLES.n_uav == 441
    np.testing.assert_array_equal(TABLES.uav.coords, np.arange(-50.0, 50.1, 5.0))
    assert TABLES.uav_next.shape == (441, 5)
    assert TABLES.uav_off.shape == (441, 5)


def test_eave_lattice_is_5_by_5_around_origin():
    assert TABLES.eave.n == M
    assert TABLES.n_eave == 25
    np.testing.assert_array_equal(TABLES.eave.coords, [-10.0, -5.0, 0.0, 5.0, 10.0])
    assert TABLES.eave_next.shape == (25, 5)
    assert TABLES.secrecy.shape == (441, 25)


def test_special_indices():
    # u = ix * K + iy with ix = x/5 + 10: start (-30,-30) -> ix = iy = 4 -> 4*21 + 4 = 88
    assert TABLES.start == 88
    # landing (30,30) -> ix = iy = 16 -> 16*21 + 16 = 352
    assert TABLES.landing == 352
    # eave start (-5,-5) -> jx = jy = 1 on the 5-point lattice -> 1*5 + 1 = 6
    assert TABLES.eave_start == 6
    # the GU (origin) is a lattice point (D1): ix = iy = 10 -> 220
    assert uav_point(0.0, 0.0) == 220
    assert TABLES.n_slots == 200


def test_index_coordinates_round_trip():
    for grid in (TABLES.uav, TABLES.eave):
        idx = np.arange(grid.size)
        x, y = grid.xy(idx)
        back = [grid.index(a, b) for a, b in zip(x, y)]
        np.testing.assert_array_equal(back, idx)
        # every point appears exactly once
        assert len(set(zip(x.tolist(), y.tolist()))) == grid.size


def test_index_rejects_points_outside_grid():
    with pytest.raises(ValueError):
        TABLES.uav.index(55.0, 0.0)
    with pytest.raises(ValueError):
        TABLES.eave.index(0.0, -15.0)


def test_small_plane_lattice():
    cfg = RunConfig().replace(scenario=dict(plane_size_m=10.0, uav_start_m=[-5.0, -5.0],
                                            landing_m=[5.0, 5.0], eave_points=1,
                                            eave_start_m=[0.0, 0.0]))
    t = mdp.build_tables(cfg)
    assert t.uav.n == 3 and t.n_eave == 1
    assert (t.start, t.landing) == (0, 8)
    np.testing.assert_array_equal(t.eave_next, [[0, 0, 0, 0, 0]])


# ----------------------------------------------------------------- UAV transitions
CELLS = [(0, 0), (0, 20), (20, 0), (20, 20),  # corners
         (0, 10), (20, 10), (10, 0), (10, 20),  # edge midpoints
         (10, 10), (1, 1), (19, 19), (4, 4)]  # interior (incl. next to the edges and the start)


@pytest.mark.parametrize("action", ALL_ACTIONS)
@pytest.mark.parametrize("ix, iy", CELLS)
def test_uav_transition(ix, iy, action):
    x, y = -50.0 + 5 * ix, -50.0 + 5 * iy
    u = uav_point(x, y)
    dx, dy = STEP_M[action]
    nx_, ny_ = x + dx, y + dy
    leaves = not (-50 <= nx_ <= 50 and -50 <= ny_ <= 50)
    nxt = TABLES.uav_next[u, action]
    assert bool(TABLES.uav_off[u, action]) == leaves
    if leaves:  # boundary move: stays in place, flagged (Sec. III-C)
        assert nxt == u
    else:
        gx, gy = TABLES.uav.xy(nxt)
        assert (float(gx), float(gy)) == (nx_, ny_)


def test_uav_transition_table_whole():
    u = np.arange(TABLES.n_uav)
    x, y = TABLES.uav.xy(u)
    nx_, ny_ = TABLES.uav.xy(TABLES.uav_next)
    step = np.abs(nx_ - x[:, None]) + np.abs(ny_ - y[:, None])
    off = TABLES.uav_off
    # off-plane moves stay, others move exactly one 5 m interval (static: zero)
    assert np.all(TABLES.uav_next[off] == np.broadcast_to(u[:, None], off.shape)[off])
    np.testing.assert_array_equal(step[:, STATIC], 0.0)
    assert np.all(step[:, 1:][~off[:, 1:]] == 5.0)
    assert not off[:, STATIC].any()
    # exactly 21 edge points per side are blocked per direction
    np.testing.assert_array_equal(off.sum(axis=0), [0, K, K, K, K])


# ----------------------------------------------------------------- eave transitions (D8)
@pytest.mark.parametrize("action", ALL_ACTIONS)
@pytest.mark.parametrize("jx, jy", [(0, 0), (0, 4), (4, 0), (4, 4), (0, 2), (4, 2), (2, 0),
                                    (2, 4), (2, 2), (1, 1), (3, 2)])
def test_eave_transition(jx, jy, action):
    x, y = -10.0 + 5 * jx, -10.0 + 5 * jy
    e = TABLES.eave.index(x, y)
    dx, dy = STEP_M[action]
    nx_, ny_ = x + dx, y + dy
    gx, gy = TABLES.eave.xy(TABLES.eave_next[e, action])
    if -10 <= nx_ <= 10 and -10 <= ny_ <= 10:
        assert (float(gx), float(gy)) == (nx_, ny_)
    else:  # D8: a move off the area leaves the eave in place
        assert TABLES.eave_next[e, action] == e


def test_eave_never_leaves_area():
    assert TABLES.eave_next.min() >= 0 and TABLES.eave_next.max() < TABLES.n_eave
    stays = (TABLES.eave_next == np.arange(TABLES.n_eave)[:, None]).sum()
    # 25 static moves + 4 sides x 5 edge points blocked
    assert stays == 25 + 20


# ----------------------------------------------------------------- table contents
def test_tables_reward_terms():
    # r_d = ζ / d_u with ζ = 50: above GU 50/50 = 1; start 50/sqrt(4300)
    assert TABLES.r_d[220] == pytest.approx(1.0, rel=1e-12)
    assert TABLES.r_d[88] == pytest.approx(50 / math.sqrt(4300), rel=1e-12)
    # d_l: start -> landing = sqrt(60² + 60²) = 60 sqrt(2); landing -> 0
    assert TABLES.d_l[88] == pytest.approx(60 * math.sqrt(2), rel=1e-12)
    assert TABLES.d_l[352] == 0.0
    # secrecy table = Eq. (7) at the lattice points (see test_channel): above GU, eave (10,10)
    assert TABLES.secrecy[220, TABLES.eave.index(10, 10)] == pytest.approx(
        math.log2(110700 / 102700), rel=1e-12)
    assert TABLES.secrecy[88, 6] == 0.0
    assert TABLES.secrecy[352, 6] == pytest.approx(0.19412885660512294, rel=1e-11)
    assert TABLES.secrecy.min() == 0.0


# ----------------------------------------------------------------- Eqs. (16)-(17)
@pytest.mark.parametrize("changes, where", [
    ({"scenario": {"tx_power_dbm": 1e6}}, "scenario.tx_power_dbm"),
    ({"scenario": {"noise_dbm": -1e6}}, "scenario.noise_dbm"),
    ({"scenario": {"beta0_db": 1e6}}, "scenario.beta0_db"),
    ({"scenario": {"altitude_m": 1e-200}}, "scenario.altitude_m"),
    ({"reward": {"zeta": 1e308}}, "reward.zeta"),
    ({"reward": {"eta": 1e308}}, "reward.eta"),
    ({"reward": {"r_f": 1e308}}, "reward.r_f"),
    ({"reward": {"r_pen": -1e308}}, "reward.r_pen"),
    ({"learning": {"q0": 1e308}}, "learning.q0"),
    ({"reward": {"zeta": 1e41}}, "reward.zeta"),  # finite in float64, not in float32 steps
])
def test_tables_refuse_values_whose_rewards_are_not_finite(changes, where):
    """Finite but extreme powers, altitudes, reward weights and q0, whose tables or returns are
    not finite or not representable: build_tables raises a ConfigError naming the field (they
    gave NaN / inf results and exit 0)."""
    from replication.errors import ConfigError

    cfg = RunConfig().replace(**changes)
    with pytest.raises(ConfigError) as e:
        mdp.build_tables(cfg)
    assert str(e.value).startswith(where + ":"), str(e.value)


def test_step_reward_interior_move():
    # Slot t = 1: start (-30,-30) moves RIGHT to (-25,-30); eave at (-5,-5).
    # d_u² = 625 + 900 + 2500 = 4025; d_e² = 400 + 625 + 2500 = 3525 < 4025 -> R_sec = 0.
    # r_d = 50 / sqrt(4025); d_l = sqrt(55² + 60²) = sqrt(6625); r_l = -1 * sqrt(6625) / (N - t)
    # with N - t = 200 - 1 = 199 (D6).  r = 0 + 0.788110... - 0.409015... = 0.3790948133722739
    u = TABLES.uav_next[88, RIGHT]
    assert u == uav_point(-25.0, -30.0)
    r, landed = mdp.step_reward(TABLES, CFG, u, 6, False, 1)
    assert not landed
    assert r == pytest.approx(50 / math.sqrt(4025) - math.sqrt(6625) / 199, rel=1e-12)
    assert r == pytest.approx(0.3790948133722739, rel=1e-11)


def test_step_reward_with_secrecy_term():
    # Slot t = 100, arriving above the GU with the eave at (10,10):
    # R_sec = log2(110700/102700); r_d = 50/50 = 1; d_l = 30 sqrt(2); N - t = 100
    # r = 0.108219... + 1 - 0.3 sqrt(2) = 0.6839549717514286
    r, landed = mdp.step_reward(TABLES, CFG, 220, TABLES.eave.index(10, 10), False, 100)
    assert not landed
    assert r == pytest.approx(math.log2(110700 / 102700) + 1 - 0.3 * math.sqrt(2), rel=1e-12)
    assert r == pytest.approx(0.6839549717514286, rel=1e-11)


def test_step_reward_boundary_penalty_d18():
    # Corner (-50,-50) moving LEFT: stays, off. D18: r = R_sec + r_pen + ζ/d_u + r_l.
    # d_u² = 7500, eave (-10,-10): d_e² = 1600 + 1600 + 2500 = 5700 < 7500 -> R_sec = 0;
    # d_l = 80 sqrt(2), slot t = 1 -> / 199.  r = -100 + 50/sqrt(7500) - 80 sqrt(2)/199
    corner = uav_point(-50.0, -50.0)
    assert TABLES.uav_off[corner, LEFT] and TABLES.uav_next[corner, LEFT] == corner
    e = TABLES.eave.index(-10, -10)
    r, landed = mdp.step_reward(TABLES, CFG, corner, e, True, 1)
    assert not landed
    expect = -100 + 50 / math.sqrt(7500) - 80 * math.sqrt(2) / 199
    assert r == pytest.approx(expect, rel=1e-12)
    assert r == pytest.approx(-99.99117779608599, rel=1e-12)
    # same arrival without the flag differs by exactly r_pen
    r0, _ = mdp.step_reward(TABLES, CFG, corner, e, False, 1)
    assert r - r0 == pytest.approx(-100.0, abs=1e-12)


@pytest.mark.parametrize("t", [1, 57, 199])
@pytest.mark.parametrize("e", [0, 6, 12, 24])
def test_step_reward_landing_pays_exactly_r_f_d7(t, e):
    # D7: I = 1 -> r = r_f = 3000, no secrecy, r_d or r_l added (whatever the eave or slot)
    r, landed = mdp.step_reward(TABLES, CFG, TABLES.landing, e, False, t)
    assert landed
    assert r == 3000.0


def test_step_reward_r_l_denominator_d6():
    # r_l = -η d_l / (N - t) (D6). Use ζ = 0, η = 2 and (25,30), d_l = 5, eave at origin
    # (R_sec = 0 since d_e = d_u).  t = 199 -> -2*5/1 = -10; t = 1 -> -10/199; t = 100 -> -0.1
    cfg = CFG.replace(reward=dict(zeta=0.0, eta=2.0))
    t = mdp.build_tables(cfg)
    u = uav_point(25.0, 30.0)
    e0 = t.eave.index(0, 0)
    assert mdp.step_reward(t, cfg, u, e0, False, 199)[0] == pytest.approx(-10.0, rel=1e-12)
    assert mdp.step_reward(t, cfg, u, e0, False, 1)[0] == pytest.approx(-10 / 199, rel=1e-12)
    assert mdp.step_reward(t, cfg, u, e0, False, 100)[0] == pytest.approx(-0.1, rel=1e-12)


# ----------------------------------------------------------------- eave paths
def test_sample_eave_paths_stay_in_area_and_start_at_eave_start():
    rng = np.random.default_rng(12345)
    paths = mdp.sample_eave_paths(TABLES, 2000, rng)
    assert paths.shape == (2000, 200) and paths.dtype == np.int32
    assert np.all(paths[:, 0] == TABLES.eave_start)
    assert paths.min() >= 0 and paths.max() < 25
    x, y = TABLES.eave.xy(paths)
    assert np.all(np.abs(x) <= 10) and np.all(np.abs(y) <= 10)
    # each slot: static or exactly one 5 m step (random walk, D8)
    step = np.abs(np.diff(x, axis=1)) + np.abs(np.diff(y, axis=1))
    assert set(np.unique(step).tolist()) == {0.0, 5.0}
    # the walk visits the whole area
    assert len(np.unique(paths)) == 25


def test_sample_eave_paths_moves_uniform():
    # From the centre all five moves are feasible, each with probability 1/5 (Sec. IV, D8)
    rng = np.random.default_rng(7)
    paths = mdp.sample_eave_paths(TABLES, 20000, rng)
    centre = TABLES.eave.index(0, 0)
    at = paths[:, :-1] == centre
    nxt = paths[:, 1:][at]
    assert at.sum() > 50_000
    freq = np.array([(nxt == TABLES.eave_next[centre, a]).mean() for a in ALL_ACTIONS])
    # binomial sd at n > 5e4 is < 0.002; 0.01 is 5 sd
    np.testing.assert_allclose(freq, 0.2, atol=0.01)


def test_sample_eave_paths_seeded():
    a = mdp.sample_eave_paths(TABLES, 5, np.random.default_rng(3))
    b = mdp.sample_eave_paths(TABLES, 5, np.random.default_rng(3))
    c = mdp.sample_eave_paths(TABLES, 5, np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


# ----------------------------------------------------------------- Eq. (19)
def test_eq19_xi_decay_reaches_xi_f_after_45_percent():
    episodes = 200
    cfg = CFG.replace(learning=dict(episodes=episodes), experiment=dict(eval_every=0))
    xi = train(cfg, chunk_episodes=64).summary["xi"].to_numpy()
    k = np.arange(episodes)
    # ξ of episode k: max(ξ_f, ξ0 - k 2 ξ0 / episodes) = max(0.1, 1 - k/100)
    np.testing.assert_allclose(xi, np.maximum(0.1, 1.0 - k * 2.0 / episodes), rtol=0, atol=1e-12)
    assert xi[0] == 1.0
    # 45 % of 200 = 90 episodes: ξ is above ξ_f before and at ξ_f from episode 90 on
    assert np.all(xi[:90] > 0.1 + 1e-3)
    np.testing.assert_allclose(xi[90:], 0.1, rtol=0, atol=1e-12)
    assert np.all(np.diff(xi) <= 0)


# ----------------------------------------------------------------- the one reward function
WEIGHTS = mdp.Reward(w_sec=3.0, c_rd=0.5, eta=2.0, r_pen=-7.0, r_f=11.0, c_pbs=0.25)


def tables_args(t):
    return t.secrecy, t.r_d, t.d_l, t.landing, t.n_slots


@pytest.mark.parametrize("bits", list(np.ndindex(*(2,) * 6)), ids=str)
def test_reward_jit_equals_python_bit_for_bit(bits):
    """mdp.reward compiled by numba and run by CPython: the same bits for every term choice."""
    terms = mdp.Terms(*(bool(b) for b in bits))
    rng = np.random.default_rng(1)
    for _ in range(200):
        u, un = rng.integers(TABLES.n_uav, size=2)
        un = TABLES.landing if rng.random() < 0.2 else un
        en, s = rng.integers(TABLES.n_eave), rng.integers(TABLES.n_slots - 1)
        off = bool(rng.random() < 0.5)
        a = mdp.reward(*tables_args(TABLES), WEIGHTS, terms, 0.9, u, un, en, off, s)
        b = mdp.reward.py_func(*tables_args(TABLES), WEIGHTS, terms, 0.9, u, un, en, off, s)
        assert a[1] == b[1] and np.float64(a[0]).tobytes() == np.float64(b[0]).tobytes()


def test_reward_terms_by_hand():
    """w_sec R_sec + c_rd ζ/d_u − η d_l/(N − t) + r_pen + c_pbs (γ Φ(u') − Φ(u)); landing: r_f
    (+ w_sec R_sec with land_sec, − c_pbs Φ(u): Φ(s_L) = 0); not terminal: an ordinary point."""
    t, w, reward = TABLES, WEIGHTS, mdp.reward.py_func
    args = tables_args(t)
    u, un, en, s = 88, 220, TABLES.eave.index(10, 10), 99  # slot t = 100, N - t = 100
    every = mdp.Terms(True, True, True, True, True, True)
    r, landed = reward(*args, w, every, 0.9, u, un, en, True, s)
    expect = (3.0 * t.secrecy[un, en] + 0.5 * t.r_d[un] - 2.0 * t.d_l[un] / 100 - 7.0
              + 0.25 * (0.9 * t.r_d[un] - t.r_d[u]))
    assert not landed and r == pytest.approx(expect, rel=1e-14)
    r, landed = reward(*args, w, every, 0.9, u, t.landing, en, False, s)
    assert landed and r == pytest.approx(11.0 + 3.0 * t.secrecy[t.landing, en]
                                         - 0.25 * t.r_d[u], rel=1e-14)
    plain = every._replace(land_sec=False, pbs=False)
    assert reward(*args, w, plain, 0.9, u, t.landing, en, False, s) == (11.0, True)
    r, landed = reward(*args, w, plain._replace(terminal=False), 0.9, u, t.landing, en, False, s)
    assert not landed and r == pytest.approx(3.0 * t.secrecy[t.landing, en]
                                             + 0.5 * t.r_d[t.landing], rel=1e-14)


def test_terms_leave_out_zero_weights_only():
    assert mdp.Terms.of(mdp.Reward.paper(CFG)) == mdp.Terms(True, True, True, False, False, True)
    zero = mdp.Reward(w_sec=1.0, c_rd=0.0, eta=0.0, r_pen=0.0, r_f=0.0, c_pbs=0.0)
    assert mdp.Terms.of(zero, land_sec=True, terminal=False) == mdp.Terms(
        False, False, False, False, True, False)


def test_step_reward_is_the_paper_weighted_reward():
    w = mdp.Reward.paper(CFG)
    assert w == mdp.Reward(w_sec=1.0, c_rd=1.0, eta=1.0, r_pen=-100.0, r_f=3000.0, c_pbs=0.0)
    for un, en, off, t in ((220, 3, False, 5), (0, 24, True, 199), (TABLES.landing, 7, False, 9)):
        r, landed = mdp.step_reward(TABLES, CFG, un, en, off, t)
        assert (r, landed) == mdp.reward(*tables_args(TABLES), w, mdp.Terms.of(w), 0.5, 0, un,
                                         en, off, t - 1)


def test_without_hover_zeroes_only_the_landing_row_and_scores_the_flight_slots():
    """D48's hover = 0 reading: Eq. (8) of the straight line is the mean over N of E[R_sec] in
    the slots before it reaches the landing point (hand-summed from the eave marginals)."""
    from replication.model import optimum
    from replication.model.mdp import without_hover

    t = mdp.build_tables(RunConfig())
    t0 = without_hover(t)
    assert np.all(t0.secrecy[t.landing] == 0.0)
    rows = np.arange(t.n_uav) != t.landing
    assert np.array_equal(t0.secrecy[rows], t.secrecy[rows])
    assert np.any(t.secrecy[t.landing] > 0)  # the original is untouched
    traj = optimum.straight_line(t)[0]
    marg = optimum.eave_marginals(t)
    first = int(np.argmax(traj == t.landing))  # 0-based slot of arrival
    assert first == 24  # 12 + 12 grid steps of 5 m from (-30, -30) m to (30, 30) m: slot 25
    flight = sum(float(t.secrecy[traj[s]] @ marg[s]) for s in range(first)) / t.n_slots
    assert optimum.trajectory_expectation(t0, traj) == pytest.approx(flight, rel=1e-12)
    hover = sum(float(t.secrecy[t.landing] @ marg[s]) for s in range(first, t.n_slots))
    assert optimum.trajectory_expectation(t, traj) == pytest.approx(
        flight + hover / t.n_slots, rel=1e-12)
