"""``replication compare --eave-model``: the mobility study's rows (D37), bad names refused."""

import json

import pytest

from replication.cli import main
from replication.config import RunConfig
from replication.data import load_config
from replication.io.dataset.write import record_run

SMALL = """
[scenario]
plane_size_m = 20.0
uav_start_m = [-10.0, -10.0]
landing_m = [10.0, 5.0]
eave_points = 3
eave_start_m = [-5.0, -5.0]
flight_time_s = 12.0
eave_drift = "up"
eave_drift_bias = 0.7

[learning]
episodes = 200

[experiment]
eval_every = 0
"""


def cli(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.slow  # the solver's table-walk kernel, which no other fast test compiles
def test_compare_eave_model_rows(tmp_path, capsys):
    cfg = tmp_path / "small.toml"
    cfg.write_text(SMALL)
    code, out, err = cli(["compare", "--config", str(cfg), "--eave-model", "drift", "--json",
                          "--learners", "q_solver", "--seeds", "2", "--no-progress"], capsys)
    assert code == 0, err
    rows = json.loads(out)
    names = [r["policy"] for r in rows]
    assert names == ["online_optimum", "planner_uniform", "straight_line", "open_loop_optimum",
                     "q_solver"]
    by = {r["policy"]: r for r in rows}
    assert by["planner_uniform"]["exact_avg_secrecy_rate"] <= \
        by["online_optimum"]["exact_avg_secrecy_rate"]
    assert by["q_solver"]["n_seeds"] == 2 and by["q_solver"]["ci_over"] == "seeds"
    assert all(r["model"] == "drift" for r in rows)


def test_compare_bad_eave_model_is_one_line(capsys):
    code, out, err = cli(["compare", "--eave-model", "chase"], capsys)
    assert code == 2 and out == ""
    assert "--eave-model" in err and len(err.strip().splitlines()) == 1


def test_dataset_stores_a_non_default_model_only(tmp_path):
    small = RunConfig().replace(scenario={
        "plane_size_m": 20.0, "uav_start_m": [-10.0, -10.0], "landing_m": [10.0, 5.0],
        "eave_points": 3, "eave_start_m": [-5.0, -5.0], "flight_time_s": 12.0},
        learning={"episodes": 20}, experiment={"eval_every": 10, "eval_paths": 2})
    lazy = small.replace(scenario={"eave_model": "lazy", "eave_stay_p": 0.3},
                         experiment={"run": "lazy"})
    for cfg in (small, lazy):
        record_run(cfg, tmp_path, log_steps="none")
    stored = load_config(tmp_path / "lazy.mcap")
    assert stored == lazy and stored.scenario.eave_stay_p == 0.3
    assert load_config(tmp_path / "run.mcap") == small
    two = small.replace(scenario={"eave_count": 2}, experiment={"run": "two"})
    record_run(two, tmp_path, log_steps="none")
    stored = load_config(tmp_path / "two.mcap")
    assert stored == two and stored.scenario.eave_count == 2
