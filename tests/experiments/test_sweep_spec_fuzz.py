"""Hypothesis on sweep specs (:func:`replication.experiments.sweep.parse_spec`): a document
built from the bundled spec with any key replaced, added or dropped, and any value swapped for
hostile JSON/TOML values (NaN, infinities, huge integers, wrong types, nested junk), is either a
runnable :class:`SweepSpec` within the stated work limits or one ConfigError line; never another
exception."""

from __future__ import annotations

import copy
import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from replication.errors import ConfigError
from replication.experiments import sweep
from replication.experiments.common import read_toml

#: ``make test-fast`` loads the Hypothesis profile ``fast`` (tests/conftest.py): a tenth of the
#: examples
FAST = settings.get_current_profile_name() == "fast"
EXAMPLES = 6 if FAST else 60

_scalar = st.one_of(
    st.none(), st.booleans(), st.integers(-10**20, 10**20), st.integers(10**300, 10**301),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
    st.sampled_from([0, -1, 1, 2, 5, 200, 10**7, 0.5, "paper", "solver", "no_shield",
                     "scenario.altitude_m", "scenario.flight_time_s", "learning.gamma"]))
_value = st.recursive(_scalar, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=8)


def _bundled() -> dict:
    doc, _ = read_toml(None, sweep.BUNDLED, "sweep spec")
    return doc


def _paths(doc, prefix=()):
    """Every key path of the nested document (tables and their keys)."""
    for k, v in doc.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))


def _set(doc: dict, path: tuple, value) -> None:
    for k in path[:-1]:
        doc = doc[k]
    doc[path[-1]] = value


def _drop(doc: dict, path: tuple) -> None:
    for k in path[:-1]:
        doc = doc[k]
    del doc[path[-1]]


def _small(doc: dict) -> dict:
    """The bundled spec with few episodes and seeds, so that a valid draw parses quickly."""
    doc = copy.deepcopy(doc)
    doc.update(seeds=[0], episodes=100, paths=2)
    doc["factors"] = {k: v for k, v in list(doc["factors"].items())[:2]}
    return doc


BASE = _small(_bundled())
PATHS = sorted(_paths(BASE))


def _check(doc) -> None:
    try:
        spec = sweep.parse_spec(doc, "fuzz.toml")
    except ConfigError as exc:
        text = str(exc)
        assert text and "\n" not in text and "Traceback" not in text
        return
    assert spec.seeds and all(isinstance(s, int) for s in spec.seeds)
    assert spec.episodes >= 1 and spec.paths >= 1
    for level in spec.levels:
        assert math.isfinite(level.x)
        level.scenario.config.to_dict()  # a validated, serialisable config


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.sampled_from(PATHS), _value)
def test_any_value_at_any_key_is_a_spec_or_one_line(path, value):
    doc = copy.deepcopy(BASE)
    _set(doc, path, value)
    _check(doc)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.sampled_from(PATHS))
def test_a_dropped_key_is_a_spec_or_one_line(path):
    doc = copy.deepcopy(BASE)
    _drop(doc, path)
    _check(doc)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.sampled_from([p[:-1] for p in PATHS if len(p) > 1] + [()]),
       st.text(min_size=1, max_size=8), _value)
def test_an_added_key_is_a_spec_or_one_line(table, key, value):
    doc = copy.deepcopy(BASE)
    target = doc
    for k in table:
        target = target[k]
    if not isinstance(target, dict):
        return
    target[key] = value
    _check(doc)
