"""The prediction figure of ``rtctl evaluate --figure`` (export.figures): axis labels with
units, a title naming the model file and the data set, a legend entry per method; built from a
small seeded random RT model on synthetic windows and read back through matplotlib's objects."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("matplotlib")
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from export import figures as F  # noqa: E402
from export.model import RobotTrajectron, RTConfig  # noqa: E402
from export.windows import Windows  # noqa: E402
from rtctl.features import HISTORY, HORIZON, state_sequence  # noqa: E402


def _windows(n: int = 3) -> Windows:
    hist, fut = [], []
    for i in range(n):
        t = np.arange(HISTORY + HORIZON)[:, None] * 0.1
        p = np.array([0.3, -0.2 + 0.1 * i, 0.5]) + t * np.array([0.08, 0.05, -0.1])
        s = state_sequence(p)
        hist.append(s[:HISTORY])
        fut.append(s[HISTORY:, :3])
    return Windows(np.array(hist), np.full(n, HISTORY), np.array(fut), np.arange(n))


@pytest.fixture(scope="module")
def fig():
    torch.manual_seed(0)
    model = RobotTrajectron(RTConfig(K=2)).eval()
    f = F.draw_prediction_figure(
        model, _windows(), [0, 2], n_samples=5, model_name="models/m.pt", data_name="data/x.npz"
    )
    yield f
    plt.close(f)


def test_title_names_model_and_data(fig):
    sup = fig._suptitle.get_text()
    assert "models/m.pt" in sup and "data/x.npz" in sup and "K = 2" in sup


def test_axes_are_labelled_with_units(fig):
    axes = np.array(fig.axes).reshape(3, 2)
    for a in axes[0]:
        assert (a.get_xlabel(), a.get_ylabel()) == ("x [mm]", "y [mm]")
    for a in axes[1]:
        assert (a.get_xlabel(), a.get_ylabel()) == ("x [mm]", "z [mm]")
    for a in axes[2]:
        assert (a.get_xlabel(), a.get_ylabel()) == ("prediction horizon [s]", "position error [mm]")
        t = a.get_lines()[0].get_xdata()
        np.testing.assert_allclose(t, 0.1 * np.arange(1, HORIZON + 1))


def test_positions_are_drawn_in_mm(fig):
    top = fig.axes[0]
    future = [ln for ln in top.get_lines() if ln.get_label() == "true future"][0]
    w = _windows()
    np.testing.assert_allclose(future.get_xdata(), 1000 * w.future[0, :, 0])
    np.testing.assert_allclose(future.get_ydata(), 1000 * w.future[0, :, 1])


def test_legends_name_every_method(fig):
    texts = [t.get_text() for a in fig.axes if a.get_legend() for t in a.get_legend().get_texts()]
    for label in (
        "past (history, 10 Hz)",
        "true future",
        "RT most likely",
        "RT samples (5, seed 0)",
        "RT most likely: 2σ at 0.4 / 0.8 / 1.2 s",
        "constant velocity (baseline)",
        "RT best of 5 samples (least ADE)",
    ):
        assert label in texts
    for a in fig.axes:  # one entry per method, not one per sample or ellipse
        if a.get_legend():
            own = [t.get_text() for t in a.get_legend().get_texts()]
            assert len(own) == len(set(own))


def test_unnamed_model_and_data_say_so(tmp_path):
    torch.manual_seed(0)
    model = RobotTrajectron(RTConfig(K=1, absolute_position=True)).eval()
    title = F.figure_title(model, None, None, 4)
    assert "file not given" in title and "data set not given" in title
    assert "absolute positions" in title
    out = F.prediction_figure(model, _windows(2), [0, 1], tmp_path / "p.png", n_samples=3)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
