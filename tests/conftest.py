"""Shared fixtures: built FMUs (cached by content hash). Shared code lives in tests/support/."""

from __future__ import annotations

from pathlib import Path

import pytest

from fourd_cosim.build import build_fmu

# Shared code lives in tests/support/; these names stay importable from here for the test files written
# before it existed (``from conftest import drive``). New code imports ``support.*``.
from support.fmu_driver import Driven, cleanup, drive  # noqa: F401
from support.models import REPO, models_with_sources  # noqa: F401


@pytest.fixture(scope="session")
def fmu_of():
    """fmu_of(model) -> path of the built FMU (built once per source change)."""
    cache: dict[str, Path] = {}

    def get(model: str) -> Path:
        if model not in cache:
            cache[model] = build_fmu(model)
        return cache[model]

    return get
