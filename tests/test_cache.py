"""The compile cache is verified, not trusted: a damaged entry is rebuilt once, with a warning."""
import os
import subprocess
import sys

import pytest

CHILD = """
import warnings, sys
warnings.simplefilter("always")
from rotorloss.native import flight_library, default_library
fl = flight_library("double")
lib = default_library()
print(fl.library_path)
print(lib.library_path)
"""


def run_child(env):
    return subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, env=env)


@pytest.mark.parametrize("damage", ["truncate", "garbage"])
def test_a_damaged_cached_library_is_rebuilt_with_one_warning(tmp_path, damage):
    env = {**os.environ, "ROTORLOSS_CACHE_DIR": str(tmp_path / "cache")}
    first = run_child(env)
    assert first.returncode == 0, first.stderr
    flight_so, laws_so = first.stdout.split()
    path = flight_so if damage == "truncate" else laws_so
    data = open(path, "rb").read()
    with open(path, "wb") as fh:
        fh.write(data[: len(data) // 3] if damage == "truncate" else b"\x7fELF" + b"\0" * 64)
    second = run_child(env)
    assert second.returncode == 0, second.stderr            # no SIGBUS, no crash
    assert second.stdout.split() == first.stdout.split()     # the same entry, rebuilt
    warnings = [ln for ln in second.stderr.splitlines() if "is unusable" in ln]
    assert len(warnings) == 1 and "rebuilding it" in warnings[0]
    assert open(path, "rb").read() == data or os.path.getsize(path) > len(data) // 2
    third = run_child(env)                                   # and now it is trusted again
    assert "is unusable" not in third.stderr
