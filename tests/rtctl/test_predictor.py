"""rtctl.Predictor: the contract others build on (shapes, units, errors, seeding)."""

import subprocess
import sys

import numpy as np
import pytest

from rtctl import ConfigError, PredictorInputError
from rtctl.predictor import Predictor


@pytest.fixture(scope="module")
def pred(rt_onnx):
    return Predictor(rt_onnx)


def reach(n=12, start=(0.3, 0.0, 0.5), step=(0.01, 0.004, -0.012)):
    return np.asarray(start) + np.arange(n)[:, None] * np.asarray(step)


def test_shapes_and_units(pred):
    out = pred.predict(reach())
    K, H = pred.K, pred.horizon
    assert (pred.dt, pred.history, H) == (0.1, 8, 12)
    assert out.most_likely.shape == (H, 3)
    assert out.modes.shape == (K, H, 3) and out.mode_probs.shape == (K,)
    assert out.position_covs.shape == (K, H, 3, 3)
    assert abs(out.mode_probs.sum() - 1) < 1e-5
    assert np.allclose(out.origin, reach()[-1], atol=1e-6)
    # covariances are symmetric positive definite and grow along the horizon
    assert np.all(np.linalg.eigvalsh(out.position_covs) > 0)
    tr = np.trace(out.position_covs, axis1=-2, axis2=-1)
    assert np.all(np.diff(tr, axis=1) > 0)
    assert np.array_equal(out.most_likely, out.modes[np.argmax(out.mode_probs)])


def test_longer_history_uses_the_last_ten_positions(pred):
    long = np.concatenate((np.random.default_rng(0).normal(size=(30, 3)), reach(10)))
    a, b = pred.predict(long), pred.predict(reach(10))
    assert np.array_equal(a.modes, b.modes)


def test_batch_equals_single_calls(pred):
    rng = np.random.default_rng(3)
    hs = np.stack([reach(12, step=rng.normal(0, 0.01, 3)) for _ in range(5)])
    lengths = np.array([3, 5, 8, 10, 12])
    bp = pred.predict_batch(hs, lengths)
    for i, n in enumerate(lengths):
        single = pred.predict(hs[i, :n])
        assert np.abs(bp[i].modes - single.modes).max() < 1e-6
        assert np.abs(bp.most_likely[i] - single.most_likely).max() < 1e-6


def test_ml_only_decode_matches_the_all_modes_decode(pred):
    enc = pred.encode(reach())
    ml, full = pred.decode(enc, "ml")[0], pred.decode(enc, "all")[0]
    assert ml.modes.shape == (1, 12, 3)
    assert np.abs(ml.most_likely - full.most_likely).max() < 1e-6


@pytest.mark.parametrize("parts", [2, 3, 4, 9])
def test_decode_job_equals_the_one_call_decode(pred, parts):
    rng = np.random.default_rng(parts)
    hs = np.stack([reach(10, step=rng.normal(0, 0.01, 3)) for _ in range(7)])
    enc = pred.encode_states(np.stack([pred.states(h) for h in hs]))
    one = pred.decode(enc, "all")
    job = pred.decode_job(enc, "all", parts)
    calls = 1
    while (out := job.advance()) is None:
        calls += 1
    chunks = -(-(pred.decode_steps - 1) // pred.decode_chunk)
    assert calls == job.parts == min(parts, chunks + 1)
    for name in ("positions", "velocity_mean", "velocity_chol", "position_cov"):
        a, b = one._arrays[name], out._arrays[name]
        assert a.shape == b.shape and np.abs(a - b).max() <= 1e-6 * max(1.0, np.abs(a).max())
    with pytest.raises(PredictorInputError, match="finished"):
        job.advance()
    with pytest.raises(PredictorInputError, match="parts=1"):
        pred.decode_job(enc, "ml", 1)


def test_samples_are_seeded_and_spread(pred):
    out = pred.predict(reach())
    a = out.sample(20, np.random.default_rng(5))
    b = out.sample(20, np.random.default_rng(5))
    c = out.sample(20, np.random.default_rng(6))
    assert a.shape == (20, 12, 3) and np.array_equal(a, b) and not np.array_equal(a, c)
    assert a[:, -1].std(0).max() > 1e-4  # the samples differ from each other


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((2, 3)), "at least 3"),
        (np.zeros((5, 2)), r"expected \(N, 3\)"),
        (np.zeros(9), r"expected \(N, 3\)"),
        (np.array([[0, 0, 0], [0, np.nan, 0], [0, 0, 0.0]]), "row 1 is not finite"),
    ],
)
def test_bad_histories_raise_named_errors(pred, bad, match):
    with pytest.raises(PredictorInputError, match=match):
        pred.predict(bad)


def test_bad_model_files(tmp_path, rt_onnx):
    with pytest.raises(ConfigError, match="no such file"):
        Predictor(tmp_path / "nope.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"\x00\x01garbage" * 100)
    with pytest.raises(ConfigError, match="not an ONNX model"):
        Predictor(tmp_path / "junk.onnx")
    import onnx

    proto = onnx.load(str(rt_onnx))
    for p in proto.metadata_props:
        if p.key == "rtctl.graph_version":
            p.value = "99"
    onnx.save(proto, str(tmp_path / "v99.onnx"))
    with pytest.raises(ConfigError, match="graph_version='99'"):
        Predictor(tmp_path / "v99.onnx")
    del proto.metadata_props[:]
    onnx.save(proto, str(tmp_path / "plain.onnx"))
    with pytest.raises(ConfigError, match="model_kind=None"):
        Predictor(tmp_path / "plain.onnx")


@pytest.mark.parametrize(
    "key, value", [("rtctl.history", "10"), ("rtctl.train_horizon", "20"), ("rtctl.dt_s", "0.05")]
)
def test_a_model_that_contradicts_the_model_facts_is_refused(tmp_path, rt_onnx, key, value):
    import onnx

    proto = onnx.load(str(rt_onnx))
    for p in proto.metadata_props:
        if p.key == key:
            p.value = value
    onnx.save(proto, str(tmp_path / "odd.onnx"))
    with pytest.raises(ConfigError, match=rf"metadata {key}=.*model facts") as e:
        Predictor(tmp_path / "odd.onnx")
    assert "\n" not in str(e.value)


def test_predicts_without_torch_pybullet_or_the_training_packages(rt_onnx):
    """The deploy path in a process where torch, pybullet, export and hil cannot be imported."""
    code = f"""
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('torch', 'pybullet', 'export', 'hil'):
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
import numpy as np
from rtctl import Predictor
p = Predictor({str(rt_onnx)!r})
out = p.predict(np.cumsum(np.full((10, 3), 0.01), 0))
assert out.most_likely.shape == (12, 3) and np.isfinite(out.most_likely).all()
print('ok')
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and "ok" in r.stdout, r.stderr


def _altered(rt_onnx, tmp_path, key, value):
    """A copy of the exported graph whose metadata ``key`` says ``value`` (None: removed)."""
    import onnx

    proto = onnx.load(str(rt_onnx))
    meta = {p.key: p.value for p in proto.metadata_props}
    if callable(value):
        value = value(meta[key])
    del proto.metadata_props[:]
    for k, v in meta.items():
        if k != key:
            proto.metadata_props.add(key=k, value=v)
    if value is not None:
        proto.metadata_props.add(key=key, value=value)
    path = tmp_path / "altered.onnx"
    onnx.save(proto, str(path))
    return path, value


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("rtctl.dt_s", "nan", "model facts say 0.1"),
        ("rtctl.dt_s", "0.1s", r"expected the model step 0.1 \[s\]"),
        ("rtctl.K", lambda v: str(int(v) + 1), "the graph's 'prior_probs' has"),
        ("rtctl.K", "0", "expected >= 1"),
        ("rtctl.decode_steps", lambda v: str(int(v) + 10), "the graph's 'eps' has"),
        ("rtctl.decode_steps", "5", "expected >= 12"),
        ("rtctl.decode_steps", "1.5", "expected an integer >= 12"),
        ("rtctl.decode_chunk", lambda v: str(int(v) + 1), "the graph's chunk part decodes"),
        ("rtctl.decode_chunk", "0", "expected >= 1"),
        ("rtctl.history", "eight", "expected 8 frames"),
        ("rtctl.decode_chunk", None, "is missing"),
        ("rtctl.model_config", "{", "expected a JSON object"),
    ],
)
def test_metadata_that_contradicts_the_graph_or_the_facts_is_a_config_error(
    tmp_path, rt_onnx, key, value, match
):
    """A NaN dt used to be accepted (and changed the belief); a K, decode_steps or
    decode_chunk the graph does not have gave raw onnxruntime/numpy exceptions."""
    path, value = _altered(rt_onnx, tmp_path, key, value)
    with pytest.raises(ConfigError, match=match) as e:
        Predictor(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: metadata {key}") and "\n" not in msg
    if value is not None:
        assert f"{key}={value!r}" in msg or f"{key}={value}" in msg


def test_load_model_checks_a_file_without_building_sessions(rt_onnx, tmp_path):
    from rtctl.predictor import load_model

    proto, facts = load_model(rt_onnx)
    assert facts["dt_s"] == 0.1 and facts["history"] == 8 and facts["K"] >= 1
    path, _ = _altered(rt_onnx, tmp_path, "rtctl.dt_s", "nan")
    with pytest.raises(ConfigError, match="rtctl.dt_s=nan"):
        load_model(path)
