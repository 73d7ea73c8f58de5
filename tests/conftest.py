"""Shared fixtures, and the BLAS kernels every test runs with.

numpy picks OpenBLAS's kernels by CPU, and pinned bit-for-bit digests (a seeded controller run,
the lockstep HIL rounds) differ in their last bits between an AVX-512 machine's kernels and an
AVX2 one's. ``OPENBLAS_CORETYPE=Haswell`` (AVX2, on every x86-64 machine of this project) is set
here, before numpy is first imported, so a pinned value tests the code, not the machine.

Under pytest-xdist (``-n 2``, pyproject's addopts) a test marked ``serial`` (what the wall
clock judges: real-time processes, pacing, wall-clock assertions, Chromium, a Ray cluster and
its timeouts) runs alone: no other test runs on any worker while it does (:class:`_Gate`, a
lock the workers share). The serial tests form one xdist group, dealt out last, after the
work units with a slow test, so the workers seldom wait for each other; the tests that share a
module-scoped fixture form another group (the fixture is made once, not on each worker). A
process pool with no clock in its assertions is not serial: beside another test it is slower,
not different. Without xdist (``-n 0``) nothing changes.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_CORETYPE", "Haswell")  # before numpy: see the docstring

import fcntl  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

#: The authors' reference trajectories, placed in data/ (not shipped; tests skip without it).
REFERENCE = Path(__file__).resolve().parents[1] / "data" / "authors_generator_200.npz"


@pytest.fixture(scope="session")
def kin():
    from rtctl.kinematics import PandaKinematics

    return PandaKinematics()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


#: The shipped model (tests that need it skip until it exists).
SHIPPED_ONNX = Path(__file__).resolve().parents[1] / "rtctl" / "models" / "rt-traj100k.onnx"


@pytest.fixture(scope="session")
def rt_onnx(tmp_path_factory) -> Path:
    """An exported RT graph: the shipped one, or one exported from a seeded random model."""
    if SHIPPED_ONNX.is_file():
        return SHIPPED_ONNX
    torch = pytest.importorskip("torch")
    from export import checkpoint
    from export.model import RobotTrajectron
    from export.onnx import export

    d = tmp_path_factory.mktemp("rt_onnx")
    torch.manual_seed(0)
    checkpoint.save(d / "m.pt", RobotTrajectron().eval(), "rt", {"record": {"seed": 0}})
    export(d / "m.pt", d / "m.onnx")
    return d / "m.onnx"


@pytest.fixture(scope="session")
def made_once(tmp_path_factory) -> Callable[[str, Callable[[Path], object]], Path]:
    """``made_once(name, make)``: the directory ``name`` that ``make(directory)`` fills, made
    once a run and shared by the xdist workers (the first to ask makes it, under a lock; the
    others wait for it), for a module fixture that a serial test shares with the others."""
    run_dir = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):  # <the run's directory>/popen-gwN (xdist's)
        run_dir = run_dir.parent

    def get(name: str, make: Callable[[Path], object]) -> Path:
        out = run_dir / name
        with open(run_dir / f"{name}.lock", "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not (out / ".made").is_file():
                shutil.rmtree(out, ignore_errors=True)
                out.mkdir()
                make(out)
                (out / ".made").touch()
        return out

    return get


# -- serial tests under pytest-xdist ----------------------------------------------------------
#: Fixture scopes whose value a module's tests share: such a module is one xdist group.
_SHARED_SCOPES = ("module", "class", "package")
_GATE = pytest.StashKey["_Gate"]()


class _Gate:
    """A readers-writer lock over two files that the workers of one run share (beside their
    temporary directories): every test holds ``room`` shared, a serial test holds it alone.
    ``turn`` is taken on the way in, by a serial test until it is done, so that a serial test
    waiting for the room is not starved by the other worker's stream of tests: each of them
    waits behind it at ``turn``. The kernel drops a dead worker's locks."""

    def __init__(self, run_dir: Path) -> None:
        self.turn = open(run_dir / "serial.turn", "a")  # held for the session
        self.room = open(run_dir / "serial.room", "a")

    def enter(self, alone: bool) -> None:
        fcntl.flock(self.turn, fcntl.LOCK_EX)
        fcntl.flock(self.room, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
        if not alone:
            fcntl.flock(self.turn, fcntl.LOCK_UN)

    def leave(self, alone: bool) -> None:
        fcntl.flock(self.room, fcntl.LOCK_UN)
        if alone:
            fcntl.flock(self.turn, fcntl.LOCK_UN)

    def close(self) -> None:
        self.turn.close()
        self.room.close()


def pytest_configure(config: pytest.Config) -> None:
    # an xdist worker: its --basetemp is <the run's directory>/popen-gwN (set by the controller)
    if getattr(config, "workerinput", None) is not None and config.option.basetemp:
        config.stash[_GATE] = _Gate(Path(config.option.basetemp).parent)


def pytest_unconfigure(config: pytest.Config) -> None:
    gate = config.stash.get(_GATE, None)
    if gate is not None:
        gate.close()


def _shared_group(item: pytest.Item) -> str | None:
    """The module of ``item`` if it uses a fixture its module's tests share, with the values of
    those fixtures' parameters (each value is made once, so its tests may go apart); else None."""
    info = getattr(item, "_fixtureinfo", None)  # None: not a test function (a doctest)
    defs = {} if info is None else info.name2fixturedefs
    shared = sorted(n for n, d in defs.items() if d and d[-1].scope in _SHARED_SCOPES)
    if not shared:
        return None
    params = getattr(item, "callspec", None)
    values = (
        [] if params is None else [f"{n}={params.params[n]}" for n in shared if n in params.params]
    )
    name = item.nodeid.split("::")[0] + "".join(f" {v}" for v in values)
    return name.replace("]", ")")  # xdist reads a name ending in "]" as no group


@pytest.hookimpl(tryfirst=True)  # before xdist reads the xdist_group marks
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The serial tests are one xdist group; the tests that share a module's fixture (at one
    value of its parameters) are another."""
    for item in items:
        group = "serial" if item.get_closest_marker("serial") is not None else _shared_group(item)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))


@pytest.hookimpl(tryfirst=True)  # before the worker sends xdist its list
def pytest_collection_finish(session: pytest.Session) -> None:
    """On an xdist worker (after the deselection and pytest's own fixture order), the order in
    which the scheduler deals out the work units (the worker sends it this list): the units
    with a slow test first, the serial group last; a unit's tests stay together, in order."""
    if session.config.stash.get(_GATE, None) is None:
        return
    first: dict[str, int] = {}
    weight: dict[str, tuple[bool, bool]] = {}
    for i, item in enumerate(session.items):
        unit = _unit(item)
        first.setdefault(unit, i)
        serial, slow = unit == "serial", item.get_closest_marker("slow") is not None
        was = weight.get(unit, (serial, True))
        weight[unit] = (serial, was[1] and not slow)
    session.items.sort(key=lambda it: (*weight[_unit(it)], first[_unit(it)]))


def _unit(item: pytest.Item) -> str:
    """The xdist work unit of ``item``: its groups' names as xdist joins them, else the test."""
    names = {
        str(m.args[0] if m.args else m.kwargs.get("name", "default"))
        for m in item.iter_markers("xdist_group")
    }
    return "_".join(sorted(names)) if names else item.nodeid


def pytest_runtest_setup(item: pytest.Item) -> None:
    """On an xdist worker torch computes on one thread: the two workers have a core each, and
    torch's two threads beside the other worker's test wait on each other at every step (a
    training test took 2-3x as long). Each test, as a test's training may have set another."""
    if item.config.stash.get(_GATE, None) is not None and "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None):
    """Set-up, call and tear-down of ``item`` inside the gate (alone if it is serial)."""
    gate = item.config.stash.get(_GATE, None)
    if gate is None:
        return (yield)
    alone = item.get_closest_marker("serial") is not None
    gate.enter(alone)
    try:
        return (yield)
    finally:
        gate.leave(alone)
