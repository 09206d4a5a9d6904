"""Reading the MCAP datasets written by :mod:`replication.dataset`.

Every function takes the path of one run's ``.mcap`` file and raises :class:`DatasetError`
(one line naming the file and the problem) for a missing, empty, truncated, corrupt or foreign
file. Step arrays are decoded by numba (:mod:`replication.wire`) straight from the decompressed
MCAP chunks; summaries and evaluations live in chunks of their own, so reading them never
touches the step arrays.

=========================================  ==================================================
function                                   returns
=========================================  ==================================================
``load_episodes(path, fields, episodes)``  DataFrame: episode, xi, return, avg_secrecy_rate,
                                           landed, landing_slot, steps
``load_steps(path, episodes)``             dict of (n, N) arrays: uav_x, uav_y, eave_x,
                                           eave_y [m], action, reward, secrecy_rate; and
                                           ``episode`` (n,)
``load_evaluations(path)``                 DataFrame: train_episode, path, return,
                                           avg_secrecy_rate, landed, landing_slot, steps
``load_evaluation_steps(path, episode)``   dict of (P, N) arrays as load_steps, ``path`` (P,)
``load_config(path)``                      the run's :class:`~replication.config.RunConfig`
``load_qtable(path, episode=None)``        final Q (or the snapshot after ``episode``)
``run_info(path)``                         metadata dict (config, versions, counts, result)
=========================================  ==================================================

Column dtypes: episode/landing_slot/steps int64, landed bool, the rest float64; positions and
actions int32, reward and secrecy_rate float32 (as stored).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import struct
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

SUMMARY_COLUMNS = ("episode", "xi", "return", "avg_secrecy_rate", "landed", "landing_slot",
                   "steps")
EVALUATION_COLUMNS = ("train_episode", "path", "return", "avg_secrecy_rate", "landed",
                      "landing_slot", "steps")
STEP_ARRAYS = ("uav_x", "uav_y", "eave_x", "eave_y", "action", "reward", "secrecy_rate")
NS_PER_EPISODE = 1_000_000_000
_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_LEN = 1 + 8 + 8 + 8 + 4


class DatasetError(Exception):
    """A dataset file that cannot be read; the message is one line naming the file."""


# --------------------------------------------------------------------------- opening
class _Run:
    """An open, validated run file: its summary section and ``run`` metadata."""

    def __init__(self, path: str | Path):
        from mcap.reader import SeekingReader

        self.path = Path(path)
        p = self.path
        try:
            self.f = open(p, "rb")
        except FileNotFoundError:
            raise DatasetError(f"{p}: no such file") from None
        except IsADirectoryError:
            raise DatasetError(f"{p}: is a folder, not an MCAP file") from None
        except OSError as exc:
            raise DatasetError(f"{p}: cannot open ({exc.strerror})") from None
        try:
            self._check_frame()
            self.f.seek(0)
            self.reader = SeekingReader(self.f)
            try:
                self.summary = self.reader.get_summary()
                self.header = self.reader.get_header()
            except Exception as exc:  # noqa: BLE001 - mcap raises many types on bad input
                raise self.error(f"corrupt MCAP summary ({_why(exc)})") from None
            if self.summary is None:
                raise self.error("MCAP file has no summary section")
            self.topics = {c.topic: c for c in self.summary.channels.values()}
            self.meta = self._metadata("run")
            if self.meta is None or self.meta.get("format") != "replication-run":
                raise self.error("not a replication run dataset (no 'run' metadata record)")
            try:
                self.n_slots = int(self.meta["n_slots"])
            except (KeyError, ValueError):
                raise self.error("'run' metadata has no valid n_slots") from None
        except BaseException:
            self.f.close()
            raise

    def error(self, what: str) -> DatasetError:
        return DatasetError(f"{self.path}: {what}")

    def close(self) -> None:
        self.f.close()

    def _check_frame(self) -> None:
        """Magic at both ends and a footer whose CRC covers the summary section."""
        f = self.f
        size = f.seek(0, io.SEEK_END)
        if size == 0:
            raise self.error("empty file")
        f.seek(0)
        head = f.read(len(_MAGIC))
        if head != _MAGIC:
            raise self.error("not an MCAP file (bad magic)")
        if size < 2 * len(_MAGIC) + _FOOTER_LEN:
            raise self.error("truncated MCAP file (no footer)")
        f.seek(size - len(_MAGIC) - _FOOTER_LEN)
        tail = f.read(_FOOTER_LEN + len(_MAGIC))
        if tail[-len(_MAGIC):] != _MAGIC or tail[0] != 0x02:
            raise self.error("truncated MCAP file (no footer; the writer did not finish)")
        length, summary_start, _, crc = struct.unpack("<QQQI", tail[1:_FOOTER_LEN])
        footer_pos = size - len(_MAGIC) - _FOOTER_LEN
        if length != 20 or summary_start > footer_pos:
            raise self.error("corrupt MCAP footer")
        if crc and summary_start:
            f.seek(summary_start)
            c = zlib.crc32(f.read(footer_pos - summary_start))
            c = zlib.crc32(tail[:_FOOTER_LEN - 4], c)
            if c != crc:
                raise self.error("corrupt MCAP summary section (CRC mismatch)")

    def _metadata(self, name: str) -> dict | None:
        from mcap.records import Metadata
        from mcap.stream_reader import StreamReader

        for idx in self.summary.metadata_indexes:
            if idx.name != name:
                continue
            self.f.seek(idx.offset)
            try:
                rec = next(StreamReader(self.f, skip_magic=True).records)
            except Exception as exc:  # noqa: BLE001
                raise self.error(f"corrupt metadata record '{name}' ({_why(exc)})") from None
            if not isinstance(rec, Metadata):
                raise self.error(f"metadata index of '{name}' points at a {type(rec).__name__}")
            return dict(rec.metadata)
        return None

    # ------------------------------------------------------------------ chunks
    def channel_id(self, topic: str) -> int:
        ch = self.topics.get(topic)
        if ch is None:
            raise self.error(f"no channel {topic}")
        return ch.id

    def chunks(self, topic: str, times: np.ndarray | None = None):
        """Chunk indexes holding messages of ``topic`` (and, if given, any of ``times``)."""
        cid = self.channel_id(topic)
        out = []
        for ci in self.summary.chunk_indexes:
            if cid not in ci.message_index_offsets:
                continue
            if times is not None:
                k = np.searchsorted(times, ci.message_start_time)
                if k == len(times) or times[k] > ci.message_end_time:
                    continue
            out.append(ci)
        return out

    def chunk_data(self, ci) -> np.ndarray:
        """The decompressed, CRC-checked records of one chunk, as uint8."""
        import zstandard

        where = f"chunk at byte {ci.chunk_start_offset}"
        # pread: thread-safe, chunks are read by a thread pool
        raw = os.pread(self.f.fileno(), ci.chunk_length, ci.chunk_start_offset)
        if len(raw) != ci.chunk_length or raw[0] != 0x06:
            raise self.error(f"corrupt {where} (truncated or misplaced)")
        try:
            (_, _, _, usize, ucrc, clen) = struct.unpack_from("<QQQQII", raw, 1)
            comp = raw[41:41 + clen].decode()
            (rlen,) = struct.unpack_from("<Q", raw, 41 + clen)
            body = memoryview(raw)[49 + clen:49 + clen + rlen]
            if len(body) != rlen:
                raise ValueError("record length")
        except (struct.error, UnicodeDecodeError, ValueError):
            raise self.error(f"corrupt {where} (bad record header)") from None
        if comp == "zstd":
            try:
                data = zstandard.ZstdDecompressor().decompress(body, max_output_size=usize)
            except zstandard.ZstdError as exc:
                raise self.error(f"corrupt {where} (zstd: {exc})") from None
        elif comp == "":
            data = bytes(body)
        else:
            raise self.error(f"{where} uses unsupported compression {comp!r}")
        if len(data) != usize or (ucrc and zlib.crc32(data) != ucrc):
            raise self.error(f"corrupt {where} (CRC mismatch)")
        return np.frombuffer(data, np.uint8)

    def messages(self, data: np.ndarray, topic: str):
        """(starts, lengths, log_times) of ``topic``'s messages in one chunk's records."""
        from . import wire

        cap = len(data) // 31 + 1
        starts = np.empty(cap, np.int64)
        lengths = np.empty(cap, np.int64)
        times = np.empty(cap, np.int64)
        k = wire.scan_chunk(data, self.channel_id(topic), starts, lengths, times)
        if k < 0:
            raise self.error("corrupt chunk (malformed records)")
        return starts[:k], lengths[:k], times[:k]


def _map_chunks(fn, chunks):
    """fn over chunk indexes, in order, on a small thread pool when there are several."""
    if len(chunks) < 4:
        return [fn(ci) for ci in chunks]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=min(4, os.cpu_count() or 2)) as pool:
        return list(pool.map(fn, chunks))


@contextlib.contextmanager
def _open(path):
    run = _Run(path)
    try:
        yield run
    finally:
        run.close()


def _why(exc: BaseException) -> str:
    msg = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


# --------------------------------------------------------------------------- rollouts decoding
def _alloc(run: _Run, n_rows: int, want_steps: bool):
    """Output arrays of the rollout decoder for n_rows messages."""
    from . import wire

    n = run.n_slots
    ints = np.zeros((n_rows, wire.N_SCALARS), np.int64)
    bits = np.zeros((n_rows, wire.N_SCALARS), np.uint64)
    has = np.zeros(n_rows, np.bool_)
    shape = (n_rows, n) if want_steps else (0, 0)
    out_int = np.zeros((5,) + shape, np.int32)
    out_flt = np.zeros((2,) + shape, np.float32)
    return ints, bits, has, out_int, out_flt


def _run_decoder(run, data, starts, lengths, rows, want_steps, bufs):
    from . import wire

    ints, bits, has, out_int, out_flt = bufs
    code, i = wire.decode_rollouts(
        data, starts, lengths, rows, run.n_slots, want_steps, ints, bits, has, out_int,
        out_flt.view(np.uint8))
    if code < 0:
        raise run.error(f"corrupt message ({wire.ERROR_TEXT.get(code, code)})")


def _scalar_frame(ints, bits, key_names, key_double) -> dict:
    """Columns of fields 1..7 from the decoder's scalar arrays."""
    f64 = bits.view(np.float64)
    cols = {key_names[0]: ints[:, 1].copy(),
            key_names[1]: f64[:, 2].copy() if key_double else ints[:, 2].copy(),
            "return": f64[:, 3].copy(), "avg_secrecy_rate": f64[:, 4].copy(),
            "landed": ints[:, 5] != 0, "landing_slot": ints[:, 6].copy(),
            "steps": ints[:, 7].copy()}
    return cols


def _as_episode_list(episodes, n_total: int, run: _Run) -> np.ndarray:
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


# --------------------------------------------------------------------------- public API
def load_episodes(path: str | Path, fields: Sequence[str] | None = None,
                  episodes: slice | Iterable[int] | None = None) -> pd.DataFrame:
    """Per-episode summary of the training run: one row per episode (in the order requested),
    columns ``episode`` plus ``fields`` (default all of :data:`SUMMARY_COLUMNS`)."""
    cols = list(SUMMARY_COLUMNS[1:] if fields is None else fields)
    unknown = [c for c in cols if c not in SUMMARY_COLUMNS]
    if unknown:
        raise ValueError(f"unknown summary field(s) {unknown}; choose from {SUMMARY_COLUMNS}")
    import pandas as pd

    from . import schema

    cls = schema.message_class(schema.EPISODE_SUMMARIES)
    with _open(path) as run:
        parts = []
        for ci in run.chunks("/episode_summary"):
            data = run.chunk_data(ci)
            starts, lengths, _ = run.messages(data, "/episode_summary")
            buf = data.tobytes()
            for s, n in zip(starts.tolist(), lengths.tolist()):
                try:
                    m = cls.FromString(buf[s:s + n])
                except Exception as exc:  # noqa: BLE001 - protobuf DecodeError and friends
                    raise run.error(f"corrupt /episode_summary message ({_why(exc)})") from None
                parts.append(m)
        parts.sort(key=lambda m: m.first_episode)
        first = np.array([m.first_episode for m in parts], np.int64)
        sizes = np.array([len(m.episode_return) for m in parts], np.int64)
        n_total = int(sizes.sum())
        if n_total and not np.array_equal(first, np.concatenate([[0], np.cumsum(sizes)[:-1]])):
            raise run.error("/episode_summary blocks are not contiguous")
        frame = {"episode": np.arange(n_total, dtype=np.int64)}
        conv = {"xi": ("xi", np.float64), "return": ("episode_return", np.float64),
                "avg_secrecy_rate": ("avg_secrecy_rate", np.float64),
                "landed": ("landed", np.bool_), "landing_slot": ("landing_slot", np.int64),
                "steps": ("steps", np.int64)}
        for c in cols:
            if c == "episode":
                continue
            name, dt = conv[c]
            vals = [np.array(getattr(m, name), dtype=dt) for m in parts]
            if any(len(v) != k for v, k in zip(vals, sizes)):
                raise run.error(f"/episode_summary field {name} has the wrong length")
            frame[c] = np.concatenate(vals) if vals else np.zeros(0, dt)
        sel = _as_episode_list(episodes, n_total, run)
    df = pd.DataFrame({k: v[sel] for k, v in frame.items() if k == "episode" or k in cols})
    return df.reset_index(drop=True)


def load_steps(path: str | Path, episodes: slice | Iterable[int] | None = None) -> dict:
    """Per-slot arrays of the requested training episodes (default: every episode that has
    them), rows in the order requested. Raises DatasetError if one was logged without steps."""
    with _open(path) as run:
        n_total = int(run.meta.get("episodes", 0))
        logged_all = run.meta.get("log_steps") == "all"
        if episodes is None and not logged_all:
            k = _every(run)
            sel = np.arange(0, n_total, k, dtype=np.int64) if k else np.zeros(0, np.int64)
        else:
            sel = _as_episode_list(episodes, n_total, run)
        return _load_rollout_steps(run, "/episode", sel, n_total, "episode")


def _every(run: _Run) -> int:
    spec = run.meta.get("log_steps", "all")
    if spec == "none":
        return 0
    if spec.startswith("every:"):
        return int(spec[6:])
    return 1


def _load_rollout_steps(run: _Run, topic: str, sel: np.ndarray, n_total: int,
                        key: str) -> dict:
    n = len(sel)
    lookup = np.full(max(n_total, 1), -1, np.int64)
    lookup[sel] = np.arange(n)
    if len(np.unique(sel)) != n:
        raise ValueError("episodes must not repeat")
    bufs = _alloc(run, n, True)
    found = np.zeros(n, np.bool_)
    times = np.sort(sel) * NS_PER_EPISODE

    def work(ci):  # decompression, CRC and decoding all release the GIL
        data = run.chunk_data(ci)
        starts, lengths, ltimes = run.messages(data, topic)
        ep = ltimes // NS_PER_EPISODE
        ok = (ep >= 0) & (ep < n_total)
        rows = np.where(ok, lookup[np.clip(ep, 0, max(n_total - 1, 0))], -1)
        _run_decoder(run, data, starts, lengths, rows, True, bufs)
        return rows

    for rows in _map_chunks(work, run.chunks(topic, times) if n else []):
        found[rows[rows >= 0]] = True
    ints, bits, has, out_int, out_flt = bufs
    if n and not found.all():
        raise run.error(f"episode {int(sel[~found][0])} is missing from {topic}")
    if n and not has.all():
        raise run.error(f"episode {int(sel[~has][0])} was logged without step arrays "
                        f"(log_steps={run.meta.get('log_steps')})")
    if n and not np.array_equal(ints[:, 1], sel):
        raise run.error(f"{topic} message log times disagree with their episode fields")
    out = {key: sel.copy()}
    for j, name in enumerate(STEP_ARRAYS[:5]):
        out[name] = out_int[j]
    out["reward"] = out_flt[0]
    out["secrecy_rate"] = out_flt[1]
    return out


def _evaluation_chunks(run: _Run, times=None):
    if "/evaluation" not in run.topics:
        return []
    return run.chunks("/evaluation", times)


def load_evaluations(path: str | Path) -> pd.DataFrame:
    """One row per greedy evaluation rollout, sorted by (train_episode, path)."""
    import pandas as pd

    with _open(path) as run:
        frames = []
        for ci in _evaluation_chunks(run):
            data = run.chunk_data(ci)
            starts, lengths, _ = run.messages(data, "/evaluation")
            bufs = _alloc(run, len(starts), False)
            _run_decoder(run, data, starts, lengths, np.arange(len(starts)), False, bufs)
            frames.append(_scalar_frame(bufs[0], bufs[1], ("train_episode", "path"), False))
    if not frames:
        return pd.DataFrame({c: np.zeros(0, np.int64 if c in ("train_episode", "path",
                                                               "landing_slot", "steps")
                                         else (bool if c == "landed" else np.float64))
                             for c in EVALUATION_COLUMNS})
    df = pd.DataFrame({c: np.concatenate([f[c] for f in frames]) for c in EVALUATION_COLUMNS})
    return df.sort_values(["train_episode", "path"], kind="stable").reset_index(drop=True)


def evaluation_episodes(path: str | Path) -> np.ndarray:
    """The training episode counts at which evaluations were logged."""
    df = load_evaluations(path)
    return np.unique(df["train_episode"].to_numpy())


def load_evaluation_steps(path: str | Path, train_episode: int | None = None) -> dict:
    """Per-slot arrays (P, N) of the evaluation after ``train_episode`` episodes (default: the
    last one), plus ``path`` (P,) and ``train_episode``."""
    if train_episode is None:
        with _open(path) as run:
            chunks = _evaluation_chunks(run)
            if not chunks:
                raise run.error("the run has no evaluations")
            train_episode = max(ci.message_end_time for ci in chunks) // NS_PER_EPISODE
    return load_evaluation_steps_many(path, [int(train_episode)])[int(train_episode)]


def load_evaluation_steps_many(path: str | Path, train_episodes: Iterable[int],
                               paths: int | None = None) -> dict[int, dict]:
    """:func:`load_evaluation_steps` for several evaluations in one pass over the file:
    ``{train_episode: arrays}``, each holding the first ``paths`` eave paths (default all)."""
    eps = sorted({int(e) for e in train_episodes})
    times = np.asarray(eps, np.int64) * NS_PER_EPISODE
    parts: dict[int, list] = {e: [] for e in eps}
    with _open(path) as run:
        if not _evaluation_chunks(run):
            raise run.error("the run has no evaluations")
        for ci in (run.chunks("/evaluation", times) if eps else []):
            chunk = run.chunk_data(ci)
            starts, lengths, ltimes = run.messages(chunk, "/evaluation")
            keep = np.isin(ltimes, times)
            starts, lengths = starts[keep], lengths[keep]
            if not len(starts):
                continue
            # pass 1: the scalar fields (train_episode, path); pass 2: steps of the chosen rows
            head = _alloc(run, len(starts), False)
            _run_decoder(run, chunk, starts, lengths, np.arange(len(starts)), False, head)
            ep_of, path_of = head[0][:, 1], head[0][:, 2]
            chosen = np.flatnonzero(path_of < paths) if paths is not None else \
                np.arange(len(starts))
            rows = np.full(len(starts), -1, np.int64)
            rows[chosen] = np.arange(len(chosen))
            bufs = _alloc(run, len(chosen), True)
            _run_decoder(run, chunk, starts, lengths, rows, True, bufs)
            ints, _, has, out_int, out_flt = bufs
            if not has.all():
                raise run.error(f"evaluation after {int(ints[~has][0, 1])} episodes has no "
                                "step arrays")
            for e in np.unique(ep_of[chosen]):
                r = np.flatnonzero(ints[:, 1] == e)
                parts[int(e)].append((ints[r, 2], out_int[:, r], out_flt[:, r]))
        for e in eps:
            if not parts[e]:
                raise run.error(f"no evaluation after {e} episodes")
    out = {}
    for e in eps:
        path_idx = np.concatenate([p[0] for p in parts[e]])
        order = np.argsort(path_idx, kind="stable")
        oi = np.concatenate([p[1] for p in parts[e]], axis=1)[:, order]
        of = np.concatenate([p[2] for p in parts[e]], axis=1)[:, order]
        out[e] = {"train_episode": e, "path": path_idx[order],
                  **{name: oi[j] for j, name in enumerate(STEP_ARRAYS[:5])},
                  "reward": of[0], "secrecy_rate": of[1]}
    return out


def load_config(path: str | Path):
    """The resolved RunConfig stored in the run's metadata."""
    from .config import ConfigError, RunConfig

    with _open(path) as run:
        try:
            return RunConfig.from_dict(json.loads(run.meta["config"]))
        except (KeyError, json.JSONDecodeError, ConfigError) as exc:
            raise run.error(f"invalid stored config ({_why(exc)})") from None


def _attachments(run: _Run) -> dict[str, object]:
    return {a.name: a for a in run.summary.attachment_indexes}


def _qtable_names(run: _Run) -> dict[int | None, str]:
    out: dict[int | None, str] = {}
    for name in _attachments(run):
        stem = name.removesuffix(".zst").removesuffix(".npy")
        if stem == "qtable/final":
            out[None] = name
        elif stem.startswith("qtable/episode-"):
            with contextlib.suppress(ValueError):
                out[int(stem[len("qtable/episode-"):])] = name
    return out


def load_qtable(path: str | Path, episode: int | None = None) -> np.ndarray:
    """The final Q-table, or the snapshot taken after ``episode`` training episodes."""
    with _open(path) as run:
        names = _qtable_names(run)
        if episode is not None and episode == int(run.meta.get("episodes", -1)):
            episode = None
        if episode not in names:
            snaps = sorted(k for k in names if k is not None)
            raise run.error(f"no Q-table snapshot after {episode} episodes "
                            f"(snapshots: {snaps or 'none'}; the final one: episode=None)")
        idx = _attachments(run)[names[episode]]
        run.f.seek(idx.offset)
        raw = run.f.read(idx.length)
        if len(raw) != idx.length or raw[0] != 0x09:
            raise run.error(f"corrupt attachment {idx.name} (truncated)")
        (stored,) = struct.unpack_from("<I", raw, len(raw) - 4)
        if stored and zlib.crc32(memoryview(raw)[9:-4]) != stored:
            raise run.error(f"corrupt attachment {idx.name} (CRC mismatch)")
        end = len(raw) - 4
        data = memoryview(raw)[end - idx.data_size:end]
        try:
            if idx.name.endswith(".zst"):
                import zstandard

                data = zstandard.ZstdDecompressor().decompress(data)
            return np.load(io.BytesIO(data), allow_pickle=False)
        except Exception as exc:  # noqa: BLE001
            raise run.error(f"corrupt attachment {idx.name} ({_why(exc)})") from None


def run_info(path: str | Path) -> dict:
    """Metadata of a run: the ``run`` record (``config`` parsed), the ``result`` record (floats
    parsed), header, message counts, snapshots and attachments."""
    with _open(path) as run:
        info: dict = dict(run.meta)
        with contextlib.suppress(json.JSONDecodeError):
            info["config"] = json.loads(info["config"])
        for k in ("seed", "n_slots", "episodes", "segment_episodes", "snapshot_every"):
            with contextlib.suppress(KeyError, ValueError):
                info[k] = int(info[k])
        result = run._metadata("result")
        if result is not None:
            parsed = {}
            for k, v in result.items():
                try:
                    parsed[k] = int(v)
                except ValueError:
                    parsed[k] = float(v)
            info["result"] = parsed
        st = run.summary.statistics
        counts = {}
        if st is not None:
            for cid, n in st.channel_message_counts.items():
                ch = run.summary.channels.get(cid)
                if ch is not None:
                    counts[ch.topic] = n
        info["message_counts"] = counts
        info["profile"] = run.header.profile
        info["library"] = run.header.library
        info["attachments"] = sorted(_attachments(run))
        info["qtable_snapshots"] = sorted(k for k in _qtable_names(run) if k is not None)
        info["path"] = str(run.path)
    return info
