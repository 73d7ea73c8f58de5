"""``Controller.step()`` latency at 250 Hz, split by what the step did.

    python -m benchmarks.bench_step --model models/rt-traj100k.onnx \
        --checkpoint models/rt-traj100k.pt --steps 100000 --out results/bench_step.json

The controller drives pure kinematics (q += dq * dt) with seeded six-button presses that change
every 0.5 s, reset to home every 8 s. Step kinds, known from the step index (the schedule is by
construction): ``plain``; ``encode`` (history sample + encoder); ``decode`` (one of the
``decode_parts`` steps the decoder's work is spread over); ``goals`` (goal inference, the new
belief takes effect); ``sample`` (a history sample on a non-prediction tick). Reported per kind:
count, p50 / p99 / max [us] of ``StepOutput.compute_us``, and ``prediction_tick`` = all steps that
carry model work. The same loop then runs with the PyTorch model (eager, 1 thread, the whole
decode on one step) in place of onnxruntime; the ratio is of the model work per prediction
(encode + decode + goals steps, each less the plain-step median), p50.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from benchmarks._machine import machine, save_json


class TorchPredictor:
    """The checkpoint run by PyTorch eager behind the :class:`rtctl.Predictor` methods the
    controller calls (``encode``, ``decode``), for the comparison."""

    def __init__(self, onnx_path: str, checkpoint_path: str) -> None:
        import torch

        from export import checkpoint
        from rtctl.predictor import Predictor

        torch.set_num_threads(1)
        self._torch = torch
        self._meta = Predictor(onnx_path)
        self.model, _ = checkpoint.load(checkpoint_path)
        for k in ("dt", "history", "horizon", "decode_steps", "K"):
            setattr(self, k, getattr(self._meta, k))
        self._eye = torch.eye(self.K)

    def encode(self, history):
        from export.model import standardise
        from rtctl.predictor import Encoding

        torch = self._torch
        with torch.no_grad():
            x = torch.from_numpy(self._meta.states(history)[None]).float()
            x_st, mask, present, p0 = standardise(x, self.model.cfg)
            h = self.model.encode(x_st, mask)
            probs = torch.softmax(self.model.prior_logits(h), -1)
        return Encoding(
            probs.numpy(), h.numpy(), present.numpy(), (p0 / self.model.cfg.scale).numpy()
        )

    def decode(self, enc, modes="all"):
        from rtctl.predictor import BatchPrediction

        torch, m = self._torch, self.model
        idx = np.argmax(enc.probs, -1)[:, None] if modes == "ml" else np.arange(self.K)[None]
        with torch.no_grad():
            z = self._eye[torch.from_numpy(idx)]
            o = m.decode(
                torch.from_numpy(enc.h_x),
                z,
                torch.from_numpy(enc.present),
                None,
                horizon=self.decode_steps,
            )
            pos = m.positions(o["a"], torch.from_numpy(enc.origin) * m.cfg.scale)
            L = o["L"] / m.cfg.scale
            cov = m.cfg.dt**2 * torch.cumsum(L @ L.transpose(-1, -2), 2)
        arrays = {"positions": pos.numpy(), "position_cov": cov.numpy(), "mode_index": idx}
        return BatchPrediction(self, enc, arrays)  # type: ignore[arg-type]


def kinds(cfg, steps_since_reset: np.ndarray) -> np.ndarray:
    """The kind of every step from its index since the last reset."""
    spt, pe, parts = cfg.steps_per_tick, cfg.predict_every, cfg.decode_parts
    k = steps_since_reset
    tick = k % spt == 0
    pred_tick = tick & ((k // spt) % pe == 0) & (k >= 2 * spt)  # >= 3 history samples
    out = np.full(len(k), "plain", dtype=object)
    out[tick] = "sample"
    out[pred_tick] = "encode"
    for j in range(1, parts + 1):
        out[np.isin(k - j, k[pred_tick]) & (k >= j)] = "decode"
    out[np.isin(k - parts - 1, k[pred_tick]) & (k >= parts + 1)] = "goals"
    return out


def run(ctl, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    from rtctl.limits import Q_READY
    from rtctl.progress import Progress

    rng = np.random.default_rng(seed)
    q0 = np.array(Q_READY, float)
    us, since = np.empty(steps), np.empty(steps, dtype=np.int64)
    period = round(8 * ctl.cfg.rate_hz)
    bar = Progress(steps, desc=f"step {ctl.cfg.mode}", unit="step")
    for i in range(steps):
        if i % period == 0:
            q, dq = q0.copy(), np.zeros(7)
            ctl.reset(q)
            buttons = np.array([1, 0, -1])
        if i % 125 == 0:
            buttons = np.where(rng.random(3) < 0.7, np.array([1, 0, -1]), rng.integers(-1, 2, 3))
        out = ctl.step(q, dq, buttons)
        dq = out.joint_velocity
        q = q + dq * ctl.dt
        us[i], since[i] = out.compute_us, out.step
        bar.update()
    bar.close()
    return us, since


def summarise(us: np.ndarray, kind: np.ndarray) -> dict:
    res = {}
    masks = {k: kind == k for k in ("plain", "sample", "encode", "decode", "goals")}
    masks["prediction_tick"] = np.isin(kind, ("encode", "decode", "goals"))
    for k, mask in masks.items():
        a = us[mask]
        if a.size:
            res[k] = {
                "count": int(a.size),
                "p50_us": round(float(np.percentile(a, 50)), 1),
                "p99_us": round(float(np.percentile(a, 99)), 1),
                "max_us": round(float(a.max()), 1),
            }
    return res


def model_work(table: dict, parts: int) -> float:
    """p50 model work of one prediction [us]: its steps' medians less the plain step's."""
    plain = table["plain"]["p50_us"]
    return (
        table["encode"]["p50_us"]
        + parts * table["decode"]["p50_us"]
        + table["goals"]["p50_us"]
        - (parts + 2) * plain
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--model", default="models/rt-traj100k.onnx")
    ap.add_argument("--checkpoint", default="models/rt-traj100k.pt")
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--torch-steps", type=int, default=20_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/bench_step.json")
    args = ap.parse_args(argv)

    from rtctl import Controller, ControllerConfig
    from rtctl.config import PAPER_CUBES

    cfg = ControllerConfig(rate_hz=250, mode="rt", model=args.model, goals=PAPER_CUBES)
    ctl = Controller(cfg)
    us, since = run(ctl, args.steps, args.seed)
    ort = summarise(us, kinds(cfg, since))
    modes = {}
    for mode in ("teleop", "maxent"):
        c = Controller(ControllerConfig(rate_hz=250, mode=mode, goals=PAPER_CUBES))
        u2, s2 = run(c, args.steps // 5, args.seed)
        modes[mode] = summarise(u2, kinds(cfg, s2))
    tcfg = replace(cfg, decode_parts=1)
    tctl = Controller(tcfg)
    tctl.belief.predictor = TorchPredictor(args.model, args.checkpoint)  # type: ignore[attr-defined]
    ut, st = run(tctl, args.torch_steps, args.seed)
    tor = summarise(ut, kinds(tcfg, st))
    ratio = {
        "model_work_per_prediction": round(
            model_work(tor, 1) / model_work(ort, cfg.decode_parts), 2
        ),
        "encode_step": round(tor["encode"]["p50_us"] / ort["encode"]["p50_us"], 2),
    }
    result = {
        "benchmark": "bench_step",
        "command": "python -m benchmarks.bench_step " + " ".join(argv or []),
        "rate_hz": cfg.rate_hz,
        "steps": args.steps,
        "goal_modes": cfg.goal_modes,
        "decode_parts": cfg.decode_parts,
        "onnxruntime": ort,
        "other_modes": modes,
        "torch_eager": {"steps": args.torch_steps, **tor},
        "torch_over_onnxruntime_p50": ratio,
        "targets": {"plain_p99_us": 100, "prediction_tick_max_us": 1000},
        "machine": machine(),
    }
    save_json(result, args.out)
    for name, table in (("onnxruntime", ort), ("torch eager", tor)):
        for k, v in table.items():
            if isinstance(v, dict):
                print(
                    f"{name:12s} {k:7s} n={v['count']:6d}  p50 {v['p50_us']:7.1f}  "
                    f"p99 {v['p99_us']:7.1f}  max {v['max_us']:7.1f} us"
                )
    print(f"torch / onnxruntime (p50): {ratio} -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
