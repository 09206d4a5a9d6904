"""Protobuf schemas of the MCAP dataset, built at runtime (no ``protoc``).

The equivalent ``.proto`` source (:func:`proto_source` prints it)::

    syntax = "proto3";
    package replication;

    // One training episode of Algorithm 1 (channel /episode).
    message Episode {
      uint32 episode = 1;            // 0-based training episode index
      double xi = 2;                 // exploration probability ξ of Eq. (18) in this episode
      double episode_return = 3;     // undiscounted Σ_t r_t, Eq. (17) (D15)
      double avg_secrecy_rate = 4;   // R_sec^avg of Eq. (8) over all N slots (D9) [bit/s/Hz]
      bool landed = 5;               // reached the landing point (D7, D17)
      uint32 landing_slot = 6;       // slot t (1-based) of arrival at the landing point; 0 if not
      uint32 steps = 7;              // decisions taken (Q updates)
      // Per slot t = 1..N (array position t - 1, D6); empty if the steps were not logged.
      repeated sint32 uav_x = 8;     // UAV position [m]
      repeated sint32 uav_y = 9;
      repeated sint32 eave_x = 10;   // eavesdropper position [m]
      repeated sint32 eave_y = 11;
      repeated sint32 action = 12;   // action taken in slot t (0 static .. 4 down), -1 none
      repeated float reward = 13;    // reward r_t on arriving in slot t, Eq. (17); 0 at t = 1
      repeated float secrecy_rate = 14;  // R_sec[t], Eq. (7) [bit/s/Hz]
    }

    // One greedy rollout of the current Q-table along a fixed eave path (channel /evaluation).
    message Evaluation {
      uint32 train_episode = 1;      // training episodes completed when the Q-table was taken
      uint32 path = 2;               // index of the fixed evaluation eave path
      // fields 3..14 as in Episode
    }

    // Summary fields of consecutive training episodes (channel /episode_summary).
    message EpisodeSummaries {
      uint32 first_episode = 1;
      repeated double xi = 2;
      repeated double episode_return = 3;
      repeated double avg_secrecy_rate = 4;
      repeated bool landed = 5;
      repeated uint32 landing_slot = 6;
      repeated uint32 steps = 7;
    }

``Episode`` and ``Evaluation`` share field numbers 3..14, so one decoder serves both.

A run with two eavesdroppers (D35, dataset format version 3) uses, on the same channels, two
messages of a second file ``replication/run_two_eaves.proto`` (its schema data is the
``FileDescriptorSet`` of both files; a one-eave run embeds the first file only, unchanged)::

    // Episode (fields 1..14, eave_x / eave_y: eave 1) plus the second eave (channel /episode).
    message EpisodeTwoEaves {
      // fields 1..14 as in Episode
      repeated sint32 eave2_x = 15;  // second eavesdropper's position [m]
      repeated sint32 eave2_y = 16;
    }

    // Evaluation (fields 1..14) plus the second eave (channel /evaluation).
    message EvaluationTwoEaves {
      // fields 1..14 as in Evaluation
      repeated sint32 eave2_x = 15;
      repeated sint32 eave2_y = 16;
    }
"""

from __future__ import annotations

from functools import lru_cache

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

PACKAGE = "replication"
FILE_NAME = "replication/run.proto"
FILE_NAME_TWO_EAVES = "replication/run_two_eaves.proto"

_F = descriptor_pb2.FieldDescriptorProto
_SCALAR = _F.LABEL_OPTIONAL
_REPEATED = _F.LABEL_REPEATED

#: Per-slot arrays shared by Episode and Evaluation: (name, field number, protobuf type).
STEP_FIELDS = (
    ("uav_x", 8, _F.TYPE_SINT32),
    ("uav_y", 9, _F.TYPE_SINT32),
    ("eave_x", 10, _F.TYPE_SINT32),
    ("eave_y", 11, _F.TYPE_SINT32),
    ("action", 12, _F.TYPE_SINT32),
    ("reward", 13, _F.TYPE_FLOAT),
    ("secrecy_rate", 14, _F.TYPE_FLOAT),
)
STEP_NAMES = tuple(name for name, _, _ in STEP_FIELDS)

_OUTCOME = (
    ("episode_return", 3, _F.TYPE_DOUBLE, _SCALAR),
    ("avg_secrecy_rate", 4, _F.TYPE_DOUBLE, _SCALAR),
    ("landed", 5, _F.TYPE_BOOL, _SCALAR),
    ("landing_slot", 6, _F.TYPE_UINT32, _SCALAR),
    ("steps", 7, _F.TYPE_UINT32, _SCALAR),
) + tuple((n, k, t, _REPEATED) for n, k, t in STEP_FIELDS)

#: message name -> fields (name, number, type, label), ascending field numbers.
MESSAGES = {
    "Episode": (
        ("episode", 1, _F.TYPE_UINT32, _SCALAR),
        ("xi", 2, _F.TYPE_DOUBLE, _SCALAR),
    ) + _OUTCOME,
    "Evaluation": (
        ("train_episode", 1, _F.TYPE_UINT32, _SCALAR),
        ("path", 2, _F.TYPE_UINT32, _SCALAR),
    ) + _OUTCOME,
    "EpisodeSummaries": (
        ("first_episode", 1, _F.TYPE_UINT32, _SCALAR),
        ("xi", 2, _F.TYPE_DOUBLE, _REPEATED),
        ("episode_return", 3, _F.TYPE_DOUBLE, _REPEATED),
        ("avg_secrecy_rate", 4, _F.TYPE_DOUBLE, _REPEATED),
        ("landed", 5, _F.TYPE_BOOL, _REPEATED),
        ("landing_slot", 6, _F.TYPE_UINT32, _REPEATED),
        ("steps", 7, _F.TYPE_UINT32, _REPEATED),
    ),
}

#: The second eave's step arrays (two-eave messages only): (name, field number, type).
EAVE2_FIELDS = (("eave2_x", 15, _F.TYPE_SINT32), ("eave2_y", 16, _F.TYPE_SINT32))
_EAVE2 = tuple((n, k, t, _REPEATED) for n, k, t in EAVE2_FIELDS)
#: The messages of the second file (two eaves): Episode's and Evaluation's fields plus eave 2's.
MESSAGES_TWO_EAVES = {
    "EpisodeTwoEaves": MESSAGES["Episode"] + _EAVE2,
    "EvaluationTwoEaves": MESSAGES["Evaluation"] + _EAVE2,
}

EPISODE = f"{PACKAGE}.Episode"
EVALUATION = f"{PACKAGE}.Evaluation"
EPISODE_SUMMARIES = f"{PACKAGE}.EpisodeSummaries"
EPISODE_TWO_EAVES = f"{PACKAGE}.EpisodeTwoEaves"
EVALUATION_TWO_EAVES = f"{PACKAGE}.EvaluationTwoEaves"


def episode_schema(eave_count: int) -> str:
    """The message of the /episode channel of a run with ``eave_count`` eaves."""
    return EPISODE if eave_count == 1 else EPISODE_TWO_EAVES


def evaluation_schema(eave_count: int) -> str:
    """The message of the /evaluation channel of a run with ``eave_count`` eaves."""
    return EVALUATION if eave_count == 1 else EVALUATION_TWO_EAVES


def _file(file_name: str, messages: dict) -> descriptor_pb2.FileDescriptorProto:
    fd = descriptor_pb2.FileDescriptorProto(name=file_name, package=PACKAGE, syntax="proto3")
    for msg_name, flds in messages.items():
        m = fd.message_type.add(name=msg_name)
        for name, number, typ, label in flds:
            m.field.add(name=name, number=number, type=typ, label=label, json_name=_camel(name))
    return fd


@lru_cache(maxsize=None)
def file_descriptor() -> descriptor_pb2.FileDescriptorProto:
    """The FileDescriptorProto holding all three messages (proto3: repeated scalars packed)."""
    return _file(FILE_NAME, MESSAGES)


@lru_cache(maxsize=None)
def file_descriptor_two_eaves() -> descriptor_pb2.FileDescriptorProto:
    """The FileDescriptorProto of the two-eave messages (:data:`MESSAGES_TWO_EAVES`)."""
    return _file(FILE_NAME_TWO_EAVES, MESSAGES_TWO_EAVES)


def _camel(name: str) -> str:
    head, *rest = name.split("_")
    return head + "".join(p.capitalize() for p in rest)


@lru_cache(maxsize=None)
def file_descriptor_set_bytes(eave_count: int = 1) -> bytes:
    """The schema data of every channel: a serialized ``FileDescriptorSet`` (MCAP convention),
    of the first file for one eave, of both files for two."""
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(file_descriptor())
    if eave_count == 2:
        fds.file.append(file_descriptor_two_eaves())
    return fds.SerializeToString(deterministic=True)


@lru_cache(maxsize=None)
def _pool() -> descriptor_pool.DescriptorPool:
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file_descriptor())
    pool.Add(file_descriptor_two_eaves())
    return pool


def message_class(full_name: str):
    """The protobuf message class for ``replication.<Name>`` (for tests and slow paths)."""
    return message_factory.GetMessageClass(_pool().FindMessageTypeByName(full_name))


_TYPE_NAMES = {_F.TYPE_UINT32: "uint32", _F.TYPE_SINT32: "sint32", _F.TYPE_DOUBLE: "double",
               _F.TYPE_FLOAT: "float", _F.TYPE_BOOL: "bool"}


def proto_source(eave_count: int = 1) -> str:
    """The schema as ``.proto`` text (documentation; the files embed the descriptor): the first
    file, or the second (two-eave) one."""
    lines = ['syntax = "proto3";', f"package {PACKAGE};", ""]
    for msg_name, flds in (MESSAGES if eave_count == 1 else MESSAGES_TWO_EAVES).items():
        lines.append(f"message {msg_name} {{")
        for name, number, typ, label in flds:
            rep = "repeated " if label == _REPEATED else ""
            lines.append(f"  {rep}{_TYPE_NAMES[typ]} {name} = {number};")
        lines += ["}", ""]
    return "\n".join(lines)
