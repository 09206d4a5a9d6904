"""replication.limits, as RunConfig validation applies it: sizes beyond the storage types of the
dataset and the kernels, and runs whose memory estimate exceeds the limit, are one-line
ConfigErrors naming the field, before anything is built or allocated (they were accepted and
written wrongly, or MemoryError / OverflowError tracebacks, or a run until killed)."""

from __future__ import annotations

import pytest

from replication.config import RunConfig, validate
from replication.errors import ConfigError
from replication import limits


@pytest.mark.parametrize("changes, where", [
    ({"scenario": {"plane_size_m": 1e6, "grid_spacing_m": 1.0, "uav_speed_mps": 1.0,
                   "uav_start_m": [0.0, 0.0], "landing_m": [1.0, 0.0]}},
     "scenario.grid_spacing_m"),
    ({"scenario": {"flight_time_s": 1e10}}, "scenario.flight_time_s"),
    ({"scenario": {"eave_points": 50_001}}, "scenario.eave_points"),
    ({"scenario": {"plane_size_m": 5e9, "grid_spacing_m": 5e8, "uav_speed_mps": 5e8,
                   "uav_start_m": [0.0, 0.0], "landing_m": [5e8, 0.0]}},
     "scenario.plane_size_m"),
    ({"learning": {"episodes": 2**32}}, "learning.episodes"),
    ({"experiment": {"eval_paths": 2**32}}, "experiment.eval_paths"),
])
def test_sizes_beyond_the_storage_types_are_refused(changes, where):
    """Grid point indices (int32), slots (uint32 fields, int32 buffers), positions in sint32
    metres, the uint32 episode and path fields: a config beyond them is a ConfigError naming
    the field, before anything is built (it was accepted: wrong positions, or a crash after
    the training)."""
    with pytest.raises(ConfigError) as e:
        RunConfig().replace(**changes)
    assert str(e.value).startswith(where + ":") and "\n" not in str(e.value)


@pytest.mark.parametrize("changes, where", [
    ({"learning": {"episodes": 10**20}}, "learning.episodes"),
    ({"experiment": {"eval_paths": 10**9}}, "experiment.eval_paths"),
    ({"scenario": {"plane_size_m": 20000.0}}, "scenario.grid_spacing_m"),
    ({"scenario": {"eave_points": 20001, "plane_size_m": 100000.0, "grid_spacing_m": 5000.0,
                   "uav_speed_mps": 5000.0, "uav_start_m": [0.0, 0.0],
                   "landing_m": [5000.0, 0.0]}}, "scenario.eave_points"),
    ({"scenario": {"flight_time_s": 2e8}, "learning": {"time_aware": True}},
     "learning.time_aware"),
    ({"scenario": {"plane_size_m": 1e300, "grid_spacing_m": 1e-300}}, "scenario.grid_spacing_m"),
    ({"experiment": {"seed": 10**5000}}, "experiment.seed"),
    ({"scenario": {"altitude_m": 10**400}}, "scenario.altitude_m"),
])
def test_absurd_sizes_are_refused_before_allocation(changes, where):
    """Absurd sizes (10**20 episodes, a 20 km plane, a 5000-digit seed, ...): a short one-line
    ConfigError naming the field from validate() (they were MemoryError or OverflowError
    tracebacks, some from inside validate(), or a run until killed)."""
    with pytest.raises(ConfigError) as e:
        RunConfig().replace(**changes)
    msg = str(e.value)
    assert msg.startswith(where + ":") and "\n" not in msg and len(msg) < 400, msg


def test_memory_limit_comes_from_the_environment(monkeypatch):
    """$REPLICATION_MEMORY_LIMIT: 1M refuses the paper's run, 64G accepts it, a value that is
    not a size is a ConfigError naming the variable."""
    monkeypatch.setenv("REPLICATION_MEMORY_LIMIT", "1M")
    with pytest.raises(ConfigError, match="REPLICATION_MEMORY_LIMIT"):
        validate(RunConfig())
    monkeypatch.setenv("REPLICATION_MEMORY_LIMIT", "64G")
    validate(RunConfig())
    monkeypatch.setenv("REPLICATION_MEMORY_LIMIT", "lots")
    with pytest.raises(ConfigError, match="REPLICATION_MEMORY_LIMIT"):
        validate(RunConfig())


def test_train_refuses_too_many_episodes_before_writing(tmp_path, run_cli):
    """``replication train --episodes 10**20``: exit 2, one line naming learning.episodes, and
    nothing written."""
    res = run_cli(["train", "--episodes", str(10**20), "--out", tmp_path])
    assert res.code == 2 and "learning.episodes" in res.error
    assert not any(tmp_path.iterdir())


def test_a_second_eave_adds_its_positions_to_the_disk_and_memory_estimates():
    one = RunConfig().replace(learning={"episodes": 1000}, experiment={"eval_every": 100})
    two = one.replace(scenario={"eave_count": 2})
    n = one.scenario.n_slots
    logged = 1000 * n  # every episode's slots logged (K = 1)
    stored = (1000 // 100 + 1) * one.experiment.eval_paths * n
    assert (limits.dataset_bytes(two, 1, True) - limits.dataset_bytes(one, 1, True)
            == limits.BYTES_PER_SLOT_EAVE2 * (logged + stored))
    assert sum(b for *_, b in limits.memory_estimate(two)) > sum(
        b for *_, b in limits.memory_estimate(one))
