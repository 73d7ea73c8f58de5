"""The trajectory interchange format: reading, writing, checking, splitting, summarising.

A trajectory set is one ``.npz`` file (the authors' reference file is one) or a directory of
shards plus ``manifest.json`` (what ``rtctl generate`` writes). Keys of every ``.npz``:

============== ================ ===========================================================
key            shape, dtype     meaning
============== ================ ===========================================================
``ee``          (SumT, 7) f32   per control tick: grasp-point position [m] (base frame) and
                                orientation quaternion (x, y, z, w)
``offsets``     (N+1,) i64      trajectory i is ``ee[offsets[i]:offsets[i+1]]``
``target``      (N, 3) f32      centre of the target cube [m]
``frequency_hz`` () i64         control rate, 20
``joint_pos``   (SumT, 7) f32   optional: arm joint positions [rad] per tick
``joint_vel``   (SumT, 7) f32   optional: arm joint velocities [rad/s] per tick
``reach_point`` (N, 3) f32      optional: the point the controller servoed to [m]
============== ================ ===========================================================

Everything here is numpy only, so ``rtctl data info`` works without torch or pybullet.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rtctl.errors import DataError
from rtctl.progress import plural

MANIFEST = "manifest.json"
FORMAT_NAME = "rtctl.trajectories"
FORMAT_VERSION = 1
_REQUIRED = ("ee", "offsets", "target", "frequency_hz")
_OPTIONAL_PER_TICK = ("joint_pos", "joint_vel")
_OPTIONAL_PER_TRAJ = ("reach_point",)


@dataclass(frozen=True)
class TrajectorySet:
    """N trajectories in the interchange format (see module docstring for shapes)."""

    ee: np.ndarray
    offsets: np.ndarray
    target: np.ndarray
    frequency_hz: int
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.offsets.shape[0] - 1)

    @property
    def lengths(self) -> np.ndarray:
        """Ticks per trajectory ``(N,)``."""
        return np.diff(self.offsets)

    def positions(self, i: int) -> np.ndarray:
        """Grasp-point positions of trajectory ``i``, ``(T_i, 3) [m]``."""
        return self.ee[self.offsets[i] : self.offsets[i + 1], :3]

    def subset(self, indices: np.ndarray) -> TrajectorySet:
        """A new set holding trajectories ``indices`` in that order."""
        indices = np.asarray(indices, dtype=np.int64)
        lengths = self.lengths[indices]
        offsets = np.concatenate(([0], np.cumsum(lengths))).astype(np.int64)
        rows = (
            np.concatenate([np.arange(self.offsets[i], self.offsets[i + 1]) for i in indices])
            if len(indices)
            else np.zeros(0, dtype=np.int64)
        )
        extras = {
            k: (v[rows] if v.shape[0] == self.ee.shape[0] else v[indices])
            for k, v in self.extras.items()
        }
        return TrajectorySet(
            self.ee[rows], offsets, self.target[indices], self.frequency_hz, extras
        )

    def arrays(self) -> dict[str, np.ndarray]:
        """All fields as a dict ready for :func:`numpy.savez`."""
        out: dict[str, np.ndarray] = {
            "ee": self.ee,
            "offsets": self.offsets,
            "target": self.target,
            "frequency_hz": np.asarray(self.frequency_hz, dtype=np.int64),
        }
        out.update(self.extras)
        return out


def _field(path: Path, z: Any, key: str) -> np.ndarray:
    if key not in z.files:
        raise DataError(path, f"missing field '{key}' (fields present: {sorted(z.files)})")
    try:
        return np.asarray(z[key])
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise DataError(
            path, f"field '{key}' cannot be read ({exc}); is the file truncated?"
        ) from exc


def validate(ts: TrajectorySet, path: str | Path = "<memory>") -> None:
    """Check shapes, dtypes and offsets; raise :class:`DataError` naming the field otherwise."""
    ee, off, tgt = ts.ee, ts.offsets, ts.target
    if ee.ndim != 2 or ee.shape[1] != 7:
        raise DataError(path, f"field 'ee' has shape {ee.shape}, expected (SumT, 7)")
    if not np.issubdtype(ee.dtype, np.floating):
        raise DataError(path, f"field 'ee' has dtype {ee.dtype}, expected float")
    if off.ndim != 1 or off.shape[0] < 1 or not np.issubdtype(off.dtype, np.integer):
        raise DataError(
            path, f"field 'offsets' has shape {off.shape} dtype {off.dtype}, expected (N+1,) int"
        )
    n = off.shape[0] - 1
    if off[0] != 0 or off[-1] != ee.shape[0] or np.any(np.diff(off) < 0):
        raise DataError(
            path,
            f"field 'offsets' must rise from 0 to len(ee) = {ee.shape[0]}; "
            f"got first {off[0]}, last {off[-1]}",
        )
    if tgt.shape != (n, 3):
        raise DataError(path, f"field 'target' has shape {tgt.shape}, expected ({n}, 3)")
    if ts.frequency_hz <= 0:
        raise DataError(
            path, f"field 'frequency_hz' is {ts.frequency_hz}, expected a positive rate"
        )
    for k, v in ts.extras.items():
        want = (ee.shape[0], 7) if k in _OPTIONAL_PER_TICK else (n, 3)
        if v.shape != want:
            raise DataError(path, f"field '{k}' has shape {v.shape}, expected {want}")
    if not np.all(np.isfinite(ee)):
        raise DataError(path, "field 'ee' holds NaN or inf")


def read_npz(path: str | Path) -> TrajectorySet:
    """Read one interchange ``.npz`` file and validate it."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "no such file")
    try:
        z = np.load(path, allow_pickle=False)
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise DataError(path, f"not a readable .npz file ({exc}); is it truncated?") from exc
    with z:
        arrays = {k: _field(path, z, k) for k in _REQUIRED}
        extras = {
            k: _field(path, z, k) for k in _OPTIONAL_PER_TICK + _OPTIONAL_PER_TRAJ if k in z.files
        }
    freq = arrays["frequency_hz"]
    if freq.shape != ():
        raise DataError(path, f"field 'frequency_hz' has shape {freq.shape}, expected a scalar")
    ts = TrajectorySet(arrays["ee"], arrays["offsets"], arrays["target"], int(freq), extras)
    validate(ts, path)
    return ts


def write_npz(path: str | Path, ts: TrajectorySet) -> str:
    """Write ``ts`` atomically (temporary file, then rename); return the file's sha256."""
    path = Path(path)
    validate(ts, path)
    tmp = path.with_name(path.name + ".tmp")
    _savez_reproducible(tmp, ts.arrays())
    digest = sha256_file(tmp)
    tmp.replace(path)
    return digest


def _savez_reproducible(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Like :func:`numpy.savez` (uncompressed) but with fixed zip timestamps, so the same arrays
    always give the same bytes (``np.savez`` stamps each member with the current time)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as zf:
        for key, arr in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(arr), allow_pickle=False)


def sha256_file(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_manifest(directory: str | Path) -> dict[str, Any]:
    """Load and sanity-check ``directory/manifest.json``."""
    path = Path(directory) / MANIFEST
    if not path.is_file():
        raise DataError(path, "no such file (a dataset directory needs a manifest.json)")
    try:
        m = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DataError(path, f"not valid JSON ({exc})") from exc
    if m.get("format") != FORMAT_NAME:
        raise DataError(path, f"field 'format' is {m.get('format')!r}, expected {FORMAT_NAME!r}")
    if m.get("format_version") != FORMAT_VERSION:
        raise DataError(
            path,
            f"field 'format_version' is {m.get('format_version')!r}, expected {FORMAT_VERSION}",
        )
    if not isinstance(m.get("shards"), list):
        raise DataError(path, "field 'shards' is missing or not a list")
    return m


def concatenate(sets: list[TrajectorySet]) -> TrajectorySet:
    """Join trajectory sets of the same rate (and the same optional fields)."""
    if not sets:
        raise DataError("<memory>", "nothing to concatenate")
    freq = {s.frequency_hz for s in sets}
    if len(freq) != 1:
        raise DataError("<memory>", f"shards disagree on frequency_hz: {sorted(freq)}")
    keys = set(sets[0].extras)
    lengths = np.concatenate([s.lengths for s in sets])
    return TrajectorySet(
        ee=np.concatenate([s.ee for s in sets]),
        offsets=np.concatenate(([0], np.cumsum(lengths))).astype(np.int64),
        target=np.concatenate([s.target for s in sets]),
        frequency_hz=freq.pop(),
        extras={
            k: np.concatenate([s.extras[k] for s in sets])
            for k in keys
            if all(k in s.extras for s in sets)
        },
    )


def load(path: str | Path, verify: bool = True) -> TrajectorySet:
    """Load a ``.npz`` file or a dataset directory (shards listed in its manifest, in order).

    Args:
        path: file or directory.
        verify: check every shard's sha256 against the manifest.
    """
    path = Path(path)
    if path.is_dir():
        m = read_manifest(path)
        if not m.get("complete", False):
            raise DataError(
                path / MANIFEST,
                "the dataset is incomplete (field 'complete' is false); rerun the same "
                "`rtctl generate` command to finish it",
            )
        sets = []
        for s in m["shards"]:
            f = path / s["file"]
            if verify and f.is_file() and sha256_file(f) != s["sha256"]:
                raise DataError(
                    f, "sha256 differs from the manifest; the file was changed or truncated"
                )
            sets.append(read_npz(f))
        return concatenate(sets)
    return read_npz(path)


def require(ts: TrajectorySet, path: str | Path, at_least: int, purpose: str) -> TrajectorySet:
    """``ts`` if it holds at least ``at_least`` trajectories; otherwise a :class:`DataError`
    naming ``path``, the count and what ``purpose`` (e.g. ``"training"``) needs."""
    if len(ts) < at_least:
        raise DataError(
            path,
            f"holds {plural(len(ts), 'trajectory', 'trajectories')}; {purpose} needs at least "
            f"{plural(at_least, 'trajectory', 'trajectories')}",
        )
    return ts


#: Seed of the project's fixed split (the authors' train_test_split used random_state=42 too).
SPLIT_SEED = 42


def split_indices(
    n: int, seed: int = SPLIT_SEED, test_fraction: float = 0.1, val_fraction: float = 0.05
) -> dict[str, np.ndarray]:
    """A fixed train/val/test split of ``n`` trajectories.

    ``test_fraction`` of all trajectories are test; ``val_fraction`` of the rest are validation
    (carved out of train); the remainder is train. The same ``(n, seed)`` always gives the same
    split. Each index array is sorted.
    """
    if n < 3:
        raise DataError("<split>", f"need at least 3 trajectories to split, got {n}")
    perm = np.random.default_rng(seed).permutation(n)
    n_test = max(1, round(n * test_fraction))
    n_val = max(1, round((n - n_test) * val_fraction))
    return {
        "test": np.sort(perm[:n_test]),
        "val": np.sort(perm[n_test : n_test + n_val]),
        "train": np.sort(perm[n_test + n_val :]),
    }


def statistics(ts: TrajectorySet) -> dict[str, Any]:
    """Summary figures of a trajectory set (what ``rtctl data info`` prints).

    Speeds are taken at 10 Hz (every second tick of a 20 Hz set, phase 0), the model's rate:
    ``|p[k] - p[k-1]| / dt`` pooled over all frames of all trajectories.
    """
    lengths = ts.lengths
    if len(ts) == 0:
        return {"count": 0, "frequency_hz": ts.frequency_hz}
    starts = ts.ee[ts.offsets[:-1], :3]
    ends = ts.ee[ts.offsets[1:] - 1, :3]
    stride = max(1, round(ts.frequency_hz / 10))
    dt = stride / ts.frequency_hz
    speeds = np.concatenate(
        [
            np.linalg.norm(np.diff(ts.positions(i)[::stride], axis=0), axis=1) / dt
            for i in range(len(ts))
        ]
    )
    pct = (5, 50, 95)

    def rng3(a: np.ndarray) -> dict[str, list[float]]:
        return {
            f"p{p}": [round(float(x), 4) for x in np.percentile(a, p, axis=0)] for p in (5, 95)
        } | {
            "min": [round(float(x), 4) for x in a.min(0)],
            "max": [round(float(x), 4) for x in a.max(0)],
        }

    return {
        "count": len(ts),
        "frequency_hz": ts.frequency_hz,
        "ticks": int(lengths.sum()),
        "length": {
            "min": int(lengths.min()),
            "median": float(np.median(lengths)),
            "mean": round(float(lengths.mean()), 2),
            "max": int(lengths.max()),
            **{f"p{p}": float(np.percentile(lengths, p)) for p in pct},
        },
        "start_xyz": rng3(starts),
        "end_xyz": rng3(ends),
        "end_height": {f"p{p}": round(float(np.percentile(ends[:, 2], p)), 4) for p in pct}
        | {"min": round(float(ends[:, 2].min()), 4), "max": round(float(ends[:, 2].max()), 4)},
        "speed_10hz": {f"p{p}": round(float(np.percentile(speeds, p)), 4) for p in (5, 50, 95, 99)}
        | {"max": round(float(speeds.max()), 4)},
    }
