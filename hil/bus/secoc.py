"""Authenticated frames, optional, in the spirit of AUTOSAR SecOC: who may move the arm.

The plain protocol (:mod:`hil.bus.protocol`) guards against faults, not senders: its CRC-8 and its
8-bit counter are public arithmetic, so any node on the bus can forge a frame that passes them.
In the authenticated mode each node holds a shared key and every frame that moves the arm or
changes what a node does is sent *secured*: the plain frame, unchanged (its counter and CRC-8
included), followed by a freshness value and a truncated MAC::

    secured = plain | freshness (u64, little-endian) | MAC (8 bytes)
    MAC     = HMAC-SHA256(K_id, id (u16 LE) | plain | freshness)[:8]
    K_id    = HMAC-SHA256(K, b"rtctl-secoc-v2" | len(C) (u16 LE) | C | id (u16 LE))

``C``, the *context*, binds every MAC to one bus and one run (:func:`context`): the channel's
name and the run's nonce, a random value ``hil.run`` draws for each run and hands every node
(``--auth-run``; not secret). A frame relayed from another channel, or from another run under
the same key, fails the MAC: one key may serve a rig's runs, one after another or side by side.

(16 bytes more per frame: the CAN FD lengths of :data:`SECURED_LENGTHS`, documented signal by
signal in ``hil/bus/franka_secoc.dbc``, which :func:`secured_dbc` writes from
``hil/bus/franka.dbc``.)

* **Protected** (:data:`PROTECTED`): JointCommand, EnableRequest, EStop, Scene, JointState,
  Buttons, Twist, and the operator's heartbeat (the target it names goes into the trial
  record). RobotStatus and the robot's and driver's heartbeats stay plain: forging them can
  make a node think a peer is alive (the robot process waits for both heartbeats before its
  first trial), never move the arm (the robot's watchdog is on commands) or change a record.
* **Freshness** is a monotonic counter per sender and frame ID, never a window: a receiver
  takes a frame only if its freshness is above the last one it took for that ID (a replay is
  not, whatever its age; a held frame arriving after a newer one is not), and not below the
  receiver's own start (a frame recorded in an earlier run is not). A sender's freshness is
  ``max(last + 1, clock())`` with ``clock`` in microseconds: the wall clock for node processes
  (a restarted sender continues ahead of its previous life, as long as the clocks of the nodes
  agree, as on one machine or under PTP), the run's simulated time in lockstep (deterministic).
  A jump ahead needs the key, so it cannot be forged; it is not refused.
* **Fail safe:** an ``EStop`` with ``engage = 1`` is honoured plain as well (anyone may stop
  the arm, as a hard-wired e-stop circuit); its release (``engage = 0``) only secured.
* What fails is dropped before the node sees it and counted by reason (:data:`REASONS`):
  ``auth_missing`` (a plain frame where a secured one is due), ``auth_length``, ``auth_mac``
  (forged, corrupted, or under another key), ``auth_freshness`` (a replay, a reordered or a
  held frame); the robot raises ``ERR_AUTH`` in its status and counts them in ``rejected``.

The key (>= 16 bytes) comes from a file or an environment variable (:func:`load_key`), is passed
to node processes by its source, never on a command line, and is never logged or printed: a
:class:`Key` shows only its id (a hash of it), which run reports record.

This is a model of SecOC, not a certified implementation: one shared key for all nodes (a real
deployment gives each node only the keys of the IDs it sends, which the per-ID key derivation
above allows without changing the layout), no key exchange or rotation, and MAC truncation to
64 bits (SecOC profiles use 24 to 128).

    python -m hil.bus.secoc --new-key hil.key      # 32 random bytes, hex, mode 0600
    python -m hil.run --auth-key hil.key       # or --auth-key env:RTCTL_CAN_KEY
"""

from __future__ import annotations

import argparse
import hashlib
import hmac
import os
import secrets
import stat
import struct
import sys
import time
from collections.abc import Callable
from pathlib import Path

from hil.bus import protocol as P
from rtctl.errors import ConfigError

#: Frame IDs sent secured in the authenticated mode (module docstring).
PROTECTED = (P.ESTOP, P.COMMAND, P.STATE, P.ENABLE, P.SCENE, P.BUTTONS, P.TWIST)
PROTECTED += (P.HEARTBEAT["operator"],)  # its target goes into the trial record
FRESHNESS_BYTES, MAC_BYTES = 8, 8
AUTH_BYTES = FRESHNESS_BYTES + MAC_BYTES
#: The CAN FD length of each protected frame when secured (every one a valid FD length).
SECURED_LENGTHS = {fid: P.LENGTHS[fid] + AUTH_BYTES for fid in PROTECTED}
#: Why a frame was refused by the authentication layer (the nodes' counter keys).
REASONS = ("auth_missing", "auth_length", "auth_mac", "auth_freshness")
#: The most refused frames a non-blocking :meth:`SecureBus.recv` reads before it returns.
RECV_BUDGET = 64
#: The environment variable ``--auth-key env`` reads.
KEY_ENV = "RTCTL_CAN_KEY"
MIN_KEY_BYTES = 16
_LABEL = b"rtctl-secoc-v2"
_FV = struct.Struct("<Q")
_ID = struct.Struct("<H")


class Key:
    """A shared key; shows only its :attr:`id` (never the key) in ``repr`` and ``str``."""

    __slots__ = ("_bytes", "source")

    def __init__(self, key: bytes, source: str = "<memory>") -> None:
        if len(key) < MIN_KEY_BYTES:
            raise ConfigError(
                f"auth key {source}: {len(key)} bytes, expected at least {MIN_KEY_BYTES}"
            )
        self._bytes, self.source = bytes(key), source

    @property
    def id(self) -> str:
        """8 hex digits naming the key (a hash of it: safe to record)."""
        return hashlib.sha256(b"rtctl-key-id" + self._bytes).hexdigest()[:8]

    def derive(self, frame_id: int, context: bytes = b"") -> bytes:
        """The MAC key of frame ID ``frame_id`` in ``context`` (:func:`context`)."""
        label = _LABEL + _ID.pack(len(context)) + context
        return hmac.digest(self._bytes, label + _ID.pack(frame_id), "sha256")

    def __repr__(self) -> str:
        return f"Key(id={self.id})"

    __str__ = __repr__


def load_key(source: str) -> Key:
    """The key of ``source``: ``env`` (:data:`KEY_ENV`), ``env:NAME``, or a file path. The
    content is hex text (whitespace ignored) or raw bytes; at least 16 bytes.
    :class:`~rtctl.errors.ConfigError`, naming the source and never the content, otherwise.

    A key file must be a regular file (not a FIFO or a device: ``/dev/zero`` would be read
    without end), owned by the user, readable by nobody else (mode ``0600`` or ``0400``, as
    ssh asks of its keys; :func:`new_key_file` writes it so) and at most
    :data:`MAX_KEY_FILE_BYTES`. A source that is no file and looks like a key itself (long hex
    or base64 text) is not echoed in the error."""
    if source == "env" or source.startswith("env:"):
        name = source[4:] or KEY_ENV
        value = os.environ.get(name)
        if not value:
            raise ConfigError(f"--auth-key {source}: the environment variable {name} is not set")
        raw = value.encode()
    else:
        raw = _read_key_file(source)
    text = raw.strip()
    try:
        key = bytes.fromhex(text.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        key = raw  # not hex text: the bytes themselves
    return Key(key, source)


#: The largest key file read [bytes] (a 32-byte key in hex is 65).
MAX_KEY_FILE_BYTES = 4096


def _shown(source: str) -> str:
    """``source`` as an error may show it: not when it looks like key material (someone gave
    the key instead of its file)."""
    looks_like_key = len(source) >= 2 * MIN_KEY_BYTES and not any(c in source for c in "/.~")
    if looks_like_key:
        return "(the value given, not shown: it looks like a key, not a file)"
    return source


def _read_key_file(source: str) -> bytes:
    shown = _shown(source)
    try:
        # O_NONBLOCK: a FIFO opens at once (and is refused below) instead of waiting for a writer
        fd = os.open(source, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except OSError as e:
        raise ConfigError(f"--auth-key {shown}: cannot read it ({e.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(
                f"--auth-key {shown}: not a regular file; expected a key file (mode 0600) or "
                "env:NAME"
            )
        if hasattr(os, "getuid") and st.st_uid != os.getuid():
            raise ConfigError(
                f"--auth-key {shown}: owned by uid {st.st_uid}, not by this user "
                f"(uid {os.getuid()}); expected the user's own key file"
            )
        if st.st_mode & 0o077:
            raise ConfigError(
                f"--auth-key {shown}: mode {stat.S_IMODE(st.st_mode):04o} lets others read or "
                f"write it; expected 0600 (chmod 600 {shown})"
            )
        raw = os.read(fd, MAX_KEY_FILE_BYTES + 1)
        if len(raw) > MAX_KEY_FILE_BYTES:
            raise ConfigError(
                f"--auth-key {shown}: larger than {MAX_KEY_FILE_BYTES} bytes; expected a key "
                "(32 bytes, hex)"
            )
        return raw
    except OSError as e:
        raise ConfigError(f"--auth-key {shown}: cannot read it ({e.strerror})") from None
    finally:
        os.close(fd)


def new_key_file(path: str | Path) -> Key:
    """Write a new random key (32 bytes, hex) to ``path``, readable by its owner only; refuses
    to overwrite."""
    path = Path(path)
    key = secrets.token_bytes(32)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise ConfigError(f"{path}: exists; a new key is never written over an old one") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot create it ({e.strerror})") from None
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    return Key(key, str(path))


def context(channel: str, run: str | None = None) -> bytes:
    """The context a run's MACs are bound to (module docstring): the ``channel`` the nodes
    meet on and the ``run``'s nonce (hex text; ``None``: none, as for nodes started by hand
    without ``--auth-run``)."""
    if run is not None:
        try:
            nonce = bytes.fromhex(run)
        except ValueError:
            raise ConfigError(f"--auth-run {run!r}: expected hex (hil.run draws one)") from None
        if not 8 <= len(nonce) <= 32:
            raise ConfigError(f"--auth-run: {len(nonce)} bytes; expected 8 to 32 (hex)")
    else:
        nonce = b""
    name = channel.encode()
    if len(name) > 255:
        raise ConfigError(f"channel {channel[:40]!r}...: longer than 255 bytes")
    return bytes([len(name)]) + name + nonce


def new_run_nonce() -> str:
    """A fresh run nonce (16 random bytes, hex): what ``hil.run`` passes as ``--auth-run``."""
    return secrets.token_hex(16)


def wall_clock_us() -> int:
    """Microseconds since the epoch: the freshness clock of node processes."""
    return time.time_ns() // 1000


class Authenticator:
    """One node's side of the authenticated mode: seals what it sends, opens what it receives.

    ``clock`` gives microseconds (freshness source and the receiver's floor, its value at
    construction); ``None`` counts from 0 (as a lockstep run's simulated clock at its start).
    ``ctx``: the run's :func:`context` (every node of a run must share it).
    """

    def __init__(self, key: Key, clock: Callable[[], int] | None = None, ctx: bytes = b"") -> None:
        self.key_id = key.id
        self._k = {fid: key.derive(fid, ctx) for fid in PROTECTED}
        self._clock = clock
        self._sent = dict.fromkeys(PROTECTED, -1)
        floor = clock() if clock is not None else 0
        self._last = dict.fromkeys(PROTECTED, floor - 1)  # take only fv > last

    def _mac(self, fid: int, plain: bytes, fv: bytes) -> bytes:
        return hmac.digest(self._k[fid], _ID.pack(fid) + plain + fv, "sha256")[:MAC_BYTES]

    def seal(self, fid: int, plain: bytes) -> bytes:
        """The secured frame of the plain frame ``plain`` under ID ``fid`` (a protected ID)."""
        now = self._clock() if self._clock is not None else 0
        fv = max(self._sent[fid] + 1, now)
        self._sent[fid] = fv
        fvb = _FV.pack(fv)
        return plain + fvb + self._mac(fid, plain, fvb)

    def open(self, fid: int, data: bytes) -> tuple[bytes | None, str | None]:
        """``(plain, None)`` for a secured frame that verifies and is fresh (the freshness
        reference moves to it), else ``(None, reason)``; a plain ``EStop`` that engages is
        passed through, fail safe (module docstring). ``fid`` is a protected 11-bit ID."""
        n = len(data)
        if n == P.LENGTHS[fid]:
            if fid == P.ESTOP and data[0] != 0:
                return data, None  # the node checks its CRC; engaging is never refused here
            return None, "auth_missing"
        if n != SECURED_LENGTHS[fid]:
            return None, "auth_length"
        plain, fvb, mac = data[:-AUTH_BYTES], data[-AUTH_BYTES:-MAC_BYTES], data[-MAC_BYTES:]
        if not hmac.compare_digest(mac, self._mac(fid, plain, fvb)):
            return None, "auth_mac"
        (fv,) = _FV.unpack(fvb)
        if fv <= self._last[fid]:
            return None, "auth_freshness"
        self._last[fid] = fv
        return plain, None


class SecureBus:
    """A python-can bus seen through an :class:`Authenticator`: frames under a protected ID are
    sealed on :meth:`send` and opened on :meth:`recv`; a refused one is dropped, counted in
    :attr:`counts` and reported to :attr:`on_reject` ``(frame_id, reason)``, which the nodes set
    to count it in their own books. Everything else passes unchanged (the nodes check it)."""

    authenticates = True

    def __init__(self, bus, auth: Authenticator) -> None:
        self.bus, self.auth = bus, auth
        self.counts = dict.fromkeys(REASONS, 0)
        self.on_reject: Callable[[int, str], None] | None = None

    def send(self, msg, timeout: float | None = None) -> None:
        fid = msg.arbitration_id
        if fid in SECURED_LENGTHS and not msg.is_extended_id:
            import can

            data = self.auth.seal(fid, bytes(msg.data))
            msg = can.Message(arbitration_id=fid, data=data, is_extended_id=False, is_fd=True)
        self.bus.send(msg, timeout)

    def _open(self, msg):
        fid = msg.arbitration_id
        if msg.is_extended_id or fid not in SECURED_LENGTHS:
            return msg
        plain, why = self.auth.open(fid, bytes(msg.data))
        if why is not None:
            self.counts[why] += 1
            if self.on_reject is not None:
                self.on_reject(fid, why)
            return None
        if len(plain) == len(msg.data):
            return msg  # a plain EStop engage
        import can

        # a new message: a virtual bus hands the same one to every receiver
        return can.Message(
            timestamp=msg.timestamp,
            arbitration_id=fid,
            data=plain,
            is_extended_id=False,
            is_fd=msg.is_fd,
            channel=msg.channel,
        )

    def recv(self, timeout: float | None = None):
        """The next frame that passes (``None`` when none did within ``timeout`` [s]; with
        ``timeout`` 0, also after :data:`RECV_BUDGET` refused frames: a flood of bad frames
        never holds a non-blocking receive)."""
        deadline = None if not timeout else time.monotonic() + timeout
        refused = 0
        while True:
            msg = self.bus.recv(timeout=timeout)
            if msg is None:
                return None
            out = self._open(msg)
            if out is not None:
                return out
            refused += 1
            if deadline is not None:
                timeout = max(0.0, deadline - time.monotonic())
            if timeout == 0.0 and refused >= RECV_BUDGET:
                return None

    def take(self, limit: int):
        """The frames that pass among the next ``limit`` on the bus at most, without waiting
        (:func:`hil.bus.transport.receive`)."""
        for _ in range(limit):
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            out = self._open(msg)
            if out is not None:
                yield out

    def shutdown(self) -> None:
        self.bus.shutdown()

    def __getattr__(self, name: str):  # channel_info, state, ... of the bus underneath
        return getattr(self.bus, name)


def secure(bus, key: Key | None, clock: Callable[[], int] | None = None, ctx: bytes = b""):
    """``bus`` itself without a key, else a :class:`SecureBus` over it, bound to ``ctx``
    (:func:`context`)."""
    return bus if key is None else SecureBus(bus, Authenticator(key, clock, ctx))


# -- the secured DBC ------------------------------------------------------------------------------
DBC_PATH = Path(__file__).with_name("franka_secoc.dbc")


def secured_dbc(plain: str | None = None) -> str:
    """``hil/bus/franka_secoc.dbc``: ``hil/bus/franka.dbc`` with each protected message's length
    grown by :data:`AUTH_BYTES` and its ``freshness`` and ``mac`` signals after the plain ones."""
    text = P.DBC_PATH.read_text() if plain is None else plain
    out = []
    current: int | None = None
    receivers = ""
    for line in text.splitlines():
        if line.startswith("BO_ "):
            if current is not None:
                out.extend(_auth_signals(current, receivers))
            _, ident, name, rest = line.split(" ", 3)
            fid = int(ident)
            current = fid if fid in SECURED_LENGTHS else None
            if current is not None:
                sender = rest.split(" ", 1)[1]
                line = f"BO_ {ident} {name} {SECURED_LENGTHS[fid]} {sender}"
        elif line.startswith(" SG_ ") and current is not None:
            receivers = line.rsplit(" ", 1)[1]
        elif current is not None and not line.strip():
            out.extend(_auth_signals(current, receivers))
            current = None
        elif line.startswith(f"CM_ BO_ {P.ESTOP} "):
            line = line[:-2] + (
                " Authenticated mode: engage = 1 is honoured plain (8 bytes) as well, fail safe; "
                'engage = 0 only secured.";'
            )
        elif line.startswith('CM_ "rtctl'):
            line = line[:-2] + (
                " Authenticated mode (hil/bus/secoc.py): each protected message is the plain one "
                "followed by freshness (u64, monotonic per sender and ID) and mac (the first 8 "
                "bytes of HMAC-SHA256 over the ID, the plain bytes and the freshness, under the "
                'key derived for the ID, the channel and the run).";'
            )
        out.append(line)
    if current is not None:
        out.extend(_auth_signals(current, receivers))
    return "\n".join(out) + "\n"


def _auth_signals(fid: int, receivers: str) -> list[str]:
    start = 8 * P.LENGTHS[fid]
    return [
        f' SG_ freshness : {start}|64@1+ (1,0) [0|1.8446744073709552e+19] "" {receivers}',
        f' SG_ mac : {start + 64}|64@1+ (1,0) [0|1.8446744073709552e+19] "" {receivers}',
    ]


def main(argv: list[str] | None = None) -> int:
    """``python -m hil.bus.secoc``: write a new key file, or the secured DBC (errors: one line,
    exit status 2)."""
    from rtctl.errors import RtctlError

    try:
        return _main(argv)
    except RtctlError as e:
        sys.stderr.write(f"hil.bus.secoc: {e}\n")
        return 2


def _main(argv: list[str] | None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m hil.bus.secoc",
        description="The HIL bus's authenticated mode (hil/bus/secoc.py): make a key, "
        "write the DBC.",
    )
    ap.add_argument("--new-key", metavar="FILE", help="write a new random key here (mode 0600)")
    ap.add_argument(
        "--write-dbc", action="store_true", help=f"rewrite {DBC_PATH.name} from franka.dbc"
    )
    args = ap.parse_args(argv)
    if not (args.new_key or args.write_dbc):
        ap.error("nothing to do: give --new-key FILE and/or --write-dbc")
    if args.new_key:
        key = new_key_file(args.new_key)
        sys.stdout.write(f"hil.bus.secoc: wrote a new key to {args.new_key} (id {key.id})\n")
    if args.write_dbc:
        DBC_PATH.write_text(secured_dbc())
        sys.stdout.write(f"hil.bus.secoc: wrote {DBC_PATH}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
