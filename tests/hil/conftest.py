"""Fixtures the HIL tests share."""

import itertools

import pytest

_chan = itertools.count()


@pytest.fixture
def bus_pair():
    """Two handles on a fresh python-can ``virtual`` channel (a node's and another party's)."""
    can = pytest.importorskip("can")
    ch = f"hil-pair-{next(_chan)}"
    a = can.Bus(interface="virtual", channel=ch)
    b = can.Bus(interface="virtual", channel=ch)
    yield a, b
    a.shutdown()
    b.shutdown()
