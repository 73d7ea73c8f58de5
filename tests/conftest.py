"""Shared fixtures, and the BLAS kernels every test runs with.

numpy picks OpenBLAS's kernels by CPU, and pinned bit-for-bit digests (a seeded controller run,
the lockstep HIL rounds) differ in their last bits between an AVX-512 machine's kernels and an
AVX2 one's. ``OPENBLAS_CORETYPE=Haswell`` (AVX2, on every x86-64 machine of this project) is set
here, before numpy is first imported, so a pinned value tests the code, not the machine.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_CORETYPE", "Haswell")  # before numpy: see the docstring

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

#: The authors' reference trajectories, beside the checkout in ../shared (tests skip without it).
REFERENCE = (
    Path(__file__).resolve().parents[2] / "shared" / "reference" / "authors_generator_200.npz"
)


@pytest.fixture(scope="session")
def kin():
    from rtctl.kinematics import PandaKinematics

    return PandaKinematics()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


#: The shipped model (tests that need it skip until it exists).
SHIPPED_ONNX = Path(__file__).resolve().parents[1] / "models" / "rt-traj100k.onnx"


@pytest.fixture(scope="session")
def rt_onnx(tmp_path_factory) -> Path:
    """An exported RT graph: the shipped one, or one exported from a seeded random model."""
    if SHIPPED_ONNX.is_file():
        return SHIPPED_ONNX
    torch = pytest.importorskip("torch")
    from export import checkpoint
    from export.model import RobotTrajectron
    from export.onnx import export

    d = tmp_path_factory.mktemp("rt_onnx")
    torch.manual_seed(0)
    checkpoint.save(d / "m.pt", RobotTrajectron().eval(), "rt", {"record": {"seed": 0}})
    export(d / "m.pt", d / "m.onnx")
    return d / "m.onnx"
