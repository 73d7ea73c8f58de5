"""The analogue devices through the code path a real device takes, with injected events: a
gamepad's events posted to pygame's own queue (SDL's dummy video driver, no display), a
SpaceMouse's HID reports parsed by pyspacemouse's own device class over a stand-in HID
device; the dead band and the base-frame mapping; garbage and unplugged devices."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from hil.human.axes import AxisMap, dead_band, parse_sources
from hil.human.devices import DeviceLost, InputDeviceError
from rtctl.errors import ConfigError

pygame = pytest.importorskip("pygame", reason="the human extra (pygame) is not installed")


# -- the dead band and the mapping ----------------------------------------------------------------
def test_dead_band_is_zero_inside_continuous_at_its_edge_and_full_at_full_deflection():
    v = np.array([0.0, 0.1, -0.15, 0.15 + 1e-9, 0.575, 1.0, -1.0, 3.0, np.nan, np.inf])
    out = dead_band(v, 0.15)
    assert out[:3].tolist() == [0.0, 0.0, 0.0]
    assert 0 <= out[3] < 1e-8 and out[4] == pytest.approx(0.5)
    assert out[5:8].tolist() == [1.0, -1.0, 1.0] and out[8:].tolist() == [0.0, 0.0]


def test_axis_map_twist_and_buttons():
    m = AxisMap(((1, -1), (0, -1), (4, -1)), deadband=0.2, speed=0.1)
    # left stick pushed forward (axis 1 = -1) and a little right (axis 0 = +0.6): +x, -y
    tw = m.command({1: -1.0, 0: 0.6, 4: 0.1})
    assert tw == pytest.approx([0.1, -0.05, 0.0])
    b = AxisMap(m.sources, 0.2, 0.1, "buttons").command({1: -1.0, 0: 0.6, 4: 0.1})
    assert b.tolist() == [1, -1, 0] and b.dtype == np.int64
    assert m.command({1: "junk", 0: None}).tolist() == [0.0, 0.0, 0.0]  # type: ignore[dict-item]


@pytest.mark.parametrize(
    "text, names", [("1-,0-", None), ("a-,0-,4-", None), ("1,0-,4-", None), ("w+,x-,z+", ("x",))]
)
def test_bad_axis_maps_are_config_errors(text, names):
    with pytest.raises(ConfigError):
        parse_sources(text, names)


def test_axis_map_parses_both_kinds():
    assert parse_sources("1-,0-,4+") == ((1, -1), (0, -1), (4, 1))
    assert parse_sources("y+,x-,z+", ("x", "y", "z")) == (("y", 1), ("x", -1), ("z", 1))
    with pytest.raises(ConfigError):
        AxisMap(((0, 1), (1, 1), (2, 1)), deadband=1.0)
    with pytest.raises(ConfigError):
        AxisMap(((0, 1), (1, 1), (2, 1)), speed=0.5)  # beyond what a Twist frame carries


# -- the gamepad, through pygame's event queue --------------------------------------------------
class Pad:
    """Stands in for ``pygame.joystick.Joystick`` (no pad here); its events go through SDL's
    queue, as a real pad's."""

    def __init__(self, instance_id: int = 7, axes: int = 6) -> None:
        self.iid, self.axes = instance_id, axes

    def get_instance_id(self) -> int:
        return self.iid

    def get_name(self) -> str:
        return "Test Pad"

    def get_numaxes(self) -> int:
        return self.axes


def post(kind: int, **kw) -> None:
    pygame.event.post(pygame.event.Event(kind, **kw))


@pytest.fixture
def pad(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from hil.human.gamepad import Gamepad, GamepadConfig

    g = Gamepad(GamepadConfig(), joystick=Pad())
    pygame.event.clear()
    yield g
    g.close()


def test_gamepad_sticks_map_to_the_base_frame(pad):
    assert pad.kind == "twist" and pad.read().tolist() == [0.0, 0.0, 0.0]
    post(pygame.JOYAXISMOTION, instance_id=7, axis=1, value=-1.0)  # left stick forward
    post(pygame.JOYAXISMOTION, instance_id=7, axis=0, value=-1.0)  # left stick left
    post(pygame.JOYAXISMOTION, instance_id=7, axis=4, value=1.0)  # right stick back
    assert pad.read() == pytest.approx([0.1, 0.1, -0.1])
    post(pygame.JOYAXISMOTION, instance_id=7, axis=1, value=-0.1)  # within the dead band
    post(pygame.JOYAXISMOTION, instance_id=7, axis=0, value=0.0)
    post(pygame.JOYAXISMOTION, instance_id=7, axis=4, value=0.0)
    assert pad.read().tolist() == [0.0, 0.0, 0.0]


def test_gamepad_ignores_garbage_and_other_pads(pad):
    post(pygame.JOYAXISMOTION, instance_id=7, axis=1, value=-1.0)
    post(pygame.JOYAXISMOTION, instance_id=8, axis=1, value=1.0)  # another pad
    post(pygame.JOYAXISMOTION, instance_id=7, axis=1, value=float("nan"))
    post(pygame.JOYAXISMOTION, instance_id=7, axis=99, value=1.0)  # beyond the pad's axes
    post(pygame.JOYAXISMOTION, instance_id=7, axis=True, value=1.0)
    post(pygame.JOYAXISMOTION, instance_id=7, value=1.0)  # no axis
    post(pygame.JOYAXISMOTION, instance_id=7, axis=0, value="left")
    post(pygame.KEYDOWN, key=pygame.K_a)  # not the pad's
    assert pad.read() == pytest.approx([0.1, 0.0, 0.0]) and pad.ignored == 5
    post(pygame.JOYAXISMOTION, instance_id=7, axis=1, value=-7.0)  # beyond full deflection
    assert pad.read() == pytest.approx([0.1, 0.0, 0.0])


def test_gamepad_unplugged_mid_push_is_lost_and_stays_centred(pad):
    post(pygame.JOYAXISMOTION, instance_id=7, axis=1, value=-1.0)
    assert pad.read()[0] == pytest.approx(0.1)
    post(pygame.JOYDEVICEREMOVED, instance_id=7)
    with pytest.raises(DeviceLost, match="unplugged"):
        pad.read()
    post(pygame.JOYAXISMOTION, instance_id=7, axis=1, value=-1.0)  # a late event changes nothing
    with pytest.raises(DeviceLost):
        pad.read()
    assert pad.axes == {}


def test_gamepad_start_button_asks_to_quit(pad):
    post(pygame.JOYBUTTONDOWN, instance_id=7, button=0)
    pad.read()
    assert not pad.quit_requested
    post(pygame.JOYBUTTONDOWN, instance_id=7, button=7)
    pad.read()
    assert pad.quit_requested


def test_no_gamepad_is_one_line(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from hil.human.gamepad import Gamepad, GamepadConfig

    with pytest.raises(InputDeviceError, match=r"no gamepad 3 \(pygame sees 0\)"):
        Gamepad(GamepadConfig(index=3))


# -- the SpaceMouse, through pyspacemouse's own parser ------------------------------------------
class Hid:
    """Stands in for easyhid's ``HIDDevice`` of a SpaceNavigator (USB 046d:c626): ``read``
    returns the queued HID reports one at a time, then empty (non-blocking), or fails as hidapi
    does when the device is unplugged."""

    vendor_id, product_id = 0x046D, 0xC626
    product_string, manufacturer_string, release_number, serial_number = "SN", "3Dx", 1, "x"

    def __init__(self) -> None:
        self.reports: list[bytes] = []
        self.unplugged = False
        self.opened = self.closed = False

    def open(self) -> None:
        self.opened = True

    def close(self) -> None:
        self.closed = True

    def set_nonblocking(self, on: bool) -> None:
        assert on

    def read(self, size: int = 64, timeout=None) -> bytearray:
        from easyhid import HIDException

        if self.unplugged:
            raise HIDException("Failed to read from HID device: -1")
        return bytearray(self.reports.pop(0)[:size]) if self.reports else bytearray()

    def translation(self, x: int, y: int, z: int) -> None:
        """Report 1 in the HID convention (+x right, +y toward the user, +z down), raw counts
        (~350 at full deflection)."""
        self.reports.append(struct.pack("<Bhhh", 1, x, y, z))


@pytest.fixture
def mouse():
    pytest.importorskip("pyspacemouse", reason="the human extra (pyspacemouse) is not installed")
    from hil.human.spacemouse import SpaceMouse

    hid = Hid()
    m = SpaceMouse(hid=hid)
    yield m, hid
    m.close()


def test_spacemouse_reports_map_to_the_base_frame(mouse):
    m, hid = mouse
    assert hid.opened and m.kind == "twist" and "SpaceNavigator" in m.name
    hid.translation(0, -350, 0)  # pushed away from the user: +x
    assert m.read() == pytest.approx([0.1, 0.0, 0.0])
    hid.translation(-350, 0, 0)  # pushed left: +y
    assert m.read() == pytest.approx([0.0, 0.1, 0.0])
    hid.translation(0, 0, -350)  # lifted (HID z is down): +z
    assert m.read() == pytest.approx([0.0, 0.0, 0.1])
    hid.translation(0, 0, 20)  # a light touch: within the dead band
    assert m.read().tolist() == [0.0, 0.0, 0.0]


def test_spacemouse_takes_every_queued_report_and_keeps_the_last(mouse):
    m, hid = mouse
    for v in range(0, 351, 10):
        hid.translation(0, -v, 0)
    hid.reports.append(bytes([9, 1, 2, 3, 4, 5, 6]))  # a report id it has no use for
    hid.reports.append(bytes([1]))  # a truncated report: pyspacemouse skips its values
    assert m.read() == pytest.approx([0.1, 0.0, 0.0])
    assert m.reports == 38 and hid.reports == []
    hid.translation(0, 32767, 0)  # far beyond full deflection: clipped
    assert m.read() == pytest.approx([-0.1, 0.0, 0.0])


def test_spacemouse_unplugged_is_lost(mouse):
    m, hid = mouse
    hid.translation(0, -350, 0)
    assert m.read()[0] == pytest.approx(0.1)
    hid.unplugged = True
    with pytest.raises(DeviceLost, match="unplugged"):
        m.read()
    hid.unplugged = False
    with pytest.raises(DeviceLost):  # lost stays lost: no stale deflection comes back
        m.read()


def test_spacemouse_of_unknown_ids_is_refused():
    pytest.importorskip("pyspacemouse", reason="the human extra (pyspacemouse) is not installed")
    from hil.human.spacemouse import SpaceMouse

    hid = Hid()
    hid.product_id = 0x0001
    with pytest.raises(InputDeviceError, match="no SpaceMouse pyspacemouse knows"):
        SpaceMouse(hid=hid)


def test_no_spacemouse_is_one_line():
    pytest.importorskip("pyspacemouse", reason="the human extra (pyspacemouse) is not installed")
    from hil.human.spacemouse import SpaceMouse

    with pytest.raises(InputDeviceError, match="--input spacemouse"):
        SpaceMouse()


def test_open_device_maps_the_options_onto_the_pad(monkeypatch):
    """``--send buttons --deadband 0.3 --axes 0+,1+,2- --device-index 1`` reach the pad that
    pygame opens (pygame's joystick module stands in for a machine with two pads)."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from hil.human.config import HumanConfig
    from hil.human.gamepad import load_pygame
    from hil.human.runner import open_device

    pg = load_pygame()
    opened = []
    monkeypatch.setattr(pg.joystick, "get_count", lambda: 2)
    monkeypatch.setattr(pg.joystick, "Joystick", lambda i: opened.append(i) or Pad(instance_id=3))
    cfg = HumanConfig(input="gamepad", output="buttons", deadband=0.3, axes="0+,1+,2-")
    dev = open_device(HumanConfig(**{**cfg.__dict__, "device_index": 1}))
    try:
        assert opened == [1] and dev.kind == "buttons"
        pygame.event.clear()
        post(pygame.JOYAXISMOTION, instance_id=3, axis=0, value=0.5)  # beyond the 0.3 band
        post(pygame.JOYAXISMOTION, instance_id=3, axis=1, value=-0.25)  # within it
        post(pygame.JOYAXISMOTION, instance_id=3, axis=2, value=0.9)  # sign -: -z
        out = dev.read()
        assert out.tolist() == [1, 0, -1] and out.dtype == np.int64
    finally:
        dev.close()
