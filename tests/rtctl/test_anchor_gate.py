"""The anchor's learned gate (rtctl.anchor_gate): its features, the gain per path, the file
round trip, the fit on the blend's own ADE, and what it refuses."""

import json

import numpy as np
import pytest

from rtctl import ConfigError
from rtctl.anchor import METADATA_KEY, PhysicsAnchor, constant_velocity, regimes
from rtctl.anchor_gate import FEATURES, AnchorGate, history_features, path_features
from rtctl.models import shipped_path
from rtctl.predictor import Predictor
from tests.rtctl.test_anchor import _history, press, states

SHIPPED = str(shipped_path("rt-operators"))
N = len(FEATURES)


def gate(weights=None, bias=0.0) -> AnchorGate:
    w = np.zeros(N) if weights is None else weights
    return AnchorGate(tuple(np.zeros(N)), tuple(np.ones(N)), tuple(w), bias)


def test_history_features_count_changes_and_frames_since_the_last():
    held = states(np.tile(press(1, 0, 0), (8, 1)))
    changed = states(np.array([press(0, 0, 0)] * 5 + [press(1, 0, 0)] * 3))
    padded = states(np.array([press(0, 1, 0)] * 3 + [press(1, 0, 0)] * 5), pad=3)
    s = np.stack([held, changed, padded])
    f = history_features(s, regimes(s))
    col = {n: f[:, i] for i, n in enumerate(FEATURES[:12])}
    assert col["steady"].tolist() == [1, 0, 1] and col["changing"].tolist() == [0, 1, 0]
    assert col["changes"].tolist() == [0, 1, 0]  # the padded rows' input is never counted
    assert col["frames_since_change"].tolist() == [7, 2, 7]
    assert col["no_change"].tolist() == [1, 0, 1]
    assert np.allclose(col["heading_agreement"], 1.0) and np.allclose(col["speed"], 0.1)


def test_path_features_of_constant_velocity_itself_are_zero_gap_same_end():
    o, v = np.array([[0.4, 0.0, 0.3]]), np.array([[0.1, 0.0, 0.0]])
    cv = constant_velocity(o, v, 30)[:, None]  # a graph that decodes further than the horizon
    turn = cv.copy()
    turn[..., 1] += np.linspace(0.0, 0.05, 30)
    f = path_features(np.concatenate([cv, turn], 1), o, v)
    assert f.shape == (1, 2, 5)
    gap, sq, cos, excess, ratio = f[0, 0]
    assert gap == pytest.approx(0.0, abs=1e-12) and cos == pytest.approx(1.0)
    assert excess == pytest.approx(0.0, abs=1e-12) and ratio == pytest.approx(1.0)
    assert f[0, 1, 0] > 0 and f[0, 1, 2] < 1  # the turn departs, only over the 12 steps
    assert f[0, 1, 0] == pytest.approx(np.mean(np.linspace(0.0, 0.05, 30)[:12]))


def test_the_gate_gives_each_decoded_path_its_own_gain_and_keeps_unknown_rows():
    a = PhysicsAnchor(unknown=1.0, gate=gate(np.eye(N)[FEATURES.index("gap")] * -50.0))
    known = states(np.tile(press(1, 0, 0), (8, 1)))
    unknown = known.copy()
    unknown[:, 12] = 0.0  # the input not known: the regime's gain, not the gate's
    rows = a.rows(np.stack([known, unknown]))
    o, v = rows.origin, rows.velocity
    cv = constant_velocity(o, v, 12)[:, None]
    near, far = cv + 0.001, cv + np.array([0.0, 0.05, 0.0])
    out = rows.apply(np.concatenate([near, far], 1))
    g = (out - cv)[..., 0, 1] / (np.concatenate([near, far], 1) - cv)[..., 0, 1]
    assert 0 < g[0, 1] < g[0, 0] < 1  # the far path is pulled back harder than the near one
    assert np.array_equal(out[1], np.concatenate([near, far], 1)[1])  # unknown: gain 1


def test_a_gate_reads_back_from_the_file_and_a_bad_one_is_refused_by_name(tmp_path):
    import onnx

    from export.anchor_fit import write

    a = PhysicsAnchor(rest=0.1, gate=gate(np.linspace(-1, 1, N), 0.3), fitted_on="test")
    out = write(SHIPPED, a, tmp_path / "gated.onnx")
    assert Predictor(out).anchor == a
    assert "gate" not in json.loads(PhysicsAnchor(rest=0.1).to_json())  # as before gates
    proto = onnx.load(SHIPPED)
    keep = [(m.key, m.value) for m in proto.metadata_props if m.key != METADATA_KEY]
    for bad, match in (
        ({"gate": {**json.loads(a.to_json())["gate"], "weights": [0.0] * 3}}, "weights.*17"),
        ({"gate": {**json.loads(a.to_json())["gate"], "features": ["speed"]}}, "features"),
        ({"gate": {**json.loads(a.to_json())["gate"], "scale": [0.0] * N}}, "scale"),
        ({"gate": {"mean": [0.0] * N}}, "gate"),
    ):
        del proto.metadata_props[:]
        for k, v in [*keep, (METADATA_KEY, json.dumps(bad))]:
            proto.metadata_props.add(key=k, value=v)
        onnx.save(proto, str(tmp_path / "bad.onnx"))
        with pytest.raises(ConfigError, match=rf"bad\.onnx.*{match}"):
            Predictor(tmp_path / "bad.onnx")


def test_the_fitted_gate_lowers_the_blends_ade_and_learns_when_to_follow_the_model():
    """Synthetic windows where the model is right exactly when its path bends (a turn the
    history announced) and constant velocity right otherwise: the fit's ADE ends below both."""
    from export.anchor_fit import fit_blend

    rng = np.random.default_rng(0)
    n = 400
    cv = rng.normal(size=(n, 12, 3)) * 0.01
    bend = rng.random(n) < 0.5
    ml = cv + np.where(bend, 1.0, 0.2)[:, None, None] * rng.normal(size=(n, 12, 3)) * 0.02
    future = np.where(bend[:, None, None], ml, cv)
    x = np.column_stack([np.linalg.norm(ml - cv, axis=-1).mean(-1), rng.normal(size=n)])
    w, b, mean, scale, (start, end) = fit_blend(x, ml, cv, future, np.ones(n))
    ade_cv = np.linalg.norm(future - cv, axis=-1).mean()
    ade_ml = np.linalg.norm(future - ml, axis=-1).mean()
    assert end < min(ade_cv, ade_ml, start)
    assert w[0] > 0  # the bigger the bend, the more of the model


def test_rtctl_anchor_gate_fits_a_gate_that_the_file_runs(tmp_path, capsys):
    from rtctl import data
    from rtctl.cli import main
    from tests.export.opdata_sets import axis_moves, operator_trials

    ops = tmp_path / "ops.npz"
    data.write_npz(ops, axis_moves(operator_trials(), ticks=100))
    out, rep = tmp_path / "gated.onnx", tmp_path / "fit.json"
    argv = ["anchor", SHIPPED, "--data", str(ops), "--split", "all", "--gate", "-o", str(out)]
    assert main([*argv, "--report", str(rep)]) == 0
    record = json.loads(rep.read_text())
    a = Predictor(out).anchor
    assert a.gate is not None and record["anchor"] == json.loads(a.to_json())
    ade = record["gate"]["ade_m"]
    assert ade["gated"] <= ade["start"] and "gate" in capsys.readouterr().out
    assert main(["anchor", SHIPPED, "--gains", "1,1,1,1", "--gate", "-o", str(out)]) == 2
    assert "--gate" in capsys.readouterr().err


def test_weighing_constant_input_leans_the_gate_to_constant_velocity_there(tmp_path, capsys):
    """Axis moves that hold each press: with their constant-input windows weighted more, the
    gated path on them is no further from constant velocity than with weight 1, and 'auto'
    reports every weight it tried and takes the first that keeps every set at or below
    constant velocity on those windows."""
    from rtctl import data
    from rtctl.cli import main
    from tests.export.opdata_sets import axis_moves, operator_trials

    ops = tmp_path / "ops.npz"
    data.write_npz(ops, axis_moves(operator_trials(), ticks=100))
    gaps = {}
    for c in ("1", "30", "auto"):
        out, rep = tmp_path / f"g{c}.onnx", tmp_path / f"fit{c}.json"
        argv = ["anchor", SHIPPED, "--data", f"{ops}:all", "--gate", "--constant-weight", c]
        assert main([*argv, "-o", str(out), "--report", str(rep)]) == 0
        gate = json.loads(rep.read_text())["gate"]
        (row,) = gate["by_data"]
        assert row["constant_windows"] > 0
        gaps[c] = row["gated_ratio_constant"]
        if c == "auto":
            tried = gate["tried"]
            assert [t["constant_weight"] for t in tried] == [1, 2, 3, 5, 10, 20, 30]
            ok = [t for t in tried if t["worst_constant_ratio"] <= 1.0]
            want = ok[0] if ok else min(tried, key=lambda t: t["worst_constant_ratio"])
            assert gate["constant_weight"] == want["constant_weight"]
            assert gate["constant_weight_met"] == bool(ok)
            assert "auto:" in capsys.readouterr().out
    assert gaps["30"] <= gaps["1"] + 1e-9
    # refused: a weight below 1, and a weight without a gate to weigh
    with pytest.raises(SystemExit):
        main(["anchor", SHIPPED, "--data", str(ops), "--constant-weight", "0.5", "-o", "x"])
    assert "expected a number >= 1" in capsys.readouterr().err
    assert main(["anchor", SHIPPED, "--data", str(ops), "--constant-weight", "3", "-o", "x"]) == 2
    assert "give it with --gate" in capsys.readouterr().err


def test_like_with_a_gate_keeps_the_other_graphs_regime_gains_and_fits_the_gate(tmp_path, capsys):
    from rtctl import data
    from rtctl.cli import main
    from tests.export.opdata_sets import axis_moves, operator_trials

    ops = tmp_path / "ops.npz"
    data.write_npz(ops, axis_moves(operator_trials(), ticks=100))
    out, rep = tmp_path / "kept.onnx", tmp_path / "fit.json"
    argv = ["anchor", SHIPPED, "--data", f"{ops}:all", "--gate", "--like", SHIPPED, "-o", str(out)]
    assert main([*argv, "--report", str(rep)]) == 0
    was, now = Predictor(SHIPPED).anchor, Predictor(out).anchor
    for name in ("unknown", "rest", "steady", "changing", "rest_speed"):
        assert getattr(now, name) == getattr(was, name)  # bit for bit
    assert now.gate is not None and now.gate != was.gate  # fitted here, on other data
    assert json.loads(rep.read_text())["gains_kept"]["steady"] == was.steady
    gains_on = was.fitted_on.split("; gate: ")[0].removeprefix("gains: ")
    assert now.fitted_on.startswith(f"gains: {gains_on}; gate: ")
    assert "regime gains kept" in capsys.readouterr().out
    # again, from the kept file: the same anchor (the record of what was fitted does not grow)
    again = tmp_path / "again.onnx"
    assert main([*argv[:-4], "--like", str(out), "-o", str(again)]) == 0
    assert Predictor(again).anchor == now
    # --like alone copies; with --data but no --gate, or with --gains, it is refused
    assert main(["anchor", SHIPPED, "--like", SHIPPED, "--data", str(ops), "-o", str(out)]) == 2
    assert main(["anchor", SHIPPED, "--like", SHIPPED, "--gains", "1,1,1,1", "-o", str(out)]) == 2
    assert "--like copies another graph's anchor" in capsys.readouterr().err


def test_the_shipped_gated_path_lies_between_constant_velocity_and_the_model():
    from rtctl.anchor import IDENTITY

    pos, inputs = _history()
    p = Predictor(SHIPPED)
    assert p.anchor.gate is not None  # the shipped model runs the learned gate
    own = Predictor(SHIPPED, anchor=IDENTITY).predict(pos, inputs, np.zeros((0, 3)))
    got = p.predict(pos, inputs, np.zeros((0, 3)))
    s = p.states(pos, inputs)
    cv = constant_velocity(s[None, -1, :3], s[None, -1, 3:6], p.decode_steps)[0]
    d, e = (own.extended_means[0] - cv).ravel(), (got.extended_means[0] - cv).ravel()
    g = float(d @ e / (d @ d))
    assert 0.0 < g < 1.0 and np.allclose(e, g * d, atol=1e-6)
    again = p.predict(pos, inputs, np.zeros((0, 3))).extended_means
    assert np.array_equal(again, got.extended_means)  # deterministic


def test_the_controllers_law_follows_the_regime_path_unless_it_asks_for_the_gate():
    from rtctl import ControllerConfig
    from rtctl.belief import make_belief
    from rtctl.config import PAPER_CUBES

    goals = np.asarray(PAPER_CUBES)
    for path_gate in (False, True):
        cfg = ControllerConfig(model="rt-operators", goals=PAPER_CUBES, path_gate=path_gate)
        belief = make_belief(cfg, goals)
        anchor = getattr(belief, "inner", belief).predictor.anchor
        assert (anchor.gate is not None) == path_gate
        assert anchor.without_gate() == Predictor(SHIPPED, gate=False).anchor
    assert Predictor(SHIPPED, gate=False).anchor.gate is None
    with pytest.raises(ConfigError, match="path_gate"):
        ControllerConfig(model="rt-operators", goals=PAPER_CUBES, path_gate="yes")
