"""Fixtures of the simulation tests."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def panda_cell():
    from impactctl.robot import load_robot

    return load_robot("panda")


@pytest.fixture(scope="session")
def dual_cell():
    from impactctl.robot import load_robot

    return load_robot("dual_panda")
