"""A 3Dconnexion SpaceMouse as the operator's input, through pyspacemouse (the ``human`` extra).

Pushing the cap moves the grasp point, base frame (the operator behind the robot, looking along
+x; :mod:`hil.human.axes`): pyspacemouse's ``HID_Z_UP`` convention gives x to the right, y away
from the user, z up, so by default (:data:`SOURCES`)

=========================  ===============
cap                        base frame
=========================  ===============
push forward / pull back   +x / -x
push left / right          +y / -y
lift / press down          +z / -z
=========================  ===============

The cap's rotations are not used (the controller holds the orientation). Dead band 0.1 of full
deflection by default; ``output="buttons"`` turns it into the six buttons. The device's
button 0 (the left one) asks to end the session.

The device is found by its USB ids among pyspacemouse's device specs, opened through the HID
library easyhid (it needs the system's ``libhidapi-hidraw0`` and read access to
``/dev/hidraw*``) and read through pyspacemouse's own :class:`pyspacemouse.SpaceMouseDevice`,
which parses the HID reports (per report: the report id, then int16 little-endian values;
translation in report 1, rotation in 2, buttons in 3 on a SpaceNavigator). Each
:meth:`SpaceMouse.read` takes every report queued since the last one (non-blocking), up to
:data:`MAX_REPORTS`. A read that fails (the device unplugged: hidapi's read returns -1) centres
the cap and raises :class:`~hil.human.devices.DeviceLost`: the node's safe stop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.human.axes import AxisMap
from hil.human.devices import DeviceLost, InputDeviceError

#: Base x, y, z from the cap's HID_Z_UP axes (module docstring).
SOURCES: tuple[tuple[int | str, int], ...] = (("y", 1), ("x", -1), ("z", 1))
#: Translation axis names a map may use.
AXES = ("x", "y", "z")
#: Reports taken per read at most (a SpaceMouse sends ~60-125 a second; reads come at 10 Hz).
MAX_REPORTS = 256


@dataclass(frozen=True)
class SpaceMouseConfig:
    """Which device and how its cap maps (module docstring).

    Attributes:
        index: which of the connected SpaceMice (0: the first found).
        axes: :class:`~hil.human.axes.AxisMap` (its ``sources`` name ``"x"``, ``"y"``, ``"z"``).
        quit_button: the device button that asks to end the session, or ``None``.
    """

    index: int = 0
    axes: AxisMap = AxisMap(SOURCES, deadband=0.1)  # type: ignore[arg-type]
    quit_button: int | None = 0


def load_pyspacemouse() -> Any:
    """pyspacemouse.

    Raises:
        InputDeviceError: it is not installed.
    """
    try:
        import pyspacemouse
    except ImportError:
        raise InputDeviceError(
            "--input spacemouse needs pyspacemouse: pip install 'rtctl[human]'"
        ) from None
    return pyspacemouse


def find_hid(psm: Any, index: int) -> Any:
    """The ``index``-th connected HID device that pyspacemouse knows (easyhid's device).

    Raises:
        InputDeviceError: no HID library, or no such SpaceMouse.
    """
    from easyhid import Enumeration

    try:
        found = Enumeration().find()
    except AttributeError:  # easyhid could not load libhidapi
        raise InputDeviceError(
            "--input spacemouse: the HID library is missing (install libhidapi-hidraw0, "
            "e.g. apt-get install libhidapi-hidraw0)"
        ) from None
    known = {(s.vendor_id, s.product_id) for s in psm.get_device_specs().values()}
    mice = [d for d in found if (d.vendor_id, d.product_id) in known]
    if not 0 <= index < len(mice):
        raise InputDeviceError(
            f"--input spacemouse: no SpaceMouse {index} ({len(mice)} connected of "
            f"{len(found)} HID devices; a present one needs read access to /dev/hidraw*)"
        )
    return mice[index]


class SpaceMouse:
    """A SpaceMouse's cap as the operator's command (module docstring).

    Args:
        cfg: which device and its mapping.
        hid: the HID device; ``None``: the ``cfg.index``-th connected SpaceMouse
            (:func:`find_hid`). Anything with easyhid's ``Device`` interface will do (``open``,
            ``read(size)``, ``set_nonblocking``, ``close``, ``vendor_id``, ``product_id``, the
            strings): tests stand in for a device with HID reports of their own.

    Raises:
        InputDeviceError: pyspacemouse is missing, there is no such device, it is not one
            pyspacemouse knows, or it cannot be opened.
    """

    def __init__(self, cfg: SpaceMouseConfig = SpaceMouseConfig(), hid: Any = None) -> None:
        psm = load_pyspacemouse()
        if hid is None:
            hid = find_hid(psm, cfg.index)
        spec = next(
            (
                s
                for s in psm.get_device_specs().values()
                if (s.vendor_id, s.product_id) == (hid.vendor_id, hid.product_id)
            ),
            None,
        )
        if spec is None:
            raise InputDeviceError(
                f"--input spacemouse: HID device {hid.vendor_id:#06x}:{hid.product_id:#06x} "
                "is no SpaceMouse pyspacemouse knows"
            )
        spec = psm.apply_axis_convention(spec, psm.AxisConvention.HID_Z_UP)
        self.dev = psm.SpaceMouseDevice(info=spec, device=hid)
        try:
            self.dev.open()
            hid.set_nonblocking(True)
        except Exception as e:  # noqa: BLE001 - easyhid raises its own and RuntimeError
            raise InputDeviceError(f"--input spacemouse: cannot open {spec.name} ({e})") from None
        self.cfg, self.hid = cfg, hid
        self.name = f"SpaceMouse {cfg.index} ({spec.name})"
        self.kind = cfg.axes.output
        self.lost: str | None = None
        self.quit_requested = False
        self.reports = 0  # HID reports taken
        self._t = -1.0  # the last report's stamp (pyspacemouse's start value: none yet)

    def read(self) -> np.ndarray:
        """Take the queued reports, then the command (:class:`~hil.human.axes.AxisMap`)."""
        state = None
        if self.lost is None:
            try:
                for _ in range(MAX_REPORTS):
                    state = self.dev.read()  # one report, parsed into the device's state...
                    if state.t == self._t:  # ...which pyspacemouse stamps at each report
                        break
                    self._t = state.t
                    self.reports += 1
            except Exception as e:  # noqa: BLE001 - easyhid's HIDException, OSError, ...
                self.lost = f"unplugged or failed ({e})"
        if self.lost is not None or state is None:
            self.lost = self.lost or "gone"
            raise DeviceLost(f"{self.name}: {self.lost}")
        b = self.cfg.quit_button
        if b is not None and b < len(state.buttons) and state.buttons[b]:
            self.quit_requested = True
        return self.cfg.axes.command({a: getattr(state, a) for a in AXES})

    def close(self) -> None:
        try:
            self.dev.close()
        except Exception:  # noqa: BLE001 - letting go of a device must not fail a run's end
            pass
