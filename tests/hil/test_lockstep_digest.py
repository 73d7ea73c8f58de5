"""The lockstep HIL run is pinned bit for bit: refactors of hil/ and rtctl/ must not change it.

The digests were taken before the "one home per concept" refactor (issue 13) and are kept
across it: every trial's record and every frame on the bus (a python-can log, bus time
stamps) for a short round per mode. A change in behaviour changes a digest; if it is
intended, say so in the commit and re-pin with ``python -m tests.hil.test_lockstep_digest``.

Every digest is taken with OpenBLAS's kernels fixed to ``Haswell`` (AVX2, which every x86-64
machine of this project has; tests/conftest.py sets it for the tests, ``__main__`` below for a
re-pin): numpy picks its BLAS/LAPACK kernels by CPU, and the teleop round differs in its last
bits between an AVX-512 machine's kernels and an AVX2 one's (measured: the trials of
``OPENBLAS_CORETYPE=Prescott`` differ from ``Haswell``, ``Zen`` and ``Sandybridge``, which
agree), so an unpinned digest tests the machine, not the code.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

if __name__ == "__main__":  # a re-pin: the kernels of tests/conftest.py, before numpy loads
    os.environ.setdefault("OPENBLAS_CORETYPE", "Haswell")

import pytest  # noqa: E402

from rtctl.models import shipped_path

pytest.importorskip("pybullet")
pytest.importorskip("can")

#: mode -> sha256 of (trials JSON, bus log), for ``lockstep_digest(mode)``.
PINNED = {
    "rt": "4440e4847b028d5c0b0c1f93d6e14a2ed0a7a830219946689cbdb36f3c620bd5",
    "maxent": "587a5f97208eb43f51f932ad0d6c8ec7659943cf695e7421706c78f01de88e84",
    "teleop": "f16f4b7f0d1b494fb0b7cc774621629b322c6c397e4fa55f676c1345b760b14c",
}

MODEL = shipped_path("rt-traj100k")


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
