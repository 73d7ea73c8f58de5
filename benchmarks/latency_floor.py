"""What this machine allows: latency floors under the predictor and step() targets.

    python -m benchmarks.latency_floor --out results/latency/latency_floor.json

The latency targets of the predictor (most likely + goals p99 <= 0.3 ms) and of
``Controller.step()`` (plain step p99 <= 100 us) are tail targets. This benchmark measures
what the machine itself does to a tail, with no rtctl code in the loop:

* ``fixed_work``: the same small-numpy workload (``--work-calls`` calls on 7-vectors and
  6x7 matrices, like a plain step's arithmetic) repeated ``--reps`` times, once back to back
  and once paced at 250 Hz with a 500 us spin before each deadline (as ``hil.run --realtime``).
  The work never changes, so its p99 / p50 is the machine's jitter.
* ``ort_call``: onnxruntime's cost for a one-node graph (``Identity`` on 128 floats, 1 thread,
  no spinning: the per-``run`` floor) and for a chain of 100 ``Add`` nodes on 128 floats
  (the per-node floor, from the slope).
* ``matvec``: one (128 x 512) float32 matrix-vector product in numpy (the RT decoder does 29 of
  them in sequence per prediction, one per step, each depending on the last), and the
  (25 x 128) @ (128 x 512) product a 25-mode decode step needs.

From these: the least a 30-step decode can cost (29 steps x (one matvec + 10 nodes)), and the
p99 a plain step of the measured median would have with the machine's jitter ratio.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks._machine import machine, save_json


def _pct(a: np.ndarray) -> dict:
    return {
        "p50_us": round(float(np.percentile(a, 50)), 2),
        "p99_us": round(float(np.percentile(a, 99)), 2),
        "p99.9_us": round(float(np.percentile(a, 99.9)), 2),
        "max_us": round(float(a.max()), 2),
        "p99_over_p50": round(float(np.percentile(a, 99) / np.percentile(a, 50)), 3),
    }


def _work(calls: int):
    rng = np.random.default_rng(0)
    J = rng.standard_normal((6, 7))
    q = rng.standard_normal(7)
    lo, hi = -np.ones(7), np.ones(7)

    def work() -> float:
        x = q
        for _ in range(calls // 7):  # seven numpy calls per round
            y = J @ x
            x = np.minimum(np.maximum(x + 0.001 * (J.T @ y), lo), hi)
        return float(x[0])

    return work


def fixed_work(calls: int, reps: int, paced_hz: float | None, spin_us: float = 500.0) -> dict:
    work = _work(calls)
    for _ in range(200):
        work()
    out = np.empty(reps)
    pc = time.perf_counter
    period = 1.0 / paced_hz if paced_hz else 0.0
    t_next = time.monotonic()
    for i in range(reps):
        if paced_hz:
            t_next += period
            gap = t_next - time.monotonic()
            if gap > spin_us * 1e-6:
                time.sleep(gap - spin_us * 1e-6)
            while time.monotonic() < t_next:
                pass
        t0 = pc()
        work()
        out[i] = (pc() - t0) * 1e6
    return {"calls": calls, "reps": reps, "paced_hz": paced_hz, **_pct(out)}


def _session(n_add: int):
    import onnxruntime as ort
    from onnx import TensorProto, helper

    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 128])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 128])
    if n_add == 0:
        nodes = [helper.make_node("Identity", ["x"], ["y"])]
    else:
        names = ["x"] + [f"t{i}" for i in range(n_add - 1)] + ["y"]
        nodes = [helper.make_node("Add", [names[i], "x"], [names[i + 1]]) for i in range(n_add)]
    g = helper.make_graph(nodes, "floor", [x], [y])
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    m.ir_version = 8
    so = ort.SessionOptions()
    so.intra_op_num_threads = so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL  # keep the chain
    return ort.InferenceSession(m.SerializeToString(), so, providers=["CPUExecutionProvider"])


def ort_call(reps: int) -> dict:
    x = np.ones((1, 128), np.float32)
    res = {}
    for n in (0, 100):
        s = _session(n)
        for _ in range(500):
            s.run(None, {"x": x})
        ts = np.empty(reps)
        for i in range(reps):
            t0 = time.perf_counter()
            s.run(None, {"x": x})
            ts[i] = (time.perf_counter() - t0) * 1e6
        res["identity" if n == 0 else "add_chain_100"] = _pct(ts)
    res["per_node_us"] = round(
        (res["add_chain_100"]["p50_us"] - res["identity"]["p50_us"]) / 100, 3
    )
    return res


def matvec(reps: int, rows: int = 1) -> dict:
    """``rows`` hidden states (128) times the (128 x 512) recurrent matrix, float32."""
    rng = np.random.default_rng(0)
    W = rng.standard_normal((128, 512)).astype(np.float32)
    h = rng.standard_normal((rows, 128)).astype(np.float32)
    if rows == 1:  # (512 x 128) @ (128,), as the earlier figure
        W, h = np.ascontiguousarray(W.T), h[0]
        a, b = W, h
    else:  # (rows x 128) @ (128 x 512)
        a, b = h, W
    for _ in range(500):
        a @ b
    ts = np.empty(reps)
    for i in range(reps):
        t0 = time.perf_counter()
        a @ b
        ts[i] = (time.perf_counter() - t0) * 1e6
    return _pct(ts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--reps", type=int, default=20_000)
    ap.add_argument("--work-calls", type=int, default=80, help="numpy calls per fixed workload")
    ap.add_argument("--out", default="results/latency/latency_floor.json")
    args = ap.parse_args(argv)
    fw = {
        "back_to_back": fixed_work(args.work_calls, args.reps, None),
        "paced_250hz": fixed_work(args.work_calls, args.reps, 250.0),
    }
    oc = ort_call(args.reps)
    mv = matvec(args.reps)
    mm = matvec(args.reps, rows=25)
    decode_floor = 29 * (mv["p50_us"] + 10 * oc["per_node_us"]) + oc["identity"]["p50_us"]
    decode25_floor = 29 * (mm["p50_us"] + 10 * oc["per_node_us"]) + oc["identity"]["p50_us"]
    res = {
        "benchmark": "latency_floor",
        "command": "python -m benchmarks.latency_floor " + " ".join(argv or []),
        "fixed_work": fw,
        "ort_call": oc,
        "matvec_128x512": mv,
        "matmul_25x128x512": mm,
        "derived": {
            "decode_30_steps_floor_us": round(decode_floor, 1),
            "decode_30_steps_25_modes_floor_us": round(decode25_floor, 1),
            "jitter_p99_over_p50_paced": fw["paced_250hz"]["p99_over_p50"],
            "plain_step_p50_needed_for_p99_100us": round(
                100.0 / fw["paced_250hz"]["p99_over_p50"], 1
            ),
        },
        "machine": machine(),
    }
    for k, v in fw.items():
        print(f"fixed work ({args.work_calls} numpy calls) {k}: {v}")
    print(f"onnxruntime: {oc}")
    print(f"matvec 128x512: {mv}")
    print(f"matmul 25x128 @ 128x512: {mm}")
    print(f"derived: {res['derived']}")
    save_json(res, args.out)
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
