"""Real-time process set-up: the collector freeze and the scheduler, reported and undone."""

import gc
import os

import pytest

from rtctl.realtime import prepare_realtime, release_realtime


def test_prepare_realtime_freezes_the_collector_and_reports_the_scheduler():
    try:
        done = prepare_realtime(priority=0)
        assert done == {"gc_freeze": True, "sched_fifo": None}
        assert gc.get_freeze_count() > 0
    finally:
        release_realtime()
    assert gc.get_freeze_count() == 0
    with pytest.raises(ValueError, match="1..99"):
        prepare_realtime(priority=120, freeze_gc=False)


def test_release_restores_the_normal_scheduler():
    done = prepare_realtime(priority=5, freeze_gc=False)
    if not isinstance(done["sched_fifo"], int):
        pytest.skip(f"SCHED_FIFO not permitted here: {done['sched_fifo']}")
    assert os.sched_getscheduler(0) == os.SCHED_FIFO
    release_realtime(done)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
