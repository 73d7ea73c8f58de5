"""The keyboard's six buttons: the paper's layout and a thread-safe key-down/up state.

The layout is the paper's simulation keyboard (docs/sources.md#law), one key per
button of the six-button pad the real robot used (two buttons per axis), robot base frame
(x away from the base, y to its left, z up):

=============  ======  ==============================
key            button  direction (base frame)
=============  ======  ==============================
Up arrow       +x      away from the robot
Down arrow     -x      towards the robot
Left arrow     +y      to the robot's left
Right arrow    -y      to the robot's right
``a``          +z      up
``z``          -z      down
Space          stop    release every key
``q``          quit    end the session (after the arm is at rest)
=============  ======  ==============================

Several keys may be held at once (diagonals: 26 directions); two opposite keys cancel on their
axis. Keys are named as the browser's ``KeyboardEvent.key`` names them (``"ArrowUp"``,
``"a"``, ``" "``); a letter counts in either case (Shift or Caps Lock held), anything else is
ignored.

:class:`KeyState` is what every keyboard front end feeds: :meth:`KeyState.set` on each key-down
and key-up (the browser page through ``hil.view``, the terminal reader :mod:`hil.human.terminal`
from another thread), while the control loop reads :meth:`KeyState.direction` once per 0.1 s
tick. A terminal reports no key-up, only the press and the key repeats after it, so a state
may also release a key by itself: with ``hold_s`` a key-down holds the key for ``hold_s``
seconds, and each further key-down of the same key (a key repeat) for ``repeat_hold_s`` from
then (the module :mod:`hil.human.terminal` says how long these are and why). A key that is
never released is therefore released anyway: the expiry is checked whenever the state is read,
so it holds even when the thread feeding the state has stopped. The browser page's key-ups may
never come either (the page closed or frozen, its connection gone): it renews the keys it holds
and :func:`page_keys` releases a key the page stopped renewing (:data:`PAGE_HOLD_S`).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping

import numpy as np

from rtctl.errors import ConfigError

#: The paper's keyboard: ``KeyboardEvent.key`` name -> (axis, sign), base frame (module doc).
LAYOUT: Mapping[str, tuple[int, int]] = {
    "ArrowUp": (0, +1),
    "ArrowDown": (0, -1),
    "ArrowLeft": (1, +1),
    "ArrowRight": (1, -1),
    "a": (2, +1),
    "z": (2, -1),
}
#: The stop key: releases every key (the paper's Space = STOP).
STOP_KEY = " "
#: The quit key: asks to end the session (:attr:`KeyState.quits`).
QUIT_KEY = "q"
#: The browser page's dead-man [s]: the page renews every key it holds every
#: :data:`PAGE_RENEW_S` (``hil/view/static/view.js``), and a key not renewed for
#: :data:`PAGE_HOLD_S` releases itself (:func:`page_keys`): a page that vanishes, freezes or
#: loses its connection with a key down lets go of it within 0.35 s.
PAGE_RENEW_S, PAGE_HOLD_S = 0.1, 0.35


def normalise(key: object) -> str | None:
    """The layout's name of ``key`` (a letter in lower case), or ``None`` for anything that is
    not a string."""
    if not isinstance(key, str):
        return None
    return key.lower() if len(key) == 1 else key


class KeyState:
    """Which of the layout's keys are down (module docstring).

    Args:
        layout: key name -> ``(axis, sign)``, axis 0..2 (x, y, z, base frame), sign +-1.
        hold_s: ``None``: a key is down from its key-down to its key-up. A time [s]: a key-down
            also releases the key ``hold_s`` later unless renewed (terminals).
        repeat_hold_s: with ``hold_s``, how long [s] a key-down of a key already down (a key
            repeat) renews it for (default ``hold_s``).
        clock: the monotonic clock [s] the holds are measured on (tests inject their own).
    """

    def __init__(
        self,
        layout: Mapping[str, tuple[int, int]] = LAYOUT,
        hold_s: float | None = None,
        repeat_hold_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        for name, (axis, sign) in layout.items():
            if axis not in (0, 1, 2) or sign not in (-1, 1):
                raise ConfigError(
                    f"KeyState layout {name!r}: ({axis}, {sign}); expected axis "
                    "0..2 and sign -1 or +1"
                )
        for name, v in (("hold_s", hold_s), ("repeat_hold_s", repeat_hold_s)):
            if v is not None and not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"KeyState.{name}={v!r}; expected a time > 0 [s] or None")
        self.layout = dict(layout)
        self.hold_s = hold_s
        self.repeat_hold_s = repeat_hold_s if repeat_hold_s is not None else hold_s
        self.clock = clock
        self._lock = threading.Lock()
        self._down: dict[str, float] = {}  # key -> when it releases itself [s] (inf: never)
        self._muted: dict[str, float] = {}  # key held over a release_all(mute) -> until when
        self.stops = 0  # stop-key presses seen
        self.quits = 0  # quit-key presses seen (the session should end)
        self.events = 0  # key events taken (of the layout's keys and the stop key)

    def set(self, key: str, down: bool) -> None:
        """A key went down (``down`` true) or up. ``key``: a ``KeyboardEvent.key`` name; keys
        outside the layout are ignored; the stop key's key-down releases every key, the quit
        key's also counts in :attr:`quits`."""
        name = normalise(key)
        if name == QUIT_KEY and name not in self.layout:
            if down:
                with self._lock:
                    self._down.clear()
                    self.quits += 1
                    self.events += 1
            return
        if name == STOP_KEY:
            if down:
                with self._lock:
                    self._down.clear()
                    self.stops += 1
                    self.events += 1
            return
        if name not in self.layout:
            return
        with self._lock:
            self.events += 1
            if not down:
                self._down.pop(name, None)
                self._muted.pop(name, None)
                return
            if name in self._muted:
                now = self.clock()
                if self._muted[name] > now:  # a repeat of a key held over the boundary
                    self._muted[name] = self._mute_until(now)
                    return
                del self._muted[name]
            if self.hold_s is None:
                self._down[name] = math.inf
                return
            now = self.clock()
            repeat = self._down.get(name, -math.inf) > now
            hold = self.repeat_hold_s if repeat else self.hold_s
            assert hold is not None  # repeat_hold_s defaults to hold_s
            self._down[name] = max(self._down.get(name, -math.inf), now + hold)

    def release_all(self, mute: bool = False) -> None:
        """Release every key (focus lost, a device gone, the end of a trial).

        ``mute``: a key held now stays up while it goes on repeating: its key-downs are ignored
        until its key-up or, with ``hold_s``, until it has been silent for ``repeat_hold_s``
        (the terminal's repeats stopped); then a key-down is a new press. A trial starts so,
        and a key still repeating from the last one never drives it."""
        with self._lock:
            if mute:
                now = self.clock()
                self._expire()
                for k in self._down:
                    self._muted[k] = self._mute_until(now)
            self._down.clear()

    def _mute_until(self, now: float) -> float:
        return math.inf if self.hold_s is None else now + float(self.repeat_hold_s or 0.0)

    def held(self) -> tuple[str, ...]:
        """The keys down now, in layout order."""
        with self._lock:
            self._expire()
            return tuple(k for k in self.layout if k in self._down)

    def direction(self) -> np.ndarray:
        """The six buttons' direction now: int64 ``(3,)`` in {-1, 0, 1}, base frame (opposite
        keys cancel)."""
        out = np.zeros(3, dtype=np.int64)
        for k in self.held():
            axis, sign = self.layout[k]
            out[axis] += sign
        return np.clip(out, -1, 1)

    def _expire(self) -> None:
        if self.hold_s is None or not self._down:
            return
        now = self.clock()
        for k in [k for k, t in self._down.items() if t <= now]:
            del self._down[k]


def page_keys(clock: Callable[[], float] = time.monotonic) -> KeyState:
    """The key state the live view's page feeds: each key-down holds its key for
    :data:`PAGE_HOLD_S`, renewed by the page's renewals (:data:`PAGE_RENEW_S`), so a key is
    released by its key-up or, when none comes, by the page's silence."""
    return KeyState(hold_s=PAGE_HOLD_S, repeat_hold_s=PAGE_HOLD_S, clock=clock)
