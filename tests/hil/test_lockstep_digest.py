"""The lockstep HIL run is pinned bit for bit: refactors of hil/ and rtctl/ must not change it.

The digests were taken before the "one home per concept" refactor (issue 13) and are kept
across it: every trial's record and every frame on the bus (a python-can log, bus time
stamps) for a short round per mode. A change in behaviour changes a digest; if it is
intended, say so in the commit and re-pin with ``python -m tests.hil.test_lockstep_digest``.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from pathlib import Path

import pytest

pytest.importorskip("pybullet")
pytest.importorskip("can")

#: mode -> sha256 of (trials JSON, bus log), for ``lockstep_digest(mode)``.
PINNED = {
    "rt": "f4129b09db23b0d3fdfb126f6df600e7013ba30bda9f7fb94da6780e95893903",
    "maxent": "9ee45ea267bb4f8ee4ff4c037fee820271ce309a555193b17a5b86073229b59f",
    "teleop": "dd580330a2c63ce9c6a36eb19da20300ce548274dd7385ed0eaf686d8f3e0aca",
}

MODEL = Path(__file__).resolve().parents[2] / "models" / "rt-traj100k.onnx"


def lockstep_digest(mode: str) -> str:
    """sha256 of a short lockstep round's trials and its whole bus log (seed 5, 2.5 s trials)."""
    from hil.run import RunConfig, run

    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "bus.log"
        cfg = RunConfig(
            mode=mode, model=str(MODEL), rounds=1, seed=5, max_trial_s=2.5, log=str(log)
        )
        res = run(cfg).to_dict()
        h = hashlib.sha256(json.dumps(res["trials"], sort_keys=True).encode())
        h.update(log.read_bytes())
    return h.hexdigest()


@pytest.mark.parametrize(
    "mode",
    [  # teleop (~5 s) stays in the fast inner loop as the canary
        pytest.param("rt", marks=pytest.mark.slow),
        pytest.param("maxent", marks=pytest.mark.slow),
        "teleop",
    ],
)
def test_lockstep_run_is_bit_identical_to_the_pinned_one(mode):
    assert lockstep_digest(mode) == PINNED[mode]


if __name__ == "__main__":
    for m in sorted(PINNED):
        print(f'    "{m}": "{lockstep_digest(m)}",')
