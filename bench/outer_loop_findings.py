"""Reproduce the outer-loop measurements of docs/outer_loop.md.

Sections 2-5 use the full inner loop (3 inputs, the opposite rotor used for
roll) to show why it cannot fly the outer loop; section 6 flies the scenarios
with the parked-rotor inner loop that the outer and failure scenarios use.

Usage: python bench/outer_loop_findings.py
"""
from __future__ import annotations

import numpy as np


def earth_tilt(r, phi, theta):
    psi = r["psi"]
    return np.c_[theta * np.cos(psi) + phi * np.sin(psi), theta * np.sin(psi) - phi * np.cos(psi)]


def main():
    from rotorloss import FailureCase
    from rotorloss.inner_design import design_inner_loop
    from rotorloss.outer_design import NominalDesign, OuterLoopDesign
    from rotorloss.simulator import TABLE3, Simulator

    case = FailureCase(2)
    print("1. linear inner loop, Earth-fixed tilt rotating in the body frame (rotor 2, 30 rad/s)")
    d = design_inner_loop(case, 30.0)
    for ratio in (0.7, 1.0 - 1e-6, 1.3):
        w = case.r_bar * ratio
        Gj, Kj = np.asarray(d.G(1j * w)), np.asarray(d.K(1j * w))
        T = np.linalg.solve(np.eye(3) - Gj @ Kj, -Gj @ Kj)
        vec = np.array([1, 1j, 0])  # phi = -j theta: an Earth-fixed tilt for r > 0
        z = np.vdot(vec[:2], (T @ vec)[:2]) / 2
        print(f"   w = {ratio:.2f} r_bar: gain {abs(z):.4f}, phase {np.degrees(np.angle(z)):+.2f} deg")

    sim = Simulator(case, inner="full")  # the full (3-input) inner loop
    hover = np.zeros(12)
    hover[5], hover[8] = case.r_bar, 20.0
    print("2. body-roll reference steps on the verification model (rotor 2)")
    for ref in (0.02, -0.02):
        r = sim.run(20.0, x0=hover, refs=(ref, 0.0, None), check_ground=False)
        print(f"   phi_d = {ref:+.2f} rad: phi(20 s) = {r['phi'][-1]:+.5f} rad, "
              f"min f4 = {r['f4'].min():.4f} N")

    np.seterr(all="ignore")
    import warnings
    warnings.simplefilter("ignore", RuntimeWarning)
    print("3. outer loop, 0.5 m step in x from a hover at 20 m (rotor 2, 40 s)")
    for deg in (0,):
        g = {**OuterLoopDesign().gains(), "target": (0.5, 0, 20)}
        r = sim.run(40.0, x0=hover, outer=g)
        cmd, ach = earth_tilt(r, r["phi_ref"], r["theta_ref"]), earth_tilt(r, r["phi"], r["theta"])
        sel = (r.t > 2) & (np.linalg.norm(cmd, axis=1) > 0.02)
        lag = np.degrees(np.angle(np.exp(1j * (np.arctan2(cmd[sel, 1], cmd[sel, 0])
                                                - np.arctan2(ach[sel, 1], ach[sel, 0])))))
        ratio = np.median(np.linalg.norm(ach[sel], axis=1) / np.linalg.norm(cmd[sel], axis=1))
        print(f"   {r.status:<12} at {r.t[-1]:5.1f} s, final (x, y, z) = "
              f"({r['x'][-1]:+.2f}, {r['y'][-1]:+.2f}, {r['z'][-1]:.2f}); achieved tilt lags the "
              f"command by {np.median(lag):+.0f} deg (median), magnitude x{ratio:.2f}")

    print("4. the paper's outer scenario (Table 3 -> (0, 0, 1) m, 60 s)")
    for j in (1, 2, 3, 4):
        c = FailureCase(j)
        x0 = TABLE3.copy()
        x0[5] = np.sign(c.r_bar) * 2.7
        r = Simulator(c, inner="full", outer_design=OuterLoopDesign.legacy(), nominal_design=NominalDesign.legacy()).run(60.0, x0=x0, outer={**OuterLoopDesign().gains(), "target": (0, 0, 1)})
        print(f"   rotor {j}: {r.status} at {r.t[-1]:.1f} s, max tilt "
              f"{max(np.abs(r['phi']).max(), np.abs(r['theta']).max()):.2f} rad")

    print("5. failure at 2 s from a hover at (0, 0, 2) m (rotor 2), by detection delay")
    for delay in (0.0, 0.02, 0.05, 0.1):
        g = {**OuterLoopDesign().gains(), "target": (0, 0, 2)}
        x0 = np.zeros(12)
        x0[8] = 2.0
        r = sim.run(20.0, x0=x0, outer=g, failure={"t_fail": 2.0, "detect_delay": delay,
                                                   **NominalDesign(w_att=10.0).gains()})
        i = np.searchsorted(r.t, 2.0 + delay)
        print(f"   delay {delay:.2f} s (nominal attitude 10 rad/s): p at switch "
              f"{r['p'][min(i, len(r.t) - 1)]:+.2f} rad/s, {r.status} at {r.t[-1]:.2f} s")

    from rotorloss.scenarios import outer_simulator, run_failure, run_outer, summarize_flight
    print("6. parked-rotor inner loop (the outer and failure scenarios' default), 60 s")
    for j in (1, 2, 3, 4):
        c = FailureCase(j)
        psim = outer_simulator(c, outer_design=OuterLoopDesign.legacy(), nominal_design=NominalDesign.legacy())
        so = summarize_flight(run_outer(c, sim=psim)[0])
        sf = summarize_flight(run_failure(c, sim=psim, detect_delay=0.1)[0])
        print(f"   rotor {j}: outer {so['status']}, last 10 s max error "
              f"{so['max_position_error_last_10s_m']:.4f} m, speed {so['max_speed_last_10s_mps']:.4f} m/s, "
              f"lowest z {so['min_altitude_m']:.2f} m, settled (0.05 m) at {so['settling_time_0.05m_s']:.1f} s | "
              f"failure {sf['status']}, final error {sf['final_position_error_m']:.4f} m, max tilt "
              f"{sf['max_tilt_after_failure_rad']:.2f} rad, altitude lost {sf['altitude_lost_m']:.2f} m, "
              f"farthest {sf['largest_distance_from_target_m']:.1f} m, spun up after "
              f"{sf['time_to_spin_up_s']:.1f} s, recovered after {sf['time_to_recover_s']:.1f} s")
    print("7. failure scenario, rotor 2, by detection delay and nominal attitude bandwidth")
    for w_att in (10.0, 20.0, 30.0):
        cells = []
        psim = outer_simulator(case, outer_design=OuterLoopDesign.legacy(),
                               nominal_design=NominalDesign(w_att=w_att, w_int=0.0, boost_rate=0.0))
        for delay in (0.02, 0.05, 0.1):
            r = run_failure(case, sim=psim, detect_delay=delay)[0]
            cells.append(f"{delay:.2f} s: {r.status}")
        print(f"   nominal {w_att:g} rad/s: " + ", ".join(cells))


if __name__ == "__main__":
    main()
