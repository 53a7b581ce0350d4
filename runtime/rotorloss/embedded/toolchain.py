"""The ARM toolchain and QEMU's mps2-an386 (Cortex-M4F): find, build, run, count.

* :func:`missing_tools` says which of arm-none-eabi-gcc, -nm, -size and
  qemu-system-arm are not installed (tests skip with that one line).
* :func:`run_qemu` runs an image with semihosting and returns (exit status,
  stdout): the image's main() return value is QEMU's exit code.
* :func:`count_steps` runs an image with QEMU's per-instruction execution log
  (``-singlestep -d exec,nochain``, one line per executed instruction,
  written to a FIFO and counted as it streams) and returns the number of
  instructions executed between each ``rl_mark_begin``/``rl_mark_end`` pair
  (harness/replay.c brackets every rl_step with them), minus the markers'
  own cost measured by the pairs with nothing between them.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-nm", "arm-none-eabi-size", "arm-none-eabi-objdump",
         "qemu-system-arm")
QEMU_ARGS = ("-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-monitor", "none",
             "-serial", "none", "-semihosting-config", "enable=on,target=native")
CALIBRATION_PAIRS = 3  # harness/replay.c: empty marker pairs before the first rl_step


class ToolchainError(RuntimeError):
    """A tool that failed or an image that did not behave."""


def missing_tools() -> list[str]:
    return [t for t in TOOLS if shutil.which(t) is None]


def run_qemu(elf, timeout=120.0, extra=()) -> tuple[int, str]:
    """Run ``elf`` on the mps2-an386 board; (exit status, stdout)."""
    cmd = ["qemu-system-arm", *QEMU_ARGS, *extra, "-kernel", str(elf)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise ToolchainError(f"{Path(elf).name} did not finish within {timeout:g} s under QEMU") from None
    return proc.returncode, proc.stdout


@dataclass
class StepCounts:
    """Instructions executed per rl_step (markers' cost removed) and in total."""

    per_step: list
    marker_cost: int
    total: int
    stdout: str
    status: int
    profiles: list | None = None


_BEGIN = b" rl_mark_begin\n"
_END = b" rl_mark_end\n"


def _read_exec_log(path, profile):
    """Instructions between marker lines, read in large blocks (counts newlines
    between marker positions at C speed).  With ``profile``, also a per-symbol
    histogram of the marked instructions, one list entry per interval."""
    counts, hists, total = [], [], 0
    inside, n = False, 0
    hist = {}
    tail = b""
    with open(path, "rb") as f:
        while True:
            block = f.read(1 << 22)
            if not block:
                break
            data = tail + block
            cut = data.rfind(b"\n") + 1
            data, tail = data[:cut], data[cut:]
            total += data.count(b"\n")
            pos = 0
            while True:
                b = data.find(_BEGIN, pos) if not inside else -1
                e = data.find(_END, pos) if inside else -1
                hit = b if not inside else e
                if hit < 0:
                    if inside:
                        n += data.count(b"\n", pos)
                        if profile:
                            _histogram(data[pos:], hist)
                    break
                end_of_line = data.index(b"\n", hit) + 1
                if inside:
                    line_start = data.rfind(b"\n", 0, hit) + 1
                    n += data.count(b"\n", pos, line_start)
                    if profile:
                        _histogram(data[pos:line_start], hist)
                    counts.append(n)
                    hists.append(hist)
                    inside, hist = False, {}
                else:
                    inside, n = True, 0
                pos = end_of_line
    return {"counts": counts, "total": total, "profiles": hists if profile else None}


def _histogram(chunk, hist):
    for line in chunk.splitlines():
        name = line.rsplit(b" ", 1)[-1].decode(errors="replace")
        hist[name] = hist.get(name, 0) + 1


def count_steps(elf, timeout=600.0, profile=False) -> StepCounts:
    """Count executed instructions per marked step (see module docstring); with
    ``profile``, ``StepCounts.profiles`` holds each step's {function: instructions}."""
    with tempfile.TemporaryDirectory() as tmp:
        fifo = Path(tmp) / "exec.fifo"
        os.mkfifo(fifo)
        result = {}

        def reader():
            try:
                result.update(_read_exec_log(fifo, profile))
            except Exception as e:  # reported below, in the caller's thread
                result["error"] = e

        th = threading.Thread(target=reader, daemon=True)
        th.start()
        status, out = run_qemu(elf, timeout=timeout,
                               extra=("-singlestep", "-d", "exec,nochain", "-D", str(fifo)))
        th.join(timeout=60)
        if "error" in result:
            raise ToolchainError(f"reading the QEMU execution log failed: {result['error']}")
        if th.is_alive() or "counts" not in result:
            raise ToolchainError("the QEMU execution log was not read to its end")
    counts = result["counts"]
    if len(counts) <= CALIBRATION_PAIRS:
        raise ToolchainError(f"only {len(counts)} marked intervals in the execution log")
    base = counts[:CALIBRATION_PAIRS]
    if len(set(base)) != 1:
        raise ToolchainError(f"the empty marker pairs differ: {base}")
    profiles = result["profiles"][CALIBRATION_PAIRS:] if profile else None
    return StepCounts(per_step=[c - base[0] for c in counts[CALIBRATION_PAIRS:]],
                      marker_cost=base[0], total=result["total"], stdout=out, status=status,
                      profiles=profiles)


def section_sizes(elf) -> dict:
    """{section: bytes} of an ELF (arm-none-eabi-size -A)."""
    out = subprocess.run(["arm-none-eabi-size", "-A", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    sizes = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0].startswith(".") and parts[1].isdigit():
            sizes[parts[0]] = int(parts[1])
    return sizes


def symbols(path) -> list[tuple[str, str, int]]:
    """(name, nm type letter, size) of every symbol of an ELF or archive
    (undefined symbols have size 0)."""
    out = subprocess.run(["arm-none-eabi-nm", "-S", "--size-sort", "-A", str(path)],
                         capture_output=True, text=True, check=True).stdout
    syms = []
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4:
            syms.append((parts[3], parts[2], int(parts[1], 16)))
    undef = subprocess.run(["arm-none-eabi-nm", "-u", str(path)], capture_output=True,
                           text=True, check=True).stdout
    for line in undef.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0] == "U":
            syms.append((parts[1], "U", 0))
    return syms
