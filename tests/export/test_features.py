"""Train-time and run-time features are the same numbers."""

import numpy as np

from export.dataset import sample_windows, sequence_bank
from rtctl.data import TrajectorySet
from rtctl.features import backward_diff, decimate, history_states, state_sequence


def random_set(n=6, seed=0):
    rng = np.random.default_rng(seed)
    lengths = rng.integers(40, 120, n)
    ee = np.zeros((lengths.sum(), 7), np.float32)
    ee[:, :3] = np.cumsum(rng.normal(0, 0.01, (lengths.sum(), 3)), 0)
    off = np.concatenate(([0], np.cumsum(lengths))).astype(np.int64)
    return TrajectorySet(ee, off, np.zeros((n, 3), np.float32), 20)


def test_start_of_sequence_convention():
    p = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.3, 0, 0], [0.6, 0, 0]])
    s = state_sequence(p)
    np.testing.assert_allclose(s[:, 3], [1.0, 1.0, 2.0, 3.0])  # v0 = v1
    np.testing.assert_allclose(s[:, 6], [0.0, 0.0, 10.0, 10.0])  # a0 = a1 = 0
    assert np.all(backward_diff(p[:1]) == 0)


def test_runtime_history_equals_training_window():
    ts = random_set()
    bank = sequence_bank(ts, phases=(0, 1))
    w = sample_windows(bank, np.random.default_rng(3))
    k = 0
    for i in range(len(ts)):
        for phase in (0, 1):
            p10 = decimate(ts.positions(i), 20, phase)
            if p10.shape[0] < 15:
                continue
            s = bank.states[bank.starts[k] : bank.starts[k] + bank.lengths[k]]
            np.testing.assert_allclose(s[:, :3], p10, atol=1e-6)
            # every present index: the runtime buffer holds the last <= 10 positions
            for present in range(3, p10.shape[0] - 11):
                rt = history_states(p10[max(0, present - 10) : present])
                train = np.full((8, 9), np.nan)
                lo = max(0, present - 8)
                train[8 - (present - lo) :] = s[lo:present, :9]
                np.testing.assert_allclose(rt, train, atol=1e-5, equal_nan=True)
            k += 1
    # and the sampled windows themselves are such histories
    for j in range(len(w)):
        n = int(w.n_history[j])
        assert np.all(np.isnan(w.history[j, : 8 - n])) and not np.any(
            np.isnan(w.history[j, 8 - n :, :13])  # no goal candidates in this set: NaN
        )
