"""The lockstep HIL run: whole trials over the virtual CAN bus, reproducible for a seed.

That a seed gives the same run, trials and bus log bit for bit, is held by the pinned digests
of tests/hil/test_lockstep_digest.py (one round a mode, its trials and its whole bus log): a
second run of a seed here would only repeat them."""

import pytest

pytest.importorskip("pybullet")
pytest.importorskip("can")

from hil.run import RunConfig, run  # noqa: E402
from rtctl.models import shipped_path


def go(**kw) -> dict:
    """A lockstep run of ``RunConfig(**kw)`` (mode teleop unless given), as its JSON dict."""
    kw.setdefault("mode", "teleop")
    if kw["mode"] != "rt":
        kw.setdefault("model", None)
    return run(RunConfig(**kw)).to_dict()


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["teleop", "maxent"])
def test_a_lockstep_round_reaches_every_cube(mode):
    res = go(mode=mode, rounds=1, seed=3)
    s = res["summary"]
    assert s["trials"] == 4 and s["success"] == 4
    assert res["robot"]["rejected"] == 0 and res["driver"]["rejected"] == 0
    assert 1.0 < s["path_over_straight"] < 2.5


@pytest.mark.slow
def test_cantools_decodes_the_bus_log(tmp_path):
    import subprocess
    import sys

    a = go(seed=6, max_trial_s=1.0, log=str(tmp_path / "a.log"))
    la = (tmp_path / "a.log").read_bytes()
    assert a["logged_frames"] > 1000
    head = b"\n".join(la.splitlines()[:40]) + b"\n"
    r = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", "hil/bus/franka.dbc"],
        input=head,
        capture_output=True,
        cwd=str(__import__("pathlib").Path(__file__).resolve().parents[2]),
    )
    assert r.returncode == 0 and b"JointState(" in r.stdout and b"JointCommand(" in r.stdout


@pytest.mark.serial  # paced by the wall clock: worst start < 4 ms, the stall's misses
def test_realtime_mode_paces_and_counts_a_stalled_cycle(monkeypatch):
    import time

    from hil.nodes.driver import DriverNode

    cycle, calls = DriverNode.cycle, []

    def stalling(self):  # the 40th step takes 30 ms: 7 deadlines at 250 Hz pass
        calls.append(1)
        if len(calls) == 40:
            time.sleep(0.03)
        return cycle(self)

    monkeypatch.setattr(DriverNode, "cycle", stalling)
    # the worst start is the pacer's and the host's: a host preemption of over 4 ms (seen
    # once in many runs on this VM) can land in any run, the pacer's own lateness in every
    # one, so a run over that bound alone is run again once; the assertions below hold for
    # the run kept
    for _ in range(2):
        calls.clear()
        t = time.monotonic()
        res = go(seed=1, max_trial_s=0.25, realtime=True)
        wall = time.monotonic() - t
        rt = res["realtime"]
        if rt["worst_start_ms"] < 4.0:
            break
    # the pacer counts deadlines: the cycles run and the ones it dropped after the stall
    assert res["cycles"] == 4 * int(0.25 * 250) == rt["cycles"] - rt["skipped"]
    assert 5 <= rt["skipped"] <= rt["late_starts"] and rt["worst_start_ms"] < 4.0
    assert wall >= 0.9 * res["cycles"] / 250  # paced, not as fast as possible
    assert 1 <= rt["episodes"] <= rt["deadline_misses"] <= rt["cycles"]
    assert rt["worst_lateness_ms"] >= 20.0  # the stall, not just jitter
    assert sum(rt["late_periods"]) == rt["deadline_misses"] and rt["late_periods"][-1] >= 1
    assert rt["miss_share"] == rt["deadline_misses"] / rt["cycles"]


def test_socketcan_detection_falls_back_to_virtual_with_a_notice(capsys):
    from hil.bus.transport import default_interface, socketcan_available

    ok, why = socketcan_available("vcan0")
    iface, ch = default_interface("vcan0")
    if ok:
        assert (iface, ch) == ("socketcan", "vcan0")
    else:
        assert iface == "virtual" and ch is None
        err = capsys.readouterr().err
        assert why in err and "ip link add dev vcan0 type vcan" in err


def test_socketcan_round(tmp_path):
    from hil.bus.transport import socketcan_available

    ok, why = socketcan_available("vcan0")
    if not ok:
        pytest.skip(f"SocketCAN unavailable: {why}")
    res = go(seed=1, interface="socketcan", channel="vcan0")
    assert res["summary"]["success"] == 4


@pytest.mark.slow
def test_rt_round_on_the_shipped_model():

    model = shipped_path("rt-traj100k")
    if not model.is_file():
        pytest.skip("needs the shipped model")
    res = go(mode="rt", model=str(model), rounds=1, seed=0)
    assert res["summary"]["success"] >= 3 and res["robot"]["rejected"] == 0


@pytest.mark.slow
def test_the_command_line_runs_a_round_and_writes_its_json(tmp_path, capsys):
    """``python -m hil.run`` end to end through ``main`` (the path ``make demo`` takes)."""
    import json

    from hil.run.cli import main

    out = tmp_path / "teleop.json"
    rc = main(["--mode", "teleop", "--rounds", "1", "--seed", "0", "--out", str(out), "--json"])
    assert rc == 0
    res = json.loads(out.read_text())
    assert res["mode"] == "teleop" and res["summary"]["trials"] >= 1
    assert json.loads(capsys.readouterr().out)["summary"] == res["summary"]
