"""ONNX export: parity with PyTorch and with onnx's reference runtime, metadata, bad input."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")
onnx = pytest.importorskip("onnx")

from export import checkpoint  # noqa: E402
from export.model import RobotTrajectron, RTConfig  # noqa: E402
from export.onnx import export  # noqa: E402
from rtctl.errors import ConfigError  # noqa: E402
from rtctl.features import history_states  # noqa: E402
from rtctl.predictor import Predictor  # noqa: E402


def make_checkpoint(path, absolute=False, seed=0):
    torch.manual_seed(seed)
    model = RobotTrajectron(RTConfig(absolute_position=absolute)).eval()
    # push the weights away from the tiny init so the parity check sees real dynamics
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(1.5)
    checkpoint.save(path, model, "rt", {"record": {"seed": seed, "epoch": 1}})
    return model


def histories(rng, B, n):
    """Random-walk position histories (B, n, 3) [m] of plausible reaching speed."""
    start = rng.uniform((0.3, -0.2, 0.3), (0.6, 0.2, 0.6), (B, 1, 3))
    return start + np.cumsum(rng.normal(0, 0.01, (B, n, 3)) + [0.005, 0.0, -0.01], 1)


@pytest.fixture(scope="module", params=[False, True], ids=["relative", "absolute"])
def exported(request, tmp_path_factory):
    d = tmp_path_factory.mktemp("onnx")
    model = make_checkpoint(d / "m.pt", absolute=request.param)
    export(d / "m.pt", d / "m.onnx", horizon=16)
    return model, d / "m.onnx"


@pytest.mark.parametrize("B", [1, 7])
def test_onnxruntime_matches_pytorch_for_every_history_length(exported, B):
    model, path = exported
    p = Predictor(path)
    rng = np.random.default_rng(B)
    for n in range(3, 9):
        h = histories(rng, B, n)
        states = np.stack([history_states(h[b]) for b in range(B)])
        x = torch.from_numpy(states).float()
        ref = model.predict(x, mode="modes")
        bp = p.predict_batch(h, np.full(B, n))
        assert np.abs(bp.mode_probs - ref["prob"].numpy()).max() <= 1e-5
        assert np.abs(bp.modes - ref["pos"].numpy()).max() <= 1e-5
        Sv = ref["L"] @ ref["L"].transpose(-1, -2)
        Sp = (0.1**2) * torch.cumsum(Sv, 2).numpy() / 15.0**2
        # float32 rounding relative to each covariance's size (its trace)
        tr = np.trace(Sp, axis1=-2, axis2=-1)[..., None, None]
        assert (np.abs(bp.position_covs - Sp) <= 1e-4 * tr + 1e-12).all()
        ml = model.predict(x, mode="ml")["pos"][:, 0].numpy()
        assert np.abs(bp.most_likely - ml).max() <= 1e-5
        # the sampler half, fed the same one-hots and noise as torch's decoder
        enc = p.encode_states(states)
        idx = rng.integers(0, 25, (B, 4))
        eps = rng.standard_normal((B, 4, 16, 3)).astype(np.float32)
        (pos,) = p._smp.run(
            None,
            {
                "h_x": enc.h_x,
                "present": enc.present,
                "origin": enc.origin,
                "sample_z": np.eye(25, dtype=np.float32)[idx],
                "eps": eps,
            },
        )
        with torch.no_grad():
            from export.model import standardise

            x_st, mask, present, p0 = standardise(x, model.cfg)
            hx = model.encode(x_st, mask)
            out = model.decode(
                hx, torch.eye(25)[torch.from_numpy(idx)], present, torch.from_numpy(eps), 16
            )
            want = model.positions(out["a"], p0).numpy()
        # the 12 steps the predictor returns (noise fed back amplifies rounding later on)
        assert np.abs(pos[:, :, :12] - want[:, :, :12]).max() <= 1e-5


def test_graph_passes_the_checker_and_matches_the_reference_evaluator(exported):
    from onnx.reference import ReferenceEvaluator

    model, path = exported
    proto = onnx.load(str(path))
    onnx.checker.check_model(proto, full_check=True)
    rng = np.random.default_rng(0)
    h = histories(rng, 2, 10)
    states = np.stack([history_states(h[b, -k:]) for b, k in zip(range(2), (5, 10), strict=True)])
    feeds = {
        "history": np.nan_to_num(states).astype(np.float32),
        "mask": np.isfinite(states[..., 0]).astype(np.float32),
        "z": np.tile(np.eye(25, dtype=np.float32)[None, :3], (2, 1, 1)),
        "sample_z": np.tile(np.eye(25, dtype=np.float32)[None, 3:5], (2, 1, 1)),
        "eps": rng.standard_normal((2, 2, 16, 3)).astype(np.float32),
    }
    Hd = model.cfg.dec_hidden
    feeds |= {  # the chunked decoder's parts are independent inputs of the whole graph
        "start_z": feeds["z"],
        "chunk_h": rng.uniform(-1, 1, (6, Hd)).astype(np.float32),
        "chunk_c": rng.standard_normal((6, 4 * Hd)).astype(np.float32),
        "heads_hs": rng.uniform(-1, 1, (2, 3, 16, Hd)).astype(np.float32),
    }
    E = model.cfg.enc_hidden  # the cell parts' inputs likewise
    D = next(i for i in proto.graph.input if i.name == "cell_x").type.tensor_type.shape.dim[1]
    feeds |= {
        "cells_history": feeds["history"],
        "cells_mask": feeds["mask"],
        "cell_x": rng.standard_normal((2, D.dim_value)).astype(np.float32),
        "cell_h": rng.uniform(-1, 1, (2, E)).astype(np.float32),
        "cell_c": rng.standard_normal((2, E)).astype(np.float32),
        "cells_h": rng.uniform(-1, 1, (2, E)).astype(np.float32),
        "step_h": feeds["chunk_h"],
        "step_c": feeds["chunk_c"],
    }
    import onnxruntime as ort

    names = [o.name for o in proto.graph.output]
    got = dict(zip(names, ort.InferenceSession(str(path)).run(None, feeds), strict=True))
    ref = dict(zip(names, ReferenceEvaluator(proto).run(None, feeds), strict=True))
    for k in names:
        assert np.abs(got[k] - ref[k]).max() <= 1e-5, k


def test_metadata_names_units_shapes_and_origin(exported):
    _, path = exported
    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    assert meta["rtctl.model_kind"] == "rtctl.rt-predictor"
    assert meta["rtctl.dt_s"] == "0.1" and meta["rtctl.history"] == "8"
    assert meta["rtctl.train_horizon"] == "12" and meta["rtctl.decode_steps"] == "16"
    assert meta["rtctl.decode_chunk"] == "10" and meta["rtctl.graph_version"] == "2"
    assert meta["rtctl.cells"] == "1"
    assert meta["rtctl.K"] == "25" and "m/s" in meta["rtctl.units"]
    assert len(meta["rtctl.checkpoint_sha256"]) == 64
    assert '"epoch": 1' in meta["rtctl.training_record"]


def test_bad_checkpoints_give_one_line_errors_and_no_output(tmp_path):
    (tmp_path / "junk.pt").write_text("hello")
    make_checkpoint(tmp_path / "ok.pt")
    (tmp_path / "trunc.pt").write_bytes((tmp_path / "ok.pt").read_bytes()[:5000])
    blob = torch.load(tmp_path / "ok.pt", weights_only=False)
    blob["version"] = 7
    torch.save(blob, tmp_path / "v7.pt")
    for name, msg in (
        ("junk.pt", "not a PyTorch checkpoint"),
        ("trunc.pt", "not a PyTorch checkpoint"),
        ("v7.pt", "version 7"),
        ("missing.pt", "no such"),
    ):
        with pytest.raises(ConfigError, match=msg) as e:
            export(tmp_path / name, tmp_path / "out.onnx")
        assert "\n" not in str(e.value)
        assert not (tmp_path / "out.onnx").exists()
        assert not list(tmp_path.glob(".out.onnx*"))


def test_lstm_checkpoints_are_refused(tmp_path):
    from export.model import ResidualLSTM

    checkpoint.save(tmp_path / "l.pt", ResidualLSTM(), "lstm", {})
    with pytest.raises(ConfigError, match="only 'rt' models export"):
        export(tmp_path / "l.pt", tmp_path / "l.onnx")


def test_evaluate_gives_the_same_numbers_for_the_pt_and_the_onnx(exported):
    from export.evaluate import onnx_metrics, predictor_metrics
    from export.windows import Windows

    model, path = exported
    rng = np.random.default_rng(11)
    B = 64
    h = histories(rng, B, 20)
    states = np.stack([history_states(h[b, :8]) for b in range(B)])
    w = Windows(states, np.full(B, 8), h[:, 8:20], np.arange(B))
    a = predictor_metrics(model, "rt", w)
    b = onnx_metrics(path, w)
    for key in ("most_likely", "best_of_25_modes"):
        assert a[key] == pytest.approx(b[key], abs=0.011), key
    # float32 (torch) vs float64 (numpy) Mahalanobis terms; trained models agree to 1e-3 nats
    assert a["nll_nats_per_step"] == pytest.approx(b["nll_nats_per_step"], rel=5e-3)
