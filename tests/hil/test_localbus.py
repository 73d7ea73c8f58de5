"""The machine-local CAN bus between processes: delivery, CAN semantics, dead peers."""

import subprocess
import sys
import time

import pytest

can = pytest.importorskip("can")

from hil.bus.localbus import LocalBus, channel_dir  # noqa: E402


def _name(tmp_path) -> str:
    return f"t-{tmp_path.name}"


def test_frames_reach_every_other_handle_but_not_the_sender(tmp_path):
    ch = _name(tmp_path)
    a, b, c = LocalBus(ch), LocalBus(ch), LocalBus(ch)
    try:
        msg = can.Message(
            arbitration_id=0x180,
            data=bytes(range(48)),
            is_fd=True,
            is_extended_id=False,
            bitrate_switch=True,
        )
        a.send(msg)
        for h in (b, c):
            got = h.recv(timeout=1.0)
            assert got is not None
            assert got.arbitration_id == 0x180 and bytes(got.data) == bytes(range(48))
            assert got.is_fd and got.bitrate_switch and not got.is_extended_id
        assert a.recv(timeout=0.05) is None  # CAN: no own frames by default
        ext = can.Message(arbitration_id=0x1ABCDE, data=b"\x01\x02", is_extended_id=True)
        b.send(ext)
        got = a.recv(timeout=1.0)
        assert got.is_extended_id and got.arbitration_id == 0x1ABCDE and not got.is_fd
    finally:
        for h in (a, b, c):
            h.shutdown()
    assert not list(channel_dir(ch).glob("*.sock"))  # shutdown removes its socket


def test_order_is_kept_per_sender(tmp_path):
    ch = _name(tmp_path)
    a, b = LocalBus(ch), LocalBus(ch)
    try:
        for i in range(200):
            a.send(can.Message(arbitration_id=0x100, data=bytes([i % 256]), is_extended_id=False))
        got = [b.recv(timeout=1.0).data[0] for _ in range(200)]
        assert got == list(range(200))
    finally:
        a.shutdown()
        b.shutdown()


def test_a_frame_crosses_processes_and_a_dead_peer_is_forgotten(tmp_path):
    ch = _name(tmp_path)
    rx = LocalBus(ch)
    try:
        code = (
            f"import can; from hil.bus.localbus import LocalBus; b = LocalBus({ch!r}); "
            "b.send(can.Message(arbitration_id=0x300, data=b'hi', is_extended_id=False)); "
            "import os; os._exit(0)"  # dies without shutdown: leaves its socket file behind
        )
        subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
        got = rx.recv(timeout=2.0)
        assert got is not None and bytes(got.data) == b"hi"
        assert len(list(channel_dir(ch).glob("*.sock"))) == 2  # ours + the dead one
        time.sleep(0.06)  # past the peer-list refresh
        rx.send(can.Message(arbitration_id=0x100, data=b"x", is_extended_id=False))
        assert len(list(channel_dir(ch).glob("*.sock"))) == 1  # the refused socket is gone
    finally:
        rx.shutdown()


def test_bad_channel_names_are_refused():
    for bad in ("", "../x", ".hidden", "a/b"):
        with pytest.raises(ValueError, match="plain name"):
            channel_dir(bad)


def test_python_can_finds_it_as_a_plugin_interface(tmp_path):
    ch = _name(tmp_path)
    a = can.Bus(interface="rtctl_local", channel=ch)  # the entry point in pyproject.toml
    b = LocalBus(ch)
    try:
        assert isinstance(a, LocalBus)
        a.send(can.Message(arbitration_id=0x280, data=b"\x00" * 8, is_fd=True))
        got = b.recv(timeout=1.0)
        assert got is not None and got.arbitration_id == 0x280
    finally:
        a.shutdown()
        b.shutdown()


# -- the directory is this user's alone (security review, finding 9) ---------------------------


@pytest.fixture
def short_tmp():
    """A fresh directory with a short path (a Unix socket's path has at most 107 bytes;
    pytest's ``tmp_path`` can be longer), removed afterwards."""
    import shutil
    import tempfile
    from pathlib import Path

    d = Path(tempfile.mkdtemp(prefix="lb-"))
    yield d
    shutil.rmtree(d, ignore_errors=True)


@pytest.fixture
def tmpdir_base(short_tmp, monkeypatch):
    """``$TMPDIR`` is a fresh directory (and no ``$XDG_RUNTIME_DIR``): the base directory the
    module picks lies in it and is made fresh by each test."""
    import tempfile

    monkeypatch.delenv("XDG_RUNTIME_DIR", raising=False)
    monkeypatch.setattr(tempfile, "tempdir", str(short_tmp))
    return short_tmp


def test_the_genuine_path_makes_private_directories_and_exchanges_frames(tmpdir_base):
    """Two handles on a fresh channel exchange a frame; the base and the channel directory
    they made are this user's, mode 0700, in ``$TMPDIR``."""
    import os
    import stat

    ch = "c"
    a, b = LocalBus(ch), LocalBus(ch)
    try:
        a.send(can.Message(arbitration_id=0x123, data=b"ok", is_extended_id=False))
        got = b.recv(timeout=1.0)
        assert got is not None and bytes(got.data) == b"ok"
    finally:
        a.shutdown()
        b.shutdown()
    d = channel_dir(ch)
    assert tmpdir_base in d.parents
    for p in (d, d.parent):
        st = os.lstat(p)
        assert stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid()
        assert stat.S_IMODE(st.st_mode) == 0o700, (p, oct(st.st_mode))


@pytest.mark.parametrize(
    ("which", "mode"), [("channel", 0o777), ("channel", 0o730), ("base", 0o755)]
)
def test_a_directory_open_to_others_is_refused(tmpdir_base, which, mode):
    """Another user made the channel directory first, writable by all (or by the group), or
    the base directory is readable by others: the handle refuses to open (a ConfigError
    naming the path, its owner and mode and what is expected) and puts nothing there."""
    import os

    from rtctl.errors import ConfigError

    ch = "c"
    d = channel_dir(ch)
    d.parent.mkdir(mode=0o700)
    d.mkdir(mode=0o700)
    os.chmod(d if which == "channel" else d.parent, mode)
    bad = d if which == "channel" else d.parent
    with pytest.raises(ConfigError) as e:
        LocalBus(ch)
    msg = str(e.value)
    assert str(bad) in msg and f"{mode:04o}" in msg and f"uid {os.getuid()}" in msg
    assert "expected" in msg
    assert list(d.iterdir()) == []  # no socket bound in it: nothing sent or received


def test_a_base_directory_that_is_a_symlink_is_refused(tmpdir_base):
    """The base directory is a symlink (to a private-looking directory elsewhere): refused,
    never followed."""
    from rtctl.errors import ConfigError

    ch = "c"
    base = channel_dir(ch).parent
    elsewhere = tmpdir_base / "elsewhere"
    elsewhere.mkdir(mode=0o700)
    base.symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(ConfigError, match="symlink") as e:
        LocalBus(ch)
    assert str(base) in str(e.value)
    assert list(elsewhere.iterdir()) == []


def test_a_directory_owned_by_another_user_is_refused(tmpdir_base, monkeypatch):
    """Directories that another uid owns (simulated: this process reports another uid, so
    that the ones it makes are someone else's, as root's chown would make them): refused."""
    import os

    from rtctl.errors import ConfigError

    ch = "c"
    LocalBus(ch).shutdown()  # this user's directories, made and fine
    real = os.getuid()
    monkeypatch.setattr(os, "getuid", lambda: real + 1000)
    d = channel_dir(ch)
    if not d.parent.exists():  # a base named for the uid: the other user's, made by "root"
        d.mkdir(parents=True, mode=0o700)
        os.chmod(d.parent, 0o700)
    with pytest.raises(ConfigError, match=f"uid {real}\\b") as e:
        LocalBus(ch)
    assert f"uid {real + 1000}" in str(e.value)


def test_xdg_runtime_dir_is_the_base_where_it_is_this_users(short_tmp, monkeypatch):
    """``$XDG_RUNTIME_DIR``, where it is set and this user's (mode 0700), holds the base; one
    open to others is not used (the per-uid directory in ``$TMPDIR`` instead)."""
    import os
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(short_tmp / "tmp"))
    (short_tmp / "tmp").mkdir()
    run = short_tmp / "run"
    run.mkdir(mode=0o700)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(run))
    ch = "c"
    assert channel_dir(ch).parent.parent == run
    bus = LocalBus(ch)
    bus.shutdown()
    os.chmod(run, 0o777)
    assert run not in channel_dir(ch).parents
    assert str(os.getuid()) in channel_dir(ch).parent.name
