"""A CAN bus between processes of one machine, for when the kernel has no SocketCAN.

python-can's ``virtual`` bus lives inside one process, and its ``udp_multicast`` bus sends
through the network stack (its traffic can leave the machine). :class:`LocalBus` is the small
missing piece: every bus handle on a channel listens on a Unix socket in the channel's
directory (:func:`channel_dir`) and a sent frame goes to every other handle there, so the HIL
nodes can run as separate processes (``python -m hil.robot`` / ``hil.driver`` /
``hil.operator``) on a machine without CAN, with the same code as on ``vcan0``. Nothing leaves
the machine: Unix sockets have no network address.

Semantics are CAN's where it matters here: a frame reaches every other handle on the channel
(never the sender's own), in order per sender; a handle that joins late sees only later frames.
Unlike CAN, a receiver that falls a thousand frames behind loses frames; the sender counts them
in ``dropped``. A handle whose process died leaves a socket file that refuses connections; the
first sender to meet it removes it. (Unix *datagram* sockets would be simpler, but Linux queues
only ``net.unix.max_dgram_qlen`` = 10 datagrams per receiver, which a 1 ms controller step
overflows; a connected ``SOCK_SEQPACKET`` socket buffers by bytes.)

The directories are this user's alone: whoever can write a channel's directory can bind a
socket there and receive every frame, or delete the sockets and stop a run. The base is
``$XDG_RUNTIME_DIR/rtctl-can`` where ``$XDG_RUNTIME_DIR`` is set and this user's (a directory,
not a symlink, owned by this uid, no group or other write), else ``$TMPDIR/rtctl-can-<uid>``;
the base and each channel's directory are made with mode 0700, and every handle, before it
binds or connects anything, checks both with ``os.lstat``: a directory, not a symlink, owned
by this uid, no group or other write, and for the base no group or other access at all.
Anything else (another user made the directory first, or a symlink to one) is refused with a
:class:`rtctl.errors.ConfigError` naming the path, its owner and mode.

Use it through :func:`hil.run.make_bus` (``--interface local``) or directly:
``LocalBus(channel="hil")``.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import socket
import stat
import struct
import tempfile
import time
from collections import deque
from pathlib import Path

import can

from rtctl.errors import ConfigError

# wire format: arbitration id, flags (extended, fd, brs, remote, error), length, then the data
_HEAD = struct.Struct("<IBB")
#: The most frames one receive reads from one sender's socket before it hands frames out.
DRAIN_FRAMES = 64
_EXT, _FD, _BRS, _RTR, _ERR = 1, 2, 4, 8, 16


def base_dir() -> Path:
    """The directory of this user's channels (module doc): ``$XDG_RUNTIME_DIR/rtctl-can``
    where ``$XDG_RUNTIME_DIR`` is this user's, else ``$TMPDIR/rtctl-can-<uid>``."""
    run = os.environ.get("XDG_RUNTIME_DIR", "")
    if os.path.isabs(run) and _fault(Path(run), 0o022) is None:
        return Path(run) / "rtctl-can"
    return Path(tempfile.gettempdir()) / f"rtctl-can-{os.getuid()}"


def channel_dir(channel: str) -> Path:
    """Where the sockets of ``channel`` live (in :func:`base_dir`)."""
    if not channel or "/" in channel or channel.startswith("."):
        raise ConfigError(f"LocalBus channel must be a plain name, got {channel!r}")
    return base_dir() / channel


def _fault(path: Path, forbidden: int) -> str | None:
    """What makes ``path`` not this user's private directory (``forbidden``: the mode bits it
    must not have), or None; read with ``os.lstat`` (a symlink is never followed)."""
    try:
        st = os.lstat(path)
    except OSError as e:
        return f"cannot be read ({e.strerror})"
    mode, uid = stat.S_IMODE(st.st_mode), os.getuid()
    what = (
        "is a symlink" if stat.S_ISLNK(st.st_mode)
        else "is not a directory" if not stat.S_ISDIR(st.st_mode)
        else "is not this user's" if st.st_uid != uid
        else "is open to others" if mode & forbidden
        else None
    )  # fmt: skip
    if what is None:
        return None
    return f"{what} (owner uid {st.st_uid}, mode {mode:04o})"


def _private_dir(path: Path, forbidden: int) -> None:
    """Make ``path`` (mode 0700) unless it exists, then check it (:func:`_fault`).

    Raises:
        ConfigError: it is not this user's private directory (the path, its owner and mode,
            and what is expected).
    """
    with contextlib.suppress(FileExistsError):
        os.mkdir(path, 0o700)
    if (fault := _fault(path, forbidden)) is not None:
        access = "group or other access" if forbidden == 0o077 else "group or other write"
        raise ConfigError(
            f"LocalBus: {path} {fault}; expected a directory, not a symlink, owned by uid "
            f"{os.getuid()} (this user) with no {access} (made here with mode 0700). Another "
            "user may have "
            "made it to read or stop this user's frames: remove it, or set TMPDIR"
        )


def open_channel_dir(channel: str) -> Path:
    """:func:`channel_dir`, made where missing and checked, with its base (module doc).

    Raises:
        ConfigError: the channel name, or a directory that is not this user's private one.
    """
    d = channel_dir(channel)
    _private_dir(d.parent, 0o077)
    _private_dir(d, 0o022)
    return d


def encode(msg: can.Message) -> bytes:
    flags = (
        (_EXT if msg.is_extended_id else 0)
        | (_FD if msg.is_fd else 0)
        | (_BRS if msg.bitrate_switch else 0)
        | (_RTR if msg.is_remote_frame else 0)
        | (_ERR if msg.is_error_frame else 0)
    )
    data = bytes(msg.data)
    return _HEAD.pack(msg.arbitration_id, flags, len(data)) + data


def decode(raw: bytes, channel: str) -> can.Message:
    fid, flags, n = _HEAD.unpack_from(raw)
    return can.Message(
        timestamp=time.time(),
        arbitration_id=fid,
        is_extended_id=bool(flags & _EXT),
        is_fd=bool(flags & _FD),
        bitrate_switch=bool(flags & _BRS),
        is_remote_frame=bool(flags & _RTR),
        is_error_frame=bool(flags & _ERR),
        data=raw[_HEAD.size : _HEAD.size + n],
        dlc=n,
        channel=channel,
        is_rx=True,
    )


class LocalBus(can.BusABC):
    """One handle on a machine-local CAN channel (see the module docstring).

    Each handle listens on a Unix ``SOCK_SEQPACKET`` socket (message boundaries kept, in order,
    buffered by bytes: about a thousand frames with the 1 MiB send buffer set here) and
    connects to every other handle it finds on the channel, re-reading the channel's
    directory every ``peer_refresh_s``.
    """

    def __init__(self, channel: str = "rtctl", peer_refresh_s: float = 0.05, **kwargs) -> None:
        self.channel_info = f"LocalBus {channel}"
        self._channel = str(channel)
        self._dir = open_channel_dir(self._channel)  # checked before anything binds there
        self._path = self._dir / f"{os.getpid()}-{id(self):x}.sock"
        self._listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._listener.bind(str(self._path))
        self._listener.listen(64)
        self._listener.setblocking(False)
        self._out: dict[str, socket.socket] = {}  # peer path -> our connection to it
        self._in: list[socket.socket] = []  # peers' connections to us
        self._pending: deque[bytes] = deque()
        self._peers_at = -1.0
        self._refresh = peer_refresh_s
        self.dropped = 0
        super().__init__(channel=self._channel, **kwargs)

    # -- send -------------------------------------------------------------------------------------
    def _connect_new_peers(self) -> None:
        now = time.monotonic()
        if now - self._peers_at <= self._refresh:
            return
        self._peers_at = now
        me = self._path.name
        for name in os.listdir(self._dir):
            path = str(self._dir / name)
            if not name.endswith(".sock") or name == me or path in self._out:
                continue
            s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
            try:
                s.connect(path)
            except OSError as e:
                s.close()
                if e.errno in (errno.ECONNREFUSED, errno.ENOENT):  # its process is gone
                    with contextlib.suppress(OSError):
                        os.unlink(path)
                continue  # EAGAIN (its backlog is full): try at the next refresh
            s.setblocking(False)
            self._out[path] = s

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._connect_new_peers()
        raw = encode(msg)
        for path, s in list(self._out.items()):
            try:
                s.send(raw)
            except BlockingIOError:  # that receiver is far behind: it loses the frame
                self.dropped += 1
            except OSError:  # it closed (shut down or died)
                s.close()
                del self._out[path]

    # -- receive ----------------------------------------------------------------------------------
    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self._listener.accept()
            except BlockingIOError:
                return
            conn.setblocking(False)
            self._in.append(conn)

    def _drain(self, ready: list) -> None:
        """Read what the ready sockets hold, at most :data:`DRAIN_FRAMES` frames from each (a
        sender that floods faster than this reads would keep a drain to its end going)."""
        for s in ready:
            if s is self._listener:
                self._accept()
                continue
            for _ in range(DRAIN_FRAMES):
                try:
                    raw = s.recv(4096)
                except BlockingIOError:
                    break
                except OSError:
                    raw = b""
                if not raw:  # the peer closed its end
                    s.close()
                    self._in.remove(s)
                    break
                self._pending.append(raw)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if not self._pending:
            ready, _, _ = select.select([self._listener, *self._in], [], [], 0.0)
            if not ready and timeout != 0:
                ready, _, _ = select.select([self._listener, *self._in], [], [], timeout)
            self._drain(ready)
            if not self._pending and any(r is self._listener for r in ready):
                # only a new connection: wait on for its frames (within the timeout, roughly)
                ready, _, _ = select.select(self._in, [], [], 0.0 if timeout == 0 else timeout)
                self._drain(ready)
        if not self._pending:
            return None, False
        return decode(self._pending.popleft(), self._channel), False

    def fileno(self) -> int:
        return self._listener.fileno()

    def shutdown(self) -> None:
        for s in [*self._out.values(), *self._in, self._listener]:
            with contextlib.suppress(OSError):
                s.close()
        self._out.clear()
        self._in.clear()
        with contextlib.suppress(OSError):
            self._path.unlink()
        super().shutdown()
