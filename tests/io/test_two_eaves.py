"""Datasets of two eavesdroppers (D35, dataset format version 3): the positions read back are the
kernel's, the second eave walks as D36 says, every mobility model writes a dataset, replay and
resume reproduce the file, third-party readers see the second eave, and the Rerun recording
(``replication view``) draws it."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from replication import data
from replication.cli import main
from replication.io.dataset import schema
from replication.io.dataset import write as dataset
from replication.io.dataset.format import step_arrays
from replication.model import mobility
from replication.model.mdp import build_tables

EPISODES, EVAL_EVERY = 600, 200
TWO = {"eave_count": 2, "eave2_start_m": [5.0, 5.0]}


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def grid_index(grid, x, y) -> np.ndarray:
    """Eave lattice indices of positions in metres (the inverse of ``Grid.xy``)."""
    ix = np.rint(np.asarray(x) / grid.spacing + (grid.n - 1) / 2).astype(np.int64)
    iy = np.rint(np.asarray(y) / grid.spacing + (grid.n - 1) / 2).astype(np.int64)
    return ix * grid.n + iy


@pytest.fixture(scope="module")
def cfg(small_config):
    """Two eaves on the paper's walk in the small scenario (3 x 3 eave points), 600 episodes,
    evaluations of 5 paths every 200."""
    return small_config(EPISODES, scenario=TWO, experiment={"eval_every": EVAL_EVERY,
                                                            "run": "two"})


@pytest.fixture(scope="module")
def run(tmp_path_factory, cfg, reference_run):
    out = tmp_path_factory.mktemp("two")
    result = dataset.record_run(cfg, out, rrd_every=100)
    return {"path": Path(result["path"]), "rrd": Path(result["rrd"]), "ref": reference_run(cfg)}


# ----------------------------------------------------------------------------- round trip
def test_positions_read_back_are_the_kernels(run, cfg):
    ref = run["ref"]["steps"]
    st = data.load_steps(run["path"])
    assert set(step_arrays(2)) <= set(st) and {"eave2_x", "eave2_y"} <= set(ref)
    for name in step_arrays(2):
        assert st[name].shape == (EPISODES, cfg.scenario.n_slots), name
        np.testing.assert_array_equal(st[name], ref[name], err_msg=name)
    assert st["eave2_x"].dtype == np.int32
    # slot 1: eave 1 at eave_start_m, eave 2 at eave2_start_m; the two walks differ
    assert set(st["eave_x"][:, 0]) == {-5} and set(st["eave_y"][:, 0]) == {-5}
    assert set(st["eave2_x"][:, 0]) == {5} and set(st["eave2_y"][:, 0]) == {5}
    assert not np.array_equal(st["eave_x"] + 10, st["eave2_x"])
    # the joint index the kernel walked is e1 E + e2 of the two stored positions
    tables = run["ref"]["tables"]
    joint = (grid_index(tables.eave, st["eave_x"], st["eave_y"]) * tables.eave.size
             + grid_index(tables.eave, st["eave2_x"], st["eave2_y"]))
    np.testing.assert_array_equal(joint, run["ref"]["steps"]["eave"])
    frame = data.steps_frame(data.load_steps(run["path"], [3, 4]))
    assert list(frame.columns)[-2:] == ["eave2_x", "eave2_y"] and len(frame) == 2 * 40


def test_evaluations_read_back_are_the_rollouts(run):
    tables = run["ref"]["tables"]
    evals = run["ref"]["evals"]
    assert sorted(evals) == [200, 400, 600]
    got = data.load_evaluation_steps_many(run["path"], sorted(evals))
    for e, ro in evals.items():
        e1, e2 = mobility.split(tables, ro.eave)
        for name, (x, y) in (("eave", tables.eave.xy(e1)), ("eave2", tables.eave.xy(e2))):
            np.testing.assert_array_equal(got[e][f"{name}_x"], x)
            np.testing.assert_array_equal(got[e][f"{name}_y"], y)
        np.testing.assert_array_equal(got[e]["action"], ro.action)


@pytest.mark.parametrize("scenario", [
    {},
    {"eave_model": "lazy", "eave_stay_p": 0.5},
    {"eave_model": "drift", "eave_drift": "up", "eave_drift_bias": 0.5},
])
def test_second_eave_walks_as_d36_says(tmp_path, small_config, scenario):
    """Each stored eave moves by its own single-eave table of the model (D35: independent,
    the same model; D36: the training kernel's walk): observed frequencies of every eave's
    (next | current) against :func:`mobility.transition` of the one-eave model, and never a
    move the model forbids."""
    cfg = small_config(1500, scenario={**TWO, **scenario}, experiment={"eval_every": 0})
    st = data.load_steps(dataset.record_run(cfg, tmp_path, rrd=False)["path"])
    single = build_tables(cfg.replace(scenario={"eave_count": 1}))
    expect = mobility.transition(single)
    for k in ("eave", "eave2"):
        e = grid_index(single.eave, st[f"{k}_x"], st[f"{k}_y"])
        counts = np.zeros_like(expect)
        np.add.at(counts, (e[:, :-1].ravel(), e[:, 1:].ravel()), 1.0)
        n = counts.sum(axis=1, keepdims=True)
        seen = n[:, 0] > 1000
        assert seen.sum() >= 5, k
        freq = counts / np.maximum(n, 1)
        assert np.abs(freq - expect)[seen].max() < 0.05, k
        assert np.all(counts[expect == 0] == 0), k


@pytest.mark.parametrize("scenario", [
    {"eave_model": "uniform"},
    {"eave_model": "lazy", "eave_stay_p": 0.3},
    {"eave_model": "drift", "eave_drift": "left", "eave_drift_bias": 0.4},
    # slow: the only fast case of the pursuit walk's two-eave kernel (seconds to compile)
    pytest.param({"eave_model": "pursuit", "eave_pursuit_p": 0.5}, marks=pytest.mark.slow),
])
def test_every_model_writes_a_dataset_and_replays_it(tmp_path, small_config, scenario):
    """Each mobility model with two eaves: ``replication train`` writes a dataset whose config
    names the model; a summary-only file replays exactly the arrays the full file stores
    (pursuit has no fixed evaluation paths: eval_every = 0)."""
    every = 0 if scenario["eave_model"] == "pursuit" else 50
    cfg = small_config(120, scenario={**TWO, **scenario}, experiment={"eval_every": every})
    full = tmp_path / "full"
    assert main(["train", "--config", str(_toml(cfg, tmp_path)), "--out", str(full),
                 "--no-progress", "--no-rrd"]) == 0
    path = full / "run.mcap"
    assert data.load_config(path) == cfg
    assert data.run_info(path)["format_version"] == "3"
    assert data.run_info(path)["config"]["scenario"]["eave_count"] == 2
    sparse = dataset.record_run(cfg, tmp_path / "sparse", log_steps="none",
                                eval_steps="none", rrd=False)["path"]
    eps = [0, 77, 119]
    stored, replayed = data.load_steps(path, eps), data.load_steps(sparse, eps)
    for name in step_arrays(2):
        np.testing.assert_array_equal(replayed[name], stored[name], err_msg=name)
    if every:
        a = data.load_evaluation_steps(path, 100)
        b = data.load_evaluation_steps(sparse, 100)
        for name in step_arrays(2):
            np.testing.assert_array_equal(b[name], a[name], err_msg=name)


def _toml(cfg, folder: Path) -> Path:
    import tomli_w

    p = folder / "two.toml"
    p.write_text(tomli_w.dumps(cfg.to_dict()))
    return p


def test_pursuit_with_evaluations_is_refused_before_writing(tmp_path, small_config, run_cli):
    cfg = small_config(50, scenario={**TWO, "eave_model": "pursuit"},
                       experiment={"eval_every": 10})
    res = run_cli(["train", "--config", _toml(cfg, tmp_path), "--out", tmp_path / "o",
                   "--no-progress"])
    assert res.code == 2 and "eval_every = 0" in res.error
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- the file
def test_format_version_3_and_third_party_readers(run):
    with open(run["path"], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        names = {ch.topic: summary.schemas[ch.schema_id].name
                 for ch in summary.channels.values()}
        episodes = [p for _, _, _, p in reader.iter_decoded_messages(topics=["/episode"])]
    assert names == {"/episode": schema.EPISODE_TWO_EAVES,
                     "/evaluation": schema.EVALUATION_TWO_EAVES,
                     "/episode_summary": schema.EPISODE_SUMMARIES}
    assert {s.data for s in summary.schemas.values()} == {schema.file_descriptor_set_bytes(2)}
    assert schema.file_descriptor_set_bytes(2) != schema.file_descriptor_set_bytes(1)
    st = data.load_steps(run["path"])
    assert [p.episode for p in episodes] == list(range(EPISODES))
    for p in episodes[::53]:
        assert list(p.eave2_x) == st["eave2_x"][p.episode].tolist()
        assert list(p.eave2_y) == st["eave2_y"][p.episode].tolist()
        assert list(p.eave_x) == st["eave_x"][p.episode].tolist()
    assert data.run_info(run["path"])["format_version"] == "3"
    assert "eave2_x = 15" in schema.proto_source(2) and "eave2" not in schema.proto_source(1)


def test_interrupted_two_eave_run_resumes_to_the_same_bytes(tmp_path, small_config,
                                                            interrupt_at):
    cfg = small_config(12_000, scenario=TWO, experiment={"eval_every": 1000})
    ref = dataset.record_run(cfg, tmp_path / "ref", rrd=False)
    interrupt_at(11_000)  # after the checkpoint at 10,000
    with pytest.raises(KeyboardInterrupt):
        dataset.record_run(cfg, tmp_path / "cut", rrd=False)
    interrupt_at(None)
    assert (dataset.partial_dir(cfg, tmp_path / "cut") / "checkpoint.json").exists()
    out = dataset.record_run(cfg, tmp_path / "cut", rrd=False, resume=True)
    assert sha256(Path(out["path"])) == sha256(Path(ref["path"]))


# ----------------------------------------------------------------------------- Rerun
def _chunks(path: Path) -> dict[str, list]:
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for c in RrdReader(str(path)).stream():
        out.setdefault(c.entity_path, []).append(c)
    return out


def _positions(chunks, column: str) -> np.ndarray:
    return np.array([p for c in chunks if not c.is_static
                     for p in c.to_record_batch().column(column).to_pylist()])


def test_default_recording_draws_both_eaves(run, cfg):
    chunks = _chunks(run["rrd"])
    n = cfg.scenario.n_slots
    root = "/training/episode_000100"
    for leaf in ("eave", "eave2"):
        assert sum(c.num_rows for c in chunks[f"{root}/{leaf}"]) == n
    st = data.load_steps(run["path"], [100])
    got = _positions(chunks[f"{root}/eave2"], "Points3D:positions")
    assert got.shape == (n, 1, 3) and np.all(got[:, 0, 2] == 0)
    assert sorted(map(tuple, got[:, 0, :2])) == sorted(zip(st["eave2_x"][0].astype(float),
                                                           st["eave2_y"][0].astype(float)))
    # the path entity holds the UAV's, eave 1's and eave 2's strips
    strips = _positions(chunks[f"{root}/path"], "LineStrips3D:strips")
    assert len(strips[0]) == 3
    for kind in ("training", "evaluation"):
        assert f"/top/ground/{kind}/eave2" in chunks
    for e in ("/world/eave_start", "/world/eave2_start", "/top/ground/world/eave2_start"):
        assert all(c.is_static for c in chunks[e])
    label = chunks["/world/eave2_start"][0].to_record_batch()
    assert [v for col in label.schema.names if "labels" in col
            for v in label.column(col).to_pylist()[0]] == ["eave 2"]


def test_view_of_a_two_eave_dataset(run, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "sel.rrd"
    assert main(["view", str(run["path"]), "--episodes", "10:12", "--out", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    chunks = _chunks(out)
    for ep in ("episode_000010", "episode_000011"):
        assert f"/training/{ep}/eave2" in chunks and f"/training/{ep}/eave" in chunks


def test_one_eave_recording_has_no_second_eave(tmp_path, small_config):
    out = dataset.record_run(small_config(60, experiment={"eval_every": 30}), tmp_path,
                             rrd_every=20)
    assert not [e for e in _chunks(Path(out["rrd"])) if "eave2" in e or "eave_start" in e]
