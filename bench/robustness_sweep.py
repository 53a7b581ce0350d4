"""Outer and failure scenarios on perturbed vehicles (the designs are redone
for each vehicle; the verification model differs from the design model by the
gyroscopic moment and the actuator limits).  Usage: python bench/robustness_sweep.py
"""
from __future__ import annotations

from tqdm import tqdm

VARIANTS = [
    ("paper", {}),
    ("m x1.2", {"m": 0.6}),
    ("f_max 4 N", {"f_max": 4.0}),
    ("rate limit 30 N/s", {"rate_limit": 30.0}),
    ("rate limit 100 N/s", {"rate_limit": 100.0}),
    ("I_R = 0", {"IR": 0.0}),
    ("I_R x2", {"IR": 3.0e-5}),
    ("k_r x1.5", {"kr": 9e-3}),
]


def main():
    from rotorloss import FailureCase, Vehicle
    from rotorloss.scenarios import outer_simulator, run_failure, run_outer, summarize_flight
    rows = []
    for name, change in tqdm(VARIANTS, desc="vehicles"):
        v = Vehicle.paper(**change)
        cells = []
        for j in (1, 2):  # 3 and 4 mirror 1 and 2
            case = FailureCase(j, v)
            sim = outer_simulator(case)
            o = summarize_flight(run_outer(case, sim=sim)[0])
            f = summarize_flight(run_failure(case, sim=sim)[0])
            ok_o = o["status"] == "ok" and o["max_position_error_last_10s_m"] < 0.05
            ok_f = f["status"] == "ok" and f["final_position_error_m"] < 0.1
            cells.append(f"outer {'ok' if ok_o else o['status']:<12} failure {'ok' if ok_f else f['status']:<12}")
        rows.append((name, cells))
    print(f"{'vehicle':<20}{'rotor 1':<40}{'rotor 2':<40}")
    for name, cells in rows:
        print(f"{name:<20}" + "".join(f"{c:<40}" for c in cells))


if __name__ == "__main__":
    main()
