"""Hypothesis on dataset files: valid random configs give tiny runs whose stored config is the
one given; random truncations, byte flips, crafted 8-byte lengths and insertions into a real
small ``.mcap`` give a DatasetError or exactly the original data; the numba decoders on mutated
decompressed /episode chunks (no CRC in the way) give an error code or a decode, never a crash.

The readers of the mutated bytes run in a worker subprocess (:class:`Worker`), so a segfault
fails the example (the worker is restarted) instead of killing the suite. Examples are bounded
(``EXAMPLES``) so the module stays well under a minute on a busy 2-core machine."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from replication.errors import ConfigError
from replication.io.dataset import write as dataset

#: ``make test-fast`` loads the Hypothesis profile ``fast`` (tests/conftest.py): a tenth of the
#: examples
FAST = settings.get_current_profile_name() == "fast"
EXAMPLES = ({"runs": 2, "files": 12, "decoder": 15} if FAST else
            {"runs": 6, "files": 120, "decoder": 150})


def bounded(n):
    """At most ``n`` examples, no deadline, no example database; the fixtures the examples use
    (the worker, the config factory) are shared by them on purpose."""
    return settings(max_examples=n, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])


@bounded(EXAMPLES["runs"])
@given(alpha=st.floats(1e-3, 1.0), gamma=st.floats(0.0, 0.999), zeta=st.floats(0, 1e5),
       eta=st.floats(0, 1e3), q0=st.floats(-1e4, 1e4), seed=st.integers(0, 2**64 - 1),
       eval_every=st.integers(0, 5), eval_paths=st.integers(1, 3),
       log_steps=st.sampled_from(["all", "none", "every:2"]),
       time_aware=st.booleans())
def test_random_valid_configs_store_their_config(tmp_path_factory, small_config, alpha, gamma,
                                                 zeta, eta, q0, seed, eval_every, eval_paths,
                                                 log_steps, time_aware):
    """Valid random configs: a tiny run whose stored config equals the one given."""
    from replication import data

    try:
        cfg = small_config(6, learning={"alpha": alpha, "gamma": gamma, "q0": q0,
                                        "time_aware": time_aware},
                           reward={"zeta": zeta, "eta": eta},
                           experiment={"seed": seed, "eval_every": eval_every,
                                       "eval_paths": eval_paths})
    except ConfigError as exc:
        assert "\n" not in str(exc)
        return
    out = tmp_path_factory.mktemp("fuzzrun")
    dataset.record_run(cfg, out, rrd=False, log_steps=log_steps)
    assert data.load_config(out / "run.mcap") == cfg
    assert len(data.load_episodes(out / "run.mcap")) == 6


# ----------------------------------------------------------------------------- MCAP files
WORKER = r'''
import hashlib, json, os, sys, tempfile, traceback
import numpy as np
from replication import data
from replication.errors import DatasetError
from replication.io.dataset import codec
from replication.io.dataset.runfile import open_run
from replication.io.mcap.reader import scan_chunk

def digest(path):
    h = hashlib.sha256()
    h.update(data.load_episodes(path).to_csv().encode())
    h.update(data.load_evaluations(path).to_csv().encode())
    for v in data.load_steps(path, [0, 5, 7]).values():
        h.update(np.ascontiguousarray(v).tobytes())
    h.update(data.load_config(path).to_json().encode())
    h.update(data.load_qtable(path).tobytes())
    return h.hexdigest()

def mutate(raw, ops):
    b = bytearray(raw)
    for op in ops:
        if not b:
            break
        kind, pos = op[0], op[1] % len(b)
        if kind == "flip":
            b[pos] ^= op[2] or 1
        elif kind == "truncate":
            del b[pos:]
        elif kind == "u64":  # overwrite 8 bytes with a crafted length
            b[pos:pos + 8] = op[2].to_bytes(8, "little")
        elif kind == "insert":
            b[pos:pos] = bytes(op[2])
    return bytes(b)

src = sys.argv[1]
raw = open(src, "rb").read()
with open_run(src) as run:
    chunk = run.chunk_data(run.chunks("/episode")[0]).tobytes()
    n_slots, cid = run.n_slots, run.channel_id("/episode")
want = digest(src)
tmp = tempfile.mkdtemp()
print("ready", flush=True)
for line in sys.stdin:
    req = json.loads(line)
    try:
        if req["target"] == "file":
            p = os.path.join(tmp, "m.mcap")
            open(p, "wb").write(mutate(raw, req["ops"]))
            try:
                got = digest(p)
                out = {"outcome": "ok" if got == want else "wrong data"}
            except DatasetError as exc:
                assert "\n" not in str(exc)
                out = {"outcome": "DatasetError"}
        else:
            buf = np.frombuffer(mutate(chunk, req["ops"]), np.uint8)
            cap = len(buf) // 31 + 1
            st, ln, lt = (np.zeros(cap, np.int64) for _ in range(3))
            k = scan_chunk(buf, cid, st, ln, lt)
            if k > 0:
                ints = np.zeros((k, 8), np.int64); bits = np.zeros((k, 8), np.uint64)
                oi = np.zeros((5, k, n_slots), np.int32); of = np.zeros((2, k, 4 * n_slots), np.uint8)
                code, _ = codec.decode_rollouts(buf, st[:k], ln[:k], np.arange(k), n_slots, 1,
                                                True, ints, bits, np.zeros(k, np.bool_), oi, of)
            out = {"outcome": "decoded"}
    except Exception as exc:
        out = {"outcome": "other", "error": traceback.format_exc()[-800:]}
    print(json.dumps(out), flush=True)
'''


class Worker:
    """A reader subprocess; a crash is reported as the outcome and the worker restarted."""

    def __init__(self, path: Path):
        self.path, self.proc = path, None

    def _start(self):
        self.proc = subprocess.Popen([sys.executable, "-c", WORKER, str(self.path)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True)
        assert self.proc.stdout.readline().strip() == "ready"

    def ask(self, req: dict) -> dict:
        if self.proc is None or self.proc.poll() is not None:
            self._start()
        self.proc.stdin.write(json.dumps(req) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            code = self.proc.wait()
            self.proc = None
            return {"outcome": f"crash (exit {code})"}
        return json.loads(line)

    def close(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.stdin.close()
            self.proc.wait(timeout=30)


@pytest.fixture(scope="module")
def worker(tmp_path_factory, small_config):
    cfg = small_config(40, experiment={"eval_every": 20, "eval_paths": 2})
    out = tmp_path_factory.mktemp("fuzzsrc")
    dataset.record_run(cfg, out, rrd=False)
    path = out / "run.mcap"
    w = Worker(path)
    w.size = path.stat().st_size
    yield w
    w.close()


_lengths = st.sampled_from([0, 1, 7, 8, 22, 2**31, 2**32 - 1, 2**32, 2**63 - 1, 2**63,
                            2**64 - 1])
_op = st.one_of(
    st.tuples(st.just("flip"), st.integers(0, 2**40), st.integers(1, 255)),
    st.tuples(st.just("truncate"), st.integers(0, 2**40)),
    st.tuples(st.just("u64"), st.integers(0, 2**40), _lengths),
    st.tuples(st.just("insert"), st.integers(0, 2**40),
              st.lists(st.integers(0, 255), min_size=1, max_size=12)))


@pytest.mark.subprocess
@bounded(EXAMPLES["files"])
@given(ops=st.lists(_op, min_size=1, max_size=3))
def test_mutated_dataset_is_a_dataset_error_or_the_same_data(worker, ops):
    """Up to 3 flips, truncations, crafted lengths or insertions anywhere in the file."""
    res = worker.ask({"target": "file", "ops": ops})
    assert res["outcome"] in ("ok", "DatasetError"), res


_varint_field = st.builds(
    lambda f, wt, v: bytes([(f << 3 | wt) & 0x7F | 0x80, (f << 3 | wt) >> 7]) + v,
    st.integers(1, 30), st.sampled_from([0, 1, 2, 5, 3, 7]),
    st.sampled_from([bytes([0xFF] * 9 + [1]), bytes([0x80] * 9 + [1]), b"\x05", b"\x7f",
                     bytes([0xFF] * 11), b""]))
_dop = st.one_of(_op, st.tuples(st.just("insert"), st.integers(0, 2**40),
                                _varint_field.map(list)))


@pytest.mark.subprocess
@bounded(EXAMPLES["decoder"])
@given(ops=st.lists(_dop, min_size=1, max_size=4))
def test_decoders_never_crash_on_mutated_chunks(worker, ops):
    """The numba decoders on a mutated decompressed /episode chunk (no CRC in the way)."""
    res = worker.ask({"target": "decoder", "ops": ops})
    assert res["outcome"] == "decoded", res
