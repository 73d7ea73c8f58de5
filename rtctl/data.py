"""The trajectory interchange format: reading, writing, checking, splitting (its summary
figures: :mod:`rtctl.datastats`).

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

Operator data (``rtctl generate --source operators``, :mod:`datagen.operators`) adds, all optional:
``user`` (SumT, 3) f32, the operator's input held at each tick (buttons in {-1, 0, 1}, or the
continuous style's twist [m/s]); per trajectory (N,) int64 ``style``, ``assist_mode`` and
``scene_family`` (codes: indices into :data:`OPERATOR_STYLES`, :data:`ASSIST_MODES`,
:data:`SCENE_FAMILIES`), ``operator_seed`` (the participant and round), ``goal_index``,
``switch_goal`` and ``grasped`` (rows of ``cubes``, -1: none), ``switch_tick`` (the first tick
aimed at the new goal, -1: no switch); ``success`` (N,) bool; ``cubes`` (N, M, 3) f32, the
cubes on the table (NaN rows pad to M); ``obstacles`` (N, B, 6) f32, the boxes on the table
(centre and half extents [m], base frame; NaN rows pad to B; only in data with the
``obstacles`` family). Split it with :func:`split` (:func:`operator_split`).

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
#: Optional fields: key -> (``"tick"``: (SumT, ...) or ``"traj"``: (N, ...), the trailing
#: shape (``None``: any length), the dtype kind: f float, i integer, b bool).
_OPTIONAL: dict[str, tuple[str, tuple[int | None, ...], str]] = {
    "joint_pos": ("tick", (7,), "f"),
    "joint_vel": ("tick", (7,), "f"),
    "reach_point": ("traj", (3,), "f"),
    "user": ("tick", (3,), "f"),
    "style": ("traj", (), "i"),
    "assist_mode": ("traj", (), "i"),
    "scene_family": ("traj", (), "i"),
    "operator_seed": ("traj", (), "i"),
    "goal_index": ("traj", (), "i"),
    "switch_goal": ("traj", (), "i"),
    "switch_tick": ("traj", (), "i"),
    "grasped": ("traj", (), "i"),
    "success": ("traj", (), "b"),
    "cubes": ("traj", (None, 3), "f"),
    "obstacles": ("traj", (None, 6), "f"),
}
_KINDS = {"f": ("f", "float"), "i": ("iu", "integer"), "b": ("b", "bool")}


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
            k: (v[rows] if _per_tick(k, v, self.ee.shape[0]) else v[indices])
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


def _per_tick(key: str, v: np.ndarray, n_ticks: int) -> bool:
    spec = _OPTIONAL.get(key)
    return spec[0] == "tick" if spec is not None else v.shape[0] == n_ticks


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
        _check_optional(path, k, v, ee.shape[0], n)
    if not np.all(np.isfinite(ee)):
        raise DataError(path, "field 'ee' holds NaN or inf")


def _check_optional(path: str | Path, k: str, v: np.ndarray, n_ticks: int, n: int) -> None:
    where, tail, kind = _OPTIONAL.get(k, ("traj", (3,), "f"))
    lead = n_ticks if where == "tick" else n
    ok = v.ndim == 1 + len(tail) and v.shape[0] == lead
    ok = ok and all(t is None or t == d for t, d in zip(tail, v.shape[1:], strict=True))
    if not ok:
        want = ", ".join(str(d) for d in (lead, *("M" if t is None else t for t in tail)))
        want += "" if tail else ","
        raise DataError(path, f"field '{k}' has shape {v.shape}, expected ({want})")
    kinds, name = _KINDS[kind]
    if v.dtype.kind not in kinds:
        raise DataError(path, f"field '{k}' has dtype {v.dtype}, expected {name}")


def shard_name(index: int) -> str:
    """The file name of a dataset directory's shard ``index``: ``shard-NNNNN.npz``."""
    return f"shard-{index:05d}.npz"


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
        extras = {k: _field(path, z, k) for k in _OPTIONAL if k in z.files}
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
