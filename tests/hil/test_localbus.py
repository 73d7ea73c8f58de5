"""The machine-local CAN bus between processes: delivery, CAN semantics, dead peers."""

import subprocess
import sys
import time

import pytest

can = pytest.importorskip("can")

from hil.bus.localbus import LocalBus, channel_dir  # noqa: E402


def _name(tmp_path) -> str:
    return f"t-{tmp_path.name}"


def test_frames_reach_every_other_handle_but_not_the_sender(tmp_path):
    ch = _name(tmp_path)
    a, b, c = LocalBus(ch), LocalBus(ch), LocalBus(ch)
    try:
        msg = can.Message(
            arbitration_id=0x180,
            data=bytes(range(48)),
            is_fd=True,
            is_extended_id=False,
            bitrate_switch=True,
        )
        a.send(msg)
        for h in (b, c):
            got = h.recv(timeout=1.0)
            assert got is not None
            assert got.arbitration_id == 0x180 and bytes(got.data) == bytes(range(48))
            assert got.is_fd and got.bitrate_switch and not got.is_extended_id
        assert a.recv(timeout=0.05) is None  # CAN: no own frames by default
        ext = can.Message(arbitration_id=0x1ABCDE, data=b"\x01\x02", is_extended_id=True)
        b.send(ext)
        got = a.recv(timeout=1.0)
        assert got.is_extended_id and got.arbitration_id == 0x1ABCDE and not got.is_fd
    finally:
        for h in (a, b, c):
            h.shutdown()
    assert not list(channel_dir(ch).glob("*.sock"))  # shutdown removes its socket


def test_order_is_kept_per_sender(tmp_path):
    ch = _name(tmp_path)
    a, b = LocalBus(ch), LocalBus(ch)
    try:
        for i in range(200):
            a.send(can.Message(arbitration_id=0x100, data=bytes([i % 256]), is_extended_id=False))
        got = [b.recv(timeout=1.0).data[0] for _ in range(200)]
        assert got == list(range(200))
    finally:
        a.shutdown()
        b.shutdown()


def test_a_frame_crosses_processes_and_a_dead_peer_is_forgotten(tmp_path):
    ch = _name(tmp_path)
    rx = LocalBus(ch)
    try:
        code = (
            f"import can; from hil.bus.localbus import LocalBus; b = LocalBus({ch!r}); "
            "b.send(can.Message(arbitration_id=0x300, data=b'hi', is_extended_id=False)); "
            "import os; os._exit(0)"  # dies without shutdown: leaves its socket file behind
        )
        subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
        got = rx.recv(timeout=2.0)
        assert got is not None and bytes(got.data) == b"hi"
        assert len(list(channel_dir(ch).glob("*.sock"))) == 2  # ours + the dead one
        time.sleep(0.06)  # past the peer-list refresh
        rx.send(can.Message(arbitration_id=0x100, data=b"x", is_extended_id=False))
        assert len(list(channel_dir(ch).glob("*.sock"))) == 1  # the refused socket is gone
    finally:
        rx.shutdown()


def test_bad_channel_names_are_refused():
    for bad in ("", "../x", ".hidden", "a/b"):
        with pytest.raises(ValueError, match="plain name"):
            channel_dir(bad)


def test_python_can_finds_it_as_a_plugin_interface(tmp_path):
    ch = _name(tmp_path)
    a = can.Bus(interface="rtctl_local", channel=ch)  # the entry point in pyproject.toml
    b = LocalBus(ch)
    try:
        assert isinstance(a, LocalBus)
        a.send(can.Message(arbitration_id=0x280, data=b"\x00" * 8, is_fd=True))
        got = b.recv(timeout=1.0)
        assert got is not None and got.arbitration_id == 0x280
    finally:
        a.shutdown()
        b.shutdown()
