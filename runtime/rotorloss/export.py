"""`rotorloss export`: the onboard controller as a self-contained C99 firmware bundle.

The bundle holds the controller exactly as the simulator flies it (byte
copies of csrc/rotorloss.{h,c}), the generated onboard laws of one
precision (generated/onboard/<precision>/rl_laws.{c,h} and rl_laws_api.h),
the design baked as ``const rl_design rl_baked_design`` (rl_design.{h,c},
rendered from templates/), a Makefile (host and Cortex-M4F static
libraries, ``make test``), a README and an example main.  The inner-loop
arrays are compiled at the design's own orders (RL_NK_MAX, RL_NW1_MAX,
RL_NW2_MAX = ``Design.capacities``), which saves RAM and flash.
"""
from __future__ import annotations

import ctypes
import hashlib
import json
import math
import os
import shutil
import tempfile
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
TEMPLATES_DIR = PACKAGE_DIR / "templates"
FIGURES_FILE = TEMPLATES_DIR / "figures.json"  # written by bench/bench_embedded.py
PRECISIONS = ("float", "double")
CONTROLLER_FILES = ("rotorloss.h", "rotorloss.c")
LAW_FILES = ("rl_laws.c", "rl_laws.h", "rl_laws_api.h")
STATIC_FILES = ("example.c", "m4/startup.c", "m4/semihost.c", "m4/semihost.h",
                "m4/mps2_an386.ld", "m4/size_probe.c", "harness/replay.c", "harness/timing.c")
MANIFEST = "bundle.json"
# the files whose measured figures the README quotes (bench/bench_embedded.py records their sha256)
MEASURED_SOURCES = ("rotorloss.h", "rotorloss.c", "rl_laws.c")


class ExportError(ValueError):
    """An export that cannot be done (bad input or missing sources): one line."""


def _environment():
    import jinja2
    return jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES_DIR)),
                              undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                              autoescape=False)


def law_dir(precision: str) -> Path:
    """generated/onboard/<precision>: the onboard law units of that precision."""
    from .native import generated_dir
    path = generated_dir() / "onboard" / precision
    missing = [f for f in LAW_FILES if not (path / f).is_file()]
    if missing:
        raise ExportError(f"no onboard laws at {path} ({', '.join(missing)} missing): "
                          "run `make generate`")
    return path


def tight_layout(precision: str, capacities: dict):
    """ctypes class of rl_design as the bundle compiles it (capacities overridden)."""
    from . import cstruct
    from .native import CSRC_DIR
    real = ctypes.c_float if precision == "float" else ctypes.c_double
    headers = [law_dir(precision) / "rl_laws_api.h", CSRC_DIR / "rotorloss.h"]
    return cstruct.load_layout(headers, real, overrides=dict(capacities))["rl_design"]


def bundle_defines(precision: str, capacities: dict) -> str:
    flags = ["-DRL_BAKED_DESIGN"] + (["-DRL_FLOAT"] if precision == "float" else [])
    flags += [f"-D{k}={int(v)}" for k, v in sorted(capacities.items())]
    return " ".join(flags)


def _figures():
    try:
        return json.loads(FIGURES_FILE.read_text())
    except (OSError, ValueError):
        return None


# what a bundle's own Makefile leaves beside its files (`make test`)
BUILD_OUTPUTS = ("build",)


def _check_out(out) -> Path:
    """The bundle's directory: new, empty, or a previous bundle holding only
    its own files (and its build directory), which is replaced whole; a
    symbolic link is followed.  Anything else is refused, before any work."""
    from .outputs import OutputError, check_out
    try:  # the shared checks (empty, a file, protected places, a link followed), as with --force
        out = check_out(out, force=True)
    except OutputError as e:
        raise ExportError(str(e)) from None
    if out.is_dir() and any(out.iterdir()):
        if not (out / MANIFEST).is_file():
            raise ExportError(f"--out {out} is a non-empty directory that holds no bundle "
                              f"({MANIFEST}); choose an empty or new directory")
        try:
            own = json.loads((out / MANIFEST).read_text())["files"]
            if not (isinstance(own, dict) and all(isinstance(v, str) for v in own.values())):
                raise TypeError
        except (OSError, ValueError, KeyError, TypeError):
            raise ExportError(f"--out {out}: its {MANIFEST} is not a bundle's; choose an empty or "
                              "new directory") from None
        foreign, changed = [], []
        for p in sorted(out.rglob("*")):
            rel = p.relative_to(out)
            if not p.is_file() or str(rel) == MANIFEST or rel.parts[0] in BUILD_OUTPUTS:
                continue
            if str(rel) not in own:
                foreign.append(str(rel))
            elif hashlib.sha256(p.read_bytes()).hexdigest() != own[str(rel)]:
                changed.append(str(rel))
        for names, what in ((foreign, "files that are not the bundle's"),
                            (changed, "bundle files changed since it was written")):
            if names:
                shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
                raise ExportError(f"--out {out} holds {what} ({shown}): a bundle is replaced whole, so "
                                  "move them out first or choose another --out")
    return out


def export_bundle(out_dir, vehicle=None, rate_hz=1000.0, precision="double", design=None) -> Path:
    """Write the firmware bundle to ``out_dir`` and return its path.

    Parameters
    ----------
    out_dir : path
        New or empty directory, or a previous bundle (replaced).  The bundle is
        written beside it and moved into place whole.
    vehicle : Vehicle, optional
        Design vehicle (default: the paper's).
    rate_hz : float
        Controller rate: rl_step is called once every 1 / rate_hz s.
    precision : {"float", "double"}
        rl_real of the bundle.
    design : Design, optional
        A design built already (``rotorloss.design.build_design``); it must be
        of ``precision``.
    """
    from .design import build_design
    from .embedded.cinit import designated_initializer, repack
    from .native import CSRC_DIR
    if precision not in PRECISIONS:
        raise ExportError(f"precision must be float or double, got {precision!r}")
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ExportError(f"controller rate must be a positive number of Hz, got {rate_hz!r}")
    if design is None:
        from .defaults import check_flight_rate
        try:   # the bundle flies the parked-rotor loop; before the design work
            check_flight_rate(rate_hz)
        except ValueError as e:
            raise ExportError(str(e)) from None
    out = _check_out(out_dir)
    laws = law_dir(precision)
    if design is None:
        design = build_design(vehicle, rate_hz=rate_hz, precision=precision)
    if design.precision != precision:
        raise ExportError(f"the design is {design.precision}, the bundle {precision}")
    caps = dict(design.capacities)
    baked = repack(design.struct, tight_layout(precision, caps))
    rate = design.rate_hz
    rate_text = str(int(rate)) if float(rate).is_integer() else repr(float(rate))
    ctx = {
        "vehicle_name": getattr(design.vehicle, "name", "vehicle"),
        "rate_hz": rate_text,
        "ts_text": f"{1.0 / rate:.9g}",
        "precision": precision,
        "capacities": caps,
        "defines": bundle_defines(precision, caps),
        "law_nk": len(baked.k),
        "real_format": "%.17g" if precision == "double" else "%.9g, f suffix",
        "initializer": designated_initializer(baked, precision),
        "sizeof_design": ctypes.sizeof(baked),
        "figures": _figures(),
        "files": None,
    }
    env = _environment()
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    written = {}

    def put(rel, data: bytes):
        path = stage / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        written[rel] = hashlib.sha256(data).hexdigest()

    try:
        for name in CONTROLLER_FILES:
            put(name, (CSRC_DIR / name).read_bytes())
        for name in LAW_FILES:
            put(name, (laws / name).read_bytes())
        for name in STATIC_FILES:
            put(name, (TEMPLATES_DIR / name).read_bytes())
        for name in ("rl_design.h", "rl_design.c", "Makefile"):
            put(name, env.get_template(name + ".j2").render(**ctx).encode())
        ctx["files"] = sorted(written)
        measured = (ctx["figures"] or {}).get(precision, {}).get("sources", {})
        ctx["figures_current"] = all(measured.get(k) == written[k] for k in MEASURED_SOURCES)
        put("README.md", env.get_template("README.md.j2").render(**ctx).encode())
        manifest = {"vehicle": ctx["vehicle_name"], "rate_hz": rate, "precision": precision,
                    "capacities": caps, "defines": ctx["defines"],
                    "sizeof_rl_design": ctx["sizeof_design"], "files": written}
        (stage / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        # the whole bundle moves into place at once; a previous bundle (or an
        # empty directory) is replaced, nothing else (checked above)
        _check_out(out)
        from .outputs import _commit, _umask
        os.chmod(stage, 0o777 & ~_umask())  # mkdtemp's 0700 would outlive the move
        _commit(stage, out, force=True)  # atomic: an exchange of the two (the old bundle then removed)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    return out


def register(subparsers):
    """Add ``export`` to the CLI's subparsers."""
    p = subparsers.add_parser("export", help="write the onboard controller as a C99 firmware bundle",
                              description=__doc__.splitlines()[0])
    from .cliargs import number_arg, text_arg   # the command line's own number and name checks
    p.add_argument("--vehicle", metavar="FILE", type=text_arg("--vehicle"),
                   help="vehicle TOML file (default: the paper's)")
    p.add_argument("--rate", type=number_arg("--rate", "rate", "Hz"), default=1000.0, metavar="HZ",
                   help="controller rate in Hz (default 1000)")
    p.add_argument("--precision", choices=PRECISIONS, default="float",
                   help="rl_real of the bundle (default float: single-precision FPU)")
    p.add_argument("--out", metavar="DIR", required=True, help="bundle directory (new or empty)")
    p.set_defaults(func=run)
    return p


def run(args):
    """``rotorloss export``: returns the exit code (bad input raises ExportError/VehicleError)."""
    from .vehicle import Vehicle
    _check_out(args.out)  # before the design work: bad input fails fast
    vehicle = Vehicle.from_toml(args.vehicle) if args.vehicle else Vehicle.paper()
    out = export_bundle(args.out, vehicle=vehicle, rate_hz=args.rate, precision=args.precision)
    from .design import say_thrust_floor
    say_thrust_floor(design=vehicle)
    caps = ", ".join(f"{k}={v}" for k, v in sorted(json.loads((out / MANIFEST).read_text())
                                                    ["capacities"].items()))
    print(f"wrote {out}: {args.precision} controller at {args.rate:g} Hz ({caps}); "
          f"`make -C {out} test` builds and runs the example")
    return 0
