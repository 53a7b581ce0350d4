"""The paper's inner-loop flight (Sec. IV.A) for every failed rotor, and the simulator's guards."""
import json
import subprocess
import sys

import numpy as np
import pytest

from rotorloss import FailureCase
from rotorloss.scenarios import inner_initial_state, run_inner, summarize
from rotorloss.simulator import ConfigError, Simulator


@pytest.fixture(scope="module", params=(1, 2, 3, 4))
def flight(request, clib):
    """Sec. IV.A with the crossover-study inner loop (the paper's design, 30 rad/s)."""
    case = FailureCase(request.param, library=clib)
    result, sim = run_inner(case, duration=60.0, crossover=30.0)
    return case, result, summarize(result)


@pytest.mark.parametrize("rotor", (1, 2, 3, 4))
@pytest.mark.parametrize("precision", ("double", "float"))
def test_inner_scenario_converges_with_the_flight_loop(clib, rotor, precision):
    """The parked-rotor loop, which flies every scenario, also meets Sec. IV.A's
    criteria, in both builds of the onboard controller."""
    case = FailureCase(rotor, library=clib)
    sim = Simulator(case, precision=precision)
    assert sim.design.name == "parked-rotor"
    result, _ = run_inner(case, duration=60.0, sim=sim)
    last = summarize(result)["max_abs_last_5s"]
    assert result.status == "ok"
    assert last["phi"] < 1e-3 and last["theta"] < 1e-3 and last["r_minus_r_bar"] < 1e-2


def test_inner_scenario_converges(flight):
    case, result, summary = flight
    assert result.status == "ok"
    assert result.t[-1] == pytest.approx(60.0)
    last = summary["max_abs_last_5s"]
    assert last["phi"] < 1e-3 and last["theta"] < 1e-3
    assert last["r_minus_r_bar"] < 1e-2
    assert np.all(np.isfinite(result.table))


def test_actuator_limits_are_active(flight):
    case, result, summary = flight
    v = case.vehicle
    f = result.log[:, 13:17]
    assert np.all(f >= v.f_min - 1e-12) and np.all(f <= v.f_max + 1e-12)
    assert np.all(f[:, case.rotor - 1] == 0.0)
    rate = np.abs(np.diff(f, axis=0)) / np.diff(result.t)[:, None]
    assert rate.max() <= v.rate_limit * (1 + 1e-9)
    # the rotor opposite the failed one sits on its lower limit at the hover
    opposite = (case.rotor + 1) % 4 + 1
    assert summary["saturation_s"][f"f{opposite}"]["at_f_min_s"] > 40.0
    # and the healthy pair hit the lower limit during the transient (Fig. 7)
    healthy = [j for j in (1, 2, 3, 4) if j not in (case.rotor, opposite)]
    assert all(summary["saturation_s"][f"f{j}"]["at_f_min_s"] > 0.1 for j in healthy)


def test_initial_condition_is_table3_mirrored(clib):
    assert inner_initial_state(FailureCase(2, library=clib))[5] == 2.7
    assert inner_initial_state(FailureCase(1, library=clib))[5] == -2.7


def test_spin_reversal_from_table3_also_recovers(clib):
    case = FailureCase(3, library=clib)
    x0 = inner_initial_state(case)
    x0[5] = 2.7  # the paper's spin, opposite to this case's hover
    result, _ = run_inner(case, duration=30.0, x0=x0)
    assert result.status == "ok"
    assert summarize(result)["max_abs_last_5s"]["phi"] < 1e-3


def test_loss_of_control_is_detected_without_nan_rows(clib):
    """The paper's 100 rad/s crossover against the 50 N/s rate limit."""
    case = FailureCase(2, library=clib)
    result, _ = run_inner(case, duration=60.0, crossover=100.0)
    assert result.status == "lost_control"
    assert result.t[-1] < 60.0
    assert np.all(np.isfinite(result.table))
    assert np.max(np.abs(result.log[:, 1:3])) <= 1.2 + 1e-9


def test_ground_impact_is_detected(clib):
    case = FailureCase(2, library=clib)
    sim = Simulator(case)
    x0 = inner_initial_state(case)
    x0[8] = 0.5  # half a metre up: the spin braking drops it
    result = sim.run(10.0, x0=x0, check_ground=True)
    assert result.status == "crashed"
    assert result["z"][-1] >= 0.0


@pytest.mark.parametrize("kwargs,message", [
    ({"dt": 0.0}, "integration step must be positive"),
    ({"dt": -1e-3}, "integration step must be positive"),
    ({"rate_hz": 20.0, "crossover": 30.0}, "slower than 10x the crossover"),
    ({"rate_hz": 10.0}, "slower than 10x the crossover"),
    ({"dt": 3e-4}, "whole number"),
    ({"crossover": -5.0}, "crossover must be a positive"),
])
def test_bad_simulator_configuration(clib, kwargs, message):
    with pytest.raises(ConfigError, match=message):
        Simulator(FailureCase(2, library=clib), **kwargs)


def test_bad_duration_and_state(clib):
    sim = Simulator(FailureCase(2, library=clib))
    with pytest.raises(ConfigError, match="duration must be positive"):
        sim.run(0.0)
    with pytest.raises(ConfigError, match="12 finite numbers"):
        sim.run(1.0, x0=np.zeros(11))


def rotorloss(*args, cwd):
    return subprocess.run([sys.executable, "-m", "rotorloss.cli", *args], cwd=cwd,
                          capture_output=True, text=True)


def test_cli_simulate_writes_outputs(tmp_path):
    out = tmp_path / "run"
    p = rotorloss("simulate", "--failed-rotor", "4", "--duration", "8", "--out", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[:17] == "t,phi,theta,psi,p,q,r,x,y,z,vx,vy,vz,f1,f2,f3,f4".split(",")
    rows = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert rows.shape[0] == 8001 and np.all(np.isfinite(rows))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["failed_rotor"] == 4
    for name in ("angular_dynamics", "rotor_thrusts"):
        assert (out / f"{name}.png").stat().st_size > 10_000
        assert (out / f"{name}.svg").is_file()


def test_cli_lost_control_exits_nonzero_but_writes(tmp_path):
    out = tmp_path / "lost"
    p = rotorloss("simulate", "--failed-rotor", "2", "--loop", "full", "--crossover", "100", "--no-plots",
                  "--out", str(out), cwd=tmp_path)
    assert p.returncode == 3
    assert json.loads((out / "summary.json").read_text())["status"] == "lost_control"


def test_cli_design(tmp_path):
    p = rotorloss("design", "--failed-rotor", "1", "--out", str(tmp_path / "d"), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "gamma_min" in p.stdout
    rep = json.loads((tmp_path / "d" / "design.json").read_text())
    assert rep["closed_loop_stable"] and 1.0 < rep["gamma_min"] < 3.0
    assert (tmp_path / "d" / "singular_values.png").is_file()


@pytest.mark.parametrize("args,message", [
    (["simulate", "--failed-rotor", "5"], "failed rotor must be 1, 2, 3 or 4"),
    (["simulate", "--failed-rotor", "two"], "failed rotor must be 1, 2, 3 or 4"),
    (["simulate", "--failed-rotor", "2", "--duration", "-1"], "--duration must be positive"),
    (["simulate", "--failed-rotor", "2", "--step", "0"], "--step must be positive"),
    (["simulate", "--failed-rotor", "2", "--duration", "abc"], "--duration must be a number"),
    (["simulate", "--failed-rotor", "2", "--f-min", "5", "--f-max", "4"], "f_min"),
    (["simulate", "--failed-rotor", "2", "--f-max", "2"], "cannot hover"),
    (["simulate", "--failed-rotor", "2", "--loop", "full", "--rate", "20"], "slower than 10x the crossover"),
    (["simulate", "--failed-rotor", "2", "--rate", "10"], "slower than 10x the crossover"),
    (["simulate", "--failed-rotor", "2", "--crossover", "30"], "--crossover belongs to --loop full"),
    (["simulate", "--failed-rotor", "2", "--scenario", "orbit"], "invalid choice"),
    (["simulate", "--failed-rotor", "2", "--vehicle", "missing.toml"], "not found"),
    (["design", "--failed-rotor", "2", "--crossover", "0"], "--crossover must be positive"),
])
def test_cli_errors(tmp_path, args, message):
    out = tmp_path / "never"
    p = rotorloss(*args, "--out", str(out), cwd=tmp_path)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], p.stderr
    assert "Traceback" not in p.stderr
    assert not out.exists()


def test_reference_step_has_no_derivative_kick(clib):
    """A 0.05 rad roll-reference step from the hover: the reference error passes
    the low-pass Ks before W1's lead, so the first-sample command is far below
    what injecting the step at W1's input (through its lead) would give."""
    case = FailureCase(2, library=clib)
    sim = Simulator(case, inner="full")
    hover = np.zeros(12)
    hover[5], hover[8] = case.r_bar, 10.0
    ref = np.array([0.05, 0.0, 0.0])
    step = sim.run(0.002, x0=hover, refs=(0.05, 0.0, None))
    ctl = sim.controller
    Ks = ctl.Ks
    dc_ks = Ks[2] @ np.linalg.solve(np.eye(Ks[0].shape[0]) - Ks[0], Ks[1]) + Ks[3]
    through_lead = np.abs(ctl.W1h[3] @ dc_ks @ ctl.N @ ref).max()  # Ks(1) W2(1) ref at W1's input
    kick = np.abs(step.log[0, 24:27]).max()
    assert kick < 0.5 * through_lead, (kick, through_lead)  # measured 0.25: the rest is Tustin feedthrough of Ks
    # and the step is tracked without steady-state error
    long = sim.run(20.0, x0=hover, refs=(0.05, 0.0, None), check_ground=False)
    assert long.status == "ok"
    assert abs(long["phi"][-1] - 0.05) < 1e-4 and abs(long["theta"][-1]) < 1e-4


def test_simulator_needs_the_compiled_backend(vmlib):
    """Without a C compiler the laws still evaluate (interpreter), but flying
    60 s per call is not offered: a clear error instead of a slow loop."""
    case = FailureCase(2, library=vmlib)
    assert case.library.backend == "interpreter"
    with pytest.raises(ConfigError, match="needs the compiled C backend"):
        Simulator(case)
