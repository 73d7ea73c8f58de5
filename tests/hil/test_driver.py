"""The driver node checks what it receives (by FrameError, not by message text) and keeps a
bounded record of its steps."""

import itertools

import numpy as np
import pytest

can = pytest.importorskip("can")

from hil import protocol as P  # noqa: E402
from hil.driver import DriverNode  # noqa: E402
from rtctl import Controller, ControllerConfig  # noqa: E402
from rtctl.controller import Status, StepRecord  # noqa: E402
from rtctl.limits import Q_READY  # noqa: E402

_chan = itertools.count()


@pytest.fixture
def rig():
    ch = f"driver-test-{next(_chan)}"
    dbus = can.Bus(interface="virtual", channel=ch)
    rbus = can.Bus(interface="virtual", channel=ch)
    node = DriverNode(dbus, Controller(ControllerConfig(mode="teleop")), keep=16)
    yield node, rbus
    dbus.shutdown()
    rbus.shutdown()


def state(counter: int) -> bytes:
    return P.encode_state(np.array(Q_READY), np.zeros(7), P.ENABLED, counter)


def test_each_check_counts_its_own_reason(rig):
    node, bus = rig
    bus.send(P.frame(P.STATE, state(1)))
    node.poll()
    assert node.counters.rx_state == 1
    bad_crc = bytearray(state(2))
    bad_crc[5] ^= 0x04
    bus.send(P.frame(P.STATE, bytes(bad_crc)))
    bus.send(P.frame(P.STATE, state(2)[:40]))  # wrong length
    bus.send(P.frame(P.STATE, state(1)))  # the counter did not advance
    bus.send(P.frame(0x123, bytes(8)))  # unknown ID
    bus.send(P.frame(P.BUTTONS, P.encode_byte(P.BUTTONS, 0b1, 0)[:7]))  # short buttons
    node.poll()
    assert node.counters.by_reason == {
        "checksum": 1,
        "length": 2,
        "repeated_state": 1,
        "unknown_id": 1,
    }
    assert node.counters.rejected == 5 and node.counters.rx_state == 1
    assert set(node.counters.by_reason) - {"repeated_state"} <= {e.value for e in P.FrameError}


def test_a_new_trial_resets_and_enables_the_robot(rig):
    node, bus = rig
    node.begin_trial(np.array(Q_READY), [(0.5, 0.1, 0.03)])
    got = [P.decode_byte(P.ENABLE, bytes(m.data))[0] for m in iter(lambda: bus.recv(0.0), None)]
    assert got == [P.EnableRequest.RESET, P.EnableRequest.ENABLE]
    assert node.q is None  # the last trial's state is forgotten


def test_the_step_record_is_bounded_and_the_latency_summary_streams(rig):
    node, bus = rig
    for c in range(100):
        bus.send(P.frame(P.STATE, state(c)))
        rec = node.cycle()
    assert len(node.log) == 16 and node.log[-1] is rec and node.log[0].step == 84
    assert isinstance(rec, StepRecord)  # the controller's record type, not a second one
    assert node.steps == 100 and node.latency.n == 100  # teleop steps are "ok"
    node.cycle()
    node.cycle()  # no new state: the driver steps on the last one ...
    for _ in range(6):
        held = node.cycle()  # ... until it is stale: a hold, zero command, no latency sample
    assert held.status == Status.HOLD and not held.joint_velocity.any()
    assert node.latency.n == 100 + 2 + 3
    rep = node.report()
    assert rep["driver_log_steps"] == 108 and rep["driver"]["tx_command"] == 108
    assert rep["driver"]["holds"] == 3
    lat = rep["step_latency_us"]
    assert 0 < lat["p50"] <= lat["p99"] <= lat["max"]
