"""The protobuf codec of the dataset's Episode and Evaluation messages, in numba: the fast path
of writing and reading step arrays (:mod:`replication.io.dataset.schema` defines the messages;
the protobuf library decodes the same bytes, as the tests check).

Wire format used (https://protobuf.dev/programming-guides/encoding/):

* tag = varint ``(field_number << 3) | wire_type``; wire types 0 varint, 1 fixed64, 2 length
  delimited, 5 fixed32;
* ``uint32`` / ``bool``: varint; ``sint32``: zigzag varint ``(v << 1) ^ (v >> 31)`` (1 byte for
  |v| < 64, so grid positions in metres take one byte);
* ``double`` / ``float``: raw little-endian IEEE bits (passed in as ``uint64`` / ``uint32``
  views, so bit patterns survive unchanged); a scalar is omitted when all its bits are zero;
* packed repeated: tag with wire type 2, varint byte length, the elements back to back.

Fields 1..7 are scalars (``Episode``: episode, ξ; ``Evaluation``: train_episode, eave path;
both: return, Eq. (8) average secrecy rate, landed, landing slot, decisions), 8..14 the step
arrays (8..12 sint32, 13..14 float), so one decoder serves both messages; the two-eave messages
(``EpisodeTwoEaves``, ``EvaluationTwoEaves``, D35) add the second eave's x, y as sint32 fields
15..16, and the same decoder serves them (told the run's eave count).

* :mod:`.encode`: :func:`encode_rollouts` (a batch of messages into one buffer, optionally as
  MCAP Message records), :func:`max_message_bytes`;
* :mod:`.decode`: :func:`decode_rollouts` (messages into row arrays), its error codes and
  :data:`ERROR_TEXT`.

Each of the two is self-contained (constants and helpers in the same file): numba's on-disk
cache notices changes to the file that defines a kernel only.
"""

import sys

if sys.byteorder != "little":  # float arrays are copied as raw machine bytes
    raise ImportError("replication.io.dataset.codec assumes a little-endian machine")

from replication.io.dataset.codec.decode import (  # noqa: E402
    ERR_LENGTH, ERR_OUTPUT, ERR_SECOND_EAVE, ERR_TRUNCATED, ERR_VARINT, ERR_WIRE_TYPE,
    ERROR_TEXT, N_SCALARS, N_STEP_ARRAYS, decode_rollouts)
from replication.io.dataset.codec.encode import (  # noqa: E402
    MESSAGE_HEADER_BYTES, encode_rollouts, max_message_bytes)

__all__ = ["ERR_LENGTH", "ERR_OUTPUT", "ERR_SECOND_EAVE", "ERR_TRUNCATED", "ERR_VARINT",
           "ERR_WIRE_TYPE", "ERROR_TEXT", "MESSAGE_HEADER_BYTES", "N_SCALARS", "N_STEP_ARRAYS",
           "decode_rollouts", "encode_rollouts", "max_message_bytes"]
