"""Exact replay (replication.io.dataset.replay): a run stored with summaries only, or with every
K-th episode's steps, gives the same per-slot arrays as the fully logged run of the same config
and seed, for training episodes and greedy evaluations; a file whose stored summaries the replay
does not reproduce is refused with one line; ``replication view`` shows replayed flights."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from replication import data
from replication.cli import main
from replication.errors import DatasetError
from replication.io.dataset import metadata, recorder, replay
from replication.io.dataset.write import record_run

EPISODES = 1200
FIRST, MIDDLE, LAST = 0, EPISODES // 2 + 1, EPISODES - 1


@pytest.fixture(scope="module")
def cfg(small_config):
    """The module's run: EPISODES episodes, evaluations every 300."""
    return small_config(EPISODES, experiment={"eval_every": 300})


@pytest.fixture(scope="module")
def runs(tmp_path_factory, cfg):
    """The same config and seed written fully logged, summary-only and every:7."""
    root = tmp_path_factory.mktemp("replay")
    out = {}
    for name, kw in {"all": {}, "none": {"log_steps": "none", "eval_steps": "none"},
                     "every": {"log_steps": "every:7"}}.items():
        out[name] = Path(record_run(cfg, root / name, rrd=False, **kw)["path"])
    return out


def assert_same_arrays(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert np.asarray(a[k]).dtype == np.asarray(b[k]).dtype, k
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize("kind", ["none", "every"])
@pytest.mark.parametrize("episodes", [[FIRST], [MIDDLE], [LAST], [LAST, 3, FIRST, MIDDLE, 701]],
                         ids=["first", "middle", "last", "any-order"])
def test_load_steps_replays_what_the_file_does_not_store(runs, kind, episodes):
    assert_same_arrays(data.load_steps(runs[kind], episodes), data.load_steps(runs["all"],
                                                                              episodes))


def test_replay_counts_and_repeats(runs, cfg):
    info = data.run_info(runs["none"])
    assert info["message_counts"].get("/episode", 0) == 0  # format 2: summaries only
    assert data.run_info(runs["every"])["message_counts"]["/episode"] == len(range(0, EPISODES, 7))
    assert data.load_steps(runs["none"])["uav_x"].shape == (0, cfg.scenario.n_slots)
    with pytest.raises(ValueError, match="must not repeat"):
        data.load_steps(runs["none"], [5, 5])
    with pytest.raises(DatasetError, match="no episode 1200"):
        data.load_steps(runs["none"], [1200])


@pytest.mark.parametrize("train_episode", [300, 600, EPISODES], ids=["first", "middle", "last"])
def test_evaluation_steps_are_replayed(runs, train_episode):
    assert data.run_info(runs["none"])["eval_steps"] == "none"
    assert_same_arrays(data.load_evaluation_steps(runs["none"], train_episode),
                       data.load_evaluation_steps(runs["all"], train_episode))


def test_several_evaluations_in_any_order(runs):
    got = data.load_evaluation_steps_many(runs["none"], [EPISODES, 300, 900], n_paths=2)
    ref = data.load_evaluation_steps_many(runs["all"], [900, EPISODES, 300], n_paths=2)
    assert sorted(got) == [300, 900, EPISODES]
    for e in ref:
        assert_same_arrays(got[e], ref[e])
    with pytest.raises(DatasetError, match="no evaluation after 100 episodes"):
        data.load_evaluation_steps(runs["none"], 100)


@pytest.mark.parametrize("kind", ["none", "every", "all"])
def test_flights_and_evaluations_in_one_replay(runs, kind, monkeypatch):
    """load_flights = load_steps + load_evaluation_steps_many, with at most one replay."""
    episodes, evals = [LAST, 3, MIDDLE], [900, 300]
    steps = data.load_steps(runs[kind], episodes)
    found = data.load_evaluation_steps_many(runs[kind], evals, n_paths=2)
    calls = []
    real = replay.replay
    monkeypatch.setattr(replay, "replay", lambda *a, **k: calls.append(k) or real(*a, **k))
    got_steps, got_found = data.load_flights(runs[kind], episodes, evals, n_paths=2)
    assert len(calls) == (0 if kind == "all" else 1)
    if kind == "none":  # one replay up to the last requested episode serves both
        assert sorted(calls[0]["evaluations"]) == sorted(evals) and len(calls[0]["episodes"]) == 3
    assert_same_arrays(got_steps, steps)
    assert sorted(got_found) == sorted(found)
    for e in found:
        assert_same_arrays(got_found[e], found[e])
    assert data.load_flights(runs[kind], [5])[1] == {}  # no evaluations asked for


def test_default_recording_replays_once(runs, tmp_path, monkeypatch):
    from replication.io.rerun.recording import write_run_recording

    calls = []
    real = replay.replay
    monkeypatch.setattr(replay, "replay", lambda *a, **k: calls.append(k) or real(*a, **k))
    stats = write_run_recording(runs["none"], tmp_path / "run.rrd", every=400, n_paths=2)
    assert len(calls) == 1 and calls[0]["evaluations"] and len(calls[0]["episodes"])
    assert stats.replayed_flights > 0 and stats.replayed_evaluations > 0


def test_evaluations_without_steps_are_smaller(runs):
    ev_all = data.load_evaluations(runs["all"])
    ev_none = data.load_evaluations(runs["none"])
    assert ev_all.equals(ev_none)  # the scalars are all stored
    assert runs["none"].stat().st_size < runs["all"].stat().st_size / 3


# ----------------------------------------------------------------------------- refusals
def test_altered_summary_is_refused(tmp_path, monkeypatch, cfg):
    """A file whose /episode_summary holds one value the replay does not reproduce (one ulp
    off) is refused for every episode at or after it, with one line naming it."""
    orig = recorder.Recorder.summary_arrays

    def altered(self):
        s = orig(self)
        if len(s["avg_secrecy_rate"]) > 700:
            v = s["avg_secrecy_rate"]
            v[700] = np.nextafter(v[700], np.inf)
        return s

    monkeypatch.setattr(recorder.Recorder, "summary_arrays", altered)
    p = Path(record_run(cfg, tmp_path, rrd=False, log_steps="none", eval_steps="none")["path"])
    monkeypatch.undo()
    assert data.load_steps(p, [699])["uav_x"].shape == (1, cfg.scenario.n_slots)
    for call in (lambda: data.load_steps(p, [900, 3]),
                 lambda: data.load_evaluation_steps(p, 900)):
        with pytest.raises(DatasetError) as exc:
            call()
        msg = str(exc.value)
        assert "\n" not in msg and str(p) in msg, msg
        assert "episode 700" in msg and "avg_secrecy_rate" in msg, msg


def test_altered_evaluation_is_refused(tmp_path, monkeypatch, cfg):
    orig = recorder.Recorder.on_eval

    def on_eval(self, episode, ro):
        if episode == 600:
            ro = ro._replace(landing_slot=ro.landing_slot.copy())
            ro.landing_slot[1] += 1
        orig(self, episode, ro)

    monkeypatch.setattr(recorder.Recorder, "on_eval", on_eval)
    p = Path(record_run(cfg, tmp_path, rrd=False, log_steps="none", eval_steps="none")["path"])
    monkeypatch.undo()
    data.load_evaluation_steps(p, 300)
    with pytest.raises(DatasetError, match=r"evaluation after 600 episodes \(path 1\).*"
                                           "landing_slot"):
        data.load_evaluation_steps(p, 600)


def test_unknown_format_version_is_refused(tmp_path, monkeypatch, small_config):
    monkeypatch.setattr(metadata, "format_version", lambda eave_count: "99")
    p = record_run(small_config(50), tmp_path, rrd=False)["path"]
    with pytest.raises(DatasetError, match="dataset format version '99'"):
        data.load_episodes(p)


def test_bad_eval_steps_value_is_refused(tmp_path, small_config):
    from replication.errors import ConfigError

    with pytest.raises(ConfigError, match="eval_steps"):
        record_run(small_config(50), tmp_path, rrd=False, eval_steps="some")


# ----------------------------------------------------------------------------- view
def test_view_shows_a_replayed_flight(runs, tmp_path, capsys, monkeypatch):
    from rerun.chunk import RrdReader

    monkeypatch.setattr(replay, "PROGRESS_DELAY_S", 0.0)  # show the progress line at once
    out = tmp_path / "last.rrd"
    assert main(["view", str(runs["none"]), "--episode", str(LAST), "--out", str(out),
                 "--no-open"]) == 0
    cap = capsys.readouterr()
    assert "1 training flight," in cap.out and "replayed: 1 training flight, 1 evaluation" \
        in cap.out, cap.out
    assert "replaying" in cap.err
    entities = {c.entity_path for c in RrdReader(str(out)).stream()}
    assert any(e.startswith(f"/training/episode_{LAST:06d}") for e in entities), entities
    assert any("__properties" in e and "replay" in e for e in entities), entities
