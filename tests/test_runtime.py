"""Runtime: compile cache, interpreter fallback, staleness warning, FailureCase."""
import shutil
import warnings

import control
import numpy as np
import pytest

from conftest import REPO
from rotorloss import FailureCase, native


def test_fallback_without_compiler(monkeypatch, tmp_path):
    monkeypatch.setenv("ROTORLOSS_CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setattr(native, "_WARNED", set())
    with pytest.warns(RuntimeWarning, match="no C compiler found"):
        lib = native.GeneratedLibrary(backend="auto")
    assert lib.backend == "interpreter"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # said once only
        native.GeneratedLibrary(backend="auto")
    with pytest.raises(native.GeneratedCodeError, match="no C compiler"):
        native.GeneratedLibrary(backend="c")


def test_backends_agree(clib, vmlib, rng):
    for j in (1, 2, 3, 4):
        c, vm = FailureCase(j, library=clib), FailureCase(j, library=vmlib)
        for _ in range(5):
            xh = rng.uniform(-1, 1, 5)
            for q in ("alpha", "beta", "coords", "decoupling", "drift", "input_matrix"):
                np.testing.assert_allclose(getattr(c, q if q != "decoupling" else "decoupling_matrix")(xh),
                                           getattr(vm, q if q != "decoupling" else "decoupling_matrix")(xh),
                                           rtol=1e-13, atol=1e-13)


def _copy_generated(tmp_path):
    gen = tmp_path / "generated"
    shutil.copytree(REPO / "generated", gen)
    shutil.copytree(REPO / "derive", tmp_path / "derive",
                    ignore=shutil.ignore_patterns("__pycache__"))
    return gen


def test_stale_generated_warns(tmp_path, monkeypatch):
    gen = _copy_generated(tmp_path)
    (tmp_path / "derive" / "model.py").write_text("# edited\n")
    monkeypatch.setattr(native, "_WARNED", set())
    monkeypatch.setenv("ROTORLOSS_CACHE_DIR", str(tmp_path / "cache"))
    with pytest.warns(RuntimeWarning, match="make generate"):
        native.GeneratedLibrary(gen_dir=gen)


def test_fresh_generated_does_not_warn(tmp_path, monkeypatch):
    gen = _copy_generated(tmp_path)
    monkeypatch.setattr(native, "_WARNED", set())
    monkeypatch.setenv("ROTORLOSS_CACHE_DIR", str(tmp_path / "cache"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        native.GeneratedLibrary(gen_dir=gen)


def test_cache_rebuilds_when_sources_change(tmp_path, monkeypatch):
    gen = _copy_generated(tmp_path)
    monkeypatch.setenv("ROTORLOSS_CACHE_DIR", str(tmp_path / "cache"))
    first = native.GeneratedLibrary(gen_dir=gen, backend="c").library_path
    again = native.GeneratedLibrary(gen_dir=gen, backend="c").library_path
    assert first == again
    c = gen / "plant.c"
    c.write_text(c.read_text() + "\n/* touched */\n")
    assert native.GeneratedLibrary(gen_dir=gen, backend="c").library_path != first


def test_missing_generated_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("ROTORLOSS_GENERATED_DIR", str(tmp_path))
    with pytest.raises(native.GeneratedCodeError, match="make generate"):
        native.generated_dir()


def test_failure_case_face(clib):
    case = FailureCase(2, library=clib)
    sys = case.state_space()
    assert isinstance(sys, control.StateSpace)
    assert sys.nstates == 5 and sys.ninputs == 3 and sys.noutputs == 3
    assert case.r_bar == pytest.approx(0.5 * 9.81 * 2.4e-3 / 6e-3)
    assert case.input_names == ("u_f", "tau_q", "tau_r")
    assert FailureCase(1, library=clib).input_names == ("u_f", "tau_p", "tau_r")
    with pytest.raises(ValueError, match="1, 2, 3 or 4"):
        FailureCase(5, library=clib)
    with pytest.raises(ValueError, match="input of size"):
        case.alpha(np.zeros(4))
    with pytest.raises(ValueError, match="input of size 1"):
        case.alpha(np.zeros(1))  # no silent broadcast
