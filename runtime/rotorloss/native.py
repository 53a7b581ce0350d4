"""Load the generated control laws: compiled C (fast path) or CasADi's VM.

* generated/ is found next to the package (editable install / checkout) or
  at $ROTORLOSS_GENERATED_DIR.
* The C sources are compiled once with the system C compiler (``$ROTORLOSS_CC``,
  ``$CC``, ``cc``, ``gcc`` or ``clang``; ``-O3``) into a cache directory
  ($ROTORLOSS_CACHE_DIR, default ~/.cache/rotorloss) keyed by a hash of the
  sources, flags and compiler, so an edit of generated/ rebuilds.
* Calls go through ctypes into the array-in/array-out wrappers with
  preallocated numpy buffers (a few microseconds a call, not CasADi's ~30 us).
* Without a compiler it says so once and evaluates the same expression graphs
  (generated/<unit>.casadi) in CasADi's interpreter via Function.buffer().
"""
from __future__ import annotations

import ctypes
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
import warnings
from contextlib import suppress
from functools import lru_cache
from pathlib import Path

import numpy as np

PACKAGE_DIR = Path(__file__).resolve().parent
CSRC_DIR = PACKAGE_DIR / "csrc"
# -fno-math-errno: sqrt becomes one instruction and sin/cos of one angle one sincos
# call (the same IEEE results: errno is all it drops; never -ffast-math or -march);
# -ffp-contract=off: no a * b + c fused, whatever the compiler's default (GCC's
# is off in ISO C mode, Clang's on), so every build rounds every operation; the
# flight library adds VECTOR_FLAGS where the machine has AVX2, below
CODE_FLAGS = ("-O3", "-std=c99", "-fno-math-errno", "-ffp-contract=off")  # what the code means
CFLAGS = CODE_FLAGS + ("-fPIC", "-shared")
_WARNED = set()


class GeneratedCodeError(RuntimeError):
    """generated/ is missing or unusable."""


def _warn_once(key, message):
    if key not in _WARNED:
        _WARNED.add(key)
        warnings.warn(message, RuntimeWarning, stacklevel=3)


def generated_dir() -> Path:
    env = os.environ.get("ROTORLOSS_GENERATED_DIR")
    path = Path(env) if env else PACKAGE_DIR.parent.parent / "generated"
    if not (path / "manifest.json").is_file():
        raise GeneratedCodeError(
            f"no generated control laws at {path} (manifest.json missing); run `make generate` "
            "or set ROTORLOSS_GENERATED_DIR")
    return path


def load_manifest(gen_dir: Path | None = None) -> dict:
    gen_dir = gen_dir or generated_dir()
    return json.loads((gen_dir / "manifest.json").read_text())


def derive_digest(derive_dir: Path, spec: dict) -> str:
    """Recompute the manifest's derive/ hash (same rule as derive/codegen.py)."""
    h = hashlib.new(spec["algorithm"])
    files = sorted({p for pat in spec["patterns"] for p in derive_dir.glob(pat)})
    for p in files:
        h.update(p.relative_to(derive_dir).as_posix().encode() + b"\0")
        h.update(p.read_bytes() + b"\0")
    return h.hexdigest()


def check_fresh(gen_dir: Path, manifest: dict) -> bool:
    """Warn (once) when generated/ is stale against a derive/ beside it."""
    derive_dir = gen_dir.parent / "derive"
    if not derive_dir.is_dir():
        return True
    if derive_digest(derive_dir, manifest["derive_hash"]) != manifest["derive_hash"]["digest"]:
        _warn_once("stale", f"{gen_dir} is stale against {derive_dir} (hash mismatch): "
                            "run `make generate`")
        return False
    return True


def find_compiler() -> str | None:
    for cand in (os.environ.get("ROTORLOSS_CC"), os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand:
            path = shutil.which(cand)
            if path:
                return path
            if cand == os.environ.get("ROTORLOSS_CC"):
                return None  # an explicit choice that does not exist: no fallback search
    return None


def cache_dir() -> Path:
    env = os.environ.get("ROTORLOSS_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "rotorloss"


def _shim_source(manifest) -> str:
    """One translation unit that exports every *_eval wrapper."""
    lines = ["/* rotorloss runtime shim: exports the generated wrappers. */",
             "#define ROTORLOSS_API"]
    lines += [f'#include "{u["api_header"]}"' for u in manifest["units"].values()]
    return "\n".join(lines) + "\n"


# set in the environment of what run_group starts: a run_group inside it (a
# training run's own compile) stays in its process group, which is killed whole
GROUP_ENV = "ROTORLOSS_PROCESS_GROUP"


def run_group(cmd, timeout=None, env=None, **kw):
    """subprocess.run(cmd, capture_output=True) in a process group of its
    own, killed whole if this process is interrupted (SIGINT/SIGTERM raise
    here) or the timeout passes: a compiler driver's cc1, or a training run
    and the compiles it starts (which stay in its group), are not left
    running.  Returns the CompletedProcess; raises subprocess.TimeoutExpired
    like subprocess.run."""
    import signal
    nested = bool(os.environ.get(GROUP_ENV))   # inside a group run_group made: stay in it
    env = {**(os.environ if env is None else env), GROUP_ENV: "1"}
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=not nested,
                          env=env, **kw) as p:
        try:
            out, err = p.communicate(timeout=timeout)
        except BaseException:
            try:
                if nested:
                    p.kill()
                else:
                    os.killpg(p.pid, signal.SIGKILL)
            except OSError:
                pass
            raise   # (leaving the with block closes the pipes and reaps the child)
    return subprocess.CompletedProcess(cmd, p.returncode, out, err)


def _cache_path(stem, sources, include_dirs, flags, compiler, shim="") -> Path:
    """The cache entry of a library: keyed by a hash of everything that goes into it."""
    headers = sorted({h for d in include_dirs for h in Path(d).glob("*.h")})
    h = hashlib.sha256()
    for part in (compiler, *CFLAGS, *flags, shim):
        h.update(part.encode() + b"\0")
    for p in [*sources, *headers]:
        h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    key = h.hexdigest()[:20]
    return cache_dir() / f"{stem}-{key}.so"


def _store(tmp, built: Path, out: Path):
    """Move ``built`` (in the temporary directory ``tmp``) to the cache entry
    ``out``, its sha256 recorded beside it first; each move atomic, so
    concurrent builders agree."""
    digest = _file_digest(built)
    sidecar = Path(tmp) / (out.name + ".sha256")
    sidecar.write_text(digest + "\n")
    # the digest first: a reader never finds the library without it
    os.replace(sidecar, out.with_name(out.name + ".sha256"))
    os.replace(built, out)


def _compile_cached(stem, sources, include_dirs, flags, compiler, shim="") -> Path:
    """Compile ``sources`` (+ an optional shim translation unit) into a shared
    library in the cache, keyed by a hash of everything that goes into it.

    The library's own sha256 is recorded beside it; :func:`load_cached`
    checks it before loading, so a truncated or altered cache entry is
    rebuilt instead of crashing the process."""
    out = _cache_path(stem, sources, include_dirs, flags, compiler, shim)
    if out.is_file():
        if _recorded_digest(out) == _file_digest(out):
            return out
        warnings.warn(f"rotorloss: cached library {out.name} is unusable (its recorded hash does not "
                      "match); rebuilding it", RuntimeWarning, stacklevel=2)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        srcs = list(map(str, sources))
        if shim:
            shim_c = Path(tmp) / "shim.c"
            shim_c.write_text(shim)
            srcs.insert(0, str(shim_c))
        tmp_out = Path(tmp) / out.name
        cmd = [compiler, *CFLAGS, *flags, *(f"-I{d}" for d in include_dirs), *srcs,
               "-o", str(tmp_out), "-lm"]
        try:
            proc = run_group(cmd, text=True)
        except OSError as e:
            raise GeneratedCodeError(f"cannot run the C compiler {compiler}: {e}") from None
        if proc.returncode != 0 or not tmp_out.is_file():
            first = (proc.stderr.strip().splitlines() or [f"exit code {proc.returncode}"])[0]
            raise GeneratedCodeError(f"compiling the C sources with {compiler} failed: {first}")
        _store(tmp, tmp_out, out)
    return out


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _recorded_digest(path: Path):
    try:
        return path.with_name(path.name + ".sha256").read_text().strip()
    except OSError:
        return None


def load_cached(build):
    """ctypes.CDLL of ``build()``'s library; a cache entry that fails its hash
    or fails to load is removed and rebuilt once, with a one-line warning."""
    path = build()
    try:
        if _recorded_digest(path) != _file_digest(path):
            raise OSError("recorded hash does not match")
        return path, ctypes.CDLL(str(path))
    except OSError as e:
        warnings.warn(f"rotorloss: cached library {path.name} is unusable ({e}); rebuilding it",
                      RuntimeWarning, stacklevel=2)
        for p in (path, path.with_name(path.name + ".sha256")):
            p.unlink(missing_ok=True)
        path = build()
        try:
            return path, ctypes.CDLL(str(path))
        except OSError as e2:
            raise GeneratedCodeError(f"cannot load the compiled library {path}: {e2}") from None


def build_library(gen_dir: Path, manifest: dict, compiler: str, extra_sources=()) -> Path:
    """Compile the generated C units (+ extra C sources) into a cached shared library."""
    sources = [gen_dir / u["c_file"] for u in manifest["units"].values()] + sorted(extra_sources)
    return _compile_cached("librotorloss", sources, [gen_dir, CSRC_DIR], [], compiler,
                           shim=_shim_source(manifest))


PRECISIONS = ("double", "float")


# the flight library's vector flags where the machine has AVX2: the world's
# lanes (csrc/world_plant.c) step four flights' plants in one vector each; no
# FMA (and CFLAGS' -ffp-contract=off), so every operation rounds as in the
# plain build
VECTOR_FLAGS = ("-mavx2",)
# what the lanes' vector code needs of the compiler, compiled by the probe
_VECTOR_PROBE = """
typedef double v4 __attribute__((vector_size(32)));
typedef unsigned long long b4 __attribute__((vector_size(32)));
b4 probe(v4 x, v4 y) {
  const v4 z = 0.5 * x + y;
  const b4 m = (b4)(z < y);
  return (m & 3) << 62;
}
"""


@lru_cache(maxsize=None)
def vector_build_supported(compiler: str) -> bool:
    """True when this machine's CPU has AVX2 (Linux's /proc/cpuinfo says so),
    and ``compiler`` compiles the lanes' vector constructs with VECTOR_FLAGS
    for x86-64."""
    try:
        flags = next((line.split(":", 1)[1].split() for line in
                      Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("flags")), [])
    except OSError:
        return False
    if "avx2" not in flags:
        return False
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "probe.c"
        src.write_text(_VECTOR_PROBE + "#if !defined(__x86_64__) || !defined(__AVX2__)\n#error\n#endif\n")
        try:
            proc = run_group([compiler, *CODE_FLAGS, *VECTOR_FLAGS, "-c", str(src), "-o",
                              str(Path(tmp) / "probe.o")], timeout=60)
        except (OSError, subprocess.TimeoutExpired):
            return False
    return proc.returncode == 0


def _flight_build(gen_dir: Path, compiler: str, precision: str, vector=None):
    """(stem, sources, include dirs, flags) of the flight library."""
    onboard = gen_dir / "onboard" / precision
    sources = [CSRC_DIR / "rotorloss.c", CSRC_DIR / "world.c", CSRC_DIR / "world_plant.c", gen_dir / "plant.c",
               onboard / "rl_laws.c"]
    flags = ["-DRL_FLOAT"] if precision == "float" else []
    if vector is None:
        vector = vector_build_supported(compiler)
    if vector:
        flags += VECTOR_FLAGS
    return f"librotorloss-flight-{precision}", sources, [onboard, gen_dir, CSRC_DIR], flags


def build_flight_library(gen_dir: Path, compiler: str, precision: str, vector=None, profiled=True) -> Path:
    """The onboard controller (csrc/rotorloss.c) in one precision, with the
    world around it (csrc/world.c, the double plant), as one shared library.
    ``vector``: build with VECTOR_FLAGS (None: where the machine supports them).
    The profile-guided build of the same code is taken instead when the
    cache holds one (:func:`build_profiled_flight_library`) and ``profiled``."""
    stem, sources, include_dirs, flags = _flight_build(gen_dir, compiler, precision, vector)
    if profiled:
        entry = _profiled_path(stem, sources, include_dirs, flags, compiler)
        if profiled_ready(entry):
            return entry
        if entry.is_file():
            _drop_if_damaged(entry)
    return _compile_cached(stem, sources, include_dirs, flags, compiler)


# a library whose digest is not beside it is a builder's that is being
# published (the digest goes first: _store) for at most this long, then damaged
ORPHAN_AFTER_S = 60.0


def profiled_ready(path: Path) -> bool:
    """Whether the profile-guided build at ``path`` is there, whole (its digest matches)."""
    return path.is_file() and _recorded_digest(path) == _file_digest(path)


def _drop_if_damaged(path: Path):
    """Remove a cache entry whose digest does not match it, or that has had
    none for ORPHAN_AFTER_S (built again by the next campaign that asks)."""
    import time
    try:
        recorded = _recorded_digest(path)
        if recorded is None and time.time() - path.stat().st_mtime < ORPHAN_AFTER_S:
            return
        for p in (path, path.with_name(path.name + ".sha256")):
            p.unlink(missing_ok=True)
    except OSError:
        pass


# The profile-guided build (GCC's -fprofile-generate / -fprofile-use):
# the same sources and flags, their code laid out, inlined and unrolled by where a
# training run spends its time.  Nothing in it changes what an operation computes
# (no -ffast-math; CFLAGS' -ffp-contract=off), so it flies the same bits
# (tests/test_profiled_build.py); 0.89-0.97 of the plain build's time per
# campaign flight in one process, a few per cent in a whole campaign, within
# this machine's swings (docs/world.md).
PROFILE_GENERATE = ("-fprofile-generate", "-fprofile-update=single")
PROFILE_USE = ("-fprofile-use", "-fprofile-correction", "-Wno-missing-profile")
PROFILE_TIMEOUT_S = 600.0


def _profiled_path(stem, sources, include_dirs, flags, compiler) -> Path:
    """The profile-guided build's cache entry: the plain build's key with the profile flags."""
    return _cache_path(stem + "-profiled", sources, include_dirs, [*flags, *PROFILE_USE], compiler)


def profiled_flight_library_path(precision: str = "double", vector=None, gen_dir=None):
    """The cache entry of the profile-guided flight library (whether or not built)."""
    compiler = find_compiler()
    if compiler is None:
        return None
    return _profiled_path(*_flight_build(Path(gen_dir) if gen_dir else generated_dir(), compiler, precision,
                                         vector), compiler)


@lru_cache(maxsize=None)
def is_gcc(compiler: str) -> bool:
    """Whether ``compiler`` is GCC (its predefined macros: __GNUC__ without
    __clang__; Clang's profiles take another route, through llvm-profdata)."""
    try:
        proc = run_group([compiler, "-dM", "-E", "-x", "c", os.devnull], timeout=60, text=True)
    except (OSError, subprocess.TimeoutExpired):
        return False
    macros = set(line.split()[1] for line in proc.stdout.splitlines() if line.startswith("#define "))
    return proc.returncode == 0 and "__GNUC__" in macros and "__clang__" not in macros


def profile_failed_path(out: Path) -> Path:
    """The mark a failed profile-guided build leaves beside its cache entry
    (the same key: an edit of the C tries again)."""
    return out.with_name(out.name + ".failed")


def build_profiled_flight_library(train, precision: str = "double", vector=None, gen_dir=None):
    """Build the profile-guided flight library into the cache, unless it is
    there: an instrumented build, ``train(path)`` flying with it (in a process
    of its own, in the build's temporary directory, whose exit writes the
    profile beside ``path``; True when it ran), then the build that uses the
    profile.  Returns its path, or None when the compiler is not GCC or a
    step fails (the plain build then flies, with the same bits); a failure
    is marked in the cache (:func:`profile_failed_path`), so that later
    campaigns do not try again."""
    compiler = find_compiler()
    if compiler is None or not is_gcc(compiler):
        return None
    gen_dir = Path(gen_dir) if gen_dir else generated_dir()
    stem, sources, include_dirs, flags = _flight_build(gen_dir, compiler, precision, vector)
    out = _profiled_path(stem, sources, include_dirs, flags, compiler)
    if profiled_ready(out):
        return out
    if profile_failed_path(out).exists():
        return None
    if out.is_file():
        _drop_if_damaged(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        lib = Path(tmp) / "lib.so"   # the same name in both builds: the profile's files follow it
        base = [compiler, *CFLAGS, *flags, *(f"-I{d}" for d in include_dirs), *map(str, sources),
                "-o", str(lib), "-lm"]
        for stage in (PROFILE_GENERATE, None, PROFILE_USE):
            if stage is None:
                ok = train(lib) and any(Path(tmp).glob("*.gcda"))
            else:
                try:
                    proc = run_group([*base, *stage], timeout=PROFILE_TIMEOUT_S, cwd=tmp)
                except (OSError, subprocess.TimeoutExpired):
                    proc = None
                ok = proc is not None and proc.returncode == 0 and lib.is_file()
            if not ok:
                with suppress(OSError):   # (a cache it cannot write to: tried again next time)
                    profile_failed_path(out).write_text("the profile-guided build failed; delete this file "
                                                        "to let the next long campaign try again\n")
                return None
        _store(tmp, lib, out)
    profile_failed_path(out).unlink(missing_ok=True)
    return out


class _Function:
    """Common face: call with arrays, get arrays of the manifest's shapes."""

    def __init__(self, entry):
        self.name = entry["name"]
        self.in_shapes = [tuple(s["shape"]) for s in entry["inputs"]]
        self.out_shapes = [tuple(s["shape"]) for s in entry["outputs"]]
        self._in = [np.zeros(r * c) for r, c in self.in_shapes]
        self._out = [np.zeros(r * c) for r, c in self.out_shapes]

    def _load_inputs(self, args):
        if len(args) != len(self._in):
            raise TypeError(f"{self.name} takes {len(self._in)} inputs, got {len(args)}")
        for buf, a, shape in zip(self._in, args, self.in_shapes):
            if type(a) is np.ndarray and a.shape == buf.shape:
                np.copyto(buf, a)  # fast path: a vector of the right length
                continue
            a = np.asarray(a, dtype=float).reshape(-1, order="F")
            if a.size != buf.size:
                raise ValueError(f"{self.name}: input of size {a.size}, expected {shape}")
            buf[:] = a

    def _results(self):
        outs = [buf.reshape(shape, order="F").copy() if shape[1] > 1 else buf.copy()
                for buf, shape in zip(self._out, self.out_shapes)]
        return outs[0] if len(outs) == 1 else tuple(outs)


class CompiledFunction(_Function):
    backend = "c"

    def __init__(self, entry, lib):
        super().__init__(entry)
        # Raw addresses of the preallocated buffers: no per-call conversion.
        self._c = getattr(lib, entry["wrapper"])
        self._c.restype = ctypes.c_int
        self._c.argtypes = None
        self._ptrs = [ctypes.c_void_p(b.ctypes.data) for b in (*self._in, *self._out)]

    def __call__(self, *args):
        self._load_inputs(args)
        if self._c(*self._ptrs) != 0:
            raise RuntimeError(f"{self.name} returned an error")
        return self._results()


class InterpretedFunction(_Function):
    backend = "interpreter"

    def __init__(self, entry, casadi_function):
        super().__init__(entry)
        self._fun = casadi_function
        self._buf, self._eval = casadi_function.buffer()
        for i, b in enumerate(self._in):
            self._buf.set_arg(i, memoryview(b))
        for i, b in enumerate(self._out):
            self._buf.set_res(i, memoryview(b))

    def __call__(self, *args):
        self._load_inputs(args)
        self._eval()
        return self._results()


class GeneratedLibrary:
    """All generated functions, by name, on one backend ('c' or 'interpreter')."""

    def __init__(self, backend="auto", gen_dir=None):
        self.gen_dir = Path(gen_dir) if gen_dir else generated_dir()
        self.manifest = load_manifest(self.gen_dir)
        check_fresh(self.gen_dir, self.manifest)
        self.entries = {e["name"]: e for e in self.manifest["functions"]}
        if backend not in ("auto", "c", "interpreter"):
            raise ValueError(f"backend must be 'auto', 'c' or 'interpreter', got {backend!r}")
        self.lib = None
        self.library_path = None
        if backend in ("auto", "c"):
            compiler = find_compiler()
            if compiler is None:
                if backend == "c":
                    raise GeneratedCodeError("no C compiler found (set ROTORLOSS_CC or CC)")
                _warn_once("nocc", "rotorloss: no C compiler found; evaluating the control laws "
                                   "in CasADi's interpreter (slower). Install gcc or set ROTORLOSS_CC.")
            else:
                self.library_path, self.lib = load_cached(lambda: build_library(
                    self.gen_dir, self.manifest, compiler))
        self.backend = "c" if self.lib is not None else "interpreter"
        self._graphs = None
        self._cache = {}

    def _graph(self, name):
        import casadi as ca
        if self._graphs is None:
            self._graphs = {}
            for unit in self.manifest["units"].values():
                lines = (self.gen_dir / unit["graphs"]).read_text().splitlines()
                for fname, line in zip(unit["functions"], lines):
                    self._graphs[fname] = line
        return ca.Function.deserialize(self._graphs[name])

    def function(self, name):
        """A callable for generated function ``name`` (buffers preallocated)."""
        fn = self._cache.get(name)
        if fn is None:
            try:
                entry = self.entries[name]
            except KeyError:
                raise KeyError(f"no generated function {name!r}") from None
            fn = (CompiledFunction(entry, self.lib) if self.lib is not None
                  else InterpretedFunction(entry, self._graph(name)))
            self._cache[name] = fn
        return fn

    def casadi_function(self, name):
        """The CasADi Function (expression graph) of ``name``."""
        return self._graph(name)


@lru_cache(maxsize=None)
def default_library(backend="auto") -> GeneratedLibrary:
    return GeneratedLibrary(backend=backend)


class FlightLibrary:
    """The onboard controller and the world, compiled in one precision.

    Attributes: ``lib`` (ctypes.CDLL), ``structs`` (ctypes classes of the
    shared structs, parsed from the headers), ``real`` (ctypes type of
    rl_real), ``columns`` (the log's column names), ``precision``.
    """

    def __init__(self, precision="double", gen_dir=None, vector=None, path=None):
        from . import cstruct
        if precision not in PRECISIONS:
            raise ValueError(f"precision must be 'double' or 'float', got {precision!r}")
        self.precision = precision
        self.gen_dir = Path(gen_dir) if gen_dir else generated_dir()
        if path is not None:   # a given build (the profile-guided build's training run)
            try:
                self.library_path, self.lib = Path(path), ctypes.CDLL(str(path))
            except OSError as e:
                raise GeneratedCodeError(f"cannot load the flight library {path}: {e}") from None
        else:
            compiler = find_compiler()
            if compiler is None:
                raise GeneratedCodeError("the simulator needs a C compiler (none found; set ROTORLOSS_CC or CC)")
            self.library_path, self.lib = load_cached(
                lambda: build_flight_library(self.gen_dir, compiler, precision, vector))
        self.real = ctypes.c_float if precision == "float" else ctypes.c_double
        self.headers = [self.gen_dir / "onboard" / precision / "rl_laws_api.h",
                        CSRC_DIR / "rotorloss.h", CSRC_DIR / "world_plant.h", CSRC_DIR / "world.h"]
        self.structs = cstruct.load_layout(self.headers, self.real)
        cstruct.check_layout(self.lib, self.structs)
        for name in ("rl_log_column_names", "rl_precision"):
            getattr(self.lib, name).restype = ctypes.c_char_p
        if self.lib.rl_precision().decode() != precision:
            raise GeneratedCodeError(f"flight library {self.library_path} is not a {precision} build")
        self.columns = tuple(self.lib.rl_log_column_names().decode().split(","))
        run = self.lib.rl_world_run
        run.restype = ctypes.c_long
        run.argtypes = [ctypes.c_void_p] * 8
        lanes = self.lib.rl_world_run_lanes
        lanes.restype = ctypes.c_int
        lanes.argtypes = [ctypes.c_int] + [ctypes.c_void_p] * 6
        self.lanes = int(self.structs["#defines"]["RL_LANES"])
        self.lib.rl_world_lanes_vector.restype = ctypes.c_int
        #: True when the lanes run on vectors (an AVX2 build), False when they take turns
        self.vector = bool(self.lib.rl_world_lanes_vector())


# the double flight library to load instead of building one: set by the
# profile-guided build for its training run (build_profiled_flight_library)
FLIGHT_LIBRARY_ENV = "ROTORLOSS_FLIGHT_LIBRARY"


@lru_cache(maxsize=None)
def flight_library(precision="double") -> FlightLibrary:
    given = os.environ.get(FLIGHT_LIBRARY_ENV) if precision == "double" else None
    return FlightLibrary(precision, path=given or None)

