"""The HIL bus protocol: ``hil/bus/franka.dbc`` is the contract, this module its hot-path codecs.

CAN FD, 11-bit IDs, little-endian signals. Every frame carries a rolling 8-bit counter and, in
its last byte, a CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xor-out 0xFF) over the other data bytes
followed by the frame ID's two bytes (little-endian), so a frame copied to another ID fails the
check, as in AUTOSAR E2E profiles.

==========  ======  =====  ====================  ===================================
ID          name    bytes  rate                  content
==========  ======  =====  ====================  ===================================
0x010       EStop   8      on event              engage 1 (latched), 0 (released by its source)
0x080       Status  8      50 Hz                 mode, error flags, rejected count (saturating)
0x100       Command 16     control rate (250)    dq1..7 int16 x 1e-4 rad/s, counter of the
                                                 JointState it answers
0x180       State   48     state rate (250)      q1..7 int32 x 1e-7 rad, dq1..7 int16, mode
0x200       Enable  8      on event              0 disable, 1 enable, 2 reset
0x280       Scene   8      10 Hz + on change     trial, round, cubes present, grasped, phase
0x300       Buttons 8      10 Hz                 +x -x +y -y +z -z bits (one per 0.1 s tick)
0x301       Twist   8      10 Hz                 vx vy vz int16 x 1e-5 m/s, base frame
0x701-703   Heart.  8      10 Hz                 node, state
==========  ======  =====  ====================  ===================================

The codecs are precompiled :class:`struct.Struct` objects (cantools is ~30x slower per frame);
tests/hil/test_protocol.py proves them byte-identical to cantools on the DBC for random in-range
values. Decoders check length and CRC and raise :class:`ProtocolError` (its ``reason`` a
:class:`FrameError`); counters and ranges are the receiving node's business. IDs are 11-bit:
the nodes refuse a frame under an extended (29-bit) ID, whatever its number.

The CRC and the counter guard against faults, not senders: CAN has no authentication, and a
sender that behaves exactly like the genuine one (the next counter, a valid CRC) cannot be told
apart. What can be refused is. A ``JointCommand``'s counter is the counter of the
``JointState`` it was computed from, so the robot accepts only an answer to a state it
published since its last enable, in the last ``watchdog_cycles`` cycles, newer than the last
answer it took (``hil.nodes.robot``): a jump ahead answers a state not yet sent, a replay or a frame
held from the last trial an old one, and neither moves the reference the genuine driver's next
answer is checked against. The periodic frames of a sender's own clock (the operator's input,
the robot's state and scene at the driver) go through :class:`RollingCounter`. The send periods
of the periodic frames are :data:`CYCLE_MS`, the DBC's ``GenMsgCycleTime`` (tests/hil/test_dbc.py
checks the table against the DBC and against what the nodes send); :func:`frame` builds every
frame a node puts on the bus.

The operator's input is one of two frames, by its kind (``hil.person.operator``,
``OperatorConfig.input``): a six-button operator sends ``Buttons``, a continuous one
(joystick, SpaceMouse) a ``Twist``, the grasp-point velocity it asks for [m/s] in the robot's
base frame, quantised to :data:`TWIST_SCALE` (:func:`quantize_twist`: what the operator
records is exactly what the driver decodes).
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rtctl.errors import RtctlError

DBC_PATH = Path(__file__).with_name("franka.dbc")

ESTOP, STATUS, COMMAND, STATE, ENABLE, BUTTONS = 0x010, 0x080, 0x100, 0x180, 0x200, 0x300
SCENE, TWIST = 0x280, 0x301
HEARTBEAT = {"robot": 0x701, "driver": 0x702, "operator": 0x703}
LENGTHS = {ESTOP: 8, STATUS: 8, COMMAND: 16, STATE: 48, ENABLE: 8, BUTTONS: 8, SCENE: 8}
LENGTHS |= {TWIST: 8}
LENGTHS |= {i: 8 for i in HEARTBEAT.values()}

Q_SCALE = 1e-7  # rad per count
DQ_SCALE = 1e-4  # rad/s per count
TWIST_SCALE = 1e-5  # m/s per count (int16: +-0.32767 m/s per axis)

# modes (JointState.mode, RobotStatus.mode); REFLEX: a libfranka-like reflex latched until RESET
DISABLED, ENABLED, COMM_FAULT, ESTOPPED, FAULT, REFLEX = range(6)
MODE_NAMES = ("DISABLED", "ENABLED", "COMM_FAULT", "ESTOP", "FAULT", "REFLEX")
# RobotStatus.errors bits
ERR_LIMIT, ERR_CHECKSUM, ERR_COUNTER, ERR_LENGTH, ERR_UNKNOWN_ID, ERR_WATCHDOG, ERR_ESTOP = (
    1 << i for i in range(7)
)
# the robot's reflexes on the commanded signal (libfranka's names in REFLEX_NAMES): acceleration
# beyond ddq_max, jerk beyond dddq_max, a command the arm could not stop from within its limits
ERR_VELOCITY_DISCONTINUITY, ERR_ACCELERATION_DISCONTINUITY, ERR_POSITION_LIMITS = (
    1 << i for i in range(7, 10)
)
#: A frame refused by the authenticated mode's layer (``hil.bus.secoc``: no MAC, a bad one, or not
#: fresh; the robot counts the reason).
ERR_AUTH = 1 << 10
#: Reflex error bit -> libfranka's ``franka::Errors`` name of it.
REFLEX_NAMES = {
    ERR_VELOCITY_DISCONTINUITY: "joint_motion_generator_velocity_discontinuity",
    ERR_ACCELERATION_DISCONTINUITY: "joint_motion_generator_acceleration_discontinuity",
    ERR_POSITION_LIMITS: "joint_motion_generator_position_limits_violation",
}
#: The largest value of a 16-bit counter signal (``RobotStatus.rejected`` saturates there).
U16_MAX = 0xFFFF

_STATE = struct.Struct("<7i7hBB3xB")
_COMMAND = struct.Struct("<7hBB")
_STATUS = struct.Struct("<BHHxBB")
_BYTE_FRAME = struct.Struct("<B5xBB")  # one u8 signal, counter, crc (EStop, Enable, Buttons)
_HEART = struct.Struct("<BB4xBB")
_SCENE = struct.Struct("<HBBBBBB")
_TWIST = struct.Struct("<3hBB")

# SceneFrame.phase
RUNNING, TRIAL_OVER, DONE = range(3)
NO_CUBE = 255  # SceneFrame.grasped / HeartbeatOperator.state: none


#: Send period of each periodic frame [ms], the DBC's ``GenMsgCycleTime``; ``None``: every
#: control cycle (the DBC writes :data:`CONTROL_CYCLE_MS`, the default 250 Hz). EStop and
#: EnableRequest are sent on events only. Buttons (or Twist, by the operator's kind) go out once
#: per operator tick, the model's 0.1 s (:data:`rtctl.features.MODEL_DT`).
CYCLE_MS: dict[int, int | None] = {STATE: None, COMMAND: None, STATUS: 20, SCENE: 100}
CYCLE_MS |= {BUTTONS: 100, TWIST: 100} | {i: 100 for i in HEARTBEAT.values()}
#: The operator's input frame of each ``OperatorConfig.input`` kind (a run sends one of them).
USER_INPUT = {"buttons": BUTTONS, "twist": TWIST}
#: The cycle time the DBC gives the control-rate frames (JointState, JointCommand): 250 Hz.
CONTROL_CYCLE_MS = 4


def every(frame_id: int, rate_hz: float) -> int:
    """Control cycles between two sends of the periodic frame ``frame_id`` at ``rate_hz``
    (:data:`CYCLE_MS`; at least 1)."""
    ms = CYCLE_MS[frame_id]
    return 1 if ms is None else max(1, round(ms * rate_hz / 1000))


class EnableRequest(enum.IntEnum):
    """``EnableRequest.request`` values (the DBC's value table)."""

    DISABLE = 0
    ENABLE = 1
    RESET = 2  # clears a latched fault or e-stop


class FrameError(enum.Enum):
    """Why a frame failed :func:`check_frame`; the value is the receiving nodes' counter key."""

    LENGTH = "length"
    CHECKSUM = "checksum"
    UNKNOWN_ID = "unknown_id"


class ProtocolError(RtctlError):
    """A frame that cannot be decoded; ``reason`` says why (count by it, not by the text)."""

    def __init__(self, reason: FrameError, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class RollingCounter:
    """The receiving side of a sender's rolling 8-bit counter (a sender of its own clock: the
    operator's inputs, the robot's state and scene at the driver).

    A frame is fresh when its counter advances on the last accepted one by at least 1 and at
    most ``1 + slack + elapsed // period``, ``elapsed`` the receiver's cycles since it accepted
    the last one and ``period`` the sender's period in those cycles: lost frames are covered
    (their time passed), a jump ahead is not, and a refused frame leaves the reference where it
    was, so the genuine sender's next frame is still fresh (a spoofed jump cannot lock it out,
    a replay is behind). The first frame (or the first after :meth:`reset`) sets the reference.
    """

    def __init__(self, period: int = 1, slack: int = 2) -> None:
        self.period, self.slack = max(1, int(period)), int(slack)
        self.last: int | None = None
        self._at = 0

    def reset(self) -> None:
        """Forget the reference: the next frame sets it."""
        self.last = None

    def check(self, counter: int, now: int) -> str | None:
        """``None`` and the reference moves to ``counter`` when it is fresh at receiver cycle
        ``now``; else why not: ``"repeated"`` (did not advance) or ``"counter"`` (behind, or
        further ahead than the time since the last frame allows)."""
        if self.last is not None:
            step = (counter - self.last) % 256
            if step == 0:
                return "repeated"
            if step > 1 + self.slack + max(0, now - self._at) // self.period:
                return "counter"
        self.last, self._at = counter & 0xFF, now
        return None


def frame(frame_id: int, data: bytes):
    """The ``can.Message`` of a HIL frame: CAN FD, 11-bit ID (every node sends through this)."""
    import can

    return can.Message(arbitration_id=frame_id, data=data, is_extended_id=False, is_fd=True)


def _crc_table() -> tuple[int, ...]:
    table = []
    for b in range(256):
        c = b
        for _ in range(8):
            c = ((c << 1) ^ 0x1D) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        table.append(c)
    return tuple(table)


_TABLE = _crc_table()


def crc8(data: bytes, frame_id: int = 0, with_id: bool = True) -> int:
    """CRC-8/SAE-J1850 of ``data`` (then the frame ID's two bytes, little-endian)."""
    c = 0xFF
    t = _TABLE
    for b in data:
        c = t[c ^ b]
    if with_id:
        c = t[c ^ (frame_id & 0xFF)]
        c = t[c ^ ((frame_id >> 8) & 0xFF)]
    return c ^ 0xFF


def _seal(frame_id: int, body: bytearray) -> bytes:
    body[-1] = crc8(bytes(body[:-1]), frame_id)
    return bytes(body)


def check_frame(frame_id: int, data: bytes | bytearray) -> None:
    """Raise :class:`ProtocolError` for an unknown ID, a wrong length or a failed CRC."""
    n = LENGTHS.get(frame_id)
    if n is None:
        raise ProtocolError(FrameError.UNKNOWN_ID, f"unknown frame ID 0x{frame_id:03X}")
    if len(data) != n:
        raise ProtocolError(
            FrameError.LENGTH, f"frame 0x{frame_id:03X}: {len(data)} bytes, expected {n}"
        )
    if crc8(bytes(data[:-1]), frame_id) != data[-1]:
        raise ProtocolError(FrameError.CHECKSUM, f"frame 0x{frame_id:03X}: CRC mismatch")


# -- JointState --------------------------------------------------------------------------------
@dataclass(frozen=True)
class JointState:
    q: np.ndarray  # (7,) rad
    dq: np.ndarray  # (7,) rad/s
    mode: int
    counter: int


def encode_state(q: np.ndarray, dq: np.ndarray, mode: int, counter: int) -> bytes:
    # round() on Python floats rounds half to even, as np.rint: the same counts, in a third of
    # the time for 7-vectors (the robot sends this every cycle)
    qi = [round(x / Q_SCALE) for x in np.asarray(q, dtype=np.float64).tolist()]
    di = [round(x / DQ_SCALE) for x in np.asarray(dq, dtype=np.float64).tolist()]
    return _seal(STATE, bytearray(_STATE.pack(*qi, *di, counter & 0xFF, mode, 0)))


def decode_state(data: bytes) -> JointState:
    check_frame(STATE, data)
    v = _STATE.unpack(data)
    return JointState(
        np.array(v[:7], dtype=np.float64) * Q_SCALE,
        np.array(v[7:14], dtype=np.float64) * DQ_SCALE,
        v[15],
        v[14],
    )


# -- JointCommand ------------------------------------------------------------------------------
def encode_command(dq: np.ndarray, counter: int) -> bytes:
    di = np.rint(np.asarray(dq) / DQ_SCALE).astype(np.int64).tolist()
    return _seal(COMMAND, bytearray(_COMMAND.pack(*di, counter & 0xFF, 0)))


def decode_command(data: bytes) -> tuple[np.ndarray, int]:
    """``(dq (7,) [rad/s], counter)``."""
    check_frame(COMMAND, data)
    return unpack_command(data)


def unpack_command(data: bytes) -> tuple[np.ndarray, int]:
    """:func:`decode_command` of a frame that has passed :func:`check_frame` (the robot checks
    every frame before it looks at its ID's fields; this skips the second CRC)."""
    v = _COMMAND.unpack(data)
    return np.array(v[:7], dtype=np.float64) * DQ_SCALE, v[7]


# -- RobotStatus -------------------------------------------------------------------------------
def encode_status(mode: int, errors: int, rejected: int, counter: int) -> bytes:
    """``rejected`` saturates at :data:`U16_MAX` (a wrapped count would read as few rejections)."""
    body = _STATUS.pack(mode, errors & U16_MAX, min(rejected, U16_MAX), counter & 0xFF, 0)
    return _seal(STATUS, bytearray(body))


def decode_status(data: bytes) -> tuple[int, int, int, int]:
    """``(mode, errors, rejected, counter)`` of a RobotStatus frame."""
    check_frame(STATUS, data)
    mode, errors, rejected, counter, _ = _STATUS.unpack(data)
    return mode, errors, rejected, counter


# -- one-byte frames ---------------------------------------------------------------------------
def encode_byte(frame_id: int, value: int, counter: int) -> bytes:
    """EStop (engage), EnableRequest (request) or Buttons (bits +x -x +y -y +z -z)."""
    return _seal(frame_id, bytearray(_BYTE_FRAME.pack(value, counter & 0xFF, 0)))


def decode_byte(frame_id: int, data: bytes) -> tuple[int, int]:
    """``(value, counter)`` of an EStop, EnableRequest or Buttons frame."""
    check_frame(frame_id, data)
    value, counter, _ = _BYTE_FRAME.unpack(data)
    return value, counter


def buttons_to_bits(direction: np.ndarray) -> int:
    """``(3,)`` in {-1, 0, 1} -> the six button bits."""
    bits = 0
    for axis, d in enumerate(np.asarray(direction).tolist()):
        if d > 0:
            bits |= 1 << (2 * axis)
        elif d < 0:
            bits |= 1 << (2 * axis + 1)
    return bits


def bits_to_buttons(bits: int) -> np.ndarray:
    """The six button bits -> ``(3,)`` int direction (a pressed pair cancels)."""
    return np.array(
        [((bits >> (2 * a)) & 1) - ((bits >> (2 * a + 1)) & 1) for a in range(3)], dtype=np.int64
    )


def encode_heartbeat(node: str, state: int, counter: int) -> bytes:
    fid = HEARTBEAT[node]
    return _seal(fid, bytearray(_HEART.pack(fid & 0xFF, state, counter & 0xFF, 0)))


def decode_heartbeat(frame_id: int, data: bytes) -> tuple[int, int, int]:
    """``(node, state, counter)``."""
    check_frame(frame_id, data)
    node, state, counter, _ = _HEART.unpack(data)
    return node, state, counter


# -- Twist -------------------------------------------------------------------------------------
def quantize_twist(v: np.ndarray) -> np.ndarray:
    """``v (3,) [m/s]`` rounded to the Twist frame's :data:`TWIST_SCALE` (what
    :func:`decode_twist` gives back, bit for bit); :class:`ValueError` beyond +-0.32767 m/s or
    not finite (out-of-range values fail loudly at encode time, as cantools' ``strict``)."""
    n = np.rint(np.asarray(v, dtype=np.float64) / TWIST_SCALE)
    if n.shape != (3,) or not np.isfinite(n).all() or np.abs(n).max() > 32767:
        raise ValueError(f"twist {v!r}: expected (3,) finite [m/s] within +-0.32767 m/s")
    return n * TWIST_SCALE


def encode_twist(v: np.ndarray, counter: int) -> bytes:
    """The Twist frame of ``v (3,) [m/s]`` (base frame; rounded as :func:`quantize_twist`)."""
    n = np.rint(quantize_twist(v) / TWIST_SCALE).astype(np.int64).tolist()
    return _seal(TWIST, bytearray(_TWIST.pack(*n, counter & 0xFF, 0)))


def decode_twist(data: bytes) -> tuple[np.ndarray, int]:
    """``(v (3,) [m/s] float64, counter)`` of a Twist frame."""
    check_frame(TWIST, data)
    v = _TWIST.unpack(data)
    return np.array(v[:3], dtype=np.float64) * TWIST_SCALE, v[3]


def encode_input(frame_id: int, user: np.ndarray, counter: int) -> bytes:
    """The operator's input frame: ``Buttons`` of a ``(3,)`` direction in {-1, 0, 1} or
    ``Twist`` of a ``(3,) [m/s]`` twist, by ``frame_id`` (:data:`USER_INPUT`)."""
    if frame_id == TWIST:
        return encode_twist(user, counter)
    return encode_byte(BUTTONS, buttons_to_bits(user), counter)


# -- Scene -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SceneFrame:
    """What the simulated scene announces: ``present`` bit i = cube i on the table; ``grasped``
    the cube the last trial took (:data:`NO_CUBE`: none); ``phase`` RUNNING / TRIAL_OVER / DONE."""

    trial: int
    round: int
    present: int
    grasped: int
    phase: int
    counter: int = 0

    def cubes(self) -> list[int]:
        """Indices of the cubes on the table, ascending."""
        return [i for i in range(8) if self.present >> i & 1]


def encode_scene(s: SceneFrame, counter: int) -> bytes:
    body = _SCENE.pack(s.trial, s.round, s.present, s.grasped, s.phase, counter & 0xFF, 0)
    return _seal(SCENE, bytearray(body))


def decode_scene(data: bytes) -> SceneFrame:
    check_frame(SCENE, data)
    trial, rnd, present, grasped, phase, counter, _ = _SCENE.unpack(data)
    return SceneFrame(trial, rnd, present, grasped, phase, counter)


# -- bus load ----------------------------------------------------------------------------------
def frame_bits(length: int, fd: bool = True) -> tuple[int, int]:
    """Worst-case bits of a base-format (11-bit) data frame with ``length`` data bytes:
    ``(nominal-rate bits, data-rate bits)``.

    Classic CAN: 47 + 8 n bits and worst-case stuffing of the 34 + 8 n stuffable bits
    (``(34 + 8n - 1) // 4``), all at the nominal rate. CAN FD (ISO 11898-1:2015), base format:
    arbitration and end phase at the nominal rate (SOF, 11 ID, RRS, IDE, FDF, res, BRS and the
    ACK/EOF/IFS tail: 30 bits + their stuffing), and ESI, DLC, data, the stuff count and the
    CRC (17 bits up to 16 bytes, 21 above) with fixed stuff bits at the data rate.
    """
    if not fd:
        return 47 + 8 * length + (34 + 8 * length - 1) // 4, 0
    crc = 17 if length <= 16 else 21
    data_phase = 1 + 4 + 8 * length + 4 + crc
    fixed_stuff = (crc + 4) // 4 + 1
    stuff = (1 + 4 + 8 * length) // 4
    return 30 + 4, data_phase + fixed_stuff + stuff


def bus_load(
    frames: dict[int, float],
    nominal_bps: float = 1e6,
    data_bps: float = 5e6,
    fd: bool = True,
    lengths: dict[int, int] | None = None,
) -> float:
    """Share of the bus ``frames`` ({frame ID: frames per second}) take, worst case; ``lengths``
    overrides :data:`LENGTHS` by ID (the authenticated mode's,
    ``hil.bus.secoc.SECURED_LENGTHS``)."""
    t = 0.0
    lengths = LENGTHS if lengths is None else LENGTHS | lengths
    for fid, rate in frames.items():
        nom, dat = frame_bits(lengths[fid], fd)
        t += rate * (nom / nominal_bps + (dat / data_bps if fd else 0.0))
    return t


def default_traffic(rate_hz: float = 250.0, user_input: str = "buttons") -> dict[int, float]:
    """Frames per second of a HIL run at control/state rate ``rate_hz`` (every periodic frame of
    :data:`CYCLE_MS` but the other kind of operator input than ``user_input``, "buttons" or
    "twist" (:data:`USER_INPUT`); the event frames EStop and EnableRequest are left out)."""
    other = {fid for kind, fid in USER_INPUT.items() if kind != user_input}
    if len(other) != len(USER_INPUT) - 1:
        raise ValueError(f"user_input={user_input!r}; expected one of {', '.join(USER_INPUT)}")
    return {
        fid: rate_hz if ms is None else 1000.0 / ms
        for fid, ms in CYCLE_MS.items()
        if fid not in other
    }
