"""`rotorloss export`: the C99 firmware bundle.

The baked design is checked against the C compiler: the bundle's
rl_design.c is compiled and run, and the bytes of ``rl_baked_design`` it
writes are read back field by field through ctypes and compared with the
design Python built.  The controller and law sources must be byte copies of
what the simulator compiles.
"""
import ctypes
import math
import re
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

from rotorloss import cstruct, export
from rotorloss.embedded.cinit import InitializerError, c_real, designated_initializer, repack
from rotorloss.native import CSRC_DIR, generated_dir

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
DUMP = r"""
#include <stdio.h>
#include "rl_design.h"
int main(void) {
  return fwrite(&rl_baked_design, sizeof rl_baked_design, 1, stdout) == 1 ? 0 : 1;
}
"""


@pytest.fixture(scope="module")
def designs():
    from rotorloss.design import build_design
    return {p: build_design(precision=p) for p in export.PRECISIONS}


@pytest.fixture(scope="module")
def bundles(designs, tmp_path_factory):
    root = tmp_path_factory.mktemp("bundles")
    return {p: export.export_bundle(root / p, precision=p, design=designs[p])
            for p in export.PRECISIONS}


def _fields_equal(a, b, path=""):
    """Every scalar of two ctypes values, bit for bit (for reals: same value)."""
    if isinstance(a, ctypes.Structure):
        for name, _t in type(a)._fields_:
            yield from _fields_equal(getattr(a, name), getattr(b, name), f"{path}.{name}")
    elif isinstance(a, ctypes.Array):
        for i in range(len(a)):
            yield from _fields_equal(a[i], b[i], f"{path}[{i}]")
    else:
        yield path, a, b


def _dump_baked(bundle, cc, tmp):
    defs = subprocess.run(["make", "-s", "-C", str(bundle), "print-defs"], capture_output=True,
                          text=True, check=True).stdout.split()
    (tmp / "dump.c").write_text(DUMP)
    exe = tmp / "dump"
    subprocess.run([cc, *STRICT, *defs, f"-I{bundle}", str(tmp / "dump.c"),
                    str(bundle / "rl_design.c"), "-o", str(exe)], check=True)
    return subprocess.run([str(exe)], capture_output=True, check=True).stdout


# --- literals ---------------------------------------------------------------------------------

@pytest.mark.parametrize("precision", export.PRECISIONS)
def test_real_literals_read_back_exactly(precision, rng):
    vals = np.concatenate([rng.standard_normal(300) * 10.0 ** rng.integers(-12, 12, 300),
                           [0.0, -0.0, 1.0, -2.0, 1e-30, 123456789.0, 0.1]])
    for v in vals:
        if precision == "float":
            v = float(np.float32(v))
        text = c_real(v, precision)
        assert text.endswith("f") == (precision == "float")
        body = text.rstrip("f")
        assert any(ch in body for ch in ".eE"), text  # a floating literal, not an integer
        back = float(body)
        if precision == "float":
            back = float(np.float32(back))
        assert back == v and math.copysign(1, back) == math.copysign(1, v), (v, text)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_values_are_refused(bad):
    with pytest.raises(InitializerError, match="non-finite"):
        c_real(bad, "double")


def test_real_of_the_wrong_precision_is_refused():
    class S(ctypes.Structure):
        _fields_ = [("a", ctypes.c_double)]
    with pytest.raises(InitializerError, match="S.a.*float"):
        designated_initializer(S(1.0), "float")


# --- the renderer against the compiler ----------------------------------------------------------

@pytest.mark.parametrize("precision", export.PRECISIONS)
def test_initializer_reproduces_every_field_in_c(precision, cc, tmp_path, rng):
    """Random values in every field of the tight rl_design layout, rendered, compiled, dumped:
    the C bytes read back through ctypes equal the values, field by field."""
    caps = {"RL_NK_MAX": 3, "RL_NW1_MAX": 2, "RL_NW2_MAX": 1, "RL_KS_NNZ_MAX": 7,
            "RL_W1_NNZ_MAX": 4}
    cls = export.tight_layout(precision, caps)
    S = cls()
    counter = iter(range(1, 10 ** 6))

    def fill(obj):
        for name, t in type(obj)._fields_:
            v = getattr(obj, name)
            if isinstance(v, ctypes.Structure):
                fill(v)
            elif isinstance(v, ctypes.Array):
                for i in range(len(v)):
                    if isinstance(v[i], ctypes.Structure):
                        fill(v[i])
                    elif v._type_ in (ctypes.c_int, ctypes.c_long):
                        v[i] = next(counter) * (-1) ** next(counter)
                    else:
                        v[i] = float(rng.standard_normal() * 10.0 ** rng.integers(-8, 8))
            elif t in (ctypes.c_int, ctypes.c_long):
                setattr(obj, name, next(counter) * (-1) ** next(counter))
            else:
                setattr(obj, name, float(rng.standard_normal()))
    fill(S)
    laws = export.law_dir(precision)
    init = designated_initializer(S, precision)
    src = tmp_path / "d.c"
    src.write_text(f'#include "rotorloss.h"\nconst rl_design rl_baked_design = {init};\n'
                   + DUMP.replace('#include "rl_design.h"', "extern const rl_design rl_baked_design;"))
    defs = [f"-D{k}={v}" for k, v in caps.items()] + (["-DRL_FLOAT", "-Wdouble-promotion"]
                                                      if precision == "float" else [])
    subprocess.run([cc, *STRICT, *defs, f"-I{CSRC_DIR}", f"-I{laws}", str(src), "-o",
                    str(tmp_path / "d")], check=True)
    raw = subprocess.run([str(tmp_path / "d")], capture_output=True, check=True).stdout
    assert len(raw) == ctypes.sizeof(cls)
    back = cls.from_buffer_copy(raw)
    n = 0
    for path, a, b in _fields_equal(S, back):
        assert a == b, path
        n += 1
    assert n > 200  # every field of the layout was compared


def test_repack_refuses_data_beyond_the_tight_capacity():
    class Wide(ctypes.Structure):
        _fields_ = [("n", ctypes.c_int), ("a", ctypes.c_double * 4)]

    class Tight(ctypes.Structure):
        _fields_ = [("n", ctypes.c_int), ("a", ctypes.c_double * 2)]
    ok = repack(Wide(2, (1.0, 2.0, 0.0, 0.0)), Tight)
    assert (ok.n, list(ok.a)) == (2, [1.0, 2.0])
    with pytest.raises(InitializerError, match=r"a\[2\].*tight capacity 2"):
        repack(Wide(3, (1.0, 2.0, 3.0, 0.0)), Tight)


# --- the exported bundle ------------------------------------------------------------------------

@pytest.mark.parametrize("precision", export.PRECISIONS)
def test_bundle_sources_are_the_simulators(bundles, precision):
    b = bundles[precision]
    for name in ("rotorloss.h", "rotorloss.c"):
        assert (b / name).read_bytes() == (CSRC_DIR / name).read_bytes(), name
    for name in ("rl_laws.c", "rl_laws.h", "rl_laws_api.h"):
        assert (b / name).read_bytes() == (generated_dir() / "onboard" / precision / name).read_bytes()
    for name in ("rl_design.h", "rl_design.c", "Makefile", "README.md", "example.c",
                 "m4/startup.c", "m4/mps2_an386.ld", "m4/semihost.c", "harness/replay.c"):
        assert (b / name).is_file(), name


@pytest.mark.parametrize("precision", export.PRECISIONS)
def test_baked_design_is_the_python_design(bundles, designs, precision, cc, tmp_path):
    """What the compiler makes of rl_design.c equals build_design's struct, every field; the
    capacities are the design's own orders (no array slot is left unused at the top)."""
    design = designs[precision]
    caps = design.capacities
    cls = export.tight_layout(precision, caps)
    back = cls.from_buffer_copy(_dump_baked(bundles[precision], cc, tmp_path))
    wide = design.struct
    for path, a, b in _fields_equal(back, repack(wide, cls)):
        assert a == b, path
    for name, _t in type(back)._fields_:  # scalars against the wide struct directly
        if not isinstance(getattr(back, name), (ctypes.Array, ctypes.Structure)):
            assert getattr(back, name) == getattr(wide, name), name
    assert caps["RL_NK_MAX"] == max(i.nks for i in wide.inner)
    assert ctypes.sizeof(cls) < ctypes.sizeof(type(wide))
    text = (bundles[precision] / "rl_design.c").read_text()
    assert text.count(" = ") >= len(cls._fields_)  # designated: every field by name
    if precision == "float":
        assert "double" not in text.split("rl_baked_design", 1)[1]


@pytest.mark.parametrize("precision", export.PRECISIONS)
def test_bundle_builds_strictly_and_runs_its_example(bundles, precision, tmp_path):
    b = bundles[precision]
    mk = (b / "Makefile").read_text()
    assert "-Wall -Wextra -Werror -pedantic" in mk
    assert ("-Wdouble-promotion" in mk) == (precision == "float")
    proc = subprocess.run(["make", "-s", "-C", str(b), f"HOST_DIR={tmp_path}/host", "host",
                           f"{tmp_path}/host/example"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    run = subprocess.run([f"{tmp_path}/host/example"], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout
    m = re.fullmatch(r"mode (-?\d+), thrusts (\S+) (\S+) (\S+) (\S+) N\n", run.stdout)
    assert m, run.stdout
    f = np.array([float(t) for t in m.groups()[1:]])
    assert int(m.group(1)) == 1  # the example hands over to the fault-tolerant loops
    assert np.all(np.isfinite(f)) and np.all(f >= 0.0) and np.all(f <= 5.0)
    assert f[1] == 0.0  # rotor 2 failed: nothing is asked of it


def test_design_refuses_to_compile_with_other_capacities(bundles, cc, tmp_path):
    b = bundles["float"]
    proc = subprocess.run([cc, "-std=c99", "-DRL_FLOAT", "-DRL_BAKED_DESIGN", f"-I{b}", "-c",
                           str(b / "rl_design.c"), "-o", str(tmp_path / "x.o")],
                          capture_output=True, text=True)
    assert proc.returncode != 0 and "build with the bundle's Makefile flags" in proc.stderr


def test_readme_states_api_and_rate(bundles):
    text = (bundles["float"] / "README.md").read_text()
    for needle in ("rl_init(&ctl, position, yaw)", "rl_step", "rl_report_failure", "0.001 s",
                   "1000 Hz", "-DRL_FLOAT"):
        assert needle in text, needle


def test_readme_says_whether_its_figures_were_measured_on_its_sources(designs, tmp_path,
                                                                      monkeypatch):
    import hashlib
    import json
    src = {k: hashlib.sha256(((CSRC_DIR if k.startswith("rotorloss") else
                                export.law_dir("float")) / k).read_bytes()).hexdigest()
           for k in export.MEASURED_SOURCES}
    keys = ("rodata_bytes", "sizeof_controller", "ram_bytes", "stack_bytes", "instr_worst",
            "instr_median", "host_median_ns")
    fig = {"design": "d", "measured_on": "m", "flight": "f",
           "float": {"sources": src, "text_bytes": 11111, **dict.fromkeys(keys, 1)},
           "double": {"text_bytes": 22222, **dict.fromkeys(keys, 2)}}
    path = tmp_path / "figures.json"
    path.write_text(json.dumps(fig))
    monkeypatch.setattr(export, "FIGURES_FILE", path)
    out = export.export_bundle(tmp_path / "b", precision="float", design=designs["float"])
    text = (out / "README.md").read_text()
    assert "| 11111 B | 22222 B |" in text and "are the ones in this bundle" in text
    fig["float"]["sources"]["rotorloss.c"] = "0" * 64
    path.write_text(json.dumps(fig))
    out = export.export_bundle(tmp_path / "b", precision="float", design=designs["float"])
    assert "differ from the ones measured" in (out / "README.md").read_text()


# --- command line -------------------------------------------------------------------------------

def _parser():
    from rotorloss.cli import _Parser
    p = _Parser(prog="rotorloss")
    export.register(p.add_subparsers(dest="command", required=True, parser_class=_Parser))
    return p


@pytest.mark.parametrize("argv, message", [
    (["export", "--precision", "half", "--out", "x"], "invalid choice"),
    (["export", "--rate", "-5", "--out", "x"], r"--rate must be within \[1, 100000\] Hz"),
    (["export", "--rate", "fast", "--out", "x"], "--rate must be a number"),
    (["export"], "--out"),
])
def test_cli_rejects_bad_arguments(argv, message):
    from rotorloss.cli import UsageError
    with pytest.raises(UsageError, match=message):
        _parser().parse_args(argv)


def test_cli_refuses_to_overwrite_foreign_files(tmp_path):
    (tmp_path / "keep.txt").write_text("mine")
    args = _parser().parse_args(["export", "--out", str(tmp_path)])
    with pytest.raises(export.ExportError, match="holds no bundle"):
        args.func(args)
    f = tmp_path / "file"
    f.write_text("")
    args = _parser().parse_args(["export", "--out", str(f)])
    with pytest.raises(export.ExportError, match="not a directory"):
        args.func(args)
    assert (tmp_path / "keep.txt").read_text() == "mine"


def test_export_replaces_a_previous_bundle_whole(designs, tmp_path):
    out = tmp_path / "b"
    export.export_bundle(out, precision="float", design=designs["float"])
    (out / "build").mkdir()
    export.export_bundle(out, precision="double", design=designs["double"])
    assert '"precision": "double"' in (out / "bundle.json").read_text()
    assert not (out / "build").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]  # no staging directory left
    with pytest.raises(export.ExportError, match="the design is float"):
        export.export_bundle(out, precision="double", design=designs["float"])
    assert '"precision": "double"' in (out / "bundle.json").read_text()


def test_cli_export_writes_a_bundle(tmp_path, capsys):
    vehicle = tmp_path / "v.toml"
    vehicle.write_text('name = "heavier"\nextends = "paper"\nm = 0.6\n')
    out = tmp_path / "bundle"
    args = _parser().parse_args(["export", "--vehicle", str(vehicle), "--rate", "500",
                                 "--precision", "double", "--out", str(out)])
    assert args.func(args) == 0
    assert "wrote" in capsys.readouterr().out
    text = (out / "rl_design.c").read_text()
    assert "heavier, 500 Hz, double" in text and ".Ts = 0.002," in text
    assert ".params = {\n    0.59999999999999998," in text  # m of the TOML file, %.17g
    assert struct.pack("<d", 0.6) == struct.pack("<d", float("0.59999999999999998"))
