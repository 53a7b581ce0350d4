"""Can the controller learn the blades' gyroscopic coupling from what it sees?  (docs/robustness.md)

The tolerance20 draws whose net gyroscopic coupling of the hover is
reversed (c < 0, 13 % of them) are the ones the scheduled controller loses:
its designs assume the body's sign.  c has two terms,

    c = (I_zz - I_xx) r_hover  -  I_R 2 sqrt(m g / (2 b)),   r_hover = m g d / k_r

(r_hover the hover spin's magnitude), and the controller already measures r (the body's term per unit spin,
(I_zz - I_xx) / I_xx, is the design's: the presets draw I_zz with I_xx).
What it does not know is the blades' coefficient kappa = -I_R / (I_xx sqrt(b)).
This bench asks whether kappa is identifiable onboard, from the lost axis's
Euler equation (rotor 1 or 3: the pitch, Eq. 3 with the blades' moment, Eq. 5)

    q' = alpha p r + kappa p W + d q + e_1 f_1 + e_3 f_3 + e_0,
    W  = sqrt(f_1) + sqrt(f_3) - sqrt(f_2) - sqrt(f_4),   alpha = (I_zz - I_xx) / I_xx (design),

fitted by least squares on 10-sample blocks (the increments of the measured
q against the sums of the regressors, so that no rate is differentiated)
over a window after the fault-tolerant loops take over.  Only what the
controller has goes in: the measured rates (noise, bias, latency of the
world) and its own thrust commands, through its own motor model (the
design's 15 ms lag, limits and rate limit).  ``--thrust delivered`` uses the
world's delivered thrusts instead: what an ESC's rotor-speed telemetry would
give (an oracle here).

Judged against the true vehicle: kappa's relative error, and whether the
hover's coupling predicted with the estimate (its body term at the true
hover spin, which the controller measures once it hovers, and the blades'
at the true weight, which the healthy law's altitude integral knows) has
the true sign.  An estimate, not a controller: nothing here flies on it.

Usage: python bench/coupling_identification.py [--preset tolerance20] [--scenario outer|failure]
           [--rotor 1|3] [--n-each 20] [--thrust model|commands|delivered] [--seed 7]
(``--n-each`` flights with reversed and as many with normal coupling, the
first of the campaign's draws; flights of 2 s after the hand-over.)
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spin_ratio_envelope import net_coupling  # noqa: E402  (c of a vehicle dict, N m s)

WINDOWS = (0.5, 1.0, 2.0)   # s after the fault-tolerant loops take over
BLOCK = 10                  # samples per least-squares block


def kappa_of(v):
    """The blades' coefficient of the pitch equation, -I_R / (I_xx sqrt b) (rad/s per sqrt N)."""
    return -v["IR"] / (v["Ixx"] * math.sqrt(v["b"]))


def onboard_thrusts(cmd, vehicle, tau=0.015, Ts=1e-3, stopped=None, stopped_from=None):
    """The controller's thrust estimate: its commands through a first-order lag
    ``tau`` with the design vehicle's limits and rate limit (design.py's model);
    rotor ``stopped`` (0-based) held at 0 N from sample ``stopped_from`` on, as
    the controller's model holds a rotor it has declared lost."""
    lag = 1.0 - math.exp(-Ts / tau)
    c = np.clip(cmd, vehicle.f_min, vehicle.f_max)
    f = np.empty_like(c)
    est = c[0].copy()
    step = vehicle.rate_limit * Ts
    for i in range(len(c)):
        if stopped is not None and i >= stopped_from:
            est[stopped] = 0.0
        f[i] = est
        est = est + np.clip(lag * (c[i] - est), -step, step)
    return f


def fit_kappa(q, p, r, f, dt, alpha, i0, i1, block=BLOCK):
    """Least-squares kappa of the pitch equation over samples [i0, i1): blocks of
    ``block`` samples, increments of q against the regressors' sums."""
    W = np.sqrt(f[:, 0]) + np.sqrt(f[:, 2]) - np.sqrt(f[:, 1]) - np.sqrt(f[:, 3])
    Y, X = [], []
    for j in range(i0, i1 - block, block):
        s = slice(j, j + block)
        Y.append(q[j + block] - q[j] - alpha * dt * np.sum(p[s] * r[s]))
        X.append([dt * np.sum(p[s] * W[s]), dt * np.sum(q[s]), dt * np.sum(f[s, 0]),
                  dt * np.sum(f[s, 2]), block * dt])
    coef, *_ = np.linalg.lstsq(np.array(X), np.array(Y), rcond=None)
    return coef[0]


def one_flight(spec, thrust):
    """kappa estimated over each window, with the flight's truth."""
    from rotorloss import scenarios as sc
    from rotorloss.campaign import flight as fl
    from rotorloss.vehicle import Vehicle
    case, sim = fl._case_and_sim(spec)
    x0 = fl.initial_state(spec, case)
    s = spec["scenario_values"]
    if spec["scenario"] == "outer":
        res = sc.run_scenario("outer", case, sim, duration=spec["duration"], x0=x0, measurements=True)
    else:
        res = sc.run_scenario("failure", case, sim, duration=spec["duration"], x0=x0,
                              fail_at=s["t_fail"], detect_delay=None, measurements=True)
    log, meas = res.log, res.measurements
    ft = np.nonzero(log[:, 27] > 0)[0]            # fault-tolerant samples (mode 1)
    if not len(ft):
        return None
    dt = log[1, 0] - log[0, 0]
    design = spec["design_vehicle"]
    if thrust == "delivered":
        f = log[:, 13:17]
    elif thrust == "commands":
        f = np.clip(log[:, 20:24], 0.0, None)
    else:
        f = onboard_thrusts(log[:, 20:24], Vehicle.paper(**{k: design[k] for k in ("f_min", "f_max", "rate_limit")
                                                           if k in design}), Ts=dt,
                            stopped=spec["rotor"] - 1, stopped_from=ft[0])
    alpha = (design["Izz"] - design["Ixx"]) / design["Ixx"]
    v = spec["true_vehicle"]
    kappa = kappa_of(v)
    c = net_coupling(v)
    out = {"flight": spec["flight"], "c_rel": c / net_coupling(design), "kappa": kappa}
    for w in WINDOWS:
        i1 = ft[0] + int(round(w / dt))
        if i1 > len(log):
            continue
        k_hat = fit_kappa(meas[:, 4], meas[:, 3], meas[:, 5], f, dt, alpha, ft[0], i1)
        blade = -k_hat * 2.0 * math.sqrt(v["m"] * v.get("g", 9.81) / 2.0)   # the pair at m g / 2 each
        body = (v["Izz"] - v["Ixx"]) * v["m"] * v.get("g", 9.81) * v["d"] / v["kr"] / v["Ixx"]
        out[w] = (k_hat, (body - blade) * v["Ixx"])   # the predicted hover coupling (N m s)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="tolerance20")
    ap.add_argument("--scenario", choices=("outer", "failure"), default="outer")
    ap.add_argument("--rotor", type=int, choices=(1, 3), default=1)
    ap.add_argument("--n-each", type=int, default=20)
    ap.add_argument("--thrust", choices=("model", "commands", "delivered"), default="model")
    ap.add_argument("--seed", type=int, default=7)
    a = ap.parse_args(argv)
    from rotorloss.campaign import dispersions as dsp
    from rotorloss.campaign.plan import Plan
    plan = Plan(scenarios=[a.scenario], rotors=[a.rotor], n=1000, seed=a.seed,
                duration=max(WINDOWS) + (0.05 if a.scenario == "outer" else 5.5),
                dispersions=dsp.load(a.preset))
    picked, rows = {True: 0, False: 0}, []
    for k in range(plan.n_flights):
        spec = plan.spec(k)
        reversed_ = net_coupling(spec["true_vehicle"]) < 0
        if picked[reversed_] >= a.n_each:
            if min(picked.values()) >= a.n_each:
                break
            continue
        row = one_flight(spec, a.thrust)
        if row is not None:
            picked[reversed_] += 1
            rows.append(row)
    print(f"{a.preset} {a.scenario}, rotor {a.rotor}, seed {a.seed}: {len(rows)} flights "
          f"({picked[True]} with reversed coupling), thrusts: {a.thrust}")
    print(f"{'window':>8} {'kappa err median':>17} {'rms':>7} {'hover sign right':>17} {'|c| > 0.2 c_d':>14}")
    for w in WINDOWS:
        got = [r for r in rows if w in r]
        err = np.array([r[w][0] / r["kappa"] - 1.0 for r in got])
        right = [(r[w][1] < 0) == (r["c_rel"] < 0) for r in got]
        big = [ok for ok, r in zip(right, got) if abs(r["c_rel"]) > 0.2]
        print(f"{w:>7.2f}s {np.median(err):>+17.3f} {np.sqrt(np.mean(err ** 2)):>7.3f} "
              f"{sum(right):>11} / {len(got):<3} {sum(big):>7} / {len(big):<3}")


if __name__ == "__main__":
    main()
