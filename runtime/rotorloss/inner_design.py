"""Inner loop: H-infinity loop shaping on the robust-linearized plant (Sec. III.C.1).

The plant is (A_r, B_r, C_r) from the generated functions: after the robust
feedback linearization the inner dynamics are exactly this linear system, so
the Glover-McFarlane design on it carries over (Eq. 19 and Refs. 17, 32).

Weights (the paper's target shape: 60 dB at low frequency, -20 dB/decade
near crossover, -40 dB/decade at high frequency):

* decoupling: W1 starts with M(0)^-1 (the high-frequency gain C A^(r-1) B,
  i.e. the decoupling matrix at the hover), so each shaped input drives one
  output: a yaw-torque command comes with the collective change that keeps
  the lost torque at zero.  The same rule serves all four failure cases.
  Read in rotor-thrust units (u_f, tau/l, tau_r/d) it is well conditioned
  (about 2.4; in raw N and N m units cond ~ 1/d, which is only units);
* W1 = M(0)^-1 diag(k1 w_angle, k2 w_angle, k3 w_rate), biproper (Hanus
  anti-windup needs an invertible feedthrough), k_i placing each channel's
  crossover at wc:
      w_angle = (s + wc/3)(s + wc/10) / (s (s + 3 wc))   PI + lead around wc
      w_rate  = (s + wc/10) / s                          PI
* W2 = diag(1, 1, 3wc/(s + 3wc)): a roll-off on the rate channel (relative
  degree 1) for -40 dB/decade above 3 wc.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np

from .failure_case import FailureCase
from .loopshaping import NcfsynResult, _loop, hinfnorm, ncfmargin, ncfsyn

from .defaults import DEFAULT_CROSSOVER, DEFAULT_RATE, INNER_LOOP_NAMES  # noqa: F401  (re-exported)
from .defaults import PARKED_PREWARP, check_rate

s = control.tf("s")


def high_frequency_gain(A, B, C, relative_degree=(2, 2, 1)):
    """Rows C_i A^(r_i - 1) B: what each output's r_i-th derivative sees of v.

    For the robust-linearized plant this is M(0), the decoupling matrix at the
    hover (Eq. 25): y_i^(r_i) = [M(0) v]_i + lower-order terms.
    """
    return np.vstack([C[i] @ np.linalg.matrix_power(A, r - 1) @ B
                      for i, r in enumerate(relative_degree)])


def thrust_units(vehicle, rotor):
    """Input scaling to rotor-thrust equivalents: (u_f, tau / l, tau_r / d), in N.

    The inputs (N, N m, N m) differ by 1/d ~ 400 in size; condition numbers
    are only meaningful once each input is read as the thrust it takes.
    """
    return np.diag([1.0, 1.0 / vehicle.l, 1.0 / vehicle.d])


def _static(M):
    M = np.atleast_2d(M)
    return control.ss(np.zeros((0, 0)), np.zeros((0, M.shape[1])), np.zeros((M.shape[0], 0)), M)


def loop_weights(G, crossover):
    """(W1, W2) for plant G at crossover wc (see module docstring)."""
    wc = float(crossover)
    A, B, C = (np.asarray(G.A), np.asarray(G.B), np.asarray(G.C))
    M0inv = np.linalg.inv(high_frequency_gain(A, B, C))
    w_angle = (s + wc / 3) * (s + wc / 10) / (s * (s + 3 * wc))
    w_rate = (s + wc / 10) / s
    rolloff = 3 * wc / (s + 3 * wc)
    shapes = [w_angle, w_angle, w_rate * rolloff]
    # channel gains: |[G(j wc) M0^-1]_ii k_i w_i(j wc)| = 1
    Gd = np.asarray(G(1j * wc)) @ M0inv
    k = np.array([1.0 / abs(Gd[i, i] * complex(shapes[i](1j * wc))) for i in range(3)])
    W1 = _static(M0inv) * control.append(
        *[control.tf2ss(k[i] * w) for i, w in enumerate((w_angle, w_angle, w_rate))])
    W2 = control.append(_static([[1.0]]), _static([[1.0]]), control.tf2ss(rolloff))
    return control.ss(W1), control.ss(W2)


@dataclass
class InnerLoopDesign:
    """A Glover-McFarlane inner-loop design for one failure case."""

    case: FailureCase
    crossover: float
    G: control.StateSpace
    ncf: NcfsynResult
    factor: float = 1.1
    _report: dict = field(default=None, repr=False)
    name = INNER_LOOP_NAMES["full"]

    @property
    def K(self):
        return self.ncf.K

    def report(self, omega=None):
        """gamma_min, gamma, achieved crossover, margins, peaks of |S| and |T|.

        Crossovers and gain/phase margins are loop-at-a-time at the plant
        outputs phi, theta, r (the other loops closed); |S| and |T| are the peaks of the
        scaled loop Gs Ks (W2 G W1 is the dimension-free plant the design sees).
        """
        if self._report is not None:
            return self._report
        G, K = self.G, self.K
        omega = np.logspace(-2, np.log10(max(300.0, 30 * self.crossover)), 500) if omega is None else omega
        cl = _loop(G, K, +1)
        stable = bool(np.max(np.linalg.eigvals(np.asarray(cl.A)).real) < 0)
        gm, pm, wcs = self._loop_at_a_time(G, -K, omega)
        scaled = _loop(self.ncf.Gs, self.ncf.Ks, +1)
        ny = G.noutputs
        S = control.ss(scaled.A, scaled.B[:, :ny], scaled.C[:ny], scaled.D[:ny, :ny])
        T = control.ss(S.A, S.B, -S.C, np.eye(ny) - S.D)
        self._report = {
            "failed_rotor": self.case.rotor,
            "inner_loop": self.name,
            "crossover_target": self.crossover,
            "crossover_achieved": wcs,
            "gamma_min": float(self.ncf.gamma_min),
            "gamma": float(self.ncf.gamma),
            "b_shaped": ncfmargin(self.ncf.Gs, self.ncf.Ks, +1),
            "b_plant": ncfmargin(G, K, +1),
            "gain_margin_db": gm,
            "phase_margin_deg": pm,
            "peak_S": float(hinfnorm(S)[0]) if stable else float("inf"),
            "peak_T": float(hinfnorm(T)[0]) if stable else float("inf"),
            "closed_loop_stable": stable,
            "controller_order": int(K.nstates),
            "cond_W1_thrust_units": float(np.linalg.cond(
                thrust_units(self.case.vehicle, self.case.rotor) @ np.asarray(self.ncf.W1(1j * self.crossover)))),
        }
        return self._report

    @staticmethod
    def _loop_at_a_time(G, Kn, omega):
        """Margins and crossover at each plant output, the other loops closed."""
        ny = G.noutputs
        resp = [(np.asarray(G(1j * w)), np.asarray(Kn(1j * w))) for w in omega]
        gms, pms, wcs = [], [], []
        for i in range(ny):
            Li = []
            for Gj, Kj in resp:
                GK = Gj @ Kj
                TO = np.linalg.solve(np.eye(ny) + GK, GK)  # output compl. sensitivity
                t = TO[i, i]
                Li.append(t / (1 - t))
            Li = np.array(Li)
            mag, ph = np.abs(Li), np.degrees(np.unwrap(np.angle(Li)))
            gm, pm, _sm, _wg, wp, _ws = control.stability_margins((mag, ph, omega))
            gms.append(float(20 * np.log10(gm)) if np.isfinite(gm) else float("inf"))
            pms.append(float(pm))
            wcs.append(float(wp))
        return gms, pms, wcs

    def discretize(self, rate_hz=DEFAULT_RATE):
        """Tustin (prewarped at crossover) blocks W2, Ks, W1 (Hanus form), and N.

        The reference enters as z = W2 y - W2(1) ref, ahead of Ks: Ks is
        strictly proper (low-pass), so a reference step reaches W1's lead
        smoothly (no derivative kick), and W1's integrators give zero
        steady-state error.  (Injecting Ks(1) W2(1) ref at W1's input, as
        Skogestad & Postlethwaite Sec. 9.4.3 do for a PI weight, sends the step
        straight through the lead: 4x the first-sample kick here.)
        """
        Ts = 1.0 / rate_hz
        check_rate(rate_hz, self.crossover)
        W2d = _tustin(self.ncf.W2, Ts, self.crossover)
        Ksd = _tustin(self.ncf.Ks, Ts, self.crossover)
        W1h = _hanus(_tustin(self.ncf.W1, Ts, self.crossover))
        dc = lambda sysd: np.asarray(sysd.C) @ np.linalg.solve(
            np.eye(sysd.nstates) - np.asarray(sysd.A), np.asarray(sysd.B)) + np.asarray(sysd.D) \
            if sysd.nstates else np.asarray(sysd.D)
        N = dc(W2d)                              # reference error enters Ks: no derivative kick
        return DiscreteInnerController(Ts=Ts, W2=_mats(W2d), Ks=_mats(Ksd), W1h=W1h, N=N, S=np.eye(3))


def _tustin(sys, Ts, prewarp):
    return control.sample_system(sys, Ts, method="tustin", prewarp_frequency=prewarp)


def _hanus(W1d):
    """W1 in Hanus (self-conditioned) form, driven by the realized input:
    (A - B D^-1 C, B D^-1, C, D).  Needs an invertible D and stable zeros."""
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (W1d.A, W1d.B, W1d.C, W1d.D))
    Dinv = np.linalg.inv(D)
    Ah, Bh = A - B @ Dinv @ C, B @ Dinv
    if Ah.size and np.max(np.abs(np.linalg.eigvals(Ah))) >= 1:
        raise ValueError("W1 has non-minimum-phase zeros: no Hanus form")
    return Ah, Bh, C, D


def _mats(sysd):
    return tuple(np.ascontiguousarray(np.atleast_2d(np.asarray(M, dtype=float)))
                 for M in (sysd.A, sysd.B, sysd.C, sysd.D))


@dataclass
class DiscreteInnerController:
    """Matrices of the onboard inner controller (csrc/sim.c), row-major."""

    Ts: float
    W2: tuple
    Ks: tuple
    W1h: tuple
    N: np.ndarray
    S: np.ndarray   # v = S w: identity, or the directions that keep the opposite rotor at 0


def design_inner_loop(case: FailureCase, crossover=DEFAULT_CROSSOVER, factor=1.1):
    """Glover-McFarlane design for ``case`` at the given crossover (rad/s)."""
    if not (np.isfinite(crossover) and crossover > 0):
        raise ValueError(f"crossover must be a positive number of rad/s, got {crossover!r}")
    G = case.state_space()
    W1, W2 = loop_weights(G, crossover)
    return InnerLoopDesign(case=case, crossover=float(crossover), G=G,
                           ncf=ncfsyn(G, W1, W2, factor=factor), factor=factor)


# -- the reduced-input inner loop for the outer-loop flights (docs/outer_loop.md) --

def parked_rotor_directions(case: FailureCase):
    """Input directions S (3 x 2) that leave the rotor opposite the failed one at 0 N.

    At the spinning hover that rotor carries exactly f_min = 0, so it can push
    only one way; along S it stays parked and the tilt is steered by the
    two-sided kept torque, carried round by the spin.  Columns: kept torque,
    collective with the yaw torque it implies (tau_r = +-d u_f).
    """
    opposite = (case.rotor + 1) % 4          # 0-based index of the opposite rotor
    f0 = case.allocation(np.zeros(3))
    row = np.array([case.allocation(e)[opposite] - f0[opposite] for e in np.eye(3)])
    torque = np.array([0.0, 1.0, 0.0])
    collective = np.array([1.0, 0.0, -row[0] / row[2]])
    S = np.c_[torque, collective]
    assert np.allclose(row @ S, 0.0)
    return S


@dataclass
class ParkedRotorDesign:
    """Glover-McFarlane loop shaping on (A_r, B_r S, I): state feedback through
    the two input directions that keep the opposite rotor parked."""

    case: FailureCase
    S: np.ndarray
    G: control.StateSpace
    ncf: NcfsynResult
    crossover: float          # rad/s: the Tustin prewarp frequency of this design
    name = INNER_LOOP_NAMES["parked"]

    @property
    def K(self):
        return self.ncf.K

    def report(self):
        """gamma_min, gamma, b(Gs, Ks), closed-loop poles of the state-feedback loop."""
        cl = _loop(self.G, self.K, +1)
        poles = np.linalg.eigvals(np.asarray(cl.A))
        return {
            "failed_rotor": self.case.rotor,
            "inner_loop": self.name,
            "input_directions_S": self.S.tolist(),
            "gamma_min": float(self.ncf.gamma_min),
            "gamma": float(self.ncf.gamma),
            "b_shaped": ncfmargin(self.ncf.Gs, self.ncf.Ks, +1),
            "closed_loop_stable": bool(np.max(poles.real) < 0),
            "slowest_pole": float(np.max(poles.real)),
            "controller_order": int(self.K.nstates),
            "prewarp_rad_s": self.crossover,
        }

    def discretize(self, rate_hz=DEFAULT_RATE):
        """Tustin (prewarped at ``crossover``) Ks and W1 (Hanus form); W2 static."""
        Ts = 1.0 / rate_hz
        check_rate(rate_hz, self.crossover)
        W2 = np.asarray(self.ncf.W2.D, dtype=float)
        return DiscreteInnerController(
            Ts=Ts, W2=(np.zeros((0, 0)), np.zeros((0, 5)), np.zeros((5, 0)), W2),
            Ks=_mats(_tustin(self.ncf.Ks, Ts, self.crossover)),
            W1h=_hanus(_tustin(self.ncf.W1, Ts, self.crossover)), N=W2, S=self.S)


def propeller_gyroscopic_terms(case: FailureCase):
    """The propellers' gyroscopic moment (Eq. 5) linearized at the spinning
    hover: the change it makes to A_r (5 x 5, x_hat order phi, theta, p, q, r).

    m_g = I_R (w1 + w3 - w2 - w4) (q, -p, 0) with w_i = sqrt(f_i / b).  At the
    hover the failed and the partner rotor carry 0 N and the working pair
    m g / 2 each, so the net rotor speed is -2 sqrt(m g / (2 b)) for rotors 1, 3
    failed (pair 2, 4 working) and +2 sqrt(m g / (2 b)) for rotors 2, 4.  The
    control model (Eq. 3) leaves this moment out; the verification plant has
    it.  It opposes the body's own coupling (I_zz - I_xx) r_bar between p and
    q (the working pair turns against the body's spin): on the paper's
    vehicle it takes away 75 % of it (1.90 -> 0.47 rad/s in A_r), and that net
    coupling is what lets the kept torque steer the lost axis
    (docs/robustness.md, "The net gyroscopic coupling").

    Returns
    -------
    numpy.ndarray (5, 5)
        Zero except the (p, q) and (q, p) entries.
    """
    v = case.vehicle
    pair = 2.0 * np.sqrt(v.m * v.g / (2.0 * v.b))
    net = -pair if case.rotor in (1, 3) else pair
    dA = np.zeros((5, 5))
    dA[2, 3] = v.IR * net / v.Ixx       # p' += I_R net q / I_xx
    dA[3, 2] = -v.IR * net / v.Ixx      # q' -= I_R net p / I_yy  (I_yy = I_xx)
    return dA


def design_parked_rotor_loop(case: FailureCase, tilt_weight=10.0, rate_weight=1.0, spin_weight=3.0,
                             integral=0.3, factor=1.1, gyroscopic=False, gyro_scale=1.0):
    """The parked-rotor inner loop used by the outer and failure scenarios.

    W2 = diag(tilt, tilt, rate, rate, spin) weights the measured state x_hat,
    W1 scales the two directions of S and adds integral action (zero at
    ``integral`` rad/s) on the collective, so the spin set point of the
    outer loop is held without offset.  Defaults from the scan in
    docs/outer_loop.md.  ``gyroscopic``: design on A_r plus the propellers'
    gyroscopic moment (propeller_gyroscopic_terms); off here, on in the
    controller's default (``OuterLoopDesign.gyroscopic``, with the hover-spin
    schedule; docs/robustness.md measures both).  ``gyro_scale``: that
    moment taken at this multiple of the vehicle's (a design for a weaker net
    coupling than the model's: the blades' term opposes the body's;
    ``OuterLoopDesign.gyro_scale``).
    """
    if not (math.isfinite(gyro_scale) and gyro_scale >= 0.0):
        raise ValueError(f"gyro_scale must be a finite number >= 0, got {gyro_scale!r}")
    A, B, C = case.linearization()
    if gyroscopic:
        A = A + gyro_scale * propeller_gyroscopic_terms(case)
    S = parked_rotor_directions(case)
    G = control.ss(A, B @ S, np.eye(5), np.zeros((5, 2)))
    # input scaling: each direction in units of the high-frequency gain it drives
    scale = 1.0 / np.linalg.norm(B @ S, axis=0)
    W1 = _static(np.diag(scale)) * control.append(
        _static([[1.0]]), control.tf2ss((s + integral) / s))
    W2 = _static(np.diag([tilt_weight, tilt_weight, rate_weight, rate_weight, spin_weight]))
    ncf = ncfsyn(G, control.ss(W1), W2, factor=factor)
    return ParkedRotorDesign(case=case, S=S, G=G, ncf=ncf, crossover=PARKED_PREWARP)
