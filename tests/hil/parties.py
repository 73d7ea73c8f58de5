"""A fourth party on the machine-local bus beside a three-process HIL run (the attacker, the
flood, the watcher that stops the operator), for the process-level tests."""

from __future__ import annotations

import threading
from collections.abc import Callable

import can


def run_beside(cfg, party: Callable[[can.BusABC, threading.Event], None]) -> dict:
    """``hil.run.processes.run_processes(cfg)`` as a dict, with ``party(spy, stop)`` running
    on its own thread meanwhile: ``spy`` a bus handle on ``cfg.channel`` (shut down after the
    party returns), ``stop`` set when the run is over (the party should then return; it is
    given 5 s)."""
    from hil.run.processes import run_processes

    stop = threading.Event()

    def body() -> None:
        spy = can.Bus(interface="rtctl_local", channel=cfg.channel)
        try:
            party(spy, stop)
        finally:
            spy.shutdown()

    t = threading.Thread(target=body, daemon=True)
    t.start()
    try:
        return run_processes(cfg).to_dict()
    finally:
        stop.set()
        t.join(5)
