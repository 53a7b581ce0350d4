"""The inner-loop images on disk (design._inner_image): a campaign worker that
finds them flies without python-control, and gets exactly what it would have
designed itself."""
import subprocess
import sys

import pytest

from rotorloss import design as dz
from rotorloss.vehicle import Vehicle

ARGS = ("double", Vehicle.paper(), 2, "parked", None, 1000.0, (("gyroscopic", True),), (0.85, 1.0, 1.15), 1)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ROTORLOSS_CACHE_DIR", str(tmp_path / "cache"))
    dz._inner_image.cache_clear()
    yield tmp_path / "cache" / "designs"
    dz._inner_image.cache_clear()


def test_a_stored_image_is_the_designed_one_bit_for_bit(cache):
    designed = dz._compute_inner_image(*ARGS)
    first = dz._inner_image(*ARGS)                 # designed, then stored
    assert first == designed and len(list(cache.glob("inner-*.bin"))) == 1
    dz._inner_image.cache_clear()
    again = dz._inner_image(*ARGS)                 # read back from disk
    assert again == designed


def test_an_altered_or_truncated_entry_is_designed_again(cache):
    designed = dz._compute_inner_image(*ARGS)
    dz._inner_image(*ARGS)
    (path,) = cache.glob("inner-*.bin")
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))
    dz._inner_image.cache_clear()
    assert dz._inner_image(*ARGS) == designed      # the hash no longer matched
    path.write_bytes(path.read_bytes()[:100])
    dz._inner_image.cache_clear()
    assert dz._inner_image(*ARGS) == designed      # nor the size


def test_the_key_follows_every_argument():
    base = dz._image_path(ARGS)
    for i, other in ((1, Vehicle.paper(m=0.51)), (2, 3), (4, 25.0), (6, ()), (7, (1.0,)), (8, 0)):
        args = list(ARGS)
        args[i] = other
        assert dz._image_path(tuple(args)) != base


def test_a_worker_with_the_images_flies_without_python_control(tmp_path):
    """Two fresh processes fly the same campaign flight: the first designs and
    stores, the second finds the images, imports neither python-control nor
    SciPy, and flies the same flight to the bit."""
    code = (
        "import sys, json\n"
        "from rotorloss.campaign.plan import Plan\n"
        "from rotorloss.campaign import dispersions as dsp, flight as fl\n"
        "plan = Plan(scenarios=['failure'], rotors=[2], n=1, seed=7, duration=8.0,"
        " dispersions=dsp.load('tolerance10'))\n"
        "row = fl.fly(plan.spec(0))\n"
        "print(json.dumps({'metrics': row['metrics'], 'control': 'control' in sys.modules,"
        " 'scipy': 'scipy' in sys.modules}))\n")
    env = {"ROTORLOSS_CACHE_DIR": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"}
    import json
    import os
    env = {**os.environ, **env}
    cold = json.loads(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                     text=True, check=True).stdout)
    warm = json.loads(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                     text=True, check=True).stdout)
    assert cold["control"] and not warm["control"] and not warm["scipy"]
    assert warm["metrics"] == cold["metrics"]
