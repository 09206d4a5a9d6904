"""The run dataset format in one place: names, topics, times, cadences and column names shared
by the writer (:mod:`.write`, :mod:`.recorder`), the readers (:mod:`.read` and the modules it
names) and the recordings (:mod:`replication.io.rerun.recording`). The file layout itself is
documented in :mod:`.write`.
"""

from __future__ import annotations

import numpy as np

from replication import __version__
from replication.errors import ConfigError

FORMAT = "replication-run"
#: Version 2: the config is also stored as the attachment ``config.json`` (CRC-covered); no
#: /episode message for an episode without step arrays (its summary is in /episode_summary);
#: ``eval_steps`` = none stores evaluations without step arrays and no Q snapshots (both only
#: speed up a replay). Readers refuse version 1.
FORMAT_VERSION = "2"
#: Version 3: version 2 plus a second eavesdropper (``scenario.eave_count`` = 2, D35): the step
#: messages are ``EpisodeTwoEaves`` / ``EvaluationTwoEaves`` (fields 15, 16: eave 2's x, y).
#: Written only for two eaves; a one-eave dataset is version 2, byte for byte as before.
FORMAT_VERSION_TWO_EAVES = "3"
PROFILE = "replication"
LIBRARY = f"replication-{__version__}"

TOPIC_EPISODE = "/episode"
TOPIC_SUMMARY = "/episode_summary"
TOPIC_EVALUATION = "/evaluation"

#: log_time = publish_time = episode x 1e9 ns: one second per episode, never the wall clock.
NS_PER_EPISODE = 1_000_000_000
SEGMENT_EPISODES = 10_000  #: checkpoint cadence target [episodes]
SNAPSHOT_EPISODES = 20_000  #: Q snapshot cadence target [episodes]
SUMMARY_BLOCK = 1_000  #: episodes per /episode_summary message
CHUNK_BYTES = 1 << 20  #: MCAP chunk size
COMPRESS_Q_BYTES = 8 << 20  #: larger Q attachments are stored zstd-compressed

QTABLE_FINAL = "qtable/final"
QTABLE_PREFIX = "qtable/episode-"  #: + the episode count: a Q snapshot's name (+ suffix)
CONFIG_ATTACHMENT = "config.json"  #: the resolved config, byte-equal to the metadata copy

#: Columns of ``load_episodes`` (the /episode_summary fields, plus the index).
SUMMARY_COLUMNS = ("episode", "xi", "episode_return", "avg_secrecy_rate", "landed",
                   "landing_slot", "steps")
#: Columns of ``load_evaluations`` (``path``: the eave path's index, the stored field name).
EVALUATION_COLUMNS = ("train_episode", "path", "episode_return", "avg_secrecy_rate", "landed",
                      "landing_slot", "steps")
#: Per-slot arrays of an Episode / Evaluation message (in field order, see :mod:`.schema`).
STEP_ARRAYS = ("uav_x", "uav_y", "eave_x", "eave_y", "action", "reward", "secrecy_rate")
#: The second eave's per-slot arrays (two-eave datasets only; ``eave_x`` / ``eave_y`` are eave 1).
EAVE2_ARRAYS = ("eave2_x", "eave2_y")


def format_version(eave_count: int) -> str:
    """The dataset format version a run with ``eave_count`` eaves is written in."""
    return FORMAT_VERSION if eave_count == 1 else FORMAT_VERSION_TWO_EAVES


def int_arrays(eave_count: int) -> tuple[str, ...]:
    """The integer step arrays of a run, in the decoder's row order (positions, action, then
    eave 2's positions)."""
    return STEP_ARRAYS[:5] + (EAVE2_ARRAYS if eave_count == 2 else ())


def step_arrays(eave_count: int) -> tuple[str, ...]:
    """Every per-slot array a run's flights hold: :data:`STEP_ARRAYS` (+ :data:`EAVE2_ARRAYS`)."""
    return STEP_ARRAYS + (EAVE2_ARRAYS if eave_count == 2 else ())


def snapshot_name(episode: int) -> str:
    """Attachment name (without suffix) of the Q snapshot after ``episode`` episodes."""
    return f"{QTABLE_PREFIX}{episode:07d}"


def parse_log_steps(spec: str) -> int:
    """The step-logging cadence K of a ``log_steps`` value: ``all`` -> 1, ``none`` -> 0,
    ``every:K`` -> K; step arrays are kept for episodes e with e % K == 0."""
    if spec == "all":
        return 1
    if spec == "none":
        return 0
    if isinstance(spec, str) and spec.startswith("every:"):
        digits = spec[len("every:"):]
        if digits.isdigit() and int(digits) >= 1:
            return int(digits)
    raise ConfigError(f"log_steps: expected all, none or every:K with K >= 1, got {spec!r}")


def parse_eval_steps(spec: str) -> bool:
    """Whether evaluations keep their step arrays: ``eval_steps`` = ``all`` (True) or ``none``
    (False; they are replayed exactly on demand, :mod:`.replay`)."""
    if spec in ("all", "none"):
        return spec == "all"
    raise ConfigError(f"eval_steps: expected all or none, got {spec!r}")


def logged_episodes(total: int, log_steps: str) -> np.ndarray:
    """The training episodes whose step arrays a dataset holds (e % K == 0 for every:K)."""
    k = parse_log_steps(log_steps)
    return np.arange(0, total, k, dtype=np.int64) if k else np.zeros(0, np.int64)
