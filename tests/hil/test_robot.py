"""The robot node protects itself: rejects bad frames, watchdog, e-stop latch, reset."""

import itertools

import numpy as np
import pytest

can = pytest.importorskip("can")
pytest.importorskip("pybullet")

from hil import protocol as P  # noqa: E402
from hil.robot import RobotConfig, RobotNode  # noqa: E402
from hil.world import PandaWorld  # noqa: E402
from rtctl.limits import Q_READY  # noqa: E402

_chan = itertools.count()


@pytest.fixture
def rig():
    ch = f"robot-test-{next(_chan)}"
    rbus = can.Bus(interface="virtual", channel=ch)
    dbus = can.Bus(interface="virtual", channel=ch)
    world = PandaWorld()
    world.reset_arm(np.array(Q_READY))
    node = RobotNode(rbus, world, RobotConfig())
    yield node, dbus
    world.close()
    rbus.shutdown()
    dbus.shutdown()


def send(bus, fid, data):
    bus.send(P.frame(fid, data))


def drain(bus):
    out = []
    while (m := bus.recv(timeout=0.0)) is not None:
        out.append(m)
    return out


def enable(node, bus):
    send(bus, P.ENABLE, P.encode_byte(P.ENABLE, P.EnableRequest.ENABLE, 0))
    node.cycle()


def test_commands_move_the_arm_and_state_is_published(rig):
    node, bus = rig
    enable(node, bus)
    assert node.mode == P.ENABLED
    dq = np.array([0.2, 0, 0, 0, 0, 0, 0])
    for c in range(1, 51):
        send(bus, P.COMMAND, P.encode_command(dq, c))
        node.cycle()
    msgs = [m for m in drain(bus) if m.arbitration_id == P.STATE]
    st = P.decode_state(bytes(msgs[-1].data))
    assert st.mode == P.ENABLED and st.q[0] == pytest.approx(0.2 * 50 / 250, abs=0.01)
    assert node.rejected == 0 and node.accepted == 50


def test_bad_frames_are_rejected_and_counted(rig):
    node, bus = rig
    enable(node, bus)
    good = P.encode_command(np.full(7, 0.1), 1)
    send(bus, P.COMMAND, good)
    node.cycle()
    corrupt = bytearray(P.encode_command(np.full(7, 0.1), 2))
    corrupt[0] ^= 1
    send(bus, P.COMMAND, bytes(corrupt))  # bad CRC
    send(bus, P.COMMAND, good)  # repeated counter
    send(bus, P.COMMAND, P.encode_command(np.full(7, 0.1), 0))  # stale counter
    send(bus, P.COMMAND, P.encode_command(np.array([3.0, 0, 0, 0, 0, 0, 0]), 2))  # beyond limit
    send(bus, P.COMMAND, good[:8])  # wrong length
    send(bus, 0x123, bytes(8))  # unknown ID
    node.cycle()
    assert node.counts == {"length": 1, "checksum": 1, "counter": 2, "limit": 1, "unknown_id": 1}
    assert node.rejected == 6 and node.accepted == 1
    for flag in (P.ERR_CHECKSUM, P.ERR_COUNTER, P.ERR_LIMIT, P.ERR_LENGTH, P.ERR_UNKNOWN_ID):
        assert node.errors & flag


def test_watchdog_decelerates_to_rest_and_latches_a_comm_fault(rig):
    node, bus = rig
    enable(node, bus)
    dq = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    for c in range(1, 40):
        send(bus, P.COMMAND, P.encode_command(dq, c))
        node.cycle()
    for _ in range(20):  # silence within the window: still enabled
        node.cycle()
    assert node.mode == P.ENABLED
    node.cycle()
    assert node.mode == P.COMM_FAULT and node.errors & P.ERR_WATCHDOG
    for _ in range(250):
        node.cycle()
    assert np.abs(node.world.joint_state()[1]).max() < 1e-2
    send(bus, P.COMMAND, P.encode_command(dq, 41))  # commands do not resume a fault
    node.cycle()
    assert node.mode == P.COMM_FAULT
    send(bus, P.ENABLE, P.encode_byte(P.ENABLE, P.EnableRequest.RESET, 1))
    node.cycle()
    enable(node, bus)
    assert node.mode == P.ENABLED


def test_estop_stops_at_once_and_latches_until_reset(rig):
    node, bus = rig
    enable(node, bus)
    dq = np.array([0.5, 0, 0, 0, 0, 0, 0])
    for c in range(1, 30):
        send(bus, P.COMMAND, P.encode_command(dq, c))
        node.cycle()
    send(bus, P.ESTOP, P.encode_byte(P.ESTOP, 1, 0))
    node.cycle()
    node.cycle()
    assert node.mode == P.ESTOPPED
    assert abs(node.world.joint_state()[1][0]) < 0.05
    send(bus, P.COMMAND, P.encode_command(dq, 31))
    # enable alone does not clear it
    send(bus, P.ENABLE, P.encode_byte(P.ENABLE, P.EnableRequest.ENABLE, 1))
    node.cycle()
    assert node.mode == P.ESTOPPED
    send(bus, P.ENABLE, P.encode_byte(P.ENABLE, P.EnableRequest.RESET, 2))
    node.cycle()
    enable(node, bus)
    assert node.mode == P.ENABLED
