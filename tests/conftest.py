"""Shared fixtures: the plate of tests/helpers.py and the CPU Taichi device."""

import pytest
from helpers import grid_plane


@pytest.fixture(scope="session")
def plane_mesh():
    return grid_plane()


@pytest.fixture(scope="session")
def taichi_cpu():
    from spraytaichi.compute import device

    return device.init("cpu")
