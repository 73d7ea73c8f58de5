"""Which CAN bus the HIL nodes share: SocketCAN where the kernel has it, else a stand-in.

``hil.run`` (one process) defaults to SocketCAN ``vcan0`` when it exists and python-can's
``virtual`` bus otherwise; the separate node processes (``python -m hil.robot`` ...) need a bus
that crosses processes: SocketCAN, or :mod:`hil.bus.localbus` where the kernel has no CAN.
"""

from __future__ import annotations

import itertools
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from hil.bus.localbus import LocalBus
from hil.bus.virtual import InProcessBus
from rtctl.errors import ConfigError

_channels = itertools.count()
#: The most frames a node reads off its bus in one cycle (:func:`receive`): a genuine cycle has
#: a handful; a flood's excess waits for the next cycles instead of stalling this one.
FRAMES_PER_CYCLE = 64

VCAN_HELP = (
    "sudo ip link add dev vcan0 type vcan && sudo ip link set vcan0 mtu 72 "
    "&& sudo ip link set up vcan0"
)


def socketcan_available(channel: str = "vcan0") -> tuple[bool, str]:
    """Whether the kernel has CAN sockets and ``channel`` exists, and why not."""
    import socket

    if not hasattr(socket, "AF_CAN"):
        return False, "this Python has no AF_CAN"
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError as e:
        return False, f"this kernel has no CAN sockets ({e.strerror})"
    if not Path(f"/sys/class/net/{channel}").exists():
        return False, f"no network device {channel}"
    return True, "ok"


def socketcan_help(channel: str, why: str) -> str:
    """One line saying why SocketCAN ``channel`` cannot be used and what to do instead."""
    return (
        f"socketcan {channel}: {why}; on a kernel with CAN create a virtual bus with: "
        f"{VCAN_HELP} (then --channel vcan0); without kernel CAN use --interface virtual "
        "(one process) or --interface local (--processes)"
    )


def choose_interface(channel: str = "vcan0") -> tuple[str, str | None, str | None]:
    """socketcan on ``channel`` when available, else python-can's virtual bus; the third item
    is the notice to show when it fell back (None on SocketCAN)."""
    ok, why = socketcan_available(channel)
    if ok:
        return "socketcan", channel, None
    notice = (
        f"hil.run: bus: python-can's virtual bus ({why}); for SocketCAN create vcan0 with: "
        f"{VCAN_HELP}"
    )
    return "virtual", None, notice


def default_interface(channel: str = "vcan0") -> tuple[str, str | None]:
    """socketcan on ``channel`` when available, else python-can's virtual bus (with a notice
    on stderr)."""
    iface, ch, notice = choose_interface(channel)
    if notice is not None:
        print(notice, file=sys.stderr)
    return iface, ch


INTERFACES = ("socketcan", "virtual", "local")


def make_bus(interface: str, channel: str | None, n: int = 3) -> tuple[list, str]:
    """``n`` bus handles on one channel (one per node, plus one for a logger) and the channel.

    ``virtual``: python-can's in-process bus (threads of one process;
    :class:`hil.bus.virtual.InProcessBus`, its frame copy made cheap); ``local``:
    :class:`hil.bus.localbus.LocalBus`, machine-local Unix sockets (separate processes without
    kernel CAN); ``socketcan``: the kernel's CAN FD socket on ``channel`` (e.g. ``vcan0``).
    """
    if interface == "virtual":
        ch = channel or f"rtctl-hil-{next(_channels)}"
        return _open(n, lambda: InProcessBus(channel=ch)), ch
    if interface == "local":
        ch = channel or f"rtctl-hil-{os.getpid()}-{next(_channels)}"
        return _open(n, lambda: LocalBus(channel=ch)), ch
    if interface != "socketcan":
        raise ConfigError(f"interface: {interface!r} is not one of {', '.join(INTERFACES)}")
    if channel is None:
        ok, why = socketcan_available()
        if not ok:
            raise ConfigError(socketcan_help("vcan0", why))
        raise ConfigError("interface socketcan needs a channel (e.g. vcan0)")
    ok, why = socketcan_available(channel)
    if not ok:
        raise ConfigError(socketcan_help(channel, why))
    import can

    sock = channel
    return _open(n, lambda: can.Bus(interface="socketcan", channel=sock, fd=True)), channel


def _open(n: int, make: Callable[[], Any]) -> list:
    """``n`` buses from ``make``; those already open are shut down if a later one fails."""
    buses: list = []
    try:
        for _ in range(n):
            buses.append(make())
    except BaseException:
        for b in buses:
            b.shutdown()
        raise
    return buses


def receive(bus, limit: int = FRAMES_PER_CYCLE) -> Iterator[Any]:
    """The frames waiting on ``bus`` without waiting, at most ``limit`` of them read: a frame the
    authentication layer refuses counts (:meth:`hil.bus.secoc.SecureBus.take`), so a flood of
    bad frames costs a cycle at most ``limit`` reads, and what is left waits on the bus (the
    genuine frames behind it grow old, and the robot's watchdog brakes the arm when they are
    too old to answer)."""
    take = getattr(bus, "take", None)
    if take is not None:
        yield from take(limit)
        return
    for _ in range(limit):
        msg = bus.recv(timeout=0.0)
        if msg is None:
            return
        yield msg
