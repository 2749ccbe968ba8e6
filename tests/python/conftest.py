"""Shared helpers of the Python tests: seeded generators (the seed printed on failure), the MASt3R case the C++
engine wrote, the repository's data and programs."""
from __future__ import annotations

import json
import os
import pathlib

import numpy as np
import pytest

BASE_SEED = int(os.environ.get("RAYSLAM_TEST_SEED", "20261212"))


@pytest.fixture
def rng(request):
    """A generator seeded from the test's name and RAYSLAM_TEST_SEED; the seed is printed when the test fails."""
    seed = (BASE_SEED * 1000003 + sum(ord(c) * 31 ** i for i, c in enumerate(request.node.name))) % 2**63
    print(f"seed {seed} (RAYSLAM_TEST_SEED={BASE_SEED})")
    return np.random.default_rng(seed)


def _source_dir() -> pathlib.Path:
    return pathlib.Path(os.environ.get("RAYSLAM_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))


@pytest.fixture
def shared_data():
    """../shared/data relative to the repository root; the test skips where it is absent."""
    d = _source_dir().parent / "shared" / "data"
    if not d.is_dir():
        pytest.skip(f"no shared data at {d}")
    return d


@pytest.fixture
def program():
    """Path of a built program (RAYSLAM_BIN_DIR), or a skip."""

    def find(name: str) -> str:
        d = os.environ.get("RAYSLAM_BIN_DIR")
        p = pathlib.Path(d) / name if d else None
        if not p or not p.exists():
            pytest.skip(f"{name} not built here (RAYSLAM_BIN_DIR={d})")
        return str(p)

    return find


@pytest.fixture(scope="session")
def mast3r_case():
    """The arrays make_mast3r_case wrote (RAYSLAM_MAST3R_CASE), as a dict of NumPy arrays."""
    d = os.environ.get("RAYSLAM_MAST3R_CASE")
    if not d or not (pathlib.Path(d) / "case.json").exists():
        pytest.skip("no MASt3R case (ctest writes it: make_mast3r_case)")
    manifest = json.loads((pathlib.Path(d) / "case.json").read_text())
    out = {}
    for name, m in manifest.items():
        dt = {"float32": np.float32, "float64": np.float64, "float16": np.float16, "int64": np.int64,
              "bool": np.bool_}[m["dtype"]]
        out[name] = np.fromfile(pathlib.Path(d) / f"{name}.bin", dtype=dt).reshape(m["shape"])
    return out
