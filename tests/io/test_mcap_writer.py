"""The project's MCAP writer (replication.io.mcap.writer) == mcap 1.6's Writer(chunk_size,
ZSTD), byte for byte; its state survives JSON + npz (no pickle) and a hostile state is refused
with a one-line ValueError."""

from __future__ import annotations

import copy
import hashlib
import io
import json
import random
import struct
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from replication.io.dataset import write as dataset
from replication.io.mcap.writer import McapWriter


def frame(channel_id, msgs):
    """Message records (as codec.encode_rollouts frames them) + offsets + log times."""
    blob, offs = bytearray(), [0]
    for seq, t, pub, data in msgs:
        blob += struct.pack("<BQHIQQ", 5, 22 + len(data), channel_id, seq, t, pub) + data
        offs.append(len(blob))
    return bytes(blob), np.array(offs, np.int64), np.array([m[1] for m in msgs], np.uint64)


def dump(state) -> bytes:
    """state -> bytes with json.dumps + np.savez(allow_pickle=False), as a checkpoint would."""
    bio = io.BytesIO()
    js = np.frombuffer(json.dumps(state["json"]).encode(), np.uint8)
    np.savez(bio, __json__=js, allow_pickle=False, **state["arrays"])
    return bio.getvalue()


def load(raw: bytes) -> dict:
    with np.load(io.BytesIO(raw), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "__json__"}
        return {"json": json.loads(z["__json__"].tobytes()), "arrays": arrays}


def random_ops(seed: int, chunk_size: int) -> list:
    r = random.Random(seed)
    ops = [("start", "prof" * r.randint(0, 1), f"lib-{seed}")]
    n_sch, n_ch = 0, 0

    def data(n):
        return r.randbytes(n) if r.random() < 0.5 else bytes([r.randrange(4)]) * n

    def size():
        c = r.random()
        if c < 0.1:
            return chunk_size + r.randint(-40, 40) if chunk_size > 40 else r.randint(0, 80)
        if c < 0.15:
            return 0
        return r.randint(0, max(1, chunk_size // r.choice([3, 10, 100])))

    for _ in range(r.randint(1, 3)):
        n_sch += 1
        ops.append(("schema", f"s{n_sch}", r.choice(["protobuf", "", "jsonschema"]), data(50)))
    for _ in range(r.randint(1, 40)):
        n_ch += 1
        meta = {f"k{i}é": str(r.random()) for i in range(r.randint(0, 3))}
        ops.append(("channel", f"/t{n_ch}", "protobuf", r.randint(0, n_sch), meta))
    for _ in range(r.randint(0, 120)):
        c = r.random()
        ch = r.randint(1, n_ch)
        t = r.choice([r.randrange(1 << 63), r.randrange(1000), 0, (1 << 64) - 1])
        if c < 0.35:
            ops.append(("message", ch, t, data(size()), r.randrange(1 << 64),
                        r.randrange(1 << 32)))
        elif c < 0.6:
            msgs = [(r.randrange(1 << 32),
                     r.choice([min(t + k, (1 << 64) - 1), r.randrange(1 << 62)]),
                     r.randrange(1 << 64), data(size())) for k in range(r.randint(0, 300))]
            ops.append(("records", ch, *frame(ch, msgs)))
        elif c < 0.7:
            ops.append(("flush",))
        elif c < 0.78:
            ops.append(("attachment", r.randrange(1 << 64), r.randrange(1 << 64),
                        f"a{r.random()}.bin", r.choice(["", "application/x-npy"]),
                        data(r.randint(0, 3 * chunk_size))))
        elif c < 0.85:
            ops.append(("metadata", f"m{r.randrange(9)}",
                        {f"k{i}": "v" * r.randint(0, 20) + "ü" for i in range(r.randint(0, 4))}))
        elif c < 0.9:
            n_ch += 1
            ops.append(("channel", f"/late{n_ch}", "cdr", r.randint(0, n_sch), {}))
        elif c < 0.92 and n_sch < 5:
            n_sch += 1
            ops.append(("schema", f"s{n_sch}", "ros2msg", data(r.randint(0, chunk_size))))
        else:
            ops += [("flush",), ("checkpoint",)]
    if r.random() < 0.3:  # a channel with no message after it: only in the summary
        ops.append(("channel", "/unused", "protobuf", 0, {}))
        ops += [("flush",), ("checkpoint",)]
    return ops


def apply(w, op, reference: bool):
    kind, *a = op
    if kind == "start":
        w.start(profile=a[0], library=a[1])
    elif kind == "schema":
        w.register_schema(name=a[0], encoding=a[1], data=a[2])
    elif kind == "channel":
        w.register_channel(a[0], a[1], a[2], a[3])
    elif kind == "message":
        w.add_message(a[0], a[1], a[2], a[3], a[4])
    elif kind == "records":
        ch, blob, off, times = a
        if not reference:
            return w.add_records(ch, blob, off, times)
        for x, y in zip(off[:-1].tolist(), off[1:].tolist()):
            _, _, _, seq, t, pub = struct.unpack_from("<BQHIQQ", blob, x)
            w.add_message(ch, t, blob[x + 31:y], pub, seq)
    elif kind == "flush":
        w.flush()
    elif kind == "attachment":
        w.add_attachment(*a)
    elif kind == "metadata":
        w.add_metadata(*a)


def write_reference(ops, chunk_size) -> bytes:
    bio = io.BytesIO()
    w = Writer(bio, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    for op in ops:
        apply(w, op, True)
    w.finish()
    return bio.getvalue()


def write_ours(ops, chunk_size, resume: bool) -> tuple[bytes, int]:
    bio = io.BytesIO()
    w = McapWriter(bio, chunk_size=chunk_size)
    restores = 0
    for op in ops:
        if op[0] == "checkpoint" and resume:
            raw, prefix = dump(w.state()), bio.getvalue()
            bio = io.BytesIO(prefix)
            bio.seek(0, 2)
            w = McapWriter.restore(bio, load(raw))
            restores += 1
        apply(w, op, False)
    w.finish()
    return bio.getvalue(), restores


# 1 MiB chunks (the default) with attachments of up to 3 MiB take seconds per seed: `slow`;
# `make test-fast` writes every other chunk size for one seed
@pytest.mark.parametrize("chunk_size", [pytest.param(1 << 20, marks=pytest.mark.slow), 4096, 100,
                                        1])
@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow),
                                  pytest.param(2, marks=pytest.mark.slow)])
def test_random_calls_byte_identical(seed, chunk_size):
    ops = random_ops(seed * 7 + chunk_size, chunk_size)
    ref = write_reference(ops, chunk_size)
    ours, _ = write_ours(ops, chunk_size, resume=False)
    assert ours == ref
    resumed, _ = write_ours(ops, chunk_size, resume=True)
    assert resumed == ref
    list(make_reader(io.BytesIO(ours)).iter_messages())  # and mcap reads it


def test_edge_cases_byte_identical():
    big = (1 << 20)
    cases = [
        [("start", "", "")],  # header only, no schema, no message
        [("start", "p", "l"), ("schema", "s", "e", b"x"), ("channel", "/a", "j", 1, {}),
         ("flush",), ("flush",)],  # empty chunks
        [("start", "p", "l"), ("channel", "/a", "j", 0, {"a": "b"}),
         ("message", 1, 5, b"\0" * (big - 80), 5, 1), ("message", 1, 3, b"y" * 60, 3, 2),
         ("message", 1, 9, b"z", 9, 3), ("attachment", 1, 2, "n", "m", b"d" * 10),
         ("records", 1, *frame(1, [(k, k, k, b"r" * (big // 7)) for k in range(30)])),
         ("metadata", "x", {}), ("flush",), ("checkpoint",), ("records", 1, *frame(1, []))],
    ]
    for ops in cases:
        ref = write_reference(ops, big)
        assert write_ours(ops, big, False)[0] == ref
        assert write_ours(ops, big, True)[0] == ref


def test_state_is_plain_json_and_uint_arrays():
    ops = random_ops(3, 4096)
    bio = io.BytesIO()
    w = McapWriter(bio, chunk_size=4096)
    for op in ops:
        if op[0] != "checkpoint":
            apply(w, op, False)
    w.flush()
    st = w.state()
    json.dumps(st["json"], allow_nan=False)
    assert all(a.dtype in (np.uint8, np.uint64) for a in st["arrays"].values())
    assert load(dump(st))["json"] == st["json"]


# ---------------------------------------------------------------- realistic run
def test_record_run_equals_the_mcap_library_writer(tmp_path, monkeypatch, small_config):
    """A whole training run written through mcap's own Writer (one add_message per record)
    has the same bytes as the file the project writes."""
    from replication.io.dataset import recorder

    cfg = small_config(25_000)
    dataset.record_run(cfg, tmp_path / "ours", rrd=False)
    ref = hashlib.sha256((tmp_path / "ours" / "run.mcap").read_bytes()).hexdigest()

    class Library:
        """mcap.writer.Writer behind the McapWriter calls the recorder makes."""

        def __init__(self, stream, chunk_size, compression):
            self.w = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)

        def __getattr__(self, name):
            return getattr(self.w, name)

        def add_records(self, channel_id, blob, offsets, log_times):
            mv = memoryview(blob)
            for a, b, t in zip(offsets[:-1].tolist(), offsets[1:].tolist(), log_times.tolist()):
                seq = int.from_bytes(mv[a + 11:a + 15], "little")
                self.w.add_message(channel_id, t, bytes(mv[a + 31:b]), t, seq)

        def state(self):  # the library writer has no state to checkpoint
            return None

    monkeypatch.setattr(recorder, "McapWriter", Library)
    monkeypatch.setattr(recorder, "save_checkpoint", lambda *a, **k: None)  # bytes unaffected
    dataset.record_run(cfg, tmp_path / "library", rrd=False)
    got = hashlib.sha256((tmp_path / "library" / "run.mcap").read_bytes()).hexdigest()
    assert got == ref


# ---------------------------------------------------------------- hostile states
def _saved():
    ops = [op for op in random_ops(5, 4096) if op[0] != "checkpoint"] + [("flush",)]
    ops.insert(3, ("attachment", 1, 2, "a", "b", b"abc"))
    ops.insert(3, ("metadata", "m", {"k": "v"}))
    bio = io.BytesIO()
    w = McapWriter(bio, chunk_size=4096)
    for op in ops:
        apply(w, op, False)
    return bio.getvalue(), w.state()


def _restore(prefix, st):
    bio = io.BytesIO(prefix)
    bio.seek(0, 2)
    return McapWriter.restore(bio, st)


def _leaves(x, path=()):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _leaves(v, path + (i,))
    yield path


def _set(x, path, value):
    for p in path[:-1]:
        x = x[p]
    x[path[-1]] = value


def test_hostile_states_refused_with_one_line():
    prefix, st = _saved()
    assert st["json"]["chunk_size"] == 4096 and len(st["arrays"]["chunk_indexes"])
    _restore(prefix, copy.deepcopy(st))  # the genuine state restores
    bad = [None, 0, [], {"json": {}, "arrays": {}}, {**st, "x": 1}]
    for k in st["json"]:
        for v in (None, -1, True, 1.5, "x", 1 << 70, [], {}, [[1, 2, 3]]):
            if v == [] and k.endswith("_indexes"):
                continue  # no attachment / no metadata: a well-formed state
            s = copy.deepcopy(st)
            s["json"][k] = v
            bad.append(s)
    for k, a in st["arrays"].items():
        for v in (a.astype(np.int64), a.astype(np.float64), a.astype(object), a.reshape(1, -1),
                  np.zeros((3, 9), a.dtype), a.astype(a.dtype.newbyteorder(">")), [1, 2], None):
            if isinstance(v, np.ndarray) and v.dtype == a.dtype and v.shape == a.shape:
                continue  # uint8 has no byte order: the same array
            s = copy.deepcopy(st)
            s["arrays"][k] = v
            bad.append(s)
    s = copy.deepcopy(st)
    s["arrays"]["pending"] = np.frombuffer(b"\x05" + b"\xff" * 8, np.uint8)
    bad.append(s)
    s = copy.deepcopy(st)  # chunk indexes out of order / overlapping
    s["arrays"]["chunk_indexes"] = s["arrays"]["chunk_indexes"][::-1].copy()
    bad.append(s)
    s = copy.deepcopy(st)
    s["json"]["offset"] += 1
    bad.append(s)
    for s in bad:
        with pytest.raises(ValueError) as e:
            _restore(prefix, s)
        assert "\n" not in str(e.value)


def test_fuzzed_states_raise_only_value_error():
    prefix, st = _saved()
    r = random.Random(0)
    paths = list(_leaves(st["json"]))[:-1]
    values = [None, -1, 0, 1, True, 2.5, "", "x" * 3, (1 << 64), (1 << 64) - 1, [], {}, [0, 0],
              float("nan")]
    refused = 0
    for _ in range(600):
        s = copy.deepcopy(st)
        for _ in range(r.randint(1, 3)):
            p = r.choice(paths)
            try:
                _set(s["json"], p, r.choice(values))
            except (TypeError, KeyError, IndexError):
                pass
        if r.random() < 0.5:
            k = r.choice(sorted(s["arrays"]))
            a = s["arrays"][k].copy()
            if a.size:
                a.reshape(-1)[r.randrange(a.size)] = r.choice([0, 1, 255] if a.dtype == np.uint8
                                                               else [0, 1, 2**63, 2**64 - 1])
            s["arrays"][k] = a
        try:
            w = _restore(prefix, s)
        except ValueError as e:
            assert "\n" not in str(e)
            refused += 1
            continue
        w.finish()  # a state accepted must still write a file
    assert refused > 400
