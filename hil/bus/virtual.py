"""python-can's in-process ``virtual`` bus with a cheap frame copy.

:class:`can.interfaces.virtual.VirtualBus` hands every receiver its own copy of a sent frame,
made with ``copy.deepcopy``; in a lockstep HIL round (three nodes and a logger, ~30 frames a
control cycle) that generic copy is about a tenth of the round's time. :class:`InProcessBus`
is the same bus (same channel registry, so it shares a channel with plain ``virtual`` buses,
e.g. an attacker's) whose ``send`` copies a frame by its fields: each receiver still gets a
frame of its own (own ``data`` buffer, ``timestamp``, ``channel`` and ``is_rx`` set as the
virtual bus sets them), nothing shared that a receiver could change under another.
"""

from __future__ import annotations

import queue
import time

import can
from can.interfaces.virtual import VirtualBus


def copy_frame(msg: can.Message, timestamp: float, channel: object, is_rx: bool) -> can.Message:
    """A receiver's own copy of ``msg``: every field the same, a new ``data`` buffer, and the
    receiver's ``timestamp`` [s], ``channel`` and ``is_rx``."""
    return can.Message(
        timestamp=timestamp,
        arbitration_id=msg.arbitration_id,
        is_extended_id=msg.is_extended_id,
        is_remote_frame=msg.is_remote_frame,
        is_error_frame=msg.is_error_frame,
        channel=channel,
        dlc=msg.dlc,
        data=bytearray(msg.data),
        is_fd=msg.is_fd,
        is_rx=is_rx,
        bitrate_switch=msg.bitrate_switch,
        error_state_indicator=msg.error_state_indicator,
    )


class InProcessBus(VirtualBus):
    """``VirtualBus`` whose ``send`` copies frames with :func:`copy_frame` (module docstring);
    otherwise python-can's, unchanged."""

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is self.queue and not self.receive_own_messages:
                continue
            frame = copy_frame(msg, timestamp, self.channel_id, bus_queue is not self.queue)
            try:
                bus_queue.put(frame, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")
