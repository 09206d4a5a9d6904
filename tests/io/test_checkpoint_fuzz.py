"""Hypothesis on checkpoints against their partial MCAP: random byte flips, truncations and
field changes of ``checkpoint.json``, its ``.npz`` (with the SHA-256 copied into the JSON, as a
forger would) and the partial MCAP give a one-line DatasetError, or a state identical to the
genuine checkpoint's (a change that does not matter, e.g. bytes after the checkpoint's
offset). ``load_checkpoint`` only reads: the partial MCAP's bytes never change."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from replication.errors import DatasetError
from replication.io.dataset import write as dataset
from replication.io.dataset.checkpoint import CHECKPOINT_NAME, load_checkpoint
from replication.io.dataset.recorder import Recorder, segment_episodes
from replication.learning.train import q_shape
from replication.model.mdp import build_tables

#: ``make test-fast`` loads the Hypothesis profile ``fast`` (tests/conftest.py): a tenth of the
#: examples
FAST = settings.get_current_profile_name() == "fast"
EXAMPLES = 6 if FAST else 60


@pytest.fixture(scope="module")
def genuine(tmp_path_factory, small_config):
    """(config, partial folder, segment, q shape, the genuine checkpoint) of a run interrupted
    mid-segment after its first checkpoint."""
    cfg = small_config(25_000, experiment={"eval_every": 1000})
    out = tmp_path_factory.mktemp("ckfuzz")
    orig = Recorder.on_chunk

    def on_chunk(self, chunk, state):
        if chunk.first_episode == 12_000:
            raise KeyboardInterrupt
        orig(self, chunk, state)

    mp = pytest.MonkeyPatch()
    mp.setattr(Recorder, "on_chunk", on_chunk)
    try:
        with pytest.raises(KeyboardInterrupt):
            dataset.record_run(cfg, out, rrd=False)
    finally:
        mp.undo()
    tables = build_tables(cfg)
    part = dataset.partial_dir(cfg, out)
    seg, shape = segment_episodes(cfg, tables), q_shape(cfg, tables)
    return cfg, part, seg, shape, load_checkpoint(part, cfg, "all", shape, seg)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


_target = st.sampled_from(["json", "npz", "mcap"])
_op = st.one_of(
    st.tuples(st.just("flip"), st.floats(0, 1, exclude_max=True), st.integers(1, 255)),
    st.tuples(st.just("cut"), st.floats(0, 1, exclude_max=True), st.just(0)),
    st.tuples(st.just("field"), st.sampled_from(["episode", "offset", "crc", "xi", "eval_seq",
                                                 "rng", "writer", "binding"]),
              st.integers(-3, 3).filter(bool)),
)


def _change_field(doc: dict, key: str, delta: int) -> None:
    if key == "rng":
        doc["rng"]["state"]["state"] += delta
    elif key == "writer":
        doc["writer"]["offset"] += delta
    elif key == "binding":
        doc["binding"]["episode"] += delta
    elif key == "xi":
        doc["xi"] = doc["xi"] * (1 + delta * 1e-6)
    else:
        doc[key] += delta


def _apply(part: Path, target: str, op: tuple) -> None:
    doc = json.loads((part / CHECKPOINT_NAME).read_text())
    path = {"json": part / CHECKPOINT_NAME, "npz": part / doc["arrays"],
            "mcap": part / "run.mcap"}[target]
    kind, where, value = op
    if kind == "field":
        _change_field(doc, where, value)
    else:
        raw = bytearray(path.read_bytes())
        at = int(where * len(raw))
        if kind == "flip":
            raw[at] ^= value
        else:
            del raw[at:]
        path.write_bytes(bytes(raw))
        if target != "npz":
            return
        doc["arrays_sha256"] = _sha(path)  # the forger copies the new hash
    (part / CHECKPOINT_NAME).write_text(json.dumps(doc))


def _info(ck: dict) -> dict:
    """The checkpoint's JSON without the .npz file's own hash (a change of the zip container
    that leaves every array as it was, e.g. its comment length, changes only that)."""
    return {k: v for k, v in ck["info"].items() if k != "arrays_sha256"}


def _same_state(a: dict, b: dict) -> bool:
    return (np.array_equal(a["q"], b["q"]) and _info(a) == _info(b)
            and all(np.array_equal(a["summaries"][k], b["summaries"][k]) for k in a["summaries"])
            and a["writer"]["json"] == b["writer"]["json"]
            and all(np.array_equal(a["writer"]["arrays"][k], b["writer"]["arrays"][k])
                    for k in a["writer"]["arrays"])
            and a["sha"].hexdigest() == b["sha"].hexdigest())


@settings(max_examples=EXAMPLES, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(target=_target, op=_op)
def test_mutated_checkpoint_is_refused_or_the_same_state(genuine, tmp_path_factory, target, op):
    cfg, part, seg, shape, good = genuine
    copy = tmp_path_factory.mktemp("ck") / part.name
    shutil.copytree(part, copy)
    _apply(copy, target, op)
    mcap_before = _sha(copy / "run.mcap")
    try:
        got = load_checkpoint(copy, cfg, "all", shape, seg, partial_mcap=copy / "run.mcap")
    except DatasetError as exc:
        assert "\n" not in str(exc) and str(copy) in str(exc)
    else:
        assert got is not None and _same_state(got, good), (target, op)
    assert _sha(copy / "run.mcap") == mcap_before
