"""The HIL nodes as three processes on one bus (python -m hil.robot | hil.driver | hil.operator).

Real time, so not bit-reproducible: the tests check what must hold in any run."""

import pytest

pytest.importorskip("pybullet")
pytest.importorskip("can")

from hil.processes import run_processes  # noqa: E402
from rtctl.errors import RtctlError  # noqa: E402


@pytest.mark.slow
def test_three_processes_run_a_round_on_the_local_bus(tmp_path):
    log = tmp_path / "bus.log"
    res = run_processes(mode="rt", rounds=1, seed=0, interface="local", log=str(log))
    s = res["summary"]
    assert res["processes"] and s["trials"] == 4 and s["success"] >= 3
    # the operator's targets are its own seeded order, announced in its heartbeat
    assert sorted(t["goal"] for t in res["trials"]) == [0, 1, 2, 3]
    assert res["robot"]["rejected"] == 0 and res["driver"]["rejected"] == 0
    assert res["nodes"]["driver"]["done"] and res["nodes"]["operator"]["done"]
    f = res["frames"]
    assert f["driver_received"] >= f["robot_received"] * 0.9  # one state in, one command out
    assert res["step_latency_us"]["p50"] > 0 and res["realtime"]["cycles"] > 1000
    assert 1.0 < s["path_over_straight"] < 2.0
    # a listener in the launcher logged the bus; cantools decodes it with the DBC
    assert res["logged_frames"] > res["realtime"]["cycles"]
    text = log.read_text().splitlines()
    assert len(text) == res["logged_frames"]
    ids = {line.split()[2].split("#")[0] for line in text}
    assert {"180", "100", "280", "300"} <= ids  # state, command, scene, buttons


def test_the_cli_refuses_what_processes_do_not_support(capsys):
    from hil.run import main

    with pytest.raises(SystemExit) as e:
        main(["--processes", "--figure", "x.png"])
    assert e.value.code == 2 and "--figure" in capsys.readouterr().err


def test_a_failing_node_stops_the_run_with_its_error():
    with pytest.raises(RtctlError, match=r"hil\.driver exited with 2: .*no-such\.onnx"):
        run_processes(mode="rt", model="no-such.onnx", rounds=1, interface="local")


def test_processes_need_a_bus_between_processes():
    with pytest.raises(RtctlError, match="socketcan, or local"):
        run_processes(interface="virtual")


def test_socketcan_processes():
    from hil.bus import socketcan_available

    ok, why = socketcan_available("vcan0")
    if not ok:
        pytest.skip(f"SocketCAN unavailable: {why}")
    res = run_processes(mode="teleop", rounds=1, interface="socketcan", channel="vcan0")
    assert res["summary"]["success"] >= 3


def test_a_node_without_its_bus_says_how_to_make_it(capsys):
    from hil.bus import socketcan_available
    from hil.nodes import operator_main

    ok, _ = socketcan_available("vcan9")
    if ok:
        pytest.skip("vcan9 exists here")
    assert operator_main(["--interface", "socketcan", "--channel", "vcan9"]) == 2
    err = capsys.readouterr().err
    assert "hil.operator: socketcan vcan9" in err and "ip link add dev vcan0" in err
