"""Process set-up for a real-time control loop in Python (the loop that calls ``step()``).

Call :func:`prepare_realtime` once, after the controller is built and before the loop:

* ``gc.freeze()``: every object alive after set-up moves to the garbage collector's permanent
  generation, so the collector never traverses it again. Without it the full collections of a
  long run grow with the heap (a step log, recorded trials): measured in the HIL soak, 16-21 ms
  pauses after 90 s at 250 Hz, four to five missed cycles each; with it the worst lateness went
  from 91 to 5 ms. :func:`gc_checkpoint` freezes again at a quiet point (the start of a reach),
  so a full collection only ever sees what was made since. Frozen objects are still freed by
  reference counting; only garbage in reference cycles stays until :func:`release_realtime`.
* optionally ``SCHED_FIFO`` at ``priority`` (Linux, root or CAP_SYS_NICE), so other processes
  cannot preempt the loop. Nothing here can stop a hypervisor from stealing the virtual CPU.

None of this changes what ``step()`` computes; the controller stays bit-for-bit deterministic.
"""

from __future__ import annotations

import contextlib
import gc
import os


def prepare_realtime(priority: int = 0, freeze_gc: bool = True) -> dict:
    """Set up this process for a real-time loop; returns what was done, for the run's report.

    ``priority`` 1..99 asks for ``SCHED_FIFO`` at that priority (0: leave the scheduler alone);
    when the OS refuses, the report says why and the loop runs at normal priority.
    """
    done: dict = {"gc_freeze": False, "sched_fifo": None}
    if freeze_gc:
        gc.collect()
        gc.freeze()
        done["gc_freeze"] = True
    if priority:
        if not 1 <= priority <= 99:
            raise ValueError(f"priority must be 0 (off) or 1..99, got {priority}")
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            done["sched_fifo"] = priority
        except (AttributeError, OSError) as e:
            done["sched_fifo"] = f"refused: {getattr(e, 'strerror', None) or e}"
    return done


def gc_checkpoint() -> None:
    """Freeze what is alive now (cheap: no traversal), at a quiet point such as a trial start."""
    gc.freeze()


def release_realtime(done: dict | None = None) -> None:
    """Undo :func:`prepare_realtime`: unfreeze the collector and, when ``done`` (its report)
    says SCHED_FIFO was set, go back to the normal scheduler."""
    gc.unfreeze()
    if done and isinstance(done.get("sched_fifo"), int):
        with contextlib.suppress(AttributeError, OSError):
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
