"""Every fault class injected into the driver's commands: the system does the safe thing, the
step log is complete, and the counters say what happened."""

import pytest

pytest.importorskip("pybullet")
pytest.importorskip("can")

from hil.bus.faults import FaultConfig  # noqa: E402
from hil.run import RunConfig, run  # noqa: E402
from rtctl import ConfigError  # noqa: E402


def go(spec, seconds=3.0):
    cfg = RunConfig(mode="teleop", model=None, seed=1, faults=spec, max_trial_s=seconds)
    r = run(cfg).to_dict()
    assert r["driver_log_steps"] == r["cycles"]  # every step counted
    return r


@pytest.mark.slow  # ~10 s
def test_corrupt_frames_are_rejected_by_crc():
    r = go("corrupt=0.2")
    assert r["faults"]["corrupted"] > 50
    assert r["robot"]["rejected_by_reason"]["checksum"] == r["faults"]["corrupted"]
    assert r["robot"]["mode"] == "ENABLED"


@pytest.mark.slow  # ~10 s
def test_duplicates_and_reordering_are_rejected_by_the_counter():
    r = go("duplicate=0.1,reorder=0.1")
    f, rej = r["faults"], r["robot"]["rejected_by_reason"]
    assert f["duplicated"] > 20 and f["reordered"] > 20
    assert rej["counter"] >= f["duplicated"]  # each duplicate repeats a counter
    assert rej["checksum"] == 0


@pytest.mark.slow  # ~10 s
@pytest.mark.parametrize("kind, reason", [("bad_id", "unknown_id"), ("bad_length", "length")])
def test_bad_ids_and_lengths_are_rejected_and_named(kind, reason):
    r = go(f"{kind}=0.1")
    assert r["faults"][kind] > 20
    assert r["robot"]["rejected_by_reason"][reason] == r["faults"][kind]
    assert r["robot"]["rejected"] == r["faults"][kind]


@pytest.mark.slow  # ~10 s
def test_drops_and_delays_keep_the_arm_moving_safely():
    r = go("drop=0.3,delay=8ms")
    assert r["faults"]["dropped"] > 100 and r["faults"]["delayed"] > 100
    assert r["robot"]["mode"] == "ENABLED"  # 30 % loss never leaves 20 silent cycles here
    # the only refusals: commands held past a trial's end, answering states from before the
    # next enable (8 ms = 2 cycles: at most 2 per trial start)
    rej = r["robot"]["rejected_by_reason"]
    assert r["robot"]["rejected"] == rej["stale"] <= 2 * (len(r["trials"]) - 1)
    assert set(r["robot"]["reflexes"].values()) == {0}


@pytest.mark.slow  # ~10 s
def test_silence_trips_the_watchdog_and_the_arm_stops():
    r = go("silence=300ms@1s")
    # the driver's commands go silent for longer than the robot's 20-cycle watchdog; once the
    # robot has faulted, the driver (which steps only on states of an enabled robot) sends no
    # more, so the injector silences ~the watchdog window, not the whole 75 cycles
    assert r["faults"]["silenced"] >= 20
    first = r["trials"][0]  # the silence falls in the first trial; the next one resets
    assert first["robot_mode_end"] == "COMM_FAULT" and first["robot_errors"] & (1 << 5)
    assert not first["success"]
    assert r["trials"][1]["robot_mode_end"] == "ENABLED"


@pytest.mark.slow  # ~10 s
def test_estop_latches():
    r = go("estop=1s")
    first = r["trials"][0]
    assert r["faults"]["estops"] == 1 and first["robot_mode_end"] == "ESTOP"
    assert first["robot_errors"] & (1 << 6) and not first["success"]
    # nobody released it: every later trial stays stopped, the driver never reset it
    for t in r["trials"][1:]:
        assert t["robot_mode_end"] == "ESTOP" and t["robot_errors"] & (1 << 6)
    assert r["driver"]["estop_holds"] == len(r["trials"]) - 1


def test_fault_spec_errors_name_the_key():
    assert FaultConfig.parse("drop=0.05,delay=2ms,silence=300ms@5s").silence == (0.3, 5.0)
    for bad, match in (("drop=2", "probability"), ("fly=1", "unknown"), ("silence=3s", "@")):
        with pytest.raises(ConfigError, match=match):
            FaultConfig.parse(bad)
