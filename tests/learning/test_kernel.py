"""The paper's learner on the one kernel: Eq. (15) by hand, convergence to dynamic programming,
the jitted kernel against its pure-Python twin, determinism, chunking, and the logged episode
buffers."""

import dataclasses

import numpy as np
import pytest

from replication.config import RunConfig
from replication.learning.kernel import Kernels, Params, compiled
from replication.learning.qrow import visit_dtype
from replication.learning.train import (EpisodeChunk, evaluation_paths, initial_state,
                                        paper_learner, rollout, run_chunk, train)
from replication.learning.twin import python_twin
from replication.learning.variant import PAPER
from replication.model import feasibility, mdp
from replication.model.mdp import DOWN, LEFT, RIGHT, STATIC, UP


def twin_of(cfg):
    """The pure-Python twins of the kernels that train ``cfg``'s run."""
    k = compiled(paper_learner(cfg)[0])
    return Kernels(python_twin(k.train), python_twin(k.rollouts))


@pytest.fixture(scope="module")
def small_cfg(small_scenario):
    """``small_cfg(**learning)``: the small scenario (5 x 5 plane, 3 x 3 eave area: landings
    happen within a few episodes), no evaluations during training, 20 evaluation paths."""
    def make(**learning):
        return RunConfig().replace(scenario=small_scenario, learning=learning,
                                   experiment=dict(eval_every=0, eval_paths=20))

    return make


# ===================================================================== Eq. (15) by hand
def line_world(n_slots, start=0):
    """Three UAV points on a line, 0 - 1 - 2 (landing), one static eave point.

    LEFT/RIGHT move along the line, UP/DOWN and moves past the ends leave the plane.
    """
    f, t = False, True
    uav_next = np.array([[0, 0, 1, 0, 0], [1, 0, 2, 1, 1], [2, 1, 2, 2, 2]], np.int32)
    uav_off = np.array([[f, t, f, t, t], [f, f, f, t, t], [f, f, t, t, t]])
    steps = np.array([2, 1, 0], np.int32)
    return mdp.Tables(
        uav_next=uav_next, uav_off=uav_off, eave_next=np.zeros((1, 5), np.int32),
        secrecy=np.array([[0.5], [1.5], [9.0]]), r_d=np.array([0.25, 0.5, 0.0]),
        d_l=np.array([6.0, 3.0, 0.0]), steps_to_landing=steps,
        allowed_bits=feasibility.allowed_bits(uav_next, uav_off, steps),
        start=start, landing=2, eave_start=0, n_slots=n_slots,
        uav=mdp.Grid(3, 1.0), eave=mdp.Grid(1, 1.0))


def line_params(alpha=0.5, gamma=0.5, eta=1.0, r_pen=-10.0, r_f=100.0, xi_step=0.25):
    return Params(reward=mdp.Reward(w_sec=1.0, c_rd=1.0, eta=eta, r_pen=r_pen, r_f=r_f,
                                    c_pbs=0.0),
                  gamma=gamma, alpha=alpha, alpha_tab=np.full(1, alpha), xi_step=xi_step,
                  xi_mult=1.0, xi_f=0.0)


def run_line(python, w, q, xi=0.0, seed=0, **params):
    par = line_params(**params)
    st = PAPER.replace(time_aware=q.shape[0] > 1).structure(par, record=True)
    fn = python_twin(compiled(st).train) if python else compiled(st).train
    buf = EpisodeChunk.allocate(1, w.n_slots)
    nv = np.zeros((1, 1, 1, 1), visit_dtype(par.alpha_tab))  # drive's placeholder
    xi_out = fn(q, nv, w, par, np.random.default_rng(seed), xi, 1, buf.kernel_out())
    return xi_out, buf


BOTH = pytest.mark.parametrize("fn", [False, True], ids=["jit", "python"])


@BOTH
def test_eq15_by_hand_no_landing(fn):
    """α = γ = 1/2, ξ = 0 (greedy, unique maxima so no tie draws), N = 4 slots (3 decisions).

    slot 1 -> 2: at 0, greedy RIGHT (Q = 2) to point 1.
        r = R_sec[1] + ζ/d_u[1] - η d_l[1]/(N - 1) = 1.5 + 0.5 - 3/3 = 1.0
        target = 1.0 + ½ max Q(1, ·) = 1.0 + ½·3 = 2.5;  Q(0, R) = 2 + ½ (2.5 - 2) = 2.25
    slot 2 -> 3: at 1, greedy STATIC (Q = 3).
        r = 1.5 + 0.5 - 3/2 = 0.5;  target = 0.5 + ½·3 = 2.0;  Q(1, S) = 3 + ½ (2 - 3) = 2.5
    slot 3 -> 4: at 1, STATIC (2.5 still the max).   r = 2 - 3/1 = -1.0
        target = -1 + ½·2.5 = 0.25 (the time-out bootstraps, D11); Q(1, S) = 2.5 + ½(0.25-2.5)
        = 1.375
    Return 1 + 0.5 - 1 = 0.5; Eq. (8): (0.5 + 1.5 + 1.5 + 1.5)/4 = 1.25.
    """
    w = line_world(4)
    q = np.zeros((1, 3, 1, 5))
    q[0, 0, 0] = [1, 0, 2, 0, 0]
    q[0, 1, 0] = [3, 0, 1, 0, 0]
    xi_out, b = run_line(fn, w, q)
    expect = np.zeros((1, 3, 1, 5))
    expect[0, 0, 0] = [1, 0, 2.25, 0, 0]
    expect[0, 1, 0] = [1.375, 0, 1, 0, 0]
    np.testing.assert_array_equal(q, expect)
    np.testing.assert_array_equal(b.uav[0], [0, 1, 1, 1])
    np.testing.assert_array_equal(b.action[0], [RIGHT, STATIC, STATIC, -1])
    np.testing.assert_array_equal(b.reward[0], [0.0, 1.0, 0.5, -1.0])
    np.testing.assert_array_equal(b.secrecy_rate[0], [0.5, 1.5, 1.5, 1.5])
    assert b.episode_return[0] == 0.5 and b.avg_secrecy_rate[0] == 1.25
    assert b.n_decisions[0] == 3 and not b.landed[0] and b.landing_slot[0] == 0
    assert b.xi[0] == 0.0 and xi_out == 0.0  # ξ logged before the decay; max(ξ_f, 0 - ¼) = 0


@BOTH
def test_eq15_by_hand_landing(fn):
    """As above but Q(1, ·) favours RIGHT (5), which lands.

    slot 1 -> 2: r = 1.0, target = 1 + ½·5 = 3.5, Q(0, R) = 2 + ½ (3.5 - 2) = 2.75
    slot 2 -> 3: lands: r = r_f = 100 (D7), target = 100 (no bootstrap, D9),
        Q(1, R) = 5 + ½ (100 - 5) = 52.5; landing slot 3
    slot 3 -> 4: hover at the landing point (D9): action -1, reward 0, R_sec = 9.
    Return 101; Eq. (8): (0.5 + 1.5 + 9 + 9)/4 = 5. Q(s_L, ·) = 40 is ignored by the target.
    """
    w = line_world(4)
    q = np.zeros((1, 3, 1, 5))
    q[0, 0, 0] = [1, 0, 2, 0, 0]
    q[0, 1, 0] = [0, 0, 5, 0, 0]
    q[0, 2, 0] = [40, 0, 0, 0, 0]  # Q at s_L (never updated) must not enter the target
    _, b = run_line(fn, w, q)
    assert q[0, 0, 0, RIGHT] == 2.75 and q[0, 1, 0, RIGHT] == 52.5
    np.testing.assert_array_equal(q[0, 2], [[40, 0, 0, 0, 0]])  # s_L is never updated
    np.testing.assert_array_equal(b.uav[0], [0, 1, 2, 2])
    np.testing.assert_array_equal(b.action[0], [RIGHT, RIGHT, -1, -1])
    np.testing.assert_array_equal(b.reward[0], [0.0, 1.0, 100.0, 0.0])
    np.testing.assert_array_equal(b.secrecy_rate[0], [0.5, 1.5, 9.0, 9.0])
    assert b.episode_return[0] == 101.0 and b.avg_secrecy_rate[0] == 5.0
    assert b.n_decisions[0] == 2 and b.landed[0] and b.landing_slot[0] == 3


@BOTH
def test_eq15_by_hand_boundary_penalty(fn):
    """N = 2 (one decision). At 0, greedy LEFT (Q = 1) leaves the line: stays at 0, r_pen.

    r = R_sec[0] + r_pen + ζ/d_u[0] - η d_l[0]/(N - 1) = 0.5 - 10 + 0.25 - 6/1 = -15.25 (D18)
    target = -15.25 + ½ max Q(0, ·) = -15.25 + ½·1 = -14.75
    Q(0, L) = 1 + ½ (-14.75 - 1) = -6.875
    """
    w = line_world(2)
    q = np.zeros((1, 3, 1, 5))
    q[0, 0, 0, LEFT] = 1.0
    _, b = run_line(fn, w, q)
    assert q[0, 0, 0, LEFT] == -6.875
    assert np.count_nonzero(q) == 1
    np.testing.assert_array_equal(b.uav[0], [0, 0])
    np.testing.assert_array_equal(b.reward[0], [0.0, -15.25])
    assert b.episode_return[0] == -15.25


@BOTH
def test_eq15_by_hand_time_aware_last_slot_is_terminal(fn):
    """Time-aware Q (D10), N = 3: Q has one layer per decision slot, shape (2, U, E, 5).

    slot 1: at 0, RIGHT (Q_1 = 1): r = 1.5 + 0.5 - 3/2 = 0.5,
        target = 0.5 + ½ max Q_2(1, ·) = 0.5 + ½·3 = 2.0, Q_1(0, R) = 1 + ½ (2 - 1) = 1.5
    slot 2 (last decision): at 1, STATIC (Q_2 = 3): r = 2 - 3/1 = -1,
        target = -1 (slot N has no decision: no bootstrap, D11), Q_2(1, S) = 3 + ½(-1 - 3) = 1
    """
    w = line_world(3)
    q = np.zeros((2, 3, 1, 5))
    q[0, 0, 0, RIGHT] = 1.0
    q[1, 1, 0, STATIC] = 3.0
    _, b = run_line(fn, w, q)
    assert q[0, 0, 0, RIGHT] == 1.5
    assert q[1, 1, 0, STATIC] == 1.0
    assert np.count_nonzero(q) == 2
    np.testing.assert_array_equal(b.reward[0], [0.0, 0.5, -1.0])


@BOTH
@pytest.mark.parametrize("xi", [1.0, 0.5])
@pytest.mark.parametrize("seed", range(5))
def test_exploration_actions_match_uniform_draws(fn, seed, xi):
    """Eq. (18), D13: a decision explores iff its uniform x < ξ, with action floor(5 x / ξ);
    otherwise it takes the greedy action (here STATIC, the unique maximum, so no tie draw).
    With 3 decisions the stream is [eave digits (10 moves), x1, x2, x3]."""
    w = line_world(4)
    u = np.random.default_rng(seed).random(4)
    q = np.zeros((1, 3, 1, 5))
    q[..., STATIC] = 1e6  # stays the unique maximum through the updates below
    _, b = run_line(fn, w, q, xi=xi, seed=seed)
    pos = 0
    for s in range(3):
        if pos == w.landing:
            assert b.action[0, s] == -1
            continue
        x = u[1 + s]
        a = int(5 * x / xi) if x < xi else STATIC
        assert b.action[0, s] == a
        pos = w.uav_next[pos, a]
        assert b.uav[0, s + 1] == pos


def test_tie_breaking_uniform_d12():
    """D12: with all Q equal and ξ = 0, training picks the greedy action uniformly among ties.
    One decision per episode from point 1 of a 2-slot line world."""
    w = line_world(2, start=1)
    counts = np.zeros(5, int)
    rng = np.random.default_rng(5)
    par = line_params(xi_step=0.0)
    fn = compiled(PAPER.structure(par, record=True)).train
    nv = np.zeros((1, 1, 1, 1), visit_dtype(par.alpha_tab))  # drive's placeholder
    for _ in range(4000):
        buf = EpisodeChunk.allocate(1, 2)
        fn(np.zeros((1, 3, 1, 5)), nv, w, par, rng, 0.0, 1, buf.kernel_out())
        counts[buf.action[0, 0]] += 1
    # each of the five with probability 1/5: sd = sqrt(4000 * 0.16) = 25
    np.testing.assert_allclose(counts, 800, atol=125)


# ===================================================================== dynamic programming
#: 5 x 5 plane at low altitude (r_d = ζ/d_u varies from 1 to 1/3), static eave at the GU (E = 1,
#: so the MDP is deterministic; R_sec = 0 since d_e = d_u). With r_f = 10 the optimal policy
#: lands from the right-hand cells and hovers above the GU from the others.
DP_SCENARIO = dict(plane_size_m=20.0, altitude_m=5.0, uav_start_m=[-10.0, -10.0],
                   landing_m=[10.0, 5.0], eave_points=1, eave_start_m=[0.0, 0.0],
                   flight_time_s=30.0)


def dp_cfg(eta, time_aware, episodes, alpha=0.5):
    # ξ0 = ξ_f = 1: uniformly random behaviour; Q-learning is off-policy, so it still learns Q*.
    return RunConfig().replace(
        scenario=DP_SCENARIO, reward=dict(zeta=5.0, eta=eta, r_f=10.0),
        learning=dict(alpha=alpha, gamma=0.9, q0=0.0, xi0=1.0, xi_f=1.0, episodes=episodes,
                      time_aware=time_aware),
        experiment=dict(eval_every=0))


def value_iteration(cfg, t):
    """Q*(u, a) of the time-free MDP with η = 0 (stationary): rewards depend on (u', off) only.

    Q*(u, a) = r_f                                   if u' = landing (D7, terminal D9)
             = ζ/d_u[u'] + R_sec[u', e0] + r_pen·off + γ max_a' Q*(u', a')  otherwise
    """
    assert cfg.reward.eta == 0.0 and t.n_eave == 1
    g = cfg.learning.gamma
    nxt = t.uav_next
    r = t.secrecy[nxt, 0] + t.r_d[nxt] + cfg.reward.r_pen * t.uav_off
    land = nxt == t.landing
    q = np.zeros((t.n_uav, 5))
    for _ in range(10_000):
        new = np.where(land, cfg.reward.r_f, r + g * q.max(axis=1)[nxt])
        if np.max(np.abs(new - q)) < 1e-14:
            break
        q = new
    else:  # pragma: no cover
        raise AssertionError("value iteration did not converge")
    return new


def backward_induction(cfg, t):
    """Q*_s(u, a), s = 0..N-2 (array slot; paper slot t = s + 1), of the finite-horizon MDP of
    the time-aware learner (D10), r_l = -η d_l[u'] / (N - t) (D6), no bootstrap past slot N."""
    n = t.n_slots
    g, eta = cfg.learning.gamma, cfg.reward.eta
    nxt = t.uav_next
    land = nxt == t.landing
    q = np.zeros((n - 1, t.n_uav, 5))
    v_next = np.zeros(t.n_uav)
    for s in range(n - 2, -1, -1):
        r = (t.secrecy[nxt, 0] + t.r_d[nxt] - eta * t.d_l[nxt] / (n - 1 - s)
             + cfg.reward.r_pen * t.uav_off)
        q[s] = np.where(land, cfg.reward.r_f, r + g * v_next[nxt])
        v_next = q[s].max(axis=1)
    return q


def test_value_iteration_setup_has_a_mixed_policy():
    cfg = dp_cfg(0.0, False, 1)
    t = mdp.build_tables(cfg)
    qs = value_iteration(cfg, t)
    pol = qs.argmax(axis=1)
    gu = t.uav.index(0, 0)
    assert pol[gu] == STATIC  # hovers above the GU
    assert pol[t.uav.index(10, 0)] == UP  # lands from just below the landing point
    assert pol[t.uav.index(10, 10)] == DOWN  # and from just above
    assert pol[t.uav.index(-10, 0)] == RIGHT  # heads for the GU from the left edge


def test_q_learning_converges_to_value_iteration():
    cfg = dp_cfg(0.0, False, 4000)
    t = mdp.build_tables(cfg)
    qs = value_iteration(cfg, t)
    visits = np.zeros((t.n_uav, 5), np.int64)

    def count(chunk, state):
        m = chunk.action >= 0
        np.add.at(visits, (chunk.uav[m], chunk.action[m]), 1)

    res = train(cfg, chunk_episodes=500, on_chunk=count)
    q = res.q[0, :, 0, :]
    live = np.arange(t.n_uav) != t.landing  # s_L has no decisions
    assert visits[live].min() > 50  # every state-action pair was tried, many times
    assert visits[t.landing].sum() == 0
    np.testing.assert_allclose(q[live], qs[live], rtol=0, atol=1e-9)
    # the greedy policy (14) of the learned Q is optimal under Q* in every live state ...
    greedy = q.argmax(axis=1)
    best = qs.max(axis=1)
    np.testing.assert_allclose(qs[np.arange(t.n_uav), greedy][live], best[live], atol=1e-9)
    # ... and equals the argmax of Q* wherever that is unique by a clear margin
    srt = np.sort(qs, axis=1)
    clear = live & (srt[:, -1] - srt[:, -2] > 1e-3)
    assert clear.sum() >= 15
    np.testing.assert_array_equal(greedy[clear], qs.argmax(axis=1)[clear])


def test_time_aware_q_learning_converges_to_backward_induction():
    # η = 1 makes r_l depend on the slot: the time-aware learner (D10) is exactly the
    # finite-horizon MDP, solved here by backward induction.
    cfg = dp_cfg(1.0, True, 20000, alpha=1.0)
    t = mdp.build_tables(cfg)
    qs = backward_induction(cfg, t)
    n = t.n_slots
    visits = np.zeros((n - 1, t.n_uav, 5), np.int64)
    slot = np.broadcast_to(np.arange(n), (1, n))

    def count(chunk, state):
        m = chunk.action >= 0
        np.add.at(visits, (np.broadcast_to(slot, m.shape)[m], chunk.uav[m], chunk.action[m]), 1)

    res = train(cfg, chunk_episodes=5000, on_chunk=count)
    q = res.q[:, :, 0, :]
    assert q.shape == (n - 1, t.n_uav, 5)
    # (slot s, point u) is reachable iff u is within s grid moves of the start (u != landing)
    x, y = t.uav.xy(np.arange(t.n_uav))
    sx, sy = t.uav.xy(t.start)
    moves = np.rint((np.abs(x - sx) + np.abs(y - sy)) / 5.0).astype(int)
    reach = (moves[None, :] <= np.arange(n - 1)[:, None]) & (np.arange(t.n_uav) != t.landing)
    reach = np.broadcast_to(reach[:, :, None], visits.shape)
    assert not np.any(visits[~reach])
    # α = 1 in a deterministic MDP: an entry is exact once visited after its successors were
    seen = visits >= 5
    assert seen.sum() >= 0.95 * reach.sum()
    np.testing.assert_allclose(q[seen], qs[seen], rtol=0, atol=1e-9)
    never = visits == 0
    np.testing.assert_array_equal(q[never], 0.0)  # untouched entries keep q0
    # the greedy time-aware policy from the start lands exactly as the optimal one does
    paths = np.zeros((1, n), np.int32)
    ro = rollout(cfg, t, res.q, paths)
    u = t.start
    for s in range(n - 1):
        if u == t.landing:
            break
        a = int(qs[s, u].argmax())
        assert ro.action[0, s] == a
        u = t.uav_next[u, a]


# ===================================================================== kernel == python twin
def assert_chunks_identical(a, b):
    for f in dataclasses.fields(EpisodeChunk):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, f.name
            assert x.tobytes() == y.tobytes(), f"{f.name} differs"
        else:
            assert x == y, f.name


def train_with(kernels, cfg, n):
    tables = mdp.build_tables(cfg)
    state = initial_state(cfg, tables)
    out = run_chunk(cfg, tables, state, n, kernels=kernels)
    return state, out


TWIN_CASES = [
    # (scenario, learning, episodes): ξ decays within the run so ties, greedy and exploration
    # all occur
    pytest.param("sec-iv", dict(episodes=40, q0=0.0), 40, id="sec-iv-q0=0"),
    pytest.param("sec-iv", dict(episodes=20, q0=2.0, time_aware=True), 20,
                 id="sec-iv-time-aware"),
    pytest.param("small", dict(episodes=60, q0=1.0), 200, id="small-q0=1"),
    pytest.param("small", dict(episodes=60, time_aware=True, alpha=0.9), 200,
                 id="small-time-aware"),
]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("scenario, learning, n", TWIN_CASES)
def test_kernel_equals_python_twin(scenario, learning, n, seed, small_cfg):
    cfg = small_cfg(**learning) if scenario == "small" else RunConfig().replace(learning=learning)
    cfg = cfg.replace(experiment=dict(seed=seed))
    s_jit, c_jit = train_with(None, cfg, n)
    s_py, c_py = train_with(twin_of(cfg), cfg, n)
    assert s_jit.q.tobytes() == s_py.q.tobytes()
    assert s_jit.xi == s_py.xi
    assert s_jit.rng.bit_generator.state == s_py.rng.bit_generator.state
    assert_chunks_identical(c_jit, c_py)
    # the case exercised something: Q moved away from q0 and some decisions were taken
    assert np.any(s_jit.q != cfg.learning.q0) and c_jit.n_decisions.sum() > 0


def test_twin_cases_cover_landing_and_no_landing(small_cfg):
    _, c = train_with(None, small_cfg(episodes=60, q0=1.0), 200)
    assert 0 < c.landed.sum() < len(c)


@pytest.mark.parametrize("time_aware", [False, True])
def test_greedy_rollouts_equal_python_twin(time_aware, small_cfg):
    cfg = small_cfg(episodes=3000, time_aware=time_aware).replace(
        experiment=dict(eval_paths=25, seed=4))
    t = mdp.build_tables(cfg)
    q = train(cfg).q
    paths = evaluation_paths(cfg, t)
    a = rollout(cfg, t, q, paths)
    b = rollout(cfg, t, q, paths, fn=twin_of(cfg).rollouts)
    for name in a._fields:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), name
    assert a.landed.any()


def test_greedy_rollouts_with_untrained_q_stay_put(small_cfg):
    # D12: all-equal Q -> greedy picks the lowest index, STATIC, forever; never lands
    cfg = small_cfg(episodes=10)
    t = mdp.build_tables(cfg)
    paths = evaluation_paths(cfg, t)
    ro = rollout(cfg, t, np.zeros((1, t.n_uav, t.n_eave, 5)), paths)
    assert np.all(ro.uav == t.start)
    assert np.all(ro.action[:, :-1] == STATIC) and np.all(ro.action[:, -1] == -1)
    assert not ro.landed.any() and np.all(ro.landing_slot == 0)


def test_rollout_rejects_wrong_path_length(small_cfg):
    cfg = small_cfg(episodes=10)
    t = mdp.build_tables(cfg)
    with pytest.raises(ValueError):
        rollout(cfg, t, np.zeros((1, t.n_uav, t.n_eave, 5)), np.zeros((2, 5), np.int32))


# ===================================================================== determinism, chunking
def summary_and_q(cfg, **kw):
    res = train(cfg, **kw)
    return res.summary, res.q, res.evaluations


def test_same_seed_identical_different_seed_differs(small_cfg):
    cfg = small_cfg(episodes=300).replace(experiment=dict(seed=9, eval_every=100))
    s1, q1, e1 = summary_and_q(cfg)
    s2, q2, e2 = summary_and_q(cfg)
    assert s1.equals(s2)
    assert q1.tobytes() == q2.tobytes()
    assert [ep for ep, _ in e1] == [100, 200, 300]
    for (_, r1), (_, r2) in zip(e1, e2):
        assert (r1.uav.tobytes() == r2.uav.tobytes()
                and r1.episode_return.tobytes() == r2.episode_return.tobytes())
    s3, q3, _ = summary_and_q(cfg.replace(experiment=dict(seed=10)))
    assert not np.array_equal(q1, q3)
    assert not s1["episode_return"].equals(s3["episode_return"])


def collect(cfg, chunk_episodes):
    parts = []

    def keep(chunk, state):
        parts.append({f.name: np.copy(getattr(chunk, f.name)) for f in dataclasses.fields(chunk)
                      if isinstance(getattr(chunk, f.name), np.ndarray)})

    res = train(cfg, chunk_episodes=chunk_episodes, on_chunk=keep)
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return res, cat


@pytest.mark.parametrize("time_aware", [False, True])
def test_chunking_independence(time_aware, small_cfg):
    cfg = small_cfg(episodes=250, time_aware=time_aware).replace(experiment=dict(eval_every=50))
    r7, a7 = collect(cfg, 7)
    r1000, a1000 = collect(cfg, 1000)
    assert r7.q.tobytes() == r1000.q.tobytes()
    assert r7.summary.equals(r1000.summary)
    for k in a7:
        assert a7[k].tobytes() == a1000[k].tobytes(), k
    assert len(r7.evaluations) == len(r1000.evaluations) == 5
    for (e1, x), (e2, y) in zip(r7.evaluations, r1000.evaluations):
        assert e1 == e2 and x.uav.tobytes() == y.uav.tobytes()


def test_resume_from_state_equals_straight_run(small_cfg):
    cfg = small_cfg(episodes=200)
    straight = train(cfg)
    t = mdp.build_tables(cfg)
    state = initial_state(cfg, t)
    run_chunk(cfg, t, state, 90)
    resumed = train(cfg, state=state)
    assert resumed.q.tobytes() == straight.q.tobytes()
    tail = straight.summary.iloc[90:].reset_index(drop=True)
    assert resumed.summary.equals(tail)


# ===================================================================== logged buffers
@pytest.fixture(scope="module", params=["sec-iv", "small", "small-time-aware"])
def logged(request, small_cfg):
    if request.param == "sec-iv":
        cfg = RunConfig().replace(learning=dict(episodes=3000), experiment=dict(eval_every=0))
    elif request.param == "small":
        cfg = small_cfg(episodes=1500)
    else:
        cfg = small_cfg(episodes=1500, time_aware=True)
    res, a = collect(cfg, 512)
    return cfg, mdp.build_tables(cfg), res, a


def test_buffers_start_and_shapes(logged):
    cfg, t, res, a = logged
    n = t.n_slots
    assert a["uav"].shape == (cfg.learning.episodes, n)
    assert np.all(a["uav"][:, 0] == t.start) and np.all(a["eave"][:, 0] == t.eave_start)
    assert np.all(a["reward"][:, 0] == 0) and np.all(a["action"][:, -1] == -1)
    assert a["landed"].any()  # the checks below cover landed episodes


def test_buffers_secrecy_and_average(logged):
    cfg, t, res, a = logged
    sec = a["secrecy_rate"]
    np.testing.assert_array_equal(sec, t.secrecy[a["uav"], a["eave"]].astype(np.float32))
    # Eq. (8) over all N slots (D9); the logged row is float32, the average float64
    np.testing.assert_allclose(a["avg_secrecy_rate"], sec.astype(np.float64).mean(axis=1),
                               rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(a["avg_secrecy_rate"], t.secrecy[a["uav"], a["eave"]].mean(axis=1),
                               rtol=1e-12, atol=1e-14)


def test_buffers_rewards_sum_to_return(logged):
    cfg, t, res, a = logged
    np.testing.assert_allclose(a["reward"].astype(np.float64).sum(axis=1), a["episode_return"],
                               rtol=1e-5, atol=1e-3)
    assert np.array_equal(a["episode_return"], res.summary["episode_return"].to_numpy())


def test_buffers_steps_and_landing(logged):
    cfg, t, res, a = logged
    n = t.n_slots
    act, uav, landed, ls = a["action"], a["uav"], a["landed"], a["landing_slot"].astype(int)
    np.testing.assert_array_equal(a["n_decisions"], (act != -1).sum(axis=1))
    assert res.n_decisions == int(a["n_decisions"].sum())
    np.testing.assert_array_equal(landed, ls > 0)
    # not landed: N - 1 decisions, never at the landing point
    assert np.all(a["n_decisions"][~landed] == n - 1)
    assert not np.any(uav[~landed] == t.landing)
    s = np.arange(n)[None, :]
    idx = ls[landed, None] - 1  # array position of the landing slot
    # landed: decisions in slots 1 .. landing_slot-1, then hover at the landing point (D9)
    np.testing.assert_array_equal(a["n_decisions"][landed], ls[landed] - 1)
    at = uav[landed]
    assert np.all((at == t.landing) == (s >= idx))
    assert np.all((act[landed] == -1) == (s >= idx))
    rew = a["reward"][landed]
    np.testing.assert_array_equal(rew[s == idx], cfg.reward.r_f)  # r_f once (D7)
    assert np.all(rew[s > idx] == 0.0)
    # D9: the eave keeps walking while the UAV hovers (it moves with probability >= 2/5 from
    # any point of its area, 4/5 from interior points)
    ev = a["eave"][landed]
    hover = (s[:, 1:] > idx)
    moved = (ev[:, 1:] != ev[:, :-1])[hover]
    assert hover.sum() > 1000 and moved.mean() > 0.4


def test_buffers_moves_follow_tables(logged):
    cfg, t, res, a = logged
    uav, eave, act = a["uav"].astype(int), a["eave"].astype(int), a["action"].astype(int)
    dec = act[:, :-1] >= 0
    np.testing.assert_array_equal(t.uav_next[uav[:, :-1], np.maximum(act[:, :-1], 0)][dec],
                                  uav[:, 1:][dec])
    # eave: one of its five moves every slot, including hover slots (D8, D9)
    cand = t.eave_next[eave[:, :-1]]  # (n_ep, N-1, 5)
    assert np.all((cand == eave[:, 1:, None]).any(axis=2))


def test_buffers_rewards_equal_step_reward(logged):
    cfg, t, res, a = logged
    uav, eave, act = a["uav"].astype(int), a["eave"].astype(int), a["action"].astype(int)
    rng = np.random.default_rng(0)
    ep, s = np.nonzero(act[:, :-1] >= 0)
    pick = rng.choice(len(ep), size=min(3000, len(ep)), replace=False)
    n_off = 0
    for i in pick:
        e, k = ep[i], s[i]
        off = bool(t.uav_off[uav[e, k], act[e, k]])
        n_off += off
        r, landed = mdp.step_reward(t, cfg, uav[e, k + 1], eave[e, k + 1], off, k + 1)
        assert a["reward"][e, k + 1] == np.float32(r)  # the one reward function
        assert landed == (uav[e, k + 1] == t.landing)
    assert n_off > 0  # boundary penalties (D18) were among the checked steps


def test_rollout_buffers_consistent(small_cfg):
    cfg = small_cfg(episodes=2000).replace(experiment=dict(eval_paths=30, seed=3))
    t = mdp.build_tables(cfg)
    q = train(cfg).q
    paths = evaluation_paths(cfg, t)
    ro = rollout(cfg, t, q, paths)
    np.testing.assert_array_equal(ro.eave, paths)
    np.testing.assert_array_equal(ro.secrecy_rate, t.secrecy[ro.uav, ro.eave].astype(np.float32))
    np.testing.assert_allclose(ro.avg_secrecy_rate, t.secrecy[ro.uav, ro.eave].mean(axis=1),
                               rtol=1e-12)
    np.testing.assert_allclose(ro.reward.astype(np.float64).sum(axis=1), ro.episode_return, rtol=1e-5,
                               atol=1e-3)
    assert np.all(ro.uav[:, 0] == t.start)
    # deterministic given the eave path: the greedy action is the lowest-index argmax (D12)
    for p in range(len(paths)):
        for k in range(t.n_slots - 1):
            u = ro.uav[p, k]
            if u == t.landing:
                assert ro.action[p, k] == -1 and ro.reward[p, k + 1] == 0
                continue
            assert ro.action[p, k] == int(np.argmax(q[0, u, paths[p, k]]))
    assert ro.landed.any()
    np.testing.assert_array_equal(ro.landed, ro.landing_slot > 0)
    for p in np.nonzero(ro.landed)[0]:
        k = ro.landing_slot[p] - 1  # array position of the landing slot
        assert ro.uav[p, k] == t.landing and ro.uav[p, k - 1] != t.landing
        assert ro.reward[p, k] == cfg.reward.r_f
    assert not np.any(ro.uav[~ro.landed] == t.landing)


def test_kernel_names_carry_the_digest_of_the_inlined_model_source():
    """numba checks only kernel.py's timestamp for its cache: the kernels' names include the
    digest of model/mdp.py, model/feasibility.py, learning/qrow.py and learning/pcg.py (whose
    helpers they inline), so an edit of those files compiles new kernels instead of loading
    stale ones."""
    import hashlib
    from pathlib import Path

    import replication.learning.pcg as pcg
    import replication.learning.qrow as qrow
    import replication.model.feasibility as feas
    import replication.model.mdp as mdp_mod
    from replication.learning import kernel as kern

    h = hashlib.sha256()
    for mod in (mdp_mod, feas, qrow, pcg):
        h.update(Path(mod.__file__).read_bytes())
    assert kern._INLINED == h.hexdigest()[:10]
    st = PAPER.structure(PAPER.params(RunConfig(), 10))
    assert kern._tag(st).endswith("_" + h.hexdigest()[:10])


def test_train_summary_is_every_chunks_summary(small_config):
    """train()'s summary: the chunks' summaries one after the other (its columns are copied per
    chunk, then joined once), with their dtypes and a fresh index."""
    import pandas as pd
    from replication.learning.train import train
    cfg = small_config(2_500, experiment={"eval_every": 0})
    chunks = []
    res = train(cfg, chunk_episodes=700, on_chunk=lambda c, _: chunks.append(c.summary()))
    pd.testing.assert_frame_equal(res.summary, pd.concat(chunks, ignore_index=True))
    assert list(res.summary["episode"]) == list(range(2_500))
