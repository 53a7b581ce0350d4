"""The onboard controller's design: one plain value, built once per vehicle.

A :class:`Design` holds everything the controller (csrc/rotorloss.c) knows:
the design vehicle model and the generated laws' constant vector, its model
of the actuators, the healthy law's and the outer loop's gains, and for each
of the four rotors that may fail the discretized inner loop.  Its C image is
an ``rl_design`` struct whose layout is read from csrc/rotorloss.h; the
simulator hands it to the world, ``rotorloss export`` bakes it into firmware.
It serializes to JSON (save, load, diff).

Which inner loop flies (docs/outer_loop.md): every flight - healthy hover,
failure, recovery, the paper's Sec. IV.B - uses the **parked-rotor** loop,
the only one that flies all of them; the crossover-study loop of the paper's
Sec. IV.A (``inner="full"``, Glover-McFarlane on all three inputs at a chosen
crossover) stays available for the inner scenario and the crossover study.
"""
from __future__ import annotations

import ctypes
import json
import math
import numbers
import threading
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache

import numpy as np

from .defaults import DEFAULT_CROSSOVER, DEFAULT_RATE
from .vehicle import Vehicle

INNER_LOOPS = ("parked", "full")
# |phi|, |theta| beyond which the controller refuses to evaluate the law
# (M(x_hat) is singular at pi/2; the simulator calls loss of control at 1.2 rad)
from .failure_case import TILT_MAX_LAW  # noqa: E402  (one value for Python and the C design)


@lru_cache(maxsize=64)
def discretized_inner_loop(vehicle: Vehicle, rotor: int, inner: str, crossover, rate_hz,
                           weights=()):
    """(case, design, DiscreteInnerController) of one failure case (cached: the
    Glover-McFarlane synthesis takes a fraction of a second).  ``weights``:
    (name, value) pairs for design_parked_rotor_loop."""
    from .failure_case import FailureCase
    from .inner_design import design_inner_loop, design_parked_rotor_loop
    case = FailureCase(rotor, vehicle)
    if inner == "parked":
        d = design_parked_rotor_loop(case, **dict(weights))
    else:
        d = design_inner_loop(case, DEFAULT_CROSSOVER if crossover is None else crossover)
    return case, d, d.discretize(rate_hz)


@dataclass
class Design:
    """The controller's design (see module docstring).

    Attributes
    ----------
    vehicle : Vehicle
        The design vehicle (what the controller believes).
    rate_hz : float
    precision : {'double', 'float'}
    inner : {'parked', 'full'}
    crossover : float or None
        Only for ``inner='full'``.
    struct : ctypes rl_design
        The C image, in ``precision``.
    """

    vehicle: Vehicle
    rate_hz: float
    precision: str
    inner: str
    crossover: float | None
    outer: object
    nominal: object
    detector: object
    struct: object = field(repr=False)
    r_bar: tuple = ()

    @property
    def capacities(self):
        """The smallest RL_*_MAX capacities that hold this design (for tight bundles)."""
        ins, n = self.struct.inner, self.struct.nsched
        maps = 2 * (n - 1)
        return {"RL_NK_MAX": max(1, max(i.nks for i in ins)),
                "RL_NW1_MAX": max(1, max(i.nw1 for i in ins)),
                "RL_NW2_MAX": max(1, max(i.nw2 for i in ins)),
                "RL_KS_NNZ_MAX": max(1, max(i.ks_row[n * (i.nks + i.nw + 1) - 1] for i in ins)),
                "RL_W1_NNZ_MAX": max(1, max(i.w1_row[i.nw1 + i.nw] for i in ins)),
                "RL_NSCHED_MAX": n,
                "RL_MAP_NNZ_MAX": max(1, max(i.map_row[maps * (i.nks + 1) - 1] for i in ins)
                                      if maps else 1)}

    def to_dict(self):
        from .cstruct import to_dict
        return {"vehicle": {k: getattr(self.vehicle, k) for k in self.vehicle.__dataclass_fields__},
                "rate_hz": self.rate_hz, "precision": self.precision, "inner": self.inner,
                "crossover": self.crossover, "outer": asdict(self.outer),
                "nominal": asdict(self.nominal), "detector": asdict(self.detector), "rl_design": to_dict(self.struct)}

    def save(self, path):
        from .outputs import write_json
        write_json(self.to_dict(), path)


# designs already built in this process, by their arguments (see _design_key)
_BUILT = {}
_BUILT_MAX = 32
_BUILT_LOCK = threading.Lock()   # (Dask's worker threads share a process)


def _canonical(x):
    """``x`` as a key that only the same value gives: typed (1, 1.0 and True
    differ), floats by their bits (-0.0 is not 0.0), frozen dataclasses field
    by field, all the way down; None when any part is not such a value (an
    object compared by identity, a list, a mutable dataclass)."""
    from dataclasses import fields
    t = type(x)
    if x is None or t in (bool, int, str):   # (exact types: a subclass may carry more)
        return (t.__name__, x)
    if t is float:
        return ("float", x.hex())
    if t is tuple:
        parts = tuple(_canonical(e) for e in x)
        return None if any(p is None for p in parts) else ("tuple", parts)
    # a frozen dataclass declared as such (not a plain subclass of one, whose other
    # attributes stay writable), holding nothing but its fields
    params = t.__dict__.get("__dataclass_params__")
    if params is not None and params.frozen:
        names = [f.name for f in fields(x)]
        if not set(getattr(x, "__dict__", {})) <= set(names):
            return None
        parts = tuple((n, _canonical(getattr(x, n))) for n in names)
        if any(p is None for _, p in parts):
            return None
        return (t, parts)   # (the type itself: the key keeps it alive, no id is reused)
    return None


def _design_key(args):
    """``build_design``'s arguments as a key (:func:`_canonical`, a weights
    mapping by its sorted items), or None when any is not a value: such a
    design is built afresh each time."""
    key = []
    for name, v in sorted(args.items()):
        if name == "weights" and isinstance(v, dict):
            v = tuple(sorted(v.items()))
        c = _canonical(v)
        if c is None:
            return None
        key.append((name, c))
    return tuple(key)


def build_design(vehicle: Vehicle | None = None, rate_hz=DEFAULT_RATE, precision="double",
                 inner="parked", crossover=None, outer=None, nominal=None, weights=None,
                 detector=None, tau_motor_model=0.015) -> Design:
    """The controller's design for ``vehicle`` (default the paper's).

    Parameters
    ----------
    rate_hz : controller rate (Hz); the outer loop runs at 1/outer.period.
    precision : 'double' or 'float' (the rl_real of the build it is for).
    inner : 'parked' (flies every scenario) or 'full' (the crossover-study loop).
    crossover : rad/s, ``inner='full'`` only (default 30).
    outer, nominal : OuterLoopDesign, NominalDesign (defaults).

    A design is built once per process for the same arguments (a campaign
    worker flies thousands of flights on one design): each call returns its
    own copy of the ``rl_design`` struct, which callers may change.
    """
    from .native import flight_library
    args = dict(vehicle=vehicle, rate_hz=rate_hz, precision=precision, inner=inner,
                crossover=crossover, outer=outer, nominal=nominal, weights=weights,
                detector=detector, tau_motor_model=tau_motor_model)
    key = _design_key(args)
    if key is None:
        return _build_design(**args)
    key += (("struct_type", flight_library(precision).structs["rl_design"]),)
    with _BUILT_LOCK:
        built = _BUILT.get(key)
    if built is None:
        built = _build_design(**args)
        with _BUILT_LOCK:
            while len(_BUILT) >= _BUILT_MAX:
                _BUILT.pop(next(iter(_BUILT)))
            _BUILT[key] = built
    return replace(built, struct=type(built.struct).from_buffer_copy(built.struct))


def _build_design(vehicle, rate_hz, precision, inner, crossover, outer, nominal, weights,
                  detector, tau_motor_model):
    from .native import default_library, flight_library
    from .outer_design import DetectorDesign, NominalDesign, OuterLoopDesign
    vehicle = vehicle or Vehicle.paper()
    if inner not in INNER_LOOPS:
        raise ValueError(f"inner loop must be one of {', '.join(INNER_LOOPS)}, got {inner!r}")
    if crossover is not None and inner != "full":
        raise ValueError("a crossover applies to the full inner loop only (the parked-rotor loop "
                         "has its own weights)")
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"controller rate must be a positive number of Hz, got {rate_hz!r}")
    outer = outer or OuterLoopDesign()
    nominal = nominal or NominalDesign()
    detector = detector or DetectorDesign()
    fl = flight_library(precision)
    D = fl.structs["rl_design"]()
    p = vehicle.params
    Ts = 1.0 / rate_hz
    D.Ts = Ts
    D.params[:] = list(p)
    D.k[:] = list(np.asarray(default_library().function("law_constants")(p)).ravel())
    D.f_min, D.f_max, D.rate_limit = vehicle.f_min, vehicle.f_max, vehicle.rate_limit
    D.tilt_max_law = TILT_MAX_LAW
    # the controller's motor model: first-order lag tau_motor_model (0: none)
    D.motor_lag = 1.0 - math.exp(-Ts / tau_motor_model) if tau_motor_model > 0 else 1.0
    D.inv_g = 1.0 / vehicle.g
    D.kt_over_m = vehicle.kt / vehicle.m
    D.md_over_kr = vehicle.m * vehicle.d / vehicle.kr
    D.lift_max = 2.0 * vehicle.f_max / vehicle.m
    D.l_over_Ixx = vehicle.l / vehicle.Ixx
    D.kr_over_Ixx = vehicle.kr / vehicle.Ixx
    D.gyro_coupling = (vehicle.Izz - vehicle.Ixx) / vehicle.Ixx
    for k, v in detector.fields().items():
        setattr(D, k, v)
    for k, v in nominal.gains().items():
        setattr(D, k, v)
    og = outer.gains()
    # the outer loop runs every whole number of controller periods nearest its period
    outer_every = max(1, int(round(og["outer_period"] * rate_hz)))
    h_outer = outer_every / float(rate_hz)
    _check_washout(og["ref_washout"], h_outer)
    for k in ("kp_xy", "kd_xy", "ki_xy", "kp_z", "kd_z", "ki_z", "tilt_ref_max", "spin_band",
              "trim_band", "spin_slew", "pv_xy", "pv_z", "v_max_xy", "v_max_z", "descent_accel",
              "int_zone_xy", "ref_washout"):
        setattr(D, k, og[k])
    D.tilt_ref_max_healthy = og["tilt_ref_max"]
    D.torque_priority = int(bool(outer.torque_priority))
    D.pitch_frame = int(bool(outer.pitch_frame))
    D.spin_hold = int(bool(outer.spin_hold))
    D.trim_rise = int(bool(outer.trim_rise))
    D.f_pair_max = vehicle.f_max * (1.0 - outer.thrust_margin)
    for k in ("pos", "alt", "xy", "z"):
        pv = getattr(D, f"pv_{k}")
        setattr(D, f"ipv_{k}", 1.0 / pv if pv > 0 else 0.0)
    sched = _schedule(outer, inner)
    scales = outer.gyro_scales()   # validated whether or not the designs use them
    weights = dict(weights or {})
    if inner == "parked" and outer.gyroscopic:
        weights.setdefault("gyroscopic", True)
        if any(x != 1.0 for x in scales):
            weights.setdefault("gyro_scale", scales[0] if len(set(scales)) == 1 else scales)
    weights = tuple(sorted(weights.items()))
    _fill_schedule(D, vehicle, sched, _bounds(outer, sched), outer.schedule_hysteresis)
    r_bars = []
    for j in (1, 2, 3, 4):
        image, r_bar = _inner_image(precision, vehicle, j, inner, crossover, float(rate_hz),
                                    weights, sched, D.sched_home)
        ctypes.memmove(ctypes.addressof(D.inner[j - 1]), image, len(image))
        r_bars.append(r_bar)
    D.outer_every = outer_every
    for k, v in outer.ceiling(vehicle.f_max, rate_hz, outer_every, vehicle.f_min).items():
        setattr(D, k, v)
    # the washout's gain per outer sample (backward Euler, rotorloss.c)
    D.wash_k = 1.0 / (1.0 + og["ref_washout"] * h_outer)
    return Design(vehicle=vehicle, rate_hz=float(rate_hz), precision=precision, inner=inner,
                  crossover=(crossover if crossover is not None else DEFAULT_CROSSOVER)
                  if inner == "full" else None,
                  outer=outer, nominal=nominal, detector=detector, struct=D, r_bar=tuple(r_bars))


def thrust_floor_warning(**vehicles):
    """The warning for a thrust floor f_min > 0 among ``vehicles`` (role ->
    Vehicle, e.g. design=..., plant=...), or None: the fault-tolerant law
    parks the rotor opposite the failed one at 0 N (its spinning hover needs
    that rotor at exactly 0), so a floor leaves a torque l f_min it cannot
    cancel (docs/robustness.md, "A thrust floor": the paper's vehicle ends
    0.11 m off target at 0.002 N and is lost at 0.05 N).  The command line
    says it once, after its checks, for the scenarios with a failed rotor."""
    present = {role: v for role, v in vehicles.items() if v is not None}
    floors = {}
    for role, v in present.items():
        if v.f_min > 0:
            floors.setdefault((v.f_min, v.l), []).append(role)
    if not floors:
        return None
    (f_min, l), roles = max(floors.items())
    whose = f" (the {' and '.join(roles)} vehicle{'s' if len(roles) > 1 else ''})" if len(present) > 1 else ""
    return (f"f_min = {f_min:g} N{whose} > 0: the fault-tolerant law parks the rotor "
            f"opposite the failed one at 0 N, and the floor leaves a torque l f_min = {l * f_min:.3g} N m it "
            "cannot cancel: expect an offset or a loss (docs/robustness.md, \"A thrust floor\")")


def say_thrust_floor(**vehicles):
    """Print :func:`thrust_floor_warning`'s line (``rotorloss: warning: ...``)
    to stderr when there is one: the one way every command says it."""
    import contextlib
    import sys
    floor = thrust_floor_warning(**vehicles)
    if floor:
        with contextlib.suppress(OSError, ValueError):   # (a closed stderr says nothing)
            print(f"rotorloss: warning: {floor}", file=sys.stderr, flush=True)


def scheduled_vehicle(vehicle: Vehicle, rho):
    """The design vehicle of the scheduled design at hover-spin ratio ``rho``:
    k_r / rho, so that it hovers at rho r_bar on the same thrust m g (the
    yaw-drag balance k_r r = d m g, Eq. 22a), everything else the model's.

    A ``rho`` whose k_r / rho is no vehicle (beyond k_r's physical range, or
    a hover spin above MAX_SPIN_RATE) is refused in the terms of the
    vehicle the user gave (:func:`scheduled_vehicles` says which k_r fits)."""
    return scheduled_vehicles(vehicle, (rho,))[0]


def _rounded(x, up):
    """``x`` to 4 significant digits, rounded inward (up for a lower bound):
    the range a message names must itself fit."""
    text = f"{x:.4g}"
    if (float(text) < x) if up else (float(text) > x):
        step = 10.0 ** (math.floor(math.log10(abs(x))) - 3)
        text = f"{float(text) + (step if up else -step):.4g}"
    return text


def scheduled_vehicles(vehicle: Vehicle, sched):
    """The design vehicles of the schedule ``sched`` (hover-spin ratios), or a
    one-line VehicleError naming the k_r range every design of it needs."""
    from .vehicle import MAX_SPIN_RATE, PHYSICAL_RANGE, VehicleError
    out = []
    for rho in sched:
        try:
            out.append(vehicle if rho == 1.0 else vehicle.replace(kr=vehicle.kr / rho))
        except VehicleError as e:
            lo, hi = PHYSICAL_RANGE["kr"]
            top, bottom = max(sched), min(sched)
            kr_lo = max(lo * top, vehicle.m * vehicle.g * vehicle.d * top / MAX_SPIN_RATE)
            kr_hi = hi * bottom
            span = f"the designs span {bottom:g} to {top:g} times it; " if top != bottom else ""
            fits = (f"a kr within [{_rounded(kr_lo, up=True)}, {_rounded(kr_hi, up=False)}] N m s fits "
                    f"{'them all' if span else 'it'}"
                    if kr_lo <= kr_hi else f"no kr fits {'them all' if span else 'it'}")
            raise VehicleError(
                f"the design vehicle's kr = {vehicle.kr:g} N m s leaves no fault-tolerant design at {rho:g} "
                f"times its hover spin, which is designed on kr / {rho:g} = {vehicle.kr / rho:.4g} N m s: "
                f"{e} ({span}{fits})") from None
    return out


def _schedule(outer, inner):
    """The hover-spin ratios of the scheduled inner-loop designs (validated)."""
    sched = tuple(float(r) for r in outer.schedule)
    if inner != "parked":
        return (1.0,)  # the crossover-study loop is one design
    if not sched or any(not (math.isfinite(r) and r > 0) for r in sched):
        raise ValueError(f"the schedule's hover-spin ratios must be positive numbers, got {outer.schedule!r}")
    if any(b <= a for a, b in zip(sched, sched[1:])):
        raise ValueError(f"the schedule's hover-spin ratios must ascend, got {outer.schedule!r}")
    if len(sched) > 1 and not (1.0 - outer.trim_band < sched[0] and sched[-1] < 1.0 + outer.trim_band):
        raise ValueError(f"the schedule {outer.schedule!r} reaches past the trim band "
                         f"(hover-spin ratio 1 +- {outer.trim_band:g}): the trim could never select it")
    h = outer.schedule_hysteresis
    gap = min((b - a for a, b in zip(sched, sched[1:])), default=math.inf)
    if not (math.isfinite(h) and 0 <= h < gap / 2):
        raise ValueError(f"schedule hysteresis must be within [0, {gap / 2:g}) (half the closest "
                         f"two designs), got {h!r}")
    return sched


def _check_washout(w, h):
    """The tilt set points' washout corner (rad/s): 0 (off), or a real number
    below the Nyquist rate pi / h of the outer loop as flown (h: its sample
    period; the gain per outer sample then stays above 1 / (1 + pi),
    representable in either precision)."""
    nyquist = math.pi / h
    if (isinstance(w, bool) or not isinstance(w, numbers.Real) or not math.isfinite(w)
            or not 0.0 <= w < nyquist):
        raise ValueError(f"ref_washout must be 0 (off) or a number of rad/s below the outer loop's "
                         f"Nyquist rate {nyquist:.4g}, got {w!r}")


def home_index(sched):
    """The home design of a schedule: the one nearest the model's r_bar
    (rho = 1; the first of two equally near), flown from the hand-over."""
    return int(np.argmin([abs(float(r) - 1.0) for r in sched]))


def _bounds(outer, sched):
    """The bounds between the flown schedule's neighbouring designs: the
    outer design's (validated), or none for one design."""
    if len(sched) == 1:
        return ()
    return outer.schedule_thresholds()


def _fill_schedule(D, vehicle, sched, bounds, hysteresis):
    """rl_design's schedule: thresholds (each bound widened by the
    hysteresis), home design (the one nearest the model's r_bar) and each
    design's law constants."""
    from .native import default_library
    n = len(sched)
    if n > len(D.sched_up):
        raise ValueError(f"a schedule of {n} designs exceeds the controller's capacity "
                         f"(RL_NSCHED_MAX = {len(D.sched_up)})")
    D.nsched = n
    D.sched_home = home_index(sched)
    for k in range(n):  # (the top design has no way up, the bottom one none down: 0, unused)
        D.sched_up[k] = bounds[k] + hysteresis if k + 1 < n else 0.0
        D.sched_down[k] = bounds[k - 1] - hysteresis if k > 0 else 0.0
    nk = len(D.k)
    for k, v in enumerate(scheduled_vehicles(vehicle, sched)):
        p = v.params
        D.k_sched[k * nk:(k + 1) * nk] = list(np.asarray(default_library().function("law_constants")(p)).ravel())


def _put(arr, M, capacity_name, cap):
    M = np.ascontiguousarray(np.atleast_2d(np.asarray(M, dtype=float)))
    if M.size > len(arr):
        raise ValueError(f"a {M.shape[0]}x{M.shape[1]} block exceeds the controller's capacity "
                         f"({capacity_name} = {cap})")
    arr[:M.size] = M.ravel().tolist()


# what an inner-loop image depends on besides its arguments: the design code,
# the struct layout, the generated laws (their manifest) and the numerics' versions
_IMAGE_SOURCES = ("design.py", "inner_design.py", "loopshaping.py", "failure_case.py", "vehicle.py",
                  "defaults.py", "csrc/rotorloss.h")
_IMAGE_MAGIC = b"RLIMG1\0\0"


@lru_cache(maxsize=None)
def _image_code_digest(gen_dir):
    """sha256 of what every image depends on in this process: the sources that
    compute it, the generated laws' manifest (in ``gen_dir``) and the numpy /
    scipy / python-control versions (read once, not per image)."""
    import hashlib
    import importlib.metadata as md
    from pathlib import Path
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in _IMAGE_SOURCES:
        h.update(name.encode() + b"\0" + (here / name).read_bytes() + b"\0")
    manifest = Path(gen_dir) / "manifest.json"
    h.update(manifest.read_bytes() if manifest.is_file() else b"no manifest")
    for pkg in ("numpy", "scipy", "control"):
        h.update(f"{pkg}={md.version(pkg)}\0".encode())
    return h.digest()


def _image_path(args):
    """The disk-cache file of one inner-loop image: keyed by a sha256 of the
    arguments (their exact reprs) and :func:`_image_code_digest`."""
    import hashlib
    from .native import cache_dir, generated_dir
    h = hashlib.sha256(repr(args).encode() + b"\0" + _image_code_digest(str(generated_dir())))
    return cache_dir() / "designs" / f"inner-{h.hexdigest()[:32]}.bin"


def _read_image(path, size):
    """(image, r_bar) from a cache file, or None if it is missing, of another
    size or altered (its own sha256 is stored in it)."""
    import hashlib
    import struct
    try:
        data = path.read_bytes()
    except OSError:
        return None
    head = len(_IMAGE_MAGIC) + 8 + 32
    if len(data) != head + size or not data.startswith(_IMAGE_MAGIC):
        return None
    body = data[len(_IMAGE_MAGIC):]
    r_bar, digest, image = struct.unpack("<d", body[:8])[0], body[8:40], body[40:]
    if hashlib.sha256(body[:8] + image).digest() != digest:
        return None
    return image, r_bar


def _write_image(path, image, r_bar):
    """Store an image atomically (outputs.atomic_path); a cache that cannot be
    written is skipped."""
    import hashlib
    import struct
    from .outputs import atomic_path
    packed = struct.pack("<d", r_bar)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            tmp.write_bytes(_IMAGE_MAGIC + packed + hashlib.sha256(packed + image).digest() + image)
    except OSError:
        pass


@lru_cache(maxsize=64)
def _inner_image(precision, vehicle, rotor, inner, crossover, rate_hz, weights, sched, home):
    """(bytes of the filled rl_inner_design, r_bar of the home design) of one
    rotor, cached in memory and on disk beside the compiled libraries: the
    design (python-control, SciPy) costs ~1 s of imports in a fresh campaign
    worker and ~2 ms a rotor after, and every campaign flight builds one.
    A disk entry is used only if its key (arguments, design sources, generated
    laws, library versions), size and own hash all match."""
    from .native import flight_library
    size = ctypes.sizeof(flight_library(precision).structs["rl_inner_design"])
    path = _image_path((precision, vehicle, rotor, inner, crossover, rate_hz, weights, sched, home))
    cached = _read_image(path, size)
    if cached is not None:
        return cached
    image, r_bar = _compute_inner_image(precision, vehicle, rotor, inner, crossover, rate_hz, weights,
                                        sched, home)
    _write_image(path, image, r_bar)
    return image, r_bar


def _compute_inner_image(precision, vehicle, rotor, inner, crossover, rate_hz, weights, sched, home):
    """The image of :func:`_inner_image`, designed and discretized."""
    from .native import flight_library
    flown = [discretized_inner_loop(v, rotor, inner, crossover, rate_hz, _design_weights(weights, k))
             for k, v in enumerate(scheduled_vehicles(vehicle, sched))]
    I = flight_library(precision).structs["rl_inner_design"]()
    _fill_inner(I, flown[home][0], [f[2] for f in flown], [f[0].r_bar for f in flown])
    return ctypes.string_at(ctypes.addressof(I), ctypes.sizeof(I)), flown[home][0].r_bar


def _design_weights(weights, k):
    """The weights of scheduled design ``k``: a per-design ``gyro_scale`` (a
    tuple, one per design) resolved to design k's."""
    w = dict(weights)
    if isinstance(w.get("gyro_scale"), tuple):
        w["gyro_scale"] = w["gyro_scale"][k]
    return tuple(sorted(w.items()))


def _fill_inner(I, case, ctls, r_bars):
    """One rotor's discretized inner loop into rl_inner_design ``I`` (row-major,
    packed): ``ctls`` the scheduled designs' DiscreteInnerController (one for
    no scheduling), ``r_bars`` their hover spins; W2, W1 and S are the same in
    every design (the input matrix does not depend on k_r)."""
    ctl = ctls[0]
    for other in ctls[1:]:
        for a, b in ((ctl.W2, other.W2), (ctl.W1h, other.W1h), ((ctl.S, ctl.N), (other.S, other.N))):
            if not all(np.allclose(x, y, rtol=1e-12, atol=0.0) for x, y in zip(a, b)):
                raise ValueError("scheduled designs differ outside Ks: they cannot share W1, W2 and S")
    W2A, W2B, W2C, W2D = ctl.W2
    KA, KB, KC, KD = ctl.Ks
    WA, WB, WC, WD = ctl.W1h
    I.ny = ctl.N.shape[0]
    I.nw = ctl.S.shape[1]
    I.nw2 = W2A.shape[0] if W2A.size else 0
    I.nks = KA.shape[0] if KA.size else 0
    I.nw1 = WA.shape[0] if WA.size else 0
    I.r_bar = case.r_bar
    I.u_eq[:] = list(case.u_eq)
    I.sched_r_bar[:len(r_bars)] = list(r_bars)
    N = ctl.N
    fold = I.nw2 == 0 and np.array_equal(W2D, N)
    if fold:
        # z = W2 (y - ref) with a static W2: fold it into Ks (B W2, D W2); the
        # controller then forms z = y - ref (two dense products fewer per sample)
        W2 = W2D
        W2D = N = np.eye(W2D.shape[0])
        I.w2_folded = 1
    for name, M in (("W2_A", W2A), ("W2_B", W2B), ("W2_C", W2C), ("W2_D", W2D), ("N", N),
                    ("S", ctl.S), ("Spinv", np.linalg.pinv(ctl.S))):
        if np.size(M):
            _put(getattr(I, name), M, name, len(getattr(I, name)))
    Ts = ctl.Ts
    blocks, bases = [], []
    for c in ctls:
        KA, KB, KC, KD = c.Ks
        if fold:
            KB, KD = KB @ W2, KD @ W2
        Ks, T = modal_realization(KA, KB, KC, KD, Ts)
        blocks.append(sparse_block(*rounding_zeros(*Ks, Ts), n_in=I.ny, n_out=I.nw))
        bases.append(T)
    _put_rows(I, "ks", blocks)
    _put_sparse(I, "w1", WA, WB, WC, WD, n_in=I.nw, n_out=I.nw)  # small: exact zeros only
    # state maps between neighbours: x_b = T_b^-1 T_a x_a (map 2k: k -> k+1, 2k+1: k+1 -> k)
    maps = []
    for a in range(len(ctls) - 1):
        for src, dst in ((a, a + 1), (a + 1, a)):
            M = np.linalg.solve(bases[dst], bases[src])
            M = np.where(np.abs(M) < ROUNDING_ZERO * np.abs(M).max(), 0.0, M)
            maps.append(sparse_block(M, np.zeros((M.shape[0], 0)), np.zeros((0, M.shape[0])),
                                     np.zeros((0, 0)), n_in=0, n_out=0))
    _put_rows(I, "map", maps)


def _response(A, B, C, D, Ts, n_freq=60):
    """Frequency response D + C (zI - A)^-1 B of a discrete block at n_freq
    points z = e^{j w Ts}, w from 0.01 rad/s to Nyquist (one batched solve)."""
    z = np.exp(1j * np.logspace(-2, np.log10(np.pi / Ts), n_freq) * Ts)
    n = A.shape[0]
    X = np.linalg.solve(z[:, None, None] * np.eye(n) - A, np.broadcast_to(B, (n_freq, *B.shape)))
    return D + C @ X


ROUNDING_ZERO = 1e-12  # entries below this times the block's largest are rounding residue
MODAL_COND_MAX = 1e4   # a worse-conditioned eigenvector basis keeps the realization it came in


def modal_form(A, B, C, D, Ts, check=1e-9):
    """The same discrete block in real modal coordinates (modal_realization's block)."""
    return modal_realization(A, B, C, D, Ts, check)[0]


def modal_realization(A, B, C, D, Ts, check=1e-9):
    """The same discrete block in real modal coordinates: A block-diagonal (1x1
    per real eigenvalue, [[s, w], [-w, s]] per complex pair s +- jw), B = T^-1 B,
    C = C T.  A dense n x n A becomes at most 2n non-zero entries, and a
    channel that the design decouples keeps its own states.  Returns
    ((A, B, C, D), T) with x = T x_modal (T = I when kept as it came).

    Kept as it came when the eigenvector basis T is ill-conditioned (cond >
    MODAL_COND_MAX: nearly repeated eigenvalues), or when the modal frequency
    response differs from the original by more than ``check`` of its largest
    gain."""
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
    n = A.shape[0] if A.size else 0
    if n == 0:
        return (A, B, C, D), np.eye(0)
    lam, V = np.linalg.eig(A)
    cols, blocks, done = [], [], np.zeros(n, bool)
    for i in np.argsort(-np.abs(lam), kind="stable"):
        if done[i]:
            continue
        done[i] = True
        if abs(lam[i].imag) <= 1e-14 * max(1.0, abs(lam[i])):
            cols.append(np.real(V[:, i]))
            blocks.append(np.array([[lam[i].real]]))
            continue
        k = int(np.argmin(np.where(done, np.inf, np.abs(lam - np.conj(lam[i])))))
        done[k] = True
        li, vi = (lam[i], V[:, i]) if lam[i].imag > 0 else (lam[k], V[:, k])
        cols += [np.real(vi), np.imag(vi)]
        blocks.append(np.array([[li.real, li.imag], [-li.imag, li.real]]))
    T = np.column_stack(cols)  # unit eigenvectors: a pair's two columns share one scale
    if np.linalg.cond(T) > MODAL_COND_MAX:
        return (A, B, C, D), np.eye(n)
    Am = np.zeros((n, n))
    r = 0
    for b in blocks:
        Am[r:r + len(b), r:r + len(b)] = b
        r += len(b)
    Bm, Cm = np.linalg.solve(T, B), C @ T
    # the same transfer function (z = e^{j w Ts} up to Nyquist)
    H0, H1 = _response(A, B, C, D, Ts), _response(Am, Bm, Cm, D, Ts)
    err, gain = np.abs(H1 - H0).max(), np.abs(H0).max()
    if err > check * gain:
        return (A, B, C, D), np.eye(n)  # not faithful enough in floating point: keep it
    return (Am, Bm, Cm, D), T


def rounding_zeros(A, B, C, D, Ts, rel=ROUNDING_ZERO, check=1e-9):
    """(A, B, C, D) with the entries that are rounding residue set to exact zeros.

    The Glover-McFarlane Ks of a loop whose channels decouple (the parked-rotor
    loop: attitude, and the spin) couples them only through entries of 1e-17
    against O(1e-3..10) (Riccati solutions in floating point).  Entries below
    ``rel`` times the block's largest are set to zero so that the controller's
    sparse products skip them; the frequency response (Tustin, z = e^{j w Ts},
    up to Nyquist) must then equal the original one within ``check`` of its
    largest gain; if it does not (a genuinely small entry was hit), the block
    is returned as it came."""
    mats = [np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D)]
    if not np.size(mats[3]):
        return mats
    scale = max(np.abs(M).max() for M in mats if M.size)
    out = [np.where(np.abs(M) < rel * scale, 0.0, M) for M in mats]
    n = mats[0].shape[0] if mats[0].size else 0
    if n:
        H0, H1 = _response(*mats, Ts), _response(*out, Ts)
        err, gain = np.abs(H1 - H0).max(), np.abs(H0).max()
        if err > check * gain:
            return mats  # a genuinely small entry was hit: keep them all
    return out


def sparse_block(A, B, C, D, n_in, n_out):
    """Compressed rows of the state-space block [A B; C D] (rows: next state,
    then output; columns: state, then input), exact zeros left out.

    Returns (row, col, val): row i holds val[row[i]:row[i+1]] at columns
    col[row[i]:row[i+1]], ascending, so that each row sums in the order of the
    dense product (state terms, then input terms) and gives the same numbers."""
    n = A.shape[0] if np.size(A) else 0
    M = np.zeros((n + n_out, n + n_in))
    if n:
        M[:n, :n], M[:n, n:], M[n:, :n] = A, B, C
    M[n:, n:] = D
    row, col, val = [0], [], []
    for r in M:
        nz = np.flatnonzero(r)
        col += nz.tolist()
        val += r[nz].tolist()
        row.append(len(col))
    return row, col, val


def _put_sparse(I, prefix, A, B, C, D, n_in, n_out):
    _put_rows(I, prefix, [sparse_block(A, B, C, D, n_in, n_out)])


def _put_rows(I, prefix, blocks):
    """Sparse blocks (sparse_block's (row, col, val)) one after the other into
    ``I.<prefix>`` and ``I.<prefix>_row``: each block's row pointers, offset
    to its first entry in the shared pool."""
    row, col, val = [], [], []
    for r, c, v in blocks:
        row += [len(val) + x for x in r]
        col += c
        val += v
    if len(row) > len(getattr(I, f"{prefix}_row")):
        raise ValueError(f"{prefix} has {len(blocks)} blocks, more than the controller's capacity")
    entries = getattr(I, prefix)
    if len(val) > len(entries):
        raise ValueError(f"{prefix} has {len(val)} non-zero entries, more than the controller's "
                         f"capacity (RL_{prefix.upper()}_NNZ_MAX = {len(entries)})")
    getattr(I, f"{prefix}_row")[:len(row)] = row
    for e, c, v in zip(entries, col, val):
        e.col, e.val = c, v
