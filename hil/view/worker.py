"""The view's own process: the HTTP server, the frames, the keys; none of it in the control
loop's interpreter (so none of it competes with the control thread for the GIL).

    python -m hil.view.worker --fd N [--host 127.0.0.1] [--port 8765] [--max-hz 20]

Started by :meth:`hil.view.LiveView.start`, never by hand. It talks to its parent over two
channels it inherits:

* fd ``N``, its end of a ``SOCK_SEQPACKET`` socket pair: one
  :class:`~hil.view.snapshot.Snapshot` per message (:func:`~hil.view.snapshot.pack`), sent
  without blocking (a full socket means the parent drops the snapshot). End of file there (the
  parent closed it or died) ends this process.
* its stdout, one line per message: ``ready PORT`` once it listens (or ``error WHY`` and exit
  status 2: the address cannot be listened on), then ``key DOWN KEY`` for each key event of the
  page (``DOWN`` 1 or 0, ``KEY`` as JSON), which the parent hands to its ``on_key``.

Every half frame period it takes the snapshots waiting and makes the latest into a frame
(:class:`~hil.view.frames.FrameBuilder`), published to the page's streams
(:class:`~hil.view.server.FrameHub`); older ones are dropped. A key still down when the last
stream closes gets its key-up.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import threading
import time
from typing import TextIO

from hil.view.frames import FrameBuilder
from hil.view.server import FrameHub, ViewHTTPServer
from hil.view.snapshot import unpack

#: [bytes] the largest snapshot message taken (a snapshot is a few kB)
MAX_MESSAGE = 1 << 20
#: [s] the shortest and the longest time between two looks at the socket (however high or
#: low ``max_hz``: the parent rate-limits what it sends; the end of its input is seen soon)
MIN_LOOK_S, MAX_LOOK_S = 0.002, 0.05


class KeyRelay:
    """Key events to the parent (``key DOWN KEY`` lines on ``out``), keeping which are down."""

    def __init__(self, out: TextIO) -> None:
        self.out = out
        self._lock = threading.Lock()
        self._down: dict[str, None] = {}
        self.events = 0

    def __call__(self, key: str, down: bool) -> None:
        with self._lock:
            if down:
                self._down[key] = None
            else:
                self._down.pop(key, None)
            self._write(key, down)

    def _write(self, key: str, down: bool) -> None:
        self.out.write(f"key {int(down)} {json.dumps(key)}\n")
        self.out.flush()
        self.events += 1

    def held(self) -> tuple[str, ...]:
        with self._lock:
            return tuple(self._down)

    def release_all(self) -> None:
        """A key-up for every key still down."""
        with self._lock:
            for k in list(self._down):
                self._write(k, False)
            self._down.clear()


def drain(conn: socket.socket) -> tuple[bytes | None, bool]:
    """Every message waiting on ``conn`` without blocking: the last one (None: none) and
    whether ``conn`` has ended (the parent closed its end, or died)."""
    last = None
    while True:
        try:
            msg = conn.recv(MAX_MESSAGE, socket.MSG_DONTWAIT)
        except BlockingIOError:
            return last, False
        except OSError:
            return last, True
        if not msg:
            return last, True
        last = msg


def serve(conn: socket.socket, server: ViewHTTPServer, relay: KeyRelay, max_hz: float) -> None:
    """Snapshots from ``conn`` into frames on ``server``'s hub until ``conn`` ends.

    It looks at ``conn`` on its own clock (every half frame period, within
    :data:`MIN_LOOK_S` and :data:`MAX_LOOK_S`) rather than waiting on it,
    so a snapshot the control loop sends never wakes this process up (a wake-up may take the
    control loop's CPU on a small machine); it is niced and ``SCHED_BATCH`` for the same
    reason (:func:`yield_cpu`)."""
    builder = FrameBuilder()
    hub = server.hub
    look = min(max(0.5 / max_hz, MIN_LOOK_S), MAX_LOOK_S)
    while True:
        time.sleep(look)
        msg, ended = drain(conn)
        if ended:
            return
        if msg is None:
            continue
        try:
            data = builder.encode(unpack(msg), hub.seq + 1, relay.held())
        except Exception as e:  # a frame it cannot make is skipped
            server.refused += 1
            sys.stderr.write(f"hil.view.worker: frame skipped: {type(e).__name__}: {e}\n")
            continue
        hub.publish(data)
        server.built += 1


def yield_cpu() -> None:
    """Let the control loop have the CPU first: nice 10 and, on Linux, ``SCHED_BATCH`` (no
    preemption of others when this process wakes up)."""
    try:
        os.nice(10)
        if hasattr(os, "sched_setscheduler"):
            os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
    except OSError:
        pass  # not allowed here: the view still works, at the default priority


def main(argv: list[str] | None = None) -> int:
    """``python -m hil.view.worker`` (module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m hil.view.worker", description=__doc__)
    ap.add_argument("--fd", type=int, required=True)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=8765)
    ap.add_argument("--max-hz", type=float, default=20.0)
    args = ap.parse_args(argv)
    yield_cpu()
    conn = socket.socket(fileno=args.fd)
    out = sys.stdout
    relay = KeyRelay(out)
    hub = FrameHub()
    try:
        server = ViewHTTPServer((args.host, args.port), hub, relay)
    except OSError as e:
        out.write(f"error cannot listen on {args.host}:{args.port}: {e.strerror or e}\n")
        out.flush()
        return 2
    hub.on_empty = relay.release_all
    http = threading.Thread(target=server.serve_forever, args=(0.2,), daemon=True)
    http.start()
    out.write(f"ready {server.server_address[1]}\n")
    out.flush()
    try:
        serve(conn, server, relay, args.max_hz)
    except KeyboardInterrupt:
        pass
    finally:
        hub.close()
        try:
            relay.release_all()
        except OSError:  # the parent has gone: it releases its keys itself
            pass
        server.shutdown()
        server.server_close()
        conn.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
