"""Keys from a terminal without a display: termios non-canonical mode, a reader thread.

:class:`TerminalKeys` puts the terminal on ``fd`` (stdin) into non-canonical, no-echo mode with
signals off (so Ctrl-C is a byte, not a ``KeyboardInterrupt`` in the middle of the control
loop), reads bytes on its own thread, turns them into the paper's keys (arrows as the ``ESC [ A``
/ ``ESC O A`` sequences terminals send) and feeds a :class:`~hil.human.keys.KeyState`. The
terminal's settings are restored by :meth:`TerminalKeys.close` (and at exit).

**The release rule.** A terminal reports no key-up: it sends a key once when pressed and, while
it is held, again after the *repeat delay* (typically 250-660 ms: ``xset q`` shows X's,
``kbdrate`` the console's) at the *repeat rate* (25-40 per second). So the state
(:class:`~hil.human.keys.KeyState` with ``hold_s``) holds a key for ``hold_s`` = 0.7 s after its
first press, longer than the usual repeat delays, and for ``repeat_hold_s`` = 0.15 s after each
repeat, several repeat periods: a held key stays down, and a released one goes up 0.15 s after
its last repeat (0.7 s after a single tap: a tap moves the arm up to 7 cm at 0.1 m/s). Space
stops at once. Terminals repeat only the key pressed last, so holding two keys in a terminal
moves along the last one only: diagonals need the browser page or a gamepad. Set ``hold_s``
just above your terminal's repeat delay for shorter taps.

Other keys: ``q`` or Ctrl-C ask to end the session (:attr:`TerminalKeys.quit_requested`); the
end of input (the terminal closed) is a lost device (:attr:`TerminalKeys.lost`); everything
else is ignored.
"""

from __future__ import annotations

import atexit
import os
import select
import threading

from hil.human.devices import InputDeviceError, KeyboardInput
from hil.human.keys import KeyState

#: The terminal's bytes for the layout's keys (xterm, VT100 and application cursor mode).
SEQUENCES = {
    b"\x1b[A": "ArrowUp",
    b"\x1b[B": "ArrowDown",
    b"\x1b[C": "ArrowRight",
    b"\x1b[D": "ArrowLeft",
    b"\x1bOA": "ArrowUp",
    b"\x1bOB": "ArrowDown",
    b"\x1bOC": "ArrowRight",
    b"\x1bOD": "ArrowLeft",
}
#: The bytes that ask to end the session: ``q``, ``Q``, Ctrl-C.
QUIT = (b"q", b"Q", b"\x03")
#: The release rule's holds [s] (module docstring).
HOLD_S, REPEAT_HOLD_S = 0.7, 0.15


def parse(buf: bytes) -> tuple[list[str], bytes]:
    """The key names in ``buf`` (``"ArrowUp"``, ``"a"``, ``" "``, ``"quit"``; other bytes are
    dropped) and the unfinished escape sequence at its end, to prepend to the next read."""
    keys: list[str] = []
    i = 0
    while i < len(buf):
        b = buf[i : i + 1]
        if b == b"\x1b":
            seq = buf[i : i + 3]
            if len(seq) < 3 and seq in (b"\x1b", b"\x1b[", b"\x1bO"):
                return keys, buf[i:]  # the rest of the sequence is still on its way
            if seq in SEQUENCES:
                keys.append(SEQUENCES[seq])
                i += 3
                continue
            i += 1  # a lone Esc, or a sequence we do not use (F-keys, Home...): drop it whole
            if buf[i : i + 1] == b"[":  # CSI: parameters 0x30-0x3f, intermediates, a final byte
                j = i + 1
                while j < len(buf) and 0x20 <= buf[j] <= 0x3F:
                    j += 1
                if j == len(buf):
                    return keys, buf[i - 1 :]
                i = j + 1
            elif buf[i : i + 1] == b"O":
                i += 2
            continue
        if b in QUIT:
            keys.append("quit")
        elif 32 <= b[0] < 127:
            keys.append(b.decode("ascii"))
        i += 1
    return keys, b""


class TerminalKeys:
    """Feed ``keys`` from the terminal on ``fd`` (module docstring); :meth:`start` begins.

    Raises (from :meth:`start`):
        InputDeviceError: ``fd`` is not a terminal, or this process is not its foreground job
            (a background job would be stopped, silently, on its first read).
    """

    def __init__(self, keys: KeyState, fd: int = 0) -> None:
        self.keys, self.fd = keys, fd
        self.quit_requested = False
        self.lost: str | None = None  # why the reader stopped (None: it runs)
        self._saved: list | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> TerminalKeys:
        import termios

        if not os.isatty(self.fd):
            raise InputDeviceError(
                "--input keyboard reads keys from a terminal, and standard input is none; run "
                "it in a terminal (or tmux), or use --input browser --view"
            )
        try:
            foreground = os.tcgetpgrp(self.fd)
        except OSError:  # not this process's controlling terminal: nothing to check against
            foreground = None
        if foreground is not None and foreground != os.getpgrp():
            raise InputDeviceError(
                f"--input keyboard: this process (group {os.getpgrp()}) is not the terminal's "
                f"foreground job (group {foreground}), so the terminal would stop it on its "
                "first read; run it in the foreground (under timeout: timeout --foreground)"
            )
        self._saved = termios.tcgetattr(self.fd)
        mode = termios.tcgetattr(self.fd)
        mode[3] &= ~(termios.ICANON | termios.ECHO | termios.ISIG | termios.IEXTEN)
        mode[6][termios.VMIN], mode[6][termios.VTIME] = 0, 0
        termios.tcsetattr(self.fd, termios.TCSANOW, mode)
        atexit.register(self._restore)
        self._thread = threading.Thread(target=self._run, name="terminal-keys", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        rest = b""
        try:
            while not self._stop.is_set():
                ready, _, _ = select.select([self.fd], [], [], 0.05)
                if not ready:
                    continue
                data = os.read(self.fd, 256)
                if not data:
                    self.lost = "the terminal closed (end of input)"
                    break
                names, rest = parse(rest + data)
                for k in names:
                    if k == "quit":
                        self.quit_requested = True
                    else:
                        self.keys.set(k, True)
        except OSError as e:
            self.lost = f"the terminal failed ({e.strerror or e})"
        finally:
            if self.lost is not None:
                self.keys.release_all()

    def _restore(self) -> None:
        if self._saved is not None:
            import termios

            try:
                termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            except (OSError, termios.error):
                pass
            self._saved = None

    def close(self) -> None:
        """Stop reading and give the terminal its settings back (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self.keys.release_all()
        self._restore()


def terminal_keyboard(
    hold_s: float = HOLD_S,
    repeat_hold_s: float = REPEAT_HOLD_S,
    extra: tuple[KeyState, ...] = (),
    fd: int = 0,
) -> KeyboardInput:
    """The keyboard of the terminal on ``fd`` as an input device, started; ``extra``: more key
    states to add (the browser page's)."""
    keys = KeyState(hold_s=hold_s, repeat_hold_s=repeat_hold_s)
    reader = TerminalKeys(keys, fd).start()
    return KeyboardInput([keys, *extra], "keyboard (terminal)", reader)
