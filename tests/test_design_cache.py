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


# -- the built designs, once per process (design.build_design) ------------------------------

def test_a_design_built_again_is_the_same_bytes_in_a_struct_of_its_own():
    """The same arguments give the bytes a fresh build gives (design._build_design,
    the code before the cache), each in its own struct: a caller that changes
    its copy (the simulator sets det_enable per flight) changes no other."""
    import ctypes
    from rotorloss.outer_design import NominalDesign
    v = Vehicle.paper()
    args = dict(vehicle=v, rate_hz=1000.0, precision="double", inner="parked", crossover=None, outer=None,
                nominal=NominalDesign(), weights=None, detector=None, tau_motor_model=0.015)
    fresh = bytes(dz._build_design(**args).struct)
    a, b = dz.build_design(**args), dz.build_design(**args)
    assert bytes(a.struct) == bytes(b.struct) == fresh
    assert ctypes.addressof(a.struct) != ctypes.addressof(b.struct)
    a.struct.det_enable = 1 - a.struct.det_enable
    assert bytes(b.struct) == fresh and bytes(dz.build_design(**args).struct) == fresh
    heavier = dz.build_design(**{**args, "vehicle": v.replace(m=v.m * 1.1)})
    assert bytes(heavier.struct) != fresh


def _drifting(gain, value):
    """A nominal law, compared by identity, whose ``gain`` a test changes
    between calls (``law.value``)."""
    from rotorloss.outer_design import NominalDesign
    base = NominalDesign().gains()

    class Drifting:
        def gains(self):
            return {**base, gain: self.value}

    law = Drifting()
    law.value = value
    return law


def test_an_argument_compared_by_identity_is_built_each_time():
    """A nominal design that is not a value (no frozen dataclass) is not a key:
    what it says at each call is what the design holds."""
    d = _drifting("kp_pos", 1.0)
    first = dz.build_design(Vehicle.paper(), nominal=d).struct.kp_pos
    d.value = 2.0
    assert (first, dz.build_design(Vehicle.paper(), nominal=d).struct.kp_pos) == (1.0, 2.0)


def test_a_value_holding_an_identity_compared_object_is_built_each_time():
    """The check goes all the way down: a frozen law whose base is a mutable
    object is no key either (its base may change between calls)."""
    from rotorloss.campaign.flight import _CoastingNominal
    d = _drifting("kd_att", 0.5)
    first = dz.build_design(Vehicle.paper(), nominal=_CoastingNominal(d)).struct.kd_att
    d.value = 0.9
    assert (first, dz.build_design(Vehicle.paper(), nominal=_CoastingNominal(d)).struct.kd_att) == (0.5, 0.9)


def test_a_plain_subclass_of_a_frozen_design_is_built_each_time():
    """A subclass that is not itself a frozen dataclass can keep writable
    attributes that are no fields (and a float subclass may carry more than
    its value): neither is a key."""
    import numpy as np
    from rotorloss.outer_design import NominalDesign

    class Tuned(NominalDesign):   # its setting a class attribute: no instance state at all
        kd = 0.5

        def gains(self):
            return {**super().gains(), "kd_att": type(self).kd}

    n = Tuned()
    first = dz.build_design(Vehicle.paper(), nominal=n).struct.kd_att
    Tuned.kd = 0.9
    assert (first, dz.build_design(Vehicle.paper(), nominal=n).struct.kd_att) == (0.5, 0.9)

    class Stateful(NominalDesign):   # state of its own beside the fields
        def gains(self):
            return {**super().gains(), "kd_att": self.kd}

    m = Stateful()
    object.__setattr__(m, "kd", 0.5)
    first = dz.build_design(Vehicle.paper(), nominal=m).struct.kd_att
    object.__setattr__(m, "kd", 0.9)
    assert (first, dz.build_design(Vehicle.paper(), nominal=m).struct.kd_att) == (0.5, 0.9)
    assert dz._canonical(np.float64(1.0)) is None and dz._canonical(1.0) is not None


def test_equal_but_different_arguments_are_different_keys():
    """-0.0 and 0.0, 30 and 30.0, 1 and True compare equal in Python; a
    design built for one is not handed out for the other (its bytes, or its
    recorded crossover, would differ from a fresh build's)."""
    v = Vehicle.paper()
    zero, negzero = v.replace(f_min=0.0), v.replace(f_min=-0.0)
    dz.build_design(zero)
    got = dz.build_design(negzero)
    assert bytes(got.struct) == bytes(dz._build_design(negzero, 1000.0, "double", "parked", None, None, None,
                                                        None, None, 0.015).struct)
    assert dz._design_key({"crossover": 30}) != dz._design_key({"crossover": 30.0})
    assert dz._design_key({"rate_hz": 1}) != dz._design_key({"rate_hz": True})
    dz.build_design(inner="full", crossover=30.0)
    assert type(dz.build_design(inner="full", crossover=30).crossover) is int


def test_the_coasting_law_is_a_value():
    """Two campaign flights' coasting laws on one base are equal (one design per worker)."""
    from rotorloss.campaign.flight import _CoastingNominal
    from rotorloss.outer_design import NominalDesign
    assert _CoastingNominal() == _CoastingNominal(NominalDesign())
    assert hash(_CoastingNominal()) == hash(_CoastingNominal())
    assert dz._design_key({"nominal": _CoastingNominal()}) is not None
    assert _CoastingNominal().gains()["kp_pos"] == 0.0
