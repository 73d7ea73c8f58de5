"""The input dead-man: when the operator's input frames stop mid-trial (a frozen or dead operator
process, a cut wire), the driver drops the input held to zero after
``hil.nodes.driver.INPUT_TIMEOUT_TICKS`` ticks and the arm comes to rest.

The bound, from the last input frame the driver took: the grasp point is at rest (every joint
slower than 1e-3 rad/s) within the timeout plus :data:`BRAKE_S`, having moved at most
``v_max * (timeout + BRAKE_S)``: at most ``v_max`` while the input is held, then the joint
limiter's stop (well under :data:`BRAKE_S` from the assisted speed: the Panda's accelerations
stop a 0.1 m/s grasp point in a few cycles). Measured in lockstep and with three processes (the
operator's process stopped by SIGSTOP).
"""

import os
import signal
import time
from dataclasses import replace
from pathlib import Path as FsPath

import numpy as np
import pytest

can = pytest.importorskip("can")
pytest.importorskip("pybullet")

from hil.bus import protocol as P  # noqa: E402
from hil.nodes.driver import INPUT_TIMEOUT_TICKS  # noqa: E402
from hil.run.loop import Listener, TrialLoop  # noqa: E402
from tests.hil.parties import run_beside  # noqa: E402

#: What the bound allows for the limiter's stop after the timeout [s] (module docstring).
BRAKE_S = 0.1
REST = 1e-3  # [rad/s]
TICK_S = 0.1


class Path(Listener):
    """The grasp point and the fastest joint after every cycle."""

    def __init__(self, rig):
        self.rig, self.x, self.speed = rig, [], []

    def after_cycle(self, s):
        self.x.append(s.x.copy())
        self.speed.append(float(np.abs(self.rig.robot.world.joint_state()[1]).max()))


def check_bound(x, speed, k_last, rate_hz, v_max):
    """The module docstring's bound, from cycle ``k_last`` (the last input frame taken)."""
    timeout_s = INPUT_TIMEOUT_TICKS * TICK_S
    k_rest = k_last + int(round((timeout_s + BRAKE_S) * rate_hz))
    assert len(x) > k_rest + int(0.5 * rate_hz), "the trial ended before the bound was tested"
    assert max(speed[k_rest:]) < REST  # at rest, and it stays there
    moved = sum(np.linalg.norm(np.diff(np.array(x[k_last:]), axis=0), axis=1))
    assert moved <= v_max * (timeout_s + BRAKE_S)
    return moved, (k_rest - k_last) / rate_hz


@pytest.mark.parametrize("user_input", ["buttons", "twist"])
def test_a_frozen_operator_leaves_the_arm_at_rest_within_the_bound_lockstep(user_input):
    from hil.run import lockstep as hrun
    from hil.run.config import RunConfig

    base = RunConfig(mode="teleop", model=None, seed=5, max_trial_s=3.0)
    cfg = replace(base, operator=replace(base.operator_config(), input=user_input))
    rig = hrun._build(cfg, gui=False)
    freeze_k = int(1.0 * cfg.rate_hz)  # mid-reach: the operator is pressing
    node, sent = rig.operator, {"last": None, "held": None}
    send_input = node._send_input

    def frozen_after(b):  # the operator's process stops: nothing more reaches the bus
        if rig.session.k < freeze_k:
            sent["last"], sent["held"] = rig.session.k, np.array(b)
            send_input(b)

    node._send_input = frozen_after
    path = Path(rig)
    loop, _ = hrun.trial_loop(rig, 0.0)
    try:
        TrialLoop(rig.session, [*loop.listeners, path], told=node.instruction).trial()
    finally:
        rig.close()
    assert sent["held"].any()  # it was holding an input when it froze
    assert rig.driver.counters.input_timeouts == 1
    check_bound(path.x, path.speed, sent["last"], cfg.rate_hz, cfg.controller_config().v_max)


def test_the_dead_man_drops_only_a_silent_input():
    """Inputs that keep coming, even late by up to the timeout, are held; the first cycle past it
    drops them to zero, once; a new frame is taken again."""
    from hil.nodes.driver import DriverNode
    from rtctl import Controller, ControllerConfig

    ch = "deadman-unit"
    dbus, bus = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    try:
        driver = DriverNode(dbus, Controller(ControllerConfig(mode="teleop")), keep=4)
        limit = driver.input_timeout
        assert limit == INPUT_TIMEOUT_TICKS * P.every(P.BUTTONS, 250.0) == 75

        def press(c):
            bus.send(P.frame(P.BUTTONS, P.encode_byte(P.BUTTONS, 0b1, c)))

        press(0)
        driver.cycle()  # takes it
        for _ in range(limit):
            driver.cycle()
        assert driver.buttons.tolist() == [1, 0, 0]  # 0.3 s old: still held
        driver.cycle()
        assert driver.buttons.tolist() == [0, 0, 0] and driver.counters.input_timeouts == 1
        for _ in range(3 * limit):
            driver.cycle()
        assert driver.counters.input_timeouts == 1  # once per silence
        press(1)
        driver.cycle()
        assert driver.buttons.tolist() == [1, 0, 0]
        driver.reset_state()  # a new trial: no input held, nothing to time out
        assert not driver.buttons.any()
    finally:
        dbus.shutdown()
        bus.shutdown()


@pytest.mark.slow  # ~5 s: three real-time processes, one stopped
@pytest.mark.serial  # real-time processes
def test_a_stopped_operator_process_leaves_the_arm_at_rest_within_the_bound(tmp_path):
    """Three processes on the machine-local bus; mid-reach the operator's process is stopped
    (SIGSTOP); a fourth party on the bus reads the JointState and Buttons frames."""
    from hil.run.config import RunConfig
    from rtctl.config import PAPER_CUBES
    from rtctl.kinematics import PandaKinematics

    channel = f"deadman-{os.getpid()}"
    cfg = RunConfig(
        mode="teleop", model=None, interface="local", channel=channel,
        cubes=tuple(PAPER_CUBES[:1]), max_trial_s=4.0, max_wall_s=30.0,
    )  # fmt: skip
    kin = PandaKinematics()
    seen = {"x": [], "speed": [], "t": [], "last_input_t": None, "stopped": None}

    def watch(spy, stop) -> None:
        t_start = None
        while not stop.is_set():
            m = spy.recv(0.05)
            if m is None:
                continue
            now = time.monotonic()
            if m.arbitration_id == P.BUTTONS and seen["stopped"] is None:
                seen["last_input_t"] = now
            if m.arbitration_id != P.STATE:
                continue
            st = P.decode_state(bytes(m.data))
            if st.mode != P.ENABLED and t_start is None:
                continue
            t_start = t_start or now
            seen["t"].append(now)
            seen["x"].append(kin.ee_pose(st.q).position)
            seen["speed"].append(float(np.abs(st.dq).max()))
            if seen["stopped"] is None and now - t_start > 1.0:
                seen["stopped"] = now
                _signal_operator(signal.SIGSTOP)
            if seen["stopped"] is not None and now - seen["stopped"] > 1.5:
                _signal_operator(signal.SIGCONT)  # the run may end: what came after is cut
                return

    try:
        res = run_beside(cfg, watch)
    finally:
        _signal_operator(signal.SIGCONT)
    assert seen["stopped"] is not None and seen["last_input_t"] is not None
    assert res["driver"]["input_timeouts"] >= 1
    t_arr = np.array(seen["t"])
    k_last = int(np.searchsorted(t_arr, seen["last_input_t"]))
    bound_s = INPUT_TIMEOUT_TICKS * TICK_S + BRAKE_S
    k_rest = int(np.searchsorted(t_arr, seen["last_input_t"] + bound_s))
    assert k_rest < len(t_arr) - 50
    assert max(seen["speed"][k_rest:]) < REST
    moved = sum(np.linalg.norm(np.diff(np.array(seen["x"][k_last:]), axis=0), axis=1))
    assert moved <= 0.1 * bound_s  # v_max, the default 0.1 m/s


def _signal_operator(sig) -> None:
    """Send ``sig`` to this test's ``python -m hil.operator`` child processes (``/proc``)."""
    for proc in FsPath("/proc").glob("[0-9]*"):
        try:
            ppid = int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ")
        except (OSError, ValueError, IndexError):
            continue
        if ppid == os.getpid() and b"hil.operator" in cmd:
            os.kill(int(proc.name), sig)
