"""A predictor that reads the operator's input (issue 15, item 2): the input frame is the same at
training and at run time, the exported graph equals PyTorch with it, a model without inputs
widens into one that predicts the same until trained, and training hides a share of inputs."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnx")

from export import checkpoint  # noqa: E402
from export import train as training  # noqa: E402
from export.model import RobotTrajectron, RTConfig  # noqa: E402
from export.onnx import export  # noqa: E402
from export.train import TrainConfig, hide_inputs, train  # noqa: E402
from export.windows import FRAME_DIM, chunk_windows, input_frames, window_goals  # noqa: E402
from rtctl import Controller, ControllerConfig, data  # noqa: E402
from rtctl.errors import PredictorInputError  # noqa: E402
from rtctl.features import decimate, input_frame, input_sequence  # noqa: E402
from rtctl.predictor import Predictor  # noqa: E402
from tests.export.opdata_sets import axis_moves, operator_trials, with_cubes  # noqa: E402


def test_an_input_frame_is_the_commanded_velocity_over_v_max():
    np.testing.assert_allclose(input_frame([1, 0, -1], 0.1, True), [0.7071068, 0, -0.7071068, 1])
    np.testing.assert_allclose(input_frame([0, 0, 0], 0.1, True), [0, 0, 0, 1])
    # a twist keeps its speed as a share of v_max, capped at 1
    np.testing.assert_allclose(input_frame([0.05, 0, 0], 0.1, False), [0.5, 0, 0, 1])
    np.testing.assert_allclose(input_frame([0, 0.3, 0], 0.1, False), [0, 1, 0, 1])
    u = np.random.default_rng(0).normal(0, 0.08, (50, 3))
    u[::7] = 0
    for buttons in (True, False):
        want = np.array([input_frame(r, 0.1, buttons) for r in u])
        np.testing.assert_allclose(input_sequence(u, 0.1, buttons), want, atol=1e-12)


@pytest.mark.parametrize("twist", [False, True], ids=["buttons", "twist"])
def test_the_controller_samples_the_frame_training_sees(twist):
    """The controller's history holds, per sample, the input frame of the input it stepped with:
    what export.windows gives the same recorded input."""
    ctl = Controller(ControllerConfig(mode="teleop", rate_hz=100, history="always"))
    q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    ctl.reset(q)
    rng = np.random.default_rng(1)
    given = []
    for k in range(60):
        if k % 10 == 0:
            u = rng.normal(0, 0.07, 3) if twist else rng.integers(-1, 2, 3)
            if k == 30:
                u = np.zeros(3) if twist else np.zeros(3, dtype=np.int64)
            given.append(np.asarray(u, dtype=float))
        out = ctl.step(q, np.zeros(7), u)
        q = q + out.joint_velocity / 100
    want = input_sequence(np.array(given), ctl.cfg.v_max, buttons=not twist)
    got = ctl.history.inputs()
    np.testing.assert_allclose(got, want[-len(got) :], atol=1e-12)


def _model(cfg: RTConfig, seed: int = 0) -> RobotTrajectron:
    """A model of ``cfg`` with its weights pushed away from the tiny init (real dynamics)."""
    torch.manual_seed(seed)
    model = RobotTrajectron(cfg).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(1.5)
    return model


def _input_model(seed: int = 0) -> RobotTrajectron:
    return _model(RTConfig(K=3, absolute_position=True, user_input=True), seed)


@pytest.fixture(scope="module")
def ops(tmp_path_factory):
    d = tmp_path_factory.mktemp("ops")
    # the table: the end point and two other cubes
    ts = with_cubes(axis_moves(operator_trials()), [[0.1, 0.05, 0.0], [-0.05, 0.12, 0.0]])
    data.write_npz(d / "ops.npz", ts)
    return d, ts


def test_the_exported_graph_reads_the_inputs_as_pytorch_does(ops, tmp_path):
    _, ts = ops
    model = _input_model()
    checkpoint.save(tmp_path / "m.pt", model, "rt", {"record": {"seed": 0, "epoch": 1}})
    export(tmp_path / "m.pt", tmp_path / "m.onnx", horizon=16)
    p = Predictor(tmp_path / "m.onnx")
    assert p.user_input and p.metadata["rtctl.user_input"] == "1"
    w = chunk_windows(ts, present=5)
    assert w.history.shape[-1] == FRAME_DIM and np.all(w.history[:, -1, 12] == 1)
    ref = model.predict(torch.from_numpy(w.history.astype(np.float32)), mode="modes")
    bp = p.decode(p.encode_states(w.history))
    assert np.abs(bp.modes[:, :, :12] - ref["pos"].numpy()).max() <= 1e-5
    # the inputs matter: hidden ones ("unknown") give another prediction
    hidden = w.history.copy()
    hidden[..., 9:13] = np.where(np.isnan(hidden[..., 9:13]), np.nan, 0.0)
    other = p.decode(p.encode_states(hidden)).modes
    assert np.abs(other - bp.modes).max() > 1e-4
    # a 9-channel history is "input unknown"
    np.testing.assert_array_equal(p.decode(p.encode_states(w.history[..., :9])).modes, other)
    # the runtime path (positions and input frames, as the controller's history holds them)
    i = int(w.traj[0])
    pos = decimate(ts.positions(i), ts.frequency_hz)
    u = decimate(input_frames(ts, i), ts.frequency_hz)
    run = p.decode(p.encode(pos[:5], u[:5])).modes[0]
    np.testing.assert_allclose(run, bp.modes[0], atol=1e-6)
    with pytest.raises(PredictorInputError, match=r"inputs have shape \(4, 4\); expected \(5, 4\)"):
        p.encode(pos[:5], u[:4])


def test_a_model_without_inputs_widens_into_one_that_predicts_the_same(ops, tmp_path):
    d, ts = ops
    cfg = TrainConfig(epochs=1, batch_size=16, threads=1, rt=RTConfig(K=2))
    train(d / "ops.npz", tmp_path / "a", cfg, progress=False)
    frozen = TrainConfig(
        epochs=1, batch_size=16, threads=1, lr=0.0, lr_min=0.0, rt=RTConfig(K=2, user_input=True)
    )
    rec = train(
        d / "ops.npz", tmp_path / "b", frozen, progress=False, init=tmp_path / "a" / "model.pt"
    )
    assert any("user_input" in x for x in rec["init"]["widened"])
    a, _ = checkpoint.load(tmp_path / "a" / "model.pt")
    b, _ = checkpoint.load(tmp_path / "b" / "model.pt")
    w = chunk_windows(ts)
    h = torch.from_numpy(w.history.astype(np.float32))
    pa = a.predict(h, mode="modes")["pos"]
    pb = b.predict(h, mode="modes")["pos"]
    assert torch.abs(pa - pb).max() <= 1e-6
    assert b.hist_cell.weight_ih.shape[1] == a.hist_cell.weight_ih.shape[1] + 4


def test_training_hides_the_configured_share_of_inputs():
    rng = np.random.default_rng(0)
    h = rng.normal(size=(4000, 8, 13))
    h[:, :2] = np.nan
    cfg = TrainConfig(rt=RTConfig(user_input=True), input_dropout=0.25)
    out = hide_inputs(h, cfg, np.random.default_rng(1))
    hidden = np.all(np.nan_to_num(out[:, 2:, 9:]) == 0, axis=(1, 2))
    assert 0.22 < hidden.mean() < 0.28
    np.testing.assert_array_equal(out[..., :9], h[..., :9])  # states untouched
    assert np.all(np.isnan(out[:, :2]))  # padding stays padding
    assert hide_inputs(h, TrainConfig(), np.random.default_rng(1)) is h  # no inputs: no draw


def _goal_model(seed: int = 0) -> RobotTrajectron:
    return _model(RTConfig(K=2, absolute_position=True, user_input=True, goal_input=True), seed)


@pytest.mark.slow  # ~4 s: an export
def test_the_exported_graph_reads_the_goal_candidates_as_pytorch_does(ops, tmp_path):
    _, ts = ops
    model = _goal_model()
    checkpoint.save(tmp_path / "g.pt", model, "rt", {"record": {"seed": 0, "epoch": 1}})
    export(tmp_path / "g.pt", tmp_path / "g.onnx", horizon=16)
    p = Predictor(tmp_path / "g.onnx")
    assert p.goal_input and p.metadata["rtctl.goal_input"] == "1"
    w = chunk_windows(ts, present=6)
    assert np.isfinite(w.history[:, -1, 13:16]).all()  # every operator trial has a cube
    ref = model.predict(torch.from_numpy(w.history.astype(np.float32)), mode="modes")["pos"]
    got = p.decode(p.encode_states(w.history, window_goals(w.history))).modes[:, :, :12]
    assert np.abs(got - ref.numpy()).max() <= 1e-5
    # the goals matter, and their order does not
    i = int(w.traj[0])
    pos = decimate(ts.positions(i), ts.frequency_hz)[:6]
    u = decimate(input_frames(ts, i), ts.frequency_hz)[:6]
    cubes = ts.extras["cubes"][i][np.isfinite(ts.extras["cubes"][i][:, 0])]
    a = p.decode(p.encode(pos, u, cubes)).modes[0]
    np.testing.assert_allclose(a, got[0], atol=1e-5)
    b = p.decode(p.encode(pos, u, cubes[::-1])).modes[0]
    np.testing.assert_allclose(a, b, atol=1e-5)
    # the model's own goal posterior: over the given cubes, as torch's goal scores say
    enc = p.encode(pos, u, cubes)
    assert enc.goal_probs is not None and enc.goal_probs.shape == (1, len(cubes))
    np.testing.assert_allclose(enc.goal_probs.sum(), 1.0, atol=1e-6)
    from export.model import goal_features, standardise

    x = torch.from_numpy(w.history[:1].astype(np.float32))
    logits: list = []
    with torch.no_grad():
        x_st, mask, _, _ = standardise(x, model.cfg)
        model.encode(x_st, mask, goal_features(x, model.cfg), logits)
    want = torch.softmax(logits[0], -1)[0, : len(cubes)].numpy()
    np.testing.assert_allclose(enc.goal_probs[0], want, atol=1e-5)
    none = p.decode(p.encode(pos, u, None)).modes[0]
    moved = p.decode(p.encode(pos, u, cubes + [0.2, -0.1, 0.0])).modes[0]
    assert np.abs(none - a).max() > 1e-4 and np.abs(moved - a).max() > 1e-4
    # no candidates in torch (an MMC window) equals no candidates in the graph
    h = w.history[:1].copy()
    h[..., 13:] = np.nan
    ref0 = model.predict(torch.from_numpy(h.astype(np.float32)), mode="modes")["pos"].numpy()
    np.testing.assert_allclose(none, ref0[0], atol=1e-5)


def test_a_model_grows_a_goal_encoder_that_starts_at_zero(ops, tmp_path):
    d, ts = ops
    base = RTConfig(K=2, absolute_position=True)
    train(
        d / "ops.npz",
        tmp_path / "a",
        TrainConfig(epochs=1, batch_size=16, threads=1, rt=base),
        progress=False,
    )
    grown = RTConfig(K=2, absolute_position=True, user_input=True, goal_input=True)
    frozen = TrainConfig(epochs=1, batch_size=16, threads=1, lr=0.0, lr_min=0.0, rt=grown)
    rec = train(
        d / "ops.npz", tmp_path / "b", frozen, progress=False, init=tmp_path / "a" / "model.pt"
    )
    assert len(rec["init"]["widened"]) == 2
    a, _ = checkpoint.load(tmp_path / "a" / "model.pt")
    b, _ = checkpoint.load(tmp_path / "b" / "model.pt")
    h = torch.from_numpy(chunk_windows(ts).history.astype(np.float32))
    assert (
        torch.abs(a.predict(h, mode="modes")["pos"] - b.predict(h, mode="modes")["pos"]).max()
        <= 1e-6
    )


def test_training_hides_the_configured_share_of_goals():
    h = np.random.default_rng(0).normal(size=(4000, 8, 37))
    cfg = TrainConfig(rt=RTConfig(goal_input=True), goal_dropout=0.3)
    out = hide_inputs(h, cfg, np.random.default_rng(1))
    hidden = np.isnan(out[:, -1, 13:]).all(-1)
    assert 0.27 < hidden.mean() < 0.33
    np.testing.assert_array_equal(out[..., :13], h[..., :13])


def test_the_goal_label_follows_a_switch_and_trains_the_goal_scores(ops, tmp_path):
    d, ts = ops
    from export.windows import GOAL_LABEL, goal_labels

    ts2 = data.TrajectorySet(ts.ee, ts.offsets, ts.target, ts.frequency_hz, dict(ts.extras))
    n = len(ts2)
    ts2.extras["goal_index"] = np.zeros(n, np.int64)
    ts2.extras["switch_goal"] = np.full(n, 2, np.int64)
    ts2.extras["switch_tick"] = np.where(np.arange(n) % 2 == 0, 30, -1).astype(np.int64)
    lab = goal_labels(ts2, 0)
    assert (lab[:30] == 0).all() and (lab[30:] == 2).all()
    assert (goal_labels(ts2, 1) == 0).all()
    assert (goal_labels(ts, 0) == -1).all()  # no goal fields: unknown
    w = chunk_windows(ts2)
    assert set(np.unique(w.history[:, -1, GOAL_LABEL])) <= {0.0, 2.0}
    data.write_npz(tmp_path / "g.npz", ts2)
    grown = RTConfig(K=1, absolute_position=True, user_input=True, goal_input=True)
    cfg = training.apply_overrides(
        TrainConfig(epochs=3, batch_size=16, threads=1, rt=grown), ["loss.goal_ce=1.0"]
    )
    rec = train(tmp_path / "g.npz", tmp_path / "run", cfg, progress=False)
    ce = [e["train"]["goal_ce"] for e in rec["epochs"]]
    assert ce[-1] < ce[0]  # the scores learn which cube the motion heads for
