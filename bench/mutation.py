"""Mutation testing of the runtime: plant small bugs one at a time, see which tests notice.

Usage (from the repository root)::

    python bench/mutation.py                          # all targets, default tests per file
    python bench/mutation.py --files runtime/rotorloss/metrics.py runtime/rotorloss/outer_design.py
    python bench/mutation.py --files runtime/rotorloss/scenarios.py --functions summarize_flight
    python bench/mutation.py --max-per-file 15 --seed 3 --timeout 120
    python bench/mutation.py --list                   # print the mutants, run nothing

Each mutant is one small edit of one file:

* Python (runtime/rotorloss/*.py, by AST position): + <-> -, * <-> /,
  ** -> *, comparison flips (< <-> <=, > <-> >=, == <-> !=), a dropped unary
  minus, a numeric constant off by one (ints: n +- 1; floats: x 2 and + 1),
  ``and`` <-> ``or``.  Docstrings, strings and f-strings are left alone.
* C (runtime/rotorloss/csrc/*.c, by token): the same operator, comparison and
  constant mutations outside comments, strings and preprocessor lines.

The repository (working tree, or ``--git-head`` for the last commit) is copied
to a temporary directory; each mutant is written there and the relevant fast
tests (TESTS_FOR below, or ``--tests``) run against it with a timeout
(``pytest -x``, the copy first on PYTHONPATH, a private cache directory so C
mutants compile their own library).  A mutant is *killed* when the tests fail
or time out, *survives* when they pass; the score is killed / (killed +
survived).  Mutants that do not even import or compile count as killed (the
test suite reports them).  The unmutated copy must pass first.

Runs one mutant at a time (the machine's cores are shared); ``--jobs`` runs
more in parallel, each in its own copy.
"""
from __future__ import annotations

import argparse
import ast
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
RUNTIME = "runtime/rotorloss"

# The fast tests that should notice a bug in each file (seconds each, no long flights).
TESTS_FOR = {
    "metrics.py": ["tests/test_metrics.py"],
    "scenarios.py": ["tests/test_metrics.py", "tests/test_scenario_contracts.py", "tests/test_detection.py"],
    "simulator.py": ["tests/test_metrics.py", "tests/test_scenario_contracts.py", "tests/test_world_summary.py",
                     "tests/test_controller_contracts.py", "tests/test_outer_loop.py", "tests/test_controller.py"],
    "inner_design.py": ["tests/test_designs.py", "tests/test_robustness.py"],
    "outer_design.py": ["tests/test_documented_defaults.py", "tests/test_designs.py",
                        "tests/test_schedule.py", "-k", "outer or nominal or defaults or schedule"],
    "loopshaping.py": ["tests/test_loopshaping.py", "tests/test_hinfnorm.py", "tests/test_designs.py"],
    "failure_case.py": ["tests/test_runtime_contracts.py", "tests/test_exact_linearization.py",
                        "tests/test_designs.py", "tests/test_controller.py"],
    "vehicle.py": ["tests/test_vehicle.py", "tests/test_documented_ranges.py", "tests/test_plant_independent.py"],
    "native.py": ["tests/test_runtime.py", "tests/test_plant_independent.py", "tests/test_cache.py"],
    "design.py": ["tests/test_runtime_contracts.py", "tests/test_sparse_realization.py", "tests/test_controller.py",
                  "tests/test_outer_loop.py", "tests/test_detection.py", "tests/test_anti_windup.py", "tests/test_schedule.py"],
    "controller.py": ["tests/test_runtime_contracts.py", "tests/test_controller.py", "tests/test_outer_loop.py"],
    "cstruct.py": ["tests/test_runtime_contracts.py", "tests/test_controller.py"],
    "export.py": ["tests/test_export_contracts.py", "tests/test_export.py"],
    "csvlog.py": ["tests/test_csvlog_edges.py", "tests/test_outputs.py", "-k",
                  "edges or values or tables or blocks or large or finite or decimals or reads_back"],
    "cliargs.py": ["tests/test_documented_inputs.py", "tests/test_cli_robustness.py"],
    "limits.py": ["tests/test_documented_inputs.py", "tests/test_cli_robustness.py"],
    "world.c": ["tests/test_plant_independent.py", "tests/test_world_summary.py",
                "tests/test_scenario_contracts.py", "tests/test_controller_contracts.py", "tests/test_controller.py"],
    "world_plant.c": ["tests/test_plant_independent.py"],
    "rotorloss.c": ["tests/test_controller_contracts.py", "tests/test_controller.py", "tests/test_runtime_contracts.py",
                    "tests/test_detection.py", "tests/test_outer_loop.py", "tests/test_anti_windup.py",
                    "tests/test_schedule.py"],
}
# --sanitize: C mutants first run the flights built with -fsanitize=address,undefined
# (tests/c/fly_raw.c: the failure flight of tests/test_controller.py and the other
# paths of tests/test_sanitized_paths.py), so an out-of-bounds access or undefined
# behaviour that leaves the numbers unchanged still counts as killed.
SANITIZED_FLIGHTS = ["tests/test_sanitized_paths.py", "tests/test_controller.py::test_sanitized_flight"]

# Survivors that no test can kill because the program's behaviour does not change,
# keyed by (file name, the mutated line stripped, original, replacement); the
# reasons are in docs/testing.md.  A declared mutant that gets killed is reported.
EQUIVALENT = {
    ("cliargs.py", 'if key == "z" and v < lo:', "<", "<="):
        "reached only outside the range, and z = lo is inside it",
    ("cliargs.py", 'if scenario != "inner" and overrides.get("z", 1.0) <= 0:', "1.0", "2.0"):
        "any positive default passes the check",
    ("export.py", "umask = os.umask(0)", "0", "1"):
        "os.umask returns the previous mask whatever it sets; the next line restores it",
    ("inner_design.py", "factor: float = 1.1", "1.1", "2.1"):
        "the dataclass default is never used: design_inner_loop always passes factor",
    ("limits.py", 'lo, hi = RANGES[key or option.lstrip("-").replace("-", "_")]', "or", "and"):
        "check_range is only called with a key, and every key is its option's own name",
    ("vehicle.py", "raw = fh.read(MAX_FILE_BYTES + 1)", "1", "2"):
        "any read longer than the cap tells an oversized file",
    ("simulator.py", "stop.value = 1", "1", "2"):
        "the C loop stops on any non-zero flag",
    ("native.py", "warnings.warn(message, RuntimeWarning, stacklevel=3)", "3", "4"):
        "only the source line a warning is attributed to (the CLI prints the message alone)",
    ("loopshaping.py", "return control.ss(np.zeros((0, 0)), np.zeros((0, D.shape[1])),", "1", "0"):
        "with no states python-control takes the input count from D (B has no rows)",
    ("loopshaping.py", "return sv_max(0.0), 0.0", "0.0", "1.0"):
        "a static gain: the same singular value at every frequency, any of them its peak",
    ("loopshaping.py", "for _ in range(200):", "200", "199"):
        "an iteration cap the bisection never reaches (it converges in a few steps)",
    ("design.py", 'return {"RL_NK_MAX": max(1, max(i.nks for i in ins)),', "1", "2"):
        "a floor below every design's Ks order (7 and more)",
    ("design.py", '"RL_W1_NNZ_MAX": max(1, max(i.w1_row[i.nw1 + i.nw] for i in ins)),', "1", "2"):
        "a floor below every design's W1 entry count",
    ("design.py", "I.nw2 = W2A.shape[0] if W2A.size else 0", "0", "1"):
        "a W2 state with zero dynamics and no output weight: the same z, unfolded (rounding only)",
    ("design.py", "I.w2_folded = 1", "1", "0"):
        "W2 is already folded into Ks and N = I: the unfolded path forms the same z (rounding only)",
    ("loopshaping.py", "np.zeros((D.shape[0], 0)), D)", "0", "1"):
        "with no states python-control takes the output count from D (C has no columns)",
    ("loopshaping.py", "L = (1 - gamma ** 2) * np.eye(A.shape[0]) + X @ Z", "0", "1"):
        "A is square",
    ("native.py", "key = h.hexdigest()[:20]", "20", "19"):
        "a cache key one hex digit shorter (80 bits: collisions stay negligible)",
    ("native.py", "if proc.returncode != 0 or not tmp_out.is_file():", "or", "and"):
        "a failed compile leaves no output; a missing output then fails as OSError (exit 2) a line later",
    ("native.py", "RuntimeWarning, stacklevel=2)", "2", "3"):
        "only the source line a warning is attributed to (the CLI prints the message alone)",
    ("export.py", '(stage / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\\n")',
     "2", "3"):
        "JSON indentation",
    ("simulator.py", 'W.seed = wd.get("seed", 0)', "0", "1"):
        "the default seed's value: any fixed seed is as good (determinism is what is promised, and tested)",
    ("rotorloss.c", "if (e < end) do /* (a rotated loop: fewer instructions per entry at -Os) */", "<", "<="):
        "differs only for an empty row of a sparse block, and no design has one",
    ("rotorloss.c", "if (engage) ctl->att_boost = 1;", "1", "2"):
        "a flag read as true or false",
    ("world.c", "if (w->fail_rotor && !(w->t_fail > 0.0)) failed = 1; /* failed from the start */", ">", ">="):
        "at t_fail = 0 the loop marks the failure at its first sample, before any plant step",
    ("design.py", "z = np.exp(1j * np.logspace(-2, np.log10(np.pi / Ts), n_freq) * Ts)", "2", "1"):
        "where a consistency check's frequency grid starts (0.1 instead of 0.01 rad/s)",
    ("design.py", "z = np.exp(1j * np.logspace(-2, np.log10(np.pi / Ts), n_freq) * Ts)", "2", "3"):
        "where a consistency check's frequency grid starts (0.001 instead of 0.01 rad/s)",
    ("design.py", "n = A.shape[0]", "0", "1"):
        "A is square",
    ("design.py", "n = A.shape[0] if A.size else 0", "0", "1"):
        "A is square, and no Ks is static (the else is unreachable)",
    ("design.py", "if abs(lam[i].imag) <= 1e-14 * max(1.0, abs(lam[i])):", "<=", "<"):
        "a real eigenvalue's imaginary part is exactly 0, below the positive threshold either way",
    ("design.py", "li, vi = (lam[i], V[:, i]) if lam[i].imag > 0 else (lam[k], V[:, k])", ">", ">="):
        "a complex eigenvalue's imaginary part is never 0",
    ("world.c", "if (w->fail_rotor && !(w->t_fail > 0.0)) failed = 1; /* failed from the start */", "1", "0"):
        "the loop marks the failure at its first sample anyway, and a flight failed from the start "
        "starts with that rotor at 0 N",
    ("design.py", "if n == 0:", "0", "1"):
        "every Ks has six or more states: neither 0 nor 1",
    ("design.py", "@lru_cache(maxsize=64)", "64", "65"):
        "cache size only",
    ("design.py", "I.nks = KA.shape[0] if KA.size else 0", "0", "1"):
        "A is square (shape[1] = shape[0]), and the else is unreachable: every design's Ks has states",
    ("design.py", "I.nw1 = WA.shape[0] if WA.size else 0", "0", "1"):
        "A is square (shape[1] = shape[0]), and the else is unreachable: every W1 has states",
}


def survivors_in(log_text):
    """The mutants (as Mutant.describe() prints them) listed as survivors in a run's output."""
    out, inside = set(), False
    for line in log_text.splitlines():
        if line.startswith("survivors:"):
            inside = True
        elif inside and line.startswith("  "):
            out.add(line.strip().split("  [equivalent:")[0])
        elif inside:
            inside = False
    return out


def equivalence(m):
    """The declared reason ``m`` is equivalent, or None."""
    return EQUIVALENT.get((Path(m.path).name, m.source, m.original, m.replacement))
DEFAULT_C_TESTS = ["tests/test_plant_independent.py", "tests/test_outer_loop.py"]
SKIP_PY = {"__init__.py", "cli.py", "outputs.py", "defaults.py"}   # I/O and wiring: CLI tests cover them

PY_BINOPS = {ast.Add: ("+", "-"), ast.Sub: ("-", "+"), ast.Mult: ("*", "/"), ast.Div: ("/", "*"),
             ast.Pow: ("**", "*")}
PY_CMPOPS = {ast.Lt: ("<", "<="), ast.LtE: ("<=", "<"), ast.Gt: (">", ">="), ast.GtE: (">=", ">"),
             ast.Eq: ("==", "!="), ast.NotEq: ("!=", "==")}


@dataclass(frozen=True)
class Mutant:
    path: str          # repository-relative
    start: int         # character offsets into the file's text
    end: int
    original: str
    replacement: str
    line: int
    where: str = ""    # enclosing function (Python) or "" (C)
    source: str = ""   # the mutated line, stripped (what EQUIVALENT matches)

    def apply(self, text):
        assert text[self.start:self.end] == self.original, (self, text[self.start:self.end])
        return text[:self.start] + self.replacement + text[self.end:]

    def describe(self):
        fn = f" in {self.where}()" if self.where else ""
        return f"{self.path}:{self.line}{fn}: {self.original!r} -> {self.replacement!r}"


# -- Python mutants --------------------------------------------------------------

def _offsets(text):
    starts, pos = [0], 0
    for line in text.splitlines(keepends=True):
        pos += len(line)
        starts.append(pos)
    return lambda lineno, col: starts[lineno - 1] + col


def _docstring_nodes(tree):
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                out.add(id(first.value))
    return out


def _float_variants(value):
    if value == 0.0:
        return [1.0]
    return [value * 2.0, value + 1.0]


def python_mutants(path: str, text: str, functions=None):
    tree = ast.parse(text)
    off = _offsets(text)
    skip = _docstring_nodes(tree)
    in_fstring = {id(n) for j in ast.walk(tree) if isinstance(j, ast.JoinedStr) for n in ast.walk(j)}
    parents = {}
    for node in ast.walk(tree):
        for child in ast.iter_child_nodes(node):
            parents[id(child)] = node

    def enclosing(node):
        while id(node) in parents:
            node = parents[id(node)]
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                return node.name
        return ""

    out = []

    def add(node, a, b, original, replacement):
        fn = enclosing(node)
        if functions and fn not in functions:
            return
        out.append(Mutant(path, a, b, original, replacement, node.lineno, fn))

    def between(a, b, token):
        """Position of ``token`` in text[a:b], outside comments (first match)."""
        seg = text[a:b]
        seg = re.sub(r"#[^\n]*", lambda m: " " * len(m.group()), seg)
        i = seg.find(token)
        while i >= 0 and token in ("*", "<", ">", "/") and (
                seg[i + 1:i + 2] in ("*", "=", "/") or seg[i - 1:i] in ("*", "/")):
            i = seg.find(token, i + 2)
        return -1 if i < 0 else a + i

    for node in ast.walk(tree):
        if id(node) in in_fstring:
            continue
        if isinstance(node, ast.BinOp) and type(node.op) in PY_BINOPS:
            tok, rep = PY_BINOPS[type(node.op)]
            a = off(node.left.end_lineno, node.left.end_col_offset)
            b = off(node.right.lineno, node.right.col_offset)
            i = between(a, b, tok)
            if i >= 0:
                add(node, i, i + len(tok), tok, rep)
        elif isinstance(node, ast.Compare):
            left = node.left
            for op, right in zip(node.ops, node.comparators):
                if type(op) in PY_CMPOPS:
                    tok, rep = PY_CMPOPS[type(op)]
                    a = off(left.end_lineno, left.end_col_offset)
                    b = off(right.lineno, right.col_offset)
                    seg = text[a:b]
                    m = re.search(re.escape(tok) + r"(?![=<>])", seg)
                    if m and not (tok in ("<", ">") and seg[m.start() - 1:m.start()] in "<>"):
                        add(node, a + m.start(), a + m.end(), tok, rep)
                left = right
        elif isinstance(node, ast.BoolOp):
            tok, rep = ("and", "or") if isinstance(node.op, ast.And) else ("or", "and")
            a = off(node.values[0].end_lineno, node.values[0].end_col_offset)
            b = off(node.values[1].lineno, node.values[1].col_offset)
            m = re.search(rf"\b{tok}\b", text[a:b])
            if m:
                add(node, a + m.start(), a + m.end(), tok, rep)
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            a = off(node.lineno, node.col_offset)
            if text[a] == "-":
                add(node, a, a + 1, "-", "")
        elif (isinstance(node, ast.Constant) and id(node) not in skip and not isinstance(node.value, bool)
              and isinstance(node.value, (int, float))):
            a = off(node.lineno, node.col_offset)
            b = off(node.end_lineno, node.end_col_offset)
            src = text[a:b]
            if isinstance(node.value, int):
                variants = [node.value + 1] + ([node.value - 1] if node.value > 0 else [])
            else:
                variants = _float_variants(node.value)
            for v in variants:
                add(node, a, b, src, repr(v))
    out = list({(m.start, m.replacement): m for m in out}.values())
    out.sort(key=lambda m: (m.start, m.replacement))
    return out


# -- C mutants ---------------------------------------------------------------------

C_TOKEN = re.compile(r"""
    (?P<comment>/\*.*?\*/|//[^\n]*)
  | (?P<string>"(?:\\.|[^"\\])*"|'(?:\\.|[^'\\])*')
  | (?P<pre>^[ \t]*\#[^\n]*(?:\\\n[^\n]*)*)
  | (?P<number>(?<![\w.])(?:\d+\.\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?|\d+[eE][-+]?\d+|\d+)(?![\w.]))
  | (?P<op><=|>=|==|!=|&&|\|\||->|\+\+|--|\+=|-=|\*=|/=|<<|>>|[-+*/<>])
""", re.VERBOSE | re.DOTALL | re.MULTILINE)

C_OPS = {"+": "-", "-": "+", "*": "/", "/": "*", "<": "<=", "<=": "<", ">": ">=", ">=": ">",
         "==": "!=", "!=": "==", "&&": "||", "||": "&&"}


def c_mutants(path: str, text: str, functions=None):
    out = []
    for m in C_TOKEN.finditer(text):
        kind = m.lastgroup
        tok = m.group()
        if kind in ("comment", "string", "pre"):
            continue
        line = text.count("\n", 0, m.start()) + 1
        if kind == "op" and tok in C_OPS:
            before = text[:m.start()].rstrip()
            if tok == "*" and (before.endswith(("(", ",", "double", "int", "long", "char", "const"))
                               or re.search(r"(double|int|long|char|void|rl_\w+|const)\s*$", before)):
                continue   # pointer declarator or dereference, not a product
            if tok in ("-", "+") and (not before or before[-1] in "(=,?:[{<>+-*/!&|;" or before.endswith("return")):
                if tok == "-":   # unary minus: drop it
                    out.append(Mutant(path, m.start(), m.end(), tok, "", line))
                continue
            out.append(Mutant(path, m.start(), m.end(), tok, C_OPS[tok], line))
        elif kind == "number":
            line_text = text[text.rfind("\n", 0, m.start()) + 1:text.find("\n", m.end())]
            if (re.match(r"\s*(static\s+)?(const\s+)?(double|float|int|long|char|unsigned|rl_\w+)\b", line_text)
                    and text[:m.start()].rstrip().endswith("[")):
                continue   # an array size in a declaration
            if re.fullmatch(r"\d+", tok):
                v = int(tok)
                variants = [str(v + 1)] + ([str(v - 1)] if v > 0 else [])
            else:
                x = float(tok)
                variants = [repr(y) for y in _float_variants(x)]
            for v in dict.fromkeys(variants):
                out.append(Mutant(path, m.start(), m.end(), tok, v, line))
    return out


# -- running ------------------------------------------------------------------------

IGNORE = shutil.ignore_patterns(".git", ".venv", "out", "__pycache__", "*.egg-info", ".pytest_cache",
                                "*.so", "*.o", "*.png", "*.svg")


def make_copy(dest: Path, git_head: bool):
    if git_head:
        dest.mkdir(parents=True)
        archive = subprocess.run(["git", "-C", str(REPO), "archive", "HEAD"], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    else:
        shutil.copytree(REPO, dest, ignore=IGNORE)


def run_tests(copy: Path, tests, timeout, cache):
    env = {**os.environ, "PYTHONPATH": f"{copy / 'runtime'}{os.pathsep}{copy / 'tests'}",
           "ROTORLOSS_CACHE_DIR": str(cache), "PYTHONDONTWRITEBYTECODE": "1",
           "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    env.pop("ROTORLOSS_GENERATED_DIR", None)
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-W", "ignore", *tests]
    t0 = time.monotonic()
    try:
        proc = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.monotonic() - t0, ""
    tail = (proc.stdout.strip().splitlines() or [""])[-1]
    if proc.returncode == 0:
        return "survived", time.monotonic() - t0, tail
    failed = re.search(r"^FAILED (\S+)", proc.stdout, re.MULTILINE)
    return "killed", time.monotonic() - t0, failed.group(1) if failed else tail


def tests_for(path: str, override, sanitize=False):
    if override:
        return override
    name = Path(path).name
    if name in TESTS_FOR:
        tests = TESTS_FOR[name]
    else:
        tests = DEFAULT_C_TESTS if name.endswith(".c") else ["tests/test_runtime.py"]
    if sanitize and name.endswith(".c"):
        tests = [*SANITIZED_FLIGHTS, *tests]
    return tests


def parse_lines(spec):
    """'134-146,300' -> set of line numbers."""
    out = set()
    for part in spec.split(","):
        a, _, b = part.partition("-")
        out.update(range(int(a), int(b or a) + 1))
    return out


def collect(root, files, functions, max_per_file, seed, lines=None):
    mutants = []
    for rel in files:
        rng = random.Random(f"{seed}:{rel}")   # each file's sample independent of the others
        text = (root / rel).read_text()
        ms = c_mutants(rel, text) if rel.endswith(".c") else python_mutants(rel, text, functions)
        if lines:
            ms = [m for m in ms if m.line in lines]
        src = text.splitlines()
        ms = [replace(m, source=src[m.line - 1].strip()) for m in ms]
        if max_per_file and len(ms) > max_per_file:
            ms = sorted(rng.sample(ms, max_per_file), key=lambda m: m.start)
        mutants.extend(ms)
    return mutants


def default_files(root):
    py = sorted(p for p in (root / RUNTIME).glob("*.py") if p.name not in SKIP_PY)
    c = sorted((root / RUNTIME / "csrc").glob("*.c"))
    return [str(p.relative_to(root)) for p in py + c]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--files", nargs="+", help="repository-relative files to mutate (default: all targets)")
    ap.add_argument("--functions", nargs="+", help="Python: only mutate inside these functions")
    ap.add_argument("--lines", help="only mutate these lines, e.g. 134-146,300 (with one file)")
    ap.add_argument("--tests", nargs="+", help="pytest arguments per mutant (default: TESTS_FOR); "
                                               "put them last or after --")
    ap.add_argument("--max-per-file", type=int, default=0, help="random sample of at most N mutants per file")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=180.0, help="seconds per mutant run")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--git-head", action="store_true", help="mutate the last commit, not the working tree")
    ap.add_argument("--list", action="store_true", help="print the mutants and exit")
    ap.add_argument("--rerun", metavar="LOG",
                    help="run only the mutants listed as survivors in LOG (an earlier run's output), "
                         "e.g. after adding tests; combine with the same sampling options")
    ap.add_argument("--sanitize", action="store_true",
                    help="C mutants also fly once built with -fsanitize=address,undefined (a memory "
                         "error or undefined behaviour kills the mutant)")
    args = ap.parse_args(argv)
    started = time.monotonic()

    try:
        lines = parse_lines(args.lines) if args.lines else None
    except ValueError:
        print(f"mutation: --lines wants e.g. 134-146,300, got {args.lines!r}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="rotorloss-mutation-") as tmp:
        tmp = Path(tmp)
        copies = [tmp / "copy0"]
        make_copy(copies[0], args.git_head)
        root = copies[0]       # mutants are collected from what will be tested
        files = args.files or default_files(root)
        for f in files:
            if not (root / f).is_file():
                print(f"mutation: no such file {f}", file=sys.stderr)
                return 2
        mutants = collect(root, files, set(args.functions or ()), args.max_per_file, args.seed, lines)
        if args.rerun:
            try:
                wanted = survivors_in(Path(args.rerun).read_text())
            except OSError as e:
                print(f"mutation: cannot read --rerun {args.rerun}: {e.strerror}", file=sys.stderr)
                return 2
            mutants = [m for m in mutants if m.describe() in wanted]
            print(f"rerun: {len(mutants)} of the {len(wanted)} survivors in {args.rerun}", flush=True)
        if args.list:
            for m in mutants:
                print(m.describe())
            print(f"{len(mutants)} mutants")
            return 0
        if not mutants:
            print("mutation: no mutants in the selection", file=sys.stderr)
            return 2
        for k in range(1, max(1, args.jobs)):
            c = tmp / f"copy{k}"
            shutil.copytree(root, c)
            copies.append(c)
        cache = tmp / "cache"
        # baseline: the unmutated copy passes every test set we will use
        for tests in sorted({tuple(tests_for(m.path, args.tests, args.sanitize)) for m in mutants}):
            status, secs, info = run_tests(copies[0], list(tests), args.timeout, cache)
            print(f"baseline {' '.join(tests)}: {status} ({secs:.1f} s) {info}", flush=True)
            if status != "survived":
                print("mutation: the unmutated code fails its tests; fix that first", file=sys.stderr)
                return 1

        free = list(copies)
        results = [None] * len(mutants)

        def one(idx):
            copy = free.pop()
            m = mutants[idx]
            target = copy / m.path
            original = target.read_text()
            try:
                target.write_text(m.apply(original))
                results[idx] = run_tests(copy, tests_for(m.path, args.tests, args.sanitize), args.timeout, cache)
            finally:
                target.write_text(original)
                free.append(copy)
            status, secs, info = results[idx]
            print(f"[{idx + 1}/{len(mutants)}] {status:8s} {secs:5.1f} s  {m.describe()}"
                  + (f"  <- {info}" if status == "killed" else ""), flush=True)

        with ThreadPoolExecutor(max_workers=len(copies)) as pool:
            list(pool.map(one, range(len(mutants))))

    killed = sum(r[0] in ("killed", "timeout") for r in results)
    survivors = [m for m, r in zip(mutants, results) if r[0] == "survived"]
    equivalent = [m for m in survivors if equivalence(m)]
    stale = [m for m, r in zip(mutants, results) if r[0] != "survived" and equivalence(m)]
    print(f"\nmutation score: {killed}/{len(mutants)} killed = {100.0 * killed / len(mutants):.1f} %")
    if equivalent:
        rest = len(mutants) - len(equivalent)
        print(f"non-equivalent: {killed}/{rest} killed = {100.0 * killed / max(rest, 1):.1f} % "
              f"({len(equivalent)} survivors declared equivalent in EQUIVALENT)")
    for path in dict.fromkeys(m.path for m in mutants):
        ms = [r for m, r in zip(mutants, results) if m.path == path]
        k = sum(r[0] in ("killed", "timeout") for r in ms)
        print(f"  {path}: {k}/{len(ms)}")
    if survivors:
        print("survivors:")
        for m in survivors:
            why = equivalence(m)
            print(f"  {m.describe()}" + (f"  [equivalent: {why}]" if why else ""))
    if stale:
        print("declared equivalent but killed (the declaration is wrong or out of date):")
        for m in stale:
            print(f"  {m.describe()}")
    print(f"elapsed: {time.monotonic() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
