"""Strict compilation of generated/, the embedding example, casadi.external."""
import json
import subprocess

import casadi as ca
import numpy as np
import pytest

from conftest import GCC_STRICT, REPO

GEN = REPO / "generated"
MANIFEST = json.loads((GEN / "manifest.json").read_text())
UNITS = sorted(MANIFEST["units"])


@pytest.mark.parametrize("unit", UNITS)
def test_each_c_file_compiles_strictly_on_its_own(unit, cc, tmp_path):
    subprocess.run([cc, *GCC_STRICT, "-c", str(GEN / f"{unit}.c"), "-o", str(tmp_path / "u.o")],
                   check=True, capture_output=True, text=True)


@pytest.mark.parametrize("unit", UNITS)
def test_each_api_header_compiles_strictly(unit, cc, tmp_path):
    src = tmp_path / "t.c"
    src.write_text(f'#include "{unit}_api.h"\nint main(void) {{ return 0; }}\n')
    subprocess.run([cc, *GCC_STRICT, f"-I{GEN}", str(src), str(GEN / f"{unit}.c"), "-lm",
                    "-o", str(tmp_path / "t")], check=True, capture_output=True, text=True)


def test_no_version_or_time_stamps():
    for p in (p for p in GEN.rglob("*") if p.is_file()):
        text = p.read_text(errors="replace") if p.suffix != ".casadi" else ""
        assert "casadi_version" not in text and "CasADi 3." not in text, p.name


def test_manifest_lists_every_function():
    names = [f["name"] for f in MANIFEST["functions"]]
    for j in (1, 2, 3, 4):
        for q in ("drift", "input_matrix", "decoupling", "alpha", "beta", "coords",
                  "linearization", "allocation", "equilibrium"):
            assert f"rotor{j}_{q}" in names
    assert "plant" in names
    assert MANIFEST["params"] == ["m", "g", "Ixx", "Izz", "l", "d", "kr", "kt", "IR", "b"]
    for f in MANIFEST["functions"]:
        assert f["ops"]["total"] > 0 and f["c_file"] in {u["c_file"] for u in MANIFEST["units"].values()}


def test_embed_example_agrees_with_runtime(cc, tmp_path, clib):
    from rotorloss import FailureCase
    exe = tmp_path / "embed"
    subprocess.run([cc, *GCC_STRICT, "-O2", f"-I{GEN}", str(REPO / "tests/c/embed_example.c"),
                    str(GEN / "rotor2.c"), str(GEN / "plant.c"), "-lm", "-o", str(exe)],
                   check=True, capture_output=True, text=True)
    xh = np.array([0.08, -0.05, 0.3, -0.2, 0.4])
    v = np.array([1.5, -2.0, 0.7])
    out = subprocess.run([str(exe)], input=" ".join(f"{x:.17g}" for x in [*xh, *v]), check=True,
                         capture_output=True, text=True).stdout
    rows = {line.split()[0]: np.array(line.split()[1:], dtype=float) for line in out.splitlines()}
    case = FailureCase(2, library=clib)
    u = case.robust_linearizing_law(xh, v)
    f = case.allocation(u)
    x = np.zeros(12)
    x[[0, 1, 3, 4, 5]] = [*xh[:4], xh[4] + case.r_bar]
    np.testing.assert_allclose(rows["r_bar"], case.r_bar, rtol=1e-15)
    np.testing.assert_allclose(rows["u"], u, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(rows["f"], f, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(rows["xdot"], clib.function("plant")(x, f, case.params), rtol=1e-13, atol=1e-12)


def test_loadable_with_casadi_external(cc, tmp_path, vmlib):
    """CasADi's own route: compile a unit, load with external(), compare with the VM."""
    so = tmp_path / "rotor3.so"
    subprocess.run([cc, "-O2", "-fPIC", "-shared", str(GEN / "rotor3.c"), "-o", str(so), "-lm"],
                   check=True, capture_output=True, text=True)
    params = np.array([0.5, 9.81, 5.9e-3, 1.16e-2, 0.255, 2.4e-3, 6e-3, 6e-3, 1.5e-5, 3.13e-5])
    xh = np.array([0.2, -0.1, 0.5, 0.3, -0.4])
    for q in ("alpha", "beta", "coords", "decoupling"):
        ext = ca.external(f"rotor3_{q}", str(so))
        interp = vmlib.casadi_function(f"rotor3_{q}")
        np.testing.assert_allclose(np.array(ext(xh, params)), np.array(interp(xh, params)),
                                   rtol=1e-14, atol=1e-14)
