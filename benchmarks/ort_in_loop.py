"""What one call costs inside a 1 kHz control loop, beside what it costs back to back.

    python -m benchmarks.ort_in_loop --out results/latency/ort_in_loop.json

A teleop ``Controller.step()`` runs paced at ``--rate`` (:func:`benchmarks.bench_step.run`:
sleep, then spin to each deadline, as ``hil.run --realtime``); after every ``--every``-th step
one call of the set below runs, in turn, and is timed alone. The same calls are then timed
back to back (hot). The calls:

* ``nothing``: the timer's own cost;
* ``ort_identity``: onnxruntime ``run()`` of a one-node graph (``Identity`` on 3 floats);
* ``ort_bound_identity``: the same through a pre-bound ``IOBinding``;
* ``gru_step``: the shipped model's ``decoder_step`` part (one GRU step, hidden 128);
* ``gru_step_bound``: the same through a pre-bound ``IOBinding``;
* ``lstm_cell``: its ``encoder_cell`` part (one LSTM cell, hidden 128);
* ``model_states``: :meth:`rtctl.Predictor.states` (numpy, the fine schedule's first unit);
* ``numpy_matvec``: one (1 x 128) @ (128 x 512) float32 product in numpy.

The fine schedule's share of a step cannot cost less than one such call, so a share's
``in_loop`` p50 over the plain step's p50 is the least its step costs over a plain one.
(:mod:`benchmarks.cold_start` times the predictor's whole calls after unpaced steps and after a
sleep; this one times the primitives a per-step share is made of, in the paced loop.)
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from benchmarks._machine import loadavg, machine, save_json


def _calls(model: str) -> dict:
    import onnxruntime as ort
    from onnx import TensorProto, helper

    from rtctl.predictor import Predictor

    p = Predictor(model)
    if not p.cells:
        raise SystemExit(f"{model}: the graph has no per-cell parts (re-export it)")
    _, cell, _, step = p._cells
    E, D = cell.get_inputs()[1].shape[1], cell.get_inputs()[0].shape[1]
    Hd = step.get_inputs()[0].shape[1]
    x, h = np.zeros((1, D), np.float32), np.zeros((1, E), np.float32)
    h0, c0 = np.zeros((1, Hd), np.float32), np.zeros((1, 4 * Hd), np.float32)
    vi = helper.make_tensor_value_info
    g = helper.make_graph(
        [helper.make_node("Identity", ["a"], ["b"])],
        "identity",
        [vi("a", TensorProto.FLOAT, [1, 3])],
        [vi("b", TensorProto.FLOAT, [1, 3])],
    )
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    m.ir_version = 8
    so = ort.SessionOptions()
    so.intra_op_num_threads = so.inter_op_num_threads = 1
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    ident = ort.InferenceSession(m.SerializeToString(), so, providers=["CPUExecutionProvider"])
    a3 = np.zeros((1, 3), np.float32)
    ib = ident.io_binding()
    ib.bind_cpu_input("a", a3)
    ib.bind_output("b")
    sb = step.io_binding()
    sb.bind_cpu_input("step_h", h0)
    sb.bind_cpu_input("step_c", c0)
    sb.bind_output("step_h_next")
    hist, inp = np.cumsum(np.full((10, 3), 0.01), 0) + [0.4, 0.0, 0.3], np.zeros((10, 4))
    W = np.random.default_rng(0).standard_normal((Hd, 4 * Hd)).astype(np.float32)
    return {
        "nothing": lambda: None,
        "ort_identity": lambda: ident.run(None, {"a": a3}),
        "ort_bound_identity": lambda: ident.run_with_iobinding(ib),
        "gru_step": lambda: step.run(None, {"step_h": h0, "step_c": c0}),
        "gru_step_bound": lambda: step.run_with_iobinding(sb),
        "lstm_cell": lambda: cell.run(None, {"cell_x": x, "cell_h": h, "cell_c": h}),
        "model_states": lambda: p.states(hist, inp if p.user_input else None),
        "numpy_matvec": lambda: h0 @ W,
    }


def _pct(a) -> dict:
    a = np.asarray(a)
    return {
        "count": int(a.size),
        "p50_us": round(float(np.percentile(a, 50)), 1),
        "p99_us": round(float(np.percentile(a, 99)), 1),
    }


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument("--model", default="rt-operators", help="a graph with the per-cell parts")
    ap.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz]")
    ap.add_argument("--steps", type=int, default=40000, help="paced steps")
    ap.add_argument("--every", type=int, default=4, help="a timed call after every N-th step")
    ap.add_argument("--hot-reps", type=int, default=3000, help="back-to-back calls per kind")
    ap.add_argument("--out", default="results/latency/ort_in_loop.json")
    args = ap.parse_args(argv)
    from benchmarks.bench_step import run
    from rtctl import Controller, ControllerConfig
    from rtctl.config import PAPER_CUBES

    calls = _calls(args.model)
    names = list(calls)
    ctl = Controller(ControllerConfig(rate_hz=args.rate, mode="teleop", goals=PAPER_CUBES))
    load0 = loadavg()
    timed: dict[str, list[float]] = {n: [] for n in names}

    def call(i: int) -> None:  # after every --every-th step, the next call of the set
        if i % args.every == 0:
            n = names[(i // args.every) % len(names)]
            t = time.perf_counter()
            calls[n]()
            timed[n].append((time.perf_counter() - t) * 1e6)

    us, kind = run(ctl, args.steps, 0, paced=True, after=call)
    called = np.arange(args.steps) % args.every == 0
    plain = us[(kind == "plain") & ~called]  # a step before no timed call
    hot = {}
    for n in names:
        f = calls[n]
        f()
        t = time.perf_counter()
        for _ in range(args.hot_reps):
            f()
        hot[n] = round((time.perf_counter() - t) / args.hot_reps * 1e6, 2)
    p50 = float(np.percentile(plain, 50))
    result = {
        "benchmark": "ort_in_loop",
        "command": "python -m benchmarks.ort_in_loop " + " ".join(argv),
        "rate_hz": args.rate,
        "model": args.model,
        "plain_step": _pct(plain),
        "in_loop": {n: _pct(v) for n, v in timed.items()},
        "back_to_back_us": hot,
        "in_loop_p50_over_plain_p50": {
            n: round(float(np.percentile(v, 50)) / p50, 3) for n, v in timed.items()
        },
        "load_average": {"start": load0, "end": loadavg()},
        "machine": machine(),
    }
    save_json(result, args.out)
    print(f"plain step p50 {p50:.1f} us")
    for n in names:
        v = result["in_loop"][n]
        print(f"{n:20s} in loop p50 {v['p50_us']:7.1f}  p99 {v['p99_us']:7.1f}  hot {hot[n]:6.1f}")
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
