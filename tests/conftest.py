"""Shared fixtures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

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
