"""A person at a terminal, played through tmux: ``python -m hil.run --operator human --input
keyboard`` in a tmux pane, keys sent with ``tmux send-keys`` as a terminal sends them (one
press, then key repeats while held), the screen read back with ``capture-pane``. The player
closes the loop on what the pane shows (the instruction, the status line), as a person does,
completes a trial in the lockstep node arrangement paced in real time, and quits with ``q``;
the recording it leaves is read by ``rtctl data info`` and ``rtctl evaluate``.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rtctl.models import shipped_path

ROOT = Path(__file__).resolve().parents[2]
TMUX = shutil.which("tmux") or "/usr/bin/tmux"
pytestmark = [
    pytest.mark.skipif(not Path(TMUX).exists(), reason="needs tmux"),
    pytest.mark.slow,  # a real-time HIL session (~15 s) and rtctl evaluate
    pytest.mark.serial,  # the session is paced in real time, the keys typed by the wall clock
]
STATUS = re.compile(
    r"grasp point x ([-+]\d\.\d+) y ([-+]\d\.\d+) z ([-+]\d\.\d+) m \| cube (\d+): "
    r"dx ([-+]\d\.\d+) dy ([-+]\d\.\d+)"
)
#: Stop an axis within this of the cube [m] (the trigger takes 7 cm in x-y); go back to an
#: axis that is off by more than REOPEN [m].
TOL, REOPEN = 0.025, 0.045


def _tmux(*args: str) -> str:
    return subprocess.run([TMUX, *args], capture_output=True, text=True, timeout=10).stdout


def _screen(name: str) -> str:
    return _tmux("capture-pane", "-p", "-J", "-t", name, "-S", "-200")


def _wait_for(name: str, pattern: str, timeout: float) -> str:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        text = _screen(name)
        if re.search(pattern, text):
            return text
        time.sleep(0.2)
    raise AssertionError(f"no {pattern!r} within {timeout} s; the pane shows:\n{_screen(name)}")


def _drive(name: str, budget_s: float) -> list[str]:
    """Drive to the cube the pane names: one axis at a time (a terminal repeats only the last
    key), Space once an axis is within TOL, then down until the grasp triggers."""
    sent: list[str] = []
    end = time.monotonic() + budget_s
    axis_done = set()
    while time.monotonic() < end:
        text = _screen(name)
        if "grasped cube" in text or "time is up" in text:
            return sent
        found = STATUS.findall(text)
        if not found:
            time.sleep(0.05)
            continue
        x, y, z, _, dx, dy = (float(v) for v in found[-1])
        for a, d in (("x", dx), ("y", dy)):  # drifted out again (a stale screen): fix it first
            if abs(d) > REOPEN:
                axis_done.discard(a)
        key = None
        if "x" not in axis_done:
            key = ("Up" if dx > 0 else "Down") if abs(dx) > TOL else None
            axis = "x"
        elif "y" not in axis_done:
            key = ("Left" if dy > 0 else "Right") if abs(dy) > TOL else None
            axis = "y"
        else:
            key, axis = "z", "z"
        if key is None:
            _tmux("send-keys", "-t", name, "Space")
            sent.append("Space")
            axis_done.add(axis)
            time.sleep(0.3)
            continue
        _tmux("send-keys", "-t", name, key)  # a press, or a repeat of the key held
        sent.append(key)
        time.sleep(0.04)  # ~25 repeats a second, as a terminal's key repeat
    raise AssertionError(f"no grasp within {budget_s} s; the pane shows:\n{_screen(name)}")


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """One tmux session that completes a trial and quits: (record dir, report, keys sent)."""
    tmp = tmp_path_factory.mktemp("human")
    rec, out, rc = tmp / "rec", tmp / "run.json", tmp / "rc"
    name = f"rtctl-human-{int(time.time() * 1000) % 10**8}"
    cmd = (
        f"cd {ROOT} && {sys.executable} -m hil.run --operator human --input keyboard "
        f"--mode teleop --seed 0 --max-trial-s 40 --record {rec} --out {out}; echo $? > {rc}"
    )
    _tmux("new-session", "-d", "-s", name, "-x", "220", "-y", "50", cmd)
    try:
        text = _wait_for(name, r"grasp point x", 60)
        assert "you drive with keyboard (terminal)" in text
        assert re.search(r"trial 1, round 1: grasp cube \d at x", text)
        t0 = time.monotonic()
        sent = _drive(name, 45)
        drive_s = time.monotonic() - t0
        _tmux("send-keys", "-t", name, "q")
        end = time.monotonic() + 30
        while not rc.exists() and time.monotonic() < end:
            time.sleep(0.2)
        screen = _screen(name)
    finally:
        _tmux("kill-session", "-t", name)
    assert rc.exists(), f"hil.run did not end after q; the pane showed:\n{screen}"
    assert rc.read_text().strip() == "0", screen
    report = json.loads(out.read_text())
    return rec, report, sent, drive_s, screen


def test_a_terminal_keyboard_session_completes_a_trial(session):
    rec, report, sent, drive_s, screen = session
    t = report["trials"]
    assert len(t) == 1 and t[0]["success"], screen  # the trial driven; the next one dropped by q
    assert t[0]["inputs"] > 20 and t[0]["path_m"] > 0.3
    h = report["human"]
    assert h["input"] == "keyboard" and h["halt"] == "quit" and not h["failed"]
    assert h["recorded"] == 1 and h["dropped"] == 1
    assert h["arm_speed_end_rad_s"] < 0.01  # quit brings the arm to rest first
    assert report["realtime"] is not None  # a person's run is paced in real time
    assert report["realtime"]["cycles"] >= 0.5 * drive_s * report["rate_hz"]
    assert {"Up", "Right", "z", "Space"} <= set(sent) or {"Up", "Left", "z"} <= set(sent)
    print(f"drove in {drive_s:.1f} s with {len(sent)} keys; trial {t[0]['time_s']:.1f} s")


def test_the_recording_is_operator_data(session):
    import numpy as np

    from rtctl import data, vocab

    rec, report, *_ = session
    ts = data.load(rec)
    e = ts.extras
    assert len(ts) == 1 and ts.frequency_hz == 20
    trial = report["trials"][0]
    # 20 Hz over the trial's cycles at 250 Hz (the record starts at the trial's first cycle)
    assert len(ts.ee) == int(trial["steps"] / 250 * 20) + 1
    assert bool(e["success"][0]) and e["operator_seed"][0] < 0
    assert vocab.OPERATOR_STYLES[e["style"][0]] == "six_button"
    assert vocab.ASSIST_MODES[e["assist_mode"][0]] == "teleop"
    assert set(e["user"].ravel().tolist()) <= {-1.0, 0.0, 1.0} and e["user"].any()
    # the record's last 20 Hz tick (at or before the trigger, 5 mm at most before it at 0.1 m/s)
    # is where the trigger took the cube: within 7 cm of it in x-y, at 10 cm
    assert ts.ee[-1, 2] < 0.1 + 0.006 and e["grasped"][0] == e["goal_index"][0]
    assert np.linalg.norm(ts.ee[-1, :2] - ts.target[0, :2]) < 0.07


def _run_all(*argvs: list[str], timeout: float) -> list[subprocess.CompletedProcess]:
    """The commands side by side (they only read), each as ``subprocess.run`` would give it."""
    procs = [
        subprocess.Popen(a, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for a in argvs
    ]
    out = []
    try:
        for a, p in zip(argvs, procs, strict=True):
            stdout, stderr = p.communicate(timeout=timeout)
            out.append(subprocess.CompletedProcess(a, p.returncode, stdout, stderr))
    finally:
        for p in procs:  # after a time-out: none left running
            if p.poll() is None:
                p.kill()
                p.wait()
    return out


def test_rtctl_data_info_and_evaluate_read_the_recording(session):
    rec, *_ = session
    env_py = [sys.executable, "-m", "rtctl.cli"]
    model = str(shipped_path("rt-operators"))
    info, text, ev = _run_all(
        [*env_py, "data", "info", str(rec), "--json"],
        [*env_py, "data", "info", str(rec)],
        [*env_py, "evaluate", model, "--data", str(rec), "--split", "all", "--json", "--quiet"],
        timeout=120,
    )
    assert info.returncode == 0, info.stderr
    stats = json.loads(info.stdout)["statistics"]
    assert stats["count"] == 1 and stats["operator"]["style"] == {"six_button": 1}
    assert text.returncode == 0, text.stderr
    assert re.search(r"trajectories\s+1 ", text.stdout) and "a person" in text.stdout, text.stdout
    assert ev.returncode == 0, ev.stderr
    res = json.loads(ev.stdout)
    assert "all trajectories" in json.dumps(res)
    print(json.dumps(res)[:400])
