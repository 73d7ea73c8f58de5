"""hil/bus/franka.dbc is the contract: every message's ID, length and cycle time agrees with the
codecs (``hil.bus.protocol``) and with what the nodes really put on the bus."""

from collections import Counter
from pathlib import Path

import pytest

cantools = pytest.importorskip("cantools")
can = pytest.importorskip("can")

from hil.bus import protocol as P  # noqa: E402
from rtctl.features import MODEL_DT, steps_per_tick  # noqa: E402

DB = cantools.database.load_file(str(P.DBC_PATH))
#: Frames only the separate node processes send (liveness and the scene between processes);
#: the lockstep run tells its nodes directly.
PROCESS_ONLY = {P.SCENE, P.HEARTBEAT["driver"], P.HEARTBEAT["operator"]}


def test_every_dbc_message_has_its_codec_length_and_cycle_time():
    assert {m.frame_id for m in DB.messages} == set(P.LENGTHS)
    for m in DB.messages:
        assert m.length == P.LENGTHS[m.frame_id], m.name
        assert m.is_fd and not m.is_extended_frame, m.name
        if m.frame_id not in P.CYCLE_MS:  # event frames: EStop, EnableRequest
            assert m.frame_id in (P.ESTOP, P.ENABLE) and not m.cycle_time, m.name
        elif P.CYCLE_MS[m.frame_id] is None:  # every control cycle; the DBC says 250 Hz
            assert m.cycle_time == P.CONTROL_CYCLE_MS == 1000 / 250, m.name
        else:
            assert m.cycle_time == P.CYCLE_MS[m.frame_id], m.name


@pytest.mark.parametrize("fid", [P.BUTTONS, P.TWIST])
def test_the_operators_input_goes_out_once_per_operator_tick_the_model_step(fid):
    assert P.CYCLE_MS[fid] == round(1000 * MODEL_DT) == 100
    for rate in (30.0, 100.0, 250.0, 1000.0):
        assert P.every(fid, rate) == steps_per_tick(rate)
    m = DB.get_message_by_frame_id(fid)
    assert "10 Hz" in m.comment and m.senders == ["OPERATOR"]
    assert all(sig.receivers == ["DRIVER"] for sig in m.signals)


def test_the_twist_signals_are_the_codecs_layout():
    m = DB.get_message_by_frame_id(P.TWIST)
    sig = {s.name: s for s in m.signals}
    assert list(sig) == ["vx", "vy", "vz", "counter", "checksum"]
    for i, name in enumerate(("vx", "vy", "vz")):
        s = sig[name]
        assert (s.start, s.length, s.is_signed, s.scale, s.unit) == (16 * i, 16, True, 1e-5, "m/s")
        assert s.scale == P.TWIST_SCALE
    # counter and CRC where every other 8-byte frame has them
    button = {s.name: s.start for s in DB.get_message_by_frame_id(P.BUTTONS).signals}
    assert (
        (sig["counter"].start, sig["checksum"].start)
        == (
            button["counter"],
            button["checksum"],
        )
        == (48, 56)
    )


def test_named_values_are_the_dbcs_value_tables():
    enable = DB.get_message_by_frame_id(P.ENABLE).get_signal_by_name("request").choices
    assert {int(k): str(v) for k, v in enable.items()} == {int(r): r.name for r in P.EnableRequest}
    mode = DB.get_message_by_frame_id(P.STATE).get_signal_by_name("mode").choices
    assert [str(mode[i]) for i in sorted(mode)] == list(P.MODE_NAMES)


def test_default_traffic_is_the_cycle_time_table():
    t = P.default_traffic(250.0)
    assert t[P.STATE] == t[P.COMMAND] == 250.0
    assert t[P.STATUS] == 50.0 and t[P.BUTTONS] == t[P.SCENE] == 10.0
    assert all(t[i] == 10.0 for i in P.HEARTBEAT.values())
    assert set(t) == set(P.CYCLE_MS) - {P.TWIST}  # a six-button run sends no Twist frames
    assert set(P.default_traffic(250.0, "twist")) == set(P.CYCLE_MS) - {P.BUTTONS}


def frame_counts(path: Path) -> tuple[Counter, float, float]:
    """Frames per ID in a python-can log, and its first and last time stamp [s]."""
    msgs = list(can.LogReader(str(path)))
    return Counter(m.arbitration_id for m in msgs), msgs[0].timestamp, msgs[-1].timestamp


@pytest.mark.parametrize(
    "rate, user_input", [(100.0, "buttons"), (250.0, "buttons"), (250.0, "twist")]
)
def test_the_lockstep_nodes_send_each_frame_at_its_dbc_cycle_time(tmp_path, rate, user_input):
    from hil.person.operator import OperatorConfig
    from hil.run import RunConfig, run

    log = tmp_path / "bus.log"
    op = None if user_input == "buttons" else OperatorConfig(input="twist")  # None: seed 2's
    cfg = RunConfig(
        mode="teleop", model=None, seed=2, rate_hz=rate, max_trial_s=1.0, log=str(log), operator=op
    )
    res = run(cfg)
    unused = {fid for kind, fid in P.USER_INPUT.items() if kind != user_input}
    counts, _, _ = frame_counts(log)
    seconds = res.cycles / rate  # bus time
    trials = len(res.trials)
    for m in DB.messages:
        fid = m.frame_id
        if fid in (P.ESTOP, P.ENABLE):  # on events: a reset and an enable per trial
            assert counts[fid] == (2 * trials if fid == P.ENABLE else 0), m.name
            continue
        if fid in PROCESS_ONLY or fid in unused:
            assert counts[fid] == 0, m.name
            continue
        expected = seconds * (rate if P.CYCLE_MS[fid] is None else 1000 / m.cycle_time)
        # the robot's one homing cycle per trial, and a partial period per trial at most
        assert abs(counts[fid] - expected) <= trials + 1, (m.name, counts[fid], expected)
    assert sum(counts.values()) == res.logged_frames
    driver = res.driver  # the driver's counters
    used = P.USER_INPUT[user_input]
    assert counts[used] > 0 and driver["rx_buttons"] == counts[used]  # every one got through
    assert driver["rx_twist"] == (counts[used] if user_input == "twist" else 0)
    assert driver["rejected"] == 0
