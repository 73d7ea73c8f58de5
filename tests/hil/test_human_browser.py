"""A person driving from the live view's page: ``python -m hil.run --operator human --input
browser --view``, keys posted to the page's ``/key`` endpoint as the page's script posts them
(key-down, key-up; several held at once: diagonals), the arm watched on ``/state.json``, as the
page draws it. One trial completed, ``q`` on the page ends the session; the recording is
operator data. (The page itself in a real browser: tests/hil/test_view_browser.py.)"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
pytest.importorskip("hil.view", reason="needs the live view (hil.view)")
TOL = 0.02


def _post(url: str, key: str, down: bool) -> None:
    body = json.dumps({"key": key, "down": down}).encode()
    req = urllib.request.Request(
        url + "key", data=body, headers={"Content-Type": "application/json"}, method="POST"
    )
    with urllib.request.urlopen(req, timeout=5) as r:
        assert r.status in (200, 204)


def _state(url: str) -> dict | None:
    with urllib.request.urlopen(url + "state.json", timeout=5) as r:
        return json.loads(r.read()) if r.status == 200 else None


@pytest.mark.slow  # a real-time HIL session (~12 s)
@pytest.mark.serial  # the session is paced in real time, the keys posted by the wall clock
def test_a_browser_session_with_diagonals_completes_a_trial(tmp_path):
    rec, out = tmp_path / "rec", tmp_path / "run.json"
    cmd = [sys.executable, "-m", "hil.run", "--operator", "human", "--input", "browser",
           "--view", "--view-port", "0", "--mode", "teleop", "--max-trial-s", "40",
           "--record", str(rec), "--out", str(out), "--quiet"]  # fmt: skip
    p = subprocess.Popen(
        cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    lines: list[str] = []
    drain = threading.Thread(target=lambda: lines.extend(iter(p.stderr.readline, b"")))
    drain.start()
    try:
        end = time.monotonic() + 60
        url = None
        while url is None and time.monotonic() < end:
            found = [re.search(rb"live view at (\S+)", ln) for ln in lines]
            url = next((m.group(1).decode() for m in found if m), None)
            time.sleep(0.1)
        assert url, b"".join(lines).decode()
        url = url if url.endswith("/") else url + "/"
        st = None
        while time.monotonic() < end and not (st and st.get("goal") is not None):
            st = _state(url)
            time.sleep(0.1)
        goal = st["goal"]
        cube = np.array(st["cubes"][goal])
        held: set[str] = set()
        diagonal = False
        t0 = time.monotonic()
        while time.monotonic() < t0 + 45:
            st = _state(url)
            if st["trial"] > 0 or st["goal"] != goal:  # the trigger took it: the next trial
                break
            d = cube - np.array(st["x"])
            want = set()
            if abs(d[0]) > TOL:
                want.add("ArrowUp" if d[0] > 0 else "ArrowDown")
            if abs(d[1]) > TOL:
                want.add("ArrowLeft" if d[1] > 0 else "ArrowRight")
            if not want:
                want.add("z")
            diagonal |= len(want) == 2
            for k in held - want:
                _post(url, k, False)
            for k in want:  # new ones, and the held ones renewed as the page renews them
                _post(url, k, True)  # (a key not renewed for 0.35 s is let go)
            held = want
            time.sleep(0.05)
        for k in held:
            _post(url, k, False)
        assert st["trial"] > 0, f"no grasp within 45 s: {st['x']} for cube {cube}"
        _post(url, "q", True)
        _post(url, "q", False)
        rc = p.wait(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        drain.join(timeout=5)
    assert rc == 0, b"".join(lines).decode()[-2000:]
    report = json.loads(out.read_text())
    assert diagonal  # two keys held at once on the page
    assert report["trials"][0]["success"] and report["trials"][0]["goal"] == goal
    h = report["human"]
    assert h["input"] == "browser" and h["halt"] == "quit" and h["recorded"] == 1
    from rtctl import data

    ts = data.load(rec)
    u = ts.extras["user"]
    assert len(ts) == 1 and (np.abs(u[:, :2]).sum(axis=1) == 2).any()  # diagonals recorded
