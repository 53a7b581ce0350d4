"""Flash, RAM and time of the exported controller: Cortex-M4F (QEMU) and host.

Exports the paper vehicle's controller at 1 kHz as a float and a double
bundle, records a failure flight (rotor 2 stops at 0.6 s, hand-over at
0.7 s, 2 s at 1 kHz, flown by the host double build around the generated
plant) and measures, for each precision:

* flash: the controller's .text (and read-only data), the difference between
  two images with the same start-up code, with and without the controller
  (four failure cases, healthy law, outer loop, libm and compiler-runtime
  parts), -Os;
* RAM: sizeof(rl_controller) + .data + .bss the controller adds; the stack
  high-water of the replay (main + rl_step, painted stack);
* instructions executed per rl_step over the flight under QEMU
  (``-singlestep -d exec,nochain``, every rl_step bracketed by markers):
  worst case, median, per mode;
* host x86-64 -O2: rl_step wall time over the flight (median of 21 replays).

Usage: python bench/bench_embedded.py [--update-figures]
  --update-figures  also write runtime/rotorloss/templates/figures.json (the
                    README of exported bundles quotes it)
"""
from __future__ import annotations

import argparse
import ctypes
import json
import platform
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

BUDGET = {"text_bytes": 24 * 1024, "ram_bytes": 2 * 1024, "instr_worst": 2500,
          "host_median_ns": 1000}


def make(bundle, *targets, **variables):
    proc = subprocess.run(["make", "-s", "-C", str(bundle), *targets,
                           *(f"{k}={v}" for k, v in variables.items())],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"make {' '.join(targets)} failed in {bundle}:\n{proc.stderr[-2000:]}")


def flash_and_ram(bundle, tc, m4_dir="build/m4"):
    empty = tc.section_sizes(bundle / m4_dir / "empty_probe.elf")
    full = tc.section_sizes(bundle / m4_dir / "controller_probe.elf")
    syms = tc.symbols(bundle / m4_dir / "controller_probe.elf")
    sizes = {n: s for n, _t, s in syms}
    probe_io = sum(sizes.get(n, 0) for n in ("probe_meas", "probe_cmd", "probe_rotor"))
    ctl = sizes.get("probe_ctl", 0)
    ram = sum(full.get(s, 0) - empty.get(s, 0) for s in (".data", ".bss")) - probe_io
    # where the code goes: the bundle's own objects vs libm / compiler runtime
    own = {}
    for obj in ("rotorloss.o", "rl_laws.o", "rl_design.o"):
        names = {n for n, t, _s in tc.symbols(bundle / m4_dir / obj) if t in "tT"}
        own[obj] = sum(s for n, t, s in syms if t in "tT" and n in names)
    text = full[".text"] - empty[".text"]
    return {"text_bytes": text, "rodata_bytes": full.get(".rodata", 0) - empty.get(".rodata", 0),
            "ram_bytes": ram, "sizeof_controller": ctl,
            "text_controller": own["rotorloss.o"], "text_laws": own["rl_laws.o"],
            "text_libs": text - own["rotorloss.o"] - own["rl_laws.o"] - own["rl_design.o"]}


SWITCH_PROBES = 2  # the harness's moves of the hover-spin schedule after the flight (down, up)


def instruction_counts(bundle, flight, tc, elf="build/m4/replay.elf", profile=False):
    counts = tc.count_steps(bundle / elf, profile=profile)
    c_all = np.array(counts.per_step)
    n = len(flight.meas)
    if len(c_all) != n + SWITCH_PROBES:
        sys.exit(f"counted {len(c_all)} steps of {n} + {SWITCH_PROBES} schedule moves")
    c, moves = c_all[:n], c_all[n:]
    # by the mode each recorded call flew in (the onboard detector hands over
    # before the recording's own report at fail_sample)
    ft_calls = np.asarray(flight.mode) == 1
    healthy, ft = c[~ft_calls], c[ft_calls]
    return {"instr_worst": int(c_all.max()), "instr_median": int(np.median(c)),
            "instr_worst_step": int(c_all.argmax()),
            "instr_flight_worst": int(c.max()),
            "instr_schedule_moves": [int(x) for x in moves],
            "instr_healthy_median": int(np.median(healthy)), "instr_healthy_worst": int(healthy.max()),
            "instr_ft_median": int(np.median(ft)), "instr_ft_worst": int(ft.max()),
            "marker_cost": counts.marker_cost,
            "worst_step_profile": (dict(sorted(counts.profiles[int(c_all.argmax())].items(),
                                               key=lambda kv: -kv[1]))
                                   if profile else None)}


def host_timing(bundle):
    out = subprocess.run([str(bundle / "build/host/timing")], capture_output=True, text=True,
                         check=True).stdout
    vals = dict(line.split() for line in out.splitlines())
    return {"host_median_ns": int(vals["median_ns"]), "host_p99_ns": int(vals["p99_ns"]),
            "host_mean_best_pass_ns": float(vals["mean_best_pass_ns"])}


def _cpu():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(cmd):
    try:
        return subprocess.run(cmd, capture_output=True, text=True).stdout.splitlines()[0]
    except (OSError, IndexError):
        return "?"


# the recorded flight: rotor 2 stops after a healthy flight long enough for the
# thrust ceiling's weight (0.5 s), the recording reports it DETECT_DELAY later
T_FAIL = 0.6
DETECT_DELAY = 0.1


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--update-figures", action="store_true")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", RuntimeWarning)
    from rotorloss import export
    from rotorloss.design import build_design
    from rotorloss.embedded import replay as rp
    from rotorloss.embedded import toolchain as tc
    from rotorloss.vehicle import Vehicle
    missing = tc.missing_tools()
    if missing:
        sys.exit(f"bench_embedded needs {', '.join(missing)}")
    vehicle = Vehicle.paper()
    fig = {}
    with tempfile.TemporaryDirectory() as tmp:
        bundles = {p: export.export_bundle(Path(tmp) / p, vehicle=vehicle, precision=p)
                   for p in ("float", "double")}
        flight = rp.record_failure_flight(bundles["double"], vehicle, rotor=2, t_fail=T_FAIL,
                                          detect_delay=DETECT_DELAY, duration=2.0)
        m4_cmd = {}
        for p, b in bundles.items():
            rp.write_replay_header(flight, b / "replay" / "replay_data.h", p, switch_probe=True)
            make(b, "replay", "m4-probes")
            r = fig[p] = flash_and_ram(b, tc)
            manifest = json.loads((b / "bundle.json").read_text())
            r["design_bytes"] = manifest["sizeof_rl_design"]
            # the sources measured: exported READMEs say whether theirs are the same
            r["sources"] = {k: manifest["files"][k] for k in export.MEASURED_SOURCES}
            r["design_bytes_simulator_capacities"] = ctypes.sizeof(
                type(build_design(vehicle, precision=p).struct))
            status, text = tc.run_qemu(b / "build/m4/replay.elf")
            if status != 0:
                sys.exit(f"the {p} replay failed under QEMU (status {status})")
            out = rp.parse_replay_output(text, p, len(flight.meas))
            m4_cmd[p] = out.cmd
            r["stack_bytes"] = out.stack_bytes
            r["sizeof_controller_m4"] = out.sizeof_controller
            r.update(instruction_counts(b, flight, tc, profile=(p == "float")))
            r.update(host_timing(b))
        host = subprocess.run([str(bundles["double"] / "build/host/replay")], capture_output=True,
                              text=True, check=True).stdout
        ref = rp.parse_replay_output(host, "double", len(flight.meas)).cmd
        for p in ("float", "double"):
            err = np.max(np.abs(m4_cmd[p] - ref), axis=1) / np.max(np.abs(ref), axis=1)
            fig[p]["err_vs_host_double_max"] = float(err.max())
            fig[p]["err_vs_host_double_median"] = float(np.median(err))
        # the float build at -O2 on the M4, for comparison
        bf = bundles["float"]
        make(bf, "replay", "m4-probes", M4_DIR="build/m4-O2", M4_OPT="-O2")
        o2 = flash_and_ram(bf, tc, "build/m4-O2")
        o2.update(instruction_counts(bf, flight, tc, "build/m4-O2/replay.elf"))
        fig["float_O2"] = {k: o2[k] for k in ("text_bytes", "instr_worst", "instr_median")}
    fig["design"] = "the paper vehicle at 1000 Hz"
    fig["measured_on"] = (f"QEMU mps2-an386 ({_version(['qemu-system-arm', '--version'])}), "
                          f"{_version(['arm-none-eabi-gcc', '--version'])}; host {_cpu()}, "
                          f"{_version(['cc', '--version'])}")
    fig["flight"] = (f"rotor 2 fails at {T_FAIL:g} s, hand-over at {T_FAIL + DETECT_DELAY:g} s, "
                     f"{len(flight.meas)} samples "
                     "at 1 kHz")

    f, d = fig["float"], fig["double"]
    rows = [
        ("controller .text, M4 -Os (B)", "text_bytes"),
        ("  of which rotorloss.c", "text_controller"),
        ("  of which rl_laws.c", "text_laws"),
        ("  of which libm + libgcc", "text_libs"),
        ("read-only data (B)", "rodata_bytes"),
        ("  of which the baked design (B)", "design_bytes"),
        ("  the design at the simulator's capacities (B)", "design_bytes_simulator_capacities"),
        ("sizeof(rl_controller) on M4 (B)", "sizeof_controller"),
        ("RAM: rl_controller + .data + .bss (B)", "ram_bytes"),
        ("stack high-water, main + rl_step (B)", "stack_bytes"),
        ("instructions / rl_step, worst", "instr_worst"),
        ("  over the recorded flight", "instr_flight_worst"),
        ("  a move of the hover-spin schedule (down / up)", "moves"),
        ("instructions / rl_step, median", "instr_median"),
        ("  healthy: median / worst", None),
        ("  fault tolerant: median / worst", None),
        ("host x86-64 -O2, median (ns)", "host_median_ns"),
        ("host x86-64 -O2, p99 (ns)", "host_p99_ns"),
    ]
    print(f"{fig['flight']}; {fig['measured_on']}")
    print(f"{'':42s} {'float':>14s} {'double':>14s} {'budget (float)':>15s}")
    for label, key in rows:
        if key == "moves":
            fv, dv = (" / ".join(str(x) for x in r["instr_schedule_moves"]) for r in (f, d))
            print(f"{label:42s} {fv:>14s} {dv:>14s}")
            continue
        if key is None:
            k = "healthy" if "healthy" in label else "ft"
            fv = f"{f[f'instr_{k}_median']} / {f[f'instr_{k}_worst']}"
            dv = f"{d[f'instr_{k}_median']} / {d[f'instr_{k}_worst']}"
            print(f"{label:42s} {fv:>14s} {dv:>14s}")
            continue
        budget = BUDGET.get(key)
        verdict = "" if budget is None else f"{budget:>8d} {'ok' if f[key] <= budget else 'MISSED'}"
        print(f"{label:42s} {f[key]:>14} {d[key]:>14} {verdict:>15s}")
    print("thrust commands on the M4 vs the host double build (normwise per sample): "
          f"float max {f['err_vs_host_double_max']:.2e}, median {f['err_vs_host_double_median']:.2e}; "
          f"double max {d['err_vs_host_double_max']:.2e}")
    prof = f["worst_step_profile"]
    worst_at = f["instr_worst_step"]
    where = (f"sample {worst_at}" if worst_at < len(flight.meas) else
             f"schedule move {worst_at - len(flight.meas) + 1}")
    print(f"float worst step ({where}), instructions by function: "
          + ", ".join(f"{k} {v}" for k, v in list(prof.items())[:10]))
    o2 = fig["float_O2"]
    print(f"float at -O2 on the M4: .text {o2['text_bytes']} B, instructions worst "
          f"{o2['instr_worst']}, median {o2['instr_median']}")
    if args.update_figures:
        path = export.FIGURES_FILE
        path.write_text(json.dumps(fig, indent=2, sort_keys=True) + "\n")
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
