"""Baselines and exact optima of problem (9): brute force on tiny grids, hand checks, dominance
on common eave paths, constraints (9a)-(9c), the comparison table and its CLI."""

import itertools
import json
import math

import matplotlib.pyplot as plt
import numpy as np
import pytest

from replication.model import optimum as B
from replication.model import channel
from replication.learning import learners as L
from replication.analysis import comparison as C
from replication.cli import main
from replication.config import RunConfig
from replication.model.mdp import build_tables, sample_eave_paths
from replication.learning.train import rollout, train

CFG = RunConfig()  # Sec. IV
TABLES = build_tables(CFG)
N = TABLES.n_slots
PATHS = sample_eave_paths(TABLES, 300, np.random.default_rng(12345))


def tiny(flight_time_s=5.0, landing=(0.0, 0.0)):
    """3 x 3 UAV points (-5, 0, 5 m), 2 x 2 eave points (+-2.5 m), N = flight_time_s slots."""
    return RunConfig().replace(scenario={
        "plane_size_m": 10.0, "uav_start_m": [-5.0, -5.0], "landing_m": list(landing),
        "eave_points": 2, "eave_start_m": [-2.5, -2.5], "flight_time_s": flight_time_s})


def random_secrecy(tables, seed):
    """The tiny tables with an arbitrary R_sec table (the physical one is nearly flat there)."""
    rng = np.random.default_rng(seed)
    return tables._replace(secrecy=rng.random(tables.secrecy.shape))


def tiny_tables(seed, **kw):
    t = build_tables(tiny(**kw))
    return t if seed is None else random_secrecy(t, seed)


def all_eave_paths(t):
    """Every eave move sequence (5^(N-1), equally likely) as (paths, N)."""
    out = []
    for moves in itertools.product(range(5), repeat=t.n_slots - 1):
        e = [t.eave_start]
        for m in moves:
            e.append(int(t.eave_next[e[-1], m]))
        out.append(e)
    return np.array(out)


def fly(t, actions, absorbing=True):
    """Trajectory (N,) of an action sequence; the landing point holds the UAV if absorbing."""
    u = [t.start]
    for a in actions:
        here = u[-1]
        u.append(here if absorbing and here == t.landing else int(t.uav_next[here, a]))
    return np.array(u)


def all_trajectories(t, absorbing=True):
    """Every distinct trajectory (9a), (9c) that satisfies (9b)."""
    seen = {tuple(fly(t, acts, absorbing)) for acts in
            itertools.product(range(5), repeat=t.n_slots - 1)}
    return np.array(sorted(s for s in seen if s[-1] == t.landing))


# ----------------------------------------------------------------------------- eave model
def test_stationary_distribution_is_uniform_and_invariant():
    pi = B.stationary_distribution(TABLES)
    p = B.eave_transition(TABLES)
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(pi @ p, pi, atol=1e-14)
    np.testing.assert_allclose(pi, 1.0 / 25, atol=1e-12)  # symmetric walk (D8)
    marg = B.eave_marginals(TABLES)
    assert marg[0, TABLES.eave_start] == 1.0
    np.testing.assert_allclose(marg.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(marg[-1], pi, atol=1e-6)


# ----------------------------------------------------------------------------- brute force
@pytest.mark.parametrize("absorbing", [True, False])
@pytest.mark.parametrize("seed", [None, 1, 2])
def test_clairvoyant_matches_enumeration_of_all_action_sequences(seed, absorbing):
    t = tiny_tables(seed, flight_time_s=6.0)
    paths = sample_eave_paths(t, 5, np.random.default_rng(7))
    traj, value = B.clairvoyant_optimum(t, paths, absorbing)
    cands = all_trajectories(t, absorbing)
    for p in range(len(paths)):
        vals = t.secrecy[cands, paths[p]].mean(axis=1)
        assert value[p] == pytest.approx(vals.max(), rel=1e-12)
        assert t.secrecy[traj[p], paths[p]].mean() == pytest.approx(value[p], rel=1e-12)
        assert traj[p, -1] == t.landing


def expectimax(t, s, u, e, absorbing):
    """Best expected sum of R_sec from slot s over all history-dependent policies (game tree)."""
    r = t.secrecy[u, e]
    if s == t.n_slots - 1:
        return r if u == t.landing else -math.inf
    acts = [0] if absorbing and u == t.landing else range(5)
    best = max(np.mean([expectimax(t, s + 1, int(t.uav_next[u, a]), int(t.eave_next[e, m]),
                                   absorbing) for m in range(5)]) for a in acts)
    return r + best


@pytest.mark.parametrize("seed, absorbing", [  # a game tree takes seconds: one case is fast
    (None, True), pytest.param(None, False, marks=pytest.mark.slow),
    pytest.param(3, True, marks=pytest.mark.slow), pytest.param(3, False, marks=pytest.mark.slow)])
def test_online_optimum_matches_game_tree_and_enumerated_eave_paths(seed, absorbing):
    t = tiny_tables(seed)  # N = 5
    plan = B.online_optimum(t, absorbing)
    tree = expectimax(t, 0, t.start, t.eave_start, absorbing) / t.n_slots
    assert plan.expected_average(t) == pytest.approx(tree, rel=1e-12)
    # the policy, rolled out on every equally likely eave path, realises that value exactly
    paths = all_eave_paths(t)
    traj = B.rollout_policy(t, plan.policy, paths)
    sc = B.score(t, traj, paths)
    assert sc.landed.all()
    assert sc.avg_secrecy_rate.mean() == pytest.approx(plan.expected_average(t), rel=1e-12)
    # ... and is at most the clairvoyant value, path by path
    _, clair = B.clairvoyant_optimum(t, paths, absorbing)
    assert (clair >= sc.avg_secrecy_rate - 1e-12).all()


@pytest.mark.parametrize("seed", [None, 4])
def test_open_loop_optimum_is_best_fixed_trajectory(seed):
    t = tiny_tables(seed, flight_time_s=6.0)
    marg = B.eave_marginals(t)
    cands = all_trajectories(t)
    exact = np.array([np.mean([t.secrecy[c[s]] @ marg[s] for s in range(t.n_slots)])
                      for c in cands])
    ol = B.open_loop_optimum(t)[0]
    ol_value = np.mean([t.secrecy[ol[s]] @ marg[s] for s in range(t.n_slots)])
    assert ol_value == pytest.approx(exact.max(), rel=1e-12)
    assert B.plan_trajectory(t, (t.secrecy @ marg.T).T)[1] == pytest.approx(ol_value, rel=1e-12)


def test_online_value_is_minus_inf_exactly_where_landing_is_out_of_reach():
    plan = B.online_optimum(TABLES)
    steps = np.array([B.grid_steps(TABLES, u, TABLES.landing) for u in range(TABLES.n_uav)])
    left = N - 1 - np.arange(N)  # moves left after array slot s
    unreachable = steps[None, :] > left[:, None]
    np.testing.assert_array_equal(np.isinf(plan.value).any(axis=2), unreachable)
    np.testing.assert_array_equal(np.isinf(plan.value).all(axis=2), unreachable)
    assert np.isfinite(plan.value[0, TABLES.start]).all()


def test_online_policy_is_the_kernels_greedy_policy_of_its_action_values():
    """Slot conventions (D6): rolling the plan out with the greedy rollout kernel (Q of the
    time-aware shape (N-1, U, E, 5), Q_s(u, e, a) = E[V_{s+1}(next(u, a), e')]) gives the same
    trajectories as rollout_policy."""
    plan = B.online_optimum(TABLES)
    w = plan.value[1:][:, :, TABLES.eave_next].mean(axis=3)  # (N-1, U, E)
    q = np.ascontiguousarray(np.transpose(w[:, TABLES.uav_next, :], (0, 1, 3, 2)))
    ro = rollout(CFG.replace(learning={"time_aware": True}), TABLES, q, PATHS[:50])
    np.testing.assert_array_equal(ro.uav, B.rollout_policy(TABLES, plan.policy, PATHS[:50]))


# ----------------------------------------------------------------------------- hand checks
def test_grid_path_alternates_axes_through_the_gu():
    path = B.grid_path(TABLES, TABLES.start, TABLES.landing)
    x, y = TABLES.uav.xy(path)
    assert len(path) == 25
    np.testing.assert_array_equal(x[:5], [-30, -25, -25, -20, -20])
    np.testing.assert_array_equal(y[:5], [-30, -30, -25, -25, -20])
    assert (x[12], y[12]) == (0.0, 0.0)


def independent_average(traj_xy, eave_path):
    """Eq. (8) from coordinates via channel.secrecy_rate_at (not the precomputed table)."""
    ux, uy = traj_xy
    ex, ey = TABLES.eave.xy(eave_path)
    return float(np.mean(channel.secrecy_rate_at(ux, uy, ex, ey, CFG.scenario)))


def test_straight_line_by_hand():
    e = PATHS[0]
    xs = [-30.0]
    ys = [-30.0]
    for k in range(24):  # x, y, x, y, ... one 5 m move per slot
        (xs.append(xs[-1] + 5), ys.append(ys[-1])) if k % 2 == 0 else (
            xs.append(xs[-1]), ys.append(ys[-1] + 5))
    xs += [30.0] * (N - 25)
    ys += [30.0] * (N - 25)
    traj = B.straight_line(TABLES, 2)
    np.testing.assert_array_equal(np.column_stack(TABLES.uav.xy(traj[0])), np.c_[xs, ys])
    sc = B.score(TABLES, traj[:1], e[None])
    assert sc.avg_secrecy_rate[0] == pytest.approx(independent_average((xs, ys), e), rel=1e-12)
    assert sc.landed[0] and sc.landing_slot[0] == 25


def test_fly_hover_fly_by_hand():
    exp = B.expected_secrecy(TABLES)
    h = B.hover_point(TABLES)
    # four symmetric maxima at 40 m on the axes; the tie goes against the eave's start corner
    best = exp.max()
    tops = {tuple(map(float, TABLES.uav.xy(i))) for i in np.flatnonzero(exp > best - 1e-9 * best)}
    assert tops == {(-40.0, 0.0), (40.0, 0.0), (0.0, -40.0), (0.0, 40.0)}
    assert tuple(map(float, TABLES.uav.xy(h))) == (0.0, 40.0)
    traj = B.fly_hover_fly(TABLES)[0]
    x, y = TABLES.uav.xy(traj)
    # (-30,-30) -> (0,40): 6 + 14 = 20 moves; (0,40) -> (30,30): 6 + 2 = 8 moves
    assert (x[20], y[20]) == (0.0, 40.0) and (x[19], y[19]) != (0.0, 40.0)
    assert (traj[20:N - 8] == h).all() and traj[N - 9] == h and traj[N - 8] != h
    assert traj[-1] == TABLES.landing and (traj[:-1] != TABLES.landing).all()
    e = PATHS[1]
    sc = B.score(TABLES, traj[None], e[None])
    assert sc.avg_secrecy_rate[0] == pytest.approx(independent_average((x, y), e), rel=1e-12)
    assert sc.landing_slot[0] == N


def test_score_agrees_with_kernel_rollout_of_a_learner():
    q = train(CFG.replace(learning={"episodes": 300}, experiment={"eval_every": 0})).q
    ro = rollout(CFG, TABLES, q, PATHS)
    sc = B.score(TABLES, ro.uav.astype(np.int64), PATHS)
    np.testing.assert_allclose(sc.avg_secrecy_rate, ro.avg_secrecy_rate, rtol=1e-12)
    np.testing.assert_array_equal(sc.landed, ro.landed)
    np.testing.assert_array_equal(sc.landing_slot, ro.landing_slot)


# ----------------------------------------------------------------------------- dominance
@pytest.fixture(scope="module")
def policies():
    plan = B.online_optimum(TABLES)
    q = train(CFG.replace(learning={"episodes": 2000}, experiment={"eval_every": 0})).q
    online = {
        "straight_line": B.straight_line(TABLES, len(PATHS)),
        "fly_hover_fly": B.fly_hover_fly(TABLES, len(PATHS)),
        "open_loop_optimum": B.open_loop_optimum(TABLES, len(PATHS)),
        "online_optimum": B.rollout_policy(TABLES, plan.policy, PATHS),
        "q_learning": rollout(CFG, TABLES, q, PATHS).uav.astype(np.int64),
    }
    clair, clair_value = B.clairvoyant_optimum(TABLES, PATHS)
    return plan, online, clair, clair_value


def test_all_policies_satisfy_9a_9c_and_baselines_9b(policies):
    _, online, clair, _ = policies
    for name, traj in {**online, "clairvoyant_optimum": clair}.items():
        assert traj.shape == (len(PATHS), N)
        assert B.feasible_moves(TABLES, traj).all(), name
        if name != "q_learning":
            assert B.score(TABLES, traj, PATHS).landed.all(), name


def test_clairvoyant_bounds_every_landing_policy_on_every_path(policies):
    _, online, clair, clair_value = policies
    np.testing.assert_allclose(B.score(TABLES, clair, PATHS).avg_secrecy_rate, clair_value, rtol=1e-12)
    for name, traj in online.items():
        sc = B.score(TABLES, traj, PATHS)
        assert (clair_value[sc.landed] >= sc.avg_secrecy_rate[sc.landed] - 1e-12).all(), name


def test_online_optimum_beats_other_online_policies_in_expectation(policies):
    plan, online, _, _ = policies
    best = B.score(TABLES, online["online_optimum"], PATHS).avg_secrecy_rate
    se = best.std(ddof=1) / math.sqrt(len(best))
    assert abs(best.mean() - plan.expected_average(TABLES)) < 4 * se
    for name, traj in online.items():
        d = best - B.score(TABLES, traj, PATHS).avg_secrecy_rate  # paired (common eave paths)
        assert d.mean() + 3 * d.std(ddof=1) / math.sqrt(len(d)) >= 0, name


def test_online_optimum_with_and_without_absorbing_landing():
    a = B.online_optimum(TABLES, True).expected_average(TABLES)
    b = B.online_optimum(TABLES, False).expected_average(TABLES)
    assert b >= a - 1e-15  # problem (9) literally allows leaving the landing point again


# ----------------------------------------------------------------------------- learners
def test_learners_are_variant_presets_and_seeds():
    lr = L.LEARNERS["q_time_aware_secrecy_weighted"].resolve(CFG)
    w = L.matched_secrecy_weight(CFG)
    assert lr == L.TIME_AWARE.replace(w_sec=w) and lr.time_aware
    assert L.LEARNERS["q_learning"].resolve(CFG) == L.PAPER
    assert L.LEARNERS["q_solver"].resolve(CFG) is L.SOLVER
    assert L.Learner("x", time_aware=True).resolve(CFG) == L.TIME_AWARE
    assert w * TABLES.secrecy.max() == pytest.approx(CFG.reward.zeta / CFG.scenario.altitude_m)
    assert L.matched_secrecy_weight(CFG.replace(reward={"zeta": 0.0})) == 1.0
    assert C.training_seeds(CFG, 3) == [0, 1, 2]
    assert C.training_seeds(CFG, [5, 7]) == [5, 7]
    with pytest.raises(ValueError):
        C.resolve_learners(["nope"])


def test_compare_table():
    df = C.compare(CFG, n_paths=40, seed=3, learners=["q_learning", "q_time_aware"],
                   episodes=200, seeds=2, n_resamples=499)
    assert list(df.columns) == list(C.TABLE_COLUMNS)
    assert list(df["policy"]) == list(C.BASELINES) + ["q_learning", "q_time_aware"]
    row = df.set_index("policy")
    assert row.loc["straight_line", "gap_closed"] == 0.0
    assert row.loc["online_optimum", "gap_closed"] == 1.0
    assert (row.loc[list(C.BASELINES), "landing_rate"] == 1.0).all()
    assert (row.loc[list(C.BASELINES), "n_seeds"] == 1).all()
    assert (row.loc[["q_learning", "q_time_aware"], "n_seeds"] == 2).all()
    assert (df["ci_low"] <= df["avg_secrecy_rate"] + 1e-15).all()
    assert (df["ci_high"] >= df["avg_secrecy_rate"] - 1e-15).all()
    assert row.loc["clairvoyant_optimum", "avg_secrecy_rate"] >= row["avg_secrecy_rate"].max()
    assert row.loc["straight_line", "mean_landing_slot"] == 25
    assert row.loc["online_optimum", "exact_avg_secrecy_rate"] == pytest.approx(
        B.online_optimum(TABLES).expected_average(TABLES), rel=1e-12)
    assert np.isnan(row.loc["clairvoyant_optimum", "exact_avg_secrecy_rate"])
    exact = row[["exact_avg_secrecy_rate", "exact_landing_probability"]].drop(
        "clairvoyant_optimum")
    assert exact.notna().all().all()
    again = C.compare(CFG, n_paths=40, seed=3, learners=["q_learning"], episodes=200, seeds=2,
                      n_resamples=499)
    assert again.iloc[:5].equals(df.iloc[:5])  # deterministic given the seed


def test_compare_with_given_q_tables_skips_training():
    q = train(CFG.replace(learning={"episodes": 100}, experiment={"eval_every": 0})).q
    c = C.run_comparison(CFG, n_paths=20, learners=["q_learning"], q_tables={"q_learning": [q]},
                         n_resamples=199)
    assert c.trajectories["q_learning"].shape == (1, 20, N)
    np.testing.assert_array_equal(c.trajectories["q_learning"][0],
                                  rollout(CFG, TABLES, q, c.paths).uav)


# ----------------------------------------------------------------------------- CLI
@pytest.mark.slow  # the online optimum and a learner at Sec. IV scale, through the CLI
def test_cli_compare_json(capsys):
    assert main(["compare", "--paths", "30", "--learners", "q_learning", "--episodes", "100",
                 "--json", "--no-progress"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["policy"] for r in rows] == list(C.BASELINES) + ["q_learning"]
    assert set(rows[0]) == {"policy", "exact_avg_secrecy_rate", "exact_landing_rate",
                            "exact_gap_closed", "avg_secrecy_rate", "ci_low", "ci_high",
                            "ci_over", "landing_rate", "mean_landing_slot", "gap_closed",
                            "n_seeds", "n_paths"}
    exact = {r["policy"]: r["exact_gap_closed"] for r in rows}
    assert exact["straight_line"] == 0.0 and exact["online_optimum"] == 1.0
    assert exact["clairvoyant_optimum"] is None  # sampled only
    assert rows[-1]["ci_over"] == "paths"  # one seed


@pytest.mark.slow  # both default learners trained for 20,000 episodes at paper scale
def test_cli_compare_json_default_learners_include_the_solver(capsys):
    assert main(["compare", "--paths", "20", "--episodes", "20000", "--json",
                 "--no-progress"]) == 0
    rows = {r["policy"]: r for r in json.loads(capsys.readouterr().out)}
    assert {"q_learning", "q_solver"} <= set(rows)
    solver = rows["q_solver"]
    assert solver["exact_landing_rate"] == pytest.approx(1.0, abs=1e-9)
    assert solver["landing_rate"] == 1.0 and solver["gap_closed"] is not None


def test_cli_compare_table(capsys):
    assert main(["compare", "--paths", "10", "--learners", "none", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "online_optimum" in out and "gap_closed" in out


@pytest.mark.parametrize("argv", [["--paths", "0"], ["--seeds", "0"], ["--episodes", "0"],
                                  ["--seed", "-1"], ["--learners", "bogus"],
                                  ["--config", "/nonexistent.toml"]])
def test_cli_compare_bad_input_is_one_line_exit_2(argv, capsys):
    assert main(["compare", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("replication: error:") and err.count("\n") == 1


# ----------------------------------------------------------------------------- figures
def test_figures_build(policies):
    from replication import figures as F

    _, online, clair, _ = policies
    trajs = {"online": online["online_optimum"][0], "clairvoyant": clair[0],
             "learned": online["q_learning"][0]}
    for fig in (F.trajectories_figure(TABLES, CFG.scenario, PATHS[0], trajs),
                F.secrecy_maps(TABLES, CFG.scenario),
                F.comparison_bars(C.summarize({"straight_line": [B.score(
                    TABLES, online["straight_line"], PATHS)]}, 0, 99))):
        assert isinstance(fig, plt.Figure)
        plt.close(fig)


# ----------------------------------------------------------------------------- exact expectations
@pytest.mark.parametrize("time_indexed", [False, True])
def test_policy_expectation_equals_average_over_all_eave_paths(time_indexed):
    t = tiny_tables(5)
    rng = np.random.default_rng(0)
    pol = rng.integers(0, 5, size=(t.n_slots - 1 if time_indexed else 1, t.n_uav, t.n_eave))
    paths = all_eave_paths(t)
    sc = B.score(t, B.rollout_policy(t, pol, paths), paths)
    avg, landed = B.policy_expectation(t, pol)
    assert avg == pytest.approx(sc.avg_secrecy_rate.mean(), rel=1e-12)
    assert landed == pytest.approx(sc.landed.mean(), rel=1e-12)


def test_policy_expectation_of_a_learner_matches_kernel_rollouts_on_all_paths():
    cfg = tiny(flight_time_s=6.0).replace(learning={"episodes": 300}, experiment={"eval_every": 0})
    t = build_tables(cfg)
    q = train(cfg).q
    paths = all_eave_paths(t)
    ro = rollout(cfg, t, q, paths)
    avg, landed = B.policy_expectation(t, B.greedy_policy(q))
    assert avg == pytest.approx(ro.avg_secrecy_rate.mean(), rel=1e-12)
    assert landed == pytest.approx(ro.landed.mean(), rel=1e-12)


def test_trajectory_expectation_and_online_plan_value():
    t = tiny_tables(6)
    paths = all_eave_paths(t)
    traj = B.straight_line(t)[0]
    assert B.trajectory_expectation(t, traj) == pytest.approx(
        t.secrecy[traj, paths].mean(), rel=1e-12)
    plan = B.online_optimum(TABLES)
    avg, landed = B.policy_expectation(TABLES, plan.policy)
    assert avg == pytest.approx(plan.expected_average(TABLES), rel=1e-12)
    assert landed == pytest.approx(1.0, abs=1e-12)
