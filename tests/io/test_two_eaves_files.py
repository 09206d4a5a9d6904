"""The two dataset formats side by side: a one-eave dataset is format version 2 with exactly the
bytes it had before two-eave datasets existed (digests taken from the code before them), and
crafted or inconsistent files (a second eave in a one-eave file, an eave off its grid, a format
version, a config or a channel message that disagree) are one-line errors, exit 2 via the CLI."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
import numpy as np
from mcap.reader import make_reader

from replication import data
from replication.errors import DatasetError
from replication.io.dataset import codec, recorder, schema
from replication.io.dataset import write as dataset
from replication.io.dataset.checkpoint import TrackedFile
from replication.model.mdp import build_tables

TWO = {"eave_count": 2, "eave2_start_m": [5.0, 5.0]}
#: sha256 of the one-eave schema data and of a small one-eave run's records (messages in file
#: order with their channel, log time and sequence; attachments), from the code before two-eave
#: datasets existed.
GOLDEN_SCHEMA = "94294f4bb07ba5b9f1cc9f3c58d0b46ec18a58a1ce10a362bfc68a3ec7578ed4"
GOLDEN_RECORDS = "e690beefd40f461cd2c6e3c65d5f93b3a34ec270f7f3b8d8a72218b43f8d2ced"


# ----------------------------------------------------------------------------- one eave
def _records_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        reader = make_reader(f)
        for sch, ch, m in reader.iter_messages(log_time_order=False):
            h.update(f"{sch.name}|{ch.topic}|{m.log_time}|{m.sequence}|".encode() + m.data)
        for a in reader.iter_attachments():
            h.update(a.name.encode() + a.data)
    return h.hexdigest()


def test_one_eave_dataset_keeps_its_bytes(tmp_path, small_config):
    assert hashlib.sha256(schema.file_descriptor_set_bytes()).hexdigest() == GOLDEN_SCHEMA
    cfg = small_config(700, experiment={"eval_every": 250, "seed": 5})
    path = Path(dataset.record_run(cfg, tmp_path, rrd=False)["path"])
    assert _records_digest(path) == GOLDEN_RECORDS
    with open(path, "rb") as f:
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        summary = reader.get_summary()
    assert meta["run"]["format_version"] == "2"
    assert {s.name for s in summary.schemas.values()} == {
        schema.EPISODE, schema.EVALUATION, schema.EPISODE_SUMMARIES}
    assert {s.data for s in summary.schemas.values()} == {schema.file_descriptor_set_bytes(1)}
    assert "eave2_x" not in data.load_steps(path, [0])


# ----------------------------------------------------------------------------- the codec
@pytest.mark.parametrize("kind", ["episode", "evaluation"])
def test_two_eave_codec_equals_protobuf(kind):
    """The numba encoder writes eave 2 as SerializeToString of the two-eave message does
    (fields 15, 16 after 14), and the decoder reads both eaves back into rows 2-3 and 5-6."""
    n_e, n = 3, 6
    rng = np.random.default_rng(3)
    joint = rng.integers(0, n_e * n_e, (2, n)).astype(np.int32)
    # joint index e1 * 3 + e2 -> eave 1's x (and, swapped, eave 2's y) / eave 2's x (eave 1's y)
    e1x_lut = np.array([-5, 0, 5], np.int32)[np.arange(n_e * n_e) // n_e]
    e2x_lut = np.array([-5, 0, 5], np.int32)[np.arange(n_e * n_e) % n_e]
    uav = rng.integers(0, 4, (2, n)).astype(np.int32)
    ux = np.array([-10, -5, 0, 5], np.int32)
    action = rng.integers(-1, 5, (2, n)).astype(np.int8)
    reward = rng.normal(0, 9, (2, n)).astype(np.float32)
    sec = rng.random((2, n)).astype(np.float32)
    episode = kind == "episode"
    buf = np.zeros(2 * codec.max_message_bytes(n, 2), np.uint8)
    off = np.zeros(3, np.int64)
    key2 = np.array([0.5, 0.25]) if episode else np.array([0, 3], np.int64)
    codec.encode_rollouts(
        np.array([4, 9], np.int64), np.zeros(2, np.int64) if episode else key2,
        key2.view(np.uint64) if episode else np.zeros(2, np.uint64), episode,
        np.array([1.5, -2.0]).view(np.uint64), np.array([0.1, 0.0]).view(np.uint64),
        np.array([True, False]), np.array([5, 0], np.int64), np.array([5, 6], np.int64),
        np.array([True, True]), uav, joint, ux, ux[::-1].copy(), e1x_lut, e2x_lut, e2x_lut,
        e1x_lut, action, reward.view(np.uint8), sec.view(np.uint8), 0,
        np.zeros(2, np.int64), np.zeros(2, np.int64), buf, off)
    cls = schema.message_class(schema.EPISODE_TWO_EAVES if episode
                               else schema.EVALUATION_TWO_EAVES)
    keys = ("episode", "xi") if episode else ("train_episode", "path")
    for i in range(2):
        ref = cls(**{keys[0]: [4, 9][i], keys[1]: key2[i].item()},
                  episode_return=[1.5, -2.0][i], avg_secrecy_rate=[0.1, 0.0][i],
                  landed=[True, False][i], landing_slot=[5, 0][i], steps=[5, 6][i],
                  uav_x=ux[uav[i]].tolist(), uav_y=ux[::-1][uav[i]].tolist(),
                  eave_x=e1x_lut[joint[i]].tolist(), eave_y=e2x_lut[joint[i]].tolist(),
                  action=action[i].tolist(), reward=reward[i].tolist(),
                  secrecy_rate=sec[i].tolist(), eave2_x=e2x_lut[joint[i]].tolist(),
                  eave2_y=e1x_lut[joint[i]].tolist())
        assert buf[off[i]:off[i + 1]].tobytes() == ref.SerializeToString(), i
    ints, bits = np.zeros((2, 8), np.int64), np.zeros((2, 8), np.uint64)
    oi, of = np.zeros((7, 2, n), np.int32), np.zeros((2, 2, 4 * n), np.uint8)
    buf = np.frombuffer(buf.tobytes(), np.uint8)  # read-only, as the file reader hands it over
    code, _ = codec.decode_rollouts(buf, off[:2], np.diff(off), np.arange(2), n, 2, True, ints,
                                    bits, np.zeros(2, bool), oi, of)
    assert code == 0
    np.testing.assert_array_equal(oi[2], e1x_lut[joint])
    np.testing.assert_array_equal(oi[5], e2x_lut[joint])
    np.testing.assert_array_equal(oi[6], e1x_lut[joint])
    code, _ = codec.decode_rollouts(buf, off[:2], np.diff(off), np.arange(2), n, 1, False, ints,
                                    bits, np.zeros(2, bool), oi[:0], of[:0])
    assert code == codec.ERR_SECOND_EAVE


# ----------------------------------------------------------------------------- crafted files
def craft(path: Path, cfg, payload: bytes, meta: dict | None = None,
          episode_schema: str | None = None) -> Path:
    """A CRC-valid run file of ``cfg`` whose only /episode message is ``payload``
    (``meta`` overrides run-metadata fields, ``episode_schema`` the /episode channel's
    message)."""
    orig_meta, orig_schema = recorder.run_metadata, schema.episode_schema
    if meta:
        recorder.run_metadata = lambda *a: {**orig_meta(*a), **meta}
    if episode_schema:
        schema.episode_schema = lambda n: episode_schema
    try:
        with open(path, "wb") as f:
            rec = recorder.Recorder(cfg, build_tables(cfg), "all", TrackedFile(f), path.parent)
            rec.start()
            rec.writer.add_message(rec.channels["/episode"], 0, payload, 0, 0)
            rec.writer.finish()
    finally:
        recorder.run_metadata, schema.episode_schema = orig_meta, orig_schema
    return path


def episode_bytes(cfg, eave2=(5, 5), name=schema.EPISODE_TWO_EAVES) -> bytes:
    """One episode-0 message of N slots (UAV at its start, eave 1 at -5, -5, eave 2 at
    ``eave2``; ``eave2`` None: no second eave)."""
    n = cfg.scenario.n_slots
    kw = dict(episode=0, xi=1.0, uav_x=[-10] * n, uav_y=[-10] * n, eave_x=[-5] * n,
              eave_y=[-5] * n, action=[0] * n, reward=[0.0] * n, secrecy_rate=[0.0] * n)
    if eave2 is not None:
        kw.update(eave2_x=[eave2[0]] * n, eave2_y=[eave2[1]] * n)
    return schema.message_class(name)(**kw).SerializeToString()


@pytest.fixture(scope="module")
def one(small_config):
    return small_config(1, experiment={"eval_every": 0})


@pytest.fixture(scope="module")
def two(small_config):
    return small_config(1, scenario=TWO, experiment={"eval_every": 0})


def test_a_well_formed_crafted_two_eave_file_reads(tmp_path, two):
    st = data.load_steps(craft(tmp_path / "ok.mcap", two, episode_bytes(two)), [0])
    assert set(st["eave2_x"][0]) == {5} and set(st["eave_y"][0]) == {-5}


@pytest.mark.parametrize("case, needle", [
    ("second eave in a one-eave file", "a second eave's positions (fields 15-16) in a "
                                       "one-eave dataset"),
    ("eave 2 off the grid", "eave 2's eave2_x = 7 m in episode 0, slot 1, is not a "
                            "coordinate of the eave area"),
    ("eave 1 off the grid", "eave 1's eave_y = 1 m in episode 0, slot 1"),
    ("two-eave file without eave 2", "step array length differs"),
    ("version 2 with two eaves", "dataset format version '2' holds one eave, but the stored "
                                 "config has scenario.eave_count = 2"),
    ("version 3 with one eave", "dataset format version '3' holds two eaves, but the stored "
                                "config has scenario.eave_count = 1"),
    ("version 4", "this version of replication reads versions '2' and '3' only"),
    ("one-eave message on a two-eave channel", "channel /episode carries "
                                               "'replication.Episode' messages, not "
                                               "replication.EpisodeTwoEaves"),
    ("two-eave message on a one-eave channel", "channel /episode carries "
                                               "'replication.EpisodeTwoEaves' messages"),
])
def test_inconsistent_files_are_one_line_errors(tmp_path, one, two, case, needle):
    path = tmp_path / "bad.mcap"
    if case == "second eave in a one-eave file":
        craft(path, one, episode_bytes(one))
    elif case == "eave 2 off the grid":
        craft(path, two, episode_bytes(two, eave2=(7, 5)))
    elif case == "eave 1 off the grid":
        payload = episode_bytes(two)
        msg = schema.message_class(schema.EPISODE_TWO_EAVES).FromString(payload)
        msg.eave_y[0] = 1
        craft(path, two, msg.SerializeToString())
    elif case == "two-eave file without eave 2":
        craft(path, two, episode_bytes(two, eave2=None, name=schema.EPISODE))
    elif case == "version 2 with two eaves":
        craft(path, two, episode_bytes(two), meta={"format_version": "2"})
    elif case == "version 3 with one eave":
        craft(path, one, episode_bytes(one, eave2=None, name=schema.EPISODE),
              meta={"format_version": "3"})
    elif case == "version 4":
        craft(path, two, episode_bytes(two), meta={"format_version": "4"})
    elif case == "one-eave message on a two-eave channel":
        craft(path, two, episode_bytes(two), episode_schema=schema.EPISODE)
    else:
        craft(path, one, episode_bytes(one, eave2=None, name=schema.EPISODE),
              episode_schema=schema.EPISODE_TWO_EAVES)
    with pytest.raises(DatasetError) as e:
        data.load_steps(path, [0])
    assert "\n" not in str(e.value) and str(path) in str(e.value)
    assert needle in str(e.value)


def test_a_second_eave_off_its_grid_is_exit_2_in_view(tmp_path, small_config, monkeypatch,
                                                      run_cli):
    """A real two-eave run whose stored second eave is 1 m off its grid: ``replication view``
    exits 2 with one line naming the file and the position (and writes no recording)."""
    real = recorder.metre_tables

    def shifted(cfg, tables):
        ux, uy, ex, ey, e2x, e2y = real(cfg, tables)
        return ux, uy, ex, ey, e2x + 1, e2y

    monkeypatch.setattr(recorder, "metre_tables", shifted)
    cfg = small_config(50, scenario=TWO, experiment={"eval_every": 0})
    path = Path(dataset.record_run(cfg, tmp_path, rrd=False)["path"])
    monkeypatch.undo()
    res = run_cli(["view", path, "--episode", "3", "--out", tmp_path / "x.rrd", "--no-open"])
    assert res.code == 2 and str(path) in res.error and "eave 2's eave2_x = " in res.error
    assert not (tmp_path / "x.rrd").exists()
    version = craft(tmp_path / "v.mcap", cfg, episode_bytes(cfg), meta={"format_version": "2"})
    res = run_cli(["view", version, "--no-open", "--out", tmp_path / "y.rrd"])
    assert res.code == 2 and "holds one eave" in res.error
