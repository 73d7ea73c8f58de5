"""A person's session in the operator-data format, so the existing commands read it.

:class:`Recorder` writes what :mod:`datagen.operators` writes (``rtctl generate --source
operators``): a directory of ``shard-NNNNN.npz`` files in the interchange format
(:mod:`rtctl.data`) and a ``manifest.json``, so ``rtctl data info DIR``, ``rtctl evaluate ...
--data DIR`` and ``rtctl train --data DIR`` read it like generated data. One session is one shard,
rewritten atomically after every finished trial (a crash, a lost device or ``q`` keeps every
finished trial); a second session into the same directory adds the next shard.

Per trial (one trajectory): ``ee`` (grasp point [m] and quaternion x, y, z, w, base frame),
``joint_pos`` [rad], ``joint_vel`` [rad/s] and ``user`` (the input held: buttons in
{-1, 0, 1}, or the twist [m/s]) at 20 Hz. The control loop samples every cycle (the state
before the cycle's step and the input held for it, as :class:`hil.run.kinematic.Rows` does); the
record is those samples at ``t = i / 20 s``, linearly interpolated between the two cycles
around each instant (positions, joints; quaternions normalised after, with the sign of the
first), the input the one held at that instant (so any control rate works, 250 Hz included).
Per trajectory: ``target`` (the cube the person was asked for), ``cubes`` (the table, NaN rows
to 8), ``goal_index``, ``grasped`` (rows of ``cubes``; -1: the time limit), ``success``,
``switch_goal`` / ``switch_tick`` -1 (no switch is asked of a person), ``assist_mode`` (the run's
mode), ``scene_family`` (``paper`` for the paper's cubes, else ``random``).

``style`` says how to read ``user``: ``six_button`` for keys and the six-button output,
``continuous`` for a twist (the codes of :data:`rtctl.vocab.OPERATOR_STYLES`, whose readers
take these two as buttons and twist). The manifest says the operator was a person
(``config.operator = "human"``, ``config.input``), and ``operator_seed`` is negative for a
person's rounds, never a simulated operator's seed: ``-(1 + 1000 * session + round)``, the
session the recording's start in whole seconds since the epoch. So the split
(:func:`rtctl.splits.split`) keeps a round in one part, as for generated data; ``rtctl evaluate
--split all`` takes every trial.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from rtctl import data as dataset
from rtctl import datastats, vocab
from rtctl.config import PAPER_CUBES
from rtctl.errors import ConfigError, DataError

RECORD_HZ = 20
MAX_CUBES = 8
#: Bump when a change alters what a recording holds.
RECORDER_VERSION = 1
GENERATOR = "hil.human"


def resample(t: np.ndarray, rows: np.ndarray, hz: float = RECORD_HZ) -> np.ndarray:
    """``rows (n, d)`` sampled at the rising times ``t (n,) [s]`` (from 0), linearly
    interpolated at ``i / hz`` for ``i = 0 .. floor(t[-1] * hz)``: ``(m, d)``."""
    grid = np.arange(int(np.floor(t[-1] * hz + 1e-9)) + 1) / hz
    return np.stack([np.interp(grid, t, rows[:, j]) for j in range(rows.shape[1])], axis=1)


def held_at(t: np.ndarray, rows: np.ndarray, hz: float = RECORD_HZ) -> np.ndarray:
    """The row held at each ``i / hz``: the last sample at or before it (inputs, step-wise)."""
    grid = np.arange(int(np.floor(t[-1] * hz + 1e-9)) + 1) / hz
    idx = np.searchsorted(t, grid + 1e-9, side="right") - 1
    return rows[np.clip(idx, 0, len(rows) - 1)]


def check_record_dir(out: str | Path) -> dict[str, Any] | None:
    """The manifest of the recording in ``out`` (``None``: none yet; a new or empty directory).

    Raises:
        ConfigError: ``out`` is a file or holds files but no manifest.
        DataError: ``out`` holds a dataset that is no person's recording.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--record {out}: exists and is not a directory")
    if (out / dataset.MANIFEST).is_file():
        m = dataset.read_manifest(out)
        if m.get("generator") != GENERATOR:
            raise DataError(
                out,
                f"holds a {m.get('generator')} dataset, not a recording of a person; "
                "use another --record directory",
            )
        return m
    if out.is_dir() and any(not f.name.endswith(".tmp") for f in out.iterdir()):
        raise ConfigError(
            f"--record {out}: holds files but no {dataset.MANIFEST}; use a new or empty "
            "directory (or one a recording made)"
        )
    return None


class Recorder:
    """Write a person's session into ``out`` (module docstring).

    Args:
        out: the directory (created; one holding another kind of dataset, or files but no
            manifest, is refused).
        session: the run's settings to keep in the manifest (``hil.run``'s RunConfig as a dict).
        rate_hz: the control rate [Hz] the samples come at.
        twist: the input is a twist [m/s] (else buttons).
        cubes: the scene's cubes ``(n, 3) [m]``.
        mode: the controller's mode (``teleop``, ``maxent``, ``rt``).
        started: the session's start [s since the epoch] (its rounds' ``operator_seed``).

    Raises:
        ConfigError: ``out`` is a file or holds files but no manifest.
        DataError: ``out`` holds a dataset that is no person's recording.
    """

    def __init__(
        self,
        out: str | Path,
        session: dict[str, Any],
        rate_hz: float,
        twist: bool,
        cubes: np.ndarray,
        mode: str,
        started: float | None = None,
    ) -> None:
        self.out = Path(out)
        self.rate_hz, self.twist = float(rate_hz), twist
        self.cubes = np.asarray(cubes, dtype=float)
        self.mode = mode
        self.session_id = int(time.time() if started is None else started)
        self.session = session
        self.manifest = self._open()
        self.index = len(self.manifest["shards"])
        self.trajectories: list[dict[str, Any]] = []
        self.dropped = 0
        self._samples: list[np.ndarray] = []
        self._present: list[int] = []
        self._goal: int | None = None
        self._round = 0

    def _open(self) -> dict[str, Any]:
        out = self.out
        m = check_record_dir(out)
        if m is not None:
            return m
        out.mkdir(parents=True, exist_ok=True)
        return {
            "format": dataset.FORMAT_NAME,
            "format_version": dataset.FORMAT_VERSION,
            "generator": GENERATOR,
            "config": {
                "generator_version": RECORDER_VERSION,
                "operator": "human",
                "seed": self.session.get("seed", 0),
                "rate_hz": RECORD_HZ,
                "record_hz": RECORD_HZ,
            },
            "complete": True,
            "shards": [],
        }

    # -- the control loop's calls ------------------------------------------------------------
    def begin_trial(self, round_: int, present: list[int], goal: int | None) -> None:
        """A trial starts with ``present`` cubes on the table, the person asked for ``goal``."""
        self._samples, self._present, self._goal, self._round = [], list(present), goal, round_

    def sample(
        self, pos: np.ndarray, quat: np.ndarray, q: np.ndarray, dq: np.ndarray, user: np.ndarray
    ) -> None:
        """One control cycle's state before its step: grasp point ``(3,) [m]``, quaternion
        ``(4,)`` (x, y, z, w), joints ``(7,) [rad]``, ``(7,) [rad/s]``, the input held."""
        self._samples.append(np.concatenate((pos, quat, q, dq, np.asarray(user, dtype=float))))

    def drop_trial(self) -> None:
        """The trial in progress is not kept (the session ended in it)."""
        if self._samples:
            self.dropped += 1
        self._samples = []

    def end_trial(self, grasped: int | None) -> None:
        """The trial ended (``grasped``: the cube the trigger took, ``None``: the time limit):
        keep it and rewrite the session's shard and the manifest."""
        s, self._samples = np.array(self._samples), []
        if len(s) < 2 or self._goal is None:
            self.dropped += int(len(s) > 0)
            return
        t = np.arange(len(s)) / self.rate_hz
        pose = resample(t, s[:, :7])
        quat = pose[:, 3:7]
        quat = quat * np.where(quat @ s[0, 3:7] < 0, -1.0, 1.0)[:, None]
        pose[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        joints = resample(t, s[:, 7:21])
        user = held_at(t, s[:, 21:24])
        present = self._present
        table = np.full((MAX_CUBES, 3), np.nan)
        table[: len(present)] = self.cubes[present]
        row = present.index(grasped) if grasped is not None and grasped in present else -1
        paper = self.cubes.shape == np.shape(PAPER_CUBES) and np.allclose(self.cubes, PAPER_CUBES)
        self.trajectories.append(
            {
                "ee": pose,
                "joint_pos": joints[:, :7],
                "joint_vel": joints[:, 7:],
                "user": user,
                "target": self.cubes[self._goal],
                "cubes": table,
                "goal_index": np.int64(present.index(self._goal)),
                "switch_goal": np.int64(-1),
                "switch_tick": np.int64(-1),
                "grasped": np.int64(row),
                "success": np.bool_(grasped is not None and grasped == self._goal),
                "style": np.int64(
                    vocab.OPERATOR_STYLES.index("continuous" if self.twist else "six_button")
                ),
                "assist_mode": np.int64(vocab.ASSIST_MODES.index(self.mode)),
                "scene_family": np.int64(
                    vocab.SCENE_FAMILIES.index("paper" if paper else "random")
                ),
                "operator_seed": np.int64(-(1 + 1000 * self.session_id + self._round)),
            }
        )
        self._write()

    # -- the files -----------------------------------------------------------------------------
    def trajectory_set(self) -> dataset.TrajectorySet:
        """The session's finished trials (in the interchange format)."""
        tr = self.trajectories
        f32 = np.float32
        lengths = [len(d["ee"]) for d in tr]
        per_tick = ("joint_pos", "joint_vel", "user")
        per_traj = (
            "goal_index",
            "switch_goal",
            "switch_tick",
            "grasped",
            "style",
            "assist_mode",
            "scene_family",
            "operator_seed",
        )
        extras = {k: np.concatenate([d[k] for d in tr]).astype(f32) for k in per_tick}
        extras |= {k: np.array([d[k] for d in tr], dtype=np.int64) for k in per_traj}
        extras["success"] = np.array([d["success"] for d in tr], dtype=bool)
        extras["cubes"] = np.array([d["cubes"] for d in tr], dtype=f32)
        return dataset.TrajectorySet(
            ee=np.concatenate([d["ee"] for d in tr]).astype(f32),
            offsets=np.concatenate(([0], np.cumsum(lengths))).astype(np.int64),
            target=np.array([d["target"] for d in tr], dtype=f32),
            frequency_hz=RECORD_HZ,
            extras=extras,
        )

    def _write(self) -> None:
        ts = self.trajectory_set()
        name = dataset.shard_name(self.index)
        sha = dataset.write_npz(self.out / name, ts)
        m = self.manifest
        record = {
            "file": name,
            "index": self.index,
            "count": len(ts),
            "ticks": int(ts.ee.shape[0]),
            "attempts": len(ts) + self.dropped,
            "discarded": self.dropped,
            "sha256": sha,
            "session": self.session,
            "started_unix_s": self.session_id,
        }
        m["shards"] = [s for s in m["shards"] if s["index"] != self.index] + [record]
        m["shards"].sort(key=lambda s: s["index"])
        sets = [dataset.read_npz(self.out / s["file"]) for s in m["shards"]]
        whole = dataset.concatenate(sets)
        m["count"] = len(whole)
        m["attempts"] = sum(s["attempts"] for s in m["shards"])
        m["discarded"] = sum(s["discarded"] for s in m["shards"])
        m["discard_rate"] = round(m["discarded"] / m["attempts"], 4) if m["attempts"] else 0.0
        m["statistics"] = datastats.statistics(whole)
        m["codes"] = {
            "style": list(vocab.OPERATOR_STYLES),
            "assist_mode": list(vocab.ASSIST_MODES),
            "scene_family": list(vocab.SCENE_FAMILIES),
        }
        path = self.out / dataset.MANIFEST
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(m, indent=1, default=str) + "\n")
        tmp.replace(path)  # atomic, as the shard

    def close(self) -> None:
        """The session is over; a dropped trial after the last write is counted."""
        if self.trajectories and self.dropped:
            self._write()
