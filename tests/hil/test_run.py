"""The lockstep HIL run: whole trials over the virtual CAN bus, reproducible for a seed."""

import pytest

pytest.importorskip("pybullet")
pytest.importorskip("can")

from hil.run import run  # noqa: E402


@pytest.mark.parametrize("mode", ["teleop", "maxent"])
def test_a_lockstep_round_reaches_every_cube(mode):
    res = run(mode=mode, rounds=1, seed=3, progress=False)
    s = res["summary"]
    assert s["trials"] == 4 and s["success"] == 4
    assert res["robot"]["rejected"] == 0 and res["driver"]["rejected"] == 0
    assert 1.0 < s["path_over_straight"] < 2.5


def test_same_seed_same_run():
    a = run(mode="teleop", rounds=1, seed=4, progress=False)
    b = run(mode="teleop", rounds=1, seed=4, progress=False)
    assert a["trials"] == b["trials"]
    assert a["robot"] == b["robot"]
