"""The exported controller on a Cortex-M4F (QEMU mps2-an386) against its host build.

A failure flight is recorded by flying the host build of a double bundle
around the generated plant (rotor 2 stops at 0.6 s, after a healthy flight
long enough for the thrust ceiling's weight; the controller is told at
0.7 s, 2000 samples at 1 kHz); its measurements are replayed through
rl_step on the M4 (QEMU, semihosting) and on the host, and every thrust
command is compared: the double M4 build with the double host build to
1e-12, the float M4 build with the double host build to 1e-5 (normwise per
sample: the largest difference over the largest command of the sample).

Without arm-none-eabi-gcc / qemu-system-arm these tests skip with one line
(ROTORLOSS_REQUIRE_ARM=1, as in CI, makes that a failure).
"""
import os
import subprocess

import numpy as np
import pytest

from rotorloss import export
from rotorloss.embedded import replay as rp
from rotorloss.embedded import toolchain as tc

MISSING = tc.missing_tools()
if MISSING:
    if os.environ.get("ROTORLOSS_REQUIRE_ARM"):
        raise RuntimeError(f"ROTORLOSS_REQUIRE_ARM is set but {', '.join(MISSING)} missing")
    pytest.skip(f"Cortex-M4 tests need {', '.join(MISSING)} (apt-get install gcc-arm-none-eabi "
                "libnewlib-arm-none-eabi qemu-system-arm)", allow_module_level=True)

M4 = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-Os",
      "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wdouble-promotion"]
DOUBLE_MATH = ("sin", "cos", "tan", "sqrt", "atan2", "asin", "acos", "atan", "exp", "log", "pow",
               "fabs", "floor", "fmod")
HEAP = ("malloc", "free", "calloc", "realloc", "_malloc_r", "_free_r", "_sbrk")


def make(bundle, *targets, **variables):
    proc = subprocess.run(["make", "-s", "-C", str(bundle), *targets,
                           *(f"{k}={v}" for k, v in variables.items())],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]


@pytest.fixture(scope="module")
def vehicle():
    from rotorloss.vehicle import Vehicle
    return Vehicle.paper()


@pytest.fixture(scope="module")
def bundles(vehicle, tmp_path_factory):
    root = tmp_path_factory.mktemp("m4")
    return {p: export.export_bundle(root / p, vehicle=vehicle, precision=p)
            for p in export.PRECISIONS}


@pytest.fixture(scope="module")
def flight(bundles, vehicle):
    return rp.record_failure_flight(bundles["double"], vehicle, rotor=2, t_fail=0.6,
                                    detect_delay=0.1, duration=2.0)


@pytest.fixture(scope="module")
def replays(bundles, flight):
    """{precision: (host output, M4 output)} of the same replay."""
    out = {}
    for p, b in bundles.items():
        rp.write_replay_header(flight, b / "replay" / "replay_data.h", p)
        make(b, "replay")
        host = subprocess.run([str(b / "build/host/replay")], capture_output=True, text=True)
        assert host.returncode == 0
        status, text = tc.run_qemu(b / "build/m4/replay.elf")
        assert status == 0, text[-500:]
        out[p] = (rp.parse_replay_output(host.stdout, p, len(flight.meas)),
                  rp.parse_replay_output(text, p, len(flight.meas)))
    return out


def normwise(a, ref):
    return np.max(np.abs(a - ref), axis=1) / np.max(np.abs(ref), axis=1)


# --- the board: start-up code, semihosting ------------------------------------------------------

def test_startup_copies_data_zeroes_bss_enables_fpu_and_exits_with_status(bundles, tmp_path):
    """An image whose main returns 40 + (checks failed): QEMU's exit code is main's value."""
    src = tmp_path / "t.c"
    src.write_text(r"""
static volatile int data_word = 0x5a5a1234;
static volatile int bss_words[64];
static volatile float x = 1.25f;
int main(void) {
  int i, bad = 0;
  if (data_word != 0x5a5a1234) bad |= 1;
  for (i = 0; i < 64; ++i) if (bss_words[i] != 0) bad |= 2;
  if (x * 3.0f != 3.75f) bad |= 4;   /* a VFP instruction: faults (status 99) without CPACR */
  return 40 + bad;
}
""")
    m4 = bundles["float"] / "m4"
    elf = tmp_path / "t.elf"
    subprocess.run(["arm-none-eabi-gcc", *M4, f"-I{m4}", str(src), str(m4 / "startup.c"),
                    str(m4 / "semihost.c"), "-T", str(m4 / "mps2_an386.ld"), "-nostartfiles",
                    "--specs=nosys.specs", "-Wl,--gc-sections", "-o", str(elf)], check=True)
    assert any(n == "vmul.f32" for n in _mnemonics(elf))
    status, _ = tc.run_qemu(elf, timeout=30)
    assert status == 40


def _mnemonics(elf):
    out = subprocess.run(["arm-none-eabi-objdump", "-d", str(elf)], capture_output=True,
                         text=True, check=True).stdout
    return [line.split("\t")[2].strip() for line in out.splitlines() if line.count("\t") >= 2]


def test_bundle_make_test_runs_the_example_under_qemu(bundles):
    proc = subprocess.run(["make", "-s", "-C", str(bundles["float"]), "test"], capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("mode ")]
    assert len(lines) == 2  # host, then the M4 under QEMU
    host = np.array(lines[0].split("thrusts")[1].split()[:4], float)
    m4 = np.array(lines[1].split("thrusts")[1].split()[:4], float)
    assert np.allclose(host, m4, atol=1e-4)


# --- what the float image links -----------------------------------------------------------------

def test_float_m4_build_has_no_heap_and_no_double_math(bundles):
    make(bundles["float"], "cortex-m4", "m4-probes")
    make(bundles["double"], "cortex-m4", "m4-probes")
    for target in ("build/m4/librotorloss.a", "build/m4/controller_probe.elf"):
        names = {n for n, _t, _s in tc.symbols(bundles["float"] / target)}
        assert "rl_step" in names
        assert not names & set(DOUBLE_MATH), (target, names & set(DOUBLE_MATH))
        assert not names & set(HEAP), (target, names & set(HEAP))
        assert not [n for n in names if n.startswith("__aeabi_d")], target
    # the same check finds the double build's soft-float calls and libm (it can fail)
    dnames = {n for n, _t, _s in tc.symbols(bundles["double"] / "build/m4/controller_probe.elf")}
    assert "__aeabi_dmul" in dnames and dnames & {"sin", "cos"}


def test_float_m4_controller_fits_its_flash_and_ram_budgets(bundles):
    """Linked with and without the controller (same start-up code): <= 24 KiB of code,
    rl_controller + .data + .bss <= 2 KiB."""
    b = bundles["float"]
    make(b, "m4-probes")
    empty = tc.section_sizes(b / "build/m4/empty_probe.elf")
    full = tc.section_sizes(b / "build/m4/controller_probe.elf")
    text = full[".text"] - empty[".text"]
    probe_io = sum(s for n, _t, s in tc.symbols(b / "build/m4/controller_probe.elf")
                   if n in ("probe_meas", "probe_cmd", "probe_rotor"))
    ram = sum(full.get(s, 0) - empty.get(s, 0) for s in (".data", ".bss")) - probe_io
    assert 4096 < text <= 24 * 1024, text
    assert 0 < ram <= 2 * 1024, ram


# --- the replay: M4 against host ----------------------------------------------------------------

def test_recorded_flight_goes_through_the_hand_over(flight):
    """The baked design's onboard detector hands over by itself, before the
    recording's report (0.1 s after the failure at 0.6 s, sample 600), and
    more than 1,000 samples are flown after it."""
    k_fail = 600
    switch = int(np.argmax(flight.mode == 1))
    assert k_fail < switch <= min(flight.fail_sample, k_fail + 50)
    assert np.all(flight.mode[:switch] == 0) and np.all(flight.mode[switch:] == 1)
    assert len(flight.meas) - switch >= 1000
    assert np.all(flight.cmd[switch:, 1] == 0.0)  # nothing asked of the failed rotor
    spin = flight.meas[-200:, 5]
    assert np.all(spin > 1.0)  # spinning about z as the failed-rotor hover needs (r_bar > 0)


def test_host_replay_reproduces_the_recording(flight, replays):
    host, _m4 = replays["double"]
    assert np.array_equal(host.mode, flight.mode)
    assert np.max(normwise(host.cmd, flight.cmd)) <= 1e-12


def test_double_m4_matches_host_double(replays):
    host, m4 = replays["double"]
    assert np.array_equal(m4.mode, host.mode)
    assert np.max(normwise(m4.cmd, host.cmd)) <= 1e-12


def test_float_m4_matches_host_double(replays):
    host_d, _ = replays["double"]
    host_f, m4_f = replays["float"]
    assert np.array_equal(m4_f.mode, host_d.mode)
    assert np.max(normwise(m4_f.cmd, host_d.cmd)) <= 1e-5
    # and the float M4 build is the float host build up to libm and instruction selection
    assert np.max(normwise(m4_f.cmd, host_f.cmd)) <= 1e-5


def test_controller_state_fits_and_stack_is_measured(replays):
    for p, (host, m4) in replays.items():
        assert m4.sizeof_controller <= host.sizeof_controller  # 32-bit pointers and longs
        assert 0 < m4.stack_bytes < 4096, (p, m4.stack_bytes)


# --- the simulator's own failure flight ---------------------------------------------------------

def test_bundle_replays_the_simulators_failure_flight(bundles, vehicle):
    """The measurements the simulator handed its controller, replayed through the bundle: the
    commands are the simulator's (the same controller source, the same design), on the host and
    on the M4; the float M4 build stays within 1e-5 of them."""
    from rotorloss import scenarios as sc
    from rotorloss.failure_case import FailureCase
    x0 = sc.failure_initial_state()
    res, _sim = sc.run_failure(FailureCase(2, vehicle), duration=1.8, fail_at=0.6, detect_delay=None,
                               target=sc.FAILURE_TARGET, x0=x0, measurements=True)
    flight = rp.flight_from_simulation(res, x0, sc.FAILURE_TARGET, 1000.0)
    assert len(flight.meas) >= 1000 and flight.mode[-1] == 1 and flight.mode[0] == 0
    outs = {}
    for p, b in bundles.items():
        data = b / "replay-sim"
        rp.write_replay_header(flight, data / "replay_data.h", p)
        make(b, "replay", REPLAY_DATA=data, HOST_DIR="build/host-sim", M4_DIR="build/m4-sim")
        host = subprocess.run([str(b / "build/host-sim/replay")], capture_output=True, text=True)
        status, text = tc.run_qemu(b / "build/m4-sim/replay.elf")
        assert host.returncode == 0 and status == 0
        outs[p] = [rp.parse_replay_output(t, p, len(flight.meas)) for t in (host.stdout, text)]
    for out in outs["double"]:
        assert np.array_equal(out.mode, flight.mode)
        assert np.max(normwise(out.cmd, flight.cmd)) <= 1e-12
    m4_float = outs["float"][1]
    assert np.array_equal(m4_float.mode, flight.mode)
    assert np.max(normwise(m4_float.cmd, flight.cmd)) <= 1e-5


def test_a_simulated_flight_of_another_true_vehicle_replays_on_the_host(bundles):
    """A failure flight the simulator flew with a lighter true vehicle and
    noise (flight_from_simulation) replays on the host build bit for bit:
    the replay, like the world, seeds nothing of the true vehicle (it once
    seeded m_true g / 4, 1.6e-3 N off the world's commands)."""
    from rotorloss import scenarios as sc
    from rotorloss.failure_case import FailureCase
    from rotorloss.vehicle import Vehicle
    case = FailureCase(2)
    true = Vehicle.paper(m=0.45, name="lighter")
    sim = sc.outer_simulator(case, true_vehicle=true, world={"noise_rate": 1e-3, "seed": 5})
    result, _ = sc.run_failure(case, duration=2.0, fail_at=0.6, detect_delay=None, sim=sim, measurements=True)
    x0 = sc.failure_initial_state()
    flight = rp.flight_from_simulation(result, x0, sc.FAILURE_TARGET, 1000.0)
    assert flight.thrust0 is None
    b = bundles["double"]
    rp.write_replay_header(flight, b / "replay" / "replay_data.h", "double")
    make(b, "replay")
    host = subprocess.run([str(b / "build/host/replay")], capture_output=True, text=True)
    assert host.returncode == 0
    out = rp.parse_replay_output(host.stdout, "double", len(flight.meas))
    assert np.array_equal(out.mode, flight.mode)
    assert np.max(normwise(out.cmd, flight.cmd)) <= 1e-12
