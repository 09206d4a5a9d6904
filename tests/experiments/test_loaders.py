"""The loaders of replication/experiments: the training experiments (``experiments.load``), the
sweep spec (``experiments.sweep``) and the ablation plan (``experiments.ablation``). Every key of
every file is declared: a typo is a one-line error naming the file and the key path, never
silently ignored; the learner tables of the sweep and the ablation take the run config's limits
(memory estimate, extreme values)."""

from __future__ import annotations

from importlib import resources

import pytest

from replication import experiments
from replication.errors import ConfigError
from replication.experiments import ablation, sweep


def bundled(name: str) -> str:
    return resources.files("replication.experiments").joinpath(f"{name}.toml").read_text()


def _refused(load, tmp_path, name, text) -> str:
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        load(p)
    msg = str(e.value)
    assert "\n" not in msg and len(msg) < 500, msg
    return msg.replace(str(tmp_path) + "/", "")


# ----------------------------------------------------------------------------- experiments
def _experiment(p):
    return experiments.load(p.stem, path=p)


@pytest.mark.parametrize("name, change, message", [
    ("fig2", ("canonical_seed = 0", "canonical_seeds = 0"),
     "fig2.toml: canonical_seeds: unknown key (did you mean canonical_seed?)"),
    ("fig2", ("[base.learning]\nalpha", "[base.learning]\nalpah"),
     "fig2.toml: base.learning.alpah: unknown key (did you mean alpha?)"),
    ("fig2", ("[base.experiment]", "[base.experimant]"),
     "fig2.toml: base.experimant: unknown key (did you mean experiment?)"),
    ("fig2", ("[quick]\nepisodes", "[quick]\nepisode"),
     "fig2.toml: quick.episode: unknown key (did you mean episodes?)"),
    ("fig3_fig4", ('"learning.alpha" = [0.01', '"learning.alpah" = [0.01'),
     "fig3_fig4.toml: grid.learning.alpah: unknown config key (did you mean learning.alpha?)"),
    ("calibration", ('[quick]\nepisodes = 2000\nseeds = [100]\n"reward.zeta"',
                     '[quick]\nepisodes = 2000\nseeds = [100]\n"reward.zetta"'),
     "calibration.toml: quick.reward.zetta: unknown key (did you mean reward.zeta?)"),
    ("extensions", ("[variants.time_aware.learning]\ntime_aware",
                    "[variants.time_aware.learning]\ntime_awar"),
     "extensions.toml: variants.time_aware.learning.time_awar: unknown key (did you mean "
     "time_aware?)"),
    ("fig2", ("seeds = [0, 1, 2, 3", "seeds = [0, 0, 2, 3"), "fig2.toml: seeds: repeated"),
    ("fig2", ("canonical_seed = 0", "canonical_seed = 11"),
     "fig2.toml: canonical_seed: 11 is not one of the seeds"),
    ("fig3_fig4", ('canonical_log_steps = "every:100"', 'canonical_log_steps = "every:0"'),
     "fig3_fig4.toml: canonical_log_steps:"),
    ("fig3_fig4", ('"learning.alpha" = [0.01, 0.1, 0.3]', '"learning.alpha" = [0.01, 2.0]'),
     "fig3_fig4.toml: grid.learning.alpha = 2.0: learning.alpha: must be in (0, 1], got 2.0"),
    ("fig2", ("[base.learning]\nalpha = 0.3", "[base.learning]\nalpha = 3"),
     "fig2.toml: base.learning.alpha: must be in (0, 1], got 3"),
    ("fig2", ("[base.learning]\nalpha = 0.3", "[base.learning]\nxi_f = 1.0\nxi0 = 0.5"),
     "fig2.toml: base: learning.xi0: need 0 <= xi_f <= xi0 <= 1"),
])
def test_experiment_file_errors(tmp_path, name, change, message):
    text = bundled(name).replace(*change, 1)
    assert text != bundled(name)
    assert _refused(_experiment, tmp_path, name, text).startswith(message)


def test_bundled_experiments_load():
    for name in experiments.NAMES:
        for quick in (False, True):
            exp = experiments.load(name, quick=quick)
            assert exp.runs and all(r.config.experiment.name == name for r in exp.runs)


# ----------------------------------------------------------------------------- sweep spec
SPEC = """
seeds = [0]
episodes = 1000
paths = 10
path_seed = 1

[learners.ta]
preset = "solver"

[factors.altitude]
key = "scenario.altitude_m"
levels = [50]
"""


@pytest.mark.parametrize("change, message", [
    (("paths = 10", "paths = 10\nseed = 3"), "spec.toml: seed: unknown key (did you mean seeds?)"),
    (('preset = "solver"', 'preset = "solver"\ngama = 0.5'),
     "spec.toml: learners.ta.gama: unknown key (did you mean gamma?)"),
    (('preset = "solver"', 'preset = "solvr"'),
     "spec.toml: learners.ta.preset: must be one of 'no_shield', 'paper', 'solver', got 'solvr'"),
    (("levels = [50]", "levels = [50]\nlable = 'H'"),
     "spec.toml: factors.altitude.lable: unknown key (did you mean label?)"),
    (('key = "scenario.altitude_m"', 'key = "scenario.altitude"'),
     "spec.toml: factors.altitude.key: scenario.altitude: unknown config key (did you mean "
     "scenario.altitude_m?)"),
    (("levels = [50]", "levels = [50]\n[base.scenario]\naltitude = 3"),
     "spec.toml: base.scenario.altitude: unknown key (did you mean altitude_m?)"),
    (("levels = [50]", "levels = [50]\n[base.experiment]\nseed = 3"),
     "spec.toml: base.experiment: unknown key"),
    (("levels = [50]", "levels = [50]\n[quick.factors.altitude]\nlevel = [3]"),
     "spec.toml: quick.factors.altitude.level: unknown key (did you mean levels?)"),
    (("levels = [50]", "levels = [50]\n[quick]\nepisode = 3"),
     "spec.toml: quick.episode: unknown key (did you mean episodes?)"),
    (("seeds = [0]", "seeds = [0, 0]"), "spec.toml: seeds: repeated values"),
    (("path_seed = 1", "path_seed = -1"), "spec.toml: path_seed: must be >= 0, got -1"),
    (("paths = 10\n", ""), "spec.toml: missing key 'paths'"),
])
def test_sweep_spec_errors(tmp_path, change, message):
    text = SPEC.replace(*change, 1)
    assert text != SPEC
    assert _refused(sweep.load_spec, tmp_path, "spec", text).startswith(message)


def test_sweep_level_table_key_checked(tmp_path):
    text = SPEC.replace('key = "scenario.altitude_m"\nlevels = [50]',
                        'x = [1]\nlevels = [{"scenario.altitud_m" = 40}]')
    assert _refused(sweep.load_spec, tmp_path, "spec", text) == (
        "spec.toml: factors.altitude level 1: scenario.altitud_m: unknown config key (did you "
        "mean scenario.altitude_m?)")


def test_sweep_learner_time_aware_counts_in_memory(tmp_path, monkeypatch):
    """A time-aware learner's Q-table (334 MB here) counts in the memory estimate (it was left
    out, and the spec accepted under a 120 MB limit)."""
    monkeypatch.setenv("REPLICATION_MEMORY_LIMIT", "120M")
    p = tmp_path / "spec.toml"
    p.write_text(SPEC)
    sweep.load_spec(p)
    msg = _refused(sweep.load_spec, tmp_path, "spec",
                   SPEC.replace('preset = "solver"', 'preset = "solver"\ntime_aware = true'))
    assert msg.startswith("spec.toml: factors.altitude level 50: learners.ta.time_aware: the run "
                          "would need about "), msg


@pytest.mark.parametrize("option", ["q0", "r_f", "w_sec"])
def test_sweep_learner_extreme_values_refused(tmp_path, option):
    """q0, r_f, w_sec of 1e308 in a sweep learner are refused as train refuses them (they were
    accepted; with w_sec = 1e308 the Q-table held NaN and inf and was scored)."""
    text = SPEC.replace('preset = "solver"', f'preset = "solver"\n{option} = 1e308')
    msg = _refused(sweep.load_spec, tmp_path, "spec", text)
    assert msg.startswith(f"spec.toml: factors.altitude level 50: learners.ta.{option}: ") and \
        "may reach" in msg, msg


# ----------------------------------------------------------------------------- ablation plan
def _plan(p):
    return ablation.load_plan(path=p)


@pytest.mark.parametrize("change, message", [
    (("episodes = 200000", "episode = 200000"), "ablation.toml: episode: unknown key (did you mean "
                                               "episodes?)"),
    (("[rows.P1]\nwhat", "[rows.P1]\nwhta"), "ablation.toml: rows.P1.whta: unknown key (did you "
                                             "mean what?)"),
    (("learner = { mask = true }", "lerner = { mask = true }"),
     "ablation.toml: rows.P1.lerner: unknown key (did you mean learner?)"),
    (("learner = { mask = true }", "learner = { maks = true }"),
     "ablation.toml: rows.P1.learner.maks: unknown key (did you mean mask?)"),
    (("learner = { mask = true }", "learner = { mask = 1 }"),
     "ablation.toml: rows.P1.learner.mask: expected true/false, got 1"),
    (('rows = ["P0", "P1", "P5", "S10", "N0", "N4"]', 'rows = ["P0", "P1", "P5", "S99"]'),
     "ablation.toml: quick.rows: no row 'S99'"),
    (('[sample_efficiency.quick]\nrows', '[sample_efficiency.quick]\nrow'),
     "ablation.toml: sample_efficiency.quick.row: unknown key (did you mean rows?)"),
    (('[sample_efficiency]\nrows = ["P0", "P4", "P5", "N0"]', '[sample_efficiency]\nrows = ["P9"]'),
     "ablation.toml: sample_efficiency.rows: no row 'P9'"),
    (('base = "solver"\nlearner = {}', 'base = "solvr"\nlearner = {}'),
     "ablation.toml: rows.P5.base: must be one of 'no_shield', 'paper', 'solver', got 'solvr'"),
    (("max_budget = { N0 = 200000 }", "max_budget = { N9 = 200000 }"),
     "ablation.toml: sample_efficiency.max_budget: no row 'N9'"),
    (("learner = { c_rd = 0.0 }", "learner = { c_rd = 0.0, w_sec = 1e308 }"),
     "ablation.toml: rows.A1.learner.w_sec: an episode return may reach"),
])
def test_ablation_plan_errors(tmp_path, change, message):
    text = bundled("ablation").replace(*change, 1)
    assert text != bundled("ablation")
    assert _refused(_plan, tmp_path, "ablation", text).startswith(message)


def test_ablation_plan_time_aware_row_counts_in_memory(monkeypatch):
    """The plan's time-aware rows (S10, S11) are checked against the config they train on, the
    same memory estimate as a run config's."""
    monkeypatch.setenv("REPLICATION_MEMORY_LIMIT", "120M")
    with pytest.raises(ConfigError, match=r"^ablation\.toml: rows\.S10\.learner\.time_aware: the "
                                          r"run would need about"):
        ablation.load_plan()


# ----------------------------------------------------------------------------- property
import tomllib  # noqa: E402

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

#: ``make test-fast`` loads the Hypothesis profile ``fast`` (tests/conftest.py): a tenth of the
#: examples
FAST = settings.get_current_profile_name() == "fast"


def _paths(d, prefix=()):
    for k, v in d.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))


_junk = st.one_of(st.none(), st.booleans(), st.integers(-2, 10**6), st.floats(), st.text(max_size=3),
                  st.lists(st.integers(-1, 3), max_size=3), st.dictionaries(st.text(max_size=3),
                                                                           st.integers(), max_size=2))


@settings(max_examples=12 if FAST else 120, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_fuzz_mutated_documents_clean_error_or_valid(data):
    """The bundled sweep spec, ablation plan and an experiment file with one key replaced by
    junk, deleted or renamed: a one-line ConfigError or a valid result."""
    kind = data.draw(st.sampled_from(["sensitivity", "ablation", "fig3_fig4"]))
    doc = tomllib.loads(bundled(kind))
    path = data.draw(st.sampled_from(list(_paths(doc))))
    node = doc
    for k in path[:-1]:
        node = node[k]
    how = data.draw(st.sampled_from(["junk", "delete", "rename"]))
    if how == "junk":
        node[path[-1]] = data.draw(_junk)
    elif how == "delete":
        del node[path[-1]]
    else:
        node[path[-1] + data.draw(st.sampled_from(["s", "_", "\n"]))] = node.pop(path[-1])
    quick = data.draw(st.booleans())
    try:
        if kind == "sensitivity":
            sweep.parse_spec(doc, "spec.toml", quick)
        elif kind == "ablation":
            ablation.parse_plan(doc, "ablation.toml", quick)
        else:
            experiments.parse(doc, kind, quick)
    except ConfigError as exc:
        assert "\n" not in str(exc) and len(str(exc)) < 600, str(exc)
