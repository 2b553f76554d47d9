"""Compile C sources of fmu_sources/ into a shared library for ctypes tests, with the project's warning
flags and -Werror (a test library must compile clean, as the FMUs do)."""

from __future__ import annotations

import ctypes
import subprocess
from pathlib import Path
from typing import Sequence

FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC")


def compile_shared(
    out: Path, sources: Sequence[Path], include: Sequence[Path] = (), extra: Sequence[str] = ()
) -> Path:
    """gcc ``sources`` into the shared library ``out``; the compiler's message if it fails."""
    cmd = ["gcc", *FLAGS, *extra, *(f"-I{d}" for d in include), *map(str, sources), "-o", str(out), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr}")
    return out


def compile_library(
    out: Path, sources: Sequence[Path], include: Sequence[Path] = (), extra: Sequence[str] = ()
) -> ctypes.CDLL:
    """compile_shared, then load it."""
    return ctypes.CDLL(str(compile_shared(out, sources, include, extra)))
