"""Cost of one evaluation of the robust linearizing law (alpha and beta).

Side by side in one run, for one failure case:
  * generated C called in a C loop (compiled -O2),
  * the runtime's Python call (ctypes into the same C, preallocated buffers),
  * CasADi's interpreter: default call and Function.buffer(),
  * SymPy lambdify (numpy) of the same expressions,
plus the operation counts from generated/manifest.json.  Medians over
repeats; ratios against the C loop.  Usage: python bench/bench_inner_law.py [--rotor J]
"""
from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import timeit
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
GEN = REPO / "generated"


def median_us(fn, number, repeats):
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeats)) / number * 1e6


def c_loop_us(rotor, repeats):
    cc = shutil.which("cc") or shutil.which("gcc")
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "loop"
        subprocess.run([cc, "-O2", "-std=c99", f"-I{GEN}",
                        f'-DROTOR_API_HEADER="rotor{rotor}_api.h"',
                        f"-DROTOR_ALPHA=rotor{rotor}_alpha_eval", f"-DROTOR_BETA=rotor{rotor}_beta_eval",
                        str(REPO / "bench/c/loop_alpha_beta.c"), str(GEN / f"rotor{rotor}.c"),
                        "-lm", "-o", str(exe)], check=True)
        out = subprocess.run([str(exe), "200000", str(repeats)], check=True,
                             capture_output=True, text=True).stdout.split()
    return statistics.median(float(x) for x in out) / 1e3


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rotor", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    j = args.rotor

    import sympy as sp
    from derive.functions import failure_case_functions
    from rotorloss import Vehicle
    from rotorloss.native import GeneratedLibrary

    params = Vehicle.paper().params
    xh = np.array([0.075, 0.025, 0.03, 0.02, 0.738])
    manifest = {f["name"]: f for f in json.loads((GEN / "manifest.json").read_text())["functions"]}

    clib = GeneratedLibrary(backend="c")
    a_c, b_c = clib.function(f"rotor{j}_alpha"), clib.function(f"rotor{j}_beta")
    vm = GeneratedLibrary(backend="interpreter")
    fa, fb = vm.casadi_function(f"rotor{j}_alpha"), vm.casadi_function(f"rotor{j}_beta")
    bufs = []
    for f, n_out in ((fa, 3), (fb, 9)):
        buf, ev = f.buffer()
        ins = [np.array(xh), np.array(params)]
        out = np.zeros(n_out)
        buf.set_arg(0, memoryview(ins[0]))
        buf.set_arg(1, memoryview(ins[1]))
        buf.set_res(0, memoryview(out))
        bufs.append((ev, ins, out, buf))  # keep buf alive: ev points into it

    specs = {s.name: s for s in failure_case_functions(j)}
    syms = [s for sig in specs[f"rotor{j}_alpha"].inputs for s in sig.symbols_or_expr]
    la = sp.lambdify(syms, specs[f"rotor{j}_alpha"].outputs[0].symbols_or_expr, "numpy", cse=True)
    lb = sp.lambdify(syms, specs[f"rotor{j}_beta"].outputs[0].symbols_or_expr, "numpy", cse=True)
    args_flat = [*xh, *params]

    def run_buffers():
        for ev, *_keep in bufs:
            ev()

    r = args.repeats
    rows = [
        ("generated C, C loop (-O2)", c_loop_us(j, r)),
        ("runtime FailureCase call (ctypes)", median_us(lambda: (a_c(xh, params), b_c(xh, params)), 20000, r)),
        ("  of which the ctypes calls alone", median_us(lambda: (a_c._c(*a_c._ptrs), b_c._c(*b_c._ptrs)), 20000, r)),
        ("CasADi interpreter, Function.buffer()", median_us(run_buffers, 20000, r)),
        ("CasADi interpreter, default call", median_us(lambda: (fa(xh, params), fb(xh, params)), 2000, r)),
        ("SymPy lambdify (numpy, cse)", median_us(lambda: (la(*args_flat), lb(*args_flat)), 2000, r)),
    ]
    base = rows[0][1]
    ops = {q: manifest[f"rotor{j}_{q}"]["ops"] for q in ("alpha", "beta")}
    print(f"alpha + beta of rotor {j}, one evaluation; median of {r} repeats on this machine")
    print(f"operation counts (manifest): alpha {ops['alpha']['total']} {ops['alpha']['by_kind']}, "
          f"beta {ops['beta']['total']} {ops['beta']['by_kind']}")
    print(f"{'path':<42}{'time/eval':>14}{'x C loop':>10}")
    for name, us in rows:
        t = f"{us * 1e3:.0f} ns" if us < 1 else f"{us:.2f} us"
        print(f"{name:<42}{t:>14}{us / base:>10.1f}")


if __name__ == "__main__":
    main()
