"""Level 2: compiled C (and the CasADi interpreter) against SymPy, to 1e-12.

SymPy is evaluated with mpmath at 40 digits, so the reference is exact to
double precision; the C must match it to 1e-12 relative to the output's scale.
"""
import mpmath
import numpy as np
import pytest
import sympy as sp

from rotorloss import Vehicle

N_POINTS = 12


def random_inputs(spec, rng):
    vals = []
    paper = Vehicle.paper().params
    for s in spec.inputs:
        n = len(s.symbols_or_expr)
        if s.name == "params":
            v = paper * rng.uniform(0.7, 1.4, n)
        elif s.name == "xh":
            v = np.concatenate([rng.uniform(-1.2, 1.2, 2), rng.uniform(-3, 3, 3)])
        elif s.name == "x":
            v = np.concatenate([rng.uniform(-1.2, 1.2, 3), rng.uniform(-3, 3, 3), rng.uniform(-5, 5, 6)])
        elif s.name == "f":
            v = rng.uniform(0.0, 5.0, n)
            v[rng.integers(n)] = 0.0  # a stopped rotor: w = 0
        elif s.name == "w":  # nominal law: commanded (phi, theta, psi, z)''
            v = rng.uniform(-5, 5, n)
        else:  # u
            v = np.array([rng.uniform(2, 12), rng.uniform(-0.3, 0.3), rng.uniform(-0.05, 0.05)])
        vals.append(v)
    return vals


def exact(spec, vals):
    symbols = [sym for s in spec.inputs for sym in s.symbols_or_expr]
    numbers = [float(x) for v in vals for x in v]
    outs = []
    with mpmath.workdps(40):
        for s in spec.outputs:
            f = sp.lambdify(symbols, s.symbols_or_expr, modules="mpmath")
            outs.append(np.array(f(*numbers).tolist(), dtype=float).reshape(s.shape))
    return outs


def close(actual, expected):
    scale = max(np.max(np.abs(expected)), 1e-300)
    return np.allclose(actual, expected, rtol=1e-12, atol=1e-12 * scale)


@pytest.mark.parametrize("backend", ["clib", "vmlib"])
def test_every_function_matches_sympy(registry, backend, request, rng):
    lib = request.getfixturevalue(backend)
    assert set(registry) == set(lib.entries), "manifest and registry disagree"
    for name, spec in registry.items():
        fn = lib.function(name)
        for _ in range(N_POINTS if backend == "clib" else 3):
            vals = random_inputs(spec, rng)
            got = fn(*vals)
            got = got if isinstance(got, tuple) else (got,)
            for g_, e_, s in zip(got, exact(spec, vals), spec.outputs):
                g_ = np.asarray(g_).reshape(s.shape)
                assert close(g_, e_), f"{name}.{s.name} at {vals}: {g_} != {e_}"
