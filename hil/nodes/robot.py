"""The simulated robot node: a PyBullet Panda behind the CAN protocol of ``hil/bus/franka.dbc``.

Like a real arm it protects itself. Per control cycle (``rate_hz``, physics at 1 kHz):

* every frame received since the last cycle (at most ``max_frames`` read per cycle: a flood's excess
  waits, and the commands behind it grow stale until the watchdog brakes) is checked: an extended
  (29-bit) ID, wrong length, failed CRC, unknown ID, a counter that does not answer a fresh state,
  or a joint velocity beyond the Panda's limits (libfranka margins) -> the frame is rejected,
  counted by reason (:attr:`RobotNode.counts`), and its error flag set in ``RobotStatus``;
* a ``JointCommand``'s counter is that of the ``JointState`` it answers (``hil.bus.protocol``): it
  is taken only when that state was published since the last ``ENABLE``, at most
  ``watchdog_cycles`` cycles ago, and is newer than the last answer taken; else it is
  ``"future"`` (a state not yet sent: a jump ahead), ``"stale"`` (before the enable, or too
  old: a replay, a frame held from the last trial) or ``"counter"`` (not newer: a duplicate, a
  reordered frame). A refused frame leaves the reference alone, so the driver's next answer is
  taken: neither a jump nor a replay locks the driver out;
* the newest valid ``JointCommand`` is applied after libfranka's reflex checks on the commanded
  signal (:data:`hil.bus.protocol.REFLEX_NAMES`; the FCI limits of :data:`rtctl.limits.PANDA`, with
  one count of quantisation; time is the answered states' spacing, so a lost frame stretches
  the difference and a late one does not compress it): acceleration beyond ``ddq_max``
  (``velocity_discontinuity``), jerk beyond ``dddq_max`` (``acceleration_discontinuity``), a
  velocity toward a joint limit the arm could not stop from at half its deceleration within
  the distance left, or a joint past its limit (``position_limits_violation``). A reflex
  latches ``REFLEX``: the command is not applied and the arm decelerates to rest within its
  limits, until a ``RESET``. (At 250 Hz the Panda's jerk limit is implied by its acceleration
  limit, ``dddq_max * dt = 2 * ddq_max`` for every joint; the jerk reflex matters above it.)
* with no valid command for ``watchdog_cycles`` cycles (default 20, as libfranka's lost-packet
  limit) the arm decelerates to rest within its limits and the mode becomes ``COMM_FAULT``
  until a reset;
* ``EStop`` with ``engage = 1``, from any node, stops the arm at once (velocity targets zero on
  that cycle) and latches ``ESTOP``; only its source can release it (``engage = 0``), and then
  only a ``RESET`` clears it (a ``RESET`` while it is engaged is refused and counted as
  ``"estop_engaged"``); homing does not clear it; ``RESET`` then ``ENABLE`` resume;
* every error flag raised stays in :attr:`RobotNode.errors_seen` (the trial record's
  ``robot_errors``), whatever clears the live flags;
* an enabled cycle without a new command holds the previous one and counts in
  ``late_commands`` (what a controller in another process shows as its deadline misses);
* ``JointState`` goes out every cycle, ``RobotStatus`` at 50 Hz (its ``rejected`` saturates at
  65,535), a heartbeat at 10 Hz (the periods of :data:`hil.bus.protocol.CYCLE_MS`).

:meth:`RobotNode.cycle` is one deterministic step (lockstep runs call it directly); the node
never reads the clock.

As its own process (``python -m hil.robot``, :mod:`hil.robot`) the robot also owns the
experiment around the arm and announces it in ``Scene`` frames.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import can
import numpy as np

from hil.bus import protocol as P
from hil.bus.secoc import REASONS as AUTH_REASONS
from hil.bus.transport import FRAMES_PER_CYCLE, receive
from hil.nodes.latency import PhaseTimer
from rtctl.limits import PANDA, JointCommandLimiter

_FLAG = {
    P.FrameError.LENGTH: P.ERR_LENGTH,
    P.FrameError.CHECKSUM: P.ERR_CHECKSUM,
    P.FrameError.UNKNOWN_ID: P.ERR_UNKNOWN_ID,
}
#: Rejection reasons besides :class:`hil.bus.protocol.FrameError`'s (module docstring).
REASONS = ("extended_id", "counter", "stale", "future", "limit", "estop_engaged")


@dataclass(frozen=True)
class RobotConfig:
    """Robot-node settings: control rate [Hz], watchdog [cycles], physics step [s], the most
    frames read off the bus per cycle."""

    rate_hz: float = 250.0
    watchdog_cycles: int = 20
    physics_dt: float = 0.001
    max_frames: int = FRAMES_PER_CYCLE


class RobotNode:
    """One Panda on a bus. ``world`` is a :class:`hil.world.panda.PandaWorld` (its physics step is
    set here)."""

    def __init__(self, bus: can.BusABC, world, cfg: RobotConfig = RobotConfig()) -> None:
        self.bus, self.world, self.cfg = bus, world, cfg
        self.limits = PANDA.with_margin().joint  # what a command may ask (libfranka margins)
        self.reflex_limits = PANDA.joint  # what trips a reflex (the FCI limits)
        self._q: np.ndarray | None = None  # the arm's position [rad] while a cycle polls
        steps = cfg.physics_dt * cfg.rate_hz
        self.substeps = max(1, round(1.0 / steps))
        world.p.setTimeStep(cfg.physics_dt)
        self.dt = 1.0 / cfg.rate_hz
        self._status_every = P.every(P.STATUS, cfg.rate_hz)
        self._heartbeat_every = P.every(P.HEARTBEAT["robot"], cfg.rate_hz)
        self.brake = JointCommandLimiter(self.limits, self.dt)
        self.mode = P.DISABLED
        self.errors = 0
        self.errors_seen = 0  # every flag raised since the trial's books opened
        self.estop_engaged = False  # an EStop engage not yet released by its source
        self.rejected = 0
        self.accepted = 0
        self.counts = {e.value: 0 for e in P.FrameError} | {r: 0 for r in REASONS}
        if getattr(bus, "authenticates", False):  # a hil.bus.secoc.SecureBus: count its refusals
            self.counts |= {r: 0 for r in AUTH_REASONS}
            bus.on_reject = lambda fid, why: self._reject(P.ERR_AUTH, why)
        self.reflexes = {name: 0 for name in P.REFLEX_NAMES.values()}
        self._epoch = 0  # index of the first state published after the last enable
        self._last_idx = -1  # index of the state the last accepted command answered
        self._v_ref = np.zeros(7)  # the reflexes' reference: last command [rad/s], ...
        self._a_ref = np.zeros(7)  # ... its acceleration [rad/s^2], ...
        self._ref_idx, self._ref_gap = -1, 1  # ... the state it answered, its spacing
        self._cmd = np.zeros(7)
        self._since_cmd = 0
        self._k = 0
        self._tx = 0
        self.frames_sent = 0
        # enabled cycles that found no new command since the last one (the controller was late;
        # the previous command is held, as a real arm holds it until its watchdog trips)
        self.late_commands = 0
        #: each cycle's time by phase (bus receive, physics, bus send) and the worst cycles;
        #: ``late_start_us``: how late the paced loop woke for the current cycle
        self.phases = PhaseTimer(("bus_rx", "physics", "bus_tx"))
        self.late_start_us = 0.0
        # called with every valid-ID frame not for the robot (hil.nodes.session watches the buttons)
        self.on_other: Callable[[can.Message], None] | None = None

    @property
    def rate_hz(self) -> float:
        """Control rate [Hz]."""
        return self.cfg.rate_hz

    @property
    def cycles(self) -> int:
        """Control cycles run (the node's clock)."""
        return self._k

    @property
    def state_counter(self) -> int:
        """The counter of the newest ``JointState`` published (what an answer to it carries)."""
        return (self._k - 1) & 0xFF

    # -- receive ------------------------------------------------------------------------------
    def _flag(self, flag: int) -> None:
        self.errors |= flag
        self.errors_seen |= flag

    def _reject(self, flag: int, key: str) -> None:
        self.rejected += 1
        self._flag(flag)
        self.counts[key] += 1

    def handle(self, msg: can.Message) -> None:
        """Check and act on one received frame."""
        fid, data = msg.arbitration_id, bytes(msg.data)
        if msg.is_extended_id:  # the protocol's IDs are 11-bit: 0x00000100 is not 0x100
            self._reject(P.ERR_UNKNOWN_ID, "extended_id")
            return
        if fid not in (P.COMMAND, P.ESTOP, P.ENABLE):
            if fid not in P.LENGTHS:
                self._reject(P.ERR_UNKNOWN_ID, "unknown_id")
            elif self.on_other is not None:
                self.on_other(msg)
            return  # other nodes' traffic (buttons, heartbeats)
        try:
            P.check_frame(fid, data)
        except P.ProtocolError as e:
            self._reject(_FLAG[e.reason], e.reason.value)
            return
        if fid == P.ESTOP:
            self._estop(P.decode_byte(fid, data)[0])
        elif fid == P.ENABLE:
            self._request(P.decode_byte(fid, data)[0])
        else:
            self._command(*P.unpack_command(data))  # checked above

    def _estop(self, engage: int) -> None:
        if engage:  # any non-zero value engages (fail safe)
            self.mode = P.ESTOPPED
            self.estop_engaged = True
            self._flag(P.ERR_ESTOP)
            self._cmd = np.zeros(7)
        else:  # released by its source: a RESET may now clear it
            self.estop_engaged = False

    def _request(self, req: int) -> None:
        if req == P.EnableRequest.RESET:  # clear a latched fault, reflex or released e-stop
            if self.estop_engaged:
                self._reject(P.ERR_ESTOP, "estop_engaged")
                return
            self.mode, self.errors = P.DISABLED, 0
        elif req == P.EnableRequest.ENABLE and self.mode == P.DISABLED:
            self.mode = P.ENABLED
            self._since_cmd = 0
            self._epoch = self._k  # only answers to states published from now on
            self._last_idx = max(self._last_idx, self._k - 1)
            # the reflexes' reference is the last *commanded* velocity (the brake's output, 0 at
            # rest after homing), as libfranka's is the last desired signal: the measured one
            # carries a sag of ~1e-3 rad/s that made a controller starting from rest at its
            # acceleration budget trip velocity_discontinuity on its first command
            self._v_ref, self._a_ref = self.brake.v.copy(), np.zeros(7)
            self.brake.a = np.zeros(7)
            self._cmd = self.brake.v.copy()  # hold the commanded motion, not the last trial's
            self._ref_idx, self._ref_gap = self._k - 1, 1
        elif req == P.EnableRequest.DISABLE:
            self.mode = P.DISABLED

    def _freshness(self, counter: int) -> tuple[str | None, int]:
        """Why the command answering state ``counter`` is refused (``None``: fresh), and the
        index of that state."""
        newest = self._k - 1  # the newest state published (-1: none yet)
        age = (newest - counter) % 256
        idx = newest - age
        if age >= 128:
            return "future", idx
        if idx < self._epoch or age > self.cfg.watchdog_cycles:
            return "stale", idx
        if idx <= self._last_idx:
            return "counter", idx
        return None, idx

    def _command(self, dq: np.ndarray, counter: int) -> None:
        why, idx = self._freshness(counter)
        if why is not None:
            self._reject(P.ERR_COUNTER, why)
            return
        if (np.abs(dq) > self.limits.dq_max).any():
            self._reject(P.ERR_LIMIT, "limit")
            return
        self._last_idx = idx
        self.accepted += 1
        if self.mode != P.ENABLED:
            return
        reflex = self._reflex(dq, idx)
        if reflex:
            self._trip(reflex)
            return
        self._cmd = dq
        self._since_cmd = 0

    def _reflex(self, dq: np.ndarray, idx: int) -> int:
        """The reflex a command ``dq (7,) [rad/s]`` answering state ``idx`` trips (0: none; the
        references move on to it)."""
        lim, dt = self.reflex_limits, self.dt
        gap = idx - self._ref_idx  # >= 1: the answered states' spacing [cycles]
        a = (dq - self._v_ref) / (gap * dt)
        if (np.abs(a) > lim.ddq_max + P.DQ_SCALE / (gap * dt)).any():
            return P.ERR_VELOCITY_DISCONTINUITY
        span = 0.5 * (gap + self._ref_gap) * dt  # between the two differences' midpoints
        jerk = (a - self._a_ref) / span
        if (np.abs(jerk) > lim.dddq_max + 2 * P.DQ_SCALE / (dt * span)).any():
            return P.ERR_ACCELERATION_DISCONTINUITY
        q = self._q if self._q is not None else self.world.joint_state()[0]
        room_up = np.maximum(lim.q_max - q, 0.0)
        room_dn = np.maximum(q - lim.q_min, 0.0)
        # stoppable at half the deceleration: v^2 / (2 * ddq_max / 2) <= room
        cap_up, cap_dn = np.sqrt(lim.ddq_max * room_up), np.sqrt(lim.ddq_max * room_dn)
        if (dq > cap_up + P.DQ_SCALE).any() or (-dq > cap_dn + P.DQ_SCALE).any():
            return P.ERR_POSITION_LIMITS
        self._v_ref, self._a_ref, self._ref_idx, self._ref_gap = dq, a, idx, gap
        return 0

    def _trip(self, reflex: int) -> None:
        """Latch a reflex: ``REFLEX`` until a ``RESET``, braking to rest within the limits."""
        self.mode = P.REFLEX
        self._flag(reflex)
        self.reflexes[P.REFLEX_NAMES[reflex]] += 1

    def poll(self) -> int:
        """Handle the frames waiting on the bus, at most ``cfg.max_frames`` read
        (:func:`hil.bus.transport.receive`: a flood cannot stall the cycle); returns how many
        were handled."""
        n = 0
        for msg in receive(self.bus, self.cfg.max_frames):
            self.handle(msg)
            n += 1
        return n

    # -- one cycle ------------------------------------------------------------------------------
    def cycle(self) -> None:
        """Poll, apply the command (or brake), step physics ``1 / rate_hz``, publish."""
        ph = self.phases
        ph.start(self.late_start_us)
        self._since_cmd += 1  # a command received in this poll sets it back to 0
        # the arm does not move while the frames are handled: one read serves the reflexes
        # (the position-limit check of every command) and this cycle's own checks
        q = self._q = self.world.joint_state()[0]
        try:
            self.poll()
        finally:
            self._q = None  # outside a cycle (homing, a direct handle()) the arm is read anew
        ph.mark("bus_rx")
        if self.mode == P.ENABLED:
            if self._since_cmd > 0:
                self.late_commands += 1
            if self._since_cmd > self.cfg.watchdog_cycles:
                self.mode = P.COMM_FAULT
                self._flag(P.ERR_WATCHDOG)
            elif not self.reflex_limits.within_position(q):  # NaN: outside
                self._trip(P.ERR_POSITION_LIMITS)
        if self.mode == P.ENABLED:
            target = self._cmd
            self.brake.v, self.brake.a = target.copy(), self._a_ref.copy()  # follow the command
        elif self.mode == P.ESTOPPED:
            target = np.zeros(7)
            self.brake.reset(None)
        else:  # disabled, faulted or a reflex: decelerate to rest within the limits
            target = self.brake(q, np.zeros(7))
        w = self.world
        w.command_velocity(target)
        for _ in range(self.substeps):
            w.p.stepSimulation()
        q, dq = w.joint_state()
        ph.mark("physics")
        self.send(P.STATE, P.encode_state(q, dq, self.mode, self._tx))
        if self._k % self._status_every == 0:
            self.send(P.STATUS, P.encode_status(self.mode, self.errors, self.rejected, self._tx))
        if self._k % self._heartbeat_every == 0:
            self.send(P.HEARTBEAT["robot"], P.encode_heartbeat("robot", self.mode, self._tx))
        self._tx = (self._tx + 1) & 0xFF
        self._k += 1
        ph.mark("bus_tx")
        ph.end()

    def send(self, fid: int, data: bytes) -> None:
        """Put one frame on the bus (counted in :attr:`frames_sent`)."""
        self.frames_sent += 1
        self.bus.send(P.frame(fid, data))

    def home(self, q: np.ndarray) -> None:
        """A homing motion: the arm is put at ``q (7,) [rad]`` at rest and, as a real arm after
        homing, the node falls back to ``DISABLED`` with its error flags cleared (the driver
        must reset and enable it), except under an e-stop: that stays latched, with its flag,
        until it is released and reset."""
        self.world.reset_arm(np.asarray(q, dtype=float))
        self.brake.reset(None)  # at rest: nothing left to brake
        self._cmd = np.zeros(7)
        if self.mode == P.ESTOPPED:
            self.errors &= P.ERR_ESTOP
        else:
            self.mode, self.errors = P.DISABLED, 0

    def open_books(self) -> None:
        """A trial's books open: :attr:`errors_seen` restarts from the flags latched now."""
        self.errors_seen = self.errors

    def report(self) -> dict:
        """The robot's part of a run report: its mode, the commands it accepted and rejected,
        the reflexes it tripped (by libfranka's names)."""
        return {
            "mode": P.MODE_NAMES[self.mode],
            "accepted": self.accepted,
            "rejected": self.rejected,
            "rejected_by_reason": dict(self.counts),
            "reflexes": dict(self.reflexes),
            "late_commands": self.late_commands,
        }
