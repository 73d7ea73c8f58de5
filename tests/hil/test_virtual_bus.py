"""hil.bus.virtual: python-can's virtual bus with a cheap frame copy, frame for frame the same
bus: what each receiver gets, and a plain ``virtual`` bus on the same channel."""

from __future__ import annotations

import itertools

import can
import pytest

from hil.bus.virtual import InProcessBus

_names = itertools.count()


@pytest.fixture
def channel():
    return f"test-virtual-{next(_names)}"


def _frame() -> can.Message:
    return can.Message(arbitration_id=0x123, data=bytes(range(12)), is_fd=True,
                       is_extended_id=False, bitrate_switch=True, timestamp=5.0)  # fmt: skip


def _fields(m: can.Message) -> tuple:
    return (m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.is_error_frame, m.dlc,
            bytes(m.data), m.is_fd, m.bitrate_switch, m.error_state_indicator)  # fmt: skip


def test_each_receiver_gets_the_frame_python_cans_bus_would_give_it(channel):
    sender, a, b = (InProcessBus(channel=channel) for _ in range(3))
    plain = can.Bus(interface="virtual", channel=channel)
    try:
        sent = _frame()
        sender.send(sent)
        got = [bus.recv(timeout=1.0) for bus in (a, b, plain)]
        assert sender.recv(timeout=0.0) is None  # not its own, as python-can's default
        for m in got:
            assert m is not None and _fields(m) == _fields(sent)
            assert m.is_rx and m.channel == channel and m.timestamp != sent.timestamp
        # python-can's own bus, sending the same frame: the same fields arrive
        plain.send(sent)
        again = a.recv(timeout=1.0)
        assert again is not None and _fields(again) == _fields(got[0])
    finally:
        for bus in (sender, a, b, plain):
            bus.shutdown()


def test_no_receiver_shares_a_buffer_with_the_sender_or_another(channel):
    sender, a, b = (InProcessBus(channel=channel) for _ in range(3))
    try:
        sent = _frame()
        sender.send(sent)
        ma, mb = a.recv(timeout=1.0), b.recv(timeout=1.0)
        assert ma is not None and mb is not None
        ma.data[0] = 0xFF  # a receiver changing its frame changes no one else's
        assert sent.data[0] == 0 and mb.data[0] == 0
        sent.data[1] = 0xEE
        assert ma.data[1] == 1 and mb.data[1] == 1
    finally:
        for bus in (sender, a, b):
            bus.shutdown()


def test_preserved_timestamps_are_kept(channel):
    sender = InProcessBus(channel=channel, preserve_timestamps=True)
    rx = InProcessBus(channel=channel)
    try:
        sender.send(_frame())
        m = rx.recv(timeout=1.0)
        assert m is not None and m.timestamp == 5.0
    finally:
        sender.shutdown()
        rx.shutdown()
