"""The paper's recovery flight (Sec. IV.B) and a mid-flight failure, every rotor."""
import json
import subprocess
import sys

import numpy as np
import pytest

from rotorloss import FailureCase
from rotorloss.scenarios import outer_simulator, run_failure, run_outer, summarize_flight


@pytest.fixture(scope="module", params=(1, 2, 3, 4))
def case_sim(request, clib):
    case = FailureCase(request.param, library=clib)
    return case, outer_simulator(case)


def test_outer_scenario_reaches_the_hover(case_sim):
    case, sim = case_sim
    result, _ = run_outer(case, duration=60.0, sim=sim)
    s = summarize_flight(result)
    assert s["status"] == "ok"
    assert s["max_position_error_last_10s_m"] < 0.05
    assert s["max_speed_last_10s_mps"] < 0.05
    assert s["min_altitude_m"] > 0.0
    assert np.all(np.isfinite(result.table))
    # altitude through the spin rate: the hover spin of this case, sign included
    assert result["r"][-1] == pytest.approx(case.r_bar, rel=1e-3)


def test_failure_scenario_recovers(case_sim):
    case, sim = case_sim
    result, _ = run_failure(case, duration=60.0, sim=sim)
    s = summarize_flight(result)
    assert s["status"] == "ok"
    assert s["final_position_error_m"] < 0.1
    assert s["min_altitude_m"] > 0.5
    assert s["time_to_recover_s"] is not None and s["time_to_spin_up_s"] is not None
    assert np.sign(result["r"][-1]) == np.sign(case.r_bar)
    assert result[f"f{case.rotor}"][result.t >= 2.0].max() == 0.0


@pytest.mark.parametrize("rotor", [1, 2])
def test_cyclic_references_are_tracked_in_the_earth_frame(clib, rotor):
    """A constant Earth-frame tilt command becomes cyclic body-frame set points
    (Fig. 10); the parked-rotor inner loop realizes it without lag (the
    3-input design lagged by ~90 deg, docs/outer_loop.md)."""
    case = FailureCase(rotor, library=clib)
    sim = outer_simulator(case)
    D = sim.onboard.struct   # the design the controller flies: a pure P loop in x, y
    D.kd_xy, D.pv_xy, D.ki_xy, D.v_max_xy = 1e-3, 1.0, 0.0, 0.0  # a = 1e-3 (e - v)
    x0 = np.zeros(12)
    x0[5], x0[8] = case.r_bar, 20.0
    far = {"target": (600.0, -800.0, 20.0)}  # ~1 m/s^2 toward (0.6, -0.8): a ~0.1 rad tilt
    r = sim.run(10.0, x0=x0, outer=far)
    assert r.status == "ok"
    psi = r["psi"]

    def earth(phi, theta):
        return np.c_[theta * np.cos(psi) + phi * np.sin(psi), theta * np.sin(psi) - phi * np.cos(psi)]

    cmd, ach = earth(r["phi_ref"], r["theta_ref"]), earth(r["phi"], r["theta"])
    sel = r.t > 6
    lag = np.angle(np.exp(1j * (np.arctan2(cmd[sel, 1], cmd[sel, 0]) - np.arctan2(ach[sel, 1], ach[sel, 0]))))
    assert np.degrees(np.abs(lag).max()) < 5.0
    ratio = np.linalg.norm(ach[sel], axis=1) / np.linalg.norm(cmd[sel], axis=1)
    assert np.all(np.abs(ratio - 1) < 0.05)
    # ... while the body-frame set points cycle with the spin
    assert np.sum(np.diff(np.sign(r["phi_ref"][r.t > 2])) != 0) >= 4  # 8 s = 2.5 spin periods


def rotorloss(*args, cwd):
    return subprocess.run([sys.executable, "-m", "rotorloss.cli", *args], cwd=cwd,
                          capture_output=True, text=True)


def test_cli_outer_writes_figures_and_reference_columns(tmp_path):
    out = tmp_path / "outer"
    p = rotorloss("simulate", "--failed-rotor", "3", "--scenario", "outer", "--duration", "6",
                  "--target", "1,0,4", "--out", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[:17] == "t,phi,theta,psi,p,q,r,x,y,z,vx,vy,vz,f1,f2,f3,f4".split(",")
    for col in ("x_ref", "y_ref", "z_ref", "phi_ref", "theta_ref", "r_ref"):
        assert col in header
    s = json.loads((out / "summary.json").read_text())
    assert s["target"] == [1.0, 0.0, 4.0] and s["scenario"] == "outer"
    for name in ("path_3d", "rotor_thrusts", "cyclic_references", "overview"):
        assert (out / f"{name}.png").stat().st_size > 10_000 and (out / f"{name}.svg").is_file()


def test_cli_failure_with_options(tmp_path):
    out = tmp_path / "fail"
    p = rotorloss("simulate", "--failed-rotor", "1", "--scenario", "failure", "--duration", "8",
                  "--fail-at", "1", "--detect-delay", "0.05", "--initial", "z=3",
                  "--target", "0,0,3", "--no-plots", "--out", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["fail_at_s"] == 1.0 and s["detect_delay_s"] == 0.05
    assert "altitude lost" in p.stdout


@pytest.mark.parametrize("args,message", [
    (["--scenario", "hover"], "invalid choice"),
    (["--scenario", "outer", "--target", "1,2"], "--target must be three"),
    (["--scenario", "outer", "--target", "a,b,c"], "--target must be X,Y,Z"),
    (["--scenario", "outer", "--target", "0,0,-1"], "below ground"),
    (["--scenario", "failure", "--fail-at", "70"], "not before the end"),
    (["--scenario", "failure", "--fail-at", "x"], "--fail-at must be a number"),
    (["--scenario", "failure", "--detect-delay", "-0.1"], "--detect-delay must be non-negative"),
    (["--scenario", "outer", "--fail-at", "3"], "belong to --scenario failure"),
    (["--scenario", "outer", "--initial", "x=1,w=2"], "unknown state"),
    (["--scenario", "outer", "--initial", "[1, 2]"], "12 states"),
    (["--scenario", "outer", "--initial", "z=high"], "must be numbers"),
    (["--scenario", "outer", "--initial", "{bad json"], "not valid JSON"),
    (["--scenario", "inner", "--target", "0,0,1"], "--target needs"),
])
def test_cli_scenario_errors(tmp_path, args, message):
    out = tmp_path / "never"
    p = rotorloss("simulate", "--failed-rotor", "2", *args, "--out", str(out), cwd=tmp_path)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], p.stderr
    assert not out.exists()


def test_cli_design_of_the_parked_rotor_loop(tmp_path):
    out = tmp_path / "d"
    p = rotorloss("design", "--failed-rotor", "1", "--loop", "parked", "--out", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    rep = json.loads((out / "design.json").read_text())
    assert rep["inner_loop"] == "parked-rotor" and rep["closed_loop_stable"]
    S = np.array(rep["input_directions_S"])
    assert S.shape == (3, 2)
    assert (out / "singular_values.png").is_file()
    # the designs that fly: one per hover-spin ratio of the schedule, each stable,
    # gamma = 1.1 gamma_min, about r_bar = m g d / (k_r / rho) of the paper vehicle
    sched = rep["scheduled"]
    assert [d["rho"] for d in sched] == [0.85, 1.0, 1.15, 1.3, 1.45, 1.6] and rep["rho"] == 1.0
    for d in sched:
        assert d["closed_loop_stable"] and d["gamma"] == pytest.approx(1.1 * d["gamma_min"], rel=1e-9)
        assert abs(d["r_bar"]) == pytest.approx(0.5 * 9.81 * 0.0024 * d["rho"] / 0.006, rel=1e-12)
    assert rep["gamma"] == sched[1]["gamma"]
    # each design at its own blades' scale (the lightest at 1.5, docs/robustness.md):
    # the reported one, and the lightest's margin that of a design made here at 1.5
    assert [d["gyro_scale"] for d in sched] == [1.5, 1.3, 1.3, 1.3, 1.3, 1.3]
    # where the controller moves between them: the lightest below 0.88, the rest at the midpoints
    assert rep["schedule_bounds"] == pytest.approx([0.88, 1.075, 1.225, 1.375, 1.525], abs=1e-15)
    from rotorloss.inner_design import design_parked_rotor_loop
    from rotorloss.vehicle import Vehicle
    light = FailureCase(1, Vehicle.paper(kr=0.006 / 0.85))
    at = {g: design_parked_rotor_loop(light, gyroscopic=True, gyro_scale=g).report()["gamma_min"] for g in (1.5, 1.3)}
    assert sched[0]["gamma_min"] == pytest.approx(at[1.5], rel=1e-9)
    assert abs(at[1.5] - at[1.3]) > 1e-3 * at[1.3]   # the check can tell the two scales apart
