"""Shared fixtures: built FMUs (cached by content hash). Shared code lives in tests/support/."""

from __future__ import annotations

from pathlib import Path

import pytest

from fourd_cosim.build import build_fmu


@pytest.fixture(scope="session")
def fmu_of():
    """fmu_of(model) -> path of the built FMU (built once per source change)."""
    cache: dict[str, Path] = {}

    def get(model: str) -> Path:
        if model not in cache:
            cache[model] = build_fmu(model)
        return cache[model]

    return get
