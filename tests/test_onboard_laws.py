"""The onboard laws (generated/onboard/<precision>/) against SymPy at 40 digits.

The reference is the regular derivation (derive/linearization.py alpha and
beta, derive/failure.py allocation, derive/nominal.py law and output rates),
not the rewritten onboard expressions: an error in the constant extraction or
in the trigonometric normal form (derive/onboard.py, derive/trig_normal.py)
shows up here.  k comes from the compiled law_constants, itself checked
against SymPy.
"""
import ctypes
import json
import subprocess

import mpmath
import numpy as np
import pytest
import sympy as sp

from conftest import GCC_STRICT, REPO

GEN = REPO / "generated"
ONBOARD = GEN / "onboard"
MANIFEST = json.loads((GEN / "manifest.json").read_text())
FLAGS = {"double": [*GCC_STRICT], "float": [*GCC_STRICT, "-Wdouble-promotion"]}
CTYPE = {"double": np.float64, "float": np.float32}
PAPER = np.array([0.5, 9.81, 5.9e-3, 1.16e-2, 0.255, 2.4e-3, 6e-3, 6e-3, 1.5e-5, 3.13e-5])
DOUBLE_LIBM = {"sin", "cos", "tan", "sqrt", "fabs", "pow", "exp", "log", "atan2", "fmin", "fmax"}
N_FLOAT = 1000
N_DOUBLE = 40


def _shared_library(cc, sources, flags, include, out):
    subprocess.run([cc, *flags, "-O2", "-fPIC", "-shared", f"-I{include}", *map(str, sources),
                    "-o", str(out), "-lm"], check=True, capture_output=True, text=True)
    return ctypes.CDLL(str(out))


def _shim(tmp, header):
    src = tmp / "shim.c"
    src.write_text(f'#define ROTORLOSS_API\n#include "{header}"\n')
    return src


@pytest.fixture(scope="module")
def constants_lib(cc, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("law_constants")
    return _shared_library(cc, [_shim(tmp, "law_constants_api.h"), GEN / "law_constants.c"],
                           FLAGS["double"], GEN, tmp / "lc.so")


@pytest.fixture(scope="module", params=["double", "float"])
def onboard(request, cc, tmp_path_factory):
    precision = request.param
    tmp = tmp_path_factory.mktemp(f"onboard_{precision}")
    d = ONBOARD / precision
    lib = _shared_library(cc, [_shim(tmp, "rl_laws_api.h"), d / "rl_laws.c"],
                          FLAGS[precision], d, tmp / "rl.so")
    return precision, lib


def law_constants(lib, params):
    k = np.zeros(MANIFEST["onboard"]["nk"])
    p = np.ascontiguousarray(params, dtype=np.float64)
    assert lib.law_constants_eval(p.ctypes.data_as(ctypes.c_void_p),
                                  k.ctypes.data_as(ctypes.c_void_p)) == 0
    return k


def call(lib, name, dtype, inputs, out_sizes):
    ins = [np.ascontiguousarray(a, dtype=dtype) for a in inputs]
    outs = [np.zeros(n, dtype=dtype) for n in out_sizes]
    fn = getattr(lib, f"{name}_eval")
    fn.restype = ctypes.c_int
    rc = fn(*[a.ctypes.data_as(ctypes.c_void_p) for a in (*ins, *outs)])
    assert rc == 0
    return [o.astype(np.float64) for o in outs]


# -- the reference: the regular derivation, with mpmath at 40 digits ---------------
class Reference:
    """f(inputs, params) -> list of outputs (float64), evaluated at 40 digits."""

    def __init__(self, symbols, outputs):
        from derive import model
        self.fns = [sp.lambdify([*symbols, *model.PARAMS], o, modules="mpmath") for o in outputs]
        self.n_inputs = len(symbols)
        self.shapes = [o.shape for o in outputs]

    def __call__(self, values, params):
        args = [mpmath.mpf(float(x)) for x in (*values, *params)]
        with mpmath.workdps(40):
            return [np.array(f(*args).tolist(), dtype=float).reshape(-1, order="F")
                    for f, s in zip(self.fns, self.shapes)]


@pytest.fixture(scope="module")
def references():
    from derive import model
    from derive.linearization import InnerLinearization
    from derive.nominal import nominal_linearization
    refs = {}
    for j in (1, 2, 3, 4):
        il = InnerLinearization(j)
        alpha, beta, _ = il.robust_linearizing_law
        refs[f"rl_rotor{j}_law"] = Reference(il.states, [alpha, beta])
        refs[f"rl_rotor{j}_allocation"] = Reference(il.vehicle.inputs, [il.vehicle.thrusts])
    w, thrusts, h, rates, _ = nominal_linearization()
    refs["rl_nominal_law"] = Reference([*model.STATE, *w], [thrusts])
    refs["rl_nominal_outputs"] = Reference(model.STATE, [h, rates])
    return refs


SIGNATURES = {  # wrapper: (input sizes before k, output sizes)
    **{f"rl_rotor{j}_law": ((9,), (3, 9)) for j in (1, 2, 3, 4)},
    **{f"rl_rotor{j}_allocation": ((3,), (4,)) for j in (1, 2, 3, 4)},
    "rl_nominal_law": ((12, 4), (4,)),
    "rl_nominal_outputs": ((12,), (4, 4)),
}


def random_point(name, rng):
    """A realistic flight state (|phi|, |theta| <= 0.5 rad) and input of ``name``."""
    if name.endswith("_law") and name.startswith("rl_rotor"):
        # x_hat, then sin phi, cos phi, sin theta, cos theta (the caller's trig, numpy's here)
        phi, theta = rng.uniform(-0.5, 0.5, 2)
        return [np.array([phi, theta, *rng.uniform(-3, 3, 3),
                          np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)])]
    if name.endswith("_allocation"):
        return [np.array([rng.uniform(0, 10), rng.uniform(-0.3, 0.3), rng.uniform(-0.05, 0.05)])]
    x = np.concatenate([rng.uniform(-0.5, 0.5, 2), rng.uniform(-np.pi, np.pi, 1),
                        rng.uniform(-3, 3, 3), rng.uniform(-5, 5, 6)])
    return [x, rng.uniform(-5, 5, 4)] if name == "rl_nominal_law" else [x]


def test_contract_signatures_and_layout():
    header = (ONBOARD / "float" / "rl_laws_api.h").read_text()
    nk = MANIFEST["onboard"]["nk"]
    assert f"#define RL_LAW_NK {nk}\n" in header
    assert len(MANIFEST["onboard"]["k"]) == nk
    for j in (1, 2, 3, 4):
        assert (f"int rl_rotor{j}_law_eval(const casadi_real xt[9], const casadi_real k[RL_LAW_NK], "
                "casadi_real alpha[3], casadi_real beta[9])") in header
        assert (f"int rl_rotor{j}_allocation_eval(const casadi_real u[3], "
                "const casadi_real k[RL_LAW_NK], casadi_real f[4])") in header
    assert ("int rl_nominal_law_eval(const casadi_real x[12], const casadi_real w[4], "
            "const casadi_real k[RL_LAW_NK], casadi_real f[4])") in header
    assert ("int rl_nominal_outputs_eval(const casadi_real x[12], const casadi_real k[RL_LAW_NK], "
            "casadi_real y[4], casadi_real dy[4])") in header
    assert "double" not in header.split("#ifndef ROTORLOSS_RL_LAWS_API_H")[1]
    assert "#define casadi_real float" in (ONBOARD / "float" / "rl_laws.h").read_text()
    entry = next(f for f in MANIFEST["functions"] if f["name"] == "law_constants")
    assert entry["outputs"][0]["shape"] == [nk, 1] and entry["k"] == MANIFEST["onboard"]["k"]


def test_law_constants_match_sympy(constants_lib, rng):
    from derive import model
    from derive.onboard import onboard_laws
    table, _ = onboard_laws()
    ref = Reference([], [table.values])
    assert [c["value"] for c in MANIFEST["onboard"]["k"]] == [str(v) for v in table.values]
    for params in [PAPER, *(PAPER * rng.uniform(0.7, 1.4, 10) for _ in range(5))]:
        (exact,) = ref([], params)
        got = law_constants(constants_lib, params)
        np.testing.assert_allclose(got, exact, rtol=1e-14, atol=0)
    assert len(model.PARAMS) == 10


def test_float_object_references_no_double_math(cc, tmp_path):
    obj = tmp_path / "rl_laws.o"
    subprocess.run([cc, *FLAGS["float"], "-O2", "-c", str(ONBOARD / "float" / "rl_laws.c"),
                    "-o", str(obj)], check=True, capture_output=True, text=True)
    undefined = set(subprocess.run(["nm", "-u", str(obj)], check=True, capture_output=True,
                                   text=True).stdout.split()) - {"U"}
    assert not undefined & DOUBLE_LIBM, f"double libm calls in the float build: {undefined & DOUBLE_LIBM}"
    assert {"sinf", "cosf"} <= undefined, undefined


def test_float_build_rejects_a_double_literal(cc, tmp_path):
    """The -Wdouble-promotion gate itself works (so the float build passing it means something)."""
    src = tmp_path / "bad.c"
    src.write_text('#include <math.h>\nfloat f(float x) { return x * 0.5; }\n')
    proc = subprocess.run([cc, *FLAGS["float"], "-c", str(src), "-o", str(tmp_path / "bad.o")],
                          capture_output=True, text=True)
    assert proc.returncode != 0 and "double-promotion" in proc.stderr


def test_onboard_laws_match_sympy(onboard, constants_lib, references, rng):
    precision, lib = onboard
    dtype = CTYPE[precision]
    params = PAPER
    k = law_constants(constants_lib, params)
    n = N_FLOAT if precision == "float" else N_DOUBLE
    worst = {}
    for name, (in_sizes, out_sizes) in SIGNATURES.items():
        ref = references[name]
        for _ in range(n):
            vals = [v.astype(dtype).astype(np.float64) for v in random_point(name, rng)]
            got = call(lib, name, dtype, [*vals, k], out_sizes)
            exact = ref(np.concatenate(vals)[:ref.n_inputs], params)   # (the law's trig inputs left out)
            for g_, e_ in zip(got, exact):
                if precision == "double":   # the README's standard, as for the regular units
                    scale = max(np.max(np.abs(e_)), 1e-300)
                    assert np.allclose(g_, e_, rtol=1e-12, atol=1e-12 * scale), (name, vals, g_, e_)
                else:
                    err = np.abs(g_ - e_) / (1 + np.abs(e_))
                    worst[name] = max(worst.get(name, 0.0), float(err.max()))
                    assert np.all(err <= 1e-5), (name, vals, g_, e_, err.max())
    if worst:
        print("\nfloat: max |got - exact| / (1 + |exact|) per function:",
              {k_: f"{v:.2e}" for k_, v in worst.items()})


def test_onboard_division_count_is_per_angle_only():
    """Parameter-only divisions went into k: one sec per angle (and one versin) remain."""
    for f in MANIFEST["onboard"]["functions"]:
        assert f["ops"]["by_kind"].get("div", 0) <= 3, (f["name"], f["ops"])
