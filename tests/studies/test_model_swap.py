"""Comparing one benchmark method run with two models (studies.shared_autonomy.model_swap)."""

import json

import pytest

from studies.shared_autonomy import model_swap


def _bench_doc(model: str, times: dict[tuple[str, int], float]) -> dict:
    runs = [
        {
            "job": {"cell": c, "seed": s, "method": "rt"},
            "trials": [{"success": True}],
            "means": {"time_s": t, "path_m": 1.0},
        }
        for (c, s), t in times.items()
    ]
    return {"settings": {"model": model}, "runs": runs}


def test_a_model_swap_pairs_each_operator_and_refuses_runs_of_other_units(tmp_path):
    units = [(c, s) for c in ("paper/noisy", "wide/laggy") for s in range(4)]
    a = _bench_doc("m1", {u: 6.0 + u[1] for u in units})
    b = _bench_doc("m2", {u: 5.5 + u[1] for u in units})  # every operator 0.5 s faster
    fa, fb, out = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "o.json"
    fa.write_text(json.dumps(a))
    fb.write_text(json.dumps(b))
    assert model_swap.main(["--a", str(fa), "--b", str(fb), "--out", str(out)]) == 0
    got = json.loads(out.read_text())
    assert got["overall"]["time_s"]["diff"] == pytest.approx(-0.5)
    assert got["overall"]["time_s"]["n_units"] == 8 and got["b"]["model"] == "m2"
    assert got["cells"]["wide/laggy"]["time_s"]["diff"] == pytest.approx(-0.5)
    fb.write_text(json.dumps(_bench_doc("m2", {u: 5.0 for u in units[:-1]})))  # one unit short
    assert model_swap.main(["--a", str(fa), "--b", str(fb), "--out", str(out)]) == 2
    assert model_swap.main(["--a", str(fa), "--b", str(fa), "--method", "teleop",
                            "--out", str(out)]) == 2  # fmt: skip
