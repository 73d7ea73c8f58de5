"""A directory of shards: what the sharded generators (:mod:`datagen.reaching`,
:mod:`datagen.operators`) and both ways of running them (the process pool of
:func:`datagen.reaching.run_shards`, the Ray tasks of :mod:`datagen.raypool`) agree on.

A shard is ``shard-NNNNN.npz`` (:func:`shard_name`, written by :func:`rtctl.data.write_npz`);
the directory's manifest lists the finished shards (:func:`_shard_record`: counts, costs,
sha256) under the generator's settings. Here: the shard contract (:class:`ShardReport`,
:data:`ShardedConfig`, :data:`MakeShard`), the check that a directory suits a run
(:func:`check_out`), resuming from the verified shards (:func:`_resume_state`) and the finished
manifest's totals (:func:`_finish`).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rtctl import data as dataset
from rtctl import datastats
from rtctl.data import shard_name
from rtctl.errors import ConfigError, DataError


@dataclass
class ShardReport:
    """What one shard cost and produced."""

    index: int
    count: int
    attempts: int = 0
    discarded: int = 0
    ticks: int = 0
    wall_s: float = 0.0
    #: seconds spent in each phase: physics, qp (incl. MMC kinematics), record, reset.
    phases: dict[str, float] = field(default_factory=dict)


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1) + "\n")
    tmp.replace(path)


def _shard_record(ts: dataset.TrajectorySet, report: ShardReport, sha: str) -> dict[str, Any]:
    return {
        "file": shard_name(report.index),
        "index": report.index,
        "count": len(ts),
        "ticks": int(ts.ee.shape[0]),
        "attempts": report.attempts,
        "discarded": report.discarded,
        "simulated_ticks": report.ticks,
        "wall_s": round(report.wall_s, 3),
        "phases_s": report.phases,
        "sha256": sha,
    }


#: What :func:`datagen.reaching.run_shards` needs of a generator's settings
#: (:class:`datagen.reaching.GeneratorConfig`, :class:`datagen.operators.OperatorDataConfig`):
#: ``n``, ``n_shards``, ``shard_count(i)``, ``to_dict()``.
ShardedConfig = Any
#: ``make_shard(config, index, on_trajectory) -> (TrajectorySet, ShardReport)``: one shard,
#: deterministic in ``(config, index)``; a module-level function (the workers import it).
MakeShard = Callable[..., tuple[dataset.TrajectorySet, ShardReport]]


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    """``{"world": {"steps_per_tick": 5}}`` -> ``{"world.steps_per_tick": 5}``."""
    if not isinstance(d, dict):
        return {prefix: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        out |= _flat(v, f"{prefix}.{k}" if prefix else str(k))
    return out


def settings_differences(made: Any, asked: dict[str, Any]) -> str:
    """``"seed=1, this run asks seed=2"``: the fields where a directory's generator settings
    ``made`` and this run's ``asked`` differ (dotted names, both values)."""
    a, b = _flat(made if isinstance(made, dict) else {}), _flat(asked)
    keys = [k for k in b if a.get(k, "<absent>") != b[k]] + [k for k in a if k not in b]
    if not keys:
        return "other settings"
    return (
        ", ".join(f"{k}={a.get(k, '<absent>')}" for k in keys)
        + ", this run asks "
        + ", ".join(f"{k}={b.get(k, '<absent>')}" for k in keys)
    )


def check_out(out: str | Path, config: ShardedConfig) -> None:
    """Refuse, before any work, an ``out`` that generating ``config`` cannot use: a file, a
    directory holding other files but no manifest, or a dataset made with other settings.

    Raises:
        ConfigError: ``out`` is a file or a foreign directory.
        DataError: ``out`` holds a dataset made with other settings (naming the fields).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: exists and is not a directory; --out expects a directory")
    if not out.is_dir():
        return
    if not (out / dataset.MANIFEST).is_file():
        if any(not f.name.endswith(".tmp") for f in out.iterdir()):
            raise ConfigError(
                f"{out}: holds files but no {dataset.MANIFEST}, so it is no dataset directory; "
                "use a new or empty directory for --out"
            )
        return
    m = dataset.read_manifest(out)
    cfg = json.loads(json.dumps(config.to_dict()))
    if m.get("config") != cfg:
        raise DataError(
            out,
            f"made with different settings: {settings_differences(m.get('config'), cfg)}; "
            "use another --out or the same settings",
        )


def _resume_state(out: Path, config: ShardedConfig, generator: str) -> dict[str, Any]:
    """Load an existing manifest for ``config`` (or start one); keep only verified shards."""
    cfg = json.loads(json.dumps(config.to_dict()))
    path = out / dataset.MANIFEST
    if path.is_file():
        m = dataset.read_manifest(out)
        if m.get("config") != cfg:
            raise DataError(
                out,
                f"made with different settings: {settings_differences(m.get('config'), cfg)}; "
                "use another --out or the same settings",
            )
        good = []
        for s in m["shards"]:
            f = out / s["file"]
            if f.is_file() and dataset.sha256_file(f) == s["sha256"]:
                good.append(s)
        m["shards"] = good
        return m
    return {
        "format": dataset.FORMAT_NAME,
        "format_version": dataset.FORMAT_VERSION,
        "generator": generator,
        "config": cfg,
        "complete": False,
        "shards": [],
    }


def _finish(
    out: Path, m: dict[str, Any], summarize: Callable[[dataset.TrajectorySet], dict] | None
) -> None:
    m["shards"].sort(key=lambda s: s["index"])
    attempts = sum(s["attempts"] for s in m["shards"])
    discarded = sum(s["discarded"] for s in m["shards"])
    ts = dataset.concatenate([dataset.read_npz(out / s["file"]) for s in m["shards"]])
    m["count"] = sum(s["count"] for s in m["shards"])
    m["attempts"] = attempts
    m["discarded"] = discarded
    m["discard_rate"] = round(discarded / attempts, 4) if attempts else None
    m["statistics"] = datastats.statistics(ts)
    if summarize is not None:
        m |= summarize(ts)
