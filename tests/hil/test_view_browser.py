"""The live view in a real browser: headless Chromium (Debian's, driven by selenium) opens the
page of a running lockstep rig, holds keys, and sees the arm move and the belief bars change;
the screenshot goes to ``results/view_screenshot.png`` (the README shows it).

The rig is ``hil.run``'s own (the shipped RT model, the virtual bus, the PyBullet Panda,
paced in real time at 100 Hz) with the simulated operator's node sending what the page's keys
say instead of what the simulated person would press: key-down/up events from the page go
through :class:`hil.view.LiveView`'s ``on_key`` into a key state (``hil.human.keys.KeyState``
where it exists), read once per 0.1 s operator tick into a ``Buttons`` frame on the bus.
"""

from __future__ import annotations

import shutil
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("can")
webdriver = pytest.importorskip("selenium.webdriver", reason="selenium (the 'view' extra)")

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM, CHROMEDRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")
SCREENSHOT = ROOT / "results" / "view_screenshot.png"
MODEL = ROOT / "models" / "rt-operators.onnx"
CHROME_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1320,1100",
)

pytestmark = [
    pytest.mark.skipif(
        not (CHROMIUM.exists() and CHROMEDRIVER.exists()),
        reason="no /usr/bin/chromium and /usr/bin/chromedriver (Debian: apt-get install "
        "chromium chromium-driver; make setup does it as root)",
    ),
    pytest.mark.skipif(not MODEL.exists(), reason=f"no shipped model {MODEL}"),
]


def key_state():
    """HUMAN's key state where it exists, else a stand-in with its two methods."""
    try:
        from hil.human.keys import KeyState

        return KeyState()
    except ImportError:
        return _Keys()


class _Keys:
    """The paper's six keys (specs/shared-control.md §1.2) as a thread-safe key state."""

    LAYOUT = {
        "ArrowUp": (0, 1),
        "ArrowDown": (0, -1),
        "ArrowLeft": (1, 1),
        "ArrowRight": (1, -1),
        "a": (2, 1),
        "z": (2, -1),
    }

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._down: set[str] = set()

    def set(self, key: str, down: bool) -> None:
        key = key.lower() if len(key) == 1 else key
        with self._lock:
            if key == " ":
                self._down.clear()
            elif key in self.LAYOUT:
                (self._down.add if down else self._down.discard)(key)

    def direction(self) -> np.ndarray:
        out = np.zeros(3, dtype=np.int64)
        with self._lock:
            for k in self._down:
                axis, sign = self.LAYOUT[k]
                out[axis] += sign
        return np.clip(out, -1, 1)


class KeyRig:
    """A lockstep rig whose operator node sends the key state's buttons, run on its own thread
    in real time, offering every cycle to ``view``."""

    def __init__(self, view, keys) -> None:
        from hil.config import RunConfig
        from hil.run import _build

        self.cfg = RunConfig(
            mode="rt", model=str(MODEL), rate_hz=100.0, realtime=True, max_trial_s=300.0
        )
        self.rig = _build(self.cfg, gui=False)
        self.view, self.keys = view, keys
        self.stop = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _send(self, b: np.ndarray) -> None:
        from hil import protocol as P

        self.rig.operator.send(P.BUTTONS, lambda c: P.encode_input(P.BUTTONS, b, c))

    def _run(self) -> None:
        rig, cfg = self.rig, self.cfg
        s, d, o = rig.session, rig.driver, rig.operator
        try:
            s.begin()
            present = list(s.present)
            d.begin_trial(s.home, [cfg.cubes[i] for i in present])
            rig.robot.cycle()
            s.start()
            going = True
            while going and not self.stop.is_set():
                if s.k % o.every == 0:
                    self._send(self.keys.direction())
                d.cycle()
                going = s.cycle()
                rig.cycles += 1
                self.view.offer(rig)
                rig.pacer.wait()
        except BaseException as e:  # reported by the test
            self.error = e

    def __enter__(self) -> KeyRig:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(timeout=10)
        self.rig.close()


@pytest.fixture
def browser():
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = str(CHROMIUM)
    profile = tempfile.mkdtemp(prefix="rtctl-view-chromium-")
    for flag in (*CHROME_FLAGS, f"--user-data-dir={profile}"):
        opts.add_argument(flag)
    drv = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)
    drv.set_page_load_timeout(20)
    try:
        yield drv
    finally:
        drv.quit()
        shutil.rmtree(profile, ignore_errors=True)


def _wait(what, timeout: float, step: float = 0.1):
    """``what()`` once it is truthy (polled), else a failure after ``timeout`` [s]."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        got = what()
        if got:
            return got
        time.sleep(step)
    pytest.fail(f"timed out after {timeout} s waiting for {what.__doc__ or what}")


def test_the_page_drives_the_arm_and_shows_the_belief(browser):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    from hil.view import LiveView

    keys = key_state()
    with LiveView(port=0, on_key=keys.set) as view, KeyRig(view, keys) as kr:
        browser.get(view.url)

        def page():
            """the page's state (frames received, grasp point, belief bars)"""
            return browser.execute_script(
                "const v = window.rtView; if (!v || !v.last) return null;"
                "const bars = [...document.querySelectorAll('#bars .bar')]"
                "  .map((b) => parseFloat(b.dataset.p));"
                "const ee = document.getElementById('ee').dataset;"
                "return {frames: v.frames, x: [+ee.x, +ee.y, +ee.z], bars: bars,"
                "        posted: v.posted, errors: v.postErrors, draw: v.drawError || null};"
            )

        first = _wait(lambda: (p := page()) and p["frames"] >= 3 and len(p["bars"]) == 4 and p, 20)
        assert first["draw"] is None
        browser.find_element(By.TAG_NAME, "body").click()  # the page has the keyboard

        # forward (+x) and down (-z), then to the left (+y), as someone reaching for cube 0
        chain = ActionChains(browser)
        chain.key_down(Keys.ARROW_UP).key_down("z").perform()
        moved = _wait(lambda: (p := page())["x"][0] > first["x"][0] + 0.05 and p, 15)
        ActionChains(browser).key_up("z").key_down(Keys.ARROW_LEFT).perform()
        _wait(lambda: (p := page())["x"][1] > moved["x"][1] + 0.02 and p, 15)
        changed = _wait(
            lambda: (
                (p := page())
                and max(abs(a - b) for a, b in zip(p["bars"], first["bars"], strict=True)) > 0.1
                and p
            ),
            15,
        )
        time.sleep(0.6)  # a few more frames: the held keys, the latest prediction
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        browser.save_screenshot(str(SCREENSHOT))
        ActionChains(browser).key_up(Keys.ARROW_UP).key_up(Keys.ARROW_LEFT).perform()
        _wait(lambda: not view.held(), 5)
        assert kr.error is None, kr.error
        end = page()
    assert end["errors"] == 0 and end["posted"] >= 6  # 3 downs, 3 ups, all taken
    assert end["draw"] is None
    assert changed["frames"] > first["frames"]
    # the page's keys reached the bus: the driver stepped on them
    assert view.key_events >= 6
    assert SCREENSHOT.stat().st_size > 20_000
