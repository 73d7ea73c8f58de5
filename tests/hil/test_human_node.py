"""The person's operator node, the recording and the command line, attacked: a device lost
mid-run, garbage commands, a stuck key, a pad unplugged in the middle of a real-time run (the
arm is brought to rest, the session ends in one line), bad options."""

from __future__ import annotations

import io
import threading
import time

import can
import numpy as np
import pytest

from hil.bus import protocol as P
from hil.human.config import HumanConfig
from hil.human.devices import DeviceLost, KeyboardInput
from hil.human.keys import KeyState
from hil.human.node import HumanOperatorNode
from hil.human.recorder import Recorder, held_at, resample
from hil.person.twist import MAX_SPEED
from rtctl import data, splits, vocab
from rtctl.config import PAPER_CUBES
from rtctl.errors import ConfigError, DataError

CUBES = np.array(PAPER_CUBES)


class Scripted:
    """A device that gives the commands of ``script`` in turn, then fails as unplugged."""

    def __init__(self, script, kind="buttons") -> None:
        self.script, self.kind, self.name = list(script), kind, "scripted"
        self.quit_requested = False
        self.closed = False

    def read(self):
        if not self.script:
            raise DeviceLost("scripted: unplugged")
        v = self.script.pop(0)
        if isinstance(v, str):
            self.quit_requested = True
            return np.zeros(3, dtype=np.int64)
        return v

    def close(self) -> None:
        self.closed = True


@pytest.fixture
def buses():
    from hil.bus.transport import make_bus

    bs, _ = make_bus("virtual", None, 2)
    yield bs
    for b in bs:
        b.shutdown()


def _inputs(bus: can.BusABC) -> list[tuple[int, np.ndarray]]:
    out = []
    while (m := bus.recv(timeout=0.0)) is not None:
        if m.arbitration_id == P.BUTTONS:
            bits, _ = P.decode_byte(P.BUTTONS, bytes(m.data))
            out.append((P.BUTTONS, P.bits_to_buttons(bits)))
        elif m.arbitration_id == P.TWIST:
            out.append((P.TWIST, P.decode_twist(bytes(m.data))[0]))
    return out


def _node(bus, device, **kw) -> HumanOperatorNode:
    console = io.StringIO()
    node = HumanOperatorNode(
        bus, device, CUBES, np.random.default_rng(0), 250.0, console=console, **kw
    )
    return node


def test_the_person_is_told_the_goal_and_the_buttons_go_on_the_bus(buses):
    dev = Scripted([np.array([1, 0, 0]), np.array([0, -1, 1])])
    node = _node(buses[0], dev, record=True)
    goal = node.begin_trial(0, [0, 1, 2, 3], np.array([0.307, 0.0, 0.485]))
    assert goal == 2  # the simulated operator's goal order for seed 0 (GoalOrder)
    told = node.console.getvalue()
    assert "grasp cube 2 at x 0.41 y -0.13 m" in told and "0.10 m ahead, 0.13 m right" in told
    node.tick(np.array([0.307, 0.0, 0.485]))
    node.tick(np.array([0.317, 0.0, 0.485]))
    got = _inputs(buses[1])
    assert [fid for fid, _ in got] == [P.BUTTONS, P.BUTTONS]
    assert got[0][1].tolist() == [1, 0, 0] and got[1][1].tolist() == [0, -1, 1]
    assert node.inputs == 2 and "grasp point x +0.307" in node.console.getvalue()
    ins = node.instruction()
    assert ins.goal == ins.target == 2 and ins.switch_goal is None
    assert ins.buttons == [[1, 0, 0], [0, -1, 1]] and len(ins.path) == 2


def test_a_device_lost_mid_trial_sends_zero_at_once_and_halts(buses):
    node = _node(buses[0], Scripted([np.array([1, 1, 0])]))
    node.begin_trial(0, [0, 1, 2, 3], np.zeros(3))
    node.tick(np.zeros(3))
    assert node.halt is None
    held = node.tick(np.zeros(3))  # the device is gone
    assert held.tolist() == [0, 0, 0] and node.halt == "scripted: unplugged" and node.failed
    for _ in range(3):
        node.tick(np.zeros(3))
    got = [b.tolist() for _, b in _inputs(buses[1])]
    assert got == [[1, 1, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]]


@pytest.mark.parametrize(
    "bad", [np.array([1, 0]), np.array([np.nan, 0, 0]), np.array([[1, 0, 0]]), None, "up"]
)
def test_a_command_that_is_no_command_halts_with_zero(buses, bad):
    dev = Scripted([np.array([1, 0, 0]), bad])
    dev.script[1] = bad if not isinstance(bad, str) else np.array(["u", "p", "!"])
    node = _node(buses[0], dev)
    node.begin_trial(0, [0, 1, 2, 3], np.zeros(3))
    node.tick(np.zeros(3))
    assert node.tick(np.zeros(3)).tolist() == [0, 0, 0]
    assert node.failed and "not a command" in node.halt


def test_twists_beyond_the_frame_are_clipped_and_quantised(buses):
    dev = Scripted([np.array([5.0, -0.123456789, 0.0])], kind="twist")
    node = _node(buses[0], dev)
    node.begin_trial(0, [0, 1, 2, 3], np.zeros(3))
    held = node.tick(np.zeros(3))
    ((fid, sent),) = _inputs(buses[1])
    assert fid == P.TWIST and np.array_equal(held, sent)  # exactly what the driver decodes
    assert sent[0] == pytest.approx(MAX_SPEED) and sent[1] == pytest.approx(-0.12346)


def test_quit_halts_without_failure(buses):
    node = _node(buses[0], Scripted([np.array([1, 0, 0]), "q"]))
    node.begin_trial(0, [0, 1, 2, 3], np.zeros(3))
    node.tick(np.zeros(3))
    assert node.tick(np.zeros(3)).tolist() == [0, 0, 0]
    assert node.halt == "quit" and not node.failed


def test_a_stuck_terminal_key_stops_after_its_hold_even_if_the_reader_died(buses):
    clock = [0.0]
    keys = KeyState(hold_s=0.7, repeat_hold_s=0.15, clock=lambda: clock[0])

    class DeadReader:  # the reader thread stopped without a word: no key-up ever comes
        quit_requested, lost = False, None

        def close(self):
            pass

    node = _node(buses[0], KeyboardInput([keys], "keyboard", DeadReader()))
    node.begin_trial(0, [0, 1, 2, 3], np.zeros(3))
    keys.set("ArrowUp", True)
    held = []
    for _ in range(10):  # ten 0.1 s ticks
        held.append(node.tick(np.zeros(3)).tolist())
        clock[0] += 0.1
    assert held[:7] == [[1, 0, 0]] * 7 and held[7:] == [[0, 0, 0]] * 3


def test_terminal_bytes_parse_into_the_layouts_keys():
    from hil.human.terminal import parse

    keys, rest = parse(b"\x1b[A\x1b[Bz a\x1bOC\x1b[D\x1b[5~x\x03q\x1b[")
    # the Page Up key's CSI sequence (ESC [ 5 ~) is dropped whole
    assert keys == ["ArrowUp", "ArrowDown", "z", " ", "a", "ArrowRight", "ArrowLeft", "x", "quit",
                    "quit"]  # fmt: skip
    assert rest == b"\x1b["  # the rest of a sequence split across reads
    keys, rest = parse(rest + b"A\xff\x00")
    assert keys == ["ArrowUp"] and rest == b""


def test_the_terminal_reader_needs_a_terminal():
    from hil.human.devices import InputDeviceError
    from hil.human.terminal import TerminalKeys

    r, w = __import__("os").pipe()
    try:
        with pytest.raises(InputDeviceError, match="standard input is none"):
            TerminalKeys(KeyState(), fd=r).start()
    finally:
        __import__("os").close(r)
        __import__("os").close(w)


def test_the_terminal_reader_feeds_keys_from_a_pty_and_restores_it():
    import os
    import pty
    import termios

    from hil.human.terminal import terminal_keyboard

    master, slave = pty.openpty()
    before = termios.tcgetattr(slave)
    try:
        kb = terminal_keyboard(extra=(), fd=slave)
        os.write(master, b"\x1b[A")
        end = time.monotonic() + 5
        while kb.read().tolist() != [1, 0, 0] and time.monotonic() < end:
            time.sleep(0.01)
        assert kb.read().tolist() == [1, 0, 0]
        os.write(master, b" ")  # Space: stop at once
        end = time.monotonic() + 5
        while kb.read().any() and time.monotonic() < end:
            time.sleep(0.01)
        assert kb.read().tolist() == [0, 0, 0]
        os.write(master, b"q")
        end = time.monotonic() + 5
        while not kb.quit_requested and time.monotonic() < end:
            time.sleep(0.01)
        assert kb.quit_requested
        kb.close()
        assert termios.tcgetattr(slave) == before
    finally:
        os.close(master)
        os.close(slave)


# -- the recording ------------------------------------------------------------------------------
def test_resampling_is_exact_on_lines_and_holds_inputs():
    t = np.arange(0, 251) / 250.0  # 1 s at 250 Hz: 20 Hz instants fall between cycles
    rows = np.stack([2.0 * t, -t + 1.0], axis=1)
    r = resample(t, rows)
    grid = np.arange(21) / 20
    assert r.shape == (21, 2) and np.allclose(r[:, 0], 2 * grid) and np.allclose(r[:, 1], 1 - grid)
    user = (np.arange(251) >= 125).astype(float)[:, None]  # pressed from cycle 125 (0.5 s) on
    h = held_at(t, user)[:, 0]
    assert h[:10].tolist() == [0.0] * 10 and h[10:].tolist() == [1.0] * 11


def _record_trial(rec: Recorder, goal: int, grasped: int | None, n: int = 600) -> None:
    rec.begin_trial(0, [0, 1, 2, 3], goal)
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    for k in range(n):
        pos = np.array([0.3 + 0.0004 * k, 0.0, 0.48 - 0.0006 * k])
        rec.sample(pos, quat, np.full(7, 0.1), np.zeros(7), np.array([1, 0, -1]))
    rec.end_trial(grasped)


def test_a_recording_is_operator_data_and_a_second_session_adds_a_shard(tmp_path):
    out = tmp_path / "me"
    rec = Recorder(out, {"seed": 3}, 250.0, False, CUBES, "rt", started=1_700_000_000)
    _record_trial(rec, 2, 2)
    _record_trial(rec, 1, 3)  # the wrong cube
    rec.begin_trial(1, [0, 1, 2, 3], 0)
    rec.sample(np.zeros(3), np.array([0, 0, 0, 1.0]), np.zeros(7), np.zeros(7), np.zeros(3))
    rec.drop_trial()  # the session ended in a trial
    rec.close()
    ts = data.load(out)
    e = ts.extras
    assert len(ts) == 2 and ts.lengths.tolist() == [48, 48]  # 599 cycles at 250 Hz -> 48 ticks
    assert e["success"].tolist() == [True, False] and e["grasped"].tolist() == [2, 3]
    assert vocab.ASSIST_MODES[e["assist_mode"][0]] == "rt"
    assert vocab.SCENE_FAMILIES[e["scene_family"][0]] == "paper"
    assert e["operator_seed"].tolist() == [-(1 + 1_700_000_000_000)] * 2
    assert ts.ee[1, 0] == pytest.approx(0.3 + 0.0004 * 12.5, abs=1e-6)  # interpolated at 0.05 s
    m = data.read_manifest(out)
    assert m["generator"] == "hil.human" and m["attempts"] == 3 and m["discarded"] == 1
    assert (
        splits.split(ts)["train"].size
        + splits.split(ts)["test"].size
        + splits.split(ts)["val"].size
        == 2
    )
    rec2 = Recorder(out, {"seed": 4}, 250.0, True, CUBES, "teleop", started=1_700_000_100)
    _record_trial(rec2, 0, None)
    ts = data.load(out)
    assert len(ts) == 3 and len(data.read_manifest(out)["shards"]) == 2
    assert vocab.OPERATOR_STYLES[ts.extras["style"][2]] == "continuous"
    assert ts.extras["grasped"][2] == -1


def test_a_recording_refuses_another_datasets_directory(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="holds files but no manifest.json"):
        Recorder(tmp_path / "x", {}, 250.0, False, CUBES, "rt")
    (tmp_path / "f").write_text("")
    with pytest.raises(ConfigError, match="not a directory"):
        Recorder(tmp_path / "f", {}, 250.0, False, CUBES, "rt")
    gen = tmp_path / "gen"
    gen.mkdir()
    (gen / "manifest.json").write_text(
        '{"format": "rtctl.trajectories", "format_version": 1, "generator": "hil.opdata", '
        '"shards": []}'
    )
    with pytest.raises(DataError, match="not a recording of a person"):
        Recorder(gen, {}, 250.0, False, CUBES, "rt")


# -- the run and the command line ---------------------------------------------------------------
@pytest.mark.parametrize(
    "kw",
    [
        {"input": "mouse"},
        {"input": "keyboard", "output": "twist"},
        {"deadband": 1.0},
        {"speed": 0.0},
        {"key_hold_s": float("nan")},
        {"device_index": -1},
        {"input": "spacemouse", "axes": "1-,0-,4-"},
    ],
)
def test_bad_human_settings_are_config_errors(kw):
    with pytest.raises(ConfigError):
        HumanConfig(**kw)


def test_a_person_needs_real_time_and_no_simulated_participant():
    from hil.person.operator import OperatorConfig
    from hil.run.config import RunConfig

    with pytest.raises(ConfigError, match="realtime"):
        RunConfig(mode="teleop", human=HumanConfig())
    with pytest.raises(ConfigError, match="operator"):
        RunConfig(mode="teleop", human=HumanConfig(), realtime=True, operator=OperatorConfig())


@pytest.mark.parametrize(
    "argv, says",
    [
        (["--record", "x"], "--record: with --operator human only"),
        (["--operator", "human", "--processes"], "drop --processes"),
        (["--operator", "human", "--input", "browser"], "add --view"),
        (["--operator", "human"], "standard input is none"),
        (["--operator", "human", "--input", "gamepad", "--deadband", "1.5"], "--deadband 1.5"),
        (["--operator", "human", "--input", "gamepad", "--device-index", "4"], "no gamepad 4"),
    ],
)
def test_cli_refuses_in_one_line(argv, says, capsys, monkeypatch):
    from hil.run.cli import main

    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    assert main(["--mode", "teleop", "--interface", "virtual", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0] and "Traceback" not in err[0], err


@pytest.mark.serial  # a run paced in real time; the pad goes 1.5 s (wall clock) into it
def test_a_pad_unplugged_mid_run_brings_the_arm_to_rest_and_ends_in_one_line(
    tmp_path, capsys, monkeypatch
):
    """The whole path, real time: a pad pushed forward drives the arm, then is unplugged."""
    pygame = pytest.importorskip("pygame", reason="the human extra (pygame) is not installed")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from hil.human import runner
    from hil.human.gamepad import Gamepad, GamepadConfig

    class Pad:
        def get_instance_id(self):
            return 11

        def get_name(self):
            return "Test Pad"

        def get_numaxes(self):
            return 6

    pad = Gamepad(GamepadConfig(), joystick=Pad())
    pygame.event.clear()
    monkeypatch.setattr(runner, "open_device", lambda cfg, keys=None: pad)
    first = threading.Event()
    real_read = pad.read

    def read():  # the first read of the trial: the person pushes; 1.5 s later the pad goes
        if not first.is_set():
            first.set()
            pygame.event.post(pygame.event.Event(pygame.JOYAXISMOTION, instance_id=11, axis=1,
                                                 value=-1.0))  # fmt: skip
            threading.Timer(
                1.5,
                lambda: pygame.event.post(
                    pygame.event.Event(pygame.JOYDEVICEREMOVED, instance_id=11)
                ),
            ).start()
        return real_read()

    pad.read = read  # type: ignore[method-assign]
    from hil.run.cli import main

    log, out = tmp_path / "bus.log", tmp_path / "run.json"
    argv = ["--mode", "teleop", "--interface", "virtual", "--operator", "human", "--input",
            "gamepad", "--max-trial-s", "20", "--log", str(log), "--out", str(out),
            "--record", str(tmp_path / "rec")]  # fmt: skip
    t0 = time.monotonic()
    assert main(argv) == 2
    wall = time.monotonic() - t0
    err = [ln for ln in capsys.readouterr().err.splitlines() if "error" in ln]
    assert len(err) == 1 and "gamepad 0 'Test Pad': unplugged; the arm was stopped" in err[0]
    import json

    rep = json.loads(out.read_text())
    h = rep["human"]
    assert h["failed"] and "unplugged" in h["halt"] and h["sends"] == "twist"
    assert rep["trials"] == [] and h["recorded"] == 0 and h["dropped"] == 1  # the trial is dropped
    assert h["arm_speed_end_rad_s"] < 0.01  # brought to rest before the end
    assert wall < 40
    twists = [
        P.decode_twist(bytes(m.data))[0]
        for m in can.LogReader(str(log))
        if m.arbitration_id == P.TWIST
    ]
    pushed = [t for t in twists if t[0] > 0]
    assert len(pushed) >= 5 and pushed[0] == pytest.approx([0.1, 0.0, 0.0])
    assert twists[-1].tolist() == [0.0, 0.0, 0.0]  # the last word on the bus: stop


def test_view_without_the_live_view_is_one_line(capsys, monkeypatch):
    import sys

    from hil.run.cli import main

    monkeypatch.setitem(sys.modules, "hil.view", None)  # a checkout without hil/view/
    argv = ["--mode", "teleop", "--interface", "virtual", "--operator", "human", "--view"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--view needs the live view (hil.view)" in err[0]


def test_terminal_and_page_keys_add_up_and_either_can_quit():
    term, page = KeyState(hold_s=0.7), KeyState()
    kb = KeyboardInput([term, page])
    term.set("ArrowUp", True)
    page.set("ArrowLeft", True)
    assert kb.read().tolist() == [1, 1, 0]
    page.set("ArrowDown", True)  # opposite keys cancel across the two
    assert kb.read().tolist() == [0, 1, 0]
    assert not kb.quit_requested
    page.set("q", True)
    assert kb.quit_requested and kb.read().tolist() == [1, 0, 0]  # q released the page's keys
    kb.close()
    assert kb.read().tolist() == [0, 0, 0]


def test_keys_held_over_a_trial_end_do_not_drive_the_next_trial(buses):
    keys = KeyState()
    node = _node(buses[0], KeyboardInput([keys]))
    node.begin_trial(0, [0, 1, 2, 3], np.zeros(3))
    keys.set("ArrowUp", True)
    assert node.tick(np.zeros(3)).tolist() == [1, 0, 0]
    node.end_trial()
    node.begin_trial(0, [0, 1, 3], np.zeros(3))  # Up is still down on the page
    assert node.tick(np.zeros(3)).tolist() == [0, 0, 0]
    keys.set("ArrowUp", True)  # its key repeats: still the old hold
    assert node.tick(np.zeros(3)).tolist() == [0, 0, 0]
    keys.set("ArrowUp", False)
    keys.set("ArrowUp", True)  # let go and pressed again
    assert node.tick(np.zeros(3)).tolist() == [1, 0, 0]


def test_a_background_job_at_the_terminal_is_told_so_not_stopped_silently():
    """Under `timeout` without --foreground the runner is not the terminal's foreground job:
    its first terminal call would stop it (SIGTTOU/SIGTTIN) with nothing said. Played with a
    pty as the controlling terminal of a new session and the reader in another process group."""
    import subprocess
    import sys

    code = r"""
import os, pty, sys, time
master, slave = pty.openpty()
name = os.ttyname(slave)
os.setsid()
fd = os.open(name, os.O_RDWR)  # a session leader opening a tty: its controlling terminal
os.tcsetpgrp(fd, os.getpgrp())
pid = os.fork()
if pid == 0:
    os.setpgid(0, 0)  # a background job of that terminal
    from hil.human.keys import KeyState
    from hil.human.devices import InputDeviceError
    from hil.human.terminal import TerminalKeys
    try:
        TerminalKeys(KeyState(), fd=fd).start()
    except InputDeviceError as exc:
        print(exc, flush=True)
        os._exit(7)
    os._exit(0)
end = time.monotonic() + 10
while time.monotonic() < end:
    done, status = os.waitpid(pid, os.WNOHANG | os.WUNTRACED)
    if done:
        break
    time.sleep(0.01)
else:
    status = -1
if done and os.WIFSTOPPED(status):
    os.kill(pid, 9)
    print("stopped", flush=True)
    sys.exit(3)
sys.exit(os.waitstatus_to_exitcode(status) if done else 4)
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert r.returncode == 7, (r.returncode, r.stdout, r.stderr)
    assert "not the terminal's foreground job" in r.stdout and "timeout --foreground" in r.stdout
