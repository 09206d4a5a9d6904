"""Every learner on the one kernel factory (replication.learning.kernel / .variant): the paper's
preset is the paper's run bit for bit; every structure's jitted kernels equal their pure-Python
twins; leaving out terms of weight 0 or the per-slot recording changes no value; the mask keeps
every greedy flight feasible; on a tiny grid the learner converges to the backward-induction
(DP) optimum."""

from __future__ import annotations

import numpy as np
import pytest

from replication.config import RunConfig
from replication.errors import ConfigError
from replication.learning.kernel import Kernels, compiled
from replication.learning.qrow import visit_dtype
from replication.learning.train import (EpisodeChunk, TrainState, drive, rollout, seed_streams,
                                        train, train_variant, variant_run,
                                        variant_run_measured)
from replication.learning.twin import python_twin
from replication.learning.variant import (NO_SHIELD, PAPER, SOLVER, Variant, exact_outcome,
                                          greedy_policy)
from replication.model import optimum
from replication.model.mdp import Terms, build_tables, sample_eave_paths

#: One learner per branch of the kernel: mask (with and without the masked bootstrap), the
#: landing modes, the visit-count step size, shaping, the slot axis, the multiplicative ξ decay.
STRUCTURES = {
    "paper": PAPER,
    "paper-time-aware": PAPER.replace(time_aware=True, xi_mult=0.99),
    "solver": SOLVER,
    "solver-mask-boot": SOLVER.replace(mask_boot=True, end_bootstrap=False),
    "hover-tail": Variant(mask=True, landing_mode=1, c_rd=0.0, eta=0.0, r_pen=0.0, w_sec=100.0),
    "not-terminal": SOLVER.replace(landing_mode=2, time_aware=True),
    "shaping": Variant(c_rd=0.0, c_pbs=1.0, land_sec=True, alpha_mode=1, omega=0.7),
    "no-shield": NO_SHIELD,
    "no-shield-final-penalty": NO_SHIELD.replace(deadline=2, slack_levels=1, end_bootstrap=True),
    "slack-mask-hover-tail": NO_SHIELD.replace(mask=True, deadline=0, landing_mode=1,
                                               slack_levels=2),
}


#: The training kernels ``make test-fast`` compiles, as (structure name, record): the paper's
#: learner time-free and time-aware (recording and not), the solver's (the mask) and the
#: shield-free learner's (slack axis, deadline penalty), which the training, dataset and
#: comparison tests compile anyway. A case here that needs another kernel is ``slow`` (run by
#: ``make test``): compiling one costs seconds in a fresh clone, where numba's cache is empty.
FAST_KERNELS = {("paper", True), ("paper", False), ("paper-time-aware", True),
                ("paper-time-aware", False), ("solver", False), ("no-shield", False)}
BOTH_KERNELS = {n for n in STRUCTURES if {(n, True), (n, False)} <= FAST_KERNELS}


def cases(names, fast):
    """``names`` as parameters, those not in ``fast`` marked ``slow``."""
    return [pytest.param(n, marks=() if n in fast else pytest.mark.slow) for n in names]


def run(variant, cfg, n, record, python=False, visits=None):
    """n episodes of ``variant`` on cfg's tables in one chunk, visit counts of dtype ``visits``
    (default: variant_run's, :func:`replication.learning.qrow.visit_dtype`): (state, chunk)."""
    tables = build_tables(cfg)
    params = variant.params(cfg, n)
    visits = visit_dtype(params.alpha_tab) if visits is None else visits
    st = variant.structure(params, record)
    k = compiled(st)
    kernels = Kernels(python_twin(k.train), python_twin(k.rollouts)) if python else None
    q = variant.initial_q(cfg, tables)
    state = TrainState(q=q, rng=seed_streams(cfg)[0], episode=0, xi=cfg.learning.xi0,
                       visits=np.zeros(q.shape, visits))
    got = []
    drive(tables, st, params, state, n, chunk_episodes=n, kernels=kernels,
          on_chunk=lambda chunk, _: got.append(chunk))
    return state, got[0]


def assert_same_run(a, b, per_slot=True):
    (sa, ca), (sb, cb) = a, b
    assert sa.q.tobytes() == sb.q.tobytes() and sa.visits.tobytes() == sb.visits.tobytes()
    assert sa.xi == sb.xi and sa.rng.bit_generator.state == sb.rng.bit_generator.state
    names = EpisodeChunk.__dataclass_fields__ if per_slot else (
        "xi", "episode_return", "avg_secrecy_rate", "landed", "landing_slot", "n_decisions")
    for name in names:
        x, y = getattr(ca, name), getattr(cb, name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), name


@pytest.mark.parametrize("time_aware", [False, True])
def test_paper_variant_is_the_paper_run(time_aware, small_config):
    """train_variant (no recording, chunks of 10,000) gives train()'s Q (recording, chunks of
    1000) for the paper's preset."""
    cfg = small_config(3000, learning={"time_aware": time_aware},
                       experiment={"eval_every": 0, "seed": 4})
    ref = train(cfg, keep_summary=False).q
    q = train_variant(cfg, PAPER.replace(time_aware=time_aware), 3000, 4)
    assert np.array_equal(q, ref)


@pytest.mark.parametrize("name, record", [
    pytest.param(n, r, id=f"{n}-{'record' if r else 'summary-only'}",
                 marks=() if (n, r) in FAST_KERNELS else pytest.mark.slow)
    for n in STRUCTURES for r in (True, False)])
def test_kernel_equals_python_twin(name, record, small_config):
    cfg = small_config(40, experiment={"seed": 3})
    variant = STRUCTURES[name]
    jit, py = run(variant, cfg, 40, record), run(variant, cfg, 40, record, python=True)
    assert_same_run(jit, py)
    q0 = cfg.learning.q0 if variant.q0 is None else variant.q0
    assert np.any(jit[0].q != q0) and jit[1].n_decisions.sum() > 0  # the case did something


@pytest.mark.parametrize("name", ["solver", "no-shield"])
def test_visit_count_dtype_changes_no_value(name, small_config):
    """uint16 visit counts (:func:`replication.learning.qrow.visit_dtype` of the step-size
    table) give the run of int32 ones, counts included."""
    cfg = small_config(300, experiment={"seed": 8})
    variant = STRUCTURES[name]
    dtype = visit_dtype(variant.params(cfg, 300).alpha_tab)
    assert dtype == np.uint16
    narrow, wide = (run(variant, cfg, 300, False, visits=dtype),
                    run(variant, cfg, 300, False, visits=np.int32))
    assert narrow[0].visits.max() > 1
    np.testing.assert_array_equal(narrow[0].visits, wide[0].visits)
    narrow[0].visits = wide[0].visits
    assert_same_run(narrow, wide)


@pytest.mark.parametrize("name", cases(STRUCTURES, BOTH_KERNELS))
def test_recording_changes_no_value(name, small_config):
    cfg = small_config(300, experiment={"seed": 8})
    assert_same_run(run(STRUCTURES[name], cfg, 300, True), run(STRUCTURES[name], cfg, 300, False),
                    per_slot=False)


@pytest.mark.slow  # each case compiles a kernel with every reward term, needed by no fast test
@pytest.mark.parametrize("name", ["solver", "hover-tail", "shaping"])
def test_kernel_specialisation_changes_no_value(name, small_config):
    """The kernel compiled for a learner's structure skips reward terms of weight 0; the kernel
    compiled with every term present gives the same run."""
    cfg = small_config(300)
    tables = build_tables(cfg)
    variant = STRUCTURES[name]
    params = variant.params(cfg, 300)
    lean = variant.structure(params)
    full = lean._replace(terms=Terms(True, True, True, True, lean.terms.land_sec,
                                     lean.terms.terminal))
    assert lean != full
    out = []
    for st in (lean, full):
        q = variant.initial_q(cfg, tables)
        state = TrainState(q=q, rng=np.random.default_rng(5), episode=0, xi=1.0,
                           visits=np.zeros(q.shape, np.int32))
        drive(tables, st, params, state, 300, chunk_episodes=300)
        out.append(state)
    assert out[0].q.tobytes() == out[1].q.tobytes()
    assert out[0].visits.tobytes() == out[1].visits.tobytes() and out[0].xi == out[1].xi


# fast: the rollout kernel of the slot axis, of the mask (solver) and of the slack axis (no-shield)
@pytest.mark.parametrize("name", cases(["solver", "not-terminal", "paper-time-aware",
                                        "no-shield", "slack-mask-hover-tail"],
                                       {"solver", "paper-time-aware", "no-shield"}))
def test_rollouts_equal_python_twin_and_policy_evaluation(name, small_config):
    """The rollout kernel of a variant equals its twin, and (a terminal landing) the rollout of
    the variant's greedy policy table."""
    cfg = small_config(500, experiment={"seed": 2, "eval_paths": 25})
    tables = build_tables(cfg)
    variant = STRUCTURES[name]
    q = variant_run(cfg, variant, 500, 2, tables).q
    paths = sample_eave_paths(tables, 25, np.random.default_rng(9))
    st = variant.structure(variant.params(cfg, 500))
    a = rollout(cfg, tables, q, paths, variant=variant)
    b = rollout(cfg, tables, q, paths, variant=variant, fn=python_twin(compiled(st).rollouts))
    for f in a._fields:
        assert getattr(a, f).tobytes() == getattr(b, f).tobytes(), f
    if variant.landing_mode != 2:
        ref = optimum.rollout_policy(tables, greedy_policy(q, variant, tables), paths)
        np.testing.assert_array_equal(a.uav, ref)


def test_secrecy_weight_is_only_a_reward_weight(small_config):
    """w_sec = w learns exactly what the paper's learner learns on a table holding w R_sec."""
    cfg = small_config(200, learning={"q0": 2.0, "time_aware": True})
    tables = build_tables(cfg)
    scaled = tables._replace(secrecy=tables.secrecy * 4.0)
    a = variant_run(cfg, PAPER.replace(time_aware=True, w_sec=4.0), 200, 0, tables).q
    b = variant_run(cfg, PAPER.replace(time_aware=True), 200, 0, scaled).q
    assert a.tobytes() == b.tobytes()


def test_mask_keeps_every_greedy_flight_feasible(small_config):
    """Whatever Q holds (here random), the masked greedy policy lands with probability 1."""
    cfg = small_config(10)
    tables = build_tables(cfg)
    q = np.random.default_rng(0).normal(size=(1, tables.n_uav, tables.n_eave, 5))
    pol = greedy_policy(q, SOLVER, tables)
    assert pol.shape == (tables.n_slots - 1, tables.n_uav, tables.n_eave)
    _, landed = optimum.policy_expectation(tables, pol)
    assert landed == pytest.approx(1.0, abs=1e-12)


@pytest.mark.slow  # a convergence run
def test_time_aware_learner_converges_to_dp_on_a_tiny_grid(small_config):
    """Slot index in the state, γ = 1, the objective reward and the mask: the exact value of the
    greedy policy approaches the online optimum (backward induction) with more episodes."""
    cfg = small_config(10)
    tables = build_tables(cfg)
    dp = optimum.online_optimum(tables).expected_average(tables)
    straight = optimum.trajectory_expectation(tables, optimum.straight_line(tables, 1)[0])
    learner = SOLVER.replace(time_aware=True, gamma=1.0,
                             q0=float(tables.secrecy.max() * tables.n_slots))
    values = [exact_outcome(train_variant(cfg, learner, n, 0, tables), learner, tables)[0]
              for n in (1_000, 1_000_000)]
    assert values[1] > values[0]
    assert (values[1] - straight) / (dp - straight) > 0.95, values


def test_variant_options_are_checked():
    with pytest.raises(ConfigError, match="learner.gamma"):
        Variant.from_dict({"gamma": 1.5})
    with pytest.raises(ConfigError, match="learner.gama: unknown key"):
        Variant.from_dict({"gama": 0.9})
    with pytest.raises(ConfigError, match="learner.mask: expected true/false"):
        Variant.from_dict({"mask": 1})
    assert Variant.from_dict({"mask": True, "gamma": 0.85}) == Variant(mask=True, gamma=0.85)


@pytest.mark.slow  # 200,000 episodes at Sec. IV scale
def test_solver_closes_the_gap_at_paper_scale_for_one_seed():
    """The learner of the report at Sec. IV (one seed; the report has ten)."""
    cfg = RunConfig()
    tables = build_tables(cfg)
    v, landed = exact_outcome(train_variant(cfg, SOLVER, 200_000, 0, tables), SOLVER, tables)
    dp = optimum.online_optimum(tables).expected_average(tables)
    straight = optimum.trajectory_expectation(tables, optimum.straight_line(tables, 1)[0])
    assert landed == pytest.approx(1.0, abs=1e-9)
    assert (v - straight) / (dp - straight) > 0.9


def test_exact_outcome_of_a_known_slack_policy():
    """A slack learner's Q that hovers while slack >= 1 and flies home (right, then up) at slack
    0: it hovers at the start until array slot 175 (slack 199 - 24 - 175 = 0), then lands at slot
    N exactly. exact_outcome equals the exact expectation of that fixed trajectory, P(9b) = 1;
    the slack <= 0 rows read eave index 0 only (the other eave rows are ignored)."""
    cfg = RunConfig()
    t = build_tables(cfg)
    n = t.uav.n
    q = NO_SHIELD.initial_q(cfg, t)
    assert q.shape == (6, t.n_uav, t.n_eave, 5)
    q[2:, :, :, 0] = 1.0  # STATIC
    lx, _ = divmod(t.landing, n)
    ix = np.arange(t.n_uav) // n
    q[1, :, 0, 2] = np.where(ix < lx, 1.0, 0.0)  # RIGHT
    q[1, :, 0, 3] = np.where(ix < lx, 0.0, 1.0)  # UP
    q[:2, :, 1:, 4] = 9.0  # DOWN in rows never read
    traj = [t.start] * 176
    u = t.start
    while u != t.landing:
        u = int(t.uav_next[u, 2 if u // n < lx else 3])
        traj.append(u)
    assert len(traj) == t.n_slots
    rate, landed = exact_outcome(q, NO_SHIELD, t)
    assert landed == pytest.approx(1.0, abs=1e-12)  # a sum of the eave's probabilities
    assert rate == pytest.approx(optimum.trajectory_expectation(t, np.array(traj)), rel=1e-12)
    pol = greedy_policy(q, NO_SHIELD, t)
    assert pol.shape == (t.n_slots - 1, t.n_uav, t.n_eave)
    assert (pol[175, t.start] == 2).all() and (pol[174, t.start] == 0).all()


def _numpy_greedy_policy(q, variant, tables):
    """The per-slot greedy policy in numpy: the specification :func:`greedy_policy`'s numba
    loop must reproduce exactly."""
    from replication.model.feasibility import allowed_actions, slack_buckets
    n, n_u, n_e = tables.n_slots, q.shape[1], q.shape[2]
    out = np.empty((n - 1, n_u, n_e), dtype=np.int8)
    for s in range(n - 1):
        if variant.slack_levels:
            b = slack_buckets(tables, s, variant.slack_levels)
            eave = np.where(b[:, None] >= 2, np.arange(n_e)[None, :], 0)
            qs = q[b[:, None], np.arange(n_u)[:, None], eave]
        else:
            qs = q[s if q.shape[0] > 1 else 0]
        if variant.mask:
            qs = np.where(allowed_actions(tables, s)[:, None, :], qs, -np.inf)
        out[s] = np.argmax(qs, axis=-1)
    return out


@pytest.mark.parametrize("name", ["solver", "not-terminal", "no-shield",
                                  "slack-mask-hover-tail"])
def test_greedy_policy_is_numpys_masked_argmax(name, small_config):
    """Ties (values drawn from three levels), -inf and NaN entries: the first maximum, the
    first NaN, 0 when every allowed value is -inf, as numpy's argmax."""
    variant = STRUCTURES[name]
    cfg = small_config(10)
    tables = build_tables(cfg)
    rng = np.random.default_rng(7)
    q = rng.integers(0, 3, variant.initial_q(cfg, tables).shape).astype(np.float64)
    q[rng.random(q.shape) < 0.05] = -np.inf
    q[rng.random(q.shape) < 0.01] = np.nan
    q[..., 3, :, :] = -np.inf  # one UAV point where every value is -inf
    got = greedy_policy(q, variant, tables)
    assert got.dtype == np.int8
    np.testing.assert_array_equal(got, _numpy_greedy_policy(q, variant, tables))


@pytest.mark.slow  # compiles a kernel of its own
def test_drive_compiles_before_it_times_the_kernel(small_config):
    """The kernel is compiled (or loaded from numba's cache) for exactly the argument types of
    its calls before the first chunk is timed: the calls add no second specialisation, so no
    compiling hides in the kernel seconds of the compute account. (A structure no other test
    compiles: three slack levels.)"""
    cfg = small_config(30)
    tables = build_tables(cfg)
    learner = NO_SHIELD.replace(slack_levels=3)
    kernel = compiled(learner.structure(learner.params(cfg, 30))._replace(eave_walk=0)).train
    assert len(kernel.overloads) == 0
    state, effort = variant_run_measured(cfg, learner, 30, 0, tables, chunk=7)
    assert len(kernel.overloads) == 1
    assert effort.compile_s > 0 and effort.kernel_cpu_s > 0 and state.episode == 30
