"""``rtctl generate --ray``: shards as Ray tasks give the files the local pool gives.

The cluster is ``ray.cluster_utils.Cluster``: two simulated nodes of one CPU each on this
machine, every process bound to 127.0.0.1, no dashboard, no usage statistics; the module
starts it and stops it. Every test runs under a deadline.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import ipaddress
import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from datagen.reaching import GeneratorConfig, generate_shard, run_shards
from rtctl.cli import main

HAVE_RAY = importlib.util.find_spec("ray") is not None
needs_ray = pytest.mark.skipif(
    not HAVE_RAY, reason="ray is not installed (the scale extra: pip install 'rtctl[scale]')"
)
#: The whole module's cluster tests stay well under 2 minutes; each one under this [s].
DEADLINE_S = 90

MMC = GeneratorConfig(n=4, shard_size=2, seed=3)


# -- shard makers the tests inject (module level: Ray workers import them by name) -----------
def _die_mid_shard(marker: Path, always: bool, config, index, on_trajectory=None):
    """Shard 1's worker kills itself after its first trajectory: once (``marker`` records it)
    or, with ``always``, every time."""
    if index != 1 or (marker.exists() and not always):
        return generate_shard(config, index, on_trajectory)

    def tick() -> None:
        if on_trajectory is not None:
            on_trajectory()
        marker.touch()
        os.kill(os.getpid(), signal.SIGKILL)

    return generate_shard(config, index, tick)


def _hang_after_first(config, index, on_trajectory=None):
    """Shard 0 as usual; the others hang (until the run is interrupted and cancels them)."""
    if index > 0:
        time.sleep(600)
    return generate_shard(config, index, on_trajectory)


# -- helpers -----------------------------------------------------------------------------------
def _listeners_off_loopback() -> set[str]:
    """``"address:port"`` of the TCP sockets listening anywhere but on loopback (/proc/net)."""
    found = set()
    for name in ("tcp", "tcp6"):
        p = Path("/proc/net") / name
        if not p.is_file():
            continue
        for line in p.read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            raw, port = local.split(":")
            b = bytes.fromhex(raw)  # 32-bit words in host (little-endian) order
            ip = ipaddress.ip_address(b"".join(b[i : i + 4][::-1] for i in range(0, len(b), 4)))
            mapped = getattr(ip, "ipv4_mapped", None)
            loop = ip.is_loopback or (mapped is not None and mapped.is_loopback)
            if state == "0A" and not loop:
                found.add(f"{ip}:{int(port, 16)}")
    return found


def _same_shards(a: Path, b: Path) -> None:
    ma, mb = (json.loads((d / "manifest.json").read_text()) for d in (a, b))
    assert [s["sha256"] for s in ma["shards"]] == [s["sha256"] for s in mb["shards"]]
    files = sorted(f.name for f in a.glob("shard-*.npz"))
    assert files == sorted(f.name for f in b.glob("shard-*.npz"))
    assert len(files) == len(ma["shards"])
    for f in files:
        assert (a / f).read_bytes() == (b / f).read_bytes(), f


@contextlib.contextmanager
def _alarm(seconds: float):
    """Raise TimeoutError in the main thread if the block runs past ``seconds``."""

    def expire(signum, frame):
        raise TimeoutError(f"ran past its {seconds} s deadline")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture
def deadline():
    """Fail a test still running after :data:`DEADLINE_S`."""
    with _alarm(DEADLINE_S):
        yield


@pytest.fixture(scope="module")
def cluster():
    """Two simulated Ray nodes (1 CPU each) on 127.0.0.1; stopped when the module ends."""
    # read when ray is first imported: resolve 127.0.0.1 to itself (Ray otherwise swaps a
    # loopback address for the machine's outside one, where nothing listens)
    env = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    from ray.cluster_utils import Cluster

    before = _listeners_off_loopback()
    head = {"num_cpus": 1, "node_ip_address": "127.0.0.1", "include_dashboard": False}
    with _alarm(60):
        c = Cluster(initialize_head=True, head_node_args=head)
    try:
        with _alarm(60):
            c.add_node(num_cpus=1, node_ip_address="127.0.0.1")
            c.wait_for_nodes(timeout=50)
        c.rtctl_listening_before = before  # type: ignore[attr-defined]
        yield c
    finally:
        c.shutdown()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@pytest.fixture(scope="module")
def local_mmc(tmp_path_factory) -> Path:
    """The MMC run on the local pool, ``--workers 2``: what the Ray runs must equal."""
    d = tmp_path_factory.mktemp("local") / "mmc"
    run_shards(MMC, d, generate_shard, workers=2, progress=False)
    return d


# -- the cluster -------------------------------------------------------------------------------
@needs_ray
@pytest.mark.slow  # ~15 s: the cluster's start is shared by the module
@pytest.mark.serial  # a Ray cluster of two nodes, the local pool of two workers
def test_mmc_on_two_nodes_equals_local_workers(cluster, local_mmc, tmp_path, capsys, deadline):
    m = run_shards(MMC, tmp_path, generate_shard, ray=cluster.address)
    assert "generate [########################] 4/4 100.0%" in capsys.readouterr().err
    _same_shards(local_mmc, tmp_path)
    run = m["runs"][-1]
    assert m["complete"] and run["workers"] == 2 and run["ray"]["cpus"] == 2
    assert [n["node_ip"] for n in run["ray"]["nodes"]] == ["127.0.0.1", "127.0.0.1"]
    assert run["ray"]["retried"] == [] and not list(tmp_path.glob("*.tmp"))


@needs_ray
@pytest.mark.slow
@pytest.mark.serial  # a Ray cluster of two nodes, the local pool of two workers
def test_the_cli_takes_a_cluster_address(cluster, local_mmc, tmp_path, capsys, deadline):
    argv = ["generate", "--n", "4", "--shard-size", "2", "--seed", "3", "--out", str(tmp_path)]
    assert main([*argv, "--ray", cluster.address, "--quiet"]) == 0
    assert "4 trajectories in 2 shards" in capsys.readouterr().out
    _same_shards(local_mmc, tmp_path)


@needs_ray
@pytest.mark.slow
@pytest.mark.serial  # a Ray cluster of two nodes, the local pool of two workers
def test_operator_data_on_two_nodes_equals_local_workers(cluster, tmp_path, deadline):
    from datagen.operators import OperatorDataConfig, generate

    cfg = OperatorDataConfig(n=4, shard_size=2, seed=2, modes=("teleop", "maxent"))
    generate(cfg, tmp_path / "local", workers=2, progress=False)
    m = generate(cfg, tmp_path / "ray", progress=False, ray=cluster.address)
    _same_shards(tmp_path / "local", tmp_path / "ray")
    assert m["count"] == 4 and m["split"] and m["runs"][-1]["ray"]["cpus"] == 2


@needs_ray
@pytest.mark.slow
@pytest.mark.serial  # a Ray cluster of two nodes, the local pool of two workers
def test_a_worker_killed_mid_shard_is_retried_and_the_files_are_the_same(
    cluster, local_mmc, tmp_path, deadline
):
    marker = tmp_path / "killed"
    make = functools.partial(_die_mid_shard, marker, False)
    m = run_shards(MMC, tmp_path / "out", make, progress=False, ray=cluster.address)
    assert marker.exists()  # the worker did die
    retried = m["runs"][-1]["ray"]["retried"]
    assert [r["shard"] for r in retried] == [1] and "WorkerCrashedError" in retried[0]["cause"]
    _same_shards(local_mmc, tmp_path / "out")


@needs_ray
@pytest.mark.slow
@pytest.mark.serial  # a Ray cluster of two nodes, the local pool of two workers
def test_a_shard_failing_three_times_stops_the_run_and_a_rerun_resumes(
    cluster, local_mmc, tmp_path, deadline
):
    from datagen.raypool import ShardFailed

    out = tmp_path / "out"
    make = functools.partial(_die_mid_shard, tmp_path / "killed", True)
    with pytest.raises(ShardFailed) as err:
        run_shards(MMC, out, make, progress=False, ray=cluster.address)
    msg = str(err.value)
    assert "\n" not in msg and "shard-00001.npz failed 3 times" in msg
    assert "WorkerCrashedError" in msg
    m = json.loads((out / "manifest.json").read_text())
    assert [s["index"] for s in m["shards"]] == [0] and not m["complete"]
    assert sorted(f.name for f in out.iterdir()) == ["manifest.json", "shard-00000.npz"]
    first = (out / "shard-00000.npz").stat()
    m = run_shards(MMC, out, generate_shard, progress=False, ray=cluster.address)
    assert m["runs"][-1]["trajectories"] == 2  # shard 1 only
    assert (out / "shard-00000.npz").stat().st_mtime_ns == first.st_mtime_ns
    _same_shards(local_mmc, out)


@needs_ray
@pytest.mark.slow
@pytest.mark.serial  # a Ray cluster of two nodes, the local pool of two workers
def test_sigterm_stops_a_ray_run_like_ctrl_c_and_the_rerun_resumes(
    cluster, local_mmc, tmp_path, deadline
):
    out = tmp_path / "out"

    def terminate_after_first_shard() -> None:
        for _ in range(600):
            p = out / "manifest.json"
            if p.is_file() and json.loads(p.read_text() or "{}").get("shards"):
                os.kill(os.getpid(), signal.SIGTERM)
                return
            time.sleep(0.05)

    t = threading.Thread(target=terminate_after_first_shard, daemon=True)
    t.start()
    with pytest.raises(KeyboardInterrupt):
        run_shards(MMC, out, _hang_after_first, progress=False, ray=cluster.address)
    t.join()
    m = json.loads((out / "manifest.json").read_text())
    assert [s["index"] for s in m["shards"]] == [0] and not m["complete"]
    assert sorted(f.name for f in out.iterdir()) == ["manifest.json", "shard-00000.npz"]
    m = run_shards(MMC, out, generate_shard, progress=False, ray=cluster.address)
    assert m["runs"][-1]["trajectories"] == 2 and len(m["runs"]) == 1
    _same_shards(local_mmc, out)


@needs_ray
@pytest.mark.slow
@pytest.mark.serial  # a Ray cluster of two nodes, the local pool of two workers
def test_no_ray_process_listens_off_loopback(cluster, deadline):
    # after the runs above, while the nodes and their workers are up
    assert _listeners_off_loopback() <= cluster.rtctl_listening_before


# -- without a cluster -------------------------------------------------------------------------
def test_without_ray_the_cli_says_to_install_the_scale_extra(tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    out = tmp_path / "d"
    assert main(["generate", "--n", "2", "--out", str(out), "--ray", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "pip install 'rtctl[scale]'" in err, err
    assert not out.exists()  # refused before any work


def test_workers_belong_to_the_local_pool_not_a_cluster(tmp_path, capsys):
    argv = ["generate", "--n", "2", "--out", str(tmp_path / "d"), "--ray", "--workers", "2"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--workers is for the local pool or --ray local" in err and err.count("\n") == 1


def test_the_generators_do_not_import_ray():
    import subprocess
    import sys

    code = (
        "import sys, rtctl.cli, datagen.reaching, datagen.operators, datagen.raypool\n"
        "assert 'ray' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def _free_port() -> int:
    """A loopback port nothing listens on (bound, then closed at once)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _generate(tmp_path, ray: str) -> tuple[int, str, float]:
    """``rtctl generate --ray RAY`` in a process of its own, bounded: status, stderr, wall [s]."""
    import subprocess
    import sys

    argv = [sys.executable, "-m", "rtctl.cli", "generate", "--n", "2", "--quiet"]
    argv += ["--out", str(tmp_path / "d"), "--ray", ray]
    t0 = time.monotonic()
    try:
        p = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail(f"--ray {ray} still running after 60 s (it should be refused at once)")
    return p.returncode, p.stderr, time.monotonic() - t0


@pytest.mark.parametrize("port", ["99999", "0", "-1", "http", ""])
def test_a_port_outside_1_to_65535_is_refused_when_parsed(tmp_path, port):
    rc, err, _ = _generate(tmp_path, f"127.0.0.1:{port}")
    last = err.strip().splitlines()[-1]  # argparse: usage and one error line
    assert rc == 2 and "--ray: expected auto, local or HOST:PORT" in last, err
    assert "a port in 1..65535" in last and "Traceback" not in err
    assert not (tmp_path / "d").exists()


def test_an_address_where_nothing_listens_is_one_line_and_at_once(tmp_path):
    for ray in ("127.0.0.1:1", f"127.0.0.1:{_free_port()}"):
        rc, err, wall = _generate(tmp_path, ray)
        assert rc == 2 and err.count("\n") == 1, (rc, err)
        says = f"rtctl: error: --ray {ray}: nothing listens there (connection refused); "
        assert err == says + "start one with `ray start --head`, or use --ray local\n", err
        assert wall < 30 and not (tmp_path / "d").exists()


def test_the_probe_comes_before_ray_is_imported(tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    ray = f"127.0.0.1:{_free_port()}"
    assert main(["generate", "--n", "2", "--out", str(tmp_path / "d"), "--ray", ray]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nothing listens there (connection refused)" in err, err


def test_the_probe_passes_where_something_listens():
    import socket

    from datagen import raypool

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        raypool.probe(f"127.0.0.1:{s.getsockname()[1]}")  # no error
        raypool.probe("auto")  # nothing to probe: Ray finds the cluster itself
        raypool.probe("local")
