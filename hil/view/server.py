"""The view's HTTP side: the page, a Server-Sent Events stream of frames, key events.

A :class:`~http.server.ThreadingHTTPServer` on a loopback address, one thread per connection, in
the view's own process (:mod:`hil.view.worker`):

=================  ======  ===============================================================
path               method  what
=================  ======  ===============================================================
``/``              GET     the page (``static/index.html``; its script and style beside it)
``/events``        GET     ``text/event-stream``: each new frame as ``id: SEQ`` + ``data:
                           JSON`` (:mod:`hil.view.frames`); a slow reader gets the latest
                           frame when it is ready again, the ones in between are dropped
``/state.json``    GET     the latest frame (204 before the first)
``/stats.json``    GET     the counters: frames built, sent, skipped; readers; key events;
                           refusals; connections whose client went or timed out
``/key``           POST    ``{"key": KeyboardEvent.key, "down": bool}`` as
                           ``application/json``: the key's down/up goes to ``on_key``
=================  ======  ===============================================================

Only the page's own origin is served: a request whose ``Host`` is not the view's address
(DNS rebinding) or whose ``Origin`` is another site's is refused (403); so is a key event
that is not JSON (415; a cross-site form cannot send JSON without the browser asking first),
too long (413), or not a short key name and a boolean (400). The page loads nothing from
elsewhere (``Content-Security-Policy: default-src 'self'``).

A client that goes away (a reset, a broken pipe: a closed tab, a dropped stream, half a request
and gone) or stalls (nothing sent or taken for :attr:`ViewHandler.timeout`: an idle keep-alive,
a slowloris) ends its connection, counted (``gone``, ``timed_out`` in ``/stats.json``), never
printed on the person's terminal; any other failure on a connection is one line on stderr.
"""

from __future__ import annotations

import json
import sys
import threading
from collections.abc import Callable
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any

#: The page's files (package data of ``hil.view``) and their content types.
ASSETS = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/view.js": ("view.js", "text/javascript; charset=utf-8"),
    "/view.css": ("view.css", "text/css; charset=utf-8"),
}
MAX_KEY_BODY = 256  # [bytes]
MAX_KEY_NAME = 24  # characters ("ArrowRight" is 10)
KEEPALIVE_S = 2.0
#: What a connection raises when its client has gone: an ordinary end of it, counted.
CLIENT_GONE = (BrokenPipeError, ConnectionResetError, ConnectionAbortedError)


class FrameHub:
    """The latest frame, for any number of readers: :meth:`publish` replaces it, each reader
    :meth:`wait` s for one newer than the last it sent (so a slow reader skips frames, and
    nothing queues up)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self.seq = 0
        self.data: bytes | None = None
        self.closed = False
        self.readers = 0
        self.sent = 0  # frames written to readers
        self.skipped = 0  # frames a reader never got (it was still writing an older one)
        #: called (on the reader's thread) when the last reader has gone
        self.on_empty: Callable[[], None] | None = None

    def attach(self) -> None:
        with self._cond:
            self.readers += 1

    def detach(self) -> None:
        with self._cond:
            self.readers -= 1
            empty = self.readers == 0
        if empty and self.on_empty is not None:
            self.on_empty()

    def publish(self, data: bytes) -> int:
        with self._cond:
            self.seq += 1
            self.data = data
            self._cond.notify_all()
            return self.seq

    def wait(self, after: int, timeout: float) -> tuple[int, bytes] | None:
        """The latest frame if newer than ``after`` (waiting up to ``timeout`` [s]), else
        None; None at once once closed."""
        with self._cond:
            self._cond.wait_for(lambda: self.closed or self.seq > after, timeout)
            if self.closed or self.seq <= after or self.data is None:
                return None
            self.skipped += self.seq - after - 1 if after else 0
            return self.seq, self.data

    def count_sent(self) -> None:
        with self._cond:
            self.sent += 1

    def close(self) -> None:
        with self._cond:
            self.closed = True
            self._cond.notify_all()


class KeyEventError(ValueError):
    """A key event the server refuses: ``status`` is the HTTP answer."""

    def __init__(self, status: HTTPStatus, why: str) -> None:
        super().__init__(why)
        self.status = status


def parse_key_event(content_type: str | None, body: bytes) -> tuple[str, bool]:
    """``(key, down)`` of a ``POST /key`` body (module docstring).

    Raises:
        KeyEventError: not JSON (415), or not ``{"key": str, "down": bool}`` with a short
            printable key name (400).
    """
    if (content_type or "").split(";")[0].strip().lower() != "application/json":
        raise KeyEventError(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, "expected application/json")
    try:
        ev = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise KeyEventError(HTTPStatus.BAD_REQUEST, "the body is not JSON") from None
    if not isinstance(ev, dict) or set(ev) != {"key", "down"}:
        raise KeyEventError(HTTPStatus.BAD_REQUEST, 'expected {"key": str, "down": bool}')
    key, down = ev["key"], ev["down"]
    if not isinstance(key, str) or not 0 < len(key) <= MAX_KEY_NAME or not key.isprintable():
        raise KeyEventError(HTTPStatus.BAD_REQUEST, "key: expected a KeyboardEvent.key name")
    if not isinstance(down, bool):
        raise KeyEventError(HTTPStatus.BAD_REQUEST, "down: expected true or false")
    return key, down


class ViewHTTPServer(ThreadingHTTPServer):
    """The server of one :class:`hil.view.LiveView`: its hub, its key callback, the host
    names a request may use."""

    daemon_threads = True
    block_on_close = False

    def __init__(
        self, address: tuple[str, int], hub: FrameHub, on_key: Callable[[str, bool], Any]
    ) -> None:
        super().__init__(address, ViewHandler)
        self.hub = hub
        self.on_key = on_key
        port = self.server_address[1]
        names = {address[0], "127.0.0.1", "localhost", "[::1]"}
        self.hosts = {f"{h}:{port}" for h in names}
        self.origins = {f"http://{h}" for h in self.hosts}
        self.refused = 0  # requests answered with a 4xx (and snapshots it could not read)
        self.key_events = 0
        self.built = 0  # frames published (by whoever feeds the hub)
        self.gone = 0  # connections whose client went away (reset, broken pipe)
        self.timed_out = 0  # connections closed after ViewHandler.timeout of silence
        self._ends = threading.Lock()

    def count_end(self, exc: BaseException) -> bool:
        """Count a connection that ``exc`` ended because its client went away or stalled;
        whether it was one of those (else it is a failure to report)."""
        name = "gone" if isinstance(exc, CLIENT_GONE) else None
        name = "timed_out" if isinstance(exc, TimeoutError) else name
        if name is None:
            return False
        with self._ends:
            setattr(self, name, getattr(self, name) + 1)
        return True

    def handle_error(self, request: Any, client_address: Any) -> None:
        """A connection's exception that reached the server: a client gone or stalled is
        counted, anything else is one line on stderr (not socketserver's traceback)."""
        exc = sys.exc_info()[1]
        if exc is None or self.count_end(exc):
            return
        where = ":".join(str(v) for v in tuple(client_address)[:2])
        text = (str(exc).strip().splitlines() or [""])[0]
        sys.stderr.write(
            f"hil.view: a connection from {where} failed: {type(exc).__name__}: {text}\n"
        )

    def stats(self) -> dict[str, int]:
        """The counters ``/stats.json`` serves."""
        h = self.hub
        return {
            "built": self.built,
            "sent": h.sent,
            "skipped": h.skipped,
            "readers": h.readers,
            "key_events": self.key_events,
            "refused": self.refused,
            "gone": self.gone,
            "timed_out": self.timed_out,
        }


class ViewHandler(BaseHTTPRequestHandler):
    """One connection's requests (module docstring)."""

    server: ViewHTTPServer
    protocol_version = "HTTP/1.1"
    server_version = "rtctl-view"
    #: [s] a socket that neither sends nor takes for this long is closed (an idle
    #: keep-alive connection, a reader that stopped reading its stream)
    timeout = 10.0

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (the base's name)
        pass  # quiet: the run's own output stays readable; refusals are counted

    def log_error(self, format: str, *args: Any) -> None:  # noqa: A002 (the base's name)
        # the base logs a request it timed out (``"Request timed out: %r"``, the TimeoutError)
        # and goes on to close the connection: counted; the rest is quiet like log_message
        if args and isinstance(args[0], TimeoutError):
            self.server.count_end(args[0])

    def handle_one_request(self) -> None:
        try:
            super().handle_one_request()
        except CLIENT_GONE as e:  # reading the request or writing the answer
            self.server.count_end(e)
            self.close_connection = True

    def _refuse(self, status: HTTPStatus, why: str) -> None:
        self.server.refused += 1
        body = (why + "\n").encode()
        self.send_response(status)
        self.send_header("Content-Type", "text/plain; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def _allowed(self) -> bool:
        if self.headers.get("Host") not in self.server.hosts:
            self._refuse(HTTPStatus.FORBIDDEN, "unknown Host")
            return False
        origin = self.headers.get("Origin")
        if origin is not None and origin not in self.server.origins:
            self._refuse(HTTPStatus.FORBIDDEN, "cross-origin request")
            return False
        return True

    def _send(self, status: HTTPStatus, ctype: str, body: bytes) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("Content-Security-Policy", "default-src 'self'")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        self.wfile.write(body)

    def do_GET(self) -> None:
        if not self._allowed():
            return
        path = self.path.split("?")[0]
        if path in ASSETS:
            name, ctype = ASSETS[path]
            body = resources.files("hil.view").joinpath("static", name).read_bytes()
            self._send(HTTPStatus.OK, ctype, body)
        elif path == "/stats.json":
            self._send(HTTPStatus.OK, "application/json", json.dumps(self.server.stats()).encode())
        elif path == "/favicon.ico":
            self._send(HTTPStatus.NO_CONTENT, "image/x-icon", b"")
        elif path == "/events":
            self._stream()
        elif path == "/state.json":
            data = self.server.hub.data
            if data is None:
                self._send(HTTPStatus.NO_CONTENT, "application/json", b"")
            else:
                self._send(HTTPStatus.OK, "application/json", data)
        else:
            self._refuse(HTTPStatus.NOT_FOUND, "no such page")

    def do_POST(self) -> None:
        if not self._allowed():
            return
        if self.path != "/key":
            self._refuse(HTTPStatus.NOT_FOUND, "no such endpoint")
            return
        try:
            n = int(self.headers.get("Content-Length", ""))
        except ValueError:
            self._refuse(HTTPStatus.LENGTH_REQUIRED, "Content-Length required")
            return
        if not 0 < n <= MAX_KEY_BODY:
            self.close_connection = True  # the body is not read
            self._refuse(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"at most {MAX_KEY_BODY} bytes")
            return
        body = self.rfile.read(n)
        try:
            key, down = parse_key_event(self.headers.get("Content-Type"), body)
        except KeyEventError as e:
            self._refuse(e.status, str(e))
            return
        try:
            self.server.on_key(key, down)
        except Exception as e:  # the sink's own failure: answered, never raised further
            self._refuse(HTTPStatus.INTERNAL_SERVER_ERROR, f"key sink failed: {e}")
            return
        self.server.key_events += 1
        self.send_response(HTTPStatus.NO_CONTENT)
        self.send_header("Content-Length", "0")
        self.end_headers()

    def do_PUT(self) -> None:
        self._refuse(HTTPStatus.METHOD_NOT_ALLOWED, "GET or POST only")

    do_DELETE = do_PATCH = do_PUT

    def _stream(self) -> None:
        """Frames as Server-Sent Events until the reader goes or the view closes."""
        hub = self.server.hub
        self.close_connection = True
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Accel-Buffering", "no")
        self.end_headers()
        hub.attach()
        try:
            self.wfile.write(b"retry: 1000\n\n")
            self.wfile.flush()
            last = 0
            while not hub.closed:
                got = hub.wait(last, KEEPALIVE_S)
                if got is None:
                    self.wfile.write(b": keepalive\n\n")
                else:
                    last, data = got
                    self.wfile.write(b"id: %d\ndata: %s\n\n" % (last, data))
                    hub.count_sent()
                self.wfile.flush()
        except (*CLIENT_GONE, TimeoutError) as e:
            self.server.count_end(e)  # the reader went away, or stopped reading
        finally:
            hub.detach()
