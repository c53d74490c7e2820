"""Shared fixtures: plants are loaded once per test session (URDF parsing is the slow part)."""

from __future__ import annotations

import pytest

from evoplan_cli.plant import Plant, load_plant


@pytest.fixture(scope="session")
def ur5() -> Plant:
    return load_plant("ur5")
