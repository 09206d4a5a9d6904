"""Hypothesis on RunConfig.from_dict: any dict of sections and fields (NaN, infinities, huge
integers, wrong types, junk values, unknown keys) is a one-line ConfigError, or a config whose
tables build and which round-trips through JSON. Examples are bounded so the module takes a few
seconds; tests/io/test_dataset_fuzz.py runs valid random configs and hostile dataset files."""

from __future__ import annotations

import json

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from replication.config import RunConfig
from replication.errors import ConfigError

#: ``make test-fast`` loads the Hypothesis profile ``fast`` (tests/conftest.py): a tenth of the
#: examples
FAST = settings.get_current_profile_name() == "fast"
EXAMPLES = 15 if FAST else 150

_floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, 1e308, -1e308, 5.0, 1.0, 0.5, 2.0, 100.0]),
    st.integers(min_value=-10**30, max_value=10**30), st.integers(10**300, 10**400))
_ints = st.one_of(st.integers(-5, 10**6), st.integers(-10**40, 10**40), st.booleans(),
                  st.floats(allow_nan=False, width=32))
_pairs = st.one_of(st.lists(_floats, min_size=0, max_size=3), st.tuples(_floats, _floats))
_junk = st.one_of(st.none(), st.text(max_size=5), st.dictionaries(st.text(max_size=3),
                                                                   st.integers(), max_size=2))
FIELD_VALUES = {
    "scenario": {k: (_pairs if k.endswith("_m") and k != "altitude_m" and "spacing" not in k
                     and "size" not in k else _ints if k == "eave_points" else _floats)
                 for k in ("plane_size_m", "grid_spacing_m", "altitude_m", "uav_start_m",
                           "landing_m", "eave_start_m", "eave_points", "eave_spacing_m",
                           "slot_s", "uav_speed_mps", "eave_speed_mps", "tx_power_dbm",
                           "beta0_db", "noise_dbm", "flight_time_s", "log_base")},
    "reward": {k: _floats for k in ("r_pen", "r_f", "zeta", "eta")},
    "learning": {"alpha": _floats, "gamma": _floats, "xi0": _floats, "xi_f": _floats,
                 "q0": _floats, "episodes": _ints, "time_aware": st.booleans()},
    "experiment": {"name": st.text(max_size=8), "run": st.text(max_size=8), "seed": _ints,
                   "eval_every": _ints, "eval_paths": _ints},
}


@st.composite
def config_dicts(draw):
    out = {}
    for sec, fields in FIELD_VALUES.items():
        if draw(st.booleans()):
            chosen = draw(st.lists(st.sampled_from(sorted(fields)), max_size=4, unique=True))
            out[sec] = {k: draw(st.one_of(fields[k], _junk) if draw(st.integers(0, 9)) == 0
                                else fields[k]) for k in chosen}
    if draw(st.integers(0, 19)) == 0:
        out[draw(st.text(max_size=4))] = {}
    return out


@settings(max_examples=EXAMPLES, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(config_dicts())
@example({"\n": {}})  # was two lines: unknown config key '\n'
def test_any_config_dict_is_a_one_line_error_or_round_trips(d):
    """Any dict: a one-line ConfigError, or a config that builds and round-trips."""
    from replication.model.mdp import build_tables

    try:
        cfg = RunConfig.from_dict(d)
        build_tables(cfg) if _cheap(cfg) else None
    except ConfigError as exc:
        assert "\n" not in str(exc) and len(str(exc)) < 600, str(exc)
        return
    assert RunConfig.from_dict(json.loads(cfg.to_json())) == cfg


def _cheap(cfg) -> bool:
    s = cfg.scenario
    k = round(s.plane_size_m / s.grid_spacing_m) + 1
    return k * k * s.eave_points ** 2 < 2_000_000


