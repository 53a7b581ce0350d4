"""Recorded failure flights for replays of an exported bundle.

:func:`record_failure_flight` flies the host build of a bundle in a closed
loop around the generated verification plant (``plant``, RK4, the vehicle's
thrust saturation and rate limit; the failed rotor's thrust drops to zero at
``t_fail`` and the controller is told ``detect_delay`` later) and keeps the
12 measurements it handed the controller each sample.
:func:`write_replay_header` turns them into the ``replay_data.h`` that the
bundle's harness/replay.c feeds to rl_step on the host and on the Cortex-M4;
:func:`parse_replay_output` reads what the harness prints.
"""
from __future__ import annotations

import ctypes
import struct
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .cinit import c_real

_SHIM = r"""
#include "rl_design.h"
static rl_controller shim_ctl;
int shim_init(const rl_real hold[3], rl_real yaw, const rl_real f0[4]) {
  return rl_init(&shim_ctl, hold, yaw) | rl_set_thrust_estimate(&shim_ctl, f0);
}
int shim_report(int rotor) { return rl_report_failure(&shim_ctl, rotor); }
int shim_step(const rl_real meas[12], rl_real f[4]) { return rl_step(&shim_ctl, meas, f); }
"""


class ReplayError(RuntimeError):
    """A recording or replay that went wrong (build failure, lost flight, bad output)."""


@dataclass
class FailureFlight:
    """A recorded flight: what the controller was given and what it answered.

    Attributes
    ----------
    meas : (N, 12) measurements (phi, theta, psi, p, q, r, x, y, z, vx, vy, vz)
    cmd : (N, 4) thrust commands of the recording build (N)
    mode : (N,) rl_step return values
    hold, yaw, thrust0 : rl_init position (m) and yaw (rad); seeded thrusts (N;
        None: none, the controller starts at its design's hover as the world's does)
    fail_sample, rotor : rl_report_failure(rotor) is called before sample fail_sample
    target : rl_set_target after rl_init (None: not called)
    """

    meas: np.ndarray
    cmd: np.ndarray
    mode: np.ndarray
    hold: np.ndarray
    yaw: float
    thrust0: np.ndarray | None
    fail_sample: int
    rotor: int
    rate_hz: float
    target: np.ndarray | None = None


def bundle_defines(bundle: Path) -> list[str]:
    out = subprocess.run(["make", "-s", "-C", str(bundle), "print-defs"], capture_output=True,
                         text=True)
    if out.returncode != 0:
        raise ReplayError(f"make print-defs failed in {bundle}: {out.stderr.strip()}")
    return out.stdout.split()


def _host_controller(bundle: Path, cc: str, workdir: Path):
    shim = workdir / "shim.c"
    shim.write_text(_SHIM)
    lib = workdir / "libshim.so"
    cmd = [cc, "-O2", "-std=c99", "-fPIC", "-shared", *bundle_defines(bundle), f"-I{bundle}",
           str(shim), *(str(bundle / f) for f in ("rotorloss.c", "rl_laws.c", "rl_design.c")),
           "-o", str(lib), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise ReplayError(f"building the host controller failed: {proc.stderr.strip()[:400]}")
    return ctypes.CDLL(str(lib))


def record_failure_flight(bundle, vehicle, rotor=2, t_fail=0.6, detect_delay=0.1, duration=2.0,
                          hold=(0.0, 0.0, 2.0), substeps=4, cc="cc") -> FailureFlight:
    """Fly a double bundle around the generated plant through a failure of ``rotor``.

    The vehicle hovers healthy at ``hold``; at ``t_fail`` rotor ``rotor`` stops
    (its thrust is zero from then on, whatever is commanded); the controller
    is told ``detect_delay`` later.  The plant integrates with RK4,
    ``substeps`` steps per controller period, the commands held (zero-order),
    saturated to [f_min, f_max] and rate limited to the vehicle's rate_limit.
    """
    from ..native import default_library
    bundle = Path(bundle)
    manifest = (bundle / "bundle.json").read_text()
    if '"precision": "double"' not in manifest:
        raise ReplayError("record with a double bundle (the recording is the reference)")
    rate = float(__import__("json").loads(manifest)["rate_hz"])
    plant = default_library().function("plant")
    params = np.asarray(vehicle.params, dtype=float)
    Ts = 1.0 / rate
    h = Ts / substeps
    n = int(round(duration * rate))
    fail_sample = int(round((t_fail + detect_delay) * rate))
    k_fail = int(round(t_fail * rate))
    with tempfile.TemporaryDirectory() as tmp:
        lib = _host_controller(bundle, cc, Path(tmp))
        D3, D4, D12 = ctypes.c_double * 3, ctypes.c_double * 4, ctypes.c_double * 12
        hold_c = D3(*hold)
        f0 = np.full(4, vehicle.m * vehicle.g / 4.0)
        if lib.shim_init(hold_c, ctypes.c_double(0.0), D4(*f0)) != 0:
            raise ReplayError("rl_init refused the baked design")
        x = np.zeros(12)
        x[6:9] = hold
        f_act = f0.copy()
        meas = np.empty((n, 12))
        cmd = np.empty((n, 4))
        mode = np.empty(n, dtype=int)
        m_c, f_c = D12(), D4()
        for k in range(n):
            if k == fail_sample:
                lib.shim_report(ctypes.c_int(rotor))
            meas[k] = x
            m_c[:] = list(x)
            mode[k] = lib.shim_step(m_c, f_c)
            cmd[k] = f_c[:]
            step = np.clip(cmd[k] - f_act, -vehicle.rate_limit * Ts, vehicle.rate_limit * Ts)
            f_act = np.clip(f_act + step, vehicle.f_min, vehicle.f_max)
            if k >= k_fail:
                f_act[rotor - 1] = 0.0
            for _ in range(substeps):
                x = _rk4(plant, x, f_act, params, h)
            if not np.all(np.isfinite(x)) or x[8] < 0:
                raise ReplayError(f"the recorded flight was lost at t = {(k + 1) * Ts:.3f} s")
    return FailureFlight(meas=meas, cmd=cmd, mode=mode, hold=np.asarray(hold, float), yaw=0.0,
                         thrust0=f0, fail_sample=fail_sample, rotor=rotor, rate_hz=rate)


def flight_from_simulation(result, x0, target, rate_hz) -> FailureFlight:
    """The failure flight the simulator flew (``Simulator.run(..., measurements=True)``):
    the measurements it handed the controller and the commands it got back.

    The world calls rl_init_design(x0[6:9], x0[2]) and rl_set_target(target),
    seeds nothing (the controller's thrust model starts at its design's
    hover, never at the true vehicle's), and at the sample it reports the
    failure (``summary['declared_at']``) calls rl_report_failure(rotor).
    """
    from ..simulator import LOG_COLUMNS
    if result.measurements is None:
        raise ReplayError("the simulation was run without measurements=True")
    declared = result.summary.get("declared_at", -1.0)
    if declared is None or declared < 0:
        raise ReplayError("the simulated flight never handed over to the fault-tolerant loops")
    log = result.log
    cmd = np.c_[[log[:, LOG_COLUMNS.index(f"f{j}_cmd")] for j in range(1, 5)]].T
    mode = log[:, LOG_COLUMNS.index("mode")].astype(int)
    # the replay reports the failure at the first sample flown fault tolerant (a
    # detector's declaring call still flies the healthy law; the replayed
    # controller's own detector then declares at the same sample)
    return FailureFlight(meas=np.asarray(result.measurements, float), cmd=cmd, mode=mode,
                         hold=np.asarray(x0[6:9], float), yaw=float(x0[2]),
                         thrust0=None,
                         fail_sample=int(np.argmax(mode == 1)), rotor=result.rotor,
                         rate_hz=rate_hz, target=np.asarray(target, float))


def _rk4(plant, x, f, params, h):
    k1 = np.asarray(plant(x, f, params)).ravel()
    k2 = np.asarray(plant(x + 0.5 * h * k1, f, params)).ravel()
    k3 = np.asarray(plant(x + 0.5 * h * k2, f, params)).ravel()
    k4 = np.asarray(plant(x + h * k3, f, params)).ravel()
    return x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)


def write_replay_header(flight: FailureFlight, path, precision, switch_probe=False) -> Path:
    """replay_data.h: the flight's inputs as rl_real literals of ``precision``
    (``switch_probe``: after the flight the harness also times two moves of
    the hover-spin schedule, which a short recording does not reach)."""
    def arr(values):
        return ", ".join(c_real(float(v), precision) for v in values)
    n = len(flight.meas)
    rows = ",\n".join("  " + arr(row) for row in flight.meas)
    text = (
        "/* replay_data.h: a recorded failure flight (rotorloss.embedded.replay). */\n"
        "#ifndef RL_REPLAY_DATA_H\n#define RL_REPLAY_DATA_H\n\n"
        f"#define RL_REPLAY_N {n}L\n"
        f"#define RL_REPLAY_FAIL_SAMPLE {flight.fail_sample}L /* rl_report_failure before it */\n"
        f"#define RL_REPLAY_FAIL_ROTOR {flight.rotor}\n"
        + ("#define RL_REPLAY_SWITCH_PROBE 1\n" if switch_probe else "") + "\n"
        f"static const rl_real rl_replay_hold[3] = {{{arr(flight.hold)}}};\n"
        f"static const rl_real rl_replay_yaw = {c_real(flight.yaw, precision)};\n"
        + ("" if flight.thrust0 is None else
           "#define RL_REPLAY_HAS_THRUST0 1\n"
           f"static const rl_real rl_replay_thrust0[4] = {{{arr(flight.thrust0)}}};\n")
        + ("" if flight.target is None else
           "#define RL_REPLAY_HAS_TARGET 1\n"
           f"static const rl_real rl_replay_target[3] = {{{arr(flight.target)}}};\n")
        + f"static const rl_real rl_replay_meas[RL_REPLAY_N * 12] = {{\n{rows}\n}};\n\n"
        "#endif\n")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


@dataclass
class ReplayOutput:
    mode: np.ndarray
    cmd: np.ndarray
    sizeof_controller: int
    stack_bytes: int | None


def parse_replay_output(text: str, precision: str, n: int) -> ReplayOutput:
    """Modes and thrusts (decoded from their exact bits) printed by harness/replay.c."""
    fmt, width = ("<f", 8) if precision == "float" else ("<d", 16)
    sizeof = stack = None
    modes, cmds = [], []
    for line in text.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "sizeof":
            sizeof = int(parts[1])
        elif parts[0] == "stack":
            stack = int(parts[1])
        elif len(parts) == 5 and all(len(p) == width for p in parts[1:]):
            modes.append(int(parts[0]))
            cmds.append([struct.unpack(fmt, int(p, 16).to_bytes(width // 2, "little"))[0]
                         for p in parts[1:]])
    if len(modes) != n or sizeof is None:
        raise ReplayError(f"replay printed {len(modes)} of {n} samples"
                          + ("" if sizeof is not None else " and no sizeof line"))
    return ReplayOutput(mode=np.array(modes), cmd=np.array(cmds), sizeof_controller=sizeof,
                        stack_bytes=stack)
