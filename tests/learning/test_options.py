"""Learner options (replication.learning.options, Variant.from_dict / Variant.check): one validator
wherever the options come from, with the run config's limits."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from replication.config import RunConfig
from replication.errors import ConfigError, RunFailed
from replication.learning import options
from replication.learning.variant import SOLVER, Variant, exact_outcome
from replication.model.mdp import build_tables


def _refused(data, config=None) -> str:
    with pytest.raises(ConfigError) as e:
        Variant.from_dict(data, config=config)
    msg = str(e.value)
    assert "\n" not in msg and len(msg) < 400, msg
    return msg


@pytest.mark.parametrize("data, message", [
    ({"gama": 0.9}, "learner.gama: unknown key (did you mean gamma?)"),
    ({"mask": 1}, "learner.mask: expected true/false, got 1"),
    ({"gamma": 1.5}, "learner.gamma: must be in [0, 1], got 1.5"),
    ({"landing_mode": 3}, "learner.landing_mode: must be one of 0, 1, 2, got 3"),
    ({"alpha_mode": True}, "learner.alpha_mode: must be one of 0, 1, got True"),
    ({"w_sec": float("nan")}, "learner.w_sec: must be finite, got nan"),
    ({"c_pbs": float("inf")}, "learner.c_pbs: must be finite, got inf"),
    ({"xi_mult": 0.0}, "learner.xi_mult: must be in (0, 1], got 0.0"),
    ({"omega": -1}, "learner.omega: must be positive, got -1"),
    ({"\n": 1}, "learner.'\\n': unknown key"),
])
def test_options_refused_in_one_line(data, message):
    assert _refused(data) == message


@pytest.mark.parametrize("option, section, value", [
    ("r_f", "reward", -1.0), ("eta", "reward", -0.5), ("r_pen", "reward", 3.0),
    ("q0", "learning", float("inf")), ("alpha", "learning", 0.0), ("alpha", "learning", 1.5),
    ("xi_f", "learning", 1.5), ("time_aware", "learning", 1)])
def test_options_that_override_a_config_field_take_its_limits(option, section, value):
    """The same declaration, the same message (after the key path)."""
    with pytest.raises(ConfigError) as e:
        RunConfig.from_dict({section: {option: value}})
    want = str(e.value).split(": ", 1)[1]
    assert _refused({option: value}) == f"learner.{option}: {want}"


def test_every_declared_limit_names_a_variant_field():
    names = {f.name for f in dataclasses.fields(Variant)}
    assert set(options.OWN_LIMITS) <= names and set(options.CONFIG_FIELD) <= names


def test_valid_tables_give_the_variant():
    assert Variant.from_dict({"mask": True, "gamma": 0.85}) == Variant(mask=True, gamma=0.85)
    assert Variant.from_dict({"r_f": 3000, "alpha_mode": 1}) == Variant(r_f=3000.0, alpha_mode=1)
    assert Variant.from_dict({"eta": None}) == Variant()  # None: the config's value
    assert Variant.from_dict(SOLVER.to_dict(), config=RunConfig()) == SOLVER


def test_check_refuses_a_directly_built_variant():
    with pytest.raises(ConfigError, match=r"^row\.gamma: must be in \[0, 1\], got 2\.0$"):
        Variant(gamma=2.0).check("row")
    with pytest.raises(ConfigError, match="finite horizon"):
        Variant(gamma=1.0).check()
    Variant(gamma=1.0, time_aware=True).check()


# ---------------------------------------------------------------------- the run config's limits
def test_time_aware_counts_in_the_memory_estimate(monkeypatch):
    """A time-aware learner's (N-1) x larger Q-table is in the estimate (was left out: a 334 MB
    run accepted under a 120 MB limit)."""
    monkeypatch.setenv("REPLICATION_MEMORY_LIMIT", "120M")
    cfg = RunConfig()
    Variant().check(config=cfg)
    SOLVER.check(config=cfg)
    with pytest.raises(ConfigError) as e:
        SOLVER.replace(time_aware=True).check("learners.ta", config=cfg)
    msg = str(e.value)
    assert msg.startswith("learners.ta.time_aware: the run would need about ") and \
        "REPLICATION_MEMORY_LIMIT" in msg, msg


def test_time_aware_is_blamed_only_for_memory():
    with pytest.raises(ConfigError, match=r"^learner\.r_f: a reward may reach"):
        Variant(time_aware=True, r_f=1e308).check(config=RunConfig())


@pytest.mark.parametrize("option", ["q0", "r_f", "w_sec", "c_rd", "c_pbs", "eta", "r_pen"])
def test_extreme_values_refused_like_train_refuses_them(option):
    """1e308 (finite) where it makes the rewards, returns or Q values unrepresentable: refused
    against the config it trains on, as ``train`` refuses the same values of its config."""
    value = -1e308 if option == "r_pen" else 1e308
    msg = _refused({option: value}, config=RunConfig())
    assert msg.startswith(f"learner.{option}: "), msg
    assert "may reach" in msg
    if option in ("q0", "r_f", "eta", "r_pen"):  # a config field: train's own message
        section = "learning" if option == "q0" else "reward"
        with pytest.raises(ConfigError) as e:
            build_tables(RunConfig().replace(**{section: {option: value}}))
        assert msg.split(": ", 1)[1] == str(e.value).split(": ", 1)[1]


def test_gamma_one_without_a_time_index_is_bounded_by_the_episodes():
    """γ = 1 in a time-free table (allowed with the mask): Q may grow by a reward per update, so
    the bound counts the updates of the run; with γ < 1 it does not grow with them."""
    v = SOLVER.replace(gamma=1.0, w_sec=1e290)
    v.check(config=RunConfig(), episodes=10)
    with pytest.raises(ConfigError, match=r"^learner\.w_sec: Q values may reach"):
        v.check(config=RunConfig(), episodes=10**9)
    v.replace(gamma=0.85).check(config=RunConfig(), episodes=10**9)


def test_a_q_table_holding_nan_or_inf_is_not_scored():
    """Was scored (0.0789, exit 0) after a w_sec = 1e308 run."""
    cfg = RunConfig()
    tables = build_tables(cfg)
    q = np.zeros((1, tables.n_uav, tables.n_eave, 5))
    exact_outcome(q, Variant(), tables)
    for bad in (np.nan, np.inf):
        q[0, 3, 2, 1] = bad
        with pytest.raises(RunFailed, match="not scored"):
            exact_outcome(q, Variant(), tables)


# ----------------------------------------------------------------------------- property
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

#: ``make test-fast`` loads the Hypothesis profile ``fast`` (tests/conftest.py): a tenth of the
#: examples
FAST = settings.get_current_profile_name() == "fast"

_values = st.one_of(st.none(), st.booleans(), st.integers(-3, 3), st.integers(-10**30, 10**30),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=3),
                    st.sampled_from([0.0, 1.0, 0.5, 1e308, -1e308, 1e-300, 2.0]),
                    st.lists(st.integers(), max_size=2), st.dictionaries(st.text(max_size=2),
                                                                         st.integers(), max_size=1))
_names = st.one_of(st.sampled_from([f.name for f in dataclasses.fields(Variant)]),
                   st.text(max_size=4))


@settings(max_examples=20 if FAST else 200, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(_names, _values, max_size=4), st.booleans())
def test_fuzz_learner_tables_clean_error_or_valid(table, with_config):
    """Any table: a one-line ConfigError, or a Variant that round-trips and (checked against the
    Sec. IV config) trains without overflow by the bounds."""
    cfg = RunConfig() if with_config else None
    try:
        v = Variant.from_dict(table, config=cfg)
    except ConfigError as exc:
        assert "\n" not in str(exc) and len(str(exc)) < 500, str(exc)
        return
    assert Variant.from_dict(v.to_dict(), config=cfg) == v


def test_to_dict_leaves_unused_new_options_out_and_round_trips():
    """A learner without slack feature or deadline keeps its old dict (task specs and their
    cached results stay valid); every variant round-trips."""
    from replication.learning.variant import NO_SHIELD
    assert "slack_levels" not in SOLVER.to_dict() and "deadline" not in Variant().to_dict()
    assert NO_SHIELD.to_dict()["slack_levels"] == 4 and NO_SHIELD.to_dict()["deadline"] == 1
    for v in (SOLVER, NO_SHIELD, Variant(deadline_penalty=5.0), NO_SHIELD.replace(deadline=0)):
        assert Variant.from_dict(v.to_dict()) == v and Variant(**v.to_dict()) == v
