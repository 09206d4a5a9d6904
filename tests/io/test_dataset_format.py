"""The MCAP file format: the numba protobuf codec against protobuf itself and against crafted
lengths, decoding with the plain ``mcap`` + ``mcap_protobuf`` readers (no project code), layout,
positions beyond int16, determinism."""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from google.protobuf import descriptor_pb2
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from replication.io.dataset import codec, schema
from replication.io.dataset import write as dataset

N = 12


def sha256(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ----------------------------------------------------------------------------- codec
def _encode(fields, key2_double=True, framed=False):
    """Encode rows given as a dict of arrays with the numba encoder (codec.encode_rollouts)."""
    n = len(fields["key1"])
    lut_x = np.array([-50, -5, 0, 5, 50, 63, -64, 64, -65, 1000, -100000, 7], np.int32)
    lut_y = lut_x[::-1].copy()
    buf = np.zeros(n * codec.max_message_bytes(N), np.uint8)
    off = np.zeros(n + 1, np.int64)
    f64 = np.float64
    k2 = np.asarray(fields["key2"], f64 if key2_double else np.int64)
    codec.encode_rollouts(
        np.asarray(fields["key1"], np.int64),
        np.zeros(n, np.int64) if key2_double else k2,
        k2.view(np.uint64) if key2_double else np.zeros(n, np.uint64), key2_double,
        np.asarray(fields["ret"], f64).view(np.uint64),
        np.asarray(fields["avg"], f64).view(np.uint64), np.asarray(fields["landed"], bool),
        np.asarray(fields["slot"], np.int64), np.asarray(fields["steps"], np.int64),
        np.asarray(fields["with_steps"], bool), fields["uav"], fields["eave"], lut_x, lut_y,
        lut_y, lut_x, np.zeros(0, np.int32), np.zeros(0, np.int32), fields["action"],
        fields["reward"].view(np.uint8),
        fields["secrecy"].view(np.uint8), 3 if framed else 0, np.arange(n, dtype=np.int64) + 7,
        np.arange(n, dtype=np.int64) * 10**9, buf, off)
    return buf, off, lut_x, lut_y


def _rows(n=6, seed=1):
    rng = np.random.default_rng(seed)
    f = {
        "key1": np.array([0, 1, 127, 128, 2**31, 2**32 - 1][:n]),
        "key2": np.array([0.0, -0.0, 0.1, -1e300, math.inf, 5e-324][:n]),
        "ret": np.array([0.0, 3000.0, -123.456, 1e-9, -0.0, math.nan][:n]),
        "avg": rng.random(n),
        "landed": np.array([False, True] * (n // 2)),
        "slot": np.array([0, 2, 199, 300, 16384, 0][:n]),
        "steps": np.array([0, 1, 199, 128, 0, 65535][:n]),
        "with_steps": np.array([True, True, False, True, True, True][:n]),
        # the dtypes of the kernel's arrays (EpisodeChunk, Rollouts), which the recorder encodes
        "uav": rng.integers(0, N, (n, N)).astype(np.int32),
        "eave": rng.integers(0, N, (n, N)).astype(np.int32),
        "action": rng.integers(-1, 5, (n, N)).astype(np.int8),
        "reward": rng.normal(0, 1000, (n, N)).astype(np.float32),
        "secrecy": rng.random((n, N)).astype(np.float32),
    }
    f["reward"][0, :3] = [0.0, -0.0, np.float32(np.nan)]
    f["action"][1, :] = -1
    return f


def _message(cls, f, i, lut_x, lut_y, key_names):
    kw = {key_names[0]: int(f["key1"][i]), key_names[1]: f["key2"][i].item(),
          "episode_return": float(f["ret"][i]), "avg_secrecy_rate": float(f["avg"][i]),
          "landed": bool(f["landed"][i]), "landing_slot": int(f["slot"][i]),
          "steps": int(f["steps"][i])}
    if f["with_steps"][i]:
        kw.update(uav_x=lut_x[f["uav"][i]].tolist(), uav_y=lut_y[f["uav"][i]].tolist(),
                  eave_x=lut_y[f["eave"][i]].tolist(), eave_y=lut_x[f["eave"][i]].tolist(),
                  action=f["action"][i].tolist(), reward=f["reward"][i].tolist(),
                  secrecy_rate=f["secrecy"][i].tolist())
    return cls(**kw)


@pytest.mark.parametrize("kind", ["episode", "evaluation"])
def test_encoder_bytes_equal_serialize_to_string(kind):
    """Field order ascending, proto3 defaults (incl. -0.0 vs 0.0) and packing as protobuf."""
    f = _rows()
    if kind == "evaluation":
        f["key2"] = np.array([0, 1, 99, 128, 3, 2**20])
        cls, names = schema.message_class(schema.EVALUATION), ("train_episode", "path")
    else:
        cls, names = schema.message_class(schema.EPISODE), ("episode", "xi")
    buf, off, lx, ly = _encode(f, key2_double=kind == "episode")
    for i in range(len(f["key1"])):
        ours = buf[off[i]:off[i + 1]].tobytes()
        ref = _message(cls, f, i, lx, ly, names)
        assert ours == ref.SerializeToString(), i
        back = cls.FromString(ours)  # and the real protobuf class decodes the same values
        assert back.landing_slot == f["slot"][i] and back.steps == f["steps"][i]
        assert getattr(back, names[0]) == f["key1"][i]
        if f["with_steps"][i]:
            assert list(back.uav_x) == lx[f["uav"][i]].tolist()
            assert list(back.eave_y) == lx[f["eave"][i]].tolist()
            assert list(back.action) == f["action"][i].tolist()
            np.testing.assert_array_equal(np.array(back.reward, np.float32), f["reward"][i])
            np.testing.assert_array_equal(np.array(back.secrecy_rate, np.float32),
                                          f["secrecy"][i])
        else:
            assert len(back.uav_x) == 0 and len(back.reward) == 0


def test_framed_records_equal_add_message_records():
    """With a channel id the encoder writes whole MCAP Message records."""
    from mcap.data_stream import RecordBuilder
    from mcap.records import Message

    f = _rows()
    plain, poff, _, _ = _encode(f)
    framed, foff, _, _ = _encode(f, framed=True)
    for i in range(len(f["key1"])):
        rb = RecordBuilder()
        Message(channel_id=3, log_time=i * 10**9, data=plain[poff[i]:poff[i + 1]].tobytes(),
                publish_time=i * 10**9, sequence=i + 7).write(rb)
        assert framed[foff[i]:foff[i + 1]].tobytes() == rb.end()


def test_decoder_reads_protobuf_output_packed_and_unpacked():
    """codec.decode_rollouts decodes SerializeToString output, also of non-packed encodings."""
    f = _rows()
    f["with_steps"][:] = True
    cls = schema.message_class(schema.EPISODE)
    buf, off, lx, ly = _encode(f)
    msgs = [_message(cls, f, i, lx, ly, ("episode", "xi")).SerializeToString()
            for i in range(len(f["key1"]))]
    # the same messages from a descriptor whose repeated fields are not packed
    fd = descriptor_pb2.FileDescriptorProto()
    fd.CopyFrom(schema.file_descriptor())
    fd.name, fd.package = "unpacked.proto", "unpacked"
    for m in fd.message_type:
        for fld in m.field:
            if fld.label == fld.LABEL_REPEATED:
                fld.options.packed = False
    from google.protobuf import descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    pool.Add(fd)
    ucls = message_factory.GetMessageClass(pool.FindMessageTypeByName("unpacked.Episode"))
    unpacked = [ucls.FromString(m).SerializeToString() for m in msgs]
    assert unpacked[0] != msgs[0]
    for blobs in (msgs, unpacked):
        data = np.frombuffer(b"".join(blobs), np.uint8)
        lengths = np.array([len(b) for b in blobs], np.int64)
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        n = len(blobs)
        ints = np.zeros((n, 8), np.int64)
        bits = np.zeros((n, 8), np.uint64)
        has = np.zeros(n, bool)
        oi = np.zeros((5, n, N), np.int32)
        of = np.zeros((2, n, N), np.float32)
        code, _ = codec.decode_rollouts(data, starts, lengths, np.arange(n), N, 1, True, ints,
                                       bits, has, oi, of.view(np.uint8))
        assert code == 0
        assert has.all()
        np.testing.assert_array_equal(ints[:, 1], f["key1"])
        np.testing.assert_array_equal(bits[:, 2], f["key2"].view(np.uint64))
        np.testing.assert_array_equal(bits[:, 3], f["ret"].view(np.uint64))
        np.testing.assert_array_equal(oi[0], lx[f["uav"]])
        np.testing.assert_array_equal(oi[3], lx[f["eave"]])
        np.testing.assert_array_equal(oi[4], f["action"])
        np.testing.assert_array_equal(of[0].view(np.uint32), f["reward"].view(np.uint32))
        # a truncated message is reported, not read past its end
        code, i = codec.decode_rollouts(data, starts, lengths - 3, np.arange(n), N, 1, True,
                                       ints, bits, has, oi, of.view(np.uint8))
        assert code < 0 and i == 0


#: varints of a LEN field: 2**64 - 1, and 2**63 (negative as an int64)
HUGE = bytes([0xFF] * 9 + [0x01])
BIG63 = bytes([0x80] * 9 + [0x01])


def test_decoders_refuse_lengths_beyond_the_buffer(fresh_python):
    """Crafted messages: LEN varints >= 2**63 (a step array, a float array, an unknown field),
    fixed64 / fixed32 fields cut at the end of the message, and an MCAP record length >= 2**63.
    codec.decode_rollouts and the container's scan_chunk return an error code (the unknown-field
    skip used to move to a huge negative offset and read there: SIGSEGV), in a fresh
    interpreter so that a crash is a return code. A uav_x array whose steps are not wanted is
    skipped, not decoded, and may succeed. tests/io/test_read.py puts such messages into
    CRC-valid files."""
    cases = {
        "unknown LEN 2**63": bytes([20 << 3 | 2]) + BIG63 + b"\x00" * 8,
        "unknown LEN 2**64-1": bytes([20 << 3 | 2]) + HUGE + b"\x00" * 8,
        "uav_x LEN 2**64-1": bytes([8 << 3 | 2]) + HUGE + b"\x02" * 8,
        "reward LEN 2**63": bytes([13 << 3 | 2]) + BIG63 + b"\x00" * 8,
        "unknown fixed64 cut": bytes([20 << 3 | 1]) + b"\x00" * 3,
        "unknown fixed32 cut": bytes([20 << 3 | 5]) + b"\x00",
        "field 1 fixed64 cut": bytes([1 << 3 | 1]) + b"\x00" * 3,
        "reward fixed32 cut": bytes([13 << 3 | 5]) + b"\x00",
    }
    proc = fresh_python(f"""
    import numpy as np
    from replication.io.dataset import codec
    from replication.io.mcap.reader import ERR_MALFORMED, scan_chunk
    cases = {cases!r}
    for name, msg in cases.items():
        for want in (True, False):
            buf = np.frombuffer(msg + b"\\x00" * 64, np.uint8)  # bytes after the message too
            n = 40
            out_int = np.zeros((5, 1, n), np.int32); out_f = np.zeros((2, 1, 4 * n), np.uint8)
            c, _ = codec.decode_rollouts(buf, np.array([0]), np.array([len(msg)]), np.array([0]),
                                         n, 1, want, np.zeros((1, 8), np.int64),
                                         np.zeros((1, 8), np.uint64), np.zeros(1, np.bool_),
                                         out_int, out_f)
            assert c < 0 or name.startswith("uav") and not want, (name, want, c)
    rec = bytes([5]) + (2**63 + 5).to_bytes(8, "little") + b"\\x00" * 40
    k = scan_chunk(np.frombuffer(rec, np.uint8), 1, np.zeros(4, np.int64),
                   np.zeros(4, np.int64), np.zeros(4, np.int64))
    assert k == ERR_MALFORMED, k
    print("ok")
    """)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", (proc.returncode, proc.stderr)


# ----------------------------------------------------------------------------- a real run
@pytest.fixture(scope="module")
def cfg(small_config):
    """The module's run: 2,500 episodes, evaluations every 700."""
    return small_config(2500, experiment={"eval_every": 700})


@pytest.fixture(scope="module")
def run(tmp_path_factory, cfg, reference_run):
    out = tmp_path_factory.mktemp("mcap")
    result = dataset.record_run(cfg, out, rrd=False)
    return {"path": out / "run.mcap", "result": result, "ref": reference_run(cfg)}


def _decoded(path, topic):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(ch, m, p) for _, ch, m, p in reader.iter_decoded_messages(topics=[topic])]


def test_plain_mcap_readers_decode_episodes(run, cfg):
    """Third-party readers only: every training episode, its summary and step arrays."""
    ref = run["ref"]
    msgs = _decoded(run["path"], "/episode")
    assert len(msgs) == cfg.learning.episodes
    s, summary = ref["steps"], ref["summary"]
    for ch, m, p in msgs[::97]:
        e = p.episode
        assert ch.message_encoding == "protobuf"
        assert m.log_time == m.publish_time == e * 10**9 and m.sequence == e
        assert p.xi == summary["xi"][e] and p.episode_return == summary["episode_return"][e]
        assert p.avg_secrecy_rate == summary["avg_secrecy_rate"][e]
        assert p.landed == summary["landed"][e]
        assert p.landing_slot == summary["landing_slot"][e] and p.steps == summary["steps"][e]
        assert list(p.uav_x) == s["uav_x"][e].tolist() and list(p.eave_y) == s["eave_y"][e].tolist()
        assert list(p.action) == s["action"][e].tolist()
        np.testing.assert_array_equal(np.array(p.reward, np.float32), s["reward"][e])
        np.testing.assert_array_equal(np.array(p.secrecy_rate, np.float32), s["secrecy_rate"][e])
        assert len(p.uav_y) == cfg.scenario.n_slots
    assert [p.episode for _, _, p in msgs] == list(range(cfg.learning.episodes))


def test_plain_mcap_readers_decode_summaries_and_evaluations(run, cfg):
    ref = run["ref"]
    blocks = _decoded(run["path"], "/episode_summary")
    ret = np.concatenate([np.array(p.episode_return) for _, _, p in blocks])
    np.testing.assert_array_equal(ret, ref["summary"]["episode_return"].to_numpy())
    assert [p.first_episode for _, _, p in blocks] == [0, 1000, 2000]
    evals = _decoded(run["path"], "/evaluation")
    assert sorted(ref["evals"]) == [700, 1400, 2100, 2500]
    assert len(evals) == 4 * cfg.experiment.eval_paths
    for _, m, p in evals:
        ro = ref["evals"][p.train_episode]
        assert m.log_time == p.train_episode * 10**9
        assert p.episode_return == ro.episode_return[p.path] and p.landed == ro.landed[p.path]
        assert list(p.action) == ro.action[p.path].tolist()
        assert p.steps == int((ro.action[p.path] >= 0).sum())


def test_header_metadata_attachments(run, cfg):
    with open(run["path"], "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        assert header.profile == "replication"
        assert header.library.startswith("replication-")
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        atts = {a.name: a for a in reader.iter_attachments()}
        summary = reader.get_summary()
    run_meta = meta["run"]
    assert json.loads(run_meta["config"]) == cfg.to_dict()
    for key in ("seed", "replication_version", "git_commit", "numpy", "numba", "log_steps"):
        assert run_meta[key], key
    assert run_meta["git_commit"].endswith("-tests")  # pinned by conftest
    assert float(meta["result"]["mean_return"]) == run["result"]["mean_return"]
    # 2,500 episodes: no 20,000-episode snapshot; config.json is the CRC-covered config copy
    assert set(atts) == {"config.json", "qtable/final.npy"}
    assert atts["config.json"].data == run_meta["config"].encode()
    assert run_meta["format_version"] == "2"
    import io

    q = np.load(io.BytesIO(atts["qtable/final.npy"].data))
    np.testing.assert_array_equal(q, run["ref"]["q"])
    schemas = {s.name for s in summary.schemas.values()}
    assert schemas == {schema.EPISODE, schema.EVALUATION, schema.EPISODE_SUMMARIES}
    assert all(s.encoding == "protobuf" for s in summary.schemas.values())
    assert {c.topic for c in summary.channels.values()} == {"/episode", "/episode_summary",
                                                            "/evaluation"}
    assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)
    # summaries and evaluations sit in chunks without step arrays
    by_id = {c.id: c.topic for c in summary.channels.values()}
    for ci in summary.chunk_indexes:
        topics = {by_id[c] for c in ci.message_index_offsets}
        assert len(topics) == 1, topics


def test_same_seed_same_bytes_other_seed_differs(tmp_path, run, cfg):
    dataset.record_run(cfg, tmp_path / "a", rrd=False)
    assert sha256(tmp_path / "a" / "run.mcap") == sha256(run["path"])
    dataset.record_run(cfg.replace(experiment={"seed": 1}), tmp_path / "b", rrd=False)
    assert sha256(tmp_path / "b" / "run.mcap") != sha256(run["path"])


def test_positions_beyond_int16_are_stored_exactly(tmp_path):
    """A 1000 m plane (201 x 201 = 40,401 points, more than an int16 holds): the start
    (400, 0) is stored as (400, 0) (it was (-225, -50) with int16 buffers)."""
    from replication import data
    from replication.config import RunConfig

    cfg = RunConfig().replace(scenario={"plane_size_m": 1000.0, "uav_start_m": [400.0, 0.0]},
                              learning={"episodes": 2},
                              experiment={"eval_every": 0, "eval_paths": 1})
    dataset.record_run(cfg, tmp_path, rrd=False)
    steps = data.load_steps(tmp_path / "run.mcap", [0, 1])
    assert (steps["uav_x"][:, 0] == 400).all() and (steps["uav_y"][:, 0] == 0).all()


def test_snapshots_and_time_aware_final_only(tmp_path, small_config):
    cfg = small_config(20_500, experiment={"eval_every": 0})
    dataset.record_run(cfg, tmp_path / "a", rrd=False, log_steps="none")
    with open(tmp_path / "a" / "run.mcap", "rb") as f:
        names = sorted(a.name for a in make_reader(f).iter_attachments())
    assert names == ["config.json", "qtable/episode-0020000.npy", "qtable/final.npy"]
    ta = small_config(20_500, learning={"time_aware": True}, experiment={"eval_every": 0})
    dataset.record_run(ta, tmp_path / "b", rrd=False, log_steps="none")
    with open(tmp_path / "b" / "run.mcap", "rb") as f:
        names = sorted(a.name for a in make_reader(f).iter_attachments())
    assert names == ["config.json", "qtable/final.npy"]


RERUN = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")


@pytest.mark.skipif(RERUN is None, reason="rerun CLI not installed")
def test_rerun_imports_the_mcap(run, tmp_path, cfg):
    """``rerun mcap convert`` decodes the protobuf channels without our code."""
    out = tmp_path / "converted.rrd"
    proc = subprocess.run([RERUN, "mcap", "convert", str(run["path"]), "-o", str(out)],
                          capture_output=True, text=True, timeout=120)
    if proc.returncode != 0 and "unrecognized" in proc.stderr:
        pytest.skip("this rerun CLI has no 'mcap convert'")
    assert proc.returncode == 0, proc.stderr
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for chunk in RrdReader(str(out)).stream():
        for name in chunk.to_record_batch().schema.names:
            if name.endswith(":message"):
                rows[name] = rows.get(name, 0) + chunk.num_rows
    assert rows == {"replication.Episode:message": cfg.learning.episodes,
                    "replication.EpisodeSummaries:message": 3,
                    "replication.Evaluation:message": 4 * cfg.experiment.eval_paths}, rows
