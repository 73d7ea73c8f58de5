"""The HIL nodes as three processes on one bus (python -m hil.robot | hil.driver | hil.operator).

Real time, so not bit-reproducible: the tests check what must hold in any run."""

import pytest

pytest.importorskip("pybullet")
pytest.importorskip("can")

from hil.bus import protocol as P  # noqa: E402
from hil.run.config import RunConfig  # noqa: E402
from hil.run.processes import run_processes  # noqa: E402
from rtctl.errors import ConfigError, RtctlError  # noqa: E402


@pytest.mark.slow
@pytest.mark.serial  # three real-time processes: rates and latencies by the wall clock
def test_three_processes_run_a_round_on_the_local_bus(tmp_path):
    """A round on two of the paper's cubes (each trial is ~5 s of wall clock; two show every
    frame, rate and hand-over a round has)."""
    from rtctl.config import PAPER_CUBES

    log = tmp_path / "bus.log"
    cfg = RunConfig(
        mode="rt", rounds=1, seed=0, interface="local", log=str(log), cubes=tuple(PAPER_CUBES[:2])
    )
    res = run_processes(cfg).to_dict()
    s = res["summary"]
    assert res["processes"] and s["trials"] == 2 and s["success"] >= 1
    # the operator's targets are its own seeded order, announced in its heartbeat
    assert sorted(t["goal"] for t in res["trials"]) == [0, 1]
    assert res["robot"]["rejected"] == 0 and res["driver"]["rejected"] == 0
    assert res["nodes"]["driver"]["done"] and res["nodes"]["operator"]["done"]
    # the operator slept between its ticks (hil.operator.nap_s) and still saw every state:
    # the frames queued while it slept
    op = res["nodes"]["operator"]
    assert op["naps"] > 0 and op["states_seen"] >= 0.95 * res["realtime"]["cycles"]
    f = res["frames"]
    assert f["driver_received"] >= f["robot_received"] * 0.9  # one state in, one command out
    assert res["step_latency_us"]["p50"] > 0 and res["realtime"]["cycles"] > 1000
    # the straight line ends 0.095 m above the cube, the grasp triggers within 7 cm of its centre,
    # so a well-assisted path can be a little shorter than it (the shipped RT: ~0.98-1.0)
    assert 0.8 < s["path_over_straight"] < 2.0
    # a listener in the launcher logged the bus; cantools decodes it with the DBC
    assert res["logged_frames"] > res["realtime"]["cycles"]
    text = log.read_text().splitlines()
    assert len(text) == res["logged_frames"]
    ids = {line.split()[2].split("#")[0] for line in text}
    assert {"180", "100", "280", "300"} <= ids  # state, command, scene, buttons
    # the frames only the processes send go out at their DBC cycle time (wall-clock stamps;
    # the scene also on every change, the operator's heartbeat also while the bus is idle)
    from tests.hil.test_dbc import DB, PROCESS_ONLY, frame_counts

    counts, t0, t1 = frame_counts(log)
    for fid in PROCESS_ONLY | {P.BUTTONS, P.STATUS}:
        hz = 1000 / DB.get_message_by_frame_id(fid).cycle_time
        assert 0.8 * hz < counts[fid] / (t1 - t0) < 1.25 * hz, hex(fid)


@pytest.mark.slow  # ~15 s: three processes, a short session
@pytest.mark.serial  # three real-time processes, one pinned to a CPU of its own
def test_robot_cpu_gives_the_robot_a_cpu_of_its_own():
    import os

    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        pytest.skip("needs two CPUs")
    cfg = RunConfig(mode="rt", interface="local", max_wall_s=3.0, robot_cpu=cpus[-1])
    nodes = run_processes(cfg).to_dict()["nodes"]
    assert nodes["robot"]["cpus"] == [cpus[-1]]
    assert nodes["driver"]["cpus"] == nodes["operator"]["cpus"] == cpus[:-1]


def test_robot_cpu_is_refused_where_it_cannot_be_given(monkeypatch):
    import os

    from hil.run.processes import node_cpus

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    with pytest.raises(ConfigError, match=r"RunConfig.robot_cpu=5: not a CPU .* \(0, 1\)"):
        node_cpus(RunConfig(interface="local", robot_cpu=5))
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {1})
    with pytest.raises(ConfigError, match="robot_cpu=1: the only CPU"):
        node_cpus(RunConfig(interface="local", robot_cpu=1))
    with pytest.raises(ConfigError, match="robot_cpu=0: pins the robot's process"):
        from hil.run import run

        run(RunConfig(robot_cpu=0))


def test_the_cli_refuses_what_processes_do_not_support(capsys):
    from hil.run.cli import main

    with pytest.raises(SystemExit) as e:
        main(["--processes", "--figure", "x.png"])
    assert e.value.code == 2 and "--figure" in capsys.readouterr().err


@pytest.mark.slow  # ~6 s: a driver process starts and fails
@pytest.mark.serial  # real-time processes
def test_a_failing_node_stops_the_run_with_its_error():
    with pytest.raises(RtctlError, match=r"hil\.driver exited with 2: .*no-such\.onnx"):
        run_processes(RunConfig(mode="rt", model="no-such.onnx", interface="local"))


def test_processes_need_a_bus_between_processes():
    with pytest.raises(ConfigError, match="socketcan, or local"):
        run_processes(RunConfig(interface="virtual"))


@pytest.mark.parametrize(
    "field, value", [("switch", True), ("record_paths", True), ("controller", {"v_max": 0.05})]
)
def test_what_only_the_lockstep_run_does_is_refused_by_name(field, value):
    with pytest.raises(ConfigError, match=f"RunConfig.{field}=.*not supported"):
        run_processes(RunConfig(interface="local", **{field: value}))


@pytest.mark.serial  # three real-time processes
def test_socketcan_processes():
    from hil.bus.transport import socketcan_available

    ok, why = socketcan_available("vcan0")
    if not ok:
        pytest.skip(f"SocketCAN unavailable: {why}")
    cfg = RunConfig(mode="teleop", model=None, interface="socketcan", channel="vcan0")
    res = run_processes(cfg).to_dict()
    assert res["summary"]["success"] >= 3


def test_a_node_without_its_bus_says_how_to_make_it(capsys):
    from hil.bus.transport import socketcan_available
    from hil.operator import main

    ok, _ = socketcan_available("vcan9")
    if ok:
        pytest.skip("vcan9 exists here")
    assert main(["--interface", "socketcan", "--channel", "vcan9"]) == 2
    err = capsys.readouterr().err
    assert "hil.operator: socketcan vcan9" in err and "ip link add dev vcan0" in err


def test_the_driver_runs_one_priority_below_the_robot_and_takes_the_split():
    from hil.run.processes import _node_args

    args = _node_args(
        RunConfig(interface="local", rt_priority=10, controller={"split": "worker"}), "c", 60.0
    )
    drv, rob = args["driver"], args["robot"]
    assert drv[drv.index("--rt-priority") + 1] == "9"
    assert rob[rob.index("--rt-priority") + 1] == "10"
    assert drv[drv.index("--split") + 1] == "worker"
    plain = _node_args(RunConfig(interface="local"), "c", 60.0)["driver"]
    assert plain[plain.index("--rt-priority") + 1] == "0"
    assert plain[plain.index("--split") + 1] == "auto"
    # only the split crosses into the node processes
    with pytest.raises(ConfigError, match="only 'split'"):
        run_processes(RunConfig(interface="local", controller={"split": "fine", "v_max": 0.05}))


def test_the_driver_refuses_a_priority_out_of_range(capsys):
    from hil.driver import main

    assert main(["--interface", "local", "--channel", "x", "--rt-priority", "200"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--rt-priority 200" in err[0]
