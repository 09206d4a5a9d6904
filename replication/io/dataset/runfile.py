"""One run's MCAP file, opened and validated at the run level: the ``run`` metadata record
(format and version, the stored config checked against its CRC-covered copy), and the numba
message decoder (:mod:`.codec`) driven over a file's chunks.

The container level (frame and summary CRCs, bounded reads, chunk decompression with CRC
checks) is :class:`replication.io.mcap.reader.McapFile`. Every problem is a
:class:`~replication.errors.DatasetError` naming the file.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import numpy as np

from replication.config import RunConfig
from replication.errors import ConfigError
from replication.io.dataset import codec, schema
from replication.io.dataset.format import (CONFIG_ATTACHMENT, FORMAT, FORMAT_VERSION,
                                           FORMAT_VERSION_TWO_EAVES, TOPIC_EPISODE,
                                           TOPIC_EVALUATION, format_version, int_arrays,
                                           parse_log_steps)
from replication.io.mcap.reader import MAX_RECORD_BYTES, McapFile, short_repr, why
from replication.model.mdp import eave_grid


class RunFile(McapFile):
    """An open run file: :class:`~replication.io.mcap.reader.McapFile` plus ``meta`` (the
    ``run`` record), ``config`` (verified), ``n_slots``, ``n_eaves`` (1, or 2 in format version
    3), ``episodes`` and ``log_every`` (the ``log_steps`` cadence K,
    :func:`.format.parse_log_steps`)."""

    def __init__(self, path: str | Path):
        super().__init__(path)
        try:
            self.meta = self.metadata("run")
            if self.meta is None or self.meta.get("format") != FORMAT:
                raise self.error("not a replication run dataset (no 'run' metadata record)")
            version = self.meta.get("format_version")
            if version not in (FORMAT_VERSION, FORMAT_VERSION_TWO_EAVES):
                raise self.error(f"written in dataset format version {short_repr(version)}; "
                                 f"this version of replication reads versions "
                                 f"{FORMAT_VERSION!r} and {FORMAT_VERSION_TWO_EAVES!r} only "
                                 "(run it again to rewrite the dataset)")
            self.config = self._verified_config()
            self._check_meta()
            self._check_eaves(version)
        except BaseException:
            self.close()
            raise

    def _verified_config(self) -> RunConfig:
        """The stored config, checked against its CRC-covered copy (the ``config.json``
        attachment: MCAP metadata records carry no CRC) and validated."""
        text = self.meta.get("config")
        if text is None:
            raise self.error("'run' metadata has no config")
        att = self.attachments().get(CONFIG_ATTACHMENT)
        if att is None:
            raise self.error(f"no {CONFIG_ATTACHMENT} attachment (the CRC-covered copy of the "
                             "config)")
        copy = self.attachment(att, MAX_RECORD_BYTES)
        if copy != text.encode():
            raise self.error("the stored config differs from its CRC-covered copy "
                             f"({CONFIG_ATTACHMENT}): the 'run' metadata record is corrupt")
        try:
            return RunConfig.from_dict(json.loads(copy))
        except (ValueError, RecursionError, ConfigError) as exc:  # JSONDecodeError: ValueError
            raise self.error(f"invalid stored config ({why(exc)})") from None

    def _check_meta(self) -> None:
        """n_slots, episodes and seed of the ``run`` record agree with the config; log_steps
        is valid."""
        cfg, meta = self.config, self.meta
        for key, want in (("n_slots", cfg.scenario.n_slots),
                          ("episodes", cfg.learning.episodes),
                          ("seed", cfg.experiment.seed)):
            got = meta.get(key)
            if got != str(want):
                raise self.error(f"'run' metadata {key}={short_repr(got)} disagrees with the "
                                 f"stored config ({want})")
        self.n_slots = cfg.scenario.n_slots
        self.episodes = cfg.learning.episodes
        try:
            self.log_every = parse_log_steps(meta.get("log_steps"))
        except ConfigError:
            raise self.error(f"invalid log_steps {short_repr(meta.get('log_steps'))} in the run "
                             "metadata") from None
        if meta.get("eval_steps", "all") not in ("all", "none"):
            raise self.error(f"invalid eval_steps {short_repr(meta.get('eval_steps'))} in the "
                             "run metadata")
        for key in ("segment_episodes", "snapshot_every"):
            v = meta.get(key, "0")
            if not (isinstance(v, str) and v.isascii() and v.isdigit() and len(v) <= 20):
                raise self.error(f"invalid {key} {short_repr(v)} in the run metadata")

    def _check_eaves(self, version: str) -> None:
        """The eave count of the stored config (``n_eaves``) agrees with the format version
        (2: one eave, 3: two, D35) and with the message of each step channel."""
        self.n_eaves = self.config.scenario.eave_count
        want = format_version(self.n_eaves)
        if version != want:
            held = "two eaves" if version == FORMAT_VERSION_TWO_EAVES else "one eave"
            raise self.error(f"dataset format version {version!r} holds {held}, but the stored "
                             f"config has scenario.eave_count = {self.n_eaves} (version "
                             f"{want!r})")
        for topic, name in ((TOPIC_EPISODE, schema.episode_schema(self.n_eaves)),
                            (TOPIC_EVALUATION, schema.evaluation_schema(self.n_eaves))):
            ch = self.topics.get(topic)
            if ch is None:
                continue
            sch = self.summary.schemas.get(ch.schema_id)
            got = None if sch is None else sch.name
            if got != name:
                raise self.error(f"channel {topic} carries {short_repr(got)} messages, not "
                                 f"{name} (scenario.eave_count = {self.n_eaves})")


@contextlib.contextmanager
def open_run(path):
    run = RunFile(path)
    try:
        yield run
    finally:
        run.close()


# --------------------------------------------------------------------------- message decoding
def alloc(run: RunFile, n_rows: int, want_steps: bool):
    """Output arrays of :func:`run_decoder` for n_rows messages: (ints, bits, has_steps,
    out_int, out_float) as :func:`.codec.decode_rollouts` takes them (out_int's rows are
    :func:`.format.int_arrays`; out_float as float32; the step arrays size 0 without
    ``want_steps``)."""
    n = run.n_slots
    ints = np.zeros((n_rows, codec.N_SCALARS), np.int64)
    bits = np.zeros((n_rows, codec.N_SCALARS), np.uint64)
    has = np.zeros(n_rows, np.bool_)
    shape = (n_rows, n) if want_steps else (0, 0)
    out_int = np.zeros((len(int_arrays(run.n_eaves)),) + shape, np.int32)
    out_flt = np.zeros((2,) + shape, np.float32)
    return ints, bits, has, out_int, out_flt


def run_decoder(run: RunFile, data, starts, lengths, rows, want_steps: bool, bufs) -> None:
    """Decode the messages ``data[starts[i]:starts[i]+lengths[i]]`` into row ``rows[i]`` of
    ``bufs`` (:func:`alloc`); a malformed message is a DatasetError naming the file."""
    ints, bits, has, out_int, out_flt = bufs
    code, i = codec.decode_rollouts(
        data, starts, lengths, rows, run.n_slots, run.n_eaves, want_steps, ints, bits, has,
        out_int, out_flt.view(np.uint8))
    if code < 0:
        raise run.error(f"corrupt message ({codec.ERROR_TEXT.get(code, code)})")


def check_eave_positions(run: RunFile, arrays: dict, rows: str, ids) -> None:
    """A two-eave run's stored eave positions (both eaves, D35) lie on the eave area's grid,
    else a DatasetError naming the first one that does not (``rows`` names the rows' kind,
    ``ids`` their episode or eave path indices); nothing to check for one eave."""
    if run.n_eaves != 2:
        return
    coords = np.rint(eave_grid(run.config.scenario).coords).astype(np.int64)
    for eave, names in ((1, ("eave_x", "eave_y")), (2, ("eave2_x", "eave2_y"))):
        for name in names:
            bad = np.argwhere(~np.isin(arrays[name], coords))
            if len(bad):
                r, t = (int(i) for i in bad[0])
                raise run.error(f"eave {eave}'s {name} = {int(arrays[name][r, t])} m in "
                                f"{rows} {int(np.asarray(ids)[r])}, slot {t + 1}, is not a "
                                "coordinate of the eave area")


def scalar_columns(ints, bits, key_names, key_double) -> dict:
    """Columns of fields 1..7 from the decoder's scalar arrays; ``key_names`` name fields 1
    and 2 (field 2 a double if ``key_double``)."""
    f64 = bits.view(np.float64)
    cols = {key_names[0]: ints[:, 1].copy(),
            key_names[1]: f64[:, 2].copy() if key_double else ints[:, 2].copy(),
            "episode_return": f64[:, 3].copy(), "avg_secrecy_rate": f64[:, 4].copy(),
            "landed": ints[:, 5] != 0, "landing_slot": ints[:, 6].copy(),
            "steps": ints[:, 7].copy()}
    return cols


def episode_list(episodes, n_total: int, run: RunFile) -> np.ndarray:
    """The training episodes selected by ``episodes`` (None: all; a slice; integer indices, each
    checked to be one of the run's ``n_total``) as int64 indices, in the order given."""
    if episodes is None:
        return np.arange(n_total, dtype=np.int64)
    if isinstance(episodes, slice):
        return np.arange(n_total, dtype=np.int64)[episodes]
    arr = np.atleast_1d(np.asarray(episodes))
    if arr.size == 0:
        return arr.astype(np.int64)
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"episodes must be a slice or integer indices, got {arr.dtype}")
    arr = arr.astype(np.int64)
    bad = arr[(arr < 0) | (arr >= n_total)]
    if bad.size:
        raise run.error(f"no episode {int(bad[0])} (the run has episodes 0..{n_total - 1})")
    return arr
