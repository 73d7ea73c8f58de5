import numpy as np
import pytest

from rtctl.limits import PANDA, Q_READY


def test_fci_values():
    j = PANDA.joint
    assert j.q_max[3] == pytest.approx(-0.0698) and j.q_min[5] == pytest.approx(-0.0175)
    assert np.all(j.q_min < j.q_max)
    assert j.within_position(Q_READY)
    assert not j.within_position(Q_READY + np.array([0, 0, 0, 3.0, 0, 0, 0]))


def test_libfranka_margin_rule_matches_published_figures():
    # libfranka rate_limiting.h: 2.129, 2.151, 2.144, 2.136, 2.564, 2.549, 2.549 rad/s;
    # 1.660 m/s translation, 2.424 rad/s rotation, 2.144 rad/s elbow.
    m = PANDA.with_margin()
    np.testing.assert_allclose(
        m.joint.dq_max, [2.129, 2.151, 2.144, 2.136, 2.564, 2.549, 2.549], atol=6e-4
    )
    assert m.cartesian.v_trans == pytest.approx(1.660, abs=6e-4)
    assert m.cartesian.v_rot == pytest.approx(2.424, abs=6e-4)
    assert m.cartesian.v_elbow == pytest.approx(2.144, abs=6e-4)
    assert np.all(m.joint.dq_max < PANDA.joint.dq_max)
    assert m.with_margin() is m


def test_limits_are_read_only():
    with pytest.raises(ValueError):
        PANDA.joint.dq_max[0] = 10.0
