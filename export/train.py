"""Training loop for the RT model and the residual-LSTM baseline.

``train()`` reads one interchange dataset or several (a mix of MMC and operator data), takes
each one's fixed split (:func:`rtctl.splits.split`: operator data's held-out styles and family are
test only), trains on the train parts (sampled by :class:`export.dataset.Mix`), selects the
model on the union of the validation parts (never on test), and writes into ``out/``:

* ``checkpoint.pt`` — everything needed to resume (weights, optimiser, RNG states, position in
  the epoch), rewritten every ``checkpoint_every_s`` and at each epoch end;
* ``model.pt`` — the best model so far by validation most-likely ADE (t = 8 protocol);
* ``record.json`` — command, seed, every dataset (path, hash, weight, split sizes), the
  ``--init`` checkpoint if any, git commit, wall time, per-epoch losses and validation metrics
  (pooled and per dataset).

Each epoch's windows and order come from ``SeedSequence([seed, epoch])`` and torch's RNG state
is checkpointed, so a resumed run ends bit-identical to an uninterrupted one.
"""

from __future__ import annotations

import json
import signal
import subprocess
import threading
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from export import checkpoint
from export.checkpoint import CHECKPOINT_KEYS, read_checkpoint  # noqa: F401 (public here too)
from export.dataset import (
    Mix,
    Source,
    Validation,
    check_mix,
    data_hash,
    data_record,
    mix_spec,
    sequence_bank,
)
from export.losses import future_velocity_units, rt_loss
from export.model import ExponentialVelocity
from export.train_config import TrainConfig, apply_overrides, hide_inputs  # noqa: F401 (public here too)
from export.windows import ade_fde, chunk_windows, concat_windows
from rtctl import data, splits
from rtctl.errors import ConfigError, DataError
from rtctl.progress import Progress


def _git_commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).parent,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def batch_loss(
    model: torch.nn.Module, kind: str, h: torch.Tensor, f: torch.Tensor, it: int, cfg: TrainConfig
):
    if kind == "rt":
        return rt_loss(model, h, f, it, cfg.loss)
    v, pos = model(h)
    if kind == "mlp":  # MSE on positions [units]
        loss = (((pos - f) * model.cfg.scale) ** 2).mean()
    else:  # residual LSTM: MSE on per-step velocities [units/s]
        y = future_velocity_units(f, h, model.cfg.scale, model.cfg.dt)
        loss = ((v - y) ** 2).mean()
    return loss, {"loss": loss.item()}


@torch.no_grad()
def _most_likely(model: torch.nn.Module, kind: str, windows) -> np.ndarray:
    model.eval()
    h = torch.from_numpy(windows.history.astype(np.float32))
    pos = model.predict(h, mode="ml")["pos"][:, 0] if kind == "rt" else model(h)[1]
    model.train()
    return pos.numpy().astype(np.float64)


def _ml_metrics(pos: np.ndarray, future: np.ndarray) -> dict[str, float]:
    a, f = ade_fde(pos, future)
    return {"ade_mm": round(1000 * a, 3), "fde_mm": round(1000 * f, 3)}


def validate(model: torch.nn.Module, kind: str, windows) -> dict[str, float]:
    """Most-likely ADE/FDE [mm] on evaluation windows."""
    return _ml_metrics(_most_likely(model, kind, windows), windows.future)


def validate_by_data(model, kind: str, val: Validation) -> tuple[dict, dict[str, dict]]:
    """:func:`validate` on the pooled validation windows, and on each dataset's (one pass)."""
    pos = _most_likely(model, kind, val.windows)
    by = {
        name: _ml_metrics(pos[val.source == i], val.windows.future[val.source == i])
        for i, name in enumerate(val.names)
    }
    return _ml_metrics(pos, val.windows.future), by


@torch.no_grad()
def residual_cov(model: torch.nn.Module, w) -> list:
    """Per-step covariance ``(T, 3, 3)`` [m^2] of a deterministic predictor's errors on windows
    ``w``: the Gaussian its NLL is scored with (``rtctl evaluate``)."""
    model.eval()
    pos = model(torch.from_numpy(w.history.astype(np.float32)))[1].double().numpy()
    model.train()
    r = w.future - pos
    return (np.einsum("bti,btj->tij", r, r) / len(r)).tolist()


def _record_head(cfg: TrainConfig, command: str) -> dict[str, Any]:
    """The first fields of every training record."""
    return {"command": command, "seed": cfg.seed, "config": json.loads(json.dumps(asdict(cfg)))}


def _fit_exponential(mix: Mix, val, out: Path, cfg: TrainConfig, data_rec, command: str) -> dict:
    """Fit the decay rate k [1/s] of :class:`~export.model.ExponentialVelocity` on the train
    windows of epoch 0 (ADE, a grid over 0.05..10 1/s then a local refinement)."""
    from export.baselines import exponential_velocity

    t0 = time.monotonic()
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 0]))
    w = mix.epoch(rng)[0]

    def ade(k: float) -> float:
        return ade_fde(exponential_velocity(w, k), w.future)[0]

    grid = np.geomspace(0.05, 10.0, 60)
    k = float(grid[int(np.argmin([ade(g) for g in grid]))])
    for _ in range(30):  # golden-section refinement around the best grid point
        lo, hi = k / 1.15, k * 1.15
        a, b = lo + 0.382 * (hi - lo), lo + 0.618 * (hi - lo)
        k = a if ade(a) < ade(b) else b
    model = ExponentialVelocity(cfg.rt, k)
    metrics, by_data = validate_by_data(model, "exp", val)
    entry = {"epoch": 1, "iterations": 0, "k_per_s": round(k, 4), "val_t8_ml": metrics}
    entry["val_by_data"] = by_data
    record = {
        **_record_head(cfg, command),
        "data": {k: v for k, v in data_rec.items() if k != "train_sequences"}
        | {"train_windows": len(w)},
        "git_commit": _git_commit(),
        "epochs": [entry],
        "best": entry,
        "wall_s": round(time.monotonic() - t0, 2),
        "status": "finished",
    }
    checkpoint.save(
        out / "model.pt",
        model,
        "exp",
        {"record": record | {"val_t8_ml": metrics}, "residual_cov": residual_cov(model, w)},
    )
    (out / "record.json").write_text(json.dumps(record, indent=1) + "\n")
    return record


def _build(cfg: TrainConfig) -> torch.nn.Module:
    return checkpoint.MODELS[cfg.model](cfg.rt)


def _new_record(cfg: TrainConfig, command: str, data_rec: dict, init: dict | None) -> dict:
    """The training record of a new run (``record.json``, and inside every checkpoint)."""
    return {
        **_record_head(cfg, command),
        "data": data_rec,
        **({"init": {k: v for k, v in init.items() if k != "state_dict"}} if init else {}),
        "git_commit": _git_commit(),
        "epochs": [],
        "wall_s": 0.0,
        "best": None,
        "status": "running",
    }


def _resume(state: dict[str, Any], model, opt):
    """Load a checkpoint :func:`read_checkpoint` gave into ``model`` and ``opt``; returns
    ``(epoch, batch, iteration, record)``."""
    model.load_state_dict(state["model"])
    opt.load_state_dict(state["optimizer"])
    torch.set_rng_state(state["torch_rng"])
    record = state["record"]
    record["status"] = "running"
    return state["epoch"], state["batch"], state["iteration"], record


def _save_best(out: Path, model, cfg: TrainConfig, record: dict, epoch: int, metrics, w) -> None:
    """Write ``model.pt``: the best epoch so far, with its provenance (and, for the baselines,
    the residual covariance their NLL is scored with, from training windows ``w``)."""
    extra: dict[str, Any] = {
        "record": {
            k: record[k]
            for k in ("command", "seed", "config", "data", "init", "git_commit")
            if k in record
        }
        | {"epoch": epoch + 1, "val_t8_ml": metrics}
    }
    if cfg.model != "rt":
        n = min(len(w), 20_000)
        extra["residual_cov"] = residual_cov(model, w.take(np.arange(n)))
    checkpoint.save(out / "model.pt", model, cfg.model, extra)


def _epoch_entry(epoch: int, it: int, wall_s: float, cfg, sums: dict, metrics: dict) -> dict:
    """The record of a finished epoch: mean training terms and the validation metrics."""
    n = sums.pop("n", 1)
    return {
        "epoch": epoch + 1,
        "iterations": it,
        "wall_s": round(wall_s, 2),
        "lr": cfg.lr_at(it),
        "train": {k: round(v / n, 5) for k, v in sums.items()},
        "val_t8_ml": metrics,
    }


def _counts(source: np.ndarray, val: Validation) -> dict[str, int]:
    """Training windows per dataset in an epoch (``source``: each window's dataset)."""
    counts = np.bincount(source, minlength=len(val.names)).tolist()
    return dict(zip(val.names, counts, strict=True))


class StopSignals:
    """While active (in the main thread), Ctrl-C and SIGTERM ask the training loop to stop at
    the next whole batch, where it writes a checkpoint, instead of killing it mid-step; a
    second Ctrl-C interrupts at once. ``received`` is the first signal's number, or ``None``."""

    def __init__(self) -> None:
        self.received: int | None = None
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame: object) -> None:
        if self.received is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.received = signum

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def _source(path, ts: data.TrajectorySet, sha: str) -> Source:
    """Split one dataset (:func:`rtctl.splits.split`) and make its train bank and val windows."""
    split = splits.split(ts)
    bank = sequence_bank(ts.subset(split["train"]))
    val = chunk_windows(ts.subset(split["val"]), present=8)
    if not len(bank) or not len(val):
        raise DataError(
            path,
            f"its {'train' if not len(bank) else 'validation'} split has no trajectory long "
            "enough for a window (1.5 s for training, 2 s for validation, at 10 Hz)",
        )
    return Source(str(path), sha, "style" in ts.extras, len(ts), split, bank, val)


def _prepare(data_paths: list, out: Path, cfg: TrainConfig, resume: bool, weights, init):
    """Check ``out``, the data, the mix, ``init`` and (with ``resume``) the checkpoint before
    any work; returns ``(sources, mix, val, data_rec, init, state)`` (``init`` the weights to
    start from, ``state`` the checkpoint to resume from, or ``None``)."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: exists and is not a directory; --out expects a run directory")
    if out.is_dir() and any(out.iterdir()) and not resume:
        raise ConfigError(
            f"{out}: already holds a run; pass --resume to continue it or pick another --out"
        )
    check_mix(data_paths, weights)
    sets = [
        data.require(data.load(p), p, 3, "training (train/val/test splits)") for p in data_paths
    ]
    shas = [data_hash(p) for p in data_paths]
    spec = mix_spec(weights, len(data_paths))
    ckpt_path = out / "checkpoint.pt"
    state = None
    if resume and ckpt_path.is_file():
        state = read_checkpoint(ckpt_path, cfg, data_paths[0], (shas, spec))
    start = checkpoint.read_init(init, cfg.model, cfg.rt.to_dict()) if init is not None else None
    if state is not None:
        was = state["record"].get("init") or {}
        if was.get("sha256") != (start or {}).get("sha256"):
            raise ConfigError(
                f"{ckpt_path}: was started from "
                + (f"{was['path']} (sha256 {was['sha256'][:12]})" if was else "random weights")
                + "; resume it with the same --init (or none)"
            )
    sources = [_source(p, ts, h) for p, ts, h in zip(data_paths, sets, shas, strict=True)]
    mix = Mix([s.bank for s in sources], weights)
    val = Validation(
        concat_windows([s.val for s in sources]),
        np.repeat(np.arange(len(sources)), [len(s.val) for s in sources]),
        tuple(s.path for s in sources),
    )
    return sources, mix, val, data_record(sources, mix, spec), start, state


def train(
    data_path: str | Path | list[str | Path],
    out: str | Path,
    cfg: TrainConfig,
    resume: bool = False,
    command: str = "",
    progress: bool = True,
    stop_after_iterations: int | None = None,
    mix: list[float] | None = None,
    init: str | Path | None = None,
) -> dict[str, Any]:
    """Train (or resume) into ``out``; returns the training record.

    ``data_path``: one dataset or a list, ``mix`` their weights (:class:`~export.dataset.Mix`);
    ``init``: a trained checkpoint to start from. ``stop_after_iterations`` ends the run as if
    killed right after a checkpoint (tests of ``resume``); Ctrl-C or SIGTERM stop it the same
    way (``"interrupted"``, :class:`StopSignals`). All is checked before ``out`` is made.
    """
    out = Path(out)
    ckpt_path = out / "checkpoint.pt"
    paths = list(data_path) if isinstance(data_path, list | tuple) else [data_path]
    sources, sampler, val, data_rec, start, state = _prepare(paths, out, cfg, resume, mix, init)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    n_batches = -(-len(sampler) // cfg.batch_size)

    if cfg.model == "exp":
        return _fit_exponential(sampler, val, out, cfg, data_rec, command)
    torch.manual_seed(cfg.seed)
    model = _build(cfg)
    if start is not None:
        checkpoint.load_grown(model, start["state_dict"])
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    record = _new_record(cfg, command, data_rec, start)
    epoch, start_batch, it = 0, 0, 0
    if state is not None:
        epoch, start_batch, it, record = _resume(state, model, opt)
    t_run = time.monotonic()
    wall0 = record["wall_s"]
    last_ckpt = time.monotonic()
    done = epoch * n_batches + start_batch
    bar = Progress(cfg.epochs * n_batches, f"train {cfg.model}", "it", done) if progress else None

    def save_state(ep: int, b: int) -> None:
        record["wall_s"] = round(wall0 + time.monotonic() - t_run, 2)
        tmp = ckpt_path.with_name("checkpoint.pt.tmp")
        torch.save(
            {
                "model": model.state_dict(),
                "optimizer": opt.state_dict(),
                "torch_rng": torch.get_rng_state(),
                "epoch": ep,
                "batch": b,
                "iteration": it,
                "record": record,
            },
            tmp,
        )
        tmp.replace(ckpt_path)
        (out / "record.json").write_text(json.dumps(record, indent=1) + "\n")

    model.train()
    stopped = None
    with StopSignals() as signals:
        while epoch < cfg.epochs and stopped is None:
            rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, epoch]))
            w, perm, source = sampler.epoch(rng)
            H = torch.from_numpy(hide_inputs(w.history, cfg, rng).astype(np.float32))
            F_ = torch.from_numpy(w.future.astype(np.float32))
            sums: dict[str, float] = record.pop("_partial", {}) if start_batch else {}
            for b in range(start_batch, n_batches):
                idx = torch.from_numpy(perm[b * cfg.batch_size : (b + 1) * cfg.batch_size])
                it += 1
                for g in opt.param_groups:
                    g["lr"] = cfg.lr_at(it)
                loss, terms = batch_loss(model, cfg.model, H[idx], F_[idx], it, cfg)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_value_(model.parameters(), cfg.grad_clip_value)
                opt.step()
                for k, v in terms.items():
                    sums[k] = sums.get(k, 0.0) + v
                sums["n"] = sums.get("n", 0) + 1
                if bar:
                    bar.update(extra=f"loss {terms['loss']:.3f} lr {cfg.lr_at(it):.1e}")
                run_s = time.monotonic() - t_run
                over_time = cfg.max_minutes is not None and run_s > 60 * cfg.max_minutes
                killed = stop_after_iterations is not None and it >= stop_after_iterations
                killed = killed or signals.received is not None
                if time.monotonic() - last_ckpt > cfg.checkpoint_every_s or over_time or killed:
                    record["_partial"] = sums
                    save_state(epoch, b + 1)
                    record.pop("_partial")
                    last_ckpt = time.monotonic()
                    if over_time or killed:
                        stopped = "time limit" if over_time else "stopped"
                        stopped = "interrupted" if signals.received else stopped
                        break
            if stopped:
                break
            metrics, by_data = validate_by_data(model, cfg.model, val)
            entry = _epoch_entry(epoch, it, wall0 + time.monotonic() - t_run, cfg, sums, metrics)
            entry |= {"val_by_data": by_data, "train_windows_by_data": _counts(source, val)}
            record["epochs"].append(entry)
            if record["best"] is None or metrics["ade_mm"] < record["best"]["val_t8_ml"]["ade_mm"]:
                record["best"] = entry
                _save_best(out, model, cfg, record, epoch, metrics, w)
            epoch, start_batch = epoch + 1, 0
            save_state(epoch, 0)
            last_ckpt = time.monotonic()
            if signals.received is not None:  # came during the validation: stop here
                stopped = "interrupted"
    if bar:
        bar.close()
    record["status"] = stopped or "finished"
    if stopped:  # the checkpoint written at the stop already holds the position to resume from
        (out / "record.json").write_text(json.dumps(record, indent=1) + "\n")
    else:
        save_state(epoch, 0)
    return record
