"""The repository and its models, as the tests see them."""

from __future__ import annotations

from pathlib import Path

from fourd_cosim.build import MODELS, sources_dir

REPO = Path(__file__).resolve().parents[2]


def models_with_sources(public_only: bool = False) -> list[str]:
    """Models whose variable table exists in fmu_sources/ (all of them once the project is complete)."""
    root = sources_dir()
    return [
        m
        for m, spec in MODELS.items()
        if (root / spec.folders[-1] / "variables.h").is_file() and (spec.public or not public_only)
    ]
