"""The simulated robot node: a PyBullet Panda behind the CAN protocol of ``hil/franka.dbc``.

Like a real arm it protects itself. Per control cycle (``rate_hz``, physics at 1 kHz):

* every frame received since the last cycle is checked: wrong length, failed CRC, unknown ID,
  a repeated or stale counter (the counter must advance by 1..127, mod 256), or a joint velocity
  beyond the Panda's limits (libfranka margins) -> the frame is rejected, counted, and its error
  flag set in ``RobotStatus``;
* the newest valid ``JointCommand`` is applied; with none for ``watchdog_cycles`` cycles
  (default 20, as libfranka's lost-packet limit) the arm decelerates to rest within its limits
  and the mode becomes ``COMM_FAULT`` until a reset;
* ``EStop`` stops the arm at once (velocity targets zero on that cycle) and latches ``ESTOP``
  until ``EnableRequest(RESET)``; ``RESET`` then ``ENABLE`` resume;
* an enabled cycle without a new command holds the previous one and counts in
  ``late_commands`` (what a controller in another process shows as its deadline misses);
* ``JointState`` goes out every cycle, ``RobotStatus`` at 50 Hz, a heartbeat at 10 Hz.

:meth:`RobotNode.cycle` is one deterministic step (lockstep runs call it directly); the node
never reads the clock.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import can
import numpy as np

from hil import protocol as P
from rtctl.limits import PANDA, JointCommandLimiter


@dataclass(frozen=True)
class RobotConfig:
    """Robot-node settings: control rate [Hz], watchdog [cycles], physics step [s]."""

    rate_hz: float = 250.0
    watchdog_cycles: int = 20
    physics_dt: float = 0.001


class RobotNode:
    """One Panda on a bus. ``world`` is a :class:`hil.world.PandaWorld` (its physics step is
    set here)."""

    def __init__(self, bus: can.BusABC, world, cfg: RobotConfig = RobotConfig()) -> None:
        self.bus, self.world, self.cfg = bus, world, cfg
        self.limits = PANDA.with_margin().joint
        steps = cfg.physics_dt * cfg.rate_hz
        self.substeps = max(1, round(1.0 / steps))
        world.p.setTimeStep(cfg.physics_dt)
        self.dt = 1.0 / cfg.rate_hz
        self.brake = JointCommandLimiter(self.limits, self.dt)
        self.mode = P.DISABLED
        self.errors = 0
        self.rejected = 0
        self.accepted = 0
        self.counts = {k: 0 for k in ("length", "checksum", "counter", "limit", "unknown_id")}
        self._last_counter: int | None = None
        self._cmd = np.zeros(7)
        self._since_cmd = 0
        self._k = 0
        self._tx = 0
        self.frames_sent = 0
        # enabled cycles that found no new command since the last one (the controller was late;
        # the previous command is held, as a real arm holds it until its watchdog trips)
        self.late_commands = 0
        # called with every valid-ID frame not for the robot (hil.scene watches the buttons)
        self.on_other: Callable[[can.Message], None] | None = None

    # -- receive ------------------------------------------------------------------------------
    def _reject(self, flag: int, key: str) -> None:
        self.rejected += 1
        self.errors |= flag
        self.counts[key] += 1

    def handle(self, msg: can.Message) -> None:
        """Check and act on one received frame."""
        fid, data = msg.arbitration_id, bytes(msg.data)
        if fid not in (P.COMMAND, P.ESTOP, P.ENABLE):
            if fid not in P.LENGTHS:
                self._reject(P.ERR_UNKNOWN_ID, "unknown_id")
            elif self.on_other is not None:
                self.on_other(msg)
            return  # other nodes' traffic (buttons, heartbeats)
        try:
            P.check_frame(fid, data)
        except P.ProtocolError as e:
            if "bytes" in str(e):
                self._reject(P.ERR_LENGTH, "length")
            else:
                self._reject(P.ERR_CHECKSUM, "checksum")
            return
        if fid == P.ESTOP:
            engage, _ = P.decode_byte(fid, data)
            if engage:
                self.mode = P.ESTOPPED
                self.errors |= P.ERR_ESTOP
                self._cmd = np.zeros(7)
            return
        if fid == P.ENABLE:
            req, _ = P.decode_byte(fid, data)
            if req == 2:  # reset a latched fault
                self.mode, self.errors = P.DISABLED, 0
            elif req == 1 and self.mode == P.DISABLED:
                self.mode = P.ENABLED
                self._since_cmd = 0
                self._last_counter = None
                self.brake.reset(self.world.joint_state()[1])
            elif req == 0:
                self.mode = P.DISABLED
            return
        dq, counter = P.decode_command(data)
        if self._last_counter is not None:
            step = (counter - self._last_counter) % 256
            if not 1 <= step <= 127:
                self._reject(P.ERR_COUNTER, "counter")
                return
        if np.any(np.abs(dq) > self.limits.dq_max):
            self._reject(P.ERR_LIMIT, "limit")
            return
        self._last_counter = counter
        self.accepted += 1
        if self.mode == P.ENABLED:
            self._cmd = dq
            self._since_cmd = 0

    def poll(self) -> int:
        """Handle every frame waiting on the bus; returns how many."""
        n = 0
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            self.handle(msg)
            n += 1
        return n

    # -- one cycle ------------------------------------------------------------------------------
    def cycle(self) -> None:
        """Poll, apply the command (or brake), step physics ``1 / rate_hz``, publish."""
        self._since_cmd += 1  # a command received in this poll sets it back to 0
        self.poll()
        q, dq = self.world.joint_state()
        if self.mode == P.ENABLED:
            if self._since_cmd > 0:
                self.late_commands += 1
            if self._since_cmd > self.cfg.watchdog_cycles:
                self.mode = P.COMM_FAULT
                self.errors |= P.ERR_WATCHDOG
        if self.mode == P.ENABLED:
            target = self._cmd
            self.brake.v, self.brake.a = target.copy(), np.zeros(7)  # follow the command
        elif self.mode == P.ESTOPPED:
            target = np.zeros(7)
            self.brake.reset(None)
        else:  # disabled or faulted: decelerate to rest within the limits
            target = self.brake(q, np.zeros(7))
        w = self.world
        w.command_velocity(target)
        for _ in range(self.substeps):
            w.p.stepSimulation()
        q, dq = w.joint_state()
        self._send(P.STATE, P.encode_state(q, dq, self.mode, self._tx))
        if self._k % max(1, round(self.cfg.rate_hz / 50)) == 0:
            self._send(P.STATUS, P.encode_status(self.mode, self.errors, self.rejected, self._tx))
        if self._k % max(1, round(self.cfg.rate_hz / 10)) == 0:
            self._send(P.HEARTBEAT["robot"], P.encode_heartbeat("robot", self.mode, self._tx))
        self._tx = (self._tx + 1) & 0xFF
        self._k += 1

    def _send(self, fid: int, data: bytes) -> None:
        self.frames_sent += 1
        self.bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False, is_fd=True))


if __name__ == "__main__":  # the node as its own process: hil/nodes.py
    from hil.nodes import robot_main

    raise SystemExit(robot_main())
