"""The live view: :class:`LiveView`, what a control loop offers its state to.

::

    view = LiveView(on_key=keys.set).start()     # a browser at view.url shows the run
    while running:
        ...one control cycle...
        view.offer(rig)                           # O(1); never blocks, never raises
    view.close()

Nothing of the view runs in the control loop's interpreter but :meth:`LiveView.offer`: the HTTP
server, the frames (:mod:`hil.view.frames`: kinematics, past path, spread, JSON) and the
page's streams live in a child process (:mod:`hil.view.worker`), so they never hold the GIL
the control thread needs (threads would: a frame is ~0.5 ms of Python). ``offer`` returns at
once unless ``1 / max_hz`` [s] has passed since the last snapshot it took; then it copies a few
small arrays into bytes (:func:`hil.view.snapshot.take`, :func:`~hil.view.snapshot.pack`: a
few kB) and sends them over a non-blocking socket: when the child is behind and the socket is
full, the snapshot is dropped (:attr:`LiveView.dropped`), never waited for. The child draws
only the latest snapshot it has, and a browser that reads slowly gets the latest frame when it
is ready again: frames are dropped, a step is never delayed.

Key events come back on the child's stdout; one daemon thread here (asleep in a blocking read)
hands each to ``on_key``. (POSIX: ``pass_fds``; Linux: the ``SOCK_SEQPACKET`` pair, which keeps
each snapshot one message.)
"""

from __future__ import annotations

import ipaddress
import json
import math
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Callable
from typing import Any

from hil.view.snapshot import pack, take
from rtctl.errors import ConfigError, RtctlError

#: [s] how long :meth:`LiveView.start` waits for the view's process to listen
START_TIMEOUT_S = 30.0


class ViewError(RtctlError):
    """The live view cannot serve: its port is taken, its process would not start."""


def _loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class LiveView:
    """A browser view of a running rig (module docstring), served on ``host:port``.

    Args:
        host: a loopback address (the view is for this machine only).
        port: the TCP port; 0 picks a free one (:attr:`url` says which).
        on_key: called on the view's key thread (never the control thread) with each key
            event of the page: ``on_key(key, down)``, ``key`` the browser's
            ``KeyboardEvent.key`` (``"ArrowUp"``, ``"a"``, ``" "``), ``down`` true on key-down;
            e.g. ``hil.human.keys.KeyState.set``. A key still down when the last page goes, or
            at :meth:`close`, gets its key-up.
        max_hz: at most this many frames per second [Hz].

    Raises:
        ConfigError: a bad argument.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8765,
        on_key: Callable[[str, bool], Any] | None = None,
        max_hz: float = 20.0,
    ) -> None:
        if not isinstance(host, str) or not _loopback(host):
            raise ConfigError(f"LiveView host={host!r}; expected a loopback address (127.0.0.1)")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ConfigError(f"LiveView port={port!r}; expected 0..65535 (0: a free one)")
        if not isinstance(max_hz, int | float) or not (math.isfinite(max_hz) and max_hz > 0):
            raise ConfigError(f"LiveView max_hz={max_hz!r}; expected a rate > 0 [Hz]")
        self.host, self.port = host, port
        self.on_key = on_key
        self.max_hz = float(max_hz)
        self.period = 1.0 / self.max_hz
        self._next = -math.inf
        self._sock: socket.socket | None = None
        self._proc: subprocess.Popen | None = None
        self._keys: threading.Thread | None = None
        self._keys_lock = threading.Lock()
        self._held: dict[str, None] = {}  # keys down, in the order they went down
        # counters, each written by one thread only
        self.offers = 0  # offer() calls
        self.taken = 0  # snapshots sent to the view's process (at most max_hz a second)
        self.dropped = 0  # snapshots not sent: the process was behind (its socket full)
        self.errors = 0  # offer() calls whose rig could not be read
        self.key_events = 0  # key events handed to on_key
        self.key_errors = 0  # ... of which on_key raised
        self.last_error: str | None = None

    # -- life -------------------------------------------------------------------------------------
    def start(self) -> LiveView:
        """Start the view's process and wait until it listens; returns ``self``.

        Raises:
            ViewError: the address cannot be listened on (e.g. the port is in use), or the
                process did not start.
        """
        if self._proc is not None:
            return self
        mine, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        cmd = [sys.executable, "-m", "hil.view.worker", "--fd", str(theirs.fileno())]
        cmd += ["--host", self.host, "--port", str(self.port), "--max-hz", str(self.max_hz)]
        try:
            proc = subprocess.Popen(
                cmd, stdout=subprocess.PIPE, text=True, pass_fds=(theirs.fileno(),)
            )
        except OSError as e:
            mine.close()
            raise ViewError(f"live view: cannot start its process: {e}") from None
        finally:
            theirs.close()
        first = self._first_line(proc)
        if not first.startswith("ready "):
            mine.close()
            proc.kill()
            proc.wait()
            if first.startswith("error "):  # it could not listen: the address is taken
                why = f"{first[6:]}; another program holds the port? pick another (0: any free one)"
            else:
                why = f"its process did not start ({first})"
            raise ViewError(f"live view: {why}")
        self.port = int(first.split()[1])
        mine.setblocking(False)
        self._sock, self._proc = mine, proc
        self._keys = threading.Thread(target=self._read_keys, name="view-keys", daemon=True)
        self._keys.start()
        return self

    @staticmethod
    def _first_line(proc: subprocess.Popen) -> str:
        """The process's first stdout line, or why there is none within the time allowed."""
        got: list[str] = []
        out = proc.stdout
        assert out is not None
        reader = threading.Thread(target=lambda: got.append(out.readline()), daemon=True)
        reader.start()
        reader.join(START_TIMEOUT_S)
        if not got:
            return f"no answer within {START_TIMEOUT_S:.0f} s"
        return got[0].strip() or f"it exited with status {proc.wait()}"

    @property
    def url(self) -> str:
        """The page's address (after :meth:`start`, with the port it got)."""
        return f"http://{self.host}:{self.port}/"

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def close(self) -> None:
        """Stop the view: its process ends (its streams with it), held keys are released."""
        sock, self._sock = self._sock, None
        proc, self._proc = self._proc, None
        if sock is not None:
            sock.close()  # the process sees the end of its input and exits
        if proc is not None:
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if self._keys is not None:
            self._keys.join(timeout=2.0)
            self._keys = None
        if proc is not None and proc.stdout is not None:
            proc.stdout.close()
        self.release_keys()

    def __enter__(self) -> LiveView:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the control thread's side ----------------------------------------------------------------
    def offer(self, rig: Any) -> bool:
        """Offer the rig's state now (call once per control cycle; module docstring): returns
        at once, ``True`` when a snapshot was sent. Never raises (an unreadable rig is counted
        in :attr:`errors`, a full socket in :attr:`dropped`)."""
        self.offers += 1
        sock = self._sock
        if sock is None:
            return False
        now = time.monotonic()
        if now < self._next:
            return False
        self._next = now + self.period
        try:
            msg = pack(take(rig))
        except Exception as e:  # never into the control loop
            self.errors += 1
            self.last_error = f"{type(e).__name__}: {e}"
            return False
        try:
            sock.send(msg)
        except BlockingIOError:  # the view's process is behind: drop, never wait
            self.dropped += 1
            return False
        except OSError as e:  # the process has gone: the loop goes on without a view
            self.errors += 1
            self.last_error = f"view process: {e}"
            return False
        self.taken += 1
        return True

    # -- keys (the key thread) --------------------------------------------------------------------
    def _read_keys(self) -> None:
        proc = self._proc
        assert proc is not None and proc.stdout is not None
        for line in proc.stdout:
            parts = line.rstrip("\n").split(" ", 2)
            if len(parts) != 3 or parts[0] != "key":
                continue
            try:
                key, down = json.loads(parts[2]), parts[1] == "1"
            except ValueError:
                continue
            if isinstance(key, str):
                self._key(key, down)

    def _key(self, key: str, down: bool) -> None:
        with self._keys_lock:
            if down:
                self._held[key] = None
            elif key in self._held:
                del self._held[key]
            else:
                return  # a key-up for a key not down (already released)
        self.key_events += 1
        if self.on_key is None:
            return
        try:
            self.on_key(key, down)
        except Exception as e:  # the sink's failure is noted, never raised into anything
            self.key_errors += 1
            self.last_error = f"on_key: {type(e).__name__}: {e}"

    def held(self) -> tuple[str, ...]:
        """The page's keys down now (key-down seen, key-up not yet)."""
        with self._keys_lock:
            return tuple(self._held)

    def release_keys(self) -> None:
        """A key-up for every key still down (the page went, the view closes)."""
        for k in self.held():
            self._key(k, False)

    def stats(self, timeout: float = 2.0) -> dict[str, Any]:
        """Counters: here (offers, snapshots taken and dropped, key events) and, while it
        runs, the view process's (``/stats.json``: frames built, sent and skipped, readers,
        key events, refused requests, connections whose client went away or timed out). Not
        for the control thread (an HTTP request)."""
        out: dict[str, Any] = {
            "offers": self.offers,
            "taken": self.taken,
            "dropped": self.dropped,
            "errors": self.errors,
            "key_events": self.key_events,
            "key_errors": self.key_errors,
            "last_error": self.last_error,
        }
        if self.running:
            try:
                with urllib.request.urlopen(self.url + "stats.json", timeout=timeout) as r:
                    out["process"] = json.loads(r.read())
            except OSError as e:
                out["process"] = {"error": str(e)}
        return out
