"""The live view in a real browser: headless Chromium (Debian's, driven by selenium) opens the
page of ``python -m hil.run --operator human --input browser --view`` (the shipped RT model,
the virtual bus, the PyBullet Panda, in real time), holds the paper's keys, and sees the arm
move and the belief bars change; the screenshot goes to ``results/hil/view_screenshot.png`` (the
README shows it).

The page's key-down/up events go to the run's :class:`hil.view.LiveView`, whose ``on_key`` is
the person's :class:`hil.human.keys.KeyState`, read once per 0.1 s operator tick into a
``Buttons`` frame on the bus: the whole path a person's keys take.
"""

from __future__ import annotations

import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("pybullet")
pytest.importorskip("can")
webdriver = pytest.importorskip("selenium.webdriver", reason="selenium (the 'view' extra)")

from hil.view.chromium import CHROME_FLAGS, CHROMEDRIVER, CHROMIUM  # noqa: E402
from rtctl.models import shipped_path  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SCREENSHOT = ROOT / "results" / "hil" / "view_screenshot.png"
MODEL = shipped_path("rt-operators")

pytestmark = [
    pytest.mark.slow,  # 15-25 s: the run's start, Chromium's, a reach in real time
    pytest.mark.serial,  # Chromium and a real-time run
    pytest.mark.skipif(
        not (CHROMIUM.exists() and CHROMEDRIVER.exists()),
        reason="no /usr/bin/chromium and /usr/bin/chromedriver (Debian: apt-get install "
        "chromium chromium-driver; make setup does it as root)",
    ),
    pytest.mark.skipif(not MODEL.exists(), reason=f"no shipped model {MODEL}"),
]


class Run:
    """``python -m hil.run --operator human --input browser --view --view-port 0`` as a child
    process: the URL it prints, its stderr kept (drained on a thread); :meth:`stop` ends it
    with Ctrl-C if it still runs."""

    CMD = ("-m", "hil.run", "--operator", "human", "--input", "browser", "--view")

    def __init__(self) -> None:
        args = [*self.CMD, "--view-port", "0", "--model", str(MODEL), "--max-trial-s", "120"]
        self.proc = subprocess.Popen(
            [sys.executable, *args],
            cwd=ROOT,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines: list[str] = []
        self.url: str | None = None
        self._seen = threading.Event()
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line.rstrip())
            if self.url is None and (m := re.search(r"live view at (http://\S+)", line)):
                self.url = m.group(1)
                self._seen.set()
        self._seen.set()

    def wait_url(self, timeout: float) -> str:
        self._seen.wait(timeout)
        if self.url is None:
            self.stop()
            pytest.fail("hil.run printed no live view URL:\n" + "\n".join(self.lines[-20:]))
        return self.url

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)  # Ctrl-C: the run closes its view and rig
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


@pytest.fixture
def run():
    """The run, started before Chromium (the test asks for it before ``browser``): the two
    start side by side instead of one after the other."""
    r = Run()
    yield r
    r.stop()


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


def test_the_page_drives_the_arm_and_shows_the_belief(run, browser):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    try:
        browser.get(run.wait_url(60))

        def page():
            """the page's state (frames received, grasp point, belief bars, the goal told)"""
            return browser.execute_script(
                "const v = window.rtView; if (!v || !v.last) return null;"
                "const bars = [...document.querySelectorAll('#bars .bar')]"
                "  .map((b) => parseFloat(b.dataset.p));"
                "const ee = document.getElementById('ee').dataset;"
                "return {frames: v.frames, x: [+ee.x, +ee.y, +ee.z], bars: bars,"
                "        goal: v.last.goal, cubes: v.last.cubes, robot: v.last.robot_mode,"
                "        posted: v.posted, errors: v.postErrors, draw: v.drawError || null};"
            )

        first = _wait(
            lambda: (p := page()) and p["frames"] >= 3 and p["robot"] == "ENABLED" and p, 30
        )
        assert len(first["bars"]) == 4 and first["draw"] is None
        browser.find_element(By.TAG_NAME, "body").click()  # the page has the keyboard
        # reach for the cube the run told us to grasp: forward and down to its row, then
        # sideways to it (as a person would, one axis at a time)
        goal = first["cubes"][first["goal"]] if first["goal"] is not None else [0.6, 0.04]
        side = Keys.ARROW_LEFT if goal[1] > first["x"][1] else Keys.ARROW_RIGHT
        ActionChains(browser).key_down(Keys.ARROW_UP).key_down("z").perform()
        moved = _wait(
            lambda: (p := page())["x"][0] > max(goal[0] - 0.03, first["x"][0] + 0.05) and p, 20
        )
        assert moved["x"][2] < first["x"][2] - 0.02  # and down
        ActionChains(browser).key_up(Keys.ARROW_UP).key_up("z").key_down(side).perform()
        _wait(lambda: abs(page()["x"][1] - goal[1]) < 0.02, 20, step=0.05)
        ActionChains(browser).key_up(side).perform()
        # then down onto it, with the screenshot taken on the way (the key held)
        above = page()
        ActionChains(browser).key_down("z").perform()
        _wait(lambda: page()["x"][2] < above["x"][2] - 0.08, 20, step=0.05)
        changed = _wait(
            lambda: (
                (p := page())
                and max(abs(a - b) for a, b in zip(p["bars"], first["bars"], strict=True)) > 0.1
                and p
            ),
            20,
        )
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        browser.save_screenshot(str(SCREENSHOT))
        ActionChains(browser).key_up("z").perform()

        def still():
            """the arm at rest: two frames 0.4 s apart at the same grasp point"""
            a = page()
            time.sleep(0.4)
            b = page()
            rest = max(abs(u - v) for u, v in zip(a["x"], b["x"], strict=True)) < 1e-3
            return b["frames"] > a["frames"] and rest and b

        end = _wait(still, 15)
        ActionChains(browser).key_down("q").key_up("q").perform()  # the session ends
        rc = run.proc.wait(timeout=30)
    finally:
        run.stop()
    assert end["errors"] == 0 and end["posted"] == 8, end  # 4 key-downs, 4 key-ups, all taken
    assert end["draw"] is None and changed["frames"] > first["frames"]
    assert SCREENSHOT.stat().st_size > 20_000
    assert rc == 0, "\n".join(run.lines[-20:])  # q on the page ended the run
