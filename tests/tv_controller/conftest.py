"""Shared fixtures for the tv_controller core tests."""

from __future__ import annotations

import numpy as np
import pytest

from tv_controller.params import ControllerParams, controller_array


@pytest.fixture(scope="session")
def vp():
    from tv_sim.params import load_params

    return load_params("paper")


@pytest.fixture(scope="session")
def carr(vp):
    return controller_array(vp, ControllerParams())


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
