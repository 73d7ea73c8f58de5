"""The RT belief's prediction in a child process, so that no control step carries model work.

``ControllerConfig(split="worker")``: on the step after a history sample due for a
prediction, the control thread hands the history, the operator's inputs and the goals to a
child process (:class:`PredictionWorker`, one per controller) and goes on; the child runs the
fine split's units (:func:`rtctl.fine.fine_units`, to the end) and writes the result back. It takes
effect ``RTBelief.pipeline_steps`` after the sample (``worker_delay_steps``; by default
:data:`rtctl.schedule.worker.WORKER_DELAY_UNITS` times the fine split's steps), whatever the child's
timing.

The backstop: when the reply is not back the fine split's step count before it is due, the
control thread runs the same units itself, one per step, the last on the due step (the fine
split's per-step share, never a whole prediction in one step), and drops them if the reply
comes first. The units are the same calls with the same arguments in the same order, so the
outputs are the same bits wherever the work ran (tested); a seed still gives the same run.
With ``worker_delay_steps`` equal to the fine split's steps the outputs are the fine split's
bit for bit. A child that died (counted in :attr:`PredictionWorker.lost`) is not restarted:
every later prediction runs as the backstop. :attr:`PredictionWorker.late` counts backstops.

A reply is taken only when its mailbox slot's CRC matches (a slot caught mid-write) *and* its
content can be the reply to the request (:func:`rtctl.offload_wire.check_reply`: its sizes,
dtypes, layout and values; the requests' and replies' bytes, the mailbox and the check are
:mod:`rtctl.offload_wire`). A reply that is not is refused before anything of it
takes effect, counted by its reason in :attr:`PredictionWorker.refused`, and the backstop runs
as for a late reply; as the backstop computes the same bits, a refusal changes no output, only
where the work ran.

Costs on the control thread, each on a step of its own (``benchmarks.bench_step --compare
worker``): the request's floats gathered; the request (~1 kB) written to a shared-memory
mailbox; the reply copied and checked (its CRC, then :func:`rtctl.offload_wire.check_reply`:
14 us on the development VM), on the step the backstop would start; its fast part
(:func:`rtctl.offload_wire.pack_reply`: what taking effect sets, which the child computed)
unpacked; applied on the due step. The goal map's other fields stay packed until
``RTBelief.estimate`` is read.

Starting the child takes about a second: a fresh interpreter (``python -m
rtctl.offload``, never a ``fork`` of a process that may hold onnxruntime's threads, and not
:mod:`multiprocessing`'s ``spawn``, which re-imports the embedding program's main module)
importing numpy and onnxruntime. It runs in its own session (a Ctrl-C meant for the control
program does not reach it) and exits when the controller's end of its pipe closes, also when
the control program is killed. :meth:`PredictionWorker.close` (or
:meth:`rtctl.Controller.close`) stops it; so does garbage collection and interpreter exit.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import time
import weakref
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from rtctl.errors import ConfigError
from rtctl.fine import fine_units, run_all
from rtctl.goals import prepare
from rtctl.offload_wire import (
    ReplySpec,
    _Mailbox,
    check_reply,
    pack_reply,
    unpack,
    unpack_fast,
)

#: the worker and the reply readers :mod:`rtctl.belief` takes from here (the wire's own names
#: are :mod:`rtctl.offload_wire`'s)
__all__ = ["POLL_S", "START_TIMEOUT_S", "PredictionWorker", "unpack", "unpack_fast"]

#: How long the child may take to start and load the model [s].
START_TIMEOUT_S = 60.0
#: How often the child looks for a request [s] (a prediction's result is due
#: ``RTBelief.pipeline_steps`` steps after its request: 18 ms at 1 kHz).
POLL_S = 0.0005


def _background(cfg) -> None:
    """The child as background work (``ControllerConfig.worker_nice``, ``worker_cpus``): where
    it shares a core with the control loop the loop keeps the core (without this a woken child
    ran a whole prediction inside the loop's step: 4.9 ms)."""
    if cfg.worker_cpus:
        os.sched_setaffinity(0, cfg.worker_cpus)  # where it is missing: the start's error
    if cfg.worker_nice == "idle":  # runs only on a core nothing else wants
        try:
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        except (AttributeError, OSError):  # not Linux: the lowest niceness instead
            os.nice(19)
    else:
        os.nice(int(cfg.worker_nice))


def _serve(requests: Connection, replies: Connection) -> None:
    """The child's loop: first ``(model, cfg, decode_parts, split_encoder, cells, mailbox
    path)`` over
    the pipe, then requests from the mailbox, polled every :data:`POLL_S`; the pipe's EOF (the
    controller closed or died) ends it."""
    try:
        model, cfg, decode_parts, split_encoder, cells, path = pickle.loads(requests.recv_bytes())
        _background(cfg)
        from rtctl.predictor import Predictor

        predictor = Predictor(model, gate=cfg.path_gate)
        box = _Mailbox(path, create=False)
    except Exception as e:  # reported to the parent as a ConfigError
        replies.send_bytes(pickle.dumps(("error", f"{type(e).__name__}: {e}")))
        return
    replies.send_bytes(pickle.dumps(("ready", None)))
    last = 0
    while True:
        try:
            if requests.poll(0):  # EOF (or a stop message): the controller is gone
                return
        except (EOFError, OSError):
            return
        req = box.get_request(last)
        if req is None:
            time.sleep(POLL_S)
            continue
        last, positions, inputs, goals = req
        prepare(goals, cfg.goal)  # the goal grid's cached weights: speed only
        units = fine_units(
            predictor, positions, inputs, goals, cfg, decode_parts, split_encoder, cells=cells
        )
        res = run_all(units)
        box.put_reply(last, pack_reply(res, len(goals), cfg.goal.plane_height))


def _stop(proc: subprocess.Popen, requests: Connection, replies: Connection, box) -> None:
    try:
        requests.send_bytes(b"stop")
    except (OSError, ValueError):
        pass
    requests.close()
    try:
        proc.wait(timeout=2.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=2.0)
    replies.close()
    box.close()


class PredictionWorker:
    """The child process of ``split="worker"`` (module doc). Not thread-safe: one controller.

    Raises:
        ConfigError: the child did not start or could not load ``model`` (the message says
            which and why).
    """

    def __init__(
        self, model: str | Path, cfg, decode_parts: int, split_encoder: bool, cells: bool = False
    ) -> None:
        import tempfile

        shm = "/dev/shm" if os.path.isdir("/dev/shm") else None
        fd, path = tempfile.mkstemp(prefix="rtctl-worker-", dir=shm)
        os.close(fd)
        os.unlink(path)
        self._box = _Mailbox(path, create=True)
        req_r, req_w = os.pipe()
        rep_r, rep_w = os.pipe()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "rtctl.offload", str(req_r), str(rep_w)],
                pass_fds=(req_r, rep_w),
                stdin=subprocess.DEVNULL,
                start_new_session=True,
            )
        finally:
            os.close(req_r)
            os.close(rep_w)
        self._requests, self._conn = Connection(req_w, readable=False), Connection(rep_r)
        self._finalizer = weakref.finalize(
            self, _stop, self._proc, self._requests, self._conn, self._box
        )
        try:
            self._requests.send_bytes(
                pickle.dumps((str(model), cfg, decode_parts, split_encoder, cells, path))
            )
            if not self._conn.poll(START_TIMEOUT_S):
                raise ConfigError(
                    f"ControllerConfig.split='worker': the prediction process did not start "
                    f"within {START_TIMEOUT_S:g} s"
                )
            kind, detail = pickle.loads(self._conn.recv_bytes())
        except (EOFError, OSError) as e:
            self._finalizer()
            raise ConfigError(
                f"ControllerConfig.split='worker': the prediction process exited at start ({e})"
            ) from None
        except ConfigError:
            self._finalizer()
            raise
        finally:
            if os.path.exists(path):
                os.unlink(path)  # both sides have it mapped; nothing is left behind
        if kind != "ready":
            self._finalizer()
            raise ConfigError(f"ControllerConfig.split='worker': {model}: {detail}")
        #: due steps whose reply was not back in time (the step computed it itself)
        self.late = 0
        #: replies refused by :func:`check_reply`, by reason (:data:`rtctl.offload_wire.REFUSALS`;
        #: the step computed each itself); :attr:`refusal` the last one's reason and detail
        self.refused: dict[str, int] = {}
        self.refusal: tuple[str, str] | None = None
        self._asked = (0, 0)  # the latest request's ticket and goal count
        self._refused_ticket = 0  # the latest refused reply's ticket: never looked at again
        from rtctl.graph import load_model

        try:
            facts = load_model(model)[1]  # the model file's word, not the child's
        except ConfigError:
            self._finalizer()
            raise
        #: what every reply must be (:func:`check_reply`)
        self.spec = ReplySpec(
            decode_steps=facts["decode_steps"],
            modes=1 if cfg.goal_modes == "ml" else facts["K"],
            goal_input=facts["goal_input"],
            normalised=cfg.goal.method == "analytic",
        )
        #: set when the child died; every later prediction runs in-thread
        self.lost = False
        #: the CPUs the child may run on, read once it is ready (None where the OS cannot say)
        self.cpus = _cpus(self._proc.pid)

    @property
    def alive(self) -> bool:
        return not self.lost and self._finalizer.alive

    def submit(self, ticket: int, h: int, c: int, g: int, values: list[float]) -> None:
        """Hand one prediction's inputs to the child as floats (:meth:`_Mailbox.put_flat`:
        ``H`` positions, ``H`` input frames of ``C``, ``G`` goals, row-major; copied)."""
        if self.alive:
            self._asked = (ticket, g)
            self._box.put_flat(ticket, h, c, g, values)

    def take_raw(self, ticket: int, wait_s: float, count_late: bool = True) -> bytearray | None:
        """The reply to ``ticket`` as its checked copy (:func:`unpack_fast` and
        :func:`unpack_reply` read it), waiting up to ``wait_s`` [s] for it; ``None`` when it is
        not back by then (counted in :attr:`late` with ``count_late``), when it cannot be the
        reply to the request (:func:`check_reply`; counted in :attr:`refused`, and None from
        then on for that ticket) or the child is gone. A look without a wait and without
        ``count_late`` makes no system call."""
        if not self.alive or ticket == self._refused_ticket:
            return None
        raw = self._box.get_raw(ticket)
        if raw is not None:
            return self._checked(ticket, raw)
        if not (count_late or wait_s > 0):
            return None
        if self._proc.poll() is not None:
            self.lost = True
            return None
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            time.sleep(POLL_S / 10)
            if (raw := self._box.get_raw(ticket)) is not None:
                return self._checked(ticket, raw)
        self.late += count_late
        return None

    def _checked(self, ticket: int, raw: bytearray) -> bytearray | None:
        """``raw`` where it can be the reply to request ``ticket``; None (counted) where not."""
        asked, goals = self._asked
        if asked != ticket:
            fault: tuple[str, str] | None = ("ticket", f"reply {ticket}; expected {asked}")
        else:
            fault = check_reply(raw, self.spec, goals)
        if fault is None:
            return raw
        self._refused_ticket, self.refusal = ticket, fault
        self.refused[fault[0]] = self.refused.get(fault[0], 0) + 1
        return None

    def kill(self) -> None:
        """Kill the child now (tests: a worker that dies mid-run)."""
        self._proc.kill()
        self._proc.wait(timeout=2.0)

    def close(self) -> None:
        """Stop the child (idempotent)."""
        self._finalizer()

    @property
    def pid(self) -> int:
        """The child's process id."""
        return int(self._proc.pid)

    def stats(self) -> dict[str, Any]:
        return {
            "late": self.late, "refused": dict(self.refused), "lost": self.lost,
            "alive": self.alive, "cpus": self.cpus,
        }  # fmt: skip


def _cpus(pid: int) -> list[int] | None:
    """The CPUs process ``pid`` may run on (None where the OS has no affinity call)."""
    try:
        return sorted(os.sched_getaffinity(pid))
    except (AttributeError, OSError):
        return None


if __name__ == "__main__":  # the child: python -m rtctl.offload REQUEST_FD REPLY_FD
    # through the imported module, so that the replies pickle as rtctl.offload's classes
    from rtctl import offload

    offload._serve(
        Connection(int(sys.argv[1]), writable=False), Connection(int(sys.argv[2]), readable=False)
    )
