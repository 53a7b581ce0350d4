import os
import shutil
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
GCC_STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wno-unused-parameter"]


def pytest_addoption(parser):
    parser.addoption("--update-golden", action="store_true",
                     help="regenerate generated/ in place instead of diffing against it")


@pytest.fixture(scope="session")
def cc():
    path = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if path is None:
        pytest.skip("no C compiler")
    return path


@pytest.fixture(scope="session")
def fly_raw(cc, tmp_path_factory):
    """tests/c/fly_raw.c with the world and the controller under ASan/UBSan (built once)."""
    from sanitized_world import build_fly_raw
    return build_fly_raw(cc, tmp_path_factory.mktemp("asan") / "fly")


@pytest.fixture(scope="session")
def registry():
    """All generated functions with their SymPy expressions (derive/)."""
    from derive.functions import all_functions
    return {f.name: f for f in all_functions()}


@pytest.fixture(scope="session")
def clib():
    from rotorloss.native import GeneratedLibrary
    return GeneratedLibrary(backend="c")


@pytest.fixture(scope="session")
def vmlib():
    from rotorloss.native import GeneratedLibrary
    return GeneratedLibrary(backend="interpreter")


@pytest.fixture
def rng():
    return np.random.default_rng(20140201)
