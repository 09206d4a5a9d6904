"""Hypothesis on SecureUAV-v0's keyword arguments and reset options: whatever is given, the
environment is built (and then its config is one the run-config validator accepts) or refuses
with a one-line ConfigError; a reset with an ``eave_path`` either starts on exactly that path or
is refused in one line."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

gymnasium = pytest.importorskip("gymnasium")

#: ``make test-fast`` loads the Hypothesis profile ``fast`` (tests/conftest.py): a tenth of the
#: examples
FAST = settings.get_current_profile_name() == "fast"

from replication.config import RunConfig  # noqa: E402
from replication.envs.secure_uav import SecureUAVEnv  # noqa: E402
from replication.errors import ConfigError  # noqa: E402

SMALL = RunConfig().replace(scenario={"plane_size_m": 20.0, "uav_start_m": [-5.0, -5.0],
                                      "landing_m": [5.0, 5.0], "eave_points": 3,
                                      "eave_start_m": [0.0, 0.0], "flight_time_s": 12.0})
_number = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10, 10**6))
_scenario_field = st.sampled_from(["altitude_m", "grid_spacing_m", "plane_size_m",
                                   "flight_time_s", "slot_s", "eave_spacing_m"])


@st.composite
def configs(draw):
    kind = draw(st.sampled_from(["none", "valid", "replaced", "dict", "other"]))
    if kind == "none":
        return None
    if kind == "valid":
        return SMALL
    if kind == "dict":
        return SMALL.to_dict()
    if kind == "other":
        return draw(st.one_of(st.text(max_size=5), st.integers(), st.lists(st.integers())))
    field = draw(_scenario_field)
    value = draw(_number)
    return dataclasses.replace(SMALL, scenario=dataclasses.replace(SMALL.scenario,
                                                                   **{field: value}))


_flag = st.one_of(st.none(), st.booleans(), st.text(max_size=3), st.integers(-1, 2),
                  st.floats(0, 1))


@settings(max_examples=15 if FAST else 150, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(config=configs(), time_in_obs=_flag, action_mask=_flag,
       render_mode=st.one_of(st.none(), st.sampled_from(["ansi", "human", ""])))
def test_random_kwargs_build_or_refuse_in_one_line(config, time_in_obs, action_mask,
                                                   render_mode):
    kwargs = {"config": config, "time_in_obs": time_in_obs, "render_mode": render_mode}
    if action_mask is not None:
        kwargs["action_mask"] = action_mask
    try:
        env = SecureUAVEnv(**kwargs)
    except ConfigError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert RunConfig.from_dict(env.config.to_dict()) == env.config
    assert isinstance(env.time_in_obs, bool) and isinstance(env.action_mask, bool)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


@settings(max_examples=15 if FAST else 150, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(path=st.one_of(
    st.lists(st.integers(-2, 10), min_size=0, max_size=14),
    st.lists(st.floats(-1, 10) | st.just(float("nan")), min_size=12, max_size=12),
    st.lists(st.sampled_from([4, 4, 4, 1, 3, 5, 7]), min_size=12, max_size=12)))
def test_random_eave_paths_start_on_that_path_or_refuse(path):
    env = SecureUAVEnv(config=SMALL)
    try:
        obs, _ = env.reset(options={"eave_path": path})
    except ConfigError as exc:
        assert "eave_path" in str(exc) and "\n" not in str(exc)
        return
    assert np.array_equal(env._path, np.asarray(path, np.int64))
    assert all(type(v) is int for v in path) and int(obs[1]) == path[0]
