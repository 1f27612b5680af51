"""The run identity: which messages on the ROS domain belong to this run.

Any process on the domain can publish on the contract's topics (a second ``maglev run``, a
replay, a test tool, a hostile neighbour). DDS does not tell a subscriber which writer a
message came from (rclpy's message info has no publisher GID), so a run marks its own messages:

* the plant's run identity ``run`` (parameter ``run_id``; a fresh random one when empty) is
  declared on ``/maglev/loop`` (:class:`maglev_interfaces.lockstep.LoopDeclaration`);
* every stamped message of the run carries it as ``header.frame_id``: the gaps, currents,
  guideway, car body (the plant), each frame's voltages (a controller answers with the header of
  the gaps message it answers: stamp and frame_id), the aero load and speed (the aero node),
  ``/diagnostics`` (every node);
* the acknowledgements on ``/maglev/progress`` carry ``frame_id = "<node name>@<run>"``;
* the JSON declarations (``/maglev/loop``, ``/maglev/frame{j}/gains``) carry ``"run"``;
* the monitor's eigenvalue track labels its first dimension ``eigenvalue@<run>``;
* ``/clock`` carries nothing: no node of the run takes its time from it (sim time comes from the
  stamps of the gaps), and the recorder writes the run's ``/clock`` from the gaps it records.

A message of another run is ignored and counted (``Rejects.ignore``). A node given ``run_id``
(``maglev run`` gives every node the run's) follows only that run; without it, it follows the run
of the latest loop declaration. A log recorded before run identities (empty frame_id, no
``run`` in the declaration) has the identity "" and replays as it was.

No ROS import here: the recorder's filter and the log readers use it on raw CDR.
"""
from __future__ import annotations

import json
import re
import secrets

from maglev_interfaces import cdr

#: what a run identity may be: letters, digits, ``_`` and ``-``, at most 64 (it is a DDS string in
#: every message of the run, and a log's readers show it)
RUN_ID_RE = re.compile(r"[A-Za-z0-9_-]{1,64}")
#: the separator of a node's name and its run in an acknowledgement's frame_id
ACK_SEP = "@"
#: the first dimension's label of the monitor's eigenvalue track (``eigenvalue@<run>``)
EIGENVALUE_LABEL = "eigenvalue"


def new_run_id() -> str:
    """A fresh random run identity (16 hex digits)."""
    return secrets.token_hex(8)


def check_run_id(value: str, where: str = "parameter run_id") -> str:
    """``value`` if it is a valid run identity ("" allowed: the node follows the declared run);
    ValueError naming the problem otherwise."""
    if value == "" or RUN_ID_RE.fullmatch(value):
        return value
    raise ValueError(f"{where}: a run identity is 1 to 64 letters, digits, '_' or '-', got {value!r}")


def ack_frame(node_name: str, run: str) -> str:
    """The frame_id of a participant's acknowledgement."""
    return f"{node_name}{ACK_SEP}{run}" if run else node_name


def parse_ack_frame(frame_id: str) -> tuple[str, str]:
    """``(node name, run)`` of an acknowledgement's frame_id (run "" when it has none)."""
    name, _, run = frame_id.partition(ACK_SEP)
    return name, run


def eigenvalue_label(run: str) -> str:
    return f"{EIGENVALUE_LABEL}{ACK_SEP}{run}" if run else EIGENVALUE_LABEL


def _json_run(text: str):
    try:
        d = json.loads(text)
    except ValueError:
        return None
    return str(d.get("run", "")) if isinstance(d, dict) else None


def identity_of(type_name: str, raw: bytes):
    """The run a serialised message of the contract says it belongs to: a string ("" for a
    message without one: a log from before run identities), or None when the type carries no
    identity (``/clock``, another type) or the bytes cannot be read.

    ``type_name``: ``package/msg/Type``."""
    try:
        if type_name in ("sensor_msgs/msg/JointState", "geometry_msgs/msg/WrenchStamped",
                         "geometry_msgs/msg/TwistStamped", "diagnostic_msgs/msg/DiagnosticArray"):
            c = cdr.Cursor(raw)
            return cdr.parse_header(c)[1]
        if type_name == "std_msgs/msg/Header":
            c = cdr.Cursor(raw)
            return parse_ack_frame(cdr.parse_header(c)[1])[1]
        if type_name == "std_msgs/msg/String":
            return _json_run(cdr.parse_string(raw))
        if type_name == "std_msgs/msg/Float64MultiArray":
            dims = cdr.parse_float64_multiarray(raw)["dim"]
            if dims and dims[0][0].startswith(EIGENVALUE_LABEL):
                return dims[0][0].partition(ACK_SEP)[2]
            return None
    except (cdr.CdrError, ValueError, IndexError, UnicodeDecodeError):
        return None
    return None


#: the types whose ``header.frame_id`` is the run identity (a byte comparison tells them apart)
FRAMED_TYPES = ("sensor_msgs/msg/JointState", "geometry_msgs/msg/WrenchStamped",
                "geometry_msgs/msg/TwistStamped", "diagnostic_msgs/msg/DiagnosticArray")


class RunFilter:
    """Which run's messages a consumer of raw CDR takes (the recorder, the live view): the run
    ``fixed`` (a ``run_id`` parameter), or else the one the latest ``/maglev/loop`` declaration
    names (everything before the first declaration)."""

    def __init__(self, fixed: str = ""):
        self.fixed = fixed
        self.run = None
        self._block = None
        self.follow(fixed or None)

    def follow(self, run) -> bool:
        """Take ``run``'s messages from now on; True when that is a change."""
        changed = run != self.run
        self.run = run
        # a framed message's bytes 12.. (after encapsulation and stamp): its frame_id as CDR
        raw = None if run is None else run.encode()
        self._block = None if raw is None else (len(raw) + 1).to_bytes(4, "little") + raw + b"\0"
        return changed

    def ours(self, type_name: str, data, is_loop: bool = False, framed: bool | None = None) -> bool:
        """Whether a message of ``type_name`` is this run's; a loop declaration (``is_loop``) of a
        new run is followed unless the run is fixed. ``framed``: the type is one of FRAMED_TYPES
        (given by a caller that knows it already)."""
        if is_loop:
            rid = identity_of(type_name, data)
            if self.fixed:
                return rid == self.fixed
            if rid is not None and rid != self.run:
                self.follow(rid)
            return True
        if self.run is None:
            return True
        if framed if framed is not None else type_name in FRAMED_TYPES:
            return data[12:12 + len(self._block)] == self._block
        rid = identity_of(type_name, data)
        return rid is None or rid == self.run
