"""Fault injection between a node and the bus: what no one would do to a real arm.

    --faults drop=0.05,delay=2ms,corrupt=0.01,duplicate=0.01,reorder=0.01,silence=300ms@5s,
             bad_id=0.01,bad_length=0.01,estop=8s

:class:`FaultyBus` wraps a python-can bus and applies the faults to the frames a node *sends*
(by default the driver's joint commands): each frame is independently dropped, corrupted (one
random bit flipped), duplicated, swapped with the next one (reorder), sent under an unknown ID
or truncated, with the given probabilities; ``delay`` holds every frame back that long;
``silence=D@T`` swallows everything for ``D`` from ``T`` on; ``estop=T`` sends an e-stop frame at
``T``. Time is the caller's: :meth:`FaultyBus.advance` is called once per control cycle, so
lockstep runs stay reproducible (the random draws come from ``seed``). Counters say what was
injected.
"""

from __future__ import annotations

import re
from collections import deque
from dataclasses import dataclass, field

import can
import numpy as np

from hil.bus import protocol as P
from rtctl.errors import ConfigError

_RATE_KEYS = ("drop", "corrupt", "duplicate", "reorder", "bad_id", "bad_length")


def _seconds(text: str, what: str) -> float:
    m = re.fullmatch(r"\s*([0-9.]+)\s*(ms|s)?\s*", text)
    if not m:
        raise ConfigError(f"--faults {what}={text!r}: expected a duration like 300ms or 2s")
    v = float(m.group(1))
    return v / 1000 if m.group(2) == "ms" else v


@dataclass(frozen=True)
class FaultConfig:
    """Fault probabilities per frame, delays and events [s]."""

    drop: float = 0.0
    corrupt: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    bad_id: float = 0.0
    bad_length: float = 0.0
    delay_s: float = 0.0
    silence: tuple[float, float] | None = None  # (duration, start)
    estop_at_s: float | None = None
    seed: int = 0
    only_ids: tuple[int, ...] = (P.COMMAND,)

    @staticmethod
    def parse(spec: str, seed: int = 0) -> FaultConfig:
        """``"drop=0.05,delay=2ms,silence=300ms@5s,estop=8s"`` -> a config (named errors)."""
        kw: dict = {"seed": seed}
        for part in filter(None, (s.strip() for s in spec.split(","))):
            key, sep, val = part.partition("=")
            if not sep:
                raise ConfigError(f"--faults {part!r}: expected key=value")
            if key in _RATE_KEYS:
                try:
                    p = float(val)
                except ValueError:
                    raise ConfigError(f"--faults {key}={val!r}: expected a probability") from None
                if not 0 <= p <= 1:
                    raise ConfigError(f"--faults {key}={p}: expected a probability in [0, 1]")
                kw[key] = p
            elif key == "delay":
                kw["delay_s"] = _seconds(val, key)
            elif key == "silence":
                d, at, t = val.partition("@")
                if not at:
                    raise ConfigError(f"--faults silence={val!r}: expected DURATION@START")
                kw["silence"] = (_seconds(d, key), _seconds(t, key))
            elif key == "estop":
                kw["estop_at_s"] = _seconds(val, key)
            else:
                raise ConfigError(
                    f"--faults {key!r}: unknown; expected one of {', '.join(_RATE_KEYS)}, "
                    "delay, silence, estop"
                )
        return FaultConfig(**kw)


@dataclass
class FaultCounters:
    sent: int = 0
    dropped: int = 0
    corrupted: int = 0
    duplicated: int = 0
    reordered: int = 0
    bad_id: int = 0
    bad_length: int = 0
    delayed: int = 0
    silenced: int = 0
    estops: int = 0
    by_kind: dict = field(default_factory=dict)


class FaultyBus:
    """A bus wrapper injecting :class:`FaultConfig` faults into :meth:`send`."""

    def __init__(self, bus: can.BusABC, cfg: FaultConfig) -> None:
        self.bus, self.cfg = bus, cfg
        self.rng = np.random.default_rng([cfg.seed, 0xFA17])
        self.counters = FaultCounters()
        self.t = 0.0
        self._held: deque[tuple[float, can.Message]] = deque()
        self._swap: can.Message | None = None
        self._estop_sent = False

    def recv(self, timeout: float | None = None):
        return self.bus.recv(timeout)

    def shutdown(self) -> None:
        self.bus.shutdown()

    def advance(self, t: float) -> None:
        """Set the time to ``t`` [s] and release the frames whose delay is over."""
        self.t = t
        c = self.cfg
        if c.estop_at_s is not None and not self._estop_sent and t >= c.estop_at_s:
            self._estop_sent = True
            self.counters.estops += 1
            self._out(P.frame(P.ESTOP, P.encode_byte(P.ESTOP, 1, 0)))
        while self._held and self._held[0][0] <= t + 1e-12:
            self._out(self._held.popleft()[1])

    def _out(self, msg: can.Message) -> None:
        self.counters.sent += 1
        self.bus.send(msg)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        c, r, n = self.cfg, self.rng, self.counters
        if msg.arbitration_id not in c.only_ids:
            self._out(msg)
            return
        if c.silence is not None and c.silence[1] <= self.t < c.silence[1] + c.silence[0]:
            n.silenced += 1
            return
        u = r.random(6)  # one draw per fault class, always, so the stream stays aligned
        if u[0] < c.drop:
            n.dropped += 1
            return
        data = bytearray(msg.data)
        fid = msg.arbitration_id
        if u[1] < c.corrupt:
            bit = int(r.integers(len(data) * 8))
            data[bit // 8] ^= 1 << (bit % 8)
            n.corrupted += 1
        if u[4] < c.bad_id:
            fid = 0x7A0
            n.bad_id += 1
        if u[5] < c.bad_length:
            data = data[: len(data) // 2]
            n.bad_length += 1
        out = P.frame(fid, bytes(data))
        copies = [out, out] if u[2] < c.duplicate else [out]
        if len(copies) == 2:
            n.duplicated += 1
        for m in copies:
            if self._swap is not None:  # the previous frame was held back: send after this one
                self._emit(m)
                self._emit(self._swap)
                self._swap = None
            elif u[3] < c.reorder:
                self._swap = m
                n.reordered += 1
            else:
                self._emit(m)

    def _emit(self, msg: can.Message) -> None:
        if self.cfg.delay_s > 0:
            self.counters.delayed += 1
            self._held.append((self.t + self.cfg.delay_s, msg))
        else:
            self._out(msg)
