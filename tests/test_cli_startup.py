"""Commands start without importing what they do not use.

Timing is not asserted (the machine is shared and noisy); what is imported
is deterministic: each command runs in a fresh interpreter, which then
reports the heavy packages it loaded.  bench/bench_cli.py measures the times.
"""
import json
import subprocess
import sys

import numpy as np
import pytest

HEAVY = ("scipy", "control", "matplotlib", "PIL", "casadi", "sympy", "dask", "distributed", "jinja2")

PROBE = """
import contextlib, io, json, sys
from rotorloss import cli
out, err = io.StringIO(), io.StringIO()
with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
    try:
        code = cli.main(sys.argv[1:])
    except SystemExit as e:        # argparse's --help
        code = e.code
heavy = sorted({m.split(".")[0] for m in sys.modules} & set(%r))
print(json.dumps({"code": code, "heavy": heavy, "stdout": out.getvalue(), "stderr": err.getvalue()}))
""" % (HEAVY,)


def probe(*args, cwd):
    p = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True, cwd=cwd)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.splitlines()[-1])


@pytest.mark.parametrize("args", [["--help"], ["simulate", "--help"], ["campaign", "--help"],
                                  ["export", "--help"]])
def test_help_imports_nothing_heavy(args, tmp_path):
    r = probe(*args, cwd=tmp_path)
    assert r["code"] == 0 and "usage: rotorloss" in r["stdout"]
    assert r["heavy"] == []


@pytest.mark.parametrize("args", [["simulate", "--failed-rotor", "7"],
                                  ["simulate", "--failed-rotor", "2", "--duration", "-1"],
                                  ["simulate", "--failed-rotor", "2", "--scenario", "inner", "--target", "1,2,3"],
                                  ["info", "--failed-rotor", "0"],
                                  ["design", "--failed-rotor", "2", "--rate", "nan"]])
def test_refused_input_imports_nothing_heavy(args, tmp_path):
    r = probe(*args, cwd=tmp_path)
    assert r["code"] == 2 and r["stderr"].count("\n") == 1 and r["stderr"].startswith("rotorloss: ")
    assert r["heavy"] == []


def test_info_does_not_import_scipy_or_control(tmp_path):
    r = probe("info", "--failed-rotor", "2", cwd=tmp_path)
    assert r["code"] == 0 and "controllable: True (rank 5 of 5)" in r["stdout"]
    assert not {"scipy", "control", "matplotlib"} & set(r["heavy"]), r["heavy"]


def test_controllability_matrix_agrees_with_python_control():
    import control
    from rotorloss.cli import controllability_matrix
    from rotorloss.failure_case import FailureCase
    rng = np.random.default_rng(5)
    A, B = rng.standard_normal((5, 5)), rng.standard_normal((5, 2))
    np.testing.assert_allclose(controllability_matrix(A, B), control.ctrb(A, B), rtol=1e-12, atol=1e-12)
    # a double integrator driven through its acceleration is controllable, through nothing it is not
    A2 = np.array([[0.0, 1.0], [0.0, 0.0]])
    assert np.linalg.matrix_rank(controllability_matrix(A2, np.array([[0.0], [1.0]]))) == 2
    assert np.linalg.matrix_rank(controllability_matrix(A2, np.array([[1.0], [0.0]]))) == 1
    for j in (1, 2, 3, 4):
        A, B, _C = FailureCase(j).linearization()
        assert np.linalg.matrix_rank(controllability_matrix(A, B)) == np.linalg.matrix_rank(control.ctrb(A, B))


def test_the_packages_import_their_parts_when_asked_for(tmp_path):
    """``import rotorloss`` and ``import rotorloss.campaign`` load no numpy (the
    command line installs its signal handlers first: rotorloss._start), and
    their names and submodules are there when asked for, as an eager import
    left them; an unknown name is still an AttributeError."""
    code = """
import sys
import rotorloss, rotorloss.campaign
assert "numpy" not in sys.modules, "numpy loaded by the package inits"
from rotorloss import Vehicle, FailureCase
assert rotorloss.vehicle.Vehicle is Vehicle and rotorloss.failure_case.FailureCase is FailureCase
from rotorloss.campaign import Plan, dispersions, run_campaign
assert rotorloss.campaign.pool.run_local and rotorloss.campaign.plan.Plan is Plan
for pkg in (rotorloss, rotorloss.campaign):
    try:
        pkg.no_such_name
    except AttributeError as e:
        assert "no_such_name" in str(e)
    else:
        raise AssertionError("an unknown name was found")
assert {"Vehicle", "FailureCase"} <= set(dir(rotorloss))
print("ok")
"""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr
