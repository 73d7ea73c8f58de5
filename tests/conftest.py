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
