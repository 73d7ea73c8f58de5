"""Shared fixtures."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="session")
def kin():
    from rtctl.kinematics import PandaKinematics

    return PandaKinematics()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
