"""The driver node: reads robot state and buttons off the bus, runs ``Controller.step()`` at the
fixed rate, sends joint-velocity commands, and logs every step.

It trusts nothing it has not checked: frames with a bad length or CRC are dropped and counted;
a ``JointState`` whose counter does not advance is ignored; with no fresh state for
``stale_cycles`` cycles it *holds* (sends zero velocity, ``status`` "stale") instead of
stepping the controller on old data. :meth:`DriverNode.cycle` is one deterministic step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import can
import numpy as np

from hil import protocol as P
from rtctl.controller import Controller


@dataclass
class StepLog:
    """One driver step, as logged (numpy arrays are copies)."""

    k: int
    q: np.ndarray
    buttons: np.ndarray
    command: np.ndarray
    status: str
    goal_probs: np.ndarray | None
    weights: tuple[float, float, float, float]
    compute_us: float


@dataclass
class DriverCounters:
    rx_state: int = 0
    rx_buttons: int = 0
    rejected: int = 0
    stale_state: int = 0
    holds: int = 0
    tx_command: int = 0
    by_reason: dict = field(default_factory=dict)


class DriverNode:
    def __init__(self, bus: can.BusABC, controller: Controller, stale_cycles: int = 5) -> None:
        self.bus, self.ctl = bus, controller
        self.stale_cycles = stale_cycles
        self.counters = DriverCounters()
        self.log: list[StepLog] = []
        # called with every other frame (inside the CRC check: a ProtocolError it raises counts
        # as a rejected frame); the separate driver process watches the Scene frames
        self.on_other: Callable[[can.Message], None] | None = None
        self.reset_state()

    def reset_state(self) -> None:
        self.q: np.ndarray | None = None
        self.dq = np.zeros(7)
        self.robot_mode = P.DISABLED
        self.buttons = np.zeros(3, dtype=np.int64)
        self._state_counter: int | None = None
        self._age = 10**9
        self._tx = 0
        self._k = 0

    def _reject(self, why: str) -> None:
        self.counters.rejected += 1
        self.counters.by_reason[why] = self.counters.by_reason.get(why, 0) + 1

    def handle(self, msg: can.Message) -> None:
        fid, data = msg.arbitration_id, bytes(msg.data)
        try:
            if fid == P.STATE:
                st = P.decode_state(data)
                if (
                    self._state_counter is not None
                    and (st.counter - self._state_counter) % 256 == 0
                ):
                    self._reject("repeated state")
                    return
                self._state_counter = st.counter
                self.q, self.dq, self.robot_mode = st.q, st.dq, st.mode
                self._age = 0
                self.counters.rx_state += 1
            elif fid == P.BUTTONS:
                bits, _ = P.decode_byte(fid, data)
                self.buttons = P.bits_to_buttons(bits)
                self.counters.rx_buttons += 1
            elif self.on_other is not None:
                self.on_other(msg)
        except P.ProtocolError as e:
            self._reject(str(e).split(": ", 1)[-1])

    def poll(self) -> None:
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            self.handle(msg)

    def send(self, fid: int, data: bytes) -> None:
        self.bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False, is_fd=True))

    def enable(self) -> None:
        self.send(P.ENABLE, P.encode_byte(P.ENABLE, 1, self._tx))

    def reset_robot(self) -> None:
        self.send(P.ENABLE, P.encode_byte(P.ENABLE, 2, self._tx))

    def estop(self) -> None:
        self.send(P.ESTOP, P.encode_byte(P.ESTOP, 1, self._tx))

    def cycle(self) -> StepLog:
        """Poll, step the controller on fresh state (or hold), send the command, log."""
        self._age += 1
        self.poll()
        q = self.q
        if q is None or self._age > self.stale_cycles:
            cmd, status, probs, w, us = np.zeros(7), "stale", None, (0.0,) * 4, 0.0
            self.counters.holds += 1
            if q is not None:
                self.counters.stale_state += 1
        else:
            out = self.ctl.step(q, self.dq, self.buttons)
            cmd, status, probs = out.joint_velocity, out.status.name.lower(), out.goal_probs
            ww = out.weights
            w = (ww.w_g, ww.w_g_prime, ww.w_tr, ww.w_tr_prime)
            us = out.compute_us
            if out.fault:
                status = f"fault: {out.fault}"
        self.send(P.COMMAND, P.encode_command(cmd, self._tx))
        self.counters.tx_command += 1
        self._tx = (self._tx + 1) & 0xFF
        rec = StepLog(
            self._k,
            np.zeros(7) if q is None else q.copy(),
            self.buttons.copy(),
            cmd,
            status,
            probs,
            w,
            us,
        )
        self.log.append(rec)
        self._k += 1
        return rec


if __name__ == "__main__":  # the node as its own process: hil/nodes.py
    from hil.nodes import driver_main

    raise SystemExit(driver_main())
