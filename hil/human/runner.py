"""A person in the lockstep HIL run: what :mod:`hil.run` does differently when
``RunConfig.human`` is set, and the set-up ``python -m hil.run`` puts around the run.

In the rig (:func:`person`): the person's :class:`~hil.human.node.HumanOperatorNode` in the
simulated operator's place and the :class:`~hil.human.recorder.Recorder` of ``--record``. In the
loop: the recorder's :func:`sample` every control cycle (the state before the cycle's step, the
input held), and once the node halts (``q``, a lost device) the zero input held until
:func:`at_rest` or 1 s, then the session ends; :func:`outcome` tells the person each trial's
result. In the report: :func:`person_report`, ``RunReport.human``.

Around the run (:func:`run_command`): the live view (``--view``, :mod:`hil.view`, imported only
then; its page's keys into :func:`~hil.human.keys.page_keys`, let go when the page stops renewing
them), the device
(:func:`open_device`, one line when it is absent) and Ctrl-C as the person's quit.
"""

from __future__ import annotations

import json
import signal
import sys
from dataclasses import asdict

import numpy as np

from hil.human.axes import AxisMap, parse_sources
from hil.human.devices import InputDevice, InputDeviceError, KeyboardInput
from hil.human.gamepad import Gamepad, GamepadConfig
from hil.human.keys import KeyState
from hil.human.keys import page_keys as keys_of_page
from hil.human.node import HumanOperatorNode
from hil.human.recorder import Recorder, check_record_dir
from hil.human.spacemouse import AXES, SpaceMouse, SpaceMouseConfig
from hil.human.terminal import terminal_keyboard
from rtctl.errors import ConfigError

#: A person's halted session ends once every joint is slower than this [rad/s] (or after 1 s).
REST_RAD_S = 0.01


def person(cfg, obus, device, cubes: np.ndarray, rng: np.random.Generator):
    """A person's operator node on ``obus`` reading ``device``, and the recorder of
    ``cfg.human.record`` (``None``: none)."""
    h = cfg.human
    assert h is not None and device is not None, "a person's run needs its input device"
    node = HumanOperatorNode(  # the person reads stderr: stdout keeps the report (--json)
        obus, device, cubes, rng, cfg.rate_hz, cfg.record_paths, sys.stderr, h.status_s
    )
    rec = None
    if h.record is not None:
        session = json.loads(json.dumps(asdict(cfg), default=str))
        rec = Recorder(h.record, session, cfg.rate_hz, node.twist, cubes, cfg.mode)
    return node, rec


def sample(rig) -> None:
    """The recorder's sample of this cycle: the state before its step, the input held."""
    pos, quat = rig.world.grasp_pose()
    rig.recorder.sample(pos, quat, *rig.world.joint_state(), rig.operator.held)


def person_report(rig) -> dict:
    """The report's ``human`` part (hil.run.report.RunReport.human)."""
    h = rig.cfg.human
    o, rec = rig.operator, rig.recorder
    return {
        "input": h.input,
        "device": o.device.name,
        "sends": "twist" if o.twist else "buttons",
        "halt": o.halt,
        "failed": o.failed,
        "record": h.record,
        "recorded": 0 if rec is None else len(rec.trajectories),
        "arm_speed_end_rad_s": rig.arm_speed_end,
        "dropped": 0 if rec is None else rec.dropped,
    }


def at_rest(rig) -> bool:
    """Every joint of the arm slower than :data:`REST_RAD_S`."""
    return float(np.abs(rig.world.joint_state()[1]).max()) < REST_RAD_S


def outcome(t) -> str:
    """A finished trial in a line, for the person."""
    if t.grasped is None:
        return f"  time is up ({t.steps} cycles): no cube grasped"
    ok = "success" if t.success else f"the wrong cube (asked for cube {t.goal})"
    return (
        f"  grasped cube {t.grasped}: {ok}, {t.time_s:.1f} s, {t.inputs} inputs, {t.path_m:.2f} m"
    )


def open_device(cfg, page_keys: KeyState | None = None) -> InputDevice:
    """The input device a :class:`hil.human.config.HumanConfig` asks for, opened (a terminal's
    reader started); ``page_keys``: the live view page's key state (``--input browser``, and
    added to the terminal's keys with ``--input keyboard``).

    Raises:
        InputDeviceError: the device is absent or cannot be opened (one line, naming it).
    """
    if cfg.input == "browser":
        if page_keys is None:
            raise InputDeviceError("--input browser takes its keys from the live view: add --view")
        return KeyboardInput([page_keys], "keyboard (browser page)")
    if cfg.input == "keyboard":
        extra = () if page_keys is None else (page_keys,)
        return terminal_keyboard(cfg.key_hold_s, cfg.key_repeat_hold_s, extra)

    def axis_map(default: AxisMap, names: tuple[str, ...] | None) -> AxisMap:
        sources = default.sources if cfg.axes is None else parse_sources(cfg.axes, names)
        band = default.deadband if cfg.deadband is None else cfg.deadband
        return AxisMap(sources, band, cfg.speed, cfg.sends)

    if cfg.input == "gamepad":
        g = GamepadConfig()
        return Gamepad(GamepadConfig(cfg.device_index, axis_map(g.axes, None), g.quit_button))

    m = SpaceMouseConfig()
    return SpaceMouse(SpaceMouseConfig(cfg.device_index, axis_map(m.axes, AXES), m.quit_button))


def run_command(run, cfg, args, progress: bool):
    """``run(cfg, ...)`` (:func:`hil.run.run`) as ``python -m hil.run`` asks: with the live
    view (``--view``) and a person's device (``--operator human``) around it, Ctrl-C a
    person's quit while it runs."""
    page_keys = None
    view = None
    if args.view:
        try:  # the live view is optional: a checkout without hil/view/ gets one line
            from hil.view import LiveView
        except ImportError as e:
            raise ConfigError(
                f"--view needs the live view (hil.view), which is missing: {e}"
            ) from None
        keyed = cfg.human is not None and cfg.human.input in ("keyboard", "browser")
        page_keys = keys_of_page() if keyed else None
        view = LiveView(port=args.view_port, on_key=None if page_keys is None else page_keys.set)
        view.start()
        sys.stderr.write(f"hil.run: live view at {view.url}\n")
    try:
        device = None
        if cfg.human is not None:
            if cfg.human.record is not None:
                check_record_dir(cfg.human.record)  # one line before anything is built
            device = open_device(cfg.human, page_keys)
            keys = "; keys: arrows +-x/+-y, a/z up/down, Space stop, q quit"
            keyboard = cfg.human.input in ("keyboard", "browser")
            sys.stderr.write(f"hil.run: you drive with {device.name}{keys if keyboard else ''}\n")
        if device is not None:  # Ctrl-C is a person's quit: the arm comes to rest first

            def quit_(signum, frame) -> None:
                device.quit_requested = True

            previous = signal.signal(signal.SIGINT, quit_)
        try:
            return run(
                cfg, progress=progress, figure=args.figure, gui=args.gui, device=device, view=view
            )
        finally:
            if device is not None:
                signal.signal(signal.SIGINT, previous)
    finally:
        if view is not None:
            view.close()
