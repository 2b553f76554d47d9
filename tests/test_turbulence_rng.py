"""The FMUs' generator (fmu_sources/common/fmu_rng.c, turbulence and sensor noise) against a Python transcription of the
published xoshiro256** / splitmix64 algorithms (prng.di.unimi.it) and against scipy.stats.norm.

The C file is compiled (-Werror) into a small shared library in a temporary folder and called
through ctypes.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import pytest
import scipy.stats
from support.clib import compile_library

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "fmu_sources" / "common"
MASK = (1 << 64) - 1


class FmuRng(ctypes.Structure):
    _fields_ = [
        ("s", ctypes.c_uint64 * 4),
        ("spare", ctypes.c_double),
        ("has_spare", ctypes.c_int32),
        ("reserved", ctypes.c_int32),
    ]


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    out = tmp_path_factory.mktemp("rng") / "librng.so"
    so = compile_library(out, [SRC / "fmu_rng.c"], extra=["-Wpedantic"])
    p = ctypes.POINTER(FmuRng)
    so.fmu_rng_seed.argtypes = [p, ctypes.c_uint64, ctypes.c_uint]
    so.fmu_rng_next.argtypes = [p]
    so.fmu_rng_next.restype = ctypes.c_uint64
    so.fmu_rng_uniform.argtypes = [p]
    so.fmu_rng_uniform.restype = ctypes.c_double
    so.fmu_rng_normal.argtypes = [p]
    so.fmu_rng_normal.restype = ctypes.c_double
    return so


# ---- Python transcription of the reference algorithms ------------------------------------------------


def splitmix64(x: int) -> tuple[int, int]:
    x = (x + 0x9E3779B97F4A7C15) & MASK
    z = x
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return x, z ^ (z >> 31)


def rotl(x: int, k: int) -> int:
    return ((x << k) | (x >> (64 - k))) & MASK


def xoshiro_next(s: list[int]) -> int:
    result = (rotl((s[1] * 5) & MASK, 7) * 9) & MASK
    t = (s[1] << 17) & MASK
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = rotl(s[3], 45)
    return result


def xoshiro_jump(s: list[int]) -> None:
    acc = [0, 0, 0, 0]
    for word in (0x180EC6D33CFD0ABA, 0xD5A61266F0C9392C, 0xA9582618E03FC9AA, 0x39ABDC4529B1661C):
        for b in range(64):
            if word & (1 << b):
                acc = [a ^ v for a, v in zip(acc, s)]
            xoshiro_next(s)
    s[:] = acc


def py_seeded(seed: int, stream: int) -> list[int]:
    x, s = seed, []
    for _ in range(4):
        x, z = splitmix64(x)
        s.append(z)
    for _ in range(stream):
        xoshiro_jump(s)
    return s


def c_seeded(lib, seed: int, stream: int) -> FmuRng:
    r = FmuRng()
    lib.fmu_rng_seed(ctypes.byref(r), seed, stream)
    return r


# ---- tests --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 23341, 2**32 - 1, 0xDEADBEEFCAFEF00D])
@pytest.mark.parametrize("stream", [0, 1, 3])
def test_integer_sequence_matches_the_reference_algorithm(lib, seed, stream):
    r = c_seeded(lib, seed, stream)
    s = py_seeded(seed, stream)
    assert list(r.s) == s
    assert [lib.fmu_rng_next(ctypes.byref(r)) for _ in range(200)] == [xoshiro_next(s) for _ in range(200)]


def test_splitmix64_matches_the_published_first_outputs():
    # splitmix64 from state 0: the first outputs of Vigna's reference splitmix64.c
    x, out = 0, []
    for _ in range(3):
        x, z = splitmix64(x)
        out.append(z)
    assert out == [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F]


def test_streams_differ_and_seeding_is_deterministic(lib):
    a = [c_seeded(lib, 7, k) for k in range(4)]
    assert len({tuple(r.s) for r in a}) == 4
    assert list(c_seeded(lib, 7, 2).s) == list(a[2].s)


def test_uniforms_lie_in_unit_interval_with_53_bit_resolution(lib):
    r = c_seeded(lib, 99, 0)
    s = py_seeded(99, 0)
    u = np.array([lib.fmu_rng_uniform(ctypes.byref(r)) for _ in range(5000)])
    assert np.all((u >= 0) & (u < 1))
    np.testing.assert_array_equal(u, [(xoshiro_next(s) >> 11) * 2.0**-53 for _ in range(5000)])


def test_normals_are_standard_normal(lib):
    r = c_seeded(lib, 2024, 1)
    z = np.array([lib.fmu_rng_normal(ctypes.byref(r)) for _ in range(200000)])
    assert abs(z.mean()) < 4 / np.sqrt(len(z))
    assert abs(z.std() - 1) < 4 * np.sqrt(0.5 / len(z))
    assert scipy.stats.kstest(z, "norm").pvalue > 1e-3
    # consecutive draws (the two halves of each polar pair included) are uncorrelated
    assert abs(np.corrcoef(z[:-1], z[1:])[0, 1]) < 4 / np.sqrt(len(z))
    assert abs(scipy.stats.kurtosis(z)) < 0.05
