"""Shards as Ray tasks: ``rtctl generate --ray`` (:func:`datagen.reaching.run_shards` with
``ray=``).

Each shard is one Ray task (one CPU). The worker makes the shard, writes it as the local path
does (:func:`rtctl.data.write_npz`, into a private temporary directory on its own disk) and
returns the file's bytes, its sha256 and its manifest record. The driver writes the bytes
atomically into the output directory and checks that the file it wrote has the worker's
sha256, so the directory is the one ``--workers N`` makes, byte for byte, and workers need no
shared filesystem. A failed attempt (a worker that dies, a node that goes, an exception, a
sha256 that does not match) is retried; a shard that fails :data:`ATTEMPTS` times stops the
run with :class:`ShardFailed`.

Ray is the ``scale`` extra. Nothing here imports it until a run asks for it, so the core and
the other extras never load it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

from datagen.cli import split_address
from datagen.shards import MakeShard, ShardedConfig, _shard_record, shard_name
from rtctl import data as dataset
from rtctl.errors import RtctlError

#: Tries per shard before the run stops.
ATTEMPTS = 3
#: How long :func:`probe` waits for a cluster's address to take a TCP connection [s].
PROBE_S = 2.0
#: How often the driver collects finished shards and redraws the progress bar [s].
POLL_S = 0.2


class ShardFailed(RtctlError):
    """A shard failed :data:`ATTEMPTS` times on the Ray cluster.

    Args:
        index: the shard.
        attempts: how many times it was tried.
        cause: the last failure, one line (``"WorkerCrashedError: ..."``).
    """

    def __init__(self, index: int, attempts: int, cause: str) -> None:
        self.index, self.attempts, self.cause = index, attempts, cause
        super().__init__(
            f"{shard_name(index)} failed {attempts} times on the Ray cluster; last: {cause}"
        )


def import_ray(local: bool = False) -> ModuleType:
    """Import ray, or say in one line how to install it. ``local``: the run starts its own
    Ray on this machine, so the driver must resolve 127.0.0.1 to itself (Ray otherwise
    swaps a loopback address for the machine's outside one; the variable, read when ray is
    first imported, turns that off)."""
    if local:
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        import ray
    except ImportError as exc:
        raise RtctlError(
            f"--ray needs the scale extra (pip install 'rtctl[scale]'): {exc}"
        ) from None
    return ray


def probe(address: str, timeout_s: float = PROBE_S) -> None:
    """Refuse, in one line, a ``host:port`` where nothing takes a TCP connection within
    ``timeout_s``: ``ray.init`` would wait for minutes there, warning every 5 s. A plain
    connect, closed at once, to the address as given (``auto`` and ``local`` name none).

    Raises:
        RtctlError: not ``host:port`` (or a port outside 1..65535), a host that does not
            resolve, a connection refused or not answered.
    """
    try:
        hp = split_address(address)
    except ValueError as exc:
        raise RtctlError(f"--ray {address}: {exc}") from None
    if hp is None:
        return
    start = "start one with `ray start --head`, or use --ray local"
    try:
        socket.create_connection(hp, timeout=timeout_s).close()
    except socket.gaierror as exc:
        raise RtctlError(f"--ray {address}: cannot resolve {hp[0]} ({exc.strerror})") from None
    except ConnectionRefusedError:
        raise RtctlError(
            f"--ray {address}: nothing listens there (connection refused); {start}"
        ) from None
    except TimeoutError:
        raise RtctlError(
            f"--ray {address}: nothing answers there within {timeout_s:g} s; {start}"
        ) from None
    except OSError as exc:
        raise RtctlError(
            f"--ray {address}: cannot connect ({exc.strerror or exc}); {start}"
        ) from None


def _one_line(exc: BaseException) -> str:
    """``"Type: first line"`` of a failure, through Ray's task-error wrapper."""
    cause = getattr(exc, "cause", None)
    err = cause if isinstance(cause, BaseException) else exc
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}".rstrip(": ")


def cluster_nodes(ray: ModuleType) -> list[dict[str, Any]]:
    """The live nodes: address, host name and CPUs of each."""
    return [
        {
            "node_ip": n.get("NodeManagerAddress"),
            "hostname": n.get("NodeManagerHostname"),
            "cpus": int(n.get("Resources", {}).get("CPU", 0)),
        }
        for n in ray.nodes()
        if n.get("Alive")
    ]


class _Counter:
    """Trajectories finished so far by the running attempt of each shard (a Ray actor on
    the driver's node; the progress bar reads it)."""

    def __init__(self) -> None:
        self.counts: dict[int, tuple[int, int]] = {}

    def add(self, index: int, attempt: int) -> None:
        a, n = self.counts.get(index, (attempt, 0))
        if attempt > a:
            a, n = attempt, 0
        if attempt == a:
            self.counts[index] = (a, n + 1)

    def snapshot(self) -> dict[int, tuple[int, int]]:
        return dict(self.counts)


def shard_task(
    make_shard: MakeShard, config: ShardedConfig, index: int, attempt: int, counter: Any
) -> tuple[bytes, dict[str, Any]]:
    """One shard on a Ray worker: the file's bytes (as :func:`rtctl.data.write_npz` writes
    them) and its manifest record (with the sha256)."""

    def tick() -> None:
        if counter is not None:
            counter.add.remote(index, attempt)

    ts, report = make_shard(config, index, on_trajectory=tick)
    with tempfile.TemporaryDirectory(prefix="rtctl-shard-") as d:
        path = Path(d) / shard_name(index)
        sha = dataset.write_npz(path, ts)
        data = path.read_bytes()
    return data, _shard_record(ts, report, sha)


class _Mismatch(Exception):
    """The file the driver wrote does not have the worker's sha256."""


def write_verified(out: Path, index: int, data: bytes, sha: str) -> None:
    """Write shard ``index``'s bytes atomically (temporary file, then rename) after checking
    the written file's sha256 against ``sha``, the worker's."""
    path = out / shard_name(index)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    got = dataset.sha256_file(tmp)
    if got != sha:
        tmp.unlink()
        raise _Mismatch(f"the driver's copy has sha256 {got[:12]}, the worker's {sha[:12]}")
    tmp.replace(path)


class Connection:
    """The driver's connection to a Ray cluster for one run (a context manager): on entry
    :func:`connect`, on exit disconnect (stopping a ``"local"`` Ray).

    Args:
        address: ``"auto"``, ``"host:port"`` or ``"local"``.
        cpus: a ``"local"`` Ray's CPUs (default: this machine's).

    Raises:
        RtctlError: on entry: nothing listens at ``address`` (:func:`probe`, before ray is
            imported), ray is not installed, or no cluster at ``address``.
    """

    def __init__(self, address: str, cpus: int | None = None) -> None:
        self.address, self.cpus = address, cpus
        self.connect_s = 0.0
        self._ray: ModuleType | None = None
        self._was_connected = True

    def __enter__(self) -> Connection:
        probe(self.address)  # before ray: a wrong address is one line without it too
        ray = import_ray(local=self.address == "local")
        t0 = time.perf_counter()
        self._was_connected = connect(ray, self.address, self.cpus, probed=True)
        self.connect_s = time.perf_counter() - t0
        self._ray = ray
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        ray, self._ray = self._ray, None
        if ray is None or self._was_connected:
            return
        with _deferred_signals(self.address == "local") as got:  # as in connect
            ray.shutdown()
        if got and exc_type is None:
            raise KeyboardInterrupt

    def run(
        self,
        make_shard: MakeShard,
        config: ShardedConfig,
        todo: list[int],
        out: Path,
        *,
        record: Callable[[dict[str, Any]], None],
        on_progress: Callable[[int], None] | None = None,
    ) -> dict[str, Any]:
        """Make shards ``todo`` of ``config`` on the cluster into ``out``.

        ``record(rec)`` is called in the driver for each shard once its file is in place;
        ``on_progress(n)`` with the trajectories finished in this run (finished shards plus
        the running attempts), at most every :data:`POLL_S`. Returns what the manifest keeps
        of the run: the address, the nodes and their CPUs, the retried attempts, and the
        driver's time connecting, writing and verifying shard files and rewriting the
        manifest [s].

        Raises:
            ShardFailed: a shard failed :data:`ATTEMPTS` times.
        """
        ray = self._ray
        assert ray is not None, "Connection.run outside its with block"
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        running: dict[Any, int] = {}
        counter = None
        try:
            nodes = cluster_nodes(ray)
            total_cpus = sum(n["cpus"] for n in nodes)
            here = NodeAffinitySchedulingStrategy(
                ray.get_runtime_context().get_node_id(), soft=True
            )
            counter = ray.remote(num_cpus=0)(_Counter).options(scheduling_strategy=here).remote()
            task = ray.remote(shard_task).options(num_cpus=1, max_retries=0)
            attempts = dict.fromkeys(todo, 0)
            queue, retried, finished, write_s, record_s = list(todo), [], 0, 0.0, 0.0
            limit = max(2, 2 * total_cpus)  # in flight: every CPU busy, one more each queued
            shown = -1
            while queue or running:
                while queue and len(running) < limit:
                    i = queue.pop(0)
                    attempts[i] += 1
                    running[task.remote(make_shard, config, i, attempts[i], counter)] = i
                ready, _ = ray.wait(list(running), num_returns=len(running), timeout=POLL_S)
                for ref in ready:
                    i = running.pop(ref)
                    try:
                        data, rec = ray.get(ref)
                        t = time.perf_counter()
                        write_verified(out, i, data, rec["sha256"])
                        write_s += time.perf_counter() - t
                    except (ray.exceptions.RayError, _Mismatch) as exc:
                        cause = _one_line(exc)
                        if attempts[i] >= ATTEMPTS:
                            raise ShardFailed(i, attempts[i], cause) from None
                        retried.append({"shard": i, "attempt": attempts[i], "cause": cause})
                        queue.insert(0, i)
                        continue
                    t = time.perf_counter()
                    record(rec)
                    record_s += time.perf_counter() - t
                    finished += rec["count"]
                if on_progress is not None:
                    try:
                        snap = ray.get(counter.snapshot.remote(), timeout=10)
                    except ray.exceptions.RayError:  # the counter is gone: whole shards only
                        snap = {}
                    live = sum(
                        n
                        for i, (a, n) in snap.items()
                        if a == attempts[i] and i in running.values()
                    )
                    if finished + live != shown:
                        shown = finished + live
                        on_progress(shown)
            return {
                "address": self.address,
                "nodes": nodes,
                "cpus": total_cpus,
                "retried": retried,
                "connect_s": round(self.connect_s, 3),
                "driver_write_verify_s": round(write_s, 4),
                "driver_manifest_s": round(record_s, 4),
            }
        finally:
            for ref in running:
                ray.cancel(ref, force=True)
            if counter is not None:
                ray.kill(counter)


def connect(ray: ModuleType, address: str, cpus: int | None = None, probed: bool = False) -> bool:
    """Connect the driver to ``address`` (``"auto"``, ``"host:port"``) or, for ``"local"``,
    start a Ray of ``cpus`` CPUs on this machine bound to 127.0.0.1. No dashboard, no usage
    statistics, no worker output on the driver's terminal. Returns whether ray was already
    connected (then it is left connected afterwards). A ``host:port`` is first
    :func:`probe` d (``probed``: the caller did).

    Raises:
        RtctlError: no cluster at ``address`` (one line).
    """
    if ray.is_initialized():
        return True
    if not probed:
        probe(address)
    kw: dict[str, Any] = {
        "include_dashboard": False,
        "log_to_driver": False,
        "logging_level": logging.WARNING,
    }
    if address == "local":
        kw |= {"num_cpus": cpus or os.cpu_count() or 1, "num_gpus": 0}
        kw |= {"_node_ip_address": "127.0.0.1"}
    # a local Ray stopped half-started leaves its agents behind: Ctrl-C waits for the start
    # (a second one does not); ray.init makes SIGTERM exit the driver, and the handler it
    # replaces (the generator's: end like Ctrl-C) comes back afterwards
    with _deferred_signals(address == "local") as got:
        try:
            ray.init(address=address, **kw)
        except (ConnectionError, TimeoutError, ValueError, RuntimeError) as exc:
            raise RtctlError(
                f"--ray {address}: no Ray cluster there ({_one_line(exc)}); start one with "
                "`ray start --head`, or use --ray local"
            ) from None
    if got:
        ray.shutdown()
        raise KeyboardInterrupt
    return False


@contextlib.contextmanager
def _deferred_signals(defer: bool) -> Iterator[list[int]]:
    """With ``defer`` (and in the main thread), SIGINT and SIGTERM inside the block are noted
    in the yielded list, a second one raises KeyboardInterrupt at once; without, they act as
    before. Either way SIGINT's and SIGTERM's handlers are put back afterwards."""
    got: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield got
        return
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def note(signum: int, frame: object) -> None:
        got.append(signum)
        if len(got) > 1:
            raise KeyboardInterrupt

    if defer:
        for s in before:
            signal.signal(s, note)
    try:
        yield got
    finally:
        for s, h in before.items():
            if h is not None:
                signal.signal(s, h)
