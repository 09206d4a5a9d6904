"""``replication train``: user errors exit 2 with one stderr line and write nothing; outputs are
not overwritten without --force; --json prints one summary line."""

import hashlib
import json
import subprocess
import sys

import numpy as np
import pytest

from replication.cli import main

SMALL_TOML = """\
[scenario]
plane_size_m = 20.0
uav_start_m = [-10.0, -10.0]
landing_m = [10.0, 5.0]
eave_points = 3
eave_start_m = [-5.0, -5.0]
flight_time_s = 40.0

[experiment]
eval_paths = 5
"""


def cli(argv, capsys):
    """Run the CLI in-process: (exit status, stdout, stderr)."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def snapshot(folder):
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def assert_user_error(code, out, err, field):
    assert code == 2
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert field in err, err
    assert "Traceback" not in err


# ----------------------------------------------------------------------------- user errors
#: (id, config TOML, field named on stderr)
BAD_CONFIGS = [
    ("alpha", "[learning]\nalpha = 1.5\n", "learning.alpha"),
    ("gamma", "[learning]\ngamma = 1.0\n", "learning.gamma"),
    ("start-off-plane", "[scenario]\nuav_start_m = [-60.0, 0.0]\n", "scenario.uav_start_m"),
    ("landing-off-grid", "[scenario]\nlanding_m = [30.0, 32.0]\n", "scenario.landing_m"),
    ("eave-area", "[scenario]\neave_points = 25\n", "scenario.eave_points"),
    ("eave-start", "[scenario]\neave_start_m = [20.0, 0.0]\n", "scenario.eave_start_m"),
    ("T-too-short", "[scenario]\nflight_time_s = 20.0\n", "scenario.flight_time_s"),
    ("episodes", "[learning]\nepisodes = 0\n", "learning.episodes"),
    ("unknown-top", "bogus = 1\n", "bogus"),
    ("unknown-in-section", "[reward]\nr_ff = 1.0\n", "reward.r_ff"),
    ("string-number", '[learning]\nalpha = "0.3"\n', "learning.alpha"),
    ("float-int", "[learning]\nepisodes = 10.0\n", "learning.episodes"),
    ("bool-number", "[reward]\nzeta = true\n", "reward.zeta"),
    ("non-finite", "[reward]\neta = nan\n", "reward.eta"),
    ("unparsable", "[learning\n", "cannot parse"),
]


@pytest.mark.parametrize("text, field", [c[1:] for c in BAD_CONFIGS],
                         ids=[c[0] for c in BAD_CONFIGS])
def test_bad_config_file_exit_2_nothing_written(tmp_path, capsys, text, field):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out_dir = tmp_path / "out"
    code, out, err = cli(["train", "--config", str(cfg), "--out", str(out_dir),
                          "--no-progress"], capsys)
    assert_user_error(code, out, err, field)
    assert not out_dir.exists()


def test_bad_extension_exit_2(tmp_path, capsys):
    cfg = tmp_path / "run.yaml"
    cfg.write_text("learning: {alpha: 0.1}\n")
    out_dir = tmp_path / "out"
    code, out, err = cli(["train", "--config", str(cfg), "--out", str(out_dir)], capsys)
    assert_user_error(code, out, err, "extension")
    assert not out_dir.exists()


def test_missing_config_file_exit_2(tmp_path, capsys):
    out_dir = tmp_path / "out"
    code, out, err = cli(["train", "--config", str(tmp_path / "nope.toml"), "--out",
                          str(out_dir)], capsys)
    assert_user_error(code, out, err, "nope.toml")
    assert not out_dir.exists()


@pytest.mark.parametrize("flags, field", [
    (["--alpha", "0"], "learning.alpha"),
    (["--gamma", "1.0"], "learning.gamma"),
    (["--episodes", "-5"], "learning.episodes"),
    (["--xi-f", "2"], "learning.xi_f"),
    (["--seed", "-1"], "experiment.seed"),
    (["--run", "a/b"], "experiment.run"),
    (["--alpha", "nan"], "learning.alpha"),
    (["--episodes", "1.5"], "--episodes"),  # argparse: not an int
    (["--alpha", "abc"], "--alpha"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_bad_flag_exit_2_nothing_written(tmp_path, capsys, flags, field):
    out_dir = tmp_path / "out"
    code, out, err = cli(["train", *flags, "--out", str(out_dir), "--no-progress"], capsys)
    assert_user_error(code, out, err, field)
    assert not out_dir.exists()


def test_flag_overrides_config_then_validates(tmp_path, capsys):
    # the file is valid, the flag makes it invalid: still one line naming the field
    cfg = tmp_path / "ok.toml"
    cfg.write_text("[learning]\nalpha = 0.1\n")
    out_dir = tmp_path / "out"
    code, out, err = cli(["train", "--config", str(cfg), "--alpha", "3", "--out",
                          str(out_dir)], capsys)
    assert_user_error(code, out, err, "learning.alpha")
    assert not out_dir.exists()


@pytest.mark.subprocess  # a CLI process
def test_subprocess_exit_status_and_one_stderr_line(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[learning]\ngamma = 1.5\n")
    out_dir = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "replication", "train", "--config", str(cfg),
                           "--out", str(out_dir)], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("replication: error: ") and "learning.gamma" in lines[0]
    assert not out_dir.exists()


# ----------------------------------------------------------------------------- real runs
@pytest.fixture
def small_config(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(SMALL_TOML)
    return p


def train_args(config, out_dir, *extra):
    return ["train", "--config", str(config), "--episodes", "300", "--out", str(out_dir),
            "--no-progress", *extra]


def load_npz(out_dir):
    """The run's stored summary columns, config JSON and final Q-table (from its .mcap)."""
    from replication import data

    files = sorted(out_dir.glob("*.mcap"))
    assert len(files) == 1, files
    ep = data.load_episodes(files[0])
    out = {c: ep[c].to_numpy() for c in ep.columns}
    out["config"] = data.load_config(files[0]).to_json()
    out["q"] = data.load_qtable(files[0])
    return out


def test_json_summary_line(tmp_path, capsys, small_config):
    out_dir = tmp_path / "out"
    code, out, err = cli(train_args(small_config, out_dir, "--json", "--seed", "5"), capsys)
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 1
    report = json.loads(lines[0])
    for key in ("mean_return", "landing_rate", "avg_secrecy_rate", "steps", "wall_s"):
        assert key in report, key
    assert isinstance(report["steps"], int) and report["steps"] > 0
    assert 0.0 <= report["landing_rate"] <= 1.0
    assert report["wall_s"] > 0
    # the figures agree with the stored per-episode summary (300 episodes < 1000-episode window)
    z = load_npz(out_dir)
    assert len(z["episode_return"]) == 300
    assert report["steps"] == int(z["steps"].sum())
    assert report["mean_return"] == pytest.approx(float(z["episode_return"].mean()), rel=1e-12)
    assert report["landing_rate"] == pytest.approx(float(z["landed"].mean()), rel=1e-12)
    assert report["avg_secrecy_rate"] == pytest.approx(float(z["avg_secrecy_rate"].mean()),
                                                       rel=1e-12)
    stored = json.loads(str(z["config"]))
    assert stored["experiment"]["seed"] == 5 and stored["learning"]["episodes"] == 300
    assert stored["scenario"]["plane_size_m"] == 20.0


def test_no_overwrite_without_force(tmp_path, capsys, small_config):
    out_dir = tmp_path / "out"
    code, _, err = cli(train_args(small_config, out_dir, "--seed", "1"), capsys)
    assert code == 0, err
    before = snapshot(out_dir)
    assert before
    # second run without --force: refused, nothing touched
    code, out, err = cli(train_args(small_config, out_dir, "--seed", "2"), capsys)
    assert_user_error(code, out, err, "already exists")
    assert snapshot(out_dir) == before
    assert json.loads(str(load_npz(out_dir)["config"]))["experiment"]["seed"] == 1
    # with --force the output is replaced by the new run
    code, out, err = cli(train_args(small_config, out_dir, "--seed", "2", "--force"), capsys)
    assert code == 0, err
    assert snapshot(out_dir) != before
    assert json.loads(str(load_npz(out_dir)["config"]))["experiment"]["seed"] == 2
    assert not list(out_dir.glob(".*tmp*"))  # no temporary files left behind


def test_flags_override_config_and_time_aware(tmp_path, capsys, small_config):
    out_dir = tmp_path / "out"
    code, out, err = cli(train_args(small_config, out_dir, "--alpha", "0.05", "--time-aware",
                                    "--run", "ta"), capsys)
    assert code == 0, err
    z = load_npz(out_dir)
    stored = json.loads(str(z["config"]))
    assert stored["experiment"]["run"] == "ta"
    assert stored["learning"]["alpha"] == 0.05 and stored["learning"]["time_aware"] is True
    # time-aware Q: one layer per decision slot (N - 1 = 39), 25 UAV x 9 eave points x 5
    assert z["q"].shape == (39, 25, 9, 5)
