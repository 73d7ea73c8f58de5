"""The bus protocol: struct codecs equal cantools on the DBC; CRC, lengths, ranges, bus load."""

import numpy as np
import pytest

cantools = pytest.importorskip("cantools")

from hil.bus import protocol as P  # noqa: E402

DB = cantools.database.load_file(str(P.DBC_PATH))


def with_crc(frame_id, data: bytes) -> bytes:
    """cantools' bytes with our CRC in the last byte (cantools encodes checksum=0 first)."""
    return data[:-1] + bytes([P.crc8(data[:-1], frame_id)])


def test_crc8_is_sae_j1850():
    assert P.crc8(b"123456789", with_id=False) == 0x4B  # the catalogue check value


def test_state_codec_equals_cantools(rng):
    m = DB.get_message_by_frame_id(P.STATE)
    for _ in range(500):
        q = rng.uniform(-3.9, 3.9, 7)
        dq = rng.uniform(-3.1, 3.1, 7)
        counter, mode = int(rng.integers(256)), int(rng.integers(5))
        ours = P.encode_state(q, dq, mode, counter)
        sig = {f"q{i + 1}": round(q[i] / 1e-7) * 1e-7 for i in range(7)}
        sig |= {f"dq{i + 1}": round(dq[i] / 1e-4) * 1e-4 for i in range(7)}
        sig |= {"counter": counter, "mode": mode, "checksum": 0}
        theirs = with_crc(P.STATE, m.encode(sig, strict=True))
        assert ours == theirs
        back = P.decode_state(ours)
        assert np.abs(back.q - q).max() <= 0.5e-7 + 1e-12
        assert np.abs(back.dq - dq).max() <= 0.5e-4 + 1e-12
        assert (back.counter, back.mode) == (counter, mode)
        dec = DB.decode_message(P.STATE, ours)
        assert np.allclose([dec[f"q{i + 1}"] for i in range(7)], back.q, atol=1e-12)


def test_command_status_byte_and_heartbeat_codecs_equal_cantools(rng):
    cmd = DB.get_message_by_frame_id(P.COMMAND)
    for _ in range(300):
        dq, c = rng.uniform(-2.6, 2.6, 7), int(rng.integers(256))
        sig = {f"dq{i + 1}": round(dq[i] / 1e-4) * 1e-4 for i in range(7)}
        theirs = with_crc(P.COMMAND, cmd.encode(sig | {"counter": c, "checksum": 0}, strict=True))
        assert P.encode_command(dq, c) == theirs
        assert P.decode_command(theirs)[1] == c
        st = DB.get_message_by_frame_id(P.STATUS)
        mode, err, rej = (
            int(rng.integers(5)),
            int(rng.integers(1 << 16)),
            int(rng.integers(1 << 16)),
        )
        s = {"mode": mode, "errors": err, "rejected": rej, "counter": c, "checksum": 0}
        assert P.encode_status(mode, err, rej, c) == with_crc(P.STATUS, st.encode(s, strict=True))
        bits = int(rng.integers(64))
        b = DB.get_message_by_frame_id(P.BUTTONS)
        names = ("x_pos", "x_neg", "y_pos", "y_neg", "z_pos", "z_neg")
        s = {n: (bits >> i) & 1 for i, n in enumerate(names)} | {"counter": c, "checksum": 0}
        assert P.encode_byte(P.BUTTONS, bits, c) == with_crc(P.BUTTONS, b.encode(s, strict=True))
        hb = DB.get_message_by_frame_id(P.HEARTBEAT["driver"])
        s = {"node": 2, "state": 1, "counter": c, "checksum": 0}
        assert P.encode_heartbeat("driver", 1, c) == with_crc(
            P.HEARTBEAT["driver"], hb.encode(s, strict=True)
        )


def test_scene_codec_equals_cantools(rng):
    m = DB.get_message_by_frame_id(P.SCENE)
    for _ in range(300):
        sc = P.SceneFrame(
            trial=int(rng.integers(1 << 16)),
            round=int(rng.integers(256)),
            present=int(rng.integers(16)),
            grasped=int(rng.choice([0, 1, 2, 3, P.NO_CUBE])),
            phase=int(rng.integers(3)),
        )
        c = int(rng.integers(256))
        sig = {k: getattr(sc, k) for k in ("trial", "round", "present", "grasped", "phase")}
        theirs = with_crc(P.SCENE, m.encode(sig | {"counter": c, "checksum": 0}, strict=True))
        assert P.encode_scene(sc, c) == theirs
        back = P.decode_scene(theirs)
        assert back == P.SceneFrame(**sig, counter=c)
        assert back.cubes() == [i for i in range(4) if sc.present >> i & 1]


def test_cantools_strict_encoding_rejects_out_of_range_values():
    cmd = DB.get_message_by_frame_id(P.COMMAND)
    sig = {f"dq{i + 1}": 0.0 for i in range(7)} | {"counter": 0, "checksum": 0}
    cmd.encode(sig, strict=True)
    with pytest.raises(cantools.database.EncodeError):
        cmd.encode(sig | {"dq3": 2.8}, strict=True)  # beyond the Panda's 2.61 rad/s
    with pytest.raises(cantools.database.EncodeError):
        cmd.encode(sig | {"counter": 256}, strict=True)


def test_decoders_reject_corruption_wrong_length_and_foreign_ids():
    good = P.encode_command(np.full(7, 0.1), 7)
    bad = bytearray(good)
    bad[3] ^= 0x10
    with pytest.raises(P.ProtocolError, match="CRC") as e:
        P.decode_command(bytes(bad))
    assert e.value.reason is P.FrameError.CHECKSUM
    with pytest.raises(P.ProtocolError, match="15 bytes, expected 16") as e:
        P.decode_command(good[:-1])
    assert e.value.reason is P.FrameError.LENGTH
    # the same bytes are not a valid frame under another ID (the CRC covers the ID)
    with pytest.raises(P.ProtocolError, match="CRC") as e:
        P.decode_byte(P.ESTOP, P.encode_byte(P.ENABLE, 1, 3))
    assert e.value.reason is P.FrameError.CHECKSUM
    with pytest.raises(P.ProtocolError, match="unknown frame ID") as e:
        P.check_frame(0x7FF, bytes(8))
    assert e.value.reason is P.FrameError.UNKNOWN_ID


def test_buttons_round_trip():
    for d in ([1, 0, -1], [0, 0, 0], [-1, 1, 1]):
        assert P.bits_to_buttons(P.buttons_to_bits(np.array(d))).tolist() == d
    assert P.bits_to_buttons(0b11).tolist() == [0, 0, 0]  # +x and -x together cancel


def test_bus_load_at_250_hz_is_far_below_half():
    load = P.bus_load(P.default_traffic(250.0))
    assert 0.05 < load < 0.5
    classic_state = P.frame_bits(8, fd=False)[0]
    assert classic_state == 47 + 64 + (34 + 64 - 1) // 4  # 135 bits, the textbook worst case


def test_twist_codec_equals_cantools_and_round_trips_exactly(rng):
    m = DB.get_message_by_frame_id(P.TWIST)
    assert P.LENGTHS[P.TWIST] == m.length == 8 and P.CYCLE_MS[P.TWIST] == m.cycle_time == 100
    for _ in range(300):
        v, c = rng.uniform(-0.32, 0.32, 3), int(rng.integers(256))
        sig = {f"v{a}": round(v[i] / 1e-5) * 1e-5 for i, a in enumerate("xyz")}
        theirs = with_crc(P.TWIST, m.encode(sig | {"counter": c, "checksum": 0}, strict=True))
        assert P.encode_twist(v, c) == theirs
        back, counter = P.decode_twist(theirs)
        assert counter == c and back.dtype == np.float64
        assert np.array_equal(back, P.quantize_twist(v))  # what the operator records, exactly
        assert np.abs(back - v).max() <= 0.5e-5 + 1e-12
        dec = DB.decode_message(P.TWIST, theirs)
        assert np.allclose([dec["vx"], dec["vy"], dec["vz"]], back, atol=1e-12)
    # the input frame of each kind
    assert P.encode_input(P.TWIST, np.array([0.1, 0, -0.05]), 3) == P.encode_twist(
        np.array([0.1, 0, -0.05]), 3
    )
    assert P.encode_input(P.BUTTONS, np.array([1, 0, -1]), 3) == P.encode_byte(
        P.BUTTONS, 0b100001, 3
    )


def test_a_twist_out_of_range_fails_at_encode_and_bad_frames_fail_at_decode():
    for bad in ([0.33, 0.0, 0.0], [0.0, -0.4, 0.0], [np.nan, 0.0, 0.0], [0.1, 0.1]):
        with pytest.raises(ValueError, match="twist"):
            P.encode_twist(np.array(bad), 0)
    good = P.encode_twist(np.array([0.05, -0.02, 0.01]), 9)
    with pytest.raises(P.ProtocolError) as e:
        P.decode_twist(good[:7])
    assert e.value.reason is P.FrameError.LENGTH
    flipped = bytearray(good)
    flipped[1] ^= 0x01
    with pytest.raises(P.ProtocolError) as e:
        P.decode_twist(bytes(flipped))
    assert e.value.reason is P.FrameError.CHECKSUM
    with pytest.raises(P.ProtocolError) as e:  # Buttons bytes are no Twist (the CRC covers the ID)
        P.decode_twist(P.encode_byte(P.BUTTONS, 1, 9))
    assert e.value.reason is P.FrameError.CHECKSUM


def test_a_run_sends_one_kind_of_input_frame():
    buttons, twist = P.default_traffic(250.0), P.default_traffic(250.0, "twist")
    assert P.BUTTONS in buttons and P.TWIST not in buttons
    assert P.TWIST in twist and P.BUTTONS not in twist
    assert P.bus_load(buttons) == pytest.approx(P.bus_load(twist))  # both 8 bytes at 10 Hz
    with pytest.raises(ValueError, match="user_input"):
        P.default_traffic(250.0, "pedals")


def test_status_decodes_and_its_rejected_count_saturates():
    assert P.decode_status(P.encode_status(P.REFLEX, 0x3FF, 1234, 7)) == (P.REFLEX, 0x3FF, 1234, 7)
    for n, want in ((65_535, 65_535), (65_536, 65_535), (70_000, 65_535), (10**9, 65_535)):
        assert P.decode_status(P.encode_status(P.ENABLED, 0, n, 0))[2] == want


def test_a_rolling_counter_takes_lost_frames_but_no_jump_and_no_repeat():
    rc = P.RollingCounter(period=25, slack=2)
    assert rc.check(250, now=0) is None  # the first frame sets the reference
    assert rc.check(250, now=1) == "repeated"
    assert rc.check(4, now=1) == "counter"  # 10 ahead, 1 cycle later: a jump
    assert rc.check(249, now=1) == "counter"  # behind: a replay
    assert rc.check(251, now=25) is None and rc.last == 251  # the next one
    assert rc.check(0, now=25 + 3 * 25) is None  # 5 ahead after 3 periods (2 lost + slack)
    assert rc.check(9, now=101) == "counter"  # a refused frame leaves the reference ...
    assert rc.check(1, now=125) is None  # ... so the genuine next one is taken
