"""The training kernel in another eave model's environment (D36), and the paper's walk unchanged
bit for bit (digests taken from the code before the mobility models existed)."""

import hashlib

import numpy as np
import pytest

from replication import experiments
from replication.config import RunConfig
from replication.learning.kernel import eave_walk
from replication.learning.train import TrainState, drive, train, train_variant
from replication.learning.variant import PAPER, SOLVER
from replication.model import mobility, optimum
from replication.model.mdp import build_tables

SMALL = {"plane_size_m": 20.0, "uav_start_m": [-10.0, -10.0], "landing_m": [10.0, 5.0],
         "eave_points": 3, "eave_start_m": [-5.0, -5.0], "flight_time_s": 40.0}


def digest(b: bytes) -> str:
    return hashlib.sha256(b).hexdigest()[:16]


def test_paper_configs_and_results_are_unchanged():
    assert digest(RunConfig().to_json().encode()) == "7417121095a7a859"
    for name, want in (("fig2", "e53dd7a6dba2a8f8"), ("fig3_fig4", "7869cd557b7fe7d9"),
                       ("extensions", "38751bd2fbafdf28"), ("calibration", "b627b551716252a2")):
        runs = experiments.load(name).runs
        assert digest("".join(r.config.to_json() for r in runs).encode()) == want, name
    cfg = RunConfig()
    t = build_tables(cfg)
    assert eave_walk(t) == 0
    assert digest(train_variant(cfg, PAPER, 300, 7, t).tobytes()) == "6d5f2bdece3d8cfa"
    assert digest(train_variant(cfg, SOLVER, 300, 7, t).tobytes()) == "1f012c75d3f1764a"
    r = train(cfg.replace(learning={"episodes": 200},
                          experiment={"eval_every": 100, "eval_paths": 5}))
    assert digest(r.q.tobytes()) == "eb8203466a6c0bdd"
    plan = optimum.online_optimum(t)
    assert digest(plan.policy.tobytes()) == "0bd5173fbe3b809e"
    assert digest(plan.value.tobytes()) == "198c95b013b03cae"


def recorded(cfg, episodes=400, seed=3):
    """Every slot of ``episodes`` ξ-greedy episodes of the paper's learner in cfg's model."""
    tables = build_tables(cfg)
    params = PAPER.params(cfg, episodes)
    st = PAPER.structure(params, record=True)
    state = TrainState(q=PAPER.initial_q(cfg, tables), rng=np.random.default_rng(seed),
                       episode=0, xi=1.0)
    got = []
    drive(tables, st, params, state, episodes, chunk_episodes=episodes,
          on_chunk=lambda c, _: got.append((c.uav.copy(), c.eave.copy())))
    return tables, got[0]


@pytest.mark.parametrize("scenario", [
    {"eave_model": "lazy", "eave_stay_p": 0.5},
    {"eave_model": "drift", "eave_drift": "up", "eave_drift_bias": 0.5},
    # slow: the pursuit walk's kernel (the table row of the UAV's point) is compiled by no
    # other fast test; lazy and drift run the same table walk on row 0
    pytest.param({"eave_model": "pursuit", "eave_pursuit_p": 0.5}, marks=pytest.mark.slow),
    {"eave_count": 2},
])
def test_kernel_walks_as_the_table_says(scenario):
    """Observed eave transitions in training match the model's (next | UAV, eave) table."""
    cfg = RunConfig().replace(scenario={**SMALL, **scenario})
    tables, (uav, eave) = recorded(cfg, 4000 if scenario.get("eave_count") == 2 else 400)
    u, e, en = uav[:, :-1].ravel(), eave[:, :-1].ravel(), eave[:, 1:].ravel()
    counts = np.zeros((tables.n_uav if tables.eave_follows_uav else 1, tables.n_eave,
                       tables.n_eave))
    np.add.at(counts, (u if tables.eave_follows_uav else 0, e, en), 1.0)
    expect = np.stack([mobility.transition(tables, k) for k in range(counts.shape[0])])
    n = counts.sum(axis=2, keepdims=True)
    seen = n[..., 0] > 1500
    assert seen.any()
    freq = counts / np.maximum(n, 1)
    assert np.abs(freq - expect)[seen].max() < 0.06
    assert np.all(counts[expect == 0] == 0)  # never a move the model forbids


@pytest.mark.slow  # the solver's two-eave kernel; the paper's is in tests/io/test_two_eaves.py
def test_two_eave_learner_sees_both():
    cfg = RunConfig().replace(scenario={**SMALL, "eave_count": 2})
    tables = build_tables(cfg)
    q = train_variant(cfg, SOLVER, 50, 0, tables)
    assert q.shape == (1, 25, 81, 5)
    assert eave_walk(tables) == 1
    assert eave_walk(build_tables(cfg.replace(scenario={"eave_model": "pursuit"}))) == 3
